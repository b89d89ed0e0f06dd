"""The sampled-data certificate: stability of the loop a lab builds, for every whole-step delay.

The paper's certificate (IF-OFP indices, eq. 4) is a continuous-time argument. A lab runs the loop
at a rate ``1/h``: the device is a mass behind a zero-order-hold DAC, read at the samples, and a
sample-and-hold is not passive (a held force on a mass has ``Re Y(e^{jwh}) < 0`` near Nyquist).
This module certifies the sampled loop itself (docs/analysis.md, section 9, with the proof):

* each side of the channel is reduced to the discrete transfer function the scattering block sees
  (:func:`sides`): the operator side ``G_l(z) = xdot_m / f_m`` (hand and device, and whatever the
  config puts there, at the plan's rates) and the remote side ``G_r(z) = f_e / xdot_s``
  (teleoperator and environment), each from the exact linear model of the co-simulation
  (:mod:`orchestrator.analysis.sampled`), minimal (hidden modes checked apart);
* through ``M`` they become the reflection coefficients ``S_l = u_l / v_l`` and
  ``S_r = v_r / u_r`` (eqs. 9, 10), and the channel ``u_r = z^-N1 u_l``, ``v_l = z^-N2 v_r`` closes
  the loop ``1 - z^-N L(z)``, ``L = S_l S_r``, ``N = N1 + N2``;
* the loop is stable for every ``N >= 0`` when ``S_l`` and ``S_r`` are stable and
  ``|L(e^{jw})| < 1`` for ``0 < w <= pi``, with ``L(1) = 1`` allowed where the loop has the static
  offset mode (hand and tissue both stiff at DC) provided ``L'(1) < 0`` (then that root is simple
  and exactly at 1: a drift, set apart as in :meth:`SampledLoop.spectral_radius`).

:func:`certify` decides this exactly: ``1 - |L|^2`` on the unit circle is a polynomial in
``c = cos(wh)`` over ``|den|^2`` (Chebyshev coefficients from the autocorrelations), the DC root
is divided out, and the polynomial's real roots in ``[-1, 1]`` (Chebyshev colleague matrix) are
the only places where the inequality can fail: no frequency grid.

:func:`sampled_indices` and :func:`sampled_indices_lmi` give each side's IF-OFP indices at the loop
rate, on the unit circle (exact, by the same polynomials) and by the discrete KYP LMI (cvxpy).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import numpy.polynomial.chebyshev as cheb
import scipy.linalg
import scipy.signal

from .dissipativity import Indices
from .sampled import NotLinear, sampled_loop

#: Relative size below which a Krylov direction, a coefficient or a root's distance is rounding.
RANK_TOLERANCE = 1e-10
#: A real root of a Chebyshev polynomial: imaginary part below this (relative to 1).
ROOT_TOLERANCE = 1e-7
#: ``|L(1)|`` this close to 1 (relative) is the structural DC point (both ends stiff at DC).
DC_TOLERANCE = 1e-8
#: Hidden modes (uncontrollable or unobservable from the port) this close to 1 are drift modes.
DRIFT_TOLERANCE = 1e-7


class CertificateError(ValueError):
    """A system whose sides cannot be cut at the scattering blocks (the reason says why)."""


# ---------------------------------------------------------------- polynomials on the unit circle

def _autocorrelation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Chebyshev coefficients of ``Re(a(z) conj(b(z)))`` at ``z = e^{jw}`` as a series in
    ``c = cos w`` (``a``, ``b``: polynomial coefficients, highest power first).

    ``a(z) conj(b(z)) = sum_m r_m e^{jmw}`` with ``r_m = sum_k a_k b_{k-m}`` (ascending powers);
    its real part is ``r_0 + sum_{m>0} (r_m + r_{-m}) cos(mw)`` and ``cos(mw) = T_m(c)``."""
    a, b = np.asarray(a, float)[::-1], np.asarray(b, float)[::-1]  # ascending
    full = np.correlate(a, b, "full")  # lags -(len(b)-1) .. len(a)-1
    zero = len(b) - 1
    n = max(len(a), len(b))
    out = np.zeros(n)
    for m in range(n):
        plus = full[zero + m] if zero + m < len(full) else 0.0
        minus = full[zero - m] if zero - m >= 0 else 0.0
        out[m] = plus if m == 0 else plus + minus
    return out


def _leading(a: np.ndarray) -> np.ndarray:
    """``a`` without its leading zeros (highest power first): ``np.trim_zeros(a, "f")``, faster."""
    nonzero = np.flatnonzero(a)
    return a[nonzero[0]:] if len(nonzero) else a[:0]


def _real_roots(series: np.ndarray) -> np.ndarray:
    """The real roots in ``[-1, 1]`` of a Chebyshev series (colleague matrix eigenvalues)."""
    series = _leading(np.asarray(series, float)[::-1])[::-1]
    if len(series) < 2:
        return np.zeros(0)
    roots = cheb.chebroots(series)
    real = roots[np.abs(roots.imag) <= ROOT_TOLERANCE * np.maximum(1.0, np.abs(roots.real))].real
    return np.sort(real[(real >= -1.0 - ROOT_TOLERANCE) & (real <= 1.0 + ROOT_TOLERANCE)].clip(-1, 1))


def _minimum(num: np.ndarray, den: np.ndarray) -> tuple:
    """``(value, c)``: the minimum over ``[-1, 1]`` of ``num(c) / den(c)`` (Chebyshev series,
    ``den > 0`` there) from its critical points and the ends: exact up to the roots' rounding."""
    crit = cheb.chebsub(cheb.chebmul(cheb.chebder(num), den), cheb.chebmul(num, cheb.chebder(den)))
    points = np.concatenate([[-1.0, 1.0], _real_roots(crit)])
    with np.errstate(divide="ignore", invalid="ignore"):
        values = cheb.chebval(points, num) / cheb.chebval(points, den)
    values = np.where(np.isfinite(values), values, np.inf)
    i = int(np.argmin(values))
    return float(values[i]), float(points[i])


def _deflate(series: np.ndarray, at: float) -> np.ndarray:
    """The Chebyshev series divided by ``(1 - c)`` (``at = 1``) or ``(1 + c)`` (``at = -1``)."""
    quotient, _ = cheb.chebdiv(series, np.array([1.0, -at]))
    return quotient


# ---------------------------------------------------------------- the two sides

@dataclass(frozen=True)
class Side:
    """One side of the channel at the loop rate, as its scattering block sees it.

    Attributes
    ----------
    name : str
        ``"operator"`` (``G_l = xdot_m / f_m``) or ``"remote"`` (``G_r = f_e / xdot_s``).
    num, den : ndarray
        ``G(z)``, polynomials in ``z`` (highest power first), from a minimal realisation.
    hidden : ndarray
        Eigenvalues of the modes the port cannot see or move (they stay whatever ``M`` is).
    h : float
        The loop's step (s).
    instances : tuple of str
        The instances of the side.
    """

    name: str
    num: np.ndarray
    den: np.ndarray
    hidden: np.ndarray
    h: float
    instances: tuple

    def response(self, w) -> np.ndarray:
        """``G(e^{jwh})`` at frequencies ``w`` (rad/s)."""
        z = np.exp(1j * np.asarray(w, float) * self.h)
        return np.polyval(self.num, z) / np.polyval(self.den, z)

    def unstable_hidden(self) -> np.ndarray:
        """Hidden modes on or outside the unit circle that are not drift modes (exactly 1)."""
        drift = np.abs(self.hidden - 1.0) <= DRIFT_TOLERANCE
        return self.hidden[(np.abs(self.hidden) >= 1.0 - RANK_TOLERANCE) & ~drift]


def _orthonormal_krylov(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Orthonormal basis of ``span[B, AB, A^2 B, ...]`` (Gram-Schmidt, twice, rank by tolerance)."""
    n = len(A)
    basis = np.zeros((n, 0))
    scale = max(1.0, np.linalg.norm(A), np.linalg.norm(B))
    block = B.copy()
    for _ in range(n):
        new = []
        for v in block.T:
            for _ in range(2):
                v = v - basis @ (basis.T @ v)
            norm = np.linalg.norm(v)
            if norm > RANK_TOLERANCE * scale:
                basis = np.column_stack([basis, v / norm])
                new.append(v / norm)
        if not new:
            break
        block = A @ np.column_stack(new)
    return basis


def minimal_realisation(A, B, C, D) -> tuple:
    """The controllable and observable part of ``(A, B, C, D)`` and the hidden eigenvalues.

    Returns
    -------
    (A, B, C, D, hidden)
    """
    A, B, C, D = (np.atleast_2d(np.asarray(x, float)) for x in (A, B, C, D))
    eig_all = np.linalg.eigvals(A) if len(A) else np.zeros(0)
    Q = _orthonormal_krylov(A, B)
    A1, B1, C1 = Q.T @ A @ Q, Q.T @ B, C @ Q
    P = _orthonormal_krylov(A1.T, C1.T)
    A2, B2, C2 = P.T @ A1 @ P, P.T @ B1, C1 @ P
    kept = list(np.linalg.eigvals(A2)) if len(A2) else []
    hidden = []
    for value in eig_all:  # the multiset difference, by nearest match
        if kept:
            j = int(np.argmin(np.abs(np.array(kept) - value)))
            if abs(kept[j] - value) <= 1e-6 * max(1.0, abs(value)):
                kept.pop(j)
                continue
        hidden.append(value)
    return A2, B2, C2, D, np.array(hidden, dtype=complex)


def _part(system, names: set):
    """The system restricted to ``names``: connections from outside become exogenous inputs."""
    comps = {n: c for n, c in system.components.items() if n in names}
    conns = [c for c in system.connections if c.target[0] in names and c.source[0] in names]
    return dataclasses.replace(system, components=comps, connections=conns)


def _reach(system, start: str, stop: set) -> set:
    """Instances connected to ``start`` without passing through ``stop``."""
    neighbours = {}
    for c in system.connections:
        neighbours.setdefault(c.source[0], set()).add(c.target[0])
        neighbours.setdefault(c.target[0], set()).add(c.source[0])
    seen, todo = {start}, [start]
    while todo:
        for n in neighbours.get(todo.pop(), ()):
            if n not in seen and n not in stop:
                seen.add(n)
                todo.append(n)
    return seen


def _side(system, name: str, cut: set, drive: tuple, measure: tuple) -> Side:
    """The transfer from the inputs that the scattering output ``drive`` feeds to ``measure``."""
    feeds = [t for t, s in system.sources.items() if s == drive]
    if not feeds:
        raise CertificateError(f"{drive[0]}.{drive[1]} feeds nothing: the {name} side is open")
    instances = _reach(system, feeds[0][0], cut) | _reach(system, measure[0], cut)
    loop = sampled_loop(_part(system, instances))
    columns = [loop.input_names.index(f"{t[0]}.{t[1]}") for t in feeds]
    row = loop.output_names.index(f"{measure[0]}.{measure[1]}")
    B = loop.B[:, columns].sum(axis=1, keepdims=True)
    D = loop.D[[row]][:, columns].sum(axis=1, keepdims=True)
    A, B, C, D, hidden = minimal_realisation(loop.A, B, loop.C[[row]], D)
    if len(A):
        num, den = scipy.signal.ss2tf(A, B, C, D)
        num = _leading(np.atleast_1d(num[0]))
    else:
        num, den = np.atleast_1d(float(D[0, 0])), np.array([1.0])
    return Side(name=name, num=num if len(num) else np.zeros(1), den=np.asarray(den, float),
                hidden=hidden, h=float(system.step), instances=tuple(sorted(instances)))


@dataclass(frozen=True)
class Sides:
    """The loop cut at its scattering blocks: both sides and the master-side scale ``s_v s_f``."""

    operator: Side
    remote: Side
    scale: float
    delay_steps: int
    h: float


def sides(system) -> Sides:
    """Cut a system's loop at its scattering blocks (one ScatteringLeft, one ScatteringRight,
    the channel between them).

    Raises
    ------
    CertificateError
        When the system has no such pair.
    NotLinear
        When an instance of a side has no linear model (:mod:`orchestrator.analysis.sampled`).
    """
    from ..graph import scattering_pairs
    from .sampled import delay_steps

    pairs = scattering_pairs(system.components, system.connections)
    if len(pairs) != 1:
        raise CertificateError(f"the certificate needs one ScatteringLeft/ScatteringRight pair, "
                               f"found {len(pairs)}")
    left, right = pairs[0]
    channel = [s[0] for t, s in system.sources.items() if t == (right.name, "u_r")]
    cut = {left.name, right.name, *channel}
    sources = system.sources
    if (left.name, "xdot_m") not in sources or (right.name, "f_e") not in sources:
        raise CertificateError(f"{left.name}.xdot_m or {right.name}.f_e is not connected")
    operator = _side(system, "operator", cut, (left.name, "f_m"), sources[(left.name, "xdot_m")])
    remote = _side(system, "remote", cut, (right.name, "xdot_s"), sources[(right.name, "f_e")])
    N = 0
    if channel:
        comp = system.components[channel[0]]
        if comp.builtin in ("DelayChannel", "TdpaChannel"):
            N = sum(delay_steps(float(comp.value(T)), float(system.step))[0] for T in ("T1", "T2"))
    scale = float(left.value("s_v")) * float(left.value("s_f"))
    return Sides(operator=operator, remote=remote, scale=scale, delay_steps=N, h=float(system.step))


# ---------------------------------------------------------------- the certificate

@dataclass(frozen=True)
class Certificate:
    """The verdict of :func:`certify` for one ``M``.

    Attributes
    ----------
    certified : bool
        Stable for every whole-step round trip ``N >= 0`` (drift modes set apart).
    margin : float
        ``min (1 - |L|^2) / (1 - cos wh)`` over ``0 < w <= pi/h`` where ``L(1) = 1`` (the DC
        offset mode), else ``min (1 - |L|^2)``; positive exactly when the inequality holds.
    frequency : float
        Where the margin is smallest (rad/s).
    gain : float
        ``|L|`` there.
    dc : str
        ``"drift"`` (``L(1) = 1``: the static offset mode), ``"none"``.
    reason : str
        Why not certified ("" when certified).
    """

    certified: bool
    margin: float
    frequency: float
    gain: float
    dc: str
    reason: str

    def to_dict(self) -> dict:
        return {"certified": self.certified, "margin": self.margin, "frequency": self.frequency,
                "frequency_hz": self.frequency / (2 * np.pi), "gain": self.gain, "dc": self.dc,
                "reason": self.reason}


def reflections(M, s: Sides) -> tuple:
    """``(num, den)`` of ``S_l = u_l / v_l`` and of ``S_r = v_r / u_r`` for ``M`` (eqs. 9, 10 with
    ``G_l`` scaled by ``s_v s_f``)."""
    (m11, m12), (m21, m22) = np.asarray(M, float)
    nl, dl = s.scale * s.operator.num, s.operator.den
    nr, dr = s.remote.num, s.remote.den
    left = (np.polyadd(m11 * nl, m12 * dl), np.polyadd(m22 * dl, m21 * nl))
    right = (np.polyadd(m21 * dr, m22 * nr), np.polyadd(m11 * dr, m12 * nr))
    return left, right


def _refuse(reason: str, dc: str = "none", margin: float = -np.inf, w: float = float("nan"),
            gain: float = float("nan")) -> Certificate:
    return Certificate(False, float(margin), float(w), float(gain), dc, reason)


def certify(M, s: Sides) -> Certificate:
    """Exact test: is the sampled loop with ``M`` stable for every whole-step delay?

    Parameters
    ----------
    M : array_like, 2 x 2
        The scattering matrix (both blocks).
    s : Sides
        The loop cut at its scattering blocks (:func:`sides`).

    Returns
    -------
    Certificate
    """
    M = np.asarray(M, float)
    if not np.all(np.isfinite(M)) or abs(np.linalg.det(M)) <= 1e-300:
        return _refuse("M is singular or not finite")
    for side in (s.operator, s.remote):
        bad = side.unstable_hidden()
        if len(bad):
            return _refuse(f"the {side.name} side has a mode the channel cannot reach at "
                           f"|z| = {np.abs(bad).max():.9g}: unstable whatever M")
    (nl, dl), (nr, dr) = reflections(M, s)
    for name, den in (("operator", dl), ("remote", dr)):
        if not np.any(den):
            return _refuse(f"S of the {name} side has no denominator (M makes it infinite)")
        den = _leading(den)
        roots = np.roots(den) if len(den) > 1 else np.zeros(0)
        if len(roots) and np.abs(roots).max() >= 1.0:
            return _refuse(f"the {name} side through M is unstable (a pole at |z| = "
                           f"{np.abs(roots).max():.9g}): the loop fails for a long enough delay")
    num, den = np.polymul(nl, nr), np.polymul(dl, dr)
    scale = np.abs(den).max()
    num, den = num / scale, den / scale
    D2 = _autocorrelation(den, den)
    p = cheb.chebsub(D2, _autocorrelation(num, num))
    L1 = np.polyval(num, 1.0) / np.polyval(den, 1.0)
    Lm1 = np.polyval(num, -1.0) / np.polyval(den, -1.0)
    dc = "none"
    if abs(abs(Lm1) - 1.0) <= DC_TOLERANCE:
        return _refuse(f"|L| = 1 at half the loop rate (L = {Lm1:.9g}): an undamped oscillation "
                       "at Nyquist for every other delay", margin=0.0, w=np.pi / s.h, gain=abs(Lm1))
    if abs(abs(L1) - 1.0) <= DC_TOLERANCE:
        if L1 < 0:
            return _refuse("L(1) = -1: undamped at DC", margin=0.0, w=0.0, gain=1.0)
        dnum, dden = np.polyder(num), np.polyder(den)
        slope = (np.polyval(dnum, 1.0) * np.polyval(den, 1.0)
                 - np.polyval(num, 1.0) * np.polyval(dden, 1.0)) / np.polyval(den, 1.0) ** 2
        if not slope < 0:
            return _refuse(f"L(1) = 1 with L'(1) = {slope:.6g} >= 0: the DC root is not a simple "
                           "drift", margin=0.0, w=0.0, gain=1.0)
        dc, p = "drift", _deflate(p, 1.0)
    value, c = _minimum(p, D2)
    w = float(np.arccos(np.clip(c, -1.0, 1.0)) / s.h)
    gain = float(abs(np.polyval(num, np.exp(1j * w * s.h)) / np.polyval(den, np.exp(1j * w * s.h))))
    crossings = _real_roots(p)
    if dc == "drift":  # the deflated rounding leaves a root at 1 only when the tangency is double
        crossings = crossings[crossings < 1.0 - 1e-6]
    if len(crossings) or not value > 0:
        where = crossings[0] if len(crossings) else c
        wc = float(np.arccos(np.clip(where, -1.0, 1.0)) / s.h)
        return _refuse(f"|L| reaches 1 at {wc / (2 * np.pi):.6g} Hz (|L| = {gain:.9g} where tightest): "
                       "some delay makes the loop unstable", dc=dc, margin=min(value, 0.0), w=w, gain=gain)
    return Certificate(True, value, w, gain, dc, "")


# ---------------------------------------------------------------- IF-OFP indices at the loop rate

def _flip(side: Side, sign: float) -> tuple:
    return sign * side.num, side.den


def sampled_indices(side: Side, sign: float = 1.0) -> Indices:
    """IF-OFP indices ``(delta, eps)`` of ``sign * G(z)`` on the unit circle, exactly.

    Lexicographic as :mod:`orchestrator.analysis.dissipativity`: ``delta = min Re G(e^{jwh})``,
    then ``eps = min (Re G - delta) / |G|^2``. Both are minima of rational functions of
    ``c = cos wh`` (critical points, no grid); a pole on the circle (a Tustin spring at DC) is
    divided out where ``Re G`` stays finite.
    """
    num, den = _flip(side, sign)
    scale = np.abs(den).max()
    num, den = num / scale, den / scale
    re, d2, n2 = (_autocorrelation(a, b) for a, b in ((num, den), (den, den), (num, num)))
    re_p, d2_p = re, d2
    for at in (1.0, -1.0):  # a pole on the circle where Re G stays finite: divide both
        while (abs(cheb.chebval(at, d2_p)) <= 1e-12 * np.abs(d2_p).max()
               and abs(cheb.chebval(at, re_p)) <= 1e-9 * np.abs(re_p).max()):
            d2_p, re_p = _deflate(d2_p, at), _deflate(re_p, at)
    delta, _ = _minimum(re_p, d2_p)
    # (Re G - delta) / |G|^2 = (re - delta d2) / n2: 0 where |G| is infinite (eps <= 0 there)
    eps, _ = _minimum(cheb.chebsub(re, delta * d2), n2) if np.any(n2) else (0.0, 0.0)
    return Indices(delta=float(delta), eps=float(eps if abs(eps) > 1e-12 else 0.0))


def sampled_indices_lmi(side: Side, sign: float = 1.0, solver: str = "CLARABEL") -> Indices:
    """The same indices by the discrete KYP lemma (cvxpy): ``sign * G`` is dissipative with supply
    ``u y - delta u^2 - eps y^2`` iff ``P >= 0`` exists with
    ``[[A'PA - P, A'PB], [B'PA, B'PB]] - N' Pi N <= 0`` (``N`` maps ``[x; u]`` to ``[u; y]``).
    Lexicographic: the largest ``delta`` at ``eps = 0``, then the largest ``eps``.

    Raises
    ------
    ValueError
        When the LMI is infeasible for every ``delta``.
    """
    import cvxpy as cp

    num, den = _flip(side, sign)
    A, B, C, D = scipy.signal.tf2ss(num, den)
    A, B, C = np.atleast_2d(A), np.atleast_2d(B), np.atleast_2d(C)
    D = float(np.squeeze(D))
    n = len(A)
    if n:
        _, (sc, _) = scipy.linalg.matrix_balance(np.block([[A, B], [C, np.array([[D]])]]), permute=False,
                                                 separate=True)
        Ti, Tm = np.diag(1.0 / sc[:n]), np.diag(sc[:n])
        A, B, C = Ti @ A @ Tm, Ti @ B, C @ Tm
    gain = float(np.max(np.abs(side.response(np.linspace(0.0, np.pi / side.h, 64)[1:-1])))) or 1.0
    Nu = np.hstack([np.zeros((1, n)), [[1.0]]])
    Ny = np.hstack([C / gain, [[D / gain]]])

    def solve(delta_fixed=None):
        P = cp.Variable((n, n), symmetric=True)
        var = cp.Variable()
        delta, eps = (var, 0.0) if delta_fixed is None else (delta_fixed, var)
        AB = np.hstack([A, B])
        E = np.hstack([np.eye(n), np.zeros((n, 1))])
        storage = AB.T @ P @ AB - E.T @ P @ E
        supply = (-delta * (Nu.T @ Nu) + 0.5 * (Nu.T @ Ny + Ny.T @ Nu) - eps * (Ny.T @ Ny))
        K = storage - supply
        prob = cp.Problem(cp.Maximize(var), [(K + K.T) / 2 << 0, P >> 0])
        prob.solve(solver=solver)
        if prob.status not in ("optimal", "optimal_inaccurate"):
            raise ValueError(f"discrete KYP LMI {prob.status}: the block is not IF-OFP")
        return float(var.value)

    delta = solve()  # in units of G / gain
    eps = solve(delta - 1e-7 * max(1.0, abs(delta)))
    return Indices(delta=float(delta * gain), eps=float(eps / gain))


__all__ = ["Certificate", "CertificateError", "NotLinear", "Side", "Sides", "certify", "minimal_realisation",
           "reflections", "sampled_indices", "sampled_indices_lmi", "sides"]
