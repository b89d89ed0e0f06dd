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

:func:`certify` decides this exactly, in the bilinear variable ``w = (2/h) (z - 1)/(z + 1)``
(the unit circle is the imaginary axis ``w = j nu``, ``nu = (2/h) tan(wh/2)``; poles near ``z = 1``
become well separated, so the test holds its accuracy from 250 Hz to 10 kHz and beyond):
``1 - |L|^2`` on the axis is a polynomial in ``x = nu^2`` over ``|den|^2``, the DC root is divided
out, and the polynomial's positive real roots are the only places where the inequality can fail:
no frequency grid.

:func:`sampled_indices` and :func:`sampled_indices_lmi` give each side's IF-OFP indices at the loop
rate, on the unit circle (exact, by the same polynomials) and by the discrete KYP LMI (cvxpy).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import numpy.polynomial.polynomial as P
import scipy.linalg
import scipy.signal

from .dissipativity import Indices
from .sampled import NotLinear, sampled_loop

#: Relative size below which a Krylov direction, a coefficient or a root's distance is rounding.
RANK_TOLERANCE = 1e-10
#: A real root: imaginary part below this, relative to its modulus.
ROOT_TOLERANCE = 1e-7
#: ``|L|`` this close to 1 at DC (relative) is the structural DC point (both ends stiff at DC).
DC_TOLERANCE = 1e-7
#: Hidden modes with ``|w|`` below this (relative to the side's scale) are drift modes (``z = 1``).
DRIFT_TOLERANCE = 1e-7


class CertificateError(ValueError):
    """A system whose sides cannot be cut at the scattering blocks (the reason says why)."""


# ---------------------------------------------------------------- polynomials on the imaginary axis
# Polynomials in w are numpy arrays, highest power first (np.polyval); polynomials in x = nu^2 are
# ascending (numpy.polynomial.polynomial).

def _leading(a: np.ndarray) -> np.ndarray:
    """``a`` without its leading zeros (highest power first): ``np.trim_zeros(a, "f")``, faster."""
    nonzero = np.flatnonzero(a)
    return a[nonzero[0]:] if len(nonzero) else a[:0]


def _on_axis(a: np.ndarray, b: np.ndarray, x0: float) -> np.ndarray:
    """``Re(a(j nu) conj(b(j nu)))`` as a polynomial in ``y = nu^2 / x0`` (ascending).

    For real polynomials ``a(j nu) conj(b(j nu)) = c(j nu)`` with ``c(w) = a(w) b(-w)``; its real part
    keeps the even powers: ``sum_m c_2m (-1)^m nu^2m``."""
    b = np.asarray(b, float).copy()
    b[len(b) - 2::-2] *= -1.0  # b(-w): odd powers change sign
    c = np.polymul(a, b)[::-1]  # ascending in w
    even = c[0::2] * (-1.0) ** np.arange(len(c[0::2]))
    return even * x0 ** np.arange(len(even))


def _positive_roots(poly: np.ndarray) -> np.ndarray:
    """The real roots ``y > 0`` of a polynomial in ``y`` (ascending coefficients)."""
    poly = _leading(np.asarray(poly, float)[::-1])[::-1]
    if len(poly) < 2:
        return np.zeros(0)
    roots = P.polyroots(poly)
    real = roots[np.abs(roots.imag) <= ROOT_TOLERANCE * np.maximum(np.abs(roots), 1e-300)].real
    return np.sort(real[real > 0])


def _at_infinity(num: np.ndarray, den: np.ndarray) -> float:
    """``lim num(y) / den(y)`` as ``y -> infinity`` (``den`` positive for large ``y``)."""
    num, den = (_leading(np.asarray(p, float)[::-1])[::-1] for p in (num, den))
    if len(num) < len(den):
        return 0.0
    if len(num) > len(den):
        return float(np.sign(num[-1]) * np.inf)
    return float(num[-1] / den[-1])


def _minimum(num: np.ndarray, den: np.ndarray) -> tuple:
    """``(value, y)``: the minimum over ``y in [0, infinity]`` of ``num(y) / den(y)`` (ascending
    polynomials, ``den > 0`` there) from its critical points, ``y = 0`` and the limit ``y -> inf``
    (``y = inf`` then): exact up to the roots' rounding."""
    crit = P.polysub(P.polymul(P.polyder(num), den), P.polymul(num, P.polyder(den)))
    points = np.concatenate([[0.0], _positive_roots(crit)])
    with np.errstate(divide="ignore", invalid="ignore"):
        values = P.polyval(points, num) / P.polyval(points, den)
    values = np.where(np.isfinite(values), values, np.inf)
    limit = _at_infinity(num, den)
    i = int(np.argmin(values))
    if limit < values[i]:
        return limit, np.inf
    return float(values[i]), float(points[i])


def _scale(*polys) -> float:
    """``x0``: the square of the geometric mean of the polynomials' nonzero root moduli in ``w``
    (balances the coefficients of the polynomials in ``y = x / x0``)."""
    mags = []
    for p in polys:
        p = _leading(np.asarray(p, float))
        if len(p) > 1:
            r = np.abs(np.roots(p))
            mags.extend(r[r > 1e-12 * max(1.0, r.max())])
    return float(np.exp(2 * np.mean(np.log(mags)))) if mags else 1.0


def to_bilinear(A, B, C, D, h: float) -> tuple:
    """``(A_w, B_w, C_w, D_w)`` with ``G(z) = C_w (w I - A_w)^-1 B_w + D_w`` at
    ``w = (2/h) (z - 1)/(z + 1)`` (the inverse of Tustin's map; ``scipy.signal.cont2discrete``
    with ``method="bilinear"`` maps back).

    Raises
    ------
    CertificateError
        When ``A`` has an eigenvalue at ``z = -1`` (a mode at half the loop rate).
    """
    A, B, C, D = (np.atleast_2d(np.asarray(x, float)) for x in (A, B, C, D))
    n = len(A)
    if not n:
        return A, B, C, D
    I = np.eye(n)
    try:
        lu = scipy.linalg.lu_factor(I + A, check_finite=True)
    except (ValueError, np.linalg.LinAlgError):
        raise CertificateError("a mode at z = -1 (an undamped oscillation at half the loop rate)") from None
    if np.min(np.abs(np.diag(lu[0]))) <= 1e-13 * max(1.0, np.linalg.norm(A)):
        raise CertificateError("a mode at z = -1 (an undamped oscillation at half the loop rate)")
    F = scipy.linalg.lu_solve(lu, A - I)          # (I + A)^-1 (A - I)
    Bq = scipy.linalg.lu_solve(lu, B)             # (I + A)^-1 B
    return (2.0 / h) * F, (2.0 / h) * Bq, C @ (I - F), D - C @ Bq


# ---------------------------------------------------------------- the two sides

@dataclass(frozen=True)
class Side:
    """One side of the channel at the loop rate, as its scattering block sees it.

    Attributes
    ----------
    name : str
        ``"operator"`` (``G_l = xdot_m / f_m``) or ``"remote"`` (``G_r = f_e / xdot_s``).
    num, den : ndarray
        ``G`` as polynomials in the bilinear variable ``w = (2/h) (z - 1)/(z + 1)`` (highest
        power first), from a minimal realisation.
    hidden : ndarray
        The modes the port cannot see or move, as values of ``w`` (they stay whatever ``M`` is).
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
    instances: tuple = ()

    @classmethod
    def from_z(cls, name: str, num_z, den_z, h: float, instances: tuple = ()) -> "Side":
        """A side from ``G(z) = num_z / den_z`` (polynomials in ``z``, highest power first)."""
        A, B, C, D = scipy.signal.tf2ss(num_z, den_z)
        num, den = _transfer(*to_bilinear(A, B, C, D, h))
        return cls(name, num, den, np.zeros(0, complex), float(h), tuple(instances))

    def at(self, w) -> np.ndarray:
        """``G`` at values of the bilinear variable ``w``."""
        return np.polyval(self.num, w) / np.polyval(self.den, w)

    def response(self, omega) -> np.ndarray:
        """``G(e^{j omega h})`` at frequencies ``omega`` (rad/s)."""
        return self.at(axis(omega, self.h))

    def unstable_hidden(self) -> np.ndarray:
        """Hidden modes on or outside the unit circle (``Re w >= 0``) that are not drift modes
        (``w = 0``, i.e. ``z = 1``)."""
        scale = max(1.0, float(np.max(np.abs(self.hidden), initial=0.0)))
        drift = np.abs(self.hidden) <= DRIFT_TOLERANCE * scale
        return self.hidden[(self.hidden.real >= -RANK_TOLERANCE * scale) & ~drift]


def axis(omega, h: float) -> np.ndarray:
    """The bilinear variable on the unit circle: ``w = j (2/h) tan(omega h / 2)``."""
    return 1j * (2.0 / h) * np.tan(np.asarray(omega, float) * h / 2.0)


def _transfer(A, B, C, D) -> tuple:
    """``(num, den)`` of a SISO state-space model (highest power first)."""
    if not len(A):
        return np.atleast_1d(float(np.squeeze(D))), np.array([1.0])
    num, den = scipy.signal.ss2tf(A, B, C, D)
    num = _leading(np.atleast_1d(num[0]))
    return (num if len(num) else np.zeros(1)), np.asarray(den, float)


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
    groups = [(n, tuple(m for m in members if m in names)) for n, members in system.fast_groups]
    return dataclasses.replace(system, components=comps, connections=conns,
                               fast_groups=[(n, members) for n, members in groups if members])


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
    try:
        bilinear = to_bilinear(loop.A, B, loop.C[[row]], D, float(system.step))
    except CertificateError as exc:
        raise CertificateError(f"the {name} side has {exc}") from None
    A, B, C, D, hidden = minimal_realisation(*bilinear)
    num, den = _transfer(A, B, C, D)
    return Side(name=name, num=num, den=den, hidden=hidden, h=float(system.step),
                instances=tuple(sorted(instances)))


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
    from .blocks import delay_steps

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


def _hurwitz_violation(den: np.ndarray) -> float:
    """The largest real part of the roots of ``den`` in ``w`` relative to their size (``>= 0``:
    a pole on or outside the unit circle), or ``-inf`` for a constant."""
    den = _leading(den)
    if len(den) < 2:
        return -np.inf
    roots = np.roots(den)
    return float(np.max(roots.real / np.maximum(np.abs(roots), 1e-300)))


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
            return _refuse(f"the {side.name} side has a mode the channel cannot reach on or outside "
                           f"the unit circle (w = {bad[0]:.6g}): unstable whatever M")
    (nl, dl), (nr, dr) = reflections(M, s)
    for name, den in (("operator", dl), ("remote", dr)):
        if not np.any(den):
            return _refuse(f"S of the {name} side has no denominator (M makes it infinite)")
        if _hurwitz_violation(den) >= -1e-12:
            return _refuse(f"the {name} side through M is unstable (a pole of S on or outside the "
                           "unit circle): the loop fails for a long enough delay")
    num, den = np.polymul(nl, nr), np.polymul(dl, dr)
    norm = np.abs(den).max()
    num, den = num / norm, den / norm
    x0 = _scale(den, num)
    D2 = _on_axis(den, den, x0)
    p = P.polysub(D2, _on_axis(num, num, x0))
    h = s.h
    L0 = float(num[-1] / den[-1])                 # w = 0: z = 1
    L_inf = _at_infinity(P.polyadd(D2, -p), D2)   # |L|^2 at w -> infinity: z = -1
    if abs(np.sqrt(max(L_inf, 0.0)) - 1.0) <= DC_TOLERANCE:
        return _refuse("|L| = 1 at half the loop rate: an undamped oscillation at Nyquist for "
                       "every other delay", margin=0.0, w=np.pi / h, gain=1.0)
    dc = "none"
    if abs(abs(L0) - 1.0) <= DC_TOLERANCE:
        if L0 < 0:
            return _refuse("L(1) = -1: undamped at DC", margin=0.0, w=0.0, gain=1.0)
        # dL/dz at z = 1 is (dL/dw at w = 0) / h: the same sign
        slope = (num[-2] * den[-1] - num[-1] * den[-2]) / den[-1] ** 2 if len(num) > 1 else 0.0
        if not slope < 0:
            return _refuse(f"L(1) = 1 with L'(1) = {slope / h:.6g} >= 0: the DC root is not a simple "
                           "drift", margin=0.0, w=0.0, gain=1.0)
        dc, p = "drift", p[1:]                     # p(0) = 0: divide by y
    # the margin (1 - |L|^2) / (1 - cos wh) (drift) or 1 - |L|^2, as a ratio of polynomials in y:
    # 1 - cos wh = 2 t^2 / (1 + t^2), t^2 = x h^2 / 4 = y x0 h^2 / 4
    t2 = np.array([0.0, x0 * h * h / 4.0])
    if dc == "drift":
        value, y = _minimum(P.polymul(p, P.polyadd([1.0], t2)), D2 * (x0 * h * h / 2.0))
    else:
        value, y = _minimum(p, D2)
    w = float(np.pi / h if np.isinf(y) else (2.0 / h) * np.arctan(np.sqrt(y * x0) * h / 2.0))
    z = np.exp(1j * w * h)
    wz = axis(w, h) if w < np.pi / h else None
    gain = float(np.sqrt(max(L_inf, 0.0)) if wz is None else abs(np.polyval(num, wz) / np.polyval(den, wz)))
    del z
    crossings = _positive_roots(p)
    if len(crossings) or not value > 0:
        where = crossings[0] if len(crossings) else y
        wc = float(np.pi / h if np.isinf(where) else (2.0 / h) * np.arctan(np.sqrt(where * x0) * h / 2.0))
        return _refuse(f"|L| reaches 1 at {wc / (2 * np.pi):.6g} Hz (|L| = {gain:.9g} where tightest): "
                       "some delay makes the loop unstable", dc=dc, margin=min(value, 0.0), w=w, gain=gain)
    return Certificate(True, float(value), w, gain, dc, "")


# ---------------------------------------------------------------- IF-OFP indices at the loop rate

def _flip(side: Side, sign: float) -> tuple:
    return sign * side.num, side.den


def sampled_indices(side: Side, sign: float = 1.0) -> Indices:
    """IF-OFP indices ``(delta, eps)`` of ``sign * G(z)`` on the unit circle, exactly.

    Lexicographic as :mod:`orchestrator.analysis.dissipativity`: ``delta = min Re G(e^{jwh})``,
    then ``eps = min (Re G - delta) / |G|^2``. On the axis ``w = j nu`` both are ratios of
    polynomials in ``nu^2``, minimised at their critical points (no grid); a pole at ``z = 1`` (a
    Tustin spring), where ``Re G`` stays finite, is divided out.
    """
    num, den = _flip(side, sign)
    norm = np.abs(den).max()
    num, den = num / norm, den / norm
    x0 = _scale(num, den)
    re, d2, n2 = (_on_axis(a, b, x0) for a, b in ((num, den), (den, den), (num, num)))
    re_p, d2_p = re, d2
    while len(d2_p) > 1 and abs(d2_p[0]) <= 1e-12 * np.abs(d2_p).max() and abs(re_p[0]) <= 1e-9 * np.abs(re_p).max():
        d2_p, re_p = d2_p[1:], re_p[1:]           # a common factor y: the pole at w = 0
    delta, _ = _minimum(re_p, d2_p)
    # (Re G - delta) / |G|^2 = (re - delta d2) / n2: 0 where |G| is infinite (eps <= 0 there)
    eps, _ = _minimum(P.polysub(re, delta * d2), n2) if np.any(n2) else (0.0, 0.0)
    return Indices(delta=float(delta), eps=float(eps if abs(eps) > 1e-12 else 0.0))


def sampled_indices_lmi(side: Side, sign: float = 1.0) -> Indices:
    """The same indices by the KYP lemma (cvxpy), in its bilinear form.

    ``sign * G`` is dissipative with supply ``u y - delta u^2 - eps y^2`` on the unit circle iff
    the discrete KYP LMI ``[[A'PA - P, A'PB], [B'PA, B'PB]] - N' Pi N <= 0`` (``N`` maps ``[x; u]``
    to ``[u; y]``) has a solution ``P >= 0``; Tustin's map ``z = (1 + wh/2)/(1 - wh/2)`` carries
    the unit circle onto the imaginary axis, and that LMI onto the continuous KYP LMI of the
    bilinear model with the same ``P`` (up to a positive factor), so both are feasible for the same
    ``(delta, eps)``. The continuous form is solved (:func:`orchestrator.analysis.dissipativity.ifofp_lmi`,
    CLARABEL): written directly in ``z``, the LMI's entries ``A'PA - P`` cancel to ``O(h)`` near
    ``z = 1`` and the solver failed on a Tustin spring at 1 kHz. Lexicographic: the largest ``delta``
    at ``eps = 0``, then the largest ``eps``.

    Raises
    ------
    ValueError
        When the LMI is infeasible for every ``delta`` or the solver fails.
    """
    import cvxpy as cp

    from .dissipativity import ifofp_lmi

    num, den = _flip(side, sign)
    try:
        return ifofp_lmi(num, den)
    except cp.error.SolverError as exc:
        raise ValueError(f"KYP LMI: {exc}") from None


__all__ = ["Certificate", "CertificateError", "NotLinear", "Side", "Sides", "certify", "minimal_realisation",
           "reflections", "sampled_indices", "sampled_indices_lmi", "sides"]
