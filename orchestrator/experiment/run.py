"""Run an experiment: every design through stability, record and identification, then the outputs.

Per design (:func:`run_design`): apply the recipe (:mod:`.designs`), validate the loop, its
sampled model and stability (:mod:`.stability`); an unstable design stops there, with the
reason. A stable one is co-simulated for the warm-up and the record, and the record is
identified (:mod:`.identification`) and compared with the sampled loop's exact FRF and with
the continuous eq. (7). :func:`run_experiment` does that for every design (a progress bar over
them) and writes ``experiment.json``, the tables and the plots (:mod:`.report`, :mod:`.plots`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..analysis.sampled import NotLinear, sampled_loop
from ..case import analysis_case
from ..simulation import simulate
from ..system import load_system
from ..timing import Stopwatch
from .design_run import DesignRun
from .designs import Applied, apply, continuous_model
from .identification import Identification, identify_record
from .stability import Stability, assess

#: What a design's run records.
SIGNALS = ("hsi.x_m", "hsi.xdot_m", "hsi.f_m", "hsi.f_h", "hsi.f_sensor")
#: An identified FRF further than this (relative) from the sampled loop's exact one still holds
#: start-up transient: a warning.
TRANSIENT_TOL = 1e-6


@dataclass
class DesignResult:
    """One design's outcome.

    Attributes
    ----------
    design : Design
    applied : Applied
    stability : Stability
    identification : Identification or None
        None when skipped.
    skipped : str or None
        Why the identification was skipped.
    checks : dict or None
        The identified FRF against the sampled loop's exact FRF (``vs_sampled``, max relative
        difference) and against the continuous model (``vs_continuous``: max relative
        magnitude error and max phase error in deg).
    record : dict or None
        ``time``, ``x_m``, ``xdot_m``, ``force`` over the whole run (for the plots).
    timings : dict
        Seconds per stage (``design``, ``stability``, ``record``, ``identify``).
    warnings : list of str
        What makes the identification doubtful: no stability verdict, or a record whose FRF
        still holds start-up transient (``vs_sampled > TRANSIENT_TOL``).
    """

    design: object
    applied: Applied
    stability: Stability
    identification: Identification | None = None
    skipped: str | None = None
    checks: dict | None = None
    record: dict | None = None
    timings: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.design.name


@dataclass
class Report:
    """An experiment's outcome.

    Attributes
    ----------
    experiment : Experiment
    case : orchestrator.case.Case
    results : list of DesignResult
    files : list of Path
        What was written.
    timings : dict
        Seconds: ``setup``, ``designs`` (sum), ``report``, ``plots``, ``total``.
    """

    experiment: object
    case: object
    results: list
    files: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)


def _checks(experiment, applied, case, loop, ident) -> dict:
    s = 1j * ident.w
    model = continuous_model(experiment, applied, case, s)
    ratio = ident.Z / model
    out = {"vs_continuous": {"magnitude": float(np.max(np.abs(np.abs(ratio) - 1))),
                             "phase_deg": float(np.max(np.abs(np.angle(ratio, deg=True))))},
           "vs_sampled": None}
    if loop is not None:
        exact = (loop.frequency_response("human.x_d", experiment.force_signal, ident.w)
                 / loop.frequency_response("human.x_d", "hsi.xdot_m", ident.w))
        out["vs_sampled"] = float(np.max(np.abs(ident.Z / exact - 1)))
    return out


def run_design(experiment, design, case, supply, prepared, engine: str = "auto") -> DesignResult:
    """Apply, assess, record and identify one design (module docstring).

    Raises
    ------
    ConfigError
        When the recipe cannot be applied (e.g. a singular ``B``) or the design's loop is not
        a valid system.
    """
    settings, h = experiment.settings, experiment.h
    watch = Stopwatch()
    with watch("design"):
        applied = apply(experiment.doc, experiment.system, design, case, supply, prepared)
        stop = experiment.system.start + settings["warmup"] + settings["record"]
        record = ",".join(f'"{name}"' for name in SIGNALS)
        doc = applied.doc.with_overrides([f"simulation.stop={stop!r}", f"record.signals=[{record}]"])
        system = load_system(doc)
    with watch("stability"):
        try:
            loop, why = sampled_loop(system), None
        except NotLinear as exc:
            loop, why = None, str(exc)
        stability = assess(system, loop, why, settings, engine)
    result = DesignResult(design, applied, stability, timings=watch.seconds)
    if stability.stable is False:
        result.skipped = f"not identified: {stability.verdict}"
        return result
    with watch("record"):
        run = simulate(system, engine=engine, build=False, raise_errors=False, warn=False)
    if run.error is not None:
        result.skipped = f"not identified: the record failed ({run.summary['error']})"
        return result
    force = run[experiment.force_signal]
    result.record = {"time": run.times, "x_m": run["hsi.x_m"], "xdot_m": run["hsi.xdot_m"],
                     "force": force}
    with watch("identify"):
        first = int(round(settings["warmup"] / h))
        part = slice(first, first + int(round(settings["record"] / h)))
        result.identification = identify_record(run["hsi.x_m"][part], run["hsi.xdot_m"][part],
                                                force[part], h, experiment.excitation,
                                                settings["n_starts"], settings["seed"])
        result.checks = _checks(experiment, applied, case, loop, result.identification)
    if stability.stable is None:
        result.warnings.append("identified without a stability verdict")
    deviation = result.checks["vs_sampled"]
    if deviation is not None and deviation > TRANSIENT_TOL:
        result.warnings.append(
            f"the FRF is {deviation:.2g} (relative) from the sampled loop's exact FRF: start-up "
            f"transient is left after the {settings['warmup']:g} s warm-up (rho^(warmup/h) = "
            f"{stability.transient:.2g}); lengthen experiment.warmup")
    return result


def run_experiment(experiment, out=None, *, progress: bool | None = None, plots: bool = True,
                   engine: str = "auto") -> Report:
    """Run every design of an experiment and write the outputs.

    Parameters
    ----------
    experiment : Experiment
        From :func:`~orchestrator.experiment.definition.load_experiment`.
    out : str or Path, optional
        Output directory (default: ``[output] dir``, else ``out/<config name>``).
    progress : bool, optional
        A progress bar over the designs (default: when stderr is a terminal).
    plots : bool
        Write ``bode.png`` and ``traces.png``.
    engine : str
        The co-simulation engine (``auto``, ``compiled``, ``python``).

    Returns
    -------
    Report
    """
    from . import plots as _plots
    from . import report as _report

    run = DesignRun(experiment.doc, out, [experiment.system], len(experiment.designs),
                    progress=progress)
    case, supply, prepared = analysis_case(experiment.system)
    run.watch.lap("setup")
    results = run.each(experiment.designs,
                       lambda design: run_design(experiment, design, case, supply, prepared, engine),
                       label=lambda design: design.name)
    run.watch.seconds["designs"] = sum(sum(r.timings.values()) for r in results)
    report = Report(experiment, case, results, timings=run.watch.seconds)
    run.write(report, [("report", _report.write)] + ([("plots", _plots.write)] if plots else []))
    return report
