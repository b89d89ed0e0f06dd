"""The linear model of each shipped component: a :class:`Block` of maps per communication point.

Every shipped component is linear with a known discretisation (``docs/components.md``): at a
point its outputs are linear in its memory, its inputs and its sources, and so is what
``fmi2DoStep`` commits (:class:`Maps`). :func:`block` gives the :class:`Block` of one instance,
:data:`BLOCKS` the model of each component, and :class:`NotLinear` says why an instance has none
(not a shipped component, an unknown mode, a nonlinear option switched on).
:func:`orchestrator.analysis.sampled.sampled_loop` closes the loop of a system from them
(``docs/analysis.md``, "The sampled loop").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .scattering import rotation, wave_variables

#: The DelayChannel snaps interpolation weights this close to 0 or 1 (``SNAP`` in its model.c).
SNAP = 1e-9
#: A point within this fraction of ``T_s`` of a sample instant is that instant (``DEVICE_SNAP``
#: of components/common/sampled_device.h).
DEVICE_SNAP = 1e-6


class NotLinear(Exception):
    """An instance the sampled model cannot represent: run the co-simulation instead.

    Parameters
    ----------
    instance : str
        The instance name.
    why : str
        What makes it not linear time-invariant (or unknown).
    """

    def __init__(self, instance: str, why: str):
        self.instance, self.why = instance, why
        super().__init__(f"instance '{instance}': {why}")


@dataclass(frozen=True)
class Maps:
    """One block at one communication point, linear in its memory ``s``, inputs ``u`` and
    sources ``e`` (exogenous signals inside it)::

        y = C s + D u + E e,        s+ = A s + B u + F e

    ``y`` is evaluated with the final inputs of the point and ``s+`` is what ``fmi2DoStep``
    commits with the same inputs.
    """

    A: np.ndarray
    B: np.ndarray
    F: np.ndarray
    C: np.ndarray
    D: np.ndarray
    E: np.ndarray


@dataclass(frozen=True)
class Block:
    """The linear model of one instance.

    Attributes
    ----------
    states : tuple of str
        Labels of the memory ``s``.
    positions : frozenset of str
        The labels that are positions (integrals of a velocity): candidates for drift.
    inputs, outputs : tuple of str
        The instance's Real inputs and outputs (port names).
    sources : tuple of str
        Exogenous signals produced inside the instance (the Human's intended motion).
    initial : ndarray
        The memory at ``t_0``.
    startup : tuple of Maps
        The maps of points ``0 .. len(startup) - 1``; ``regular`` from then on.
    regular : Maps or tuple of Maps
        The maps of every later point, or a cycle of them: point ``k`` takes
        ``regular[k % len(regular)]`` (a block that samples every ``n`` points: the HSI and the
        pd slave with ``T_s = n h``, whose sample points are ``k % n == 0``).
    """

    states: tuple
    positions: frozenset
    inputs: tuple
    outputs: tuple
    sources: tuple
    initial: np.ndarray
    startup: tuple
    regular: Maps | tuple

    def maps(self, k: int) -> Maps:
        """The maps at communication point ``k`` (``k`` alone decides them)."""
        if k < len(self.startup):
            return self.startup[k]
        return self.regular[k % self.period] if isinstance(self.regular, tuple) else self.regular

    @property
    def period(self) -> int:
        """The length of the cycle of the regular maps (1: time-invariant from the startup on)."""
        return len(self.regular) if isinstance(self.regular, tuple) else 1


# ---------------------------------------------------------------- discretisations

def trapezoid(a: np.ndarray, b: np.ndarray, h: float) -> tuple:
    """``N = (I - a h/2)^-1 (I + a h/2)`` and ``G = (I - a h/2)^-1 b h/2``: the trapezoidal
    step of ``components/common/lti_env.c``, ``x_{k+1} = N x_k + G (v_k + v_{k+1})``."""
    lhs = np.eye(len(a)) - 0.5 * h * a
    return np.linalg.solve(lhs, np.eye(len(a)) + 0.5 * h * a), np.linalg.solve(lhs, 0.5 * h * b)


def zero_order_hold(a: np.ndarray, b: np.ndarray, h: float) -> tuple:
    """``Phi = e^{a h}``, ``Gamma = int_0^h e^{a s} ds b``: the exact step with the inputs held
    (the ``zoh`` schemes, input derivatives not given)."""
    n, m = b.shape
    generator = np.zeros((n + m, n + m))
    generator[:n, :n], generator[:n, n:] = a, b
    step = scipy.linalg.expm(generator * h)
    return step[:n, :n], step[:n, n:]


def _maps(A, B, F, C, D, E) -> Maps:
    """:class:`Maps` of float arrays (every one 2-D, possibly empty)."""
    return Maps(*(np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, B, F, C, D, E)))


def _trapezoid_block(*, a, b, h, drive, x0, out_z, out_u, names, states, positions,
                     difference=None, track=False) -> Block:
    """The :class:`Block` of an ``LtiEnv`` (``components/common/lti_env.c``).

    The memory is ``s = [x, (pos,) v_prev]``: the committed state, the integral of the first
    LTI input when ``track`` (an environment's ``x_e``, an ideal slave's ``x_s``) and the LTI
    inputs of the previous point. At a point the state is completed with the inputs ``v`` of
    that point, ``z = [x_now, (pos_now)] = Z_s s + Z_v v`` (at ``t_0``, with no step yet,
    ``z`` is the committed state) and the step commits ``s+ = [z, v]``.

    Parameters
    ----------
    a, b : array_like
        ``x' = a x + b v`` (``n x n``, ``n x ni``).
    h : float
        The step.
    drive : ndarray
        ``v = drive u`` from the block's inputs ``u`` (``ni x len(inputs)``).
    x0 : sequence of float
        The committed state at ``t_0``.
    out_z, out_u : ndarray
        ``y = out_z z + out_u u (+ difference (v - v_prev) / h)``.
    names : tuple
        ``(inputs, outputs)`` port names.
    states : list of str
        Memory labels (``n``, ``pos`` when tracked, then the ``ni`` previous inputs).
    positions : set of str
        The labels that are positions.
    difference : ndarray, optional
        Rows of a backward difference of ``v`` (a mass term), 0 at ``t_0``.
    track : bool
        Whether ``pos`` is part of the memory.
    """
    n, ni, p = len(x0), drive.shape[0], int(track)
    N, G = trapezoid(np.asarray(a, dtype=float).reshape(n, n),
                     np.asarray(b, dtype=float).reshape(n, ni), h)
    size = n + p + ni
    difference = np.zeros((len(out_z), ni)) if difference is None else difference
    first = np.eye(1, ni)

    def maps(started: bool) -> Maps:
        Zs, Zv = np.zeros((n + p, size)), np.zeros((n + p, ni))
        if started:
            Zs[:n, :n], Zs[:n, n + p:], Zv[:n] = N, G, G
            if track:
                Zs[n, n], Zs[n, n + p:], Zv[n] = 1.0, 0.5 * h * first, 0.5 * h * first
        else:
            Zs[:, :n + p] = np.eye(n + p)
        rate = difference / h if started else 0.0 * difference
        prev = np.eye(ni, size, n + p)
        A = np.vstack([Zs, np.zeros((ni, size))])
        B = np.vstack([Zv @ drive, drive])
        C = out_z @ Zs - rate @ prev
        D = (out_z @ Zv + rate) @ drive + out_u
        return _maps(A, B, np.zeros((size, 0)), C, D, np.zeros((len(C), 0)))

    initial = np.zeros(size)
    initial[:n] = x0
    return Block(tuple(states), frozenset(positions), *names, (), initial, (maps(False),), maps(True))


# ---------------------------------------------------------------- components

def _human(comp, h: float) -> Block:
    """``f_h = K_h (x_d - x_m) + B_h (xdot_d - xdot_m) + m_h (xddot_d - xddot_m)``, the
    intended motion ``(x_d, xdot_d, xddot_d)`` exogenous; ``xddot_m`` the backward difference
    of ``xdot_m`` (0 at ``t_0``), whose previous value is the memory when ``m_h > 0``."""
    K, B, m = (float(comp.value(p)) for p in ("K_h", "B_h", "m_h"))
    E = [[K, B, m], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    n = 1 if m > 0 else 0

    def maps(started: bool) -> Maps:
        accel = m / h if started else 0.0
        C = np.array([[accel], [0.0], [0.0]])[:, :n]
        D = [[-K, -B - accel], [0.0, 0.0], [0.0, 0.0]]
        return _maps(np.zeros((n, n)), np.array([[0.0, 1.0]])[:n], np.zeros((n, 3)), C, D, E)

    return Block(("xdot_m[k-1]",)[:n], frozenset(), ("x_m", "xdot_m"), ("f_h", "x_d", "xdot_d"),
                 ("x_d", "xdot_d", "xddot_d"), np.zeros(n), (maps(False),), maps(True))


def _hsi(comp, h: float) -> Block:
    """``m_d xddot = f_h - f_act - b_d xdot``, scheme ``trapezoid`` (``f_act = f_m``, the outputs
    the true motion) or ``zoh`` (the physical device: :func:`_sampled_device`)."""
    m, b = float(comp.value("m_d")), float(comp.value("b_d"))
    x0 = [float(comp.value("x0")), float(comp.value("v0"))]
    inputs, outputs = ("f_h", "f_m"), ("x_m", "xdot_m", "f_sensor", "x_handle", "xdot_handle")
    scheme = comp.choice("scheme")
    if scheme not in ("trapezoid", "zoh"):
        raise NotLinear(comp.name, f"HSI scheme {scheme!r} is unknown (trapezoid or zoh)")
    if scheme == "trapezoid":
        _ideal_device(comp, "scheme = trapezoid")
    if scheme == "zoh":
        def displayed(xm, vm):
            return np.zeros(len(xm[0])), np.array([0.0, 1.0])  # the DAC latches f_m

        def out(s_rows, xm, vm):  # x_m, xdot_m measured; f_sensor = f_h; the true motion
            x, v = s_rows
            return (np.vstack([xm[0], vm[0], 0 * x, x, v]),
                    np.vstack([xm[1], vm[1], [1.0, 0.0], [0.0, 0.0], [0.0, 0.0]]))

        return _sampled_device(comp, h, m=m, b=b, x0=x0, inputs=inputs, outputs=outputs,
                               external=np.array([1.0, 0.0]), sign=-1.0, command=displayed,
                               out=out, labels=("x_handle", "xdot_handle"))
    a, g = np.array([[0.0, 1.0], [0.0, -b / m]]), np.array([[0.0], [1.0 / m]])
    sensor = np.zeros((5, 2))
    sensor[2, 0] = 1.0
    state = np.vstack([np.eye(2), [0.0, 0.0], np.eye(2)])
    return _trapezoid_block(a=a, b=g, h=h, drive=np.array([[1.0, -1.0]]), x0=x0, out_z=state,
                            out_u=sensor, names=(inputs, outputs),
                            states=["x_m", "xdot_m", "(f_h-f_m)[k-1]"], positions={"x_m"})


def _ideal_device(comp, setting: str) -> None:
    """The sensor and DAC options are at their defaults (the FMU refuses them in ``setting``)."""
    if comp.choice("velocity") != "sampled":
        raise NotLinear(comp.name, f"{comp.builtin} velocity = {comp.choice('velocity')!r} in "
                        f"{setting}: the FMU refuses it (the options belong to scheme zoh)")
    for name in ("counts_per_metre", "f_max", "T_s"):
        if float(comp.value(name)) != 0.0:
            raise NotLinear(comp.name, f"{comp.builtin} {name} = {comp.value(name)} in {setting}: "
                            "the FMU refuses it (the options belong to scheme zoh)")


def samples_per_period(comp, h: float) -> int:
    """``T_s`` of an HSI or pd slave as a whole number ``n`` of the block's steps ``h`` (1 for
    ``T_s = 0``); within the FMU's snapping (``DEVICE_SNAP`` of sampled_device.h), else
    :class:`NotLinear` (the FMU refuses the steps that would pass a sample instant)."""
    T_s = float(comp.value("T_s"))
    if T_s == 0.0:
        return 1
    n = round(T_s / h)
    if n < 1 or abs(T_s - n * h) > DEVICE_SNAP * T_s:
        raise NotLinear(comp.name, f"{comp.builtin} T_s = {T_s:g} is not a whole number of its "
                        f"steps h = {h:g}: the FMU refuses a step that passes a sample instant")
    return n


def _sampled_device(comp, h: float, *, m, b, x0, inputs, outputs, external, sign, command, out,
                    labels, extra=()) -> Block:
    """The physical device (``components/common/sampled_device``, docs/components.md "The
    sampled device") as maps periodic in the point index ``k``.

    The memory is ``s = [x, v, x_meas, v_meas, f_act, *extra]``: the true motion, the last
    sample's measurements and the DAC's held force. At a sample point (``k % n == 0``, ``n``
    :func:`samples_per_period`) the measurements are new (linear rows over ``s``: the encoder
    reads ``x``; the velocity is ``v``, the difference ``(x - x_meas)/T`` or its low-pass, and
    ``v`` at ``k = 0``) and the DAC latches ``command``; elsewhere all three are held. Over each
    step ``[x, v]+ = Phi [x, v] + Gamma (external u + sign f_act)`` (scipy's ZOH step). What no
    output can see is pruned from the memory (e.g. the held force when ``n = 1``). The encoder's
    resolution and the DAC's saturation are not linear: :class:`NotLinear`.

    Parameters
    ----------
    m, b : float
        The mass and its viscous friction.
    x0 : sequence of 2 float
        The initial position and velocity.
    inputs, outputs : tuple of str
        The block's ports.
    external : ndarray
        The external force on the mass as a row over the inputs.
    sign : float
        The sign of the DAC's force on the mass.
    command : callable
        ``command(x_meas, v_meas) -> (s_row, u_row)``: the force sent at a sample, from the new
        measurements (each a pair of rows over ``s`` and the inputs).
    out : callable
        ``out((x_row, v_row), x_meas, v_meas) -> (C, D)`` of the outputs.
    labels : tuple of str
        The labels of ``x`` and ``v``.
    extra : sequence of (label, is_position, update)
        More memory, changed at the samples only: ``update(x_meas, v_meas) -> (s_row, u_row)``
        of its next value (the pd slave's ``x_cmd``).
    """
    for name, why in (("counts_per_metre", "the encoder's counts quantise the position"),
                      ("f_max", "the DAC saturates the force")):
        if float(comp.value(name)) != 0.0:
            raise NotLinear(comp.name, f"{comp.builtin} {name} = {comp.value(name)}: {why}, which "
                            "is not linear")
    velocity = comp.choice("velocity")
    if velocity not in ("sampled", "difference", "filtered"):
        raise NotLinear(comp.name, f"{comp.builtin} velocity {velocity!r} is unknown")
    n = samples_per_period(comp, h)
    T = n * h
    alpha = -math.expm1(-2.0 * math.pi * float(comp.value("f_c")) * T)
    phi, gamma = zero_order_hold(np.array([[0.0, 1.0], [0.0, -b / m]]), np.array([[0.0], [1.0 / m]]), h)
    size, ni = 5 + len(extra), len(inputs)
    X, V, XM, VM, F = range(5)
    unit = np.eye(size)
    none = np.zeros(ni)

    def maps(first: bool, sample: bool) -> Maps:
        if sample:
            xm = (unit[X], none)
            if first or velocity == "sampled":
                vm = (unit[V], none)
            else:
                rate = (unit[X] - unit[XM]) / T
                vm = (rate if velocity == "difference" else unit[VM] + alpha * (rate - unit[VM]), none)
            f = command(xm, vm)
        else:
            xm, vm, f = (unit[XM], none), (unit[VM], none), (unit[F], none)
        A, B = unit.copy(), np.zeros((size, ni))
        A[:2] = 0.0
        A[:2, :2] = phi
        A[:2] += gamma * sign * f[0]
        B[:2] = gamma * (external + sign * f[1])
        for row, (s_row, u_row) in ((XM, xm), (VM, vm), (F, f)):
            A[row], B[row] = s_row, u_row
        for j, (_, _, update) in enumerate(extra):
            if sample:
                A[5 + j], B[5 + j] = update(xm, vm)
        C, D = out((unit[X], unit[V]), xm, vm)
        return _maps(A, B, np.zeros((size, 0)), C, D, np.zeros((len(C), 0)))

    cycle = tuple(maps(False, p == 0) for p in range(n))
    startup = (maps(True, True),) if velocity != "sampled" else ()
    states = (*labels, "x_meas[held]", "v_meas[held]", "f_act[held]", *(e[0] for e in extra))
    positions = {labels[0], "x_meas[held]"} | {e[0] for e in extra if e[1]}
    initial = np.zeros(size)
    initial[:2] = x0
    return _pruned(Block(states, frozenset(positions), inputs, outputs, (), initial, startup,
                         cycle if n > 1 else cycle[0]))


def _pruned(block: Block) -> Block:
    """``block`` without the memory no output can see (directly or through other memory)."""
    every = list(block.startup) + list(block.regular if block.period > 1 else [block.regular])
    seen = np.zeros(len(block.states), dtype=bool)
    for m in every:
        seen |= np.any(m.C != 0.0, axis=0)
    while True:
        more = seen.copy()
        for m in every:
            more |= np.any(m.A[seen] != 0.0, axis=0)
        if np.array_equal(more, seen):
            break
        seen = more
    keep = np.nonzero(seen)[0]

    def cut(m: Maps) -> Maps:
        return _maps(m.A[np.ix_(keep, keep)], m.B[keep], m.F[keep], m.C[:, keep], m.D, m.E)

    states = tuple(block.states[j] for j in keep)
    regular = tuple(map(cut, block.regular)) if block.period > 1 else cut(block.regular)
    return Block(states, frozenset(block.positions & set(states)), block.inputs, block.outputs,
                 block.sources, block.initial[keep], tuple(map(cut, block.startup)), regular)


def _scattering_matrix(comp) -> np.ndarray:
    """``M = R(theta) B`` as the blocks compute it (mode ``wave``: standard wave variables)."""
    mode = comp.choice("mode")
    if mode == "wave":
        B, theta = wave_variables(float(comp.value("b")))
    elif mode == "generalized":
        B = np.array([[comp.value("b11"), comp.value("b12")], [comp.value("b21"), comp.value("b22")]],
                     dtype=float)
        theta = float(comp.value("theta"))
    else:
        raise NotLinear(comp.name, f"scattering mode {mode!r} is unknown (generalized or wave)")
    return rotation(theta) @ B


def _scattering_left(comp, h: float) -> Block:
    """With the scaled velocity ``v = s_v xdot_m``: ``f = (v_l - mu21 v) / mu22``,
    ``u_l = mu11 v + mu12 f``, ``f_m = s_f f`` (static)."""
    (m11, m12), (m21, m22) = _scattering_matrix(comp)
    s_v, s_f = float(comp.value("s_v")), float(comp.value("s_f"))
    force = np.array([-m21 * s_v / m22, 1.0 / m22])  # f from (xdot_m, v_l)
    D = np.vstack([s_f * force, np.array([m11 * s_v, 0.0]) + m12 * force])
    return _static(("xdot_m", "v_l"), ("f_m", "u_l"), D)


def _scattering_right(comp, h: float) -> Block:
    """``xdot_s = (u_r - mu12 f_e) / mu11``, ``v_r = mu21 xdot_s + mu22 f_e`` (static)."""
    (m11, m12), (m21, m22) = _scattering_matrix(comp)
    xdot_s = np.array([1.0 / m11, -m12 / m11])
    D = np.vstack([xdot_s, m21 * xdot_s + np.array([0.0, m22])])
    return _static(("u_r", "f_e"), ("xdot_s", "v_r"), D)


def _static(inputs: tuple, outputs: tuple, D: np.ndarray) -> Block:
    """A block without memory: ``y = D u``."""
    regular = _maps(np.zeros((0, 0)), np.zeros((0, len(inputs))), np.zeros((0, 0)),
                    np.zeros((len(outputs), 0)), D, np.zeros((len(outputs), 0)))
    return Block((), frozenset(), inputs, outputs, (), np.zeros(0), (), regular)


def delay_steps(T: float, h: float) -> tuple:
    """A delay ``T`` as ``(n, f)``: ``T = (n + f) h`` with ``0 <= f < 1``, ``f = 0`` within the
    channel's snapping of interpolation weights (``SNAP``)."""
    steps = T / h
    if abs(steps - round(steps)) <= SNAP:
        return round(steps), 0.0
    return math.floor(steps), steps - math.floor(steps)


def _delay_line(T: float, h: float) -> tuple:
    """A delay as a shift register: its length ``L``, the output row over ``[current, r_1 .. r_L]``
    (``r_j`` the input ``j`` points ago) and the first point ``K`` at which it delivers.

    ``delayed`` in the DelayChannel's model.c interpolates linearly between the stored samples
    and the current input: ``(1 - f) r_n + f r_{n+1}`` (``r_0`` the current input). Before the
    first sample has arrived (``t_k - T < t_0``, and at ``t_0`` for any ``T > 0``) it returns 0.
    """
    n, f = delay_steps(T, h)
    length = n + (f > 0)
    row = np.zeros(length + 1)
    row[n] += 1.0 - f
    if f > 0:
        row[n + 1] += f
    first = 0 if T == 0 else (n + 1 if f > 0 else 1)
    return length, row, first


def _channel(comp, h: float) -> Block:
    """``u_r = u_l(t - T1) + d + d_b``, ``v_l = v_r(t - T2)``; the built-in disturbance ``d_b``
    (``d_kind`` step or sine) is a source. Jitter, loss and noise are refused (not LTI)."""
    for name in ("jitter1", "jitter2", "loss1", "loss2"):
        if float(comp.value(name)) != 0.0:
            raise NotLinear(comp.name, f"{comp.builtin} {name} = {comp.value(name)} is switched on: "
                            "a random delay or packet loss is not linear time-invariant")
    kind = comp.choice("d_kind")
    if kind not in ("none", "step", "sine"):
        raise NotLinear(comp.name, f"{comp.builtin} d_kind = {kind!r}: only none, step and sine "
                        "(an exogenous d_b) are linear time-invariant")
    lines = [_delay_line(float(comp.value(T)), h) for T in ("T1", "T2")]
    (L1, row1, K1), (L2, row2, K2) = lines
    size = L1 + L2

    def maps(k: int) -> Maps:
        C, D = np.zeros((2, size)), np.zeros((2, 3))  # inputs u_l, v_r, d
        if k >= K1:
            D[0, 0], C[0, :L1] = row1[0], row1[1:]
        if k >= K2:
            D[1, 1], C[1, L1:] = row2[0], row2[1:]
        D[0, 2] = 1.0
        A, B = np.zeros((size, size)), np.zeros((size, 3))
        for start, length, port in ((0, L1, 0), (L1, L2, 1)):
            if length:
                B[start, port] = 1.0
                A[start + 1:start + length, start:start + length - 1] = np.eye(length - 1)
        return _maps(A, B, np.zeros((size, 1)), C, D, [[1.0], [0.0]])

    labels = [f"u_l[k-{j}]" for j in range(1, L1 + 1)] + [f"v_r[k-{j}]" for j in range(1, L2 + 1)]
    startup = tuple(maps(k) for k in range(max(K1, K2)))
    return Block(tuple(labels), frozenset(), ("u_l", "v_r", "d"), ("u_r", "v_l"), ("d_b",),
                 np.zeros(size), startup, maps(max(K1, K2)))


def _tdpa_channel(comp, h: float) -> Block:
    """A TdpaChannel as its passive-off part: the DelayChannel of its lanes, without ``d``.

    Exact for lanes = "wave" at constant delays of whole steps with no disturbance: each end's
    input energy then reaches the other end with the very waves that carry it, so every
    controller's check ``E_out + h u^2/2 <= R`` holds with equality, in floating point too, and
    the controllers never act (``docs/components.md``, TdpaChannel). The energy bookkeeping
    (quadratic, and acting on nothing while idle) and the disturbances (``d``, ``d_b``, both 0) are
    left out. :func:`~orchestrator.analysis.sampled.sampled_loop` also checks
    that the waves sent at the first point are 0 (the senders give that point no weight) and
    that ``d`` stays 0. Anything else switches the controllers: :class:`NotLinear`.
    """
    lanes = comp.choice("lanes")
    if lanes != "wave":
        raise NotLinear(comp.name, f"TdpaChannel lanes = {lanes!r}: its passivity controllers "
                        "switch on whenever the position-force channel generates energy, which it "
                        "does at any delay; a switching system is not linear")
    if comp.choice("d_kind") != "none":
        raise NotLinear(comp.name, f"TdpaChannel d_kind = {comp.choice('d_kind')!r}: a disturbance "
                        "adds energy to the forward wave that the HSI side never sent, and the "
                        "controller removes it (switching, not linear)")
    for T in ("T1", "T2"):
        if delay_steps(float(comp.value(T)), h)[1]:
            raise NotLinear(comp.name, f"TdpaChannel {T} = {comp.value(T)} is not a whole number of "
                            "steps: interpolated waves keep the controllers idle only up to rounding "
                            "(the passive-off model would not be exact)")
    line = _channel(comp, h)  # raises NotLinear for jitter and loss
    keep = [0, 1]             # inputs u_l, v_r: without d (and without the source d_b, none)

    def without_d(m: Maps) -> Maps:
        return _maps(m.A, m.B[:, keep], m.F[:, :0], m.C, m.D[:, keep], m.E[:, :0])

    return Block(line.states, line.positions, ("u_l", "v_r"), line.outputs, (), line.initial,
                 tuple(without_d(m) for m in line.startup), without_d(line.regular))


def _teleoperator(comp, h: float) -> Block:
    """Mode ``ideal`` (``xdot_s = xdot_cmd``, ``x_s`` its trapezoidal integral) or ``pd``
    (``m_s xddot_s = F - b_s xdot_s - f_env``): scheme ``trapezoid``, the continuous law
    ``F = Kd (xdot_cmd - xdot_s) + Kp (x_cmd - x_s)``, or ``zoh``, the physical slave
    (:func:`_sampled_device`: that law at the samples on the measurements, ``x_cmd+ = x_cmd +
    T xdot_cmd``); ``f_e = f_env``."""
    mode, scheme = comp.choice("mode"), comp.choice("scheme")
    if mode not in ("ideal", "pd"):
        raise NotLinear(comp.name, f"Teleoperator mode {mode!r} is unknown (ideal or pd)")
    if scheme not in ("trapezoid", "zoh"):
        raise NotLinear(comp.name, f"Teleoperator scheme {scheme!r} is unknown (trapezoid or zoh)")
    inputs, outputs = ("xdot_cmd", "f_env"), ("xdot_s", "x_s", "f_e")
    measured = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    if mode == "ideal" or scheme == "trapezoid":
        _ideal_device(comp, f"mode {mode}, scheme {scheme}")
    if mode == "ideal":
        follow = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])  # xdot_s = xdot_cmd, f_e = f_env
        return _trapezoid_block(a=np.zeros((0, 0)), b=np.zeros((0, 1)), h=h, drive=np.eye(1, 2),
                                x0=[], out_z=np.array([[0.0], [1.0], [0.0]]), out_u=follow,
                                names=(inputs, outputs), states=["x_s", "xdot_cmd[k-1]"],
                                positions={"x_s"}, track=True)
    ms, bs, Kp, Kd = (float(comp.value(p)) for p in ("m_s", "b_s", "Kp", "Kd"))
    if scheme == "zoh":
        T = samples_per_period(comp, h) * h
        x_cmd = 5  # the memory index of x_cmd (after the device's five)

        def pd(xm, vm):
            s_row = Kp * (np.eye(6)[x_cmd] - xm[0]) - Kd * vm[0]
            return s_row, np.array([Kd, 0.0]) - Kp * xm[1] - Kd * vm[1]

        def integrate(xm, vm):
            return np.eye(6)[x_cmd], np.array([T, 0.0])

        def out(s_rows, xm, vm):  # the true motion; f_e = f_env
            x, v = s_rows
            return np.vstack([v, x, 0 * x]), measured

        return _sampled_device(comp, h, m=ms, b=bs, x0=[0.0, 0.0], inputs=inputs, outputs=outputs,
                               external=np.array([0.0, -1.0]), sign=1.0, command=pd, out=out,
                               labels=("x_s", "xdot_s"), extra=[("x_cmd", True, integrate)])
    a = np.array([[0.0, 1.0, 0.0], [-Kp / ms, -(Kd + bs) / ms, Kp / ms], [0.0, 0.0, 0.0]])
    g = np.array([[0.0, 0.0], [Kd / ms, -1.0 / ms], [1.0, 0.0]])
    pick = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # xdot_s, x_s from z
    return _trapezoid_block(a=a, b=g, h=h, drive=np.eye(2), x0=[0.0] * 3, out_z=pick,
                            out_u=measured, names=(inputs, outputs),
                            states=["x_s", "xdot_s", "x_cmd", "xdot_cmd[k-1]", "f_env[k-1]"],
                            positions={"x_s", "x_cmd"})


def _environment_model(comp) -> tuple:
    """``(a, b, c, d, mass, labels, positions)`` of ``Z_e = mass s + c (sI - a)^-1 b + d`` as the
    environment's model.c sets up its ``LtiEnv``."""
    p = {name: float(comp.value(name)) for name in comp.interface.ports
         if comp.interface.ports[name].causality == "parameter"}
    if comp.builtin in ("SpringDamper", "MassSpringDamper"):
        return ([[0.0]], [[1.0]], [p["k"]], p["b"], p.get("m", 0.0), ["spring"], {"spring"})
    k, d, M, K, D = p["k"], p["d"], p["M"], p["K"], p["D"]
    a = [[0.0, 0.0, -1.0], [0.0, 0.0, 1.0], [k / M, -K / M, -(d + D) / M]]
    return (a, [[1.0], [0.0], [d / M]], [k, 0.0, -d], d, p["m"], ["y", "X", "V"], {"y", "X"})


def _environment(comp, h: float) -> Block:
    """``f_e = m dv/dt + Z_p v``: Tustin proper part, backward-difference mass (0 at ``t_0``);
    ``x_e`` the trapezoidal integral of ``xdot_s``."""
    a, b, c, d, mass, labels, positions = _environment_model(comp)
    n = len(a)
    out_z = np.zeros((2, n + 1))
    out_z[0, :n], out_z[1, n] = c, 1.0
    return _trapezoid_block(a=a, b=b, h=h, drive=np.eye(1), x0=[0.0] * n, out_z=out_z,
                            out_u=np.array([[d], [0.0]]), names=(("xdot_s",), ("f_e", "x_e")),
                            states=labels + ["x_e", "xdot_s[k-1]"], positions=positions | {"x_e"},
                            difference=np.array([[mass], [0.0]]), track=True)


#: The linear model of each shipped component.
BLOCKS = {"Human": _human, "HSI": _hsi, "ScatteringLeft": _scattering_left,
          "ScatteringRight": _scattering_right, "DelayChannel": _channel,
          "Teleoperator": _teleoperator, "SpringDamper": _environment,
          "MassSpringDamper": _environment, "EyeTissue": _environment}


#: Components modelled by a part of their ports only, exactly where the rest cannot act (the
#: TdpaChannel as its passive-off DelayChannel; :func:`~orchestrator.analysis.sampled.sampled_loop`
#: checks the conditions).
PASSIVE_OFF = {"TdpaChannel": _tdpa_channel}


def block(comp, h: float) -> Block:
    """The :class:`Block` of one instance of a system (raises :class:`NotLinear`)."""
    if comp.builtin in PASSIVE_OFF:
        return PASSIVE_OFF[comp.builtin](comp, h)
    if comp.builtin not in BLOCKS:
        raise NotLinear(comp.name, f"{comp.fmu!r} is not a shipped component: its equations are "
                        "unknown to the sampled model")
    return BLOCKS[comp.builtin](comp, h)
