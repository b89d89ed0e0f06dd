"""``telecosim optimize``: the design of smallest ``J`` (eq. 14) that a certificate accepts.

Under the continuous certificate (the paper's IF-OFP argument): an eq. (4) class by the
certified 1-D search with the paper's particle swarm beside it (:class:`ClassDesign`), or the
certified family or wave variables (:class:`FamilyDesign`, no swarm); under the sampled
certificate :func:`~.sampled.optimize_sampled`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..analysis.cost import poles_in_band
from ..analysis.dissipativity import Indices, stability_test
from ..optimization import certified_optimum, design_values, swarm_optimum
from ..optimization.family import family_curve, family_optimum, wave_optimum
from ..optimization.sampled import MARGIN
from ..optimization.structure import DESIGNS
from .inputs import GridCheck, Options, Problem, grid_check, load_problem
from .records import write_optimum
from .sampled import optimize_sampled

#: The swarm's ``J`` may lie this much (relative) above the certified optimum and still confirm it.
SWARM_GAP = 1e-3


@dataclass(frozen=True)
class ClassDesign:
    """The optimum of an eq. (4) class (:func:`optimize`).

    Attributes
    ----------
    best : Optimum
        The certified 1-D search's.
    found : Optimum
        The particle swarm's.
    gap : float
        ``found.J / best.J - 1`` (``found.J`` when ``best.J = 0``).
    poles : list of float
        Poles of ``Z_h`` or ``Z_e`` on the imaginary axis in the band (rad/s).
    grid_check : GridCheck
    path : Path
        ``optimum_<class>.json``.
    applied : Path or None
        The config with the optimum (``--apply``).
    """

    best: object
    found: object
    gap: float
    poles: list
    grid_check: GridCheck
    path: Path
    applied: Path | None

    @property
    def confirmed(self) -> bool:
        """Whether the swarm came within :data:`SWARM_GAP` of the certified optimum."""
        return bool(self.gap <= SWARM_GAP)


@dataclass(frozen=True)
class FamilyDesign:
    """The optimum of the certified family or of wave variables (:func:`optimize`).

    Attributes
    ----------
    best : FamilyOptimum or WaveOptimum
    label : str
        ``"family/<bounds>"`` or ``"wave"``.
    certified : bool
        Whether the continuous certificate holds (wave variables: a passive environment).
    poles, grid_check, path, applied
        As for :class:`ClassDesign`.
    """

    best: object
    label: str
    certified: bool
    poles: list
    grid_check: GridCheck
    path: Path
    applied: Path | None


def default_certificate(system) -> str:
    """``"sampled"`` when the system's HSI is the physical device (``scheme = "zoh"``: the force
    held by the DAC), else ``"continuous"``."""
    devices = [c for c in system.components.values() if c.builtin == "HSI"]
    return "sampled" if devices and all(c.choice("scheme") == "zoh" for c in devices) else "continuous"


def optimize(config, overrides=(), out=None, options: Options = Options()):
    """Minimise ``J`` over the design set of ``options`` (defaults: the config's ``[optimize]``),
    under its certificate; write ``optimum_<set>.json`` (``optimum_<set>_sampled.json`` under the
    sampled certificate), ``optimum.json`` (a copy of the latest), the Bode plot (the family also
    ``optimum_family.png``) and with ``options.apply`` a copy of the config with the optimum.

    Returns
    -------
    (Problem, ClassDesign or FamilyDesign or SampledDesign)
        The problem as set up and what was found and written.

    Raises
    ------
    ConfigError
        For a config that cannot be optimised, a design set its certificate has no search for,
        or (sampled) a set without a certified member.
    """
    problem = load_problem(config, overrides, out, options)
    cls = problem.settings["class"]
    if (options.certify or default_certificate(problem.system)) == "sampled":
        margin = MARGIN if options.margin is None else options.margin
        return problem, optimize_sampled(problem, margin, options.apply)
    if cls == "free":
        raise problem.doc.error("--class free is a design set of the sampled certificate only.", "optimize.class",
                                "add --certify sampled, or choose an eq. (4) class, family or wave.")
    if cls in DESIGNS:  # the certified family / wave variables: no swarm
        return problem, _family_design(problem, options.apply)
    return problem, _class_design(problem, options.apply)


def _class_design(problem: Problem, apply: bool) -> ClassDesign:
    """An eq. (4) class: the certified optimum, the swarm beside it."""
    from ..analysis.plot import bode

    case, settings = problem.case, problem.settings
    common = dict(env=case.env, T=case.T, cls=settings["class"], bounds=settings["bounds"],
                  b_max=settings["b_max"], grid=case.grid, supply=problem.supply)
    best = certified_optimum(**common)
    found = swarm_optimum(**common, seed=settings["seed"], swarm=settings["swarm"],
                          iterations=settings["iterations"], restarts=settings["restarts"])
    gap = found.J / best.J - 1.0 if best.J > 0 else found.J
    poles = poles_in_band(best.M, case.env, case.grid, case.T)
    test = stability_test(problem.indices.env, problem.indices.left)
    out_dir = problem.output_dir()
    check = grid_check(best.M, case)
    lmi, left = problem.indices.lmi, problem.indices.left
    result = {"config": str(problem.config), **best.to_dict(), "poles_in_band": poles,
              "grid_check": check.to_dict(), "stable": bool(test.stable),
              "stability": {"margins": list(test.margins), "verdict": test.verdict,
                            "delta_e_lmi": lmi.delta, "eps_e_lmi": lmi.eps, "delta_l": left.delta, "eps_l": left.eps},
              "swarm": {**found.to_dict(), "seed": settings["seed"], "swarm": settings["swarm"],
                        "iterations": settings["iterations"], "restarts": settings["restarts"],
                        "gap": gap, "certified": bool(gap <= SWARM_GAP)}}
    path = write_optimum(out_dir, best.cls, result)
    lo, hi = case.grid.band()
    bode(out_dir / "optimum_bode.png", best.M, case.env, case.T, lo, hi,
         title=f"{Path(problem.config).name}: optimal {best.cls}/{best.bounds} B, J = {best.J:.4g}")
    applied = problem.apply(design_values(best.B, best.theta)) if apply else None
    return ClassDesign(best, found, gap, poles, check, path, applied)


def _family_design(problem: Problem, apply: bool) -> FamilyDesign:
    """The certified family (``J*(c)`` over ``0 <= c <= delta_e``) or wave variables."""
    from ..analysis.plot import bode, plot_family_curve

    case, settings, doc = problem.case, problem.settings, problem.doc
    env_idx, left_idx, lmi = problem.indices.env, problem.indices.left, problem.indices.lmi
    supply = problem.supply
    name = Path(problem.config).name
    out_dir = problem.output_dir()
    family = settings["class"] == "family"
    if family:
        try:
            best = family_optimum(case.env, case.T, settings["bounds"], settings["b_max"], case.grid, supply)
        except ValueError as exc:
            raise doc.error(f"{exc}.", "components.environment",
                            "the certified family needs delta_e >= 0; use --class wave or an eq. (4) class "
                            "(diagonal, symmetric, full).") from None
        design_supply, certified = best.design_supply, True
        label = f"family/{best.bounds}"
    else:
        best = wave_optimum(case.env, case.T, case.grid, supply)
        design_supply, certified = (0.0, 0.0), best.certified
        label = "wave"
    test = stability_test(Indices(*design_supply), left_idx)
    poles = poles_in_band(best.M, case.env, case.grid, case.T)
    check = grid_check(best.M, case)
    result = {"config": str(problem.config), **best.to_dict(), "poles_in_band": poles,
              "grid_check": check.to_dict(), "stable": bool(certified and test.stable),
              "stability": {"margins": list(test.margins), "verdict": test.verdict if certified else "not certified",
                            "design_supply": list(design_supply),
                            "test": "eps_l + delta' > 0 and eps' + delta_l > 0 (Section 2.1, the design's supply)",
                            "delta_e_lmi": lmi.delta, "eps_e_lmi": lmi.eps, "delta_l": left_idx.delta,
                            "eps_l": left_idx.eps},
              "swarm": None}
    path = write_optimum(out_dir, settings["class"], result)
    lo, hi = case.grid.band()
    bode(out_dir / "optimum_bode.png", best.M, case.env, case.T, lo, hi,
         title=f"{name}: optimal {label}, J = {best.J:.4g}")
    if family:
        dense = family_curve(case.env, case.T, np.linspace(0.0, env_idx.delta, 41), best.bounds, case.grid,
                             supply) if env_idx.delta > 0 else None
        plot_family_curve(out_dir / "optimum_family.png", best.curve, env_idx.delta, best, dense=dense,
                          title=f"{name}: certified family ({best.bounds} B), J*(c), T = {case.T * 1e3:g} ms")
    applied = None
    if apply:
        b = best.b if not family else (best.beta if best.c == 0 else None)
        # wave variables in their natural form (mode = "wave", b)
        values = {"mode": "wave", "b": float(b)} if b else design_values(best.B, best.theta)
        applied = problem.apply(values)
    return FamilyDesign(best, label, certified, poles, check, path, applied)

