"""Run a comparison: every design in every loop, through every measure, then the outputs.

Per loop and design (:func:`run_design`), in stages whose seconds are kept
(:attr:`DesignResult.timings`): ``apply`` (the recipe, :func:`orchestrator.experiment.designs.apply`,
the optima searched there), ``frequency`` (``J``, ``K_h(0)``, first peak, certificate,
disturbance), ``stability`` (sampled loop at the loop's step, long runs), ``sweep`` (the sampled
loop over the delays), ``energy`` (the two co-simulations). :func:`run_comparison` does that for
every loop and writes ``compare.md``, ``compare.json`` (:mod:`.report`) and one
``bode_<loop>.png`` per loop (:mod:`.plots`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..analysis.dissipativity import ifofp_sweep
from ..config import ConfigError
from ..experiment.design_run import DesignRun
from ..experiment.designs import Applied, apply
from ..timing import Stopwatch
from . import measures
from .definition import DESIGNS, Comparison, Loop, jittered

#: BLAS threads while the loops run: the sweep's eigenvalue problems (a few hundred states) ran
#: 1.3 to 2 times slower with OpenBLAS's 2 threads than with 1 on the 2-core machine at load 0.4,
#: and up to 6 times slower (an 808-state SVD) at load 2 (docs/performance.md, "Comparison").
BLAS_THREADS = 1
#: The stages of a design, whose seconds :attr:`DesignResult.timings` keeps.
STAGES = ("apply", "frequency", "stability", "sweep", "energy")


@dataclass
class DesignResult:
    """One design in one loop.

    Attributes
    ----------
    name : str
        A key of :data:`orchestrator.compare.definition.DESIGNS`.
    applied : Applied
        The design applied to the loop (its config, ``B``, ``M``, ``theta``, ``J``).
    frequency : dict
        ``J``, ``static_stiffness`` (``K_h(0)``, N/m), ``peak`` (``w``, ``value``, ``pole``).
    certificate : dict or None
        The supply it satisfies eq. (4) for and the test of Section 2.1 (any constant delay).
    disturbance : dict or None
        ``peak`` of ``|f_m / d|`` and its ``w``.
    stability : orchestrator.experiment.stability.Stability
        At the loop's own step and delays.
    sweep : list of dict
        The sampled loop over the one-way delays.
    energy : dict
        ``constant``: :func:`~orchestrator.compare.measures.channel_energy` at the constant delay;
        ``jitter``: :func:`~orchestrator.compare.measures.over_seeds` of the jittered runs.
    timings : dict
        Seconds per stage.
    """

    name: str
    applied: Applied
    frequency: dict
    certificate: dict | None
    disturbance: dict | None
    stability: object
    sweep: list
    energy: dict
    timings: dict = field(default_factory=dict)

    @property
    def description(self) -> str:
        return DESIGNS[self.name][0]

    @property
    def switching(self) -> bool:
        """TDPA: a switching design, whose linear measures are those of its idle part."""
        return DESIGNS[self.name][1] == "tdpa"


@dataclass
class LoopResult:
    """One loop: the environment's reference values and every design's result."""

    loop: Loop
    reference: dict
    designs: list
    timings: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.loop.name


@dataclass
class Report:
    """A comparison's outcome: per loop, and the files written (seconds in ``timings``:
    ``loops``, the FMU check and every loop; ``plots``; ``report``; ``total``; per loop and stage
    in :attr:`LoopResult.timings`)."""

    comparison: Comparison
    loops: list
    files: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)


def run_design(comparison: Comparison, loop: Loop, name: str, left, engine: str = "auto") -> DesignResult:
    """Apply design ``name`` to ``loop`` and measure it (module docstring); ``left`` are the
    operator side's IF-OFP indices."""
    settings, watch = comparison.settings, Stopwatch()
    with watch("apply"):
        try:
            applied = apply(loop.doc, loop.system, comparison.recipe(name, loop), loop.case, loop.supply,
                            loop.prepared)
        except ConfigError as exc:  # the design, not the loop's file, is what cannot be applied
            raise comparison.doc.error(f"design {name!r} cannot be applied to loop {loop.name!r}: "
                                       f"{exc.message}", "compare.designs", exc.fix) from None
    with watch("frequency"):
        frequency = measures.frequency(applied, loop, measures.peak_band(loop))
        certificate = measures.certificate(applied, loop, left)
        disturbance = measures.disturbance(applied, loop, certificate and certificate["supply"],
                                           loop.case.grid.band())
    with watch("stability"):
        stability = measures.stability(applied.doc, settings, engine)
    with watch("sweep"):
        sweep = measures.delay_sweep(applied.doc, settings["delays"])
    with watch("energy"):
        energy = {"constant": measures.channel_energy(applied.doc, (), engine),
                  "jitter": measures.over_seeds([measures.channel_energy(applied.doc, jittered(settings, seed), engine)
                                                 for seed in settings["seeds"]], settings["seeds"])}
    return DesignResult(name, applied, frequency, certificate, disturbance, stability, sweep, energy,
                        watch.seconds)


def run_loop(comparison: Comparison, loop: Loop, run: DesignRun, engine: str = "auto") -> LoopResult:
    """Every design of the comparison in one loop (one run of designs over every loop: ``run``)."""
    watch = Stopwatch()
    with watch("setup"):
        reference = measures.environment_reference(loop, measures.peak_band(loop))
        left = ifofp_sweep(*loop.case.left)
        reference.update(delta_l=left.delta, eps_l=left.eps)
    results = run.each(comparison.designs, lambda name: run_design(comparison, loop, name, left, engine),
                       label=lambda name: f"{loop.name}: {name}")
    for stage in STAGES:
        watch.seconds[stage] = sum(r.timings[stage] for r in results)
    return LoopResult(loop, reference, results, watch.seconds)


def run_comparison(comparison: Comparison, out=None, *, progress: bool | None = None, plots: bool = True,
                   engine: str = "auto") -> Report:
    """Run every design in every loop of a comparison and write the outputs.

    Parameters
    ----------
    comparison : Comparison
        From :func:`~orchestrator.compare.definition.load_comparison`.
    out : str or Path, optional
        Output directory (default: the comparison config's ``[output] dir``, else
        ``out/<config name>``).
    progress : bool, optional
        A progress bar over the designs (default: when stderr is a terminal).
    plots : bool
        Write ``bode_<loop>.png``.
    engine : str
        The co-simulation engine (``auto``, ``compiled``, ``python``).

    Returns
    -------
    Report
    """
    from threadpoolctl import threadpool_limits

    from . import plots as _plots
    from . import report as _report

    report = Report(comparison, [])
    run = DesignRun(comparison.doc, out, [loop.system for loop in comparison.loops],
                    len(comparison.loops) * len(comparison.designs), progress=progress,
                    also=("TdpaChannel",) if "tdpa" in comparison.designs else (),
                    timings=report.timings)
    with threadpool_limits(BLAS_THREADS):
        for loop in comparison.loops:
            report.loops.append(run_loop(comparison, loop, run, engine))
    run.watch.lap("loops")
    # (the JSON holds the timings up to the report's own)
    run.write(report, ([("plots", _plots.write)] if plots else []) + [("report", _report.write)])
    return report
