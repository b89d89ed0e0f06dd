"""The sampled loop: the linear discrete-time model of exactly what the co-simulation computes.

Every shipped component is linear with a known discretisation (``docs/components.md``), and the
plan's arithmetic (``orchestrator/plan.py``) is fixed: Gauss-Seidel solves each algebraic loop at
every communication point, Jacobi delays every connection by one step. :func:`sampled_loop`
writes the whole co-simulation of a system as one state-space recursion over the communication
points ``t_k = start + k h``::

    x_{k+1} = A x_k + B w_k,        y_k = C x_k + D w_k        (k >= K)

where ``x_k`` is what the components remember entering point ``k`` (their committed states, the
inputs of the previous point, the channel's stored samples; with Jacobi also every input as it
was set at the previous point), ``w_k`` the exogenous signals at ``t_k`` and ``y_k`` every output
and every input of every instance at ``t_k``. The first ``K`` points differ (a trapezoidal
block has no step yet at ``t_0``, a channel has nothing to deliver before the first sample
arrives): their maps are in :attr:`SampledLoop.startup`, so that :meth:`SampledLoop.simulate`
reproduces a co-simulation point by point. The construction is in ``docs/analysis.md``
("The sampled loop").

Examples
--------
>>> from orchestrator.system import load_system
>>> loop = sampled_loop(load_system("configs/eye_surgery.toml"))
>>> round(loop.spectral_radius(), 4)             # drift modes set apart
0.9923
>>> [sorted(mode) for mode in loop.drift_modes()]
[['teleoperator.x_s'], ['environment.X', 'environment.y', 'hsi.x_m'], ['environment.x_e']]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from .scattering import rotation, wave_variables

#: Singular values of ``A - I`` below this (relative to its largest) span the drift modes.
DRIFT_TOLERANCE = 1e-10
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


@dataclass
class SampledLoop:
    """The closed loop of a system as ``x+ = A x + B w``, ``y = C x + D w`` (module docstring).

    Attributes
    ----------
    A, B, C, D : ndarray
        The maps of every point ``k >= len(startup)``.
    startup : list of tuple
        ``(A_k, B_k, C_k, D_k)`` of the first points.
    x0 : ndarray
        The state at ``t_0`` (the components' initial values).
    h : float
        The communication step (s).
    state_names, input_names, output_names : list of str
        ``"instance.label"``; inputs are the unconnected inputs (the co-simulation holds them at
        their start value) and the sources; outputs are every output and input of every
        instance (a connected input equals its source, as the co-simulation records it).
    input_values : ndarray
        The exogenous values the co-simulation holds: start values of the unconnected inputs,
        0 for the sources.
    positions : list of int
        Indices of the position states (integrals of a velocity).
    substeps : dict
        ``{instance: n}`` of the fast groups (``[simulation.substeps]``): their blocks step at
        ``h/n`` and the maps above span the ``n`` substeps of each step; a fast block's source
        ``name`` is then sampled at every substep, ``name`` at ``t_k`` and ``name@j`` at
        ``t_k + j h/n`` (``j = 1 .. n-1``), each an input of its own.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    startup: list
    x0: np.ndarray
    h: float
    state_names: list
    input_names: list
    output_names: list
    input_values: np.ndarray
    positions: list
    substeps: dict = field(default_factory=dict)

    def drift_basis(self) -> np.ndarray:
        """Orthonormal basis (columns) of the drift modes: the fixed points ``A v = v``.

        A fixed point of the unforced recursion is a static equilibrium (every velocity 0)
        that persists whatever its size: positions that nothing pulls back. Two kinds occur
        (docs/analysis.md): a position that only an output reads (``x_e`` of an environment,
        ``x_s`` of an ideal teleoperator), and the offset between the master's and the
        environment's positions, held by a constant force through the loop, which a
        scattering channel never corrects (waves carry velocity and force, not position).
        Their eigenvalue is exactly 1 (the trapezoidal and held-input steps keep equilibria
        exactly). A Jordan chain at 1 (an undamped velocity that integrates into a position)
        is not a fixed point: it stays in :meth:`eigenvalues` with ``exclude_drift``.
        """
        _, sigma, vt = np.linalg.svd(self.A - np.eye(len(self.A)))
        tol = DRIFT_TOLERANCE * max(1.0, sigma[0]) if len(sigma) else 0.0
        return vt[int(np.sum(sigma > tol)):].T

    def drift_modes(self) -> list:
        """The drift modes by the positions they shift: ``{position state: weight}`` each
        (reduced echelon form over the position states: weight 1 on one position per mode, 0
        there in the others). Every fixed point of the shipped components shifts a position."""
        basis = self.drift_basis()[self.positions]
        d = basis.shape[1]
        if not d:
            return []
        _, r, pivots = scipy.linalg.qr(basis.T, pivoting=True)
        rows = np.empty((d, len(self.positions)))
        rows[:, pivots] = np.linalg.solve(r[:, :d], r)
        names = [self.state_names[j] for j in self.positions]
        return [{names[j]: float(rows[i, j]) for j in np.nonzero(np.abs(rows[i]) > 1e-9)[0]}
                for i in np.argsort(pivots[:d])]

    def _quotient(self, exclude_drift: bool) -> np.ndarray:
        """``A``, or with ``exclude_drift`` ``A`` on the quotient by the drift modes."""
        drift = self.drift_basis() if exclude_drift else np.zeros((len(self.A), 0))
        if not drift.shape[1]:
            return self.A
        rest = scipy.linalg.null_space(drift.T)
        return rest.T @ self.A @ rest

    def eigenvalues(self, exclude_drift: bool = False) -> np.ndarray:
        """Eigenvalues of ``A``; with ``exclude_drift`` those of ``A`` on the quotient by the
        drift modes (the drift eigenvalues, exactly 1, removed)."""
        return np.linalg.eigvals(self._quotient(exclude_drift))

    def spectral_radius(self, exclude_drift: bool = True) -> float:
        """Largest eigenvalue modulus (by default with the drift modes set apart)."""
        values = self.eigenvalues(exclude_drift)
        return float(np.max(np.abs(values))) if len(values) else 0.0

    def spectral_radius_error(self, exclude_drift: bool = True, near: float = 1e-6) -> float:
        """A bound of the rounding error of :meth:`spectral_radius`.

        The error bound LAPACK gives for a computed eigenvalue ``lambda_i`` is
        ``eps ||A|| / s_i``, ``s_i = |y_i^H x_i|`` for unit left and right eigenvectors (the
        reciprocal condition number; LAPACK Users' Guide, "Error bounds for the nonsymmetric
        eigenproblem"). Returned: the largest over the eigenvalues whose modulus is within
        ``near`` (relative) of the radius, with ``||A||`` the Frobenius norm. A loop of
        neutral type (both ends masses, long delays) has eigenvalues within 1e-11 of the unit
        circle, where this bound decides whether ``rho < 1`` is established at all.
        """
        matrix = self._quotient(exclude_drift)
        if not len(matrix):
            return 0.0
        values, left, right = scipy.linalg.eig(matrix, left=True, right=True)
        moduli = np.abs(values)
        close = moduli >= moduli.max() * (1.0 - near)
        overlap = np.abs(np.sum(left[:, close].conj() * right[:, close], axis=0))
        norm = np.linalg.norm(matrix)
        eps = np.finfo(float).eps
        with np.errstate(divide="ignore"):
            bound = np.where(overlap > 0, eps * norm / overlap, np.inf)
        return float(bound.max())

    def spectral_radius_near(self, limit: float = 1.0, near: float = 1e-6) -> tuple:
        """``(rho, error)``: :meth:`spectral_radius` and, when ``rho`` lies within
        ``near * max(1, limit)`` of ``limit``, :meth:`spectral_radius_error` (else 0): whether
        ``rho < limit`` is established at all (it is not when ``|rho - limit| <= error``)."""
        rho = self.spectral_radius()
        error = self.spectral_radius_error() if abs(rho - limit) <= near * max(1.0, limit) else 0.0
        return rho, error

    def frequency_response(self, input: str, output: str, w) -> np.ndarray:
        """The exact FRF ``C (zI - A)^-1 B + D`` at ``z = exp(j w h)`` from one input to one output.

        A fast block's source (:attr:`substeps`) is the sinusoid at every substep: its inputs
        ``input@j`` enter with the phase ``exp(j w j h/n)``.

        Parameters
        ----------
        input, output : str
            Names in :attr:`input_names` and :attr:`output_names`.
        w : array_like
            Frequencies (rad/s).

        Returns
        -------
        ndarray of complex, the shape of ``w``
        """
        i, o = self.input_names.index(input), self.output_names.index(output)
        n = self.substeps.get(input.split(".")[0], 1)
        later = [self.input_names.index(f"{input}@{j}") for j in range(1, n)
                 if f"{input}@{j}" in self.input_names]  # a fast block's source at its substeps
        w = np.asarray(w, dtype=float)
        eye = np.eye(len(self.A))
        out = []
        for wk in w.ravel():
            # the sinusoid sampled at t_k and at every later substep t_k + j h/n
            shift = np.exp(1j * wk * self.h * np.arange(1, len(later) + 1) / n)
            b = self.B[:, i] + self.B[:, later] @ shift
            d = self.D[o, i] + self.D[o, later] @ shift
            out.append(self.C[o] @ np.linalg.solve(np.exp(1j * wk * self.h) * eye - self.A, b) + d)
        return np.array(out, dtype=complex).reshape(w.shape)

    def exogenous(self, inputs, n_points: int | None = None) -> np.ndarray:
        """The exogenous sequence ``w`` (``n_points x len(input_names)``) from a mapping.

        Parameters
        ----------
        inputs : mapping or array_like
            ``{input name: sequence or scalar}`` (missing inputs take :attr:`input_values`), or
            already an array ``n_points x len(input_names)``.
        n_points : int, optional
            Needed when every value of the mapping is a scalar.
        """
        if not isinstance(inputs, dict):
            return np.asarray(inputs, dtype=float)
        unknown = set(inputs) - set(self.input_names)
        if unknown:
            raise KeyError(f"not inputs of the loop: {sorted(unknown)}; inputs: {self.input_names}")
        lengths = {len(np.atleast_1d(v)) for v in inputs.values() if np.ndim(v)}
        n = n_points if n_points is not None else (lengths.pop() if len(lengths) == 1 else None)
        if n is None or lengths - {n}:
            raise ValueError("give sequences of one length, or n_points")
        w = np.tile(self.input_values, (n, 1))
        for name, value in inputs.items():
            w[:, self.input_names.index(name)] = value
        return w

    def simulate(self, inputs, n_points: int | None = None, x0=None) -> np.ndarray:
        """Run the recursion: the outputs ``y_k`` for ``k = 0 .. n_points - 1``.

        Parameters
        ----------
        inputs : mapping or array_like
            The exogenous signals at the points (see :meth:`exogenous`).
        n_points : int, optional
            See :meth:`exogenous`.
        x0 : array_like, optional
            A start state for the regular maps alone; by default the co-simulation's start
            (:attr:`x0` with the :attr:`startup` maps first).

        Returns
        -------
        ndarray, shape (n_points, len(output_names))
        """
        w = self.exogenous(inputs, n_points)
        maps = [] if x0 is not None else self.startup
        x = np.array(self.x0 if x0 is None else x0, dtype=float)
        y = np.empty((len(w), len(self.output_names)))
        for k, wk in enumerate(w):
            A, B, C, D = maps[k] if k < len(maps) else (self.A, self.B, self.C, self.D)
            y[k] = C @ x + D @ wk
            x = A @ x + B @ wk
        return y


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
    left out. :func:`sampled_loop` also checks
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
#: TdpaChannel as its passive-off DelayChannel; :func:`sampled_loop` checks the conditions).
PASSIVE_OFF = {"TdpaChannel": _tdpa_channel}


def block(comp, h: float) -> Block:
    """The :class:`Block` of one instance of a system (raises :class:`NotLinear`)."""
    if comp.builtin in PASSIVE_OFF:
        return PASSIVE_OFF[comp.builtin](comp, h)
    if comp.builtin not in BLOCKS:
        raise NotLinear(comp.name, f"{comp.fmu!r} is not a shipped component: its equations are "
                        "unknown to the sampled model")
    return BLOCKS[comp.builtin](comp, h)


# ---------------------------------------------------------------- the closed loop

def _diagonal(matrices) -> np.ndarray:
    """Block-diagonal matrix of (possibly empty) 2-D blocks."""
    rows, cols = sum(m.shape[0] for m in matrices), sum(m.shape[1] for m in matrices)
    out, r, c = np.zeros((rows, cols)), 0, 0
    for m in matrices:
        out[r:r + m.shape[0], c:c + m.shape[1]] = m
        r, c = r + m.shape[0], c + m.shape[1]
    return out


@dataclass(frozen=True)
class _Wiring:
    """Signal indices of a system: ``u = P y + Q w`` (inputs from outputs or exogenous),
    ``e = R w`` (sources)."""

    outputs: list
    inputs: list
    exogenous: list
    P: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    values: np.ndarray


def _wiring(system, blocks: dict) -> _Wiring:
    outputs = [f"{i}.{p}" for i, b in blocks.items() for p in b.outputs]
    inputs = [f"{i}.{p}" for i, b in blocks.items() for p in b.inputs]
    sources = [f"{i}.{p}" for i, b in blocks.items() for p in b.sources]
    connected = {f"{t[0]}.{t[1]}": f"{s[0]}.{s[1]}" for t, s in system.sources.items()}
    exogenous, values = [], []
    for inst, b in blocks.items():
        for port in b.inputs:
            if f"{inst}.{port}" not in connected:
                exogenous.append(f"{inst}.{port}")
                values.append(float(system.components[inst].value(port)))
        exogenous += [f"{inst}.{s}" for s in b.sources]
        values += [0.0] * len(b.sources)
    P, Q = np.zeros((len(inputs), len(outputs))), np.zeros((len(inputs), len(exogenous)))
    for i, name in enumerate(inputs):
        if name in connected:
            P[i, outputs.index(connected[name])] = 1.0
        else:
            Q[i, exogenous.index(name)] = 1.0
    R = np.zeros((len(sources), len(exogenous)))
    for i, name in enumerate(sources):
        R[i, exogenous.index(name)] = 1.0
    return _Wiring(outputs, inputs, exogenous, P, Q, R, np.array(values))


def _gauss_seidel(maps: Maps, wiring: _Wiring) -> tuple:
    """Every point consistent: ``y = C s + D (P y + Q w) + E R w`` solved exactly."""
    P, Q, R = wiring.P, wiring.Q, wiring.R
    loop = np.eye(len(P.T)) - maps.D @ P
    try:
        Cy = np.linalg.solve(loop, maps.C)
        Dy = np.linalg.solve(loop, maps.D @ Q + maps.E @ R)
    except np.linalg.LinAlgError:
        raise ValueError("the algebraic loops of the system are singular (no unique solution at a "
                         "communication point)") from None
    Cu, Du = P @ Cy, P @ Dy + Q
    A = maps.A + maps.B @ Cu
    B = maps.B @ Du + maps.F @ R
    return A, B, np.vstack([Cy, Cu]), np.vstack([Dy, Du])


def _jacobi(maps: Maps, wiring: _Wiring) -> tuple:
    """Outputs read from the inputs set at the previous point (held, ``H``), then every
    connected input set, then the step: the state is ``[s, H]``."""
    P, Q, R = wiring.P, wiring.Q, wiring.R
    held = np.nonzero(P.any(axis=1))[0]
    S = np.zeros((len(P), len(held)))  # u = S H + Q w
    S[held, np.arange(len(held))] = 1.0
    Cy = np.hstack([maps.C, maps.D @ S])
    Dy = maps.D @ Q + maps.E @ R
    Cu, Du = P @ Cy, P @ Dy + Q
    A = np.vstack([np.hstack([maps.A, np.zeros((len(maps.A), len(held)))]) + maps.B @ Cu, Cu[held]])
    B = np.vstack([maps.B @ Du + maps.F @ R, Du[held]])
    return A, B, np.vstack([Cy, Cu]), np.vstack([Dy, Du])


def _check_first_waves(channels, first, names, x0) -> None:
    """The waves each TdpaChannel is sent at ``t_0`` are 0 whatever the exogenous inputs.

    A sender's observer gives the first point no weight (there is no step before it), so a wave
    sent there reaches the other end with no energy to cover it and that controller removes it:
    the passive-off model holds only when those waves are 0.
    """
    _, _, C0, D0 = first
    for name in channels:
        for port in ("u_l", "v_r"):
            row = names.index(f"{name}.{port}")
            size = max(1.0, float(np.max(np.abs(D0))), float(np.max(np.abs(C0))) if C0.size else 1.0)
            static = float(np.max(np.abs(D0[row]))) if D0.shape[1] else 0.0
            start = float(abs(C0[row] @ x0)) if C0.size else 0.0
            if static > 1e-12 * size or start > 0.0:
                raise NotLinear(name, f"TdpaChannel: the wave {port} sent at the first point is "
                                "not 0 (a loop not starting at rest, or an input acting at t_0): the "
                                "sender gives that point no weight, so the other end's controller "
                                "removes that wave when it arrives")


def sampled_loop(system) -> SampledLoop:
    """The linear discrete-time model of a system's co-simulation.

    Parameters
    ----------
    system : orchestrator.system.System
        A validated system (``load_system(path, overrides)``) of shipped components.

    Returns
    -------
    SampledLoop

    Raises
    ------
    NotLinear
        For an instance that is not a shipped component, an unknown mode or scheme, a
        channel with jitter, packet loss or noise switched on, or a TdpaChannel whose
        passivity controllers can act (anything but lanes = "wave" at constant delays of whole
        steps, with no disturbance, from rest: then it is modelled exactly as its passive-off
        part, the DelayChannel of its lanes).
    ValueError
        When the algebraic loops have no unique solution.
    """
    h = float(system.step)
    rate = {name: n for n, names in system.fast_groups for name in names}
    # a fast block at its substep h/n, the master's float64 h_g (orchestrator/plan.py, "Multi-rate")
    blocks = {name: block(comp, h / rate[name] if name in rate else h)
              for name, comp in system.components.items()}
    for name, b in blocks.items():  # periodic maps (a sensor sampling every T_s) must settle per step
        if b.period > 1 and rate.get(name, 1) % b.period:
            raise NotLinear(name, f"it samples every {b.period} of its steps (T_s), which is not a whole "
                            f"number of communication steps ({rate.get(name, 1)} substeps each): its "
                            "maps do not repeat from one communication point to the next; make T_s the "
                            "communication step (or 0)")
    passive_off = [name for name, comp in system.components.items() if comp.builtin == "TdpaChannel"]
    for name in passive_off:
        if (name, "d") in system.sources or float(system.components[name].value("d")) != 0.0:
            raise NotLinear(name, "TdpaChannel input d is connected or nonzero: a disturbance adds "
                            "energy to the forward wave that the HSI side never sent, and the "
                            "controller removes it (switching, not linear)")
    wiring = _wiring(system, blocks)
    close = _jacobi if system.method == "jacobi" else _gauss_seidel
    later = [f"{name}.{src}@{j}" for n, names in system.fast_groups for name in names
             for j in range(1, n) for src in blocks[name].sources]  # the sources at substeps j > 0
    exogenous = wiring.exogenous + later

    def at(k: int) -> tuple:
        parts = [b.maps(k * rate.get(name, 1)) for name, b in blocks.items()]
        maps = close(Maps(*(_diagonal([getattr(p, f) for p in parts]) for f in "ABFCDE")), wiring)
        if not system.fast_groups:
            return maps
        A, B, C, D = maps
        B, D = (np.hstack([m, np.zeros((len(m), len(later)))]) for m in (B, D))
        for n, names in system.fast_groups:
            A, B = _substeps(k, n, names, blocks, wiring, exogenous, A, B, C, D)
        return A, B, C, D

    states = [f"{i}.{s}" for i, b in blocks.items() for s in b.states]
    positions = [j for j, name in enumerate(states)
                 if name.split(".", 1)[1] in blocks[name.split(".", 1)[0]].positions]
    x0 = np.concatenate([b.initial for b in blocks.values()])
    if system.method == "jacobi":
        held = [n for n, row in zip(wiring.inputs, wiring.P) if row.any()]
        states += [f"{n}[held]" for n in held]
        x0 = np.concatenate([x0, [float(system.components[n.split(".")[0]].value(n.split(".")[1]))
                                  for n in held]])
    # the macro steps whose substeps meet a block's start-up maps
    settle = max((-(-len(b.startup) // rate.get(name, 1)) for name, b in blocks.items()), default=0)
    A, B, C, D = at(settle)
    if passive_off:
        _check_first_waves(passive_off, at(0) if settle else (A, B, C, D),
                           wiring.outputs + wiring.inputs, x0)
    return SampledLoop(A=A, B=B, C=C, D=D, startup=[at(k) for k in range(settle)], x0=x0, h=h,
                       state_names=states, input_names=exogenous,
                       output_names=wiring.outputs + wiring.inputs,
                       input_values=np.concatenate([wiring.values, np.zeros(len(later))]),
                       positions=positions, substeps=dict(rate))


def _substeps(k: int, n: int, names, blocks: dict, wiring: _Wiring, exogenous: list, A, B, C, D):
    """The rows of ``x+ = A x + B w`` of one fast group's memory after its ``n`` substeps.

    On entry those rows hold substep 0 (the step of ``h/n`` from the point, made consistent by
    ``C, D``: ``y`` and ``u`` as functions of ``x_k, w_k``). Before each substep ``j > 0`` the
    group's own connections are made consistent (its algebraic loops solved exactly) with the
    inputs from outside held at their values of the point (the zero-order hold), the group's
    sources at their substep inputs ``@j``; then each block steps with its maps at the global
    substep index ``k n + j``.
    """
    first, where = 0, {}
    for name, b in blocks.items():
        where[name] = range(first, first + len(b.states))
        first += len(b.states)
    rows = np.concatenate([list(where[name]) for name in names]).astype(int)
    outs = [i for i, o in enumerate(wiring.outputs) if o.split(".")[0] in names]
    ins = [i for i, u in enumerate(wiring.inputs) if u.split(".")[0] in names]
    inside = wiring.P[np.ix_(ins, outs)]  # the group's own connections
    held = np.diag((~inside.any(axis=1)).astype(float))
    point_u = len(wiring.outputs) + np.array(ins, dtype=int)
    hold_x, hold_w = held @ C[point_u], held @ D[point_u]  # the held inputs, from the point
    sources = [f"{name}.{src}" for name in names for src in blocks[name].sources]
    X, W = A[rows], B[rows]  # the group's memory after substep 0, affine in (x_k, w_k)
    for j in range(1, n):
        parts = [blocks[name].maps(k * n + j) for name in names]
        m = Maps(*(_diagonal([getattr(p, f) for p in parts]) for f in "ABFCDE"))
        pick = np.zeros((len(sources), len(exogenous)))
        for r, src in enumerate(sources):
            pick[r, exogenous.index(f"{src}@{j}")] = 1.0
        loop = np.eye(len(outs)) - m.D @ inside
        try:
            yx = np.linalg.solve(loop, m.C @ X + m.D @ hold_x)
            yw = np.linalg.solve(loop, m.C @ W + m.D @ hold_w + m.E @ pick)
        except np.linalg.LinAlgError:
            raise ValueError("the algebraic loops of a fast group are singular (no unique solution "
                             "at a substep)") from None
        ux, uw = inside @ yx + hold_x, inside @ yw + hold_w
        X, W = m.A @ X + m.B @ ux, m.A @ W + m.B @ uw + m.F @ pick
    A, B = A.copy(), B.copy()
    A[rows], B[rows] = X, W
    return A, B
