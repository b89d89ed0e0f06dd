"""Transparency cost ``J = sum_m int |Z_h(jw) - Z_e(jw)|^2 dw`` (eq. 14) on an explicit grid.

``kind = "linear"``: ``numpy.linspace(w_min, w_max, n)`` with trapezoid weights over the whole,
possibly two-sided, range (``w_min = -w0``, ``w_max = w0`` is the paper's ``int_{-w0}^{w0}``).
``kind = "log"``: ``numpy.logspace(log10 w_min, log10 w_max, n)`` over positive frequencies with
trapezoid weights, counted twice since ``|dZ(jw)|^2`` is even in ``w`` (real-coefficient
systems: ``Z(-jw) = conj Z(jw)``).

The integrand near ``w = 0`` (docs/analysis.md): an environment with a spring (a pole of ``Z_e``
at ``s = 0``: all three environment components) displays the stiffness
``k_h = k det M / (det M + k T mu12 mu22)`` instead of ``k``, so ``|dZ|^2 ~ (k_h - k)^2 / w^2``:
not integrable at 0. The grid value of ``J`` is then dominated by the points nearest 0
(about ``8 (k_h - k)^2 / dw`` for an even linear grid) and :func:`poles_in_band` reports it.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from .impedance import characteristic

KINDS = ("linear", "log")


class GridError(ValueError):
    """A grid that cannot be used (bad bounds, or a grid point on a pole of ``Z_e``)."""


@dataclass(frozen=True)
class Grid:
    """Frequency grid of the cost (rad/s)."""

    kind: str = "linear"
    w_min: float = -100.0
    w_max: float = 100.0
    n: int = 1000

    def __post_init__(self):
        if self.kind not in KINDS:
            raise GridError(f"grid kind must be one of {KINDS}, got {self.kind!r}")
        if not (np.isfinite(self.w_min) and np.isfinite(self.w_max) and self.w_max > self.w_min):
            raise GridError(f"need finite w_min < w_max, got {self.w_min}, {self.w_max}")
        if self.kind == "log" and self.w_min <= 0:
            raise GridError(f"a log grid needs w_min > 0, got {self.w_min}")
        if int(self.n) != self.n or self.n < 2:
            raise GridError(f"need an integer n >= 2, got {self.n}")

    def frequencies(self) -> np.ndarray:
        """The grid points ``w``."""
        if self.kind == "linear":
            return np.linspace(self.w_min, self.w_max, int(self.n))
        return np.logspace(np.log10(self.w_min), np.log10(self.w_max), int(self.n))

    def weights(self) -> np.ndarray:
        """Trapezoid weights (doubled for a log grid), so that ``J = sum(weights * |dZ|^2)``."""
        w = self.frequencies()
        dw = np.diff(w)
        weights = np.zeros_like(w)
        weights[:-1] += dw / 2
        weights[1:] += dw / 2
        return 2.0 * weights if self.kind == "log" else weights

    def band(self) -> tuple[float, float]:
        """The positive band ``(lo, hi)`` (rad/s) the grid stands for, for plots and peaks: a log
        grid's own ``(w_min, w_max)``; a linear grid's ``(hi / 1000, hi)``, ``hi = max |w|``."""
        hi = max(abs(self.w_min), abs(self.w_max))
        return (self.w_min if self.kind == "log" else hi / 1000, hi)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "w_min": float(self.w_min), "w_max": float(self.w_max), "n": int(self.n)}


@dataclass(frozen=True)
class Prepared:
    """Everything of ``J`` that does not depend on ``M``: evaluate once, reuse for every candidate."""

    s: np.ndarray        # (N,)
    Ze: np.ndarray       # (F, N)
    weights: np.ndarray  # (N,)
    T: float
    parts: tuple = ()    # real arrays (F*N,) of the factorised error, see _cost_block


#: Largest phase ``w T`` (rad) of the delay on the grid: ``exp(-j w T)`` keeps about
#: ``1e-16 * w T`` rad of precision, so beyond this the delay term is noise (and at ``w T = inf``
#: NaN, with every cost NaN).
MAX_PHASE = 1e9


def check_delay(grid: Grid, T: float) -> None:
    """Refuse a round-trip delay whose phase on the grid cannot be computed.

    Raises
    ------
    GridError
        When ``T`` is not finite, negative, or ``T * max|w| > MAX_PHASE``.
    """
    if not (np.isfinite(T) and T >= 0):
        raise GridError(f"round-trip delay T must be finite and >= 0, got {T!r}")
    phase = T * max(abs(grid.w_min), abs(grid.w_max))
    if not phase <= MAX_PHASE:
        raise GridError(f"round-trip delay T = {T:g} s gives a phase w T = {phase:.3g} rad at the "
                        f"grid's largest frequency, beyond {MAX_PHASE:g} rad where exp(-j w T) has "
                        "no precision left")


def prepare(env, grid: Grid, T: float) -> Prepared:
    """Evaluate ``Z_e`` of the family on the grid.

    Raises
    ------
    GridError
        When a grid point hits a pole of ``Z_e`` (e.g. ``w = 0`` for a spring: use an even ``n``
        on a symmetric linear grid, or a log grid), or for a delay :func:`check_delay` refuses.
    """
    check_delay(grid, T)
    w = grid.frequencies()
    s = 1j * w
    Ze = env.response(s)
    if not np.all(np.isfinite(Ze)):
        bad = w[np.any(~np.isfinite(Ze), axis=0)]
        raise GridError(f"grid point(s) w = {bad.tolist()} rad/s hit a pole of Z_e, where J is infinite")
    e = np.exp(-s * T)
    Q = Ze * (e - 1)
    Z2 = Ze * Ze
    weight = np.broadcast_to(grid.weights() * np.abs(1 - e) ** 2, Ze.shape)
    flat = lambda x: np.ascontiguousarray(np.broadcast_to(x, Ze.shape)).ravel()  # noqa: E731
    parts = tuple(flat(x) for x in (Ze.real, Ze.imag, Z2.real, Z2.imag, e.real, e.imag, Q.real, Q.imag, weight))
    return Prepared(s=s, Ze=Ze, weights=grid.weights(), T=float(T), parts=parts)


#: Candidates per block in :func:`cost_from`: keeps the temporaries in cache (about 32k points).
BLOCK_POINTS = 32768


class Workspace(threading.local):
    """Scratch arrays that every cost evaluation of a thread reuses, so that evaluating ``J``
    allocates nothing of the grid's size.

    A fresh allocation of a few hundred kB per evaluation is what glibc serves by ``mmap`` when
    its threshold is fixed (as Dask's workers set it, docs/performance.md): a page fault per 4 kB
    and an ``munmap`` per evaluation, which made a study spend most of its time in the kernel.
    The evaluations block their candidates to about :data:`BLOCK_POINTS` grid points, so each
    kept array stays that small.
    """

    def __init__(self):
        self.flat, self.views = {}, {}

    def get(self, name: str, shape: tuple) -> np.ndarray:
        """A contiguous float array of ``shape`` kept under ``name`` (a view of the thread's
        buffer, grown only when a larger one is asked for); its contents are undefined, and
        the next ``get`` of the same name returns the same memory."""
        view = self.views.get((name, shape))
        if view is None:
            size = math.prod(shape)
            kept = self.flat.get(name)
            if kept is None or kept.size < size:
                kept = self.flat[name] = np.empty(size)
                self.views = {key: v for key, v in self.views.items() if key[0] != name}
            view = self.views[(name, shape)] = kept[:size].reshape(shape)
        return view


#: The scratch arrays of the cost kernels (:class:`Workspace`; one set per thread).
WORKSPACE = Workspace()


def _cost_block(M, prep: Prepared) -> np.ndarray:
    """``J`` of a block of ``M`` from the factorised error (docs/analysis.md, eq. 8 rearranged):

    ``Z_h - Z_e = (1 - e) (c + (a + b) Z_e + d Z_e^2) / (a e - b + d Z_e (e - 1))`` with
    ``a = mu12 mu21``, ``b = mu11 mu22``, ``c = mu11 mu21``, ``d = mu12 mu22``, ``e = exp(-sT)``:
    real arithmetic on precomputed arrays, no complex division. The grid-sized temporaries are
    :data:`WORKSPACE`'s (in place, the same operations in the same order as
    the plain expression ``((nr nr + ni ni) / (dr dr + di di)) @ weight``: the same bits).
    """
    M = np.asarray(M, dtype=float)
    m11, m12, m21, m22 = (M[..., i, j][..., None] for i, j in ((0, 0), (0, 1), (1, 0), (1, 1)))
    a, b, c, d = m12 * m21, m11 * m22, m11 * m21, m12 * m22
    ab = a + b
    zr, zi, z2r, z2i, er, ei, qr, qi, weight = prep.parts
    shape = (len(ab), zr.size)
    nr, ni, dr, di, tmp = (WORKSPACE.get(name, shape) for name in ("nr", "ni", "dr", "di", "tmp"))
    np.multiply(ab, zr, out=nr)          # nr = c + (a + b) zr + d z2r
    nr += c
    nr += np.multiply(d, z2r, out=tmp)
    np.multiply(ab, zi, out=ni)          # ni = (a + b) zi + d z2i
    ni += np.multiply(d, z2i, out=tmp)
    np.multiply(a, er, out=dr)           # dr = a er - b + d qr
    dr -= b
    dr += np.multiply(d, qr, out=tmp)
    np.multiply(a, ei, out=di)           # di = a ei + d qi
    di += np.multiply(d, qi, out=tmp)
    nr *= nr
    ni *= ni
    nr += ni
    dr *= dr
    di *= di
    dr += di
    nr /= dr
    # one M: a dot product of vectors, as the plain expression on 1-D arrays computes it
    return nr[0] @ weight if M.ndim == 2 else nr @ weight


def cost_from(M, prep: Prepared) -> np.ndarray:
    """``J`` for a stack of ``M`` (shape ``(..., 2, 2)``) on prepared data; shape ``M.shape[:-2]``.

    The stack is evaluated in blocks of about :data:`BLOCK_POINTS` complex points.
    """
    M = np.asarray(M, dtype=float)
    if M.ndim == 2:
        return _cost_block(M, prep)
    flat = M.reshape(-1, 2, 2)
    step = max(1, BLOCK_POINTS // prep.Ze.size)
    out = np.concatenate([_cost_block(flat[i:i + step], prep) for i in range(0, len(flat), step)])
    return out.reshape(M.shape[:-2])


def cost(M, env, grid: Grid, T: float) -> np.ndarray:
    """Transparency cost ``J`` (eq. 14) of one ``M`` or a stack of them.

    Examples
    --------
    >>> from orchestrator.analysis.environment import make_environment
    >>> env = make_environment("SpringDamper", {"k": 500.0, "b": 20.0})
    >>> float(cost(np.eye(2), env, Grid("linear", -100, 100, 1000), 0.0))
    0.0
    """
    return cost_from(M, prepare(env, grid, T))


def poles_in_band(M, env, grid: Grid, T: float, n_scan: int = 20000, tol: float = 1e-9) -> list[float]:
    """Frequencies in the grid's band where ``Z_h`` or ``Z_e`` has a pole on the imaginary axis.

    ``Z_e``'s axis poles come from its denominator. ``Z_h``'s are the real ``w`` where the
    characteristic function ``D(jw)`` of eq. (8) (times ``den_e``) vanishes: found as local
    minima of ``|D| / (|den_e| |mu11 mu22| + |num_e| |mu12 mu22|)`` below ``tol`` on a fine scan,
    refined. A grid value of ``J`` over such a band is an artefact of the grid. (The refined
    minimum is rounding-limited: about 3e-9 for Section 5's eq. (4) optimum at 3148 rad/s, a
    pole, which the default ``tol`` misses.)
    """
    from scipy.optimize import minimize_scalar

    M = np.asarray(M, dtype=float)
    lo, hi = (0.0, max(abs(grid.w_min), abs(grid.w_max))) if grid.kind == "linear" else (grid.w_min, grid.w_max)
    if grid.kind == "linear" and grid.w_min > 0:
        lo = grid.w_min
    if grid.kind == "linear" and grid.w_max < 0:
        lo, hi = -grid.w_max, -grid.w_min
    found = {w for w in env.axis_poles() if lo <= w <= hi}
    m11, m12, m21, m22 = M.ravel()
    scale_d, scale_n = abs(m11 * m22) + abs(m12 * m21), abs(m12 * m22)
    for num, den in env.polys:
        def rel(w):
            s = 1j * np.asarray(w, dtype=float)
            d = characteristic(M, np.polyval(num, s), np.polyval(den, s), s, T)
            ref = np.abs(np.polyval(den, s)) * scale_d + np.abs(np.polyval(num, s)) * scale_n
            return np.abs(d) / np.where(ref > 0, ref, 1.0)

        w = np.linspace(lo, hi, n_scan)
        r = rel(w)
        idx = np.where((r[1:-1] <= r[:-2]) & (r[1:-1] <= r[2:]))[0] + 1
        for i in idx:
            res = minimize_scalar(lambda x: float(rel(x)), bounds=(w[i - 1], w[i + 1]), method="bounded",
                                  options={"xatol": 1e-12 * max(1.0, w[i])})
            if res.fun < tol:
                found.add(round(float(res.x), 6))
        if r[0] < tol:
            found.add(round(float(lo), 6))
    return sorted(float(w) for w in found)

