"""The stability map: where each recommended design is stable on the loop as it is sampled.

For a system config and each design the product recommends (:data:`DESIGNS`: the config's own
``M`` as it runs, the eq. (4) optimum of ``[optimize] class``, the certified family's optimum,
wave variables with the ``J``-optimal ``b``), the spectral radius ``rho`` of the sampled loop
(:func:`orchestrator.analysis.sampled.sampled_loop`, the exact linear model of the
co-simulation, drift modes set apart) over two planes:

* (round-trip delay ``N`` in steps, loop rate ``1/h``), at the config's device;
* (round-trip delay ``N``, device mass ``m_d`` of the ``hsi`` instance), at the config's rate.

A round trip of ``N`` steps is ``T1 = floor(N/2) h``, ``T2 = N h - T1`` (whole steps: the
channel is ``z^-N`` whatever the split). Beside each row the sampled certificate
(:func:`orchestrator.analysis.certificate.certify`, every ``N >= 0`` at once) is evaluated, so
the map is also a check of it: a certified row with a point ``rho >= 1`` is reported as a
contradiction. ``rho`` within its rounding bound of 1
(:meth:`~orchestrator.analysis.sampled.SampledLoop.spectral_radius_near`) is "undecided".

The cost is the eigenvalue problems (``N`` + about 10 states each): the default grids are coarse
(:data:`DELAYS`, :data:`RATES`, :data:`MASSES`, a few seconds); ``telecosim stability`` refines them.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .analysis.certificate import CertificateError, certify, sides
from .analysis.blocks import _scattering_matrix
from .analysis.sampled import NotLinear, sampled_loop
from .case import analysis_case
from .config import ConfigError, Document
from .optimization.sampled import NoSampledDesign, sampled_optimum
from .optimization import design_overrides, design_values
from .system import System, load_system, show_warnings

#: Default round-trip delays (steps): every one up to 7 (the shortest delays fail first on a
#: sampled device), then about log-spaced to 200.
DELAYS = (1, 2, 3, 4, 5, 6, 7, 10, 14, 20, 30, 50, 70, 100, 140, 200)
#: Default loop rates (Hz) and device masses (kg).
RATES = (250.0, 500.0, 1000.0, 2500.0, 5000.0, 10000.0)
MASSES = (0.05, 0.1, 0.2, 0.5, 1.0, 2.0)
#: Limits of a map: the largest delay (a sampled loop of ~N states: 1000 take ~1 s each) and the
#: most points per plane.
MAX_DELAY_STEPS, MAX_POINTS = 1000, 20000
#: The designs of a map: ``name -> label``.
DESIGNS = {"config": "the config's M, as it runs", "optimum": "eq. (4) optimum of [optimize] class",
           "family": "certified family optimum", "wave_optimum": "wave variables, J-optimal b",
           "sampled": "[optimize] class under the sampled certificate", "free": "free M under the sampled certificate"}
#: BLAS threads for the eigenvalue problems (a few hundred states: 1 thread is 1.3 to 3 times
#: faster than 2 on the 2-core machine under load, as for telecosim compare).
BLAS_THREADS = 1


@dataclass(frozen=True)
class Point:
    """``rho`` of one loop and whether ``rho < 1`` is established (``error``: its rounding bound)."""

    rho: float
    error: float

    @property
    def verdict(self) -> str:
        if self.rho + self.error < 1.0:
            return "stable"
        return "unstable" if self.rho - self.error > 1.0 else "undecided"


@dataclass
class Plane:
    """``rho`` over (delay, ``axis``): ``points[i][j]`` at ``delays[i]``, ``values[j]`` (a rate in
    Hz or a mass in kg), the step ``steps[j]`` (s) and the certificate of each column."""

    axis: str
    values: tuple
    delays: tuple
    points: list
    certificates: list
    steps: tuple

    def growth(self) -> np.ndarray:
        """``ln(rho) / h`` (1/s): the slowest mode's growth rate."""
        return np.log(np.maximum(self.rho(), 1e-300)) / np.array(self.steps)[None, :]

    def rho(self) -> np.ndarray:
        return np.array([[p.rho for p in row] for row in self.points])

    def to_dict(self) -> dict:
        return {"axis": self.axis, "values": list(self.values), "delays": list(self.delays),
                "steps": list(self.steps), "rho": self.rho().tolist(),
                "growth_per_s": self.growth().tolist(), "error": [[p.error for p in row] for row in self.points],
                "verdict": [[p.verdict for p in row] for row in self.points],
                "certificate": [c.to_dict() for c in self.certificates]}


@dataclass
class DesignMap:
    """One design's map: its ``M``, the certificate at the config's rate and device, the planes."""

    name: str
    label: str
    M: np.ndarray
    certificate: object
    planes: list
    overrides: tuple

    def worst(self) -> dict:
        """The largest ``rho`` of the planes and where."""
        best = None
        for plane in self.planes:
            rho = plane.rho()
            i, j = np.unravel_index(int(np.argmax(rho)), rho.shape)
            if best is None or rho[i, j] > best["rho"]:
                best = {"rho": float(rho[i, j]), "delay_steps": int(plane.delays[i]), plane.axis: plane.values[j],
                        "plane": plane.axis, "verdict": plane.points[i][j].verdict}
        return best

    def failures(self) -> list:
        """Per column with an unstable point: ``{axis, value, first delay, count}``."""
        out = []
        for plane in self.planes:
            for j, value in enumerate(plane.values):
                bad = [d for i, d in enumerate(plane.delays) if plane.points[i][j].verdict == "unstable"]
                if bad:
                    out.append({"plane": plane.axis, "value": value, "first_delay_steps": bad[0],
                                "unstable_delays": len(bad), "delays": len(plane.delays)})
        return out

    def contradictions(self) -> list:
        """Columns the certificate accepts that have a point with ``rho >= 1`` (none, if the
        certificate is right)."""
        return [{"plane": p.axis, "value": v, "rho": float(max(row[j].rho for row in p.points))}
                for p in self.planes for j, v in enumerate(p.values)
                if p.certificates[j].certified and any(row[j].verdict != "stable" for row in p.points)]

    def to_dict(self) -> dict:
        return {"name": self.name, "label": self.label, "M": self.M.tolist(), "overrides": list(self.overrides),
                "certificate": self.certificate.to_dict(), "worst": self.worst(), "failures": self.failures(),
                "contradictions": self.contradictions(), "planes": [p.to_dict() for p in self.planes]}


@dataclass
class StabilityMap:
    """The maps of every design of a config."""

    config: str
    h: float
    m_d: float
    scheme: str
    designs: list
    notes: list = field(default_factory=list)
    seconds: float = 0.0

    def to_dict(self) -> dict:
        return {"config": self.config, "step": self.h, "rate_hz": 1.0 / self.h, "m_d": self.m_d,
                "hsi_scheme": self.scheme, "notes": self.notes, "seconds": self.seconds,
                "round_trip": "N steps: T1 = floor(N/2) h, T2 = N h - T1",
                "designs": [d.to_dict() for d in self.designs]}


def variant(system: System, steps: int | None = None, h: float | None = None,
            m_d: float | None = None) -> System:
    """The validated ``system`` with a round trip of ``steps`` whole steps, the step ``h`` and the
    device mass ``m_d`` (each unchanged when None)."""
    h = float(system.step) if h is None else float(h)
    components = dict(system.components)
    if steps is not None:
        channel = components["channel"]
        T1 = (steps // 2) * h
        components["channel"] = dataclasses.replace(channel, values={**channel.values, "T1": T1,
                                                                      "T2": steps * h - T1})
    if m_d is not None:
        hsi = components["hsi"]
        components["hsi"] = dataclasses.replace(hsi, values={**hsi.values, "m_d": float(m_d)})
    return dataclasses.replace(system, components=components, step=h)


def point(system: System) -> Point:
    """``rho`` of the sampled loop (drift set apart) and its rounding bound near 1."""
    return Point(*sampled_loop(system).spectral_radius_near())


def _plane(system: System, M, axis: str, values, delays) -> Plane:
    points, certificates, steps = [[None] * len(values) for _ in delays], [], []
    for j, value in enumerate(values):
        at = variant(system, h=1.0 / value) if axis == "rate_hz" else variant(system, m_d=value)
        certificates.append(certify(M, sides(at)))
        steps.append(float(at.step))
        for i, N in enumerate(delays):
            points[i][j] = point(variant(at, steps=N))
    return Plane(axis, tuple(values), tuple(delays), points, certificates, tuple(steps))


def _designs(system: System, notes: list) -> list:
    """``(name, overrides)`` of :data:`DESIGNS` for the config (the family left out, with a
    note, when ``delta_e < 0``)."""
    case, Pe, prepared = analysis_case(system)
    optimum = case.optimum()
    out = [("config", ()), ("optimum", tuple(design_overrides(design_values(optimum.B, optimum.theta))))]
    try:
        family = case.family_optimum()
        out.append(("family", tuple(design_overrides(design_values(family.B, family.theta)))))
    except ValueError as exc:
        notes.append(f"no certified family: {exc}")
    b = case.wave_optimum().b
    out.append(("wave_optimum", tuple(design_overrides({"mode": "wave", "b": float(b)}))))
    try:  # the designs of --certify sampled, for the config's own loop
        cut = sides(system)
        supply = (-float(Pe[0, 0]), -float(Pe[1, 1]))
        opt = case.optimize
        for name, cls in (("sampled", opt["class"]), ("free", "free")):
            try:
                found = sampled_optimum(cls, cut, prepared, supply, opt["bounds"], opt["b_max"])
                out.append((name, tuple(design_overrides(found.values))))
            except NoSampledDesign as exc:
                notes.append(f"no {name} design: {exc}")
    except (CertificateError, NotLinear) as exc:
        notes.append(f"no sampled designs: {exc}")
    return out


def check_axes(delays, rates, masses) -> None:
    """Refuse grids the map cannot use (:class:`ConfigError` naming the option and the fix)."""
    for option, values, what in (("--delays", delays, "whole steps 1..%d" % MAX_DELAY_STEPS),
                                 ("--rates", rates, "rates in Hz > 0"), ("--masses", masses, "masses in kg > 0")):
        if not len(values):
            raise ConfigError("is empty.", None, option, None, f"give at least one value ({what}).")
        if not all(isinstance(v, (int, float)) and math.isfinite(v) and v > 0 for v in values):
            raise ConfigError(f"has a value that is not finite and > 0: {list(values)}.", None, option, None,
                              f"give {what}.")
    if any(int(d) != d or d > MAX_DELAY_STEPS for d in delays):
        raise ConfigError(f"must be whole numbers of steps from 1 to {MAX_DELAY_STEPS}, got {list(delays)}.",
                          None, "--delays", None, "give e.g. --delays 1:200 or --delays 1,5,20,200.")
    for option, values in (("--rates", rates), ("--masses", masses)):
        if len(delays) * len(values) > MAX_POINTS:
            raise ConfigError(f"x --delays is {len(delays) * len(values)} points, above {MAX_POINTS}.", None,
                              option, None, "use fewer delays or values.")


def _check_loop(doc: Document, system: System) -> None:
    """The map needs a DelayChannel (or TdpaChannel) ``channel`` and an HSI ``hsi``."""
    for name, fmus in (("channel", ("DelayChannel", "TdpaChannel")), ("hsi", ("HSI",))):
        comp = system.components.get(name)
        if comp is None or comp.builtin not in fmus:
            raise doc.error(f"the stability map needs a {' or '.join(fmus)} instance `{name}`.",
                            f"components.{name}", f"add [components.{name}] with fmu = \"{fmus[0]}\".")


def stability_map(doc: Document, delays=DELAYS, rates=RATES, masses=MASSES, designs=None) -> StabilityMap:
    """The map of each design of :data:`DESIGNS` (or of ``designs``, names of it) for ``doc``.

    Raises
    ------
    ConfigError
        For a config that is no analysis case, a loop the sampled model cannot represent or
        cut at its scattering blocks, or a bad grid (:func:`check_axes`).
    """
    from threadpoolctl import threadpool_limits

    check_axes(delays, rates, masses)
    start = time.perf_counter()
    base = load_system(doc)
    show_warnings(base.warnings)
    _check_loop(doc, base)
    notes = []
    scheme = base.components["hsi"].choice("scheme")
    if scheme == "trapezoid":
        notes.append('hsi.scheme = "trapezoid" is the implicit idealisation no device has; the physical '
                     'device is --set components.hsi.scheme="zoh" (docs/components.md)')
    chosen = [(n, o) for n, o in _designs(base, notes) if designs is None or n in designs]
    out = StabilityMap(str(doc.path or "<config>"), float(base.step), float(base.components["hsi"].value("m_d")),
                       scheme, [], notes)
    with threadpool_limits(BLAS_THREADS):
        for name, overrides in chosen:
            system = load_system(doc, overrides)
            try:
                M = _scattering_matrix(system.components["scattering_l"])
                certificate = certify(M, sides(system))
                planes = [_plane(system, M, "rate_hz", rates, delays), _plane(system, M, "m_d", masses, delays)]
            except (NotLinear, CertificateError) as exc:
                raise doc.error(f"the sampled model cannot map this loop ({exc}).", "components",
                                "use the shipped components with a DelayChannel between one "
                                "ScatteringLeft/ScatteringRight pair (no jitter or packet loss).") from None
            out.designs.append(DesignMap(name, DESIGNS[name], M, certificate, planes, overrides))
    out.seconds = time.perf_counter() - start
    return out


def plot(path, design: DesignMap, title: str = ""):
    """PNG of a design's two planes: the growth rate ``ln(rho) / h`` (1/s, symmetric-log colours,
    red grows) with the boundary ``rho = 1`` drawn, columns the certificate accepts marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import SymLogNorm

    from .analysis.plot import _save

    fig, axes = plt.subplots(1, len(design.planes), figsize=(5.2 * len(design.planes), 4.2))
    for ax, plane in zip(np.atleast_1d(axes), design.planes):
        rho, growth = plane.rho(), plane.growth()
        limit = max(float(np.max(np.abs(growth))), 1e-3)
        x, y = np.array(plane.delays, float), np.array(plane.values, float)
        mesh = ax.pcolormesh(x, y, growth.T, shading="nearest", cmap="RdBu_r",
                             norm=SymLogNorm(linthresh=1e-2, vmin=-limit, vmax=limit))
        if rho.min() < 1.0 < rho.max() and len(x) > 1 and len(y) > 1:
            ax.contour(x, y, rho.T, levels=[1.0], colors="k", linewidths=1.5)
        for j, c in enumerate(plane.certificates):
            ax.plot([x[0]], [y[j]], "o" if c.certified else "x", color="k", ms=5, clip_on=False)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("round-trip delay N (steps); o certified, x refused")
        ax.set_ylabel("loop rate (Hz)" if plane.axis == "rate_hz" else "device mass m_d (kg)")
        fig.colorbar(mesh, ax=ax, label="growth ln(rho)/h (1/s); black: rho = 1")
    np.atleast_1d(axes)[0].set_title(title or design.label, fontsize=9)
    return _save(fig, path)


def write(directory: Path, result: StabilityMap, name: str, plots: bool = True) -> list:
    """``stability.json`` of ``result`` and (with ``plots``) ``stability_<design>.png`` of each
    design (titled ``<name>: <label>``, ``name`` the config's file name) into ``directory``;
    returns the files written."""
    files = [Path(directory) / "stability.json"]
    files[0].write_text(json.dumps(result.to_dict(), indent=2) + "\n")
    if plots:
        files += [plot(Path(directory) / f"stability_{d.name}.png", d, f"{name}: {d.label}")
                  for d in result.designs]
    return files


def _where(failure: dict) -> str:
    unit = "Hz" if failure["plane"] == "rate_hz" else "kg"
    return (f"{failure['value']:g} {unit}: N >= {failure['first_delay_steps']} "
            f"({failure['unstable_delays']}/{failure['delays']})")


def table(result: StabilityMap) -> str:
    """The console table: per design, the certificate at the config's rate and device (margin,
    where tightest), the worst ``rho`` of the maps and where, and where it is unstable."""
    lines = ["| design | certified | margin | tightest (Hz) | worst rho | at | unstable at (first N, count) |",
             "|---|---|---|---|---|---|---|"]
    for d in result.designs:
        c, w = d.certificate, d.worst()
        at = f"N = {w['delay_steps']}, " + (f"{w['rate_hz']:g} Hz" if w["plane"] == "rate_hz" else f"m_d = {w['m_d']:g} kg")
        where = "; ".join(_where(f) for f in d.failures()) or "nowhere on the map"
        lines.append(f"| {d.name} | {'yes' if c.certified else 'no'} | {c.margin:.4g} | "
                     f"{c.frequency / (2 * math.pi):.4g} | {w['rho']:.7f} | {at} | {where} |")
        if d.contradictions():
            lines.append(f"| {d.name} | CERTIFIED BUT UNSTABLE: {d.contradictions()} |")
    return "\n".join(lines)
