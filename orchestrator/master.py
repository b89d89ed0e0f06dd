"""The readable Python reference master: executes a :class:`~orchestrator.plan.Plan` through fmpy.

It follows the contract in :mod:`orchestrator.plan` to the letter (the compiled master must
reproduce its numbers bit for bit): at every communication point the plan's operations make
all signals consistent (algebraic loops solved by Newton's method), the record row is copied,
then every FMU steps (a fast group's in substeps, plan.py "Multi-rate").
"""

from __future__ import annotations

import sys
import time as _time
from ctypes import c_double, c_uint
from dataclasses import dataclass, field

import numpy as np

from .plan import (PERTURBATION, STALL_RATIO, FMUError, Get, Interrupted, LoopError, Plan,
                   SignalError, SolveLoop)


@dataclass
class Trace:
    """What a run produced.

    ``data`` holds the completed rows (``rows x len(plan.record)``); when the run failed,
    ``error`` is the :class:`~orchestrator.plan.FMUError`, :class:`~orchestrator.plan.SignalError`,
    :class:`~orchestrator.plan.LoopError` or :class:`~orchestrator.plan.Interrupted` and
    ``data`` stops at the last completed point.
    """

    times: np.ndarray
    data: np.ndarray
    wall_time: float
    error: Exception | None = None
    stats: dict = field(default_factory=dict)


class _OutOfBound(Exception):
    """Value ``position`` of ``call`` failed ``abs(v) <= bound`` (becomes a SignalError)."""

    def __init__(self, call, position: int, value: float):
        self.call, self.position, self.value = call, position, value


class _Call:
    """One precompiled Get or Set: ctypes buffers and the raw fmi2 function."""

    def __init__(self, plan: Plan, op):
        slave = plan.instances[op.instance].slave
        self.instance = op.instance
        self.component = slave.component
        self.function = slave.fmi2GetReal if isinstance(op, Get) else slave.fmi2SetReal
        self.name = "fmi2GetReal" if isinstance(op, Get) else "fmi2SetReal"
        self.n = len(op.vrs)
        self.vrs = (c_uint * self.n)(*op.vrs)
        self.vr_list = op.vrs
        self.buffer = (c_double * self.n)()
        self.slots = op.slots
        self.is_get = isinstance(op, Get)
        self.bound = plan.divergence_bound

    def __call__(self, values: list) -> None:
        bound, buffer = self.bound, self.buffer
        if self.is_get:
            _status(self.name, self.function(self.component, self.vrs, self.n, buffer))
            for k, s in enumerate(self.slots):
                v = buffer[k]
                if not abs(v) <= bound:  # also NaN and infinities (plan.py, "Faults")
                    raise _OutOfBound(self, k, v)
                values[s] = v
        else:
            for k, s in enumerate(self.slots):
                v = values[s]
                if not abs(v) <= bound:
                    raise _OutOfBound(self, k, v)
                buffer[k] = v
            _status(self.name, self.function(self.component, self.vrs, self.n, buffer))


def _status(function: str, status: int) -> None:
    """Stop on any status but fmi2OK and fmi2Warning (fmpy raises only above fmi2Warning)."""
    if status not in (0, 1):
        from fmpy.fmi1 import FMICallException

        raise FMICallException(function, status)


class _Loop:
    """A SolveLoop with its Jacobian factorisation kept across points."""

    def __init__(self, plan: Plan, op: SolveLoop, current):
        self.op = op
        self.calls = [_Call(plan, sub) for sub in op.ops]
        self.current = current  # a one-element list holding the call being made (for errors)
        self.lu = None
        self.iterations = 0
        self.jacobians = 0
        self.max_iterations_used = 0

    def evaluate(self, values: list, x: list) -> list:
        for s, xj in zip(self.op.unknowns, x):
            values[s] = xj
        for call in self.calls:
            self.current[0] = call
            call(values)
        return [values[c] - xj for c, xj in zip(self.op.computed, x)]

    def jacobian(self, values: list, x: list, r: list, t: float) -> None:
        m = len(x)
        columns = []
        for j in range(m):
            xp = list(x)
            xp[j] = x[j] + PERTURBATION * (1.0 + abs(x[j]))
            dj = xp[j] - x[j]
            rp = self.evaluate(values, xp)
            columns.append([(rp[i] - r[i]) / dj for i in range(m)])
        self.lu = lu_factor([[columns[j][i] for j in range(m)] for i in range(m)])
        if self.lu is None:
            raise LoopError.singular(self.op.signals, t)
        self.jacobians += 1

    def __call__(self, values: list, t: float) -> None:
        op = self.op
        x = [values[u] for u in op.unknowns]
        r = self.evaluate(values, x)
        nu = norm(r, x)
        it = 0
        refresh = self.lu is None
        fresh = False
        while not nu <= op.tolerance:
            if it == op.max_iterations:
                raise LoopError.no_convergence(op.signals, t, nu, op.tolerance, it)
            if refresh:
                self.jacobian(values, x, r, t)
                refresh, fresh = False, True
            d = lu_solve(self.lu, r)
            x = [xj - dj for xj, dj in zip(x, d)]
            r_new = self.evaluate(values, x)
            nu_new = norm(r_new, x)
            it += 1
            if nu_new > STALL_RATIO * nu or not fresh:
                refresh = True
            r, nu = r_new, nu_new
        self.iterations += it
        self.max_iterations_used = max(self.max_iterations_used, it)


def signal_error(plan: Plan, instance: int, vr: int, is_get: bool, value: float, step: int,
                 t: float, substep: int | None = None) -> SignalError:
    """The :class:`~orchestrator.plan.SignalError` of a value out of bounds (both masters)."""
    inst = plan.instances[instance]
    return SignalError(inst.name, inst.real_names.get(vr, f"vr {vr}"),
                       "output" if is_get else "input", float(value), plan.divergence_bound, step, t,
                       substep)


def norm(r: list, x: list) -> float:
    """The loop residual measure ``max_j |r_j| / (1 + |x_j|)``."""
    return max((abs(rj) / (1.0 + abs(xj)) for rj, xj in zip(r, x)), default=0.0)


def lu_factor(a: list) -> tuple | None:
    """Doolittle LU with partial pivoting, exactly as specified in :mod:`orchestrator.plan`
    (None for a zero pivot: a singular Jacobian)."""
    a = [list(row) for row in a]
    m = len(a)
    perm = list(range(m))
    for k in range(m - 1):
        p = k
        for i in range(k + 1, m):
            if abs(a[i][k]) > abs(a[p][k]):
                p = i
        if p != k:
            a[p], a[k] = a[k], a[p]
            perm[p], perm[k] = perm[k], perm[p]
        if a[k][k] == 0.0:
            break
        for i in range(k + 1, m):
            a[i][k] = a[i][k] / a[k][k]
            for c in range(k + 1, m):
                a[i][c] = a[i][c] - a[i][k] * a[k][c]
    if any(a[k][k] == 0.0 for k in range(m)):
        return None
    return a, perm


def lu_solve(lu: tuple, r: list) -> list:
    """Solve ``J d = r`` with the factors of :func:`lu_factor`."""
    a, perm = lu
    m = len(a)
    y = [r[p] for p in perm]
    for i in range(m):
        for c in range(i):
            y[i] = y[i] - a[i][c] * y[c]
    for i in range(m - 1, -1, -1):
        for c in range(i + 1, m):
            y[i] = y[i] - a[i][c] * y[c]
        y[i] = y[i] / a[i][i]
    return y


def run(plan: Plan, progress: bool | None = None) -> Trace:
    """Run an instantiated plan (see :meth:`Plan.instantiate`) to the end or the first failure.

    Parameters
    ----------
    plan : Plan
        The plan, its instances instantiated and initialised.
    progress : bool, optional
        Show a tqdm progress bar; default: when stderr is a terminal.

    Returns
    -------
    Trace
        Never raises for a fault (FMU status, signal out of bounds, loop) or an interrupt: it
        is returned in ``Trace.error`` (see "Faults" in :mod:`orchestrator.plan`).
    """
    from fmpy.fmi1 import FMICallException
    from tqdm import tqdm

    if progress is None:
        progress = sys.stderr.isatty()
    current = [None]

    def compiled(point):
        return [_Loop(plan, op, current) if isinstance(op, SolveLoop) else _Call(plan, op) for op in point]

    def consistent(ops, values, t):
        for op in ops:
            if isinstance(op, _Call):
                current[0] = op
                op(values)
            else:
                op(values, t)

    ops = compiled(plan.point)
    steppers = [(i, plan.instances[i].slave) for i in plan.do_step]
    groups = [(compiled(g.point), [(i, plan.instances[i].slave) for i in g.do_step], g.n)
              for g in plan.groups]
    values = [float(v) for v in plan.initial]
    record = [int(s) for s in plan.record]
    n, h, start = plan.n_steps, plan.step, plan.start
    rows = np.empty((n + 1, len(record)), dtype=np.float64)
    error, done = None, 0
    began = _time.perf_counter()
    bar = tqdm(total=n, disable=not progress, unit="step", mininterval=0.5)
    k, t, substep = 0, start, None  # t: the time of the call being made (t_j in a substep)
    try:
        for k in range(n + 1):
            t, substep = start + k * h, None
            consistent(ops, values, t)
            rows[k] = [values[s] for s in record]
            done = k + 1
            if k == n:
                break
            for i, slave in steppers:
                current[0] = i
                _status("fmi2DoStep", slave.fmi2DoStep(slave.component, t, h, 1))
            point = t
            for sub_ops, sub_steppers, count in groups:  # plan.py, "Multi-rate"
                h_g = h / count
                for substep in range(count):
                    t = point + substep * h_g
                    if substep > 0:
                        consistent(sub_ops, values, t)
                    for i, slave in sub_steppers:
                        current[0] = i
                        _status("fmi2DoStep", slave.fmi2DoStep(slave.component, t, h_g, 1))
            if (k + 1) % 1000 == 0:
                bar.update(1000)
    except FMICallException as exc:
        where = current[0]
        index = where if isinstance(where, int) else where.instance
        function = "fmi2DoStep" if isinstance(where, int) else where.name
        inst = plan.instances[index]
        names = () if isinstance(where, int) else [inst.real_names[vr] for vr in where.vr_list]
        error = FMUError(inst.name, function, list(inst.messages) or [str(exc)], t, k,
                         exc.status, names, substep)
    except _OutOfBound as exc:
        error = signal_error(plan, exc.call.instance, exc.call.vr_list[exc.position],
                             exc.call.is_get, exc.value, k, t, substep)
    except LoopError as exc:
        error = exc
    except KeyboardInterrupt:
        error = Interrupted(done, start + done * h)
    finally:
        bar.update(max(done - 1, 0) - bar.n)
        bar.close()
    wall = _time.perf_counter() - began
    loops = [op for op in [*ops, *(op for g in groups for op in g[0])] if isinstance(op, _Loop)]
    stats = {"loops": [{"signals": list(op.op.signals), "tears": len(op.op.unknowns),
                        "newton_iterations": op.iterations, "jacobians": op.jacobians,
                        "max_iterations_per_point": op.max_iterations_used} for op in loops]}
    return Trace(plan.times()[:done], rows[:done], wall, error, stats)
