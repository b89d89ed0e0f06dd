"""The designs ``telecosim demo`` sets side by side, each with its certificate and its stability.

On the physical device (``hsi.scheme = "zoh"``: the force held by the DAC) the sampled
certificate decides (docs/analysis.md section 9): the sampled-certified optimum of the config's
``[optimize]`` class, the paper's eq. (4) optimum of the same class (certified in continuous time
only), and the most transparent sampled-certified design of any set (``free``). On the
idealised device (``trapezoid``) the continuous certificate decides: the certified family's optimum
and the paper's. Every design also gets the sampled loop's spectral radius at the config's delay
(drift modes set apart) and what it means in seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .analysis.certificate import Certificate, CertificateError, NotLinear, certify, sides
from .analysis.sampled import sampled_loop
from .case import analysis_case
from .config import ConfigError
from .optimization import design_assignments, design_values
from .optimization.sampled import SAMPLED_SETS, NoSampledDesign, sampled_optimum
from .system import load_system


@dataclass(frozen=True)
class Design:
    """One design of the demo.

    Attributes
    ----------
    role : str
        ``"certified"`` (the design the demo runs), ``"paper"``, ``"best"`` or ``"config"`` (the
        config's own, as written).
    label : str
        What it is, in words and numbers.
    values : dict
        The scattering blocks' parameters that apply it (none for the config's own).
    M : ndarray
    J : float
        Eq. (14) on ``[grid]``.
    certificate : Certificate or None
        The sampled certificate (None when the loop cannot be cut).
    rho : float or None
        The sampled loop's spectral radius at the config's delay (None when not linear).
    refused : str
        Why the config cannot take the design (e.g. a TdpaChannel and a generalized ``M``), or "".
    """

    role: str
    label: str
    values: dict
    M: np.ndarray
    J: float
    certificate: Certificate | None
    rho: float | None
    refused: str = ""

    @property
    def overrides(self) -> list:
        """``--set`` overrides that apply it."""
        return [f"{k}={v!r}" for k, v in design_assignments(self.values).items()]

    def time_constant(self, h: float) -> float:
        """``h / |ln rho|`` (s): the decay time (``rho < 1``) or e-folding time of the growth."""
        if self.rho is None or self.rho == 1.0:
            return math.inf
        return h / abs(math.log(self.rho))

    def stability_text(self, h: float) -> str:
        """The spectral radius and what it means, in words."""
        if self.refused:
            return f"not applicable to this config: {self.refused}"
        if self.rho is None:
            return "not linear (no spectral radius)"
        tau = self.time_constant(h)
        if self.rho < 1.0:
            return f"rho = {self.rho:.7f}: decays, time constant {tau:.3g} s"
        return f"rho = {self.rho:.7f}: GROWS, e-folding in {tau:.3g} s"

    def certificate_text(self) -> str:
        if self.certificate is None:
            return "sampled certificate: not applicable"
        c = self.certificate
        if c.certified:
            return (f"certified for every whole-step delay (margin {c.margin:.3g}, tightest at "
                    f"{c.frequency / (2 * math.pi):.4g} Hz)")
        return f"refused by the sampled certificate: {c.reason}"


def _label_eq4(opt) -> str:
    B = opt.B
    return (f"B = [[{B[0, 0]:.4g}, {B[0, 1]:.4g}], [{B[1, 0]:.4g}, {B[1, 1]:.4g}]], "
            f"theta = {math.degrees(opt.theta):.2f} deg, J = {opt.J:.6g}")


def _family_label(opt) -> str:
    what = (f"certified family optimum at c = {opt.c:.4g}"
            + (f" (standard wave variables, b = {opt.beta:.4g} N s/m)" if opt.c == 0 and opt.beta
               else f" (wave variables of impedance {opt.beta:.4g} N s/m on Z_e - c)" if opt.beta else ""))
    return f"{what}: {_label_eq4(opt)}"


def _own_label(system) -> str:
    """The config's own design (its left scattering block), in words."""
    left = system.components["scattering_l"]
    if left.choice("mode") == "wave":
        return f"standard wave variables, b = {left.value('b'):.4g} N s/m"
    b = [left.value(k) for k in ("b11", "b12", "b21", "b22")]
    return (f"generalized, B = [[{b[0]:.4g}, {b[1]:.4g}], [{b[2]:.4g}, {b[3]:.4g}]], "
            f"theta = {math.degrees(left.value('theta')):.2f} deg")


def designs(config, overrides=()) -> tuple:
    """The demo's designs for a config, and its prepared cost and system.

    Returns
    -------
    (list of Design, Prepared, System)
        The first design is the one the demo runs (its best certified), the second the paper's,
        the last the config's own (as written, with the overrides).
    """
    from .analysis.cost import cost_from
    from .transparency import scattering_matrix_of
    from .config import load_document

    doc = load_document(config, overrides)
    system = load_system(doc)
    case, Pe, prepared = analysis_case(system)
    try:
        cut = sides(system)
    except (CertificateError, NotLinear):
        cut = None
    physical = any(c.builtin == "HSI" and c.choice("scheme") == "zoh" for c in system.components.values())
    supply = (-float(Pe[0, 0]), -float(Pe[1, 1]))
    cls, bounds, b_max = case.optimize["class"], case.optimize["bounds"], case.optimize["b_max"]
    paper = case.optimum()
    found = []
    if physical and cut is not None:
        try:
            own = sampled_optimum(cls, cut, prepared, supply, bounds, b_max)
            found.append(("certified", f"{cls}/{bounds} B under the sampled certificate: "
                          f"{_label_eq4(own)}", own.values, own.M, own.J))
        except NoSampledDesign:
            pass
    else:
        best = case.family_optimum()
        if paper.J < best.J:  # the family contains the eq. (4) designs: only to the search's tolerance
            best = paper
        label = _family_label(best) if best.cls == "family" else f"eq. (4) optimum, {best.cls}/{best.bounds} B: {_label_eq4(best)}"
        found.append(("certified", label, design_values(best.B, best.theta), best.M, best.J))
    found.append(("paper", f"eq. (4) optimum, {paper.cls}/{paper.bounds} B: {_label_eq4(paper)}",
                  design_values(paper.B, paper.theta), paper.M, paper.J))
    if physical and cut is not None:
        candidates = []
        for name in SAMPLED_SETS:
            try:
                candidates.append(sampled_optimum(name, cut, prepared, supply, bounds, b_max))
            except (NoSampledDesign, ValueError):
                continue
        if candidates:
            top = min(candidates, key=lambda o: o.J)
            found.append(("best", f"sampled-certified, {top.cls} "
                          f"{'M (both rows free; the channel is not passive)' if top.cls == 'free' else 'B'}: "
                          f"{_label_eq4(top)}", top.values, top.M, top.J))
    own = scattering_matrix_of(system)
    found.append(("config", _own_label(system), {}, own, float(cost_from(own, prepared))))
    out = []
    for role, label, values, M, J in found:
        cert = certify(M, cut) if cut is not None else None
        refused = ""
        try:
            loop = sampled_loop(load_system(doc, [f"{k}={v!r}" for k, v in design_assignments(values).items()]))
            rho = loop.spectral_radius()
        except NotLinear:
            rho = None
        except ConfigError as exc:  # the design, not the config, is what the loop cannot take
            rho, refused = None, exc.message.rstrip(".")
        out.append(Design(role, label, values, np.asarray(M, float), float(J), cert, rho, refused))
    return out, prepared, system
