"""The compiled master: runs a :class:`~orchestrator.plan.Plan` in C, bit-identical to Python.

:func:`run_plan` is a drop-in for :func:`orchestrator.master.run`: same arguments, same
:class:`~orchestrator.master.Trace` (the same rows, errors and loop statistics). The plan is
flattened into the tables of ``engine.c`` (see its ``EnginePlan``), the FMUs' ``fmi2GetReal``,
``fmi2SetReal`` and ``fmi2DoStep`` are taken from the libraries fmpy already loaded, and the
stepping loop (Newton on the algebraic loops included) runs in compiled code, recording into a
preallocated NumPy array. The library is compiled on first use (:mod:`.library`).

With ``pacing`` (a :class:`~orchestrator.system.Realtime`, ``telecosim run --realtime``) each
communication point waits for its deadline on the wall clock (``engine_pace`` in ``engine.h``)
and its lateness is recorded in ``Trace.stats["realtime"]``; the values computed are the same.

Examples
--------
>>> from orchestrator.plan import make_plan                      # doctest: +SKIP
>>> from orchestrator.system import load_system                  # doctest: +SKIP
>>> plan = make_plan(load_system("configs/section5.toml"))       # doctest: +SKIP
>>> plan.instantiate()                                           # doctest: +SKIP
>>> trace = run_plan(plan)                                       # doctest: +SKIP
>>> plan.free()                                                  # doctest: +SKIP
"""

from __future__ import annotations

import ctypes
import math
import sys
import time as _time
from ctypes import POINTER, Structure, c_double, c_int64, c_uint, c_uint8, c_void_p
from enum import IntEnum

import numpy as np

from ..master import Trace, signal_error
from ..plan import (PERTURBATION, STALL_RATIO, FMUError, Get, Interrupted, LateError, LoopError, Plan,
                    SolveLoop)
from ..build import BuildError
from .library import build_engine, load_engine

__all__ = ["run_plan", "run", "available", "build_engine"]



class OpKind(IntEnum):
    """``EngineOp.kind`` (``enum EngineOpKind`` of ``engine.h``: ``OP_GET`` ...)."""

    GET = 0
    SET = 1
    LOOP = 2


class Code(IntEnum):
    """What an engine call returned (``enum EngineCode`` of ``engine.h``: ``ENGINE_OK`` ...)."""

    OK = 0
    FMU_ERROR = 1
    NO_CONVERGENCE = 2
    SINGULAR = 3
    SIGNAL = 4
    LATE = 5


class Function(IntEnum):
    """``EngineError.function`` (``enum EngineFunction`` of ``engine.h``: ``FN_GET_REAL`` ...)."""

    GET_REAL = 0
    SET_REAL = 1
    DO_STEP = 2


FMI_NAMES = {Function.GET_REAL: "fmi2GetReal", Function.SET_REAL: "fmi2SetReal",
             Function.DO_STEP: "fmi2DoStep"}
CHUNK = 10_000  # communication points per call into C (between progress-bar updates)
PACED_CHUNK_S = 0.1  # paced: wall seconds per call into C (a Ctrl-C is noticed between calls)


class _Instance(Structure):
    _fields_ = [("component", c_void_p), ("get_real", c_void_p), ("set_real", c_void_p),
                ("do_step", c_void_p)]


class _Op(Structure):
    _fields_ = [("kind", c_int64), ("instance", c_int64), ("count", c_int64), ("offset", c_int64)]


class _Loop(Structure):
    _fields_ = [("first_op", c_int64), ("n_ops", c_int64), ("m", c_int64), ("unknowns", c_int64),
                ("computed", c_int64), ("max_iterations", c_int64), ("tolerance", c_double)]


class _Group(Structure):
    _fields_ = [(name, c_int64) for name in ("n", "first_op", "n_ops", "first_step", "n_step")]


class _Plan(Structure):
    _fields_ = [(name, c_int64) for name in ("n_instances", "n_point", "n_loops", "n_do_step",
                                             "n_record", "n_slots", "n_steps")] + [
        ("instances", POINTER(_Instance)), ("ops", POINTER(_Op)), ("loops", POINTER(_Loop)),
        ("vrs", POINTER(c_uint)), ("slots", POINTER(c_int64)), ("do_step", POINTER(c_int64)),
        ("record", POINTER(c_int64)), ("start", c_double), ("step", c_double),
        ("perturbation", c_double), ("stall_ratio", c_double), ("bound", c_double),
        ("n_groups", c_int64), ("groups", POINTER(_Group)), ("group_steps", POINTER(c_int64))]


class _Error(Structure):
    _fields_ = [(name, c_int64) for name in ("code", "instance", "loop", "status", "iterations")] + [
        ("time", c_double), ("residual", c_double), ("function", c_int64), ("step", c_int64),
        ("op", c_int64), ("position", c_int64), ("value", c_double), ("substep", c_int64)]


class _Pacing(Structure):
    _fields_ = [("speed", c_double), ("max_lateness", c_double), ("lateness", POINTER(c_double)),
                ("overrun", POINTER(c_uint8))]


class _LoopStats(Structure):
    _fields_ = [("newton_iterations", c_int64), ("jacobians", c_int64),
                ("max_iterations_per_point", c_int64)]


def _library() -> ctypes.CDLL:
    lib = load_engine()
    lib.engine_new.restype = c_void_p
    lib.engine_new.argtypes = [POINTER(_Plan), c_void_p, POINTER(_LoopStats)]
    lib.engine_advance.restype = c_int64
    lib.engine_advance.argtypes = [c_void_p, c_int64, c_void_p]
    lib.engine_rows.restype = c_int64
    lib.engine_rows.argtypes = [c_void_p]
    lib.engine_error.restype = None
    lib.engine_error.argtypes = [c_void_p, POINTER(_Error)]
    lib.engine_pace.restype = c_int64
    lib.engine_pace.argtypes = [c_void_p, POINTER(_Pacing)]
    lib.engine_free.restype = None
    lib.engine_free.argtypes = [c_void_p]
    return lib


def _address(function) -> int:
    return ctypes.cast(function, c_void_p).value


def _array(ctype, items):
    items = list(items)
    return (ctype * max(1, len(items)))(*items)


class Tables:
    """The plan flattened into the C tables of ``engine.h`` (kept alive for the run; the
    system FMU writes the same tables into its plan file, :mod:`orchestrator.system_fmu`)."""

    def __init__(self, plan: Plan):
        self.ops, self.loops, self.vrs, self.slots = [], [], [], []
        loop_ops = []

        def flat(point):
            out = []
            for op in point:
                if isinstance(op, SolveLoop):
                    out.append((OpKind.LOOP, 0, 0, len(loop_ops)))
                    loop_ops.append(op)
                else:
                    out.append(self._call(op))
            return out

        self.ops.extend(flat(plan.point))
        self.n_point = len(self.ops)
        self.groups, self.group_steps = [], []  # (n, first_op, n_ops, first_step, n_step)
        for group in plan.groups:
            first = len(self.ops)
            self.ops.extend(flat(group.point))
            self.groups.append((group.n, first, len(self.ops) - first, len(self.group_steps),
                                len(group.do_step)))
            self.group_steps.extend(group.do_step)
        tears = []
        for op in loop_ops:
            first = len(self.ops)
            self.ops.extend(self._call(sub) for sub in op.ops)
            tears.append((first, len(op.ops), op))
        for first, n_ops, op in tears:  # tear slots after every Get/Set's slots
            unknowns = len(self.slots)
            self.slots.extend(op.unknowns)
            computed = len(self.slots)
            self.slots.extend(op.computed)
            self.loops.append((first, n_ops, len(op.unknowns), unknowns, computed,
                               op.max_iterations, op.tolerance))
        self.loop_ops = loop_ops

    def _call(self, op) -> tuple:
        if len(op.vrs) != len(op.slots):
            raise ValueError(f"inconsistent plan: {op} has {len(op.vrs)} value references "
                             f"for {len(op.slots)} slots")
        offset = len(self.slots)
        self.vrs.extend(op.vrs)
        self.slots.extend(op.slots)
        return (OpKind.GET if isinstance(op, Get) else OpKind.SET, op.instance, len(op.vrs), offset)

    def check(self, plan: Plan) -> None:
        """Refuse indices that would make the C code read or write out of bounds (where the
        Python master raises IndexError)."""
        n, count = plan.n_slots, len(plan.instances)
        if len(plan.initial) != n:
            raise ValueError(f"inconsistent plan: {len(plan.initial)} initial values for {n} slots")
        slots = [*self.slots, *(int(s) for s in plan.record)]
        if any(not 0 <= s < n for s in slots):
            raise ValueError(f"inconsistent plan: a slot index outside 0 .. {n - 1}")
        instances = [*plan.do_step, *self.group_steps, *(op[1] for op in self.ops if op[0] != OpKind.LOOP)]
        if any(not 0 <= i < count for i in instances):
            raise ValueError(f"inconsistent plan: an instance index outside 0 .. {count - 1}")
        if any(n < 1 for n, *_ in self.groups):
            raise ValueError("inconsistent plan: a fast group with fewer than 1 substep")
        for op in self.loop_ops:
            if not op.unknowns or len(op.unknowns) != len(op.computed):
                raise ValueError(f"inconsistent plan: the loop through {', '.join(op.signals)} has "
                                 f"{len(op.unknowns)} unknowns and {len(op.computed)} computed values")

    def struct(self, plan: Plan) -> _Plan:
        instances = []
        for inst in plan.instances:
            slave = inst.slave
            if slave is None:
                raise RuntimeError(f"instance '{inst.name}' is not instantiated: call plan.instantiate() first")
            instances.append(_Instance(slave.component, _address(slave.dll.fmi2GetReal),
                                       _address(slave.dll.fmi2SetReal), _address(slave.dll.fmi2DoStep)))
        self.keep = [
            _array(_Instance, instances), _array(_Op, [_Op(*o) for o in self.ops]),
            _array(_Loop, [_Loop(*lp) for lp in self.loops]), _array(c_uint, self.vrs),
            _array(c_int64, self.slots), _array(c_int64, plan.do_step),
            _array(c_int64, (int(s) for s in plan.record)),
            _array(_Group, [_Group(*g) for g in self.groups]), _array(c_int64, self.group_steps)]
        return _Plan(len(instances), self.n_point, len(self.loops), len(plan.do_step),
                     len(plan.record), plan.n_slots, plan.n_steps, *self.keep[:7],
                     float(plan.start), float(plan.step), PERTURBATION, STALL_RATIO,
                     float(plan.divergence_bound), len(self.groups), *self.keep[7:])


def _error(plan: Plan, tables: Tables, error: _Error, pacing=None) -> Exception:
    """The exception the Python master raises for the same failure (:class:`LateError` for a
    paced point that came too late: the Python master does not pace)."""
    from fmpy.fmi1 import FMICallException

    substep = error.substep if error.substep >= 0 else None
    if error.code == Code.LATE:
        return LateError(error.step, error.time, error.value, pacing.max_lateness, pacing.speed)
    if error.code == Code.SIGNAL:
        _, instance, _, offset = tables.ops[error.op]
        return signal_error(plan, instance, tables.vrs[offset + error.position],
                            error.function == Function.GET_REAL, error.value, error.step, error.time,
                            substep)
    if error.code == Code.FMU_ERROR:
        inst = plan.instances[error.instance]
        function = FMI_NAMES[Function(error.function)]
        messages = list(inst.messages) or [str(FMICallException(function, error.status))]
        names = ()
        if error.function != Function.DO_STEP:  # the variables of the failed Get/Set
            _, _, count, offset = tables.ops[error.op]
            names = [inst.real_names[vr] for vr in tables.vrs[offset:offset + count]]
        return FMUError(inst.name, function, messages, error.time, error.step, error.status, names,
                        substep)
    op = tables.loop_ops[error.loop]
    if error.code == Code.SINGULAR:
        return LoopError.singular(op.signals, error.time)
    return LoopError.no_convergence(op.signals, error.time, error.residual, op.tolerance,
                                    error.iterations)


def run_plan(plan: Plan, progress: bool | None = None, out: np.ndarray | None = None,
             pacing=None) -> Trace:
    """Run an instantiated plan in compiled code (same contract as :func:`orchestrator.master.run`).

    Parameters
    ----------
    plan : Plan
        The plan, its instances instantiated and initialised (:meth:`Plan.instantiate`).
    progress : bool, optional
        Show a tqdm progress bar; default: when stderr is a terminal.
    out : numpy.ndarray, optional
        A C-contiguous float64 array of shape ``(plan.n_steps + 1, len(plan.record))`` to
        record into (allocated when not given); ``Trace.data`` is a view of it.
    pacing : Realtime, optional
        Pace the points to the wall clock (:class:`orchestrator.system.Realtime`: ``speed``,
        ``max_lateness``): point ``k`` waits for ``t0 + k * step / speed``, and a point later
        than ``max_lateness`` stops the run with :class:`~orchestrator.plan.LateError`.

    Returns
    -------
    Trace
        Bit-identical to the Python master's, faults included. Never raises for a fault or an
        interrupt: it is returned in ``Trace.error`` (with the rows completed before it).
        Paced, ``stats["realtime"]`` holds ``speed``, ``max_lateness`` and, for every point
        reached, ``lateness`` (s, float64) and ``overrun`` (bool: its deadline had passed
        before the engine came to wait for it).

    Raises
    ------
    ValueError
        For an inconsistent plan (an index outside its slots or instances), before any C code
        runs, for an ``out`` of the wrong shape or type, and for a ``pacing`` whose speed is not
        finite and > 0 or whose bound is negative.
    """
    if progress is None:
        progress = sys.stderr.isatty()
    if progress:
        from tqdm import tqdm
    lib = _library()
    tables = Tables(plan)
    tables.check(plan)
    struct = tables.struct(plan)
    shape = (plan.n_steps + 1, len(plan.record))
    if out is None:
        out = np.empty(shape, dtype=np.float64)
    elif out.shape != shape or out.dtype != np.float64 or not out.flags.c_contiguous:
        raise ValueError(f"out must be a C-contiguous float64 array of shape {shape}")
    paced, chunk = _pacing(plan, pacing), CHUNK
    values = np.array(plan.initial, dtype=np.float64, copy=True)
    stats = (_LoopStats * max(1, len(tables.loops)))()
    engine = lib.engine_new(ctypes.byref(struct), values.ctypes.data, stats)
    if not engine:
        raise MemoryError("the compiled master could not allocate its run state")
    if paced is not None:
        if lib.engine_pace(engine, ctypes.byref(paced[0])) != Code.OK:  # it checks the numbers
            lib.engine_free(engine)
            raise ValueError(f"pacing needs a finite speed > 0 and max_lateness >= 0, got speed = "
                             f"{pacing.speed!r}, max_lateness = {pacing.max_lateness!r}")
        chunk = max(1, int(PACED_CHUNK_S * pacing.speed / plan.step))
    began = _time.perf_counter()  # the stepping loop, as in the Python master
    bar = tqdm(total=plan.n_steps, unit="step", mininterval=0.5) if progress else None
    error = None
    try:
        code, done = Code.OK, 0
        while code == Code.OK and done < plan.n_steps + 1:
            code = lib.engine_advance(engine, done + chunk, out.ctypes.data)
            done = lib.engine_rows(engine)
            if bar is not None:
                bar.update(min(done, plan.n_steps) - bar.n)
        if code != Code.OK:
            details = _Error()
            lib.engine_error(engine, ctypes.byref(details))
            error = _error(plan, tables, details, pacing)
    except KeyboardInterrupt:  # noticed between chunks: the rows the engine completed stand
        done = lib.engine_rows(engine)
        error = Interrupted(done, plan.start + done * plan.step)
    finally:
        if bar is not None:
            bar.close()
        lib.engine_free(engine)
    wall = _time.perf_counter() - began
    loop_stats = [{"signals": list(op.signals), "tears": len(op.unknowns),
                   "newton_iterations": s.newton_iterations, "jacobians": s.jacobians,
                   "max_iterations_per_point": s.max_iterations_per_point}
                  for op, s in zip(tables.loop_ops, stats)]
    trace = Trace(plan.times()[:done], out[:done], wall, error, {"loops": loop_stats})
    if paced is not None:
        _, lateness, overrun = paced
        points = int(np.count_nonzero(~np.isnan(lateness)))  # the points whose wait ended
        trace.stats["realtime"] = {"speed": float(pacing.speed), "max_lateness": pacing.max_lateness,
                                   "lateness": lateness[:points], "overrun": overrun[:points].astype(bool)}
    return trace


def _pacing(plan: Plan, pacing) -> tuple | None:
    """The ``EnginePacing`` of ``pacing`` and the arrays it fills (lateness NaN until a point's
    wait ends), or None unpaced."""
    if pacing is None:
        return None
    bound = math.inf if pacing.max_lateness is None else float(pacing.max_lateness)
    lateness = np.full(plan.n_steps + 1, np.nan)
    overrun = np.zeros(plan.n_steps + 1, dtype=np.uint8)
    struct = _Pacing(float(pacing.speed), bound, lateness.ctypes.data_as(POINTER(c_double)),
                     overrun.ctypes.data_as(POINTER(c_uint8)))
    return struct, lateness, overrun


run = run_plan  # the name orchestrator.simulation.engine_runner looks for


def available() -> bool:
    """True when the engine library is built or can be built now (a C compiler is present).

    When it cannot, a :class:`RuntimeWarning` says why (the Python master is then used).
    """
    import warnings

    try:
        build_engine()
    except (BuildError, OSError) as exc:
        warnings.warn(f"the compiled master is not available: {exc}", RuntimeWarning, stacklevel=2)
        return False
    return True
