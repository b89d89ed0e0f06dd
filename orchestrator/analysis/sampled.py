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
reproduces a co-simulation point by point. The model of each component (its :class:`Maps` at
every point) is in :mod:`orchestrator.analysis.blocks`; this module closes the loop of a system
from them. The construction is in ``docs/analysis.md`` ("The sampled loop").

Examples
--------
>>> from orchestrator.system import load_system
>>> loop = sampled_loop(load_system("configs/eye_surgery.toml"))
>>> round(loop.spectral_radius(), 4)             # drift modes set apart
0.9932
>>> [sorted(mode) for mode in loop.drift_modes()]
[['teleoperator.x_s'], ['environment.X', 'environment.y', 'hsi.x_handle'], ['environment.x_e']]
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from .blocks import Maps, NotLinear, block

#: Singular values of ``A - I`` below this (relative to its largest) span the drift modes.
DRIFT_TOLERANCE = 1e-10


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
