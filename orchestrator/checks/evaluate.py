"""Evaluating checks at one point of a config: one measurement per check, and the study task.

A *point* is the config with a check's ``set`` and one value of its ``over`` applied.
:class:`Point` computes what its checks read, each once and only when one of them asks: the
co-simulation (:func:`orchestrator.simulation.simulate`, with the signals the checks read added
to the record), the sampled loop (:func:`orchestrator.analysis.sampled.sampled_loop`) and the
analysis case (:func:`orchestrator.case.load_case`). A config whose checks are all ``stable``
and ``cost`` is therefore never co-simulated (unless a loop is not linear: then ``stable`` runs
its own long co-simulation).

Each measurement is a plain dict (:mod:`.measurement`: JSON-able, so that a study store can
hold it).

:func:`study_task` is the task contract of :mod:`orchestrator.study.tasks`
(``task(config, point, seed, options)``): the points of an ``over`` axis run as a study, on
Dask or in this process.
"""

from __future__ import annotations

import functools
import importlib
import math
import time
import traceback
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ..config import ConfigError, Document
from ..checks_section import (KINDS, Axis, Check, excitation_lines, excitation_source,
                              needed_signals, point_document)
from .measurement import EvaluationError, judged, measurement

#: A radius this close (relative) to its limit is compared with its rounding error bound.
NEAR_LIMIT = 1e-6


# ---------------------------------------------------------------- the point

class Point:
    """One point: its validated system and, on first use, its co-simulation, sampled loop
    and analysis case.

    Parameters
    ----------
    doc : Document
        The config at the point.
    checks : list of Check
        The checks evaluated here (their signals are recorded).
    update_golden : bool
        Golden checks write their reference instead of comparing.
    """

    def __init__(self, doc: Document, checks, update_golden: bool = False):
        from ..system import load_system

        self.doc, self.checks, self.update_golden = doc, list(checks), update_golden
        self.system = load_system(doc)
        self.record = list(self.system.record)  # what the config records (before the checks add)
        self._cache = {}

    @property
    def simulated(self):
        """The co-simulation if one was run, else None."""
        return self._cache.get("run")

    def run(self):
        """The co-simulation of the point (partial when it failed: ``result.error``)."""
        if "run" not in self._cache:
            from ..simulation import simulate

            self.system.record += needed_signals([c for c in self.checks if c.cosim], self.system)
            self._cache["run"] = simulate(self.system, build=False, raise_errors=False,
                                          progress=False, warn=False)
        return self._cache["run"]

    def loop(self):
        """The sampled loop (raises :class:`~orchestrator.analysis.sampled.NotLinear`)."""
        if "loop" not in self._cache:
            from ..analysis.sampled import NotLinear, sampled_loop

            try:
                self._cache["loop"] = sampled_loop(self.system)
            except NotLinear as exc:
                self._cache["loop"] = exc
        if isinstance(self._cache["loop"], Exception):
            raise self._cache["loop"]
        return self._cache["loop"]

    def case(self, nominal: bool = False):
        """The analysis case (``nominal``: without ``[environment_family]``)."""
        key = ("case", nominal)
        if key not in self._cache:
            from ..case import load_case

            doc = self.doc
            if nominal and "environment_family" in doc.data:
                data = {k: v for k, v in doc.data.items() if k != "environment_family"}
                doc = Document(data=data, path=doc.path, text=doc.text, overridden=doc.overridden)
            self._cache[key] = load_case(doc)
        return self._cache[key]


def evaluate(point: Point, checks=None) -> dict:
    """``{check name: measurement}`` of ``checks`` (default: the point's) at the point; never
    raises for a check (an exception is that check's error)."""
    out = {}
    for check in point.checks if checks is None else checks:
        start = time.perf_counter()
        try:
            result = measure_of(check.kind)(check, point)
        except (ConfigError, EvaluationError) as exc:
            result = measurement("error", text="not evaluated", notes=[str(exc)])
        except Exception as exc:  # a bug or a broken FMU: report it, keep the other checks
            result = measurement("error", text="not evaluated",
                                 notes=[f"{type(exc).__name__}: {exc}",
                                        traceback.format_exc(limit=-3)])
        result["seconds"] = time.perf_counter() - start
        out[check.name] = result
    return out


@functools.cache
def measure_of(kind: str):
    """The measurement of a kind, ``function(check, point) -> dict``, as its record names it
    (:attr:`orchestrator.checks_section.Kind.measure`)."""
    module, _, name = KINDS[kind].measure.partition(":")
    return getattr(importlib.import_module(module), name)


def study_task(config, point, seed, options) -> dict:
    """The study task of an ``over`` axis (contract of :mod:`orchestrator.study.tasks`).

    ``options``: ``config`` (the config's path, for relative FMU and reference paths) and
    ``checks`` (the checks, as :func:`check_to_dict` gives them). Output: ``checks``, the
    measurements by check name.
    """
    path = Path(options["config"]) if options.get("config") else None
    checks = [check_from_dict(c) for c in options["checks"]]
    return {"checks": evaluate(Point(Document(data=config, path=path), checks))}


def check_to_dict(check: Check) -> dict:
    """A check as plain data (for a study's task table, which is hashed as JSON)."""
    data = asdict(check)
    if check.axis is not None:
        data["axis"] = {k: list(v) if isinstance(v, tuple) else v for k, v in data["axis"].items()}
    data["assignments"] = list(check.assignments)
    return data


def check_from_dict(data: dict) -> Check:
    axis = data.get("axis")
    return Check(data["name"], data["kind"], data["options"], tuple(data.get("assignments", ())),
                 Axis(axis["name"], tuple(axis["paths"]), tuple(axis["values"]), axis.get("log", False))
                 if axis else None)


# ---------------------------------------------------------------- stable

def _radius_text(rho: float) -> str:
    if abs(rho - 1.0) < 1e-5:
        return f"rho = 1 {'-' if rho < 1 else '+'} {abs(1.0 - rho):.3g}"
    return f"rho = {rho:.6g}"


def measure_stable(check: Check, point: Point) -> dict:
    from ..analysis.sampled import NotLinear

    o, notes = check.options, []
    if o["method"] != "run":
        try:
            loop = point.loop()
        except NotLinear as exc:
            if o["method"] == "sampled":
                raise EvaluationError(f"the sampled loop is not available: {exc} (method = "
                                      "\"auto\" judges such a loop by a long run)") from None
            notes.append(f"no sampled loop ({exc}): judged by the growth over a "
                         f"{o['run_for']:g} s co-simulation instead")
        else:
            return _radius(loop, o, notes)
    return _growth(point, o, notes)


def _radius(loop, o: dict, notes: list) -> dict:
    unstable = o["expect"] == "unstable"
    limit = o["min_radius"] if unstable else o["max_radius"]
    rho, error = loop.spectral_radius_near(limit, NEAR_LIMIT)
    if error:
        notes.append(f"rho is within {NEAR_LIMIT:g} of the limit: rounding error bound of the "
                     f"eigenvalues {error:.2g}")
    slack = (rho - error - limit) if unstable else (limit - rho - error)
    if slack <= 0 and abs(rho - limit) < error:
        notes.append("undecided: rho is closer to the limit than its rounding error, so the "
                     "check cannot establish it")
    notes.append(f"sampled loop: {len(loop.A)} states, the drift eigenvalues at 1 set apart")
    return judged(rho, slack, _radius_text(rho), notes, passed=slack > 0)


def growth_of(result) -> tuple:
    """``(growth, signal)``: the largest ratio over the recorded signals of the peak over the
    last quarter of the run to the peak over the first (inf when a signal is not finite).
    Energies (unit J, e.g. what a passivity controller has removed) are left out: they add up
    in a stable loop too, and a diverging loop shows in its velocities and forces."""
    from ..study.kinds import force_growth

    worst, where = 0.0, None
    for name, unit in zip(result.names, result.units):
        if unit == "J":
            continue
        signal = result[name]
        if not np.all(np.isfinite(signal)):
            return math.inf, name
        g = force_growth(signal)
        if g is not None and g > worst:
            worst, where = g, name
    return worst, where


def _growth(point: Point, o: dict, notes: list) -> dict:
    from ..simulation import simulate

    system = point.system
    steps = max(1, round(o["run_for"] / system.step))
    doc = point_document(point.doc, (), {"simulation.stop": system.start + steps * system.step})
    result = simulate(doc, build=False, raise_errors=False, progress=False, warn=False)
    growth, signal = growth_of(result)
    if result.error is not None:
        from ..plan import SignalError

        # stopped at simulation.divergence_bound, or a NaN or infinity (plan.py, "Faults")
        if isinstance(result.error, SignalError):
            growth = math.inf
        else:
            raise EvaluationError(f"the long run failed: {result.summary['error']}")
        notes.append(f"the run diverged at t = {result.times[-1] if len(result.times) else system.start:g} s")
    if signal is None and not math.isinf(growth):
        raise EvaluationError("no recorded signal moved in the first quarter of the run: growth "
                              "cannot be judged")
    unstable = o["expect"] == "unstable"
    limit = o["min_growth"] if unstable else o["max_growth"]
    slack = (growth - limit) if unstable else (limit - growth)
    text = f"growth = {growth:.3g}" + (f" ({signal})" if signal else "")
    notes.append(f"growth: peak |signal| over the last quarter / over the first quarter of a "
                 f"{steps * system.step:g} s run")
    result = judged(growth, slack, text, notes, passed=slack > 0 if unstable else slack >= 0)
    result["limit"] = f"growth {'>' if unstable else '<='} {limit:g}"
    return result


# ---------------------------------------------------------------- passive, bounded

def _run_failed(result) -> str | None:
    if result.error is None:
        return None
    end = result.times[-1] if len(result.times) else result.system.start
    return f"the run failed at t = {end:g} s: {result.summary['error']}"


def measure_passive(check: Check, point: Point) -> dict:
    o = check.options
    result = point.run()
    name = "E:channel" if o["energy"] == "channel" else f"E:{o['energy']}"
    energy, times = result[name], result.times
    notes = [f"passivity observer {name} = integral of the power into the "
             f"{'channel' if o['energy'] == 'channel' else 'port'}"]
    failed = _run_failed(result)
    if failed:
        notes.append(failed)
    if not len(energy):
        raise EvaluationError(failed or "the run computed no step")
    bad = ~np.isfinite(energy)
    if bad.any():
        t = times[np.argmax(bad)]
        return judged(-math.inf, -math.inf, f"E not finite from t = {t:g} s", notes)
    k = int(np.argmin(energy))
    value = float(energy[k])
    return judged(value, value + o["tol"], f"min E = {value:.3g} J at t = {times[k]:g} s", notes,
                  passed=value + o["tol"] >= 0 and not failed)


def measure_bounded(check: Check, point: Point) -> dict:
    o = check.options
    result = point.run()
    times, signal = result.times, result[o["signal"]]
    t_from = o["t_from"] if o["t_from"] is not None else point.system.start
    keep = times >= t_from - 1e-9 * max(1.0, abs(t_from))
    x = signal[keep]
    notes = []
    failed = _run_failed(result)
    if failed:
        notes.append(failed)
    if not len(x):
        raise EvaluationError(failed or f"no sample at t >= {t_from:g} s")
    unit = "J" if o["signal"].startswith("E:") else (point.system.port(tuple(o["signal"].split(".", 1))).unit or "")
    if not np.all(np.isfinite(x)):
        return judged(math.inf, -math.inf, f"{o['measure']} of {o['signal']} not finite", notes)
    if o["measure"] == "peak":
        k = int(np.argmax(np.abs(x)))
        value, where = float(abs(x[k])), f" at t = {times[keep][k]:g} s"
    elif o["measure"] == "rms":
        value, where = float(np.sqrt(np.mean(x * x))), ""
    else:
        value, where = float(x[-1]), ""
    slack = min(o["max"] - value if o["max"] is not None else math.inf,
                value - o["min"] if o["min"] is not None else math.inf)
    text = f"{o['measure']} {o['signal']} = {value:.4g} {unit}".rstrip() + where
    if t_from > point.system.start:
        notes.append(f"over t >= {t_from:g} s")
    return judged(value, slack, text, notes, passed=slack >= 0 and not failed)


# ---------------------------------------------------------------- transparency, cost

def _environment_impedance(system, w) -> np.ndarray:
    """``Z_e(jw)`` of the instance ``environment`` (its own parameters, no family)."""
    from ..analysis.environment import MODELS, make_environment

    env = system.components["environment"]
    params = {k: env.value(k) for k in MODELS[env.builtin][0]}
    return make_environment(env.builtin, params).response(1j * np.asarray(w))[0]


def _frequencies(check: Check, point: Point) -> np.ndarray:
    o = check.options
    human = excitation_source(point.system)
    if isinstance(o["at"], list):
        return np.array(o["at"])
    if o["at"] == "excitation":
        return np.array(excitation_lines(human))
    lo, hi = o["band"]
    if o["source"] == "eq7":
        return np.logspace(np.log10(lo), np.log10(hi), o["n"])
    lines = [w for w in excitation_lines(human) if lo <= w <= hi]
    if not lines:
        raise EvaluationError(f"no excitation line of the Human in the band {lo:g}..{hi:g} rad/s")
    return np.array(lines)


def _identified(check: Check, point: Point, w: np.ndarray) -> np.ndarray:
    """``Z_h`` from the co-simulation at ``w``, identified as ``telecosim demo`` does: a joint
    least-squares fit at every excited line (or, for a ``multisine_grid`` excitation, the DFT
    over whole periods, :func:`orchestrator.identify.frf`)."""
    from ..identify import frf, samples_per_period
    from ..transparency import estimate_impedance

    o, system = check.options, point.system
    result = point.run()
    failed = _run_failed(result)
    if failed:
        raise EvaluationError(failed)
    t_from = o["t_from"] if o["t_from"] is not None else system.start + 0.5 * (system.stop - system.start)
    times, v, f = result.times, result[o["velocity"]], result[o["force"]]
    human = excitation_source(system)
    lines = np.array(excitation_lines(human)) if human is not None else w
    if human is not None and human.choice("profile") == "multisine_grid":
        period = 1.0 / human.value("df")
        n = samples_per_period(period, system.step)
        count = int(np.sum(times >= t_from - 1e-9)) // n * n
        if not count:
            raise EvaluationError(f"the record after t_from = {t_from:g} s is shorter than one period "
                                  f"of the excitation ({period:g} s)")
        Z = frf(v[-count:], f[-count:], system.step, lines / (2 * np.pi), period)
    else:
        Z = estimate_impedance(times, v, f, lines, t_from)
    index = [int(np.argmin(np.abs(lines - wk))) for wk in w]
    return Z[index]


def measure_transparency(check: Check, point: Point) -> dict:
    o = check.options
    w = _frequencies(check, point)
    notes = []
    if o["source"] == "eq7":
        from ..analysis.impedance import displayed_impedance
        from ..transparency import scattering_matrix_of

        case = point.case(nominal=True)
        s = 1j * w
        Zh = displayed_impedance(scattering_matrix_of(point.system), case.env.response(s)[0], s, case.T)
        notes.append(f"Z_h from eq. (7) with the config's M and T = {case.T:g} s"
                     + (" (the right block sees the PD slave with the environment)"
                        if case.env.fmu != point.system.components["environment"].builtin else ""))
    else:
        Zh = _identified(check, point, w)
        notes.append(f"Z_h = {o['force']} / {o['velocity']} identified from the co-simulation at "
                     f"{len(w)} excited frequencies")
    Ze = _environment_impedance(point.system, w)
    error = np.abs(Zh - Ze) / np.abs(Ze)
    if not np.all(np.isfinite(error)):
        return judged(math.inf, -math.inf, "|Z_h - Z_e| / |Z_e| not finite", notes)
    k = int(np.argmax(error))
    value = float(error[k])
    shown = np.unique(np.linspace(0, len(w) - 1, min(len(w), 12)).round().astype(int))
    notes.append("relative error per frequency" + (f" (12 of {len(w)})" if len(w) > 12 else "")
                 + ": " + ", ".join(f"{w[i]:.4g} rad/s: {error[i]:.3g}" for i in shown))
    return judged(value, o["limit"] - value,
                  f"max |Z_h - Z_e|/|Z_e| = {value:.3g} at {w[k]:.4g} rad/s", notes)


def measure_cost(check: Check, point: Point) -> dict:
    from ..analysis.cost import GridError, cost
    from ..analysis.dissipativity import family_indices
    from ..analysis.scattering import ScatteringError, scattering_matrix, supply_matrix

    case = point.case()
    try:
        indices = family_indices(case.env.polys, "sweep")
        s = scattering_matrix(case.B, supply_matrix(indices.delta, indices.eps), theta=case.theta)
        J = float(cost(s.M, case.env, case.grid, case.T))
    except (GridError, ScatteringError, ValueError) as exc:
        raise EvaluationError(f"J cannot be computed: {exc}") from None
    grid = case.grid
    notes = [f"J (eq. 14) of the config's M (theta = {s.theta_deg:.4f} deg) on its {grid.kind} grid "
             f"{grid.w_min:g}..{grid.w_max:g} rad/s, n = {grid.n}, family of {case.env.size}"]
    return judged(J, check.options["limit"] - J, f"J = {J:.6g}", notes)
