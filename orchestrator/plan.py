"""The executable co-simulation plan: what the masters run, step by step.

A :class:`Plan` is made from a validated system by :func:`make_plan` and
executed by two masters that must give **bit-identical** results: the readable Python
reference (:mod:`orchestrator.master`) and the compiled master (:mod:`orchestrator.engine`).
This docstring is the contract between them. :func:`explain` prints a plan as text
(``telecosim run --explain``).

Instances
---------
``plan.instances`` is a list of :class:`Instance` (name, FMU path, parameter and input start
values). :meth:`Plan.instantiate` (shared by both masters, run in Python) opens every FMU with
:mod:`orchestrator.fmu` (extracted into a folder of its own, its log routed to
``instance.messages``), calls ``fmi2SetupExperiment(startTime=plan.start)``,
``fmi2EnterInitializationMode``, sets the values in ``instance.values`` (in their order) and
calls ``fmi2ExitInitializationMode`` (the binary of a shipped component is first checked against the
hash its build recorded, and every library's ELF headers against its size:
:class:`orchestrator.fmu.Fmu`). Afterwards ``instance.slave`` is the fmpy object
(``slave.component`` is the ``fmi2Component``, ``slave.dll`` the loaded library).
:meth:`Plan.free` terminates and frees them. Instances are referred to by their index.

Signals
-------
One flat ``float64`` array ``values`` of length ``plan.n_slots``, initialised to
``plan.initial`` (zeros, except constant slots holding the start value of a recorded but
unconnected input). ``plan.slot_names[k]`` names slot ``k`` (``"instance.variable"``; the
extra slot where an algebraic loop writes a freshly computed tear value is
``"instance.variable:computed"``). Only Real variables are connected (checked by the system).

Operations
----------
``plan.point`` is the fixed list of operations that makes all signals consistent at one
communication point. Each op is one of:

:class:`Get` ``(instance, vrs, slots)``
    ``fmi2GetReal(instance, vrs)`` and ``values[slots[i]] = result[i]``.
:class:`Set` ``(instance, vrs, slots)``
    ``fmi2SetReal(instance, vrs, [values[s] for s in slots])``.
:class:`SolveLoop` ``(ops, unknowns, computed, tolerance, max_iterations, signals)``
    An algebraic loop (a strongly connected component of the direct-feedthrough graph), solved
    by Newton's method on its tear variables; see *Loops* below.

``plan.do_step`` is the tuple of instance indices stepped (in that order) after each point,
``plan.groups`` the fast groups (:class:`FastGroup`, see *Multi-rate*; empty unless the config
has ``[simulation.substeps]``).

The run (``n = plan.n_steps``; times are computed, never accumulated)::

    values = plan.initial.copy()
    for k in 0 .. n:
        t = plan.start + k * plan.step            # float64, exactly this expression
        run plan.point at time t
        row k of the record = values[plan.record] # copied, float64
        if k == n: stop
        for i in plan.do_step: fmi2DoStep(instance i, t, plan.step, fmi2True)
        for g in plan.groups:                     # in order
            h_g = plan.step / g.n                 # float64
            for j in 0 .. g.n - 1:
                t_j = t + j * h_g                 # float64, exactly this expression
                if j > 0: run g.point at time t_j
                for i in g.do_step: fmi2DoStep(instance i, t_j, h_g, fmi2True)

so the record has ``n + 1`` rows, at ``t_0 = start`` .. ``t_n = stop``.

Multi-rate
----------
A :class:`FastGroup` (``n > 1``) is a set of instances connected to each other and stepped at
``step / n`` (``[simulation.substeps]``, docs/orchestrator.md "Multi-rate plans"): the physical
blocks (the hand on the device), while the rest runs at the loop's rate. At ``t_k`` the whole
system is made consistent by ``plan.point`` as in a single-rate plan. Substep ``j = 0`` starts
from it; before each later substep ``g.point`` makes only the group's own connections
consistent (Gets and Sets among its instances, its own algebraic loops solved as *Loops* says,
each :class:`SolveLoop` of a sub-point keeping its own factorisation). The inputs the group
takes from outside are not set again: the FMUs hold them as set at ``t_k`` (a zero-order hold,
the DAC), and what the group's outputs feed outside is read at the communication points only
(the sampler). ``t_j`` starts at ``t_j = t`` and never accumulates (``j * h_g`` is one product);
each FMU's own clock accumulates ``t_j + h_g`` and stays within its tolerance of the next
``t_j``. A fault in a group's sub-point or step is reported with ``k``, ``substep = j`` and
``t = t_j``. With no fast group the plan and every result are those of a single-rate plan.

Faults
------
The run stops at the first fault, in the order the operations meet them; ``k`` is the point
(the *step*) and ``t`` its time (in a fast group's substep ``j``: ``t_j``, and ``substep = j``). The rows completed so far (``0 .. k-1``, and row ``k`` when
the fault is in ``fmi2DoStep`` after it was recorded) are kept, the error is returned in the
trace, and both masters give the same rows and the same error (:meth:`~FMUError.details`):

- **A status**: any FMI call returning anything but ``fmi2OK`` or ``fmi2Warning``
  (``fmi2Discard``, ``fmi2Error``, ``fmi2Fatal``, ``fmi2Pending`` or an illegal code):
  :class:`FMUError` naming the instance, the function, the status, the variables of the call
  (Get/Set), ``k``, ``t`` and the FMU's messages. After ``fmi2Fatal`` the instance is not called
  again, not even to free it (:meth:`Plan.free` ``fatal``).
- **A signal out of bounds**: every value a Get reads (after its call returned a good status,
  for ``i = 0 ..`` in order, before it is stored) and every value a Set is about to write
  (for ``i = 0 ..`` in order, before the call) must pass ``abs(v) <= plan.divergence_bound``;
  NaN and infinities fail that test too. The first value that fails stops the run with
  :class:`SignalError` naming the instance, the variable (an output for Get, an input for Set),
  the value, ``k`` and ``t``. This holds inside loops too (every evaluation of ``F``), so a
  diverging loop stops when a signal first leaves the bound (``simulation.divergence_bound``,
  default :data:`DIVERGENCE_BOUND`), and a NaN or infinity produced by an FMU is reported by
  the instance that produced it, not by the one it was handed to.
- **A loop that does not converge**: :class:`LoopError` (see *Loops*).
- **A late point** (a real-time run only, ``telecosim run --realtime``; the compiled master):
  a point that starts more than ``simulation.realtime.max_lateness`` after its deadline
  stops the run before its operations with :class:`LateError` (rows ``0 .. k-1`` kept).
- **An interrupt** (``KeyboardInterrupt``, Ctrl-C): :class:`Interrupted` with the rows
  completed when it was noticed (the compiled master notices it between the chunks it runs,
  so the point it stops at is not reproducible, unlike the faults above).

The compiled master checks these in ``engine_point`` and ``engine_step`` (``engine.h``), the
same functions the system FMU (:mod:`orchestrator.system_fmu`) steps its nested FMUs with, so
it stops at the same point with the same words (its ``fmi2DoStep``/``fmi2GetReal`` then return
``fmi2Error``; ``tests/test_faults.py``).

Loops
-----
A :class:`SolveLoop` with ``m = len(unknowns)`` tear variables. ``unknowns[j]`` is the slot the
loop's consumers read (the accepted value of tear ``j``); ``computed[j]`` is the slot its
sub-ops write the FMU's fresh value of the same output to. Evaluating the loop at ``x`` (a
list of ``m`` floats) means::

    F(x): values[unknowns[j]] = x[j] for all j; run ops (Get/Set only);
          return r with r[j] = values[computed[j]] - x[j]

and ``norm(r, x) = max_j |r[j]| / (1 + |x[j]|)``. Every loop keeps an LU factorisation of its
Jacobian across communication points (initially none). At each point::

    x = [values[u] for u in unknowns]            # warm start: last accepted values
    r = F(x); nu = norm(r, x); it = 0; refresh = (no factorisation yet); fresh = False
    while not (nu <= tolerance):
        if it == max_iterations: raise LoopError (names the loop's signals, t and nu)
        if refresh: factorise the Jacobian at (x, r) (below); refresh = False; fresh = True
        d = lu_solve(d = J^-1 r)
        x = [x[j] - d[j]]
        r_new = F(x); nu_new = norm(r_new, x); it += 1
        if nu_new > 0.5 * nu or not fresh:        # stalled, or a Jacobian from an earlier
            refresh = True                        # point fell short: new one next iteration
        r, nu = r_new, nu_new

(For the shipped, linear loops the Jacobian is exact, so one Newton iteration per point
converges; it is recomputed only when it changes, e.g. after the first point, where FMUs
completing their step at its end (trapezoidal HSI, Tustin environments) have no step yet.)

When it returns, the last ``F`` was evaluated at the accepted ``x``: every FMU input holds the
value its consumer was given, and ``values[unknowns]`` is ``x``. (A non-finite ``nu`` never
satisfies the test; a non-finite ``x`` stops the run at the next Set, see *Faults*.)

Jacobian by forward differences, column by column (``j = 0 .. m-1``)::

    xp = copy of x; xp[j] = x[j] + 1e-6 * (1 + |x[j]|); dj = xp[j] - x[j]
    rp = F(xp); J[i][j] = (rp[i] - r[i]) / dj for i = 0 .. m-1

(``F(xp)`` only sets inputs and reads outputs, so it leaves no trace in the FMUs' states.)
Factorisation: Doolittle LU with partial pivoting on a copy ``A`` of ``J``, for
``k = 0 .. m-2``: pivot row ``p`` = the first row ``i >= k`` with the largest ``|A[i][k]|``;
swap rows ``p`` and ``k`` of ``A`` and of the permutation; then for ``i = k+1 .. m-1``:
``A[i][k] = A[i][k] / A[k][k]``, and for ``c = k+1 .. m-1``:
``A[i][c] = A[i][c] - A[i][k] * A[k][c]``. A zero pivot (any ``A[k][k] == 0`` for
``k = 0 .. m-1``) raises LoopError ("singular loop Jacobian"). ``lu_solve(r)``: ``y = r``
permuted; forward ``y[i] = y[i] - sum_{c<i} A[i][c] * y[c]`` (terms subtracted one by one,
``c`` ascending); backward ``y[i] = (y[i] - sum_{c>i} A[i][c] * y[c]) / A[i][i]`` for
``i = m-1 .. 0`` (terms subtracted one by one, ``c`` ascending). All arithmetic is IEEE
double without fused multiply-add (compile with ``-ffp-contract=off``).
The reference implementation is :mod:`orchestrator.master`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .graph import feedthrough_graph, is_loop, strongly_connected, tear
from .system import DIVERGENCE_BOUND  # noqa: F401 (DIVERGENCE_BOUND: "Faults")

# Newton settings shared by both masters (see "Loops" above).
PERTURBATION = 1e-6
STALL_RATIO = 0.5
#: fmi2Status names, by value
STATUS_NAMES = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")
FMI2_FATAL = 4


def _at(step, time, substep=None) -> str:
    if time is None:
        return ""
    if step is None:
        return f" at t = {time:.6g} s"
    within = f", substep {substep}" if substep is not None else ""
    return f" at step {step}{within} (t = {time:.6g} s)"


class FMUError(Exception):
    """An FMI call failed: names the instance, the call, the status, the variables of the call,
    the step and time, and the FMU's log (the same text from both masters).

    Attributes
    ----------
    instance, function : str
        The instance and the FMI function (or the loading step, e.g. "fmi2Instantiate").
    messages : list of str
        What the FMU logged (``"[STATUS] text"``), or the loader's error.
    time : float or None
        The communication point, or the substep's time ``t_kj`` (None before the run).
    step : int or None
        Its index ``k``.
    substep : int or None
        ``j`` when the call was a fast group's (``0 .. n-1``; "Multi-rate" above), else None.
    status : int or None
        The fmi2Status returned (None when the call raised no status, e.g. loading).
    variables : tuple of str
        The variables of a failed fmi2GetReal/fmi2SetReal.
    """

    kind = "fmu"

    def __init__(self, instance: str, function: str, messages: list[str], time: float | None = None,
                 step: int | None = None, status: int | None = None, variables: tuple = (),
                 substep: int | None = None):
        self.instance, self.function, self.messages, self.time = instance, function, messages, time
        self.step, self.status, self.variables = step, status, tuple(variables)
        self.substep = substep
        what = f"{function} failed" if status is None else f"{function} returned {status_name(status)}"
        of = f" ({', '.join(self.variables)})" if self.variables else ""
        log = "; ".join(messages) if messages else "(the FMU logged no message)"
        super().__init__(f"instance '{instance}': {what}{of}{_at(step, time, substep)}: {log}")

    def details(self) -> dict:
        """What failed, as JSON-able data (``summary.json`` ``failure``; ``substep`` only when
        in a fast group's substep)."""
        out = {"kind": self.kind, "instance": self.instance, "function": self.function,
               "status": None if self.status is None else status_name(self.status),
               "variables": list(self.variables), "step": self.step, "time": self.time,
               "messages": list(self.messages)}
        return out | ({"substep": self.substep} if self.substep is not None else {})


def status_name(status: int) -> str:
    """``fmi2Discard`` for 2, and so on (``illegal status N`` outside the enumeration)."""
    return STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else f"illegal status {status}"


class SignalError(Exception):
    """A signal left ``abs(v) <= divergence_bound`` (or was NaN or infinite) at a port.

    Attributes: ``instance``, ``variable``, ``causality`` ("output": read by a Get, "input":
    about to be set), ``value``, ``bound``, ``step``, ``time``, ``substep`` (as in
    :class:`FMUError`).
    """

    kind = "signal"

    def __init__(self, instance: str, variable: str, causality: str, value: float, bound: float,
                 step: int, time: float, substep: int | None = None):
        self.instance, self.variable, self.causality = instance, variable, causality
        self.value, self.bound, self.step, self.time = value, bound, step, time
        self.substep = substep
        where = f"{causality} {instance}.{variable} = {value!r}{_at(step, time, substep)}"
        if value != value or abs(value) == float("inf"):
            why = (f"a non-finite value reached a port (the FMU {instance!r} produced it)"
                   if causality == "output" else "a non-finite value was to be set")
        else:
            why = (f"|{variable}| exceeds simulation.divergence_bound = {bound:g}: the loop "
                   "diverges")
        super().__init__(f"{where}: {why}")

    def details(self) -> dict:
        """What failed, as JSON-able data (non-finite values as text)."""
        finite = self.value == self.value and abs(self.value) != float("inf")
        out = {"kind": self.kind, "instance": self.instance, "variable": self.variable,
               "causality": self.causality, "value": self.value if finite else repr(self.value),
               "bound": self.bound, "step": self.step, "time": self.time}
        return out | ({"substep": self.substep} if self.substep is not None else {})


class Interrupted(KeyboardInterrupt):
    """The run was interrupted (Ctrl-C) after ``step`` rows; ``time`` of the next point."""

    kind = "interrupt"

    def __init__(self, step: int, time: float):
        self.step, self.time = step, time
        super().__init__(f"interrupted at step {step} (t = {time:.6g} s)")

    def __str__(self) -> str:
        return self.args[0]

    def details(self) -> dict:
        return {"kind": self.kind, "step": self.step, "time": self.time}


class LateError(Exception):
    """A paced point (``--realtime``) started ``lateness`` s after its deadline, more than
    ``max_lateness``: the machine did not keep the pace ``speed`` at ``step`` (time ``time``)."""

    kind = "late"

    def __init__(self, step: int, time: float, lateness: float, max_lateness: float, speed: float):
        self.step, self.time, self.lateness = step, time, lateness
        self.max_lateness, self.speed = max_lateness, speed
        super().__init__(f"step {step} (t = {time:.6g} s) started {lateness * 1e3:.4g} ms after its "
                         f"deadline, later than simulation.realtime.max_lateness = "
                         f"{max_lateness * 1e3:.4g} ms (speed {speed:g})")

    def details(self) -> dict:
        return {"kind": self.kind, "step": self.step, "time": self.time, "lateness": self.lateness,
                "max_lateness": self.max_lateness, "speed": self.speed}


class LoopError(Exception):
    """An algebraic loop failed at a communication point (both masters raise the same text);
    ``fix`` says what to change."""

    kind = "loop"

    def __init__(self, message: str, fix: str):
        super().__init__(message)
        self.fix = fix

    @classmethod
    def no_convergence(cls, signals, t: float, residual: float, tolerance: float,
                       iterations: int) -> "LoopError":
        return cls(f"the algebraic loop through {', '.join(signals)} did not converge at "
                   f"t = {t:.6g} s: residual {residual:.3g} > tolerance {tolerance:.3g} after "
                   f"{iterations} Newton iterations.",
                   "check the loop's parameters (an unstable or singular interconnection), or "
                   "raise simulation.loop_max_iterations / simulation.loop_tolerance.")

    @classmethod
    def singular(cls, signals, t: float) -> "LoopError":
        return cls(f"singular loop Jacobian for the algebraic loop through {', '.join(signals)} at "
                   f"t = {t:.6g} s: the loop's equations do not determine its signals.",
                   "check the parameters, e.g. a singular scattering matrix.")

    def details(self) -> dict:
        return {"kind": self.kind, "message": str(self)}


@dataclass(frozen=True)
class Get:
    """Read outputs: ``values[slots[i]] = fmi2GetReal(instance, vrs)[i]``."""

    instance: int
    vrs: tuple[int, ...]
    slots: tuple[int, ...]


@dataclass(frozen=True)
class Set:
    """Write inputs: ``fmi2SetReal(instance, vrs, values[slots])``."""

    instance: int
    vrs: tuple[int, ...]
    slots: tuple[int, ...]


@dataclass(frozen=True)
class SolveLoop:
    """An algebraic loop solved by Newton's method on its tear variables (module docstring)."""

    ops: tuple  # of Get and Set
    unknowns: tuple[int, ...]
    computed: tuple[int, ...]
    tolerance: float
    max_iterations: int
    signals: tuple[str, ...]  # every signal of the loop, for the error message


@dataclass(frozen=True)
class FastGroup:
    """Instances stepped ``n`` times by ``step / n`` after each point (module docstring,
    "Multi-rate"): ``point`` makes the group's own connections consistent (Get, Set and
    SolveLoop among its instances only), ``do_step`` its instances in order."""

    n: int
    point: tuple
    do_step: tuple[int, ...]


@dataclass
class Instance:
    """One FMU instance of the plan.

    ``values`` lists ``(name, type, vr, value)`` set during initialisation (parameters and
    input start values given in the config), ``type`` one of Real/Integer/Boolean/String (the
    setter: an Enumeration's item value is set as an Integer).
    ``opened`` is the :class:`orchestrator.fmu.Instance` while the plan is instantiated;
    ``verify``: check the FMU's binary against the hash its build recorded (the shipped
    components, :class:`orchestrator.fmu.Fmu`).
    """

    name: str
    fmu_path: Path
    values: list = field(default_factory=list)
    opened: object = None
    verify: bool = False
    real_names: dict = field(default_factory=dict)  # value reference -> name of its Real variables

    @property
    def slave(self):
        """fmpy's ``FMU2Slave`` of the open instance (None when not instantiated)."""
        return self.opened.slave if self.opened is not None else None

    @property
    def messages(self) -> list:
        """What the instance logged (``"[STATUS] text"``)."""
        return self.opened.messages if self.opened is not None else []


@dataclass
class Plan:
    """Everything a master needs to run a co-simulation (see the module docstring)."""

    instances: list
    slot_names: list
    initial: np.ndarray
    point: list
    do_step: tuple
    record: np.ndarray  # int64 slot indices, one per recorded column
    record_names: list
    record_units: list
    start: float
    step: float
    n_steps: int
    divergence_bound: float = DIVERGENCE_BOUND
    warnings: list = field(default_factory=list)  # what the plan warns about (summary.json; shown by a top call)
    groups: list = field(default_factory=list)  # of FastGroup, stepped after do_step

    @property
    def n_slots(self) -> int:
        return len(self.slot_names)

    def times(self) -> np.ndarray:
        """The communication points ``start + k * step``, ``k = 0 .. n_steps``."""
        return self.start + np.arange(self.n_steps + 1, dtype=np.float64) * self.step

    def instantiate(self) -> None:
        """Load, instantiate and initialise every FMU (raises :class:`FMUError`)."""
        from . import fmu

        for inst in self.instances:
            try:
                archive = fmu.Fmu(inst.fmu_path, verify=inst.verify)
            except fmu.LoadError as exc:  # a damaged binary
                raise FMUError(inst.name, exc.function, exc.messages) from None
            except Exception as exc:  # not an FMU fmpy can read
                raise FMUError(inst.name, "reading the FMU", [str(exc)]) from None
            try:
                inst.opened = fmu.Instance(archive, inst.name)
            except fmu.LoadError as exc:
                archive.close()
                raise FMUError(inst.name, exc.function, exc.messages) from None
            slave = inst.opened.slave
            try:
                function = "fmi2SetupExperiment"
                slave.setupExperiment(startTime=self.start)
                function = "fmi2EnterInitializationMode"
                slave.enterInitializationMode()
                for name, vtype, vr, value in inst.values:
                    function = f"fmi2Set{vtype} ({name} = {value!r})"
                    getattr(slave, f"set{vtype}")([vr], [value])
                function = "fmi2ExitInitializationMode"
                slave.exitInitializationMode()
            except Exception as exc:  # fmpy raises FMICallException
                raise FMUError(inst.name, function, list(inst.messages) or [str(exc)]) from None

    def free(self, fatal=()) -> None:
        """Terminate and free every instantiated FMU (safe to call twice); the instances named
        in ``fatal`` (they returned fmi2Fatal) are not called again, only forgotten."""
        for inst in self.instances:
            opened, inst.opened = inst.opened, None
            if opened is None:
                continue
            if inst.name in fatal:  # FMI 2.0: after fmi2Fatal no function may be called
                opened.fmu.close()
                continue
            try:
                opened.slave.terminate()
            except Exception:  # an instance in the error state: free it all the same
                pass
            opened.free()
            opened.fmu.close()


class _Builder:
    """Collects ops, merging consecutive Gets (or Sets) of one instance."""

    def __init__(self):
        self.ops = []

    def add(self, kind, instance, vrs, slots):
        last = self.ops[-1] if self.ops else None
        if type(last) is kind and last.instance == instance:
            self.ops[-1] = kind(instance, last.vrs + tuple(vrs), last.slots + tuple(slots))
        elif vrs:
            self.ops.append(kind(instance, tuple(vrs), tuple(slots)))


@dataclass
class _Layout:
    """Where the ops of every point read and write: each instance's index in ``plan.instances``
    and each signal's slot in ``values`` (``plan.slot_names``, ``plan.initial``), one slot per
    output first, then the extra slots made as the plan needs them."""

    index: dict  # instance name -> its index
    slot: dict  # output signal (instance, variable) -> its slot
    names: list  # slot names
    initial: list  # slot start values
    computed: dict = field(default_factory=dict)  # tear output -> the slot of its fresh value

    @classmethod
    def of(cls, system, outputs) -> _Layout:
        """The layout of ``system`` with one slot per output signal of ``outputs``, in order."""
        return cls(index={name: i for i, name in enumerate(system.components)},
                   slot={node: k for k, node in enumerate(outputs)},
                   names=[f"{i}.{v}" for i, v in outputs], initial=[0.0] * len(outputs))

    def add(self, name: str, value: float = 0.0) -> int:
        """A new slot named ``name`` holding ``value`` at the start; its index."""
        self.names.append(name)
        self.initial.append(value)
        return len(self.names) - 1

    def computed_slot(self, tear) -> int:
        """The slot a tear output's fresh value is written to, made on first use (shared between
        the point and a fast group's sub-point: a loop writes it before reading it)."""
        if tear not in self.computed:
            self.computed[tear] = self.add(f"{tear[0]}.{tear[1]}:computed")
        return self.computed[tear]


class _Point:
    """The ops of one communication point (or a fast group's sub-point) of ``system``, with the
    inputs (instance, input) already set in it (``done``)."""

    def __init__(self, system, layout: _Layout):
        self.system, self.layout, self.sources = system, layout, system.sources
        self.builder = _Builder()
        self.done = set()

    def get(self, builder: _Builder, output, slot: int) -> None:
        """Read ``output`` into ``slot``."""
        builder.add(Get, self.layout.index[output[0]], [self.system.port(output).vr], [slot])

    def set_inputs(self, builder: _Builder, inst: str, inputs, done: set) -> None:
        """Set the connected ones of ``inputs`` of ``inst`` from their sources' slots; they join
        ``done``."""
        chosen = [(inp, self.sources[(inst, inp)]) for inp in inputs if (inst, inp) in self.sources]
        builder.add(Set, self.layout.index[inst], [self.system.port((inst, i)).vr for i, _ in chosen],
                    [self.layout.slot[src] for _, src in chosen])
        done.update((inst, i) for i, _ in chosen)

    def inputs_of(self, output, skip) -> list:
        """The inputs ``output`` depends on directly that are in neither ``self.done`` nor
        ``skip`` (a predicate on (instance, input))."""
        inst, out = output
        return [i for i in self.system.components[inst].interface.depends(out)
                if (inst, i) not in self.done and not skip((inst, i))]

    def read(self, output) -> None:
        """An output outside every loop: set the inputs it depends on, then read it."""
        self.set_inputs(self.builder, output[0], self.inputs_of(output, lambda _: False), self.done)
        self.get(self.builder, output, self.layout.slot[output])

    def solve(self, loop, edges) -> None:
        """An algebraic loop (outputs ``loop``, a strongly connected component of ``edges``):
        its inputs fed from outside are set first (constant during the iterations), then a
        :class:`SolveLoop` on its tears, whose ops set the inputs inside and read the outputs
        (a tear into its computed slot)."""
        members = set(loop)
        torn = tear(loop, edges)
        computed = [self.layout.computed_slot(node) for node in torn]
        for output in loop:
            outside = self.inputs_of(output, lambda inp: self.sources.get(inp) in members)
            self.set_inputs(self.builder, output[0], outside, self.done)
        cut = {n: ([] if n in torn else [m for m in edges[n] if m in members]) for n in loop}
        inner, inner_done = _Builder(), set()
        for output, in strongly_connected(loop, cut):
            self.set_inputs(inner, output[0], self.inputs_of(output, inner_done.__contains__),
                            inner_done)
            target = self.layout.computed[output] if output in torn else self.layout.slot[output]
            self.get(inner, output, target)
        self.done |= inner_done
        self.builder.ops.append(SolveLoop(tuple(inner.ops), tuple(self.layout.slot[n] for n in torn),
                                          tuple(computed), self.system.loop_tolerance,
                                          self.system.loop_max_iterations,
                                          tuple(f"{i}.{v}" for i, v in loop)))

    def set_rest(self, inst: str) -> None:
        """The inputs of ``inst`` no read output depends on: set before the step."""
        rest = [p.name for p in self.system.components[inst].interface.of("input")
                if (inst, p.name) not in self.done]
        self.set_inputs(self.builder, inst, rest, self.done)


def _gauss_seidel_point(system, instances, layout: _Layout) -> list:
    """The Gauss-Seidel ops that make the connections of ``system`` consistent at a point.

    The outputs are read in the order of the direct-feedthrough graph (:mod:`orchestrator.graph`),
    every algebraic loop torn and solved (:class:`SolveLoop`); then the inputs of ``instances``
    that no read output depends on are set.
    """
    nodes, edges = feedthrough_graph(system)
    point = _Point(system, layout)
    for comp in strongly_connected(nodes, edges):
        if is_loop(comp, edges):
            point.solve(comp, edges)
        else:
            point.read(comp[0])
    for inst in instances:
        point.set_rest(inst)
    return point.builder.ops


def _jacobi_point(system, outputs, layout: _Layout) -> list:
    """The Jacobi ops of a point: every output of ``outputs`` read first, then every connected
    input set."""
    point = _Point(system, layout)
    for output in outputs:
        point.get(point.builder, output, layout.slot[output])
    for inst in system.components:
        inputs = [p.name for p in system.components[inst].interface.of("input")]
        point.set_inputs(point.builder, inst, inputs, point.done)
    return point.builder.ops


def _fast_groups(system, layout: _Layout) -> list:
    """A :class:`FastGroup` per fast group of ``system.fast_groups``: its sub-point is the
    Gauss-Seidel point of the group's own connections alone."""
    groups = []
    for n, members in system.fast_groups:
        inside = [c for c in system.connections if c.source[0] in members and c.target[0] in members]
        sub = replace(system, connections=inside, record=[])
        groups.append(FastGroup(n, tuple(_gauss_seidel_point(sub, members, layout)),
                                tuple(layout.index[m] for m in members)))
    return groups


def _record_slots(system, layout: _Layout) -> list:
    """The slot of each recorded signal: an output's own, a connected input's source, or, for
    an unconnected input, a new constant slot holding its start value."""
    record = []
    for signal in system.record:
        if system.port(signal).causality == "output":
            record.append(layout.slot[signal])
        elif signal in system.sources:
            record.append(layout.slot[system.sources[signal]])
        else:
            record.append(layout.add(f"{signal[0]}.{signal[1]}",
                                     float(system.components[signal[0]].value(signal[1]))))
    return record


def _instances(system) -> list:
    """An :class:`Instance` per component, in the system's order, with the values set while it
    is initialised."""
    instances = []
    for name, comp in system.components.items():
        ports = comp.interface.ports
        values = [(p, ports[p].setter_type, ports[p].vr, v) for p, v in comp.values.items()]
        reals = {p.vr: p.name for p in ports.values() if p.type == "Real"}
        instances.append(Instance(name, comp.path, values, verify=comp.builtin is not None,
                                  real_names=reals))
    return instances


def make_plan(system) -> Plan:
    """The executable :class:`Plan` of a validated :class:`~orchestrator.system.System`.

    - **Gauss-Seidel** (default): the outputs are ordered by the direct-feedthrough graph
      (:mod:`orchestrator.graph`), so every output is read after the inputs it depends on were
      set in the same communication point: a connection adds no delay. Each algebraic loop is
      solved at every point by Newton's method on a few tear variables (:class:`SolveLoop`).
    - **Jacobi**: every output is read first, then every input set: each connection then
      delays by one communication step (a classic, parallel-friendly scheme).

    Each fast group of ``system.fast_groups`` (``[simulation.substeps]``) becomes a
    :class:`FastGroup`: its sub-point is the Gauss-Seidel point of the group's own connections
    alone, and its instances leave ``plan.do_step``.
    """
    nodes, edges = feedthrough_graph(system)
    layout = _Layout.of(system, nodes)
    warned = []
    if system.method == "jacobi":
        loops = [comp for comp in strongly_connected(nodes, edges) if is_loop(comp, edges)]
        if loops:
            warned.append(jacobi_warning(system, loops))
        point = _jacobi_point(system, nodes, layout)
    else:
        point = _gauss_seidel_point(system, list(system.components), layout)
    groups = _fast_groups(system, layout)
    record = _record_slots(system, layout)
    fast = {i for g in groups for i in g.do_step}
    return Plan(instances=_instances(system), slot_names=layout.names,
                initial=np.array(layout.initial, dtype=np.float64), point=point,
                do_step=tuple(i for i in range(len(system.components)) if i not in fast),
                record=np.array(record, dtype=np.int64),
                record_names=[f"{i}.{v}" for i, v in system.record],
                record_units=[system.port(signal).unit or "" for signal in system.record],
                start=float(system.start), step=float(system.step), n_steps=int(system.n_steps),
                divergence_bound=float(system.divergence_bound), warnings=warned, groups=groups)


def jacobi_warning(system, loops) -> str:
    """The warning for algebraic ``loops`` (lists of output signals) that the Jacobi method
    breaks by a one-step delay per connection instead of solving them."""
    where = system.doc.path or "<config>"
    described = "; ".join(f"{len(comp)} signals: {', '.join(f'{i}.{v}' for i, v in comp[:4])}"
                          + (", ..." if len(comp) > 4 else "") for comp in loops)
    return (f"{where}: simulation.method = \"jacobi\" cannot solve the algebraic loop"
            f"{'s' if len(loops) > 1 else ''} of this system ({described}): it breaks each "
            "connection by a one-step delay and does not iterate, which makes loops like the "
            "shipped ones diverge (docs/conventions.md, discrete time, rule 3). Use "
            "method = \"gauss-seidel\" (the default), which solves them exactly.")


def explain(plan: Plan, system) -> str:
    """The plan as text (``telecosim run --explain``): the instances and their steps, the
    operations of a communication point (loops with their tears and Newton settings), the
    fast groups' sub-points, and what a fast group holds and what is sampled from it."""
    names = [inst.name for inst in plan.instances]
    rate = {names[i]: g.n for g in plan.groups for i in g.do_step}
    width = max(len(n) for n in names)
    lines = [f"plan of {system.doc.path or '<config>'}: {len(names)} instances, {system.method}, "
             f"{plan.n_steps} steps of {plan.step:g} s (t = {plan.start:g} .. "
             f"{plan.start + plan.n_steps * plan.step:g} s), t_k = start + k * step",
             "instances:"]
    for name in names:
        n = rate.get(name, 1)
        step = f"step/{n} = {plan.step / n:g} s (fast group)" if n > 1 else f"step = {plan.step:g} s"
        lines.append(f"  {name:<{width}}  {system.components[name].interface.model:<16} {step}")

    def ports(inst, vrs):
        return ", ".join(f"{names[inst]}.{plan.instances[inst].real_names.get(v, v)}" for v in vrs)

    def operations(point, indent):
        out = []
        for number, op in enumerate(point, 1):
            head = f"{indent}{number}. "
            if isinstance(op, SolveLoop):
                tears = ", ".join(plan.slot_names[u] for u in op.unknowns)
                out.append(f"{head}algebraic loop through {', '.join(op.signals)}: Newton on the "
                           f"tear{'s' if len(op.unknowns) > 1 else ''} {tears} (tolerance "
                           f"{op.tolerance:g}, at most {op.max_iterations} iterations), evaluating")
                out += operations(op.ops, indent + "     ")
            elif isinstance(op, Get):
                out.append(f"{head}get {ports(op.instance, op.vrs)}")
            else:
                sources = ", ".join(plan.slot_names[s].removesuffix(":computed") for s in op.slots)
                out.append(f"{head}set {ports(op.instance, op.vrs)} <- {sources}")
        return out

    lines.append(f"communication point t_k (every {plan.step:g} s), then the record row:")
    lines += operations(plan.point, "  ")
    lines.append(f"step: fmi2DoStep(t_k, {plan.step:g} s) of {', '.join(names[i] for i in plan.do_step) or '(none)'}")
    for number, group in enumerate(plan.groups, 1):
        members = [names[i] for i in group.do_step]
        h = plan.step / group.n
        lines.append(f"fast group {number} ({', '.join(members)}): {group.n} substeps of {h:g} s at "
                     f"t_kj = t_k + j * {h:g} s, j = 0 .. {group.n - 1}")
        lines.append(f"  sub-point before substeps j = 1 .. {group.n - 1} (the group's own connections):")
        lines += operations(group.point, "    ") or ["    (none: no connection inside the group)"]
        lines.append(f"  substep: fmi2DoStep(t_kj, {h:g} s) of {', '.join(members)}")
        held = [c.text.replace(" ", "") for c in system.connections
                if c.target[0] in members and c.source[0] not in members]
        sampled = [c.text.replace(" ", "") for c in system.connections
                   if c.source[0] in members and c.target[0] not in members]
        lines.append(f"  held from t_k (zero-order hold): {', '.join(held) or '(none)'}")
        lines.append(f"  sampled at t_k only: {', '.join(sampled) or '(none)'}")
    return "\n".join(lines)
