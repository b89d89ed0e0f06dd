"""The Python API of the co-simulation: load a system config, simulate, get the results.

Examples
--------
>>> from orchestrator.simulation import simulate                      # doctest: +SKIP
>>> result = simulate("configs/section5.toml", ["simulation.stop=1.0"])  # doctest: +SKIP
>>> result["scattering_l.f_m"][-1], result.summary["real_time_factor"]   # doctest: +SKIP
>>> frame = result.dataframe()                                      # doctest: +SKIP
"""

from __future__ import annotations

import hashlib
import json
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config import located
from .master_choice import engine_runner
from .plan import FMI2_FATAL, FMUError, Interrupted, LateError, LoopError, SignalError, make_plan
from .system import System, load_system, show_warnings
from . import results as _results


class SimulationError(Exception):
    """A run failed (a fault: an FMU status, a signal out of bounds, a loop that did not
    converge); ``result`` holds the rows computed before the failure."""

    def __init__(self, message: str, result: "Result"):
        super().__init__(message)
        self.result = result


class SimulationInterrupted(KeyboardInterrupt):
    """The run was interrupted (Ctrl-C); ``result`` holds the rows computed before it."""

    def __init__(self, message: str, result: "Result"):
        super().__init__(message)
        self.result = result


@dataclass
class Result(_results.Record):
    """The outcome of :func:`simulate`: the record (recorded signals, energies, the summary) of
    the run of ``system``."""

    system: System | None = None
    error: Exception | None = None
    files: list = field(default_factory=list)

    def __getitem__(self, name: str) -> np.ndarray:
        """A recorded signal (``"instance.variable"``), ``"time"`` or an energy ``"E:<port>"``."""
        if name == "time":
            return self.times
        if name in self.energy:
            return self.energy[name]
        try:
            return self.data[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"{name!r} was not recorded; recorded: {', '.join(self.names)}") from None

    def dataframe(self):
        """A pandas DataFrame indexed by time (units in ``frame.attrs['units']``)."""
        import pandas as pd

        frame = pd.DataFrame(self.data, columns=self.names, index=pd.Index(self.times, name="time"))
        for name, series in self.energy.items():
            frame[name] = series
        frame.attrs["units"] = dict(zip(self.names, self.units)) | {k: "J" for k in self.energy}
        return frame

    def write(self, directory, plots: bool = True) -> list:
        """Write results.csv, results.parquet, summary.json and the plots into ``directory``."""
        self.files = _results.write(Path(directory), self, plots)
        return self.files


def _sha256(path: Path) -> str | None:
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None


def _passive(energy) -> bool | None:
    """``E(t) >= 0`` throughout (to rounding); None without a channel or after divergence."""
    if energy is None or not len(energy) or not np.all(np.isfinite(energy)):
        return None
    return bool(energy.min() >= -1e-9 * max(1.0, np.abs(energy).max()))


def config_hash(system: System) -> str:
    """SHA-256 of the effective config (after overrides), canonical JSON, without its
    ``[checks]`` (assertions about a run, which the run does not read: editing a check's limit
    does not make it another run)."""
    data = {key: value for key, value in system.doc.data.items() if key != "checks"}
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def build_shipped(*systems, also=()) -> None:
    """Build (only where the sources changed) the FMUs of the systems' shipped components, and
    of the shipped components named in ``also`` (one a run puts in itself).

    Raises
    ------
    orchestrator.build.BuildError
        When a component does not compile.
    """
    from .build import build_component

    names = {c.builtin for system in systems for c in system.components.values() if c.builtin}
    for name in sorted(names | set(also)):
        build_component(name)


def simulate(config, overrides=(), *, engine: str = "auto", progress: bool | None = None,
             build: bool = True, raise_errors: bool = True, realtime: bool = False,
             warn: bool = True) -> Result:
    """Load, validate and co-simulate a system config.

    Parameters
    ----------
    config : str, Path, dict, Document or System
        The system config (:func:`orchestrator.system.load_system`; a :class:`System` is used
        as it is).
    overrides : iterable of str
        ``DOTTED.PATH=VALUE`` overrides.
    engine : {"auto", "compiled", "python"}
        Which master runs the plan (both give identical numbers).
    progress : bool, optional
        Progress bar (default: when stderr is a terminal).
    build : bool
        Rebuild the FMUs of named components whose sources changed first.
    raise_errors : bool
        Raise :class:`SimulationError` when the run fails (its ``result`` holds the rows
        computed before the failure); otherwise return the partial result with ``error`` set.
    realtime : bool
        Pace the run to the wall clock as the system's ``[simulation.realtime]`` says
        (:class:`~orchestrator.system.Realtime`; the compiled master only): the values are
        those of an unpaced run, the summary's ``realtime`` holds the lateness.
    warn : bool
        Show the config's and the plan's warnings (``summary["warnings"]``) once, before the
        run, as :class:`~orchestrator.system.ConfigWarning` s; False for a caller that runs a
        config it reports on itself (a check, a study's point, a design of an experiment).

    Returns
    -------
    Result
    """
    system = load_system(config, overrides)
    if build:
        build_shipped(system)
    for signal in _results.energy_signals(system):
        if signal not in system.record:
            system.record.append(signal)
    plan = make_plan(system)
    if warn:  # before the run (a jacobi loop may diverge)
        show_warnings(system.warnings + plan.warnings)
    run, engine_name = engine_runner(engine, realtime)
    began = _time.perf_counter()
    error = None
    try:
        plan.instantiate()
        trace = run(plan, progress, pacing=system.realtime) if realtime else run(plan, progress)
        error = trace.error
    except (FMUError, KeyboardInterrupt) as exc:  # while loading: no rows
        from .master import Trace

        error = exc if isinstance(exc, FMUError) else Interrupted(0, plan.start)
        trace = Trace(plan.times()[:0], np.zeros((0, len(plan.record))), 0.0, error)
        if realtime:  # paced, no point reached
            trace.stats["realtime"] = {"speed": system.realtime.speed, "lateness": np.zeros(0),
                                       "max_lateness": system.realtime.max_lateness,
                                       "overrun": np.zeros(0, dtype=bool)}
    finally:
        fatal = error.instance if getattr(error, "status", None) == FMI2_FATAL else None
        plan.free(fatal=(fatal,) if fatal else ())
    wall = _time.perf_counter() - began
    message = failure_message(system, error) if error is not None else None
    series = _results.energies(system, plan.record_names, trace.times, trace.data)
    steps = max(len(trace.times) - 1, 0)
    simulated = steps * system.step
    summary = {
        "config": str(system.doc.path) if system.doc.path else None,
        "config_sha256": config_hash(system),
        "overrides": sorted(system.doc.overridden),
        "fmus": {c.name: {"fmu": str(c.path), "sha256": _sha256(c.path)}
                 for c in system.components.values()},
        "engine": engine_name,
        "method": system.method,
        "start": system.start, "stop": system.stop, "step": system.step,
        "steps": steps, "planned_steps": system.n_steps,
        "simulated_time_s": simulated,
        "wall_time_s": wall, "stepping_time_s": trace.wall_time,
        "real_time_factor": simulated / trace.wall_time if trace.wall_time > 0 else None,
        "steps_per_second": steps / trace.wall_time if trace.wall_time > 0 else None,
        "loops": trace.stats.get("loops", []),
        "realtime": _results.summary_realtime(trace.stats.get("realtime")),
        "energy_J": _results.summary_energy(series),
        "channel_passive": _passive(series.get("E:channel")),
        "warnings": list(system.warnings) + list(plan.warnings),
        "status": "ok" if error is None else "interrupted" if isinstance(error, Interrupted) else "failed",
        "error": message,
        "failure": error.details() if error is not None else None,
    }
    result = Result(trace.times, plan.record_names, plan.record_units, trace.data, series, summary,
                    system=system, error=error)
    if isinstance(error, Interrupted) and raise_errors:
        raise SimulationInterrupted(message, result)
    if error is not None and raise_errors:
        raise SimulationError(message, result)
    return result


def failure_message(system: System, error: Exception) -> str:
    """A run's failure as one line that names the config file, the line of the instance that
    failed (or of the setting that stopped the run) and a fix, like a config error."""
    doc = system.doc

    def at(key, text, fix=None):
        return located(text, doc.path, key, doc.line_of(key) if key else None, fix)

    if isinstance(error, Interrupted):
        return at(None, f"{error}.")
    if isinstance(error, LoopError):
        return at("simulation", str(error), error.fix)
    if isinstance(error, LateError):
        key = "simulation.realtime.max_lateness"
        return at(key if doc.get(key) is not None else None, f"{error}.",
                  "the machine did not keep this pace: lower simulation.realtime.speed (--speed), "
                  "raise simulation.realtime.max_lateness (--max-lateness), or stop competing "
                  "processes.")
    key = f"components.{error.instance}"
    component = system.components.get(error.instance)
    if isinstance(error, SignalError):
        if error.value == error.value and abs(error.value) != float("inf"):
            fix = ("the interconnection is unstable for these parameters (see E(t) and the "
                   "traces in the results); if signals this large are meant, raise "
                   "simulation.divergence_bound.")
        elif error.causality == "output":
            fix = f"check the parameters and inputs of [{key}] ({component.fmu})."
        else:
            fix = "check the parameters of the loop (a singular or unstable interconnection)."
        return at(key, f"{error}.", fix)
    builtin = component.builtin if component is not None else None
    if error.function.startswith(("loading", "checking", "verifying", "reading")):
        fix = (f"rebuild it with `telecosim build --force {builtin}`." if builtin else
               f"the FMU of [{key}] has no usable binary for linux64: give it one that has.")
    elif error.function == "fmi2Instantiate":
        fix = f"check that the FMU of [{key}] is complete (see its message)."
    elif error.step is None:  # initialisation: a value the FMU refuses
        fix = f"check the values in [{key}] (see the FMU's message)."
    else:
        fix = (f"see the FMU's message; check the values in [{key}] and the inputs it received "
               "(the traces before the failure are in the results).")
    return at(key, f"{error}.", fix)
