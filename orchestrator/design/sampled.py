"""The optimum of a design set under the sampled certificate (``telecosim optimize --certify
sampled``, docs/analysis.md section 9), and what would let a set pass when none of it does."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..analysis.certificate import CertificateError, NotLinear, Sides, sides
from ..config import ConfigError
from ..optimization.sampled import NoSampledDesign, SampledOptimum, sampled_optimum
from ..system import load_system
from .inputs import Problem
from .records import write_optimum


@dataclass(frozen=True)
class SampledDesign:
    """What :func:`optimize_sampled` found and wrote.

    Attributes
    ----------
    best : SampledOptimum
    cut : Sides
        The loop cut at its scattering blocks (its step ``h`` and round-trip ``delay_steps``).
    path : Path
        ``optimum_<class>_sampled.json``.
    applied : Path or None
        The config with the optimum (``--apply``).
    """

    best: SampledOptimum
    cut: Sides
    path: Path
    applied: Path | None


def optimize_sampled(problem: Problem, margin: float, apply: bool = False) -> SampledDesign:
    """The smallest ``J`` of the problem's design set that the sampled certificate accepts with
    ``margin`` (:func:`orchestrator.optimization.sampled.sampled_optimum`); writes the optimum's
    record and, with ``apply``, a runnable copy of the config.

    Raises
    ------
    ConfigError
        When the loop cannot be cut at its scattering blocks, or no member passes (the fix names
        the changes of the loop under which one would: :func:`what_would_pass`).
    """
    doc, settings = problem.doc, problem.settings
    cls = settings["class"]
    out_dir = problem.output_dir()
    try:
        cut = sides(problem.system)
    except (CertificateError, NotLinear) as exc:
        raise doc.error(f"the sampled certificate cannot cut this loop at its scattering blocks ({exc}).",
                        "components", "use --certify continuous, or a loop of shipped linear components "
                        "(one ScatteringLeft, a DelayChannel, one ScatteringRight).") from None
    try:
        best = sampled_optimum(cls, cut, problem.prepared, problem.supply, settings["bounds"],
                               settings["b_max"], margin)
    except NoSampledDesign as exc:
        would = what_would_pass(problem, margin)
        fix = ("one of these passes: " + "; ".join(would)) if would else (
            "no faster rate (to 10x), device damping (to 50x), heavier handle (to 10x) or velocity "
            "filter alone helps: try --class free or a smaller --margin")
        raise doc.error(f"{exc} (margin >= {margin:g}, {cut.delay_steps} steps round trip at "
                        f"{1 / cut.h:g} Hz).", "optimize.class", fix) from None
    result = {"config": str(problem.config), **best.to_dict(), "margin_required": margin, "h": cut.h,
              "delay_steps": cut.delay_steps, "supply": list(problem.supply)}
    path = write_optimum(out_dir, f"{cls}_sampled", result)
    applied = problem.apply(best.values) if apply else None
    return SampledDesign(best, cut, path, applied)


def what_would_pass(problem: Problem, margin: float) -> list:
    """Changes of the loop under which the design set has a sampled-certified member: a faster
    rate, a more damped or heavier device, a filtered velocity estimate (each alone), in words."""
    settings = problem.settings
    base = problem.system
    hsi = next(c for c in base.components.values() if c.builtin == "HSI")
    trials = [(f"simulation.step = {base.step / f:g} ({f:g}x the rate)", [f"simulation.step={base.step / f!r}"])
              for f in (2, 4, 10)]
    trials += [(f"{hsi.key}.b_d = {float(hsi.value('b_d')) * f:g} N s/m (device damping x{f:g})",
                [f"{hsi.key}.b_d={float(hsi.value('b_d')) * f!r}"]) for f in (2, 5, 10, 50)]
    trials += [(f"{hsi.key}.m_d = {float(hsi.value('m_d')) * f:g} kg (a handle {f:g}x as heavy: the held "
                "force's shortage of passivity shrinks with the mass it drives)",
                [f"{hsi.key}.m_d={float(hsi.value('m_d')) * f!r}"]) for f in (2, 5, 10)]
    trials += [(f"{hsi.key}.velocity = \"filtered\", f_c = {fc:g} Hz (the velocity estimate low-passed)",
                [f'{hsi.key}.velocity="filtered"', f"{hsi.key}.f_c={fc!r}"]) for fc in (50.0, 200.0)]
    found = []
    for text, extra in trials:
        try:
            sampled_optimum(settings["class"], sides(load_system(base, extra)),
                            problem.prepared, problem.supply, settings["bounds"], settings["b_max"], margin)
        except (NoSampledDesign, ValueError, ConfigError):  # not certified, or a change the loop refuses
            continue
        found.append(text)
    return found
