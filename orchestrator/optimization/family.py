"""The certified family of designs and standard wave variables (docs/analysis.md, section 8).

For ``0 <= c <= delta_e`` the environment is also IF-OFP with the weaker index ``delta' = c``
(``P(c) = [[-c, 1/2], [1/2, -eps_e]]``, ``P(c) - P_e = diag(delta_e - c, 0) >= 0``), so eq. (4)
applied with ``P(c)`` instead of ``P_e`` gives a design with ``P_t = P(c)`` for any constant delay
(eq. 6 with ``P(c)``) and the test of Section 2.1 with margins ``eps_l + c`` and ``eps_e + delta_l``.
``c = delta_e`` is the paper's design. With ``eps_e = 0`` the member ``(phi, c)`` is standard wave
variables of impedance ``beta = cot(phi) + c`` on the port ``(xdot, f - c xdot)`` of ``Z_e - c``:

    Z_h = c + beta (1 + Gamma e^{-sT}) / (1 - Gamma e^{-sT}),   Gamma = (Z_e - c - beta) / (Z_e - c + beta),

so ``c = 0`` is standard wave variables with ``b = beta``.

Public API (parallel to :func:`orchestrator.optimization.certified_optimum`)
---------------------------------------------------------------------------
``family_optimum(env, T, bounds="signed", b_max=100.0, grid=None, supply=None, n_c=N_C) -> FamilyOptimum``
    Certified minimum of ``J`` over the family ``(phi, c)``, ``phi`` in the arc that ``B`` of
    ``bounds`` reaches for ``P(c)`` (``"signed"``: symmetric ``B``; ``"nonneg"``: diagonal ``B``,
    which reaches what every non-negative class reaches). Also the per-``c`` curve ``J*(c)``.
``family_curve(env, T, c_values, bounds="signed", grid=None, supply=None) -> tuple[CurvePoint, ...]``
    ``J*(c)`` (the certified 1-D search over ``phi``) at given ``c``.
``wave_optimum(env, T, grid=None, supply=None) -> WaveOptimum``
    Standard wave variables with the ``J``-optimal wave impedance ``b``.
``family_design(phi, c, eps, bounds="signed", b_max=100.0) -> Scattering``
    ``B``, ``theta`` (eq. 4 with ``P(c)``) and ``M`` of the member ``(phi, c)``.
``certifying_supply(M, delta_e, eps_e) -> (delta', eps') | None``
    The supply of the family (or passivity, ``(0, 0)``) for which ``M`` satisfies eq. (4).
``DESIGNS = ("family", "wave")``: the names ``telecosim optimize --class`` accepts besides the
    ``B`` classes (they are not ``B`` classes: the config's ``[optimize] class``, ``demo`` and the
    study kinds keep to :data:`orchestrator.optimization.structure.CLASSES`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from ..analysis.cost import Grid, cost_from, prepare
from ..analysis.dissipativity import family_indices
from ..analysis.scattering import check_supply, rotation, scattering_matrix, supply_matrix, wave_variables
from . import reference, structure
from .batch_cost import BatchCost, coefficient_rows
from .classes import Optimum
from .structure import DESIGNS

__all__ = ["DESIGNS", "N_C", "CurvePoint", "FamilyOptimum", "WaveOptimum", "family_optimum", "family_curve",
           "wave_optimum", "family_design", "family_matrices", "certifying_supply"]

#: Points of the ``c`` grid of the family search (``c = 0`` and ``c = delta_e`` included).
N_C = 9
#: ``phi`` scan points per arc and ``c`` (as :func:`orchestrator.optimization.reference.search`).
N_SCAN = 192
#: Scan minima polished per ``c``; curve minima refined in ``(phi, c)``.
REFINE = 3
REFINE_C = 2
#: Absolute tolerance (rad) of the ``phi`` polish (as the reference search).
XATOL = 1e-10
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def _family_forms(phi, c, eps: float):
    """:meth:`BatchCost.forms` of :func:`family_matrices` (flat ``phi``, ``c``), without building ``M``."""
    phi, c = np.broadcast_arrays(np.asarray(phi, dtype=float).ravel(), np.asarray(c, dtype=float).ravel())
    cos, sin = np.cos(phi), np.sin(phi)
    return coefficient_rows(cos, sin, -(0.5 * cos + c * sin), eps * cos + 0.5 * sin)


def _family_one(qc: "BatchCost", phi: float, c: float, eps: float) -> float:
    cos, sin = math.cos(phi), math.sin(phi)
    return qc.one(cos, sin, -(0.5 * cos + c * sin), eps * cos + 0.5 * sin)


# --------------------------------------------------------------------------- the family's geometry
def family_matrices(phi, c, eps: float) -> np.ndarray:
    """A representative ``M`` of the family member ``(phi, c)`` (``phi``, ``c`` broadcast).

    Rows ``m1 = (cos phi, sin phi)`` and ``m2 = (-(cos phi / 2 + c sin phi), eps cos phi + sin phi / 2)``,
    which is ``J adj(P(c)) m1``: the direction eq. (4) with ``P(c)`` fixes (structure result).
    """
    phi, c = np.broadcast_arrays(np.asarray(phi, dtype=float), np.asarray(c, dtype=float))
    cos, sin = np.cos(phi), np.sin(phi)
    return np.stack([np.stack([cos, sin], -1), np.stack([-(cos / 2 + c * sin), eps * cos + sin / 2], -1)], -2)


def _b_class(bounds: str) -> str:
    """The ``B`` class that builds a family design: diagonal (non-negative) or symmetric (signed)."""
    structure.check_class("symmetric", bounds)
    return "symmetric" if bounds == "signed" else "diagonal"


def _arc(c: float, eps: float, bounds: str) -> tuple[float, float]:
    """The reachable arc of ``phi`` at ``c`` (one open arc: ``P(c)`` is passive for ``c, eps >= 0``)."""
    arcs = structure.reachable_arcs(supply_matrix(c, eps), _b_class(bounds), bounds)
    if len(arcs) != 1:
        raise ValueError(f"the family's reachable set at c = {c:.6g} is not one arc: {arcs}")
    return arcs[0]


def _arc_closed(c: float, eps: float, bounds: str) -> tuple[float, float]:
    """:func:`_arc` in closed form (scalar arithmetic, for the local refinement).

    Non-negative ``B``: ``(0, pi/2)``. Signed: ``eps cos^2 + sin cos + c sin^2 > 0``
    (``m1^T P(c)^-1 m1 > 0``), the arc of :func:`orchestrator.optimization.structure.admissible_arc`.
    """
    if bounds == "nonneg":
        return 0.0, math.pi / 2
    mean, half, off = (eps + c) / 2, (eps - c) / 2, 0.5  # P(c)^-1 up to the factor 1/|det P(c)| > 0
    radius = math.hypot(half, off)
    psi = 0.5 * math.atan2(off, half)
    gamma = 0.5 * math.acos(max(-1.0, min(1.0, -mean / radius)))
    return psi - gamma, psi + gamma


def _edges(lo: float, hi: float) -> tuple[float, float]:
    return lo + reference.EDGE * (hi - lo), hi - reference.EDGE * (hi - lo)


def _t_grid(n: int) -> np.ndarray:
    return (1 - np.cos(np.pi * np.linspace(0.0, 1.0, n))) / 2


def _golden(f, lo, hi, xatol: float):
    """Golden-section search on many brackets in lockstep (one batched ``f`` call per iteration).

    ``f`` maps an array of abscissae (one per bracket) to the costs. Returns the best abscissae,
    their costs and the number of evaluations.
    """
    a, b = np.array(lo, dtype=float), np.array(hi, dtype=float)
    x1, x2 = b - _GOLDEN * (b - a), a + _GOLDEN * (b - a)
    f1, f2 = f(x1), f(x2)
    evaluations = 2 * a.size
    width = float(np.max(b - a)) if a.size else 0.0
    steps = max(0, math.ceil(math.log(xatol / width) / math.log(_GOLDEN))) if width > xatol else 0
    for _ in range(steps):
        left = f1 <= f2                          # the minimum is in [a, x2]
        b = np.where(left, x2, b)
        a = np.where(left, a, x1)
        new = np.where(left, b - _GOLDEN * (b - a), a + _GOLDEN * (b - a))
        fn = f(new)
        evaluations += a.size
        x2, f2, x1, f1 = (np.where(left, x1, new), np.where(left, f1, fn),
                          np.where(left, new, x2), np.where(left, fn, f2))
    best = f1 <= f2
    return np.where(best, x1, x2), np.where(best, f1, f2), evaluations


@dataclass(frozen=True)
class CurvePoint:
    """``J*(c)``: the optimum over ``phi`` at one ``c``."""

    c: float
    phi: float
    J: float
    boundary: bool

    def beta(self, eps: float) -> float | None:
        """Wave impedance ``cot(phi) + c`` of the member (``eps_e = 0`` only, else None)."""
        return float(1.0 / math.tan(self.phi) + self.c) if eps == 0.0 else None

    def to_dict(self, eps: float = 0.0) -> dict:
        return {"c": float(self.c), "phi_deg": float(np.degrees(self.phi)), "J": float(self.J),
                "boundary": bool(self.boundary), "beta": self.beta(eps)}


def _search_curve(qc: BatchCost, c_values, eps: float, bounds: str, n_scan: int = N_SCAN,
                  refine: int = REFINE, xatol: float = XATOL):
    """The certified 1-D search over ``phi`` at every ``c`` at once (scan, then lockstep polish).

    Per ``c`` exactly the rule of :func:`orchestrator.optimization.reference.search`: ``n_scan``
    points clustered towards the open ends of the arc, the ``refine`` best local minima of the
    scan polished on their bracket to ``xatol``; a polish that is not better keeps the scan point.
    """
    c_values = np.asarray(c_values, dtype=float)
    t = _t_grid(n_scan)
    ends = np.array([_edges(*_arc(float(c), eps, bounds)) for c in c_values])
    phi = ends[:, :1] + (ends[:, 1:] - ends[:, :1]) * t            # (n_c, n_scan)
    J = qc.of_forms(*_family_forms(phi, np.repeat(c_values, n_scan), eps)).reshape(phi.shape)
    evaluations = J.size
    rows, cols, scanned = [], [], []
    for k in range(len(c_values)):
        row = J[k]
        interior = np.where((row[1:-1] <= row[:-2]) & (row[1:-1] <= row[2:]))[0] + 1
        edge = [i for i in (0, n_scan - 1) if row[i] <= row[max(i - 1, 0)] and row[i] <= row[min(i + 1, n_scan - 1)]]
        found = sorted(list(interior) + edge, key=lambda i: row[i])[:refine]
        if not found or not np.isfinite(row[found[0]]):
            raise ValueError(f"no finite cost on the family's arc at c = {c_values[k]:.6g}")
        rows += [k] * len(found)
        cols += found
        scanned += [row[i] for i in found]
    rows, cols, scanned = np.array(rows), np.array(cols), np.array(scanned)
    lo, hi = phi[rows, np.maximum(cols - 1, 0)], phi[rows, np.minimum(cols + 1, n_scan - 1)]
    cc = c_values[rows]

    x, fx, n = _golden(lambda p: qc.of_forms(*_family_forms(p, cc, eps)), lo, hi, xatol)
    evaluations += n
    keep = fx <= scanned
    x, fx = np.where(keep, x, phi[rows, cols]), np.where(keep, fx, scanned)
    spacing = phi[rows, 1] - phi[rows, 0]
    at_edge = np.minimum(x - ends[rows, 0], ends[rows, 1] - x) <= 2 * xatol + 1e-3 * spacing
    curve = []
    for k in range(len(c_values)):
        mine = np.where(rows == k)[0]
        j = mine[np.argmin(fx[mine])]
        curve.append(CurvePoint(c=float(c_values[k]), phi=float(x[j]), J=float(fx[j]), boundary=bool(at_edge[j])))
    return curve, evaluations


def _refine(qc: BatchCost, start: CurvePoint, delta: float, eps: float, bounds: str):
    """Local minimisation over the family from a curve point, in the coordinates of the two rows.

    ``Z_h`` depends on ``M`` through the directions ``phi1``, ``phi2`` of its rows only, and a pair
    is a member of the family iff the ``c`` that makes eq. (4) hold (``m1^T P(c)^-1 m2 = 0``, affine
    in ``c``) lies in ``[0, delta_e]`` and ``phi1`` in the (edge-trimmed) arc of ``c``. In
    ``(phi, c)`` an interior optimum can sit in a narrow curved valley (``J`` stiff in the return
    row ``-(b + 2c), 1``, flat along it: 80-fold for a 1 % step across, 1e-5 along, in one survey
    case), where Nelder-Mead and L-BFGS-B stalled; in ``(phi1, phi2)`` the valley is aligned with an
    axis. Nelder-Mead (deterministic, derivative-free), ``+inf`` outside the family. Returns
    ``(phi, c, J, evaluations)``.
    """
    phi1 = start.phi
    cos, sin = math.cos(phi1), math.sin(phi1)
    phi2 = math.atan2(eps * cos + sin / 2, -(cos / 2 + start.c * sin))
    scale = 1e-3  # rad per unit of the search coordinates

    def member(p1, p2):
        x1, y1, x2, y2 = math.cos(p1), math.sin(p1), math.cos(p2), math.sin(p2)
        if y1 * y2 == 0:
            return None
        c = -(eps * x1 * x2 + (x1 * y2 + y1 * x2) / 2) / (y1 * y2)
        if not 0 <= c <= delta:
            return None
        lo, hi = _edges(*_arc_closed(c, eps, bounds))
        p1 = lo + (p1 - lo) % math.pi
        return (p1, c) if p1 <= hi else None

    def f(x):
        p1, p2 = phi1 + x[0] * scale, phi2 + x[1] * scale
        if member(p1, p2) is None:
            return math.inf
        return qc.one(math.cos(p1), math.sin(p1), math.cos(p2), math.sin(p2))

    with np.errstate(invalid="ignore"):  # inf - inf in scipy's convergence test: outside the family
        res = minimize(f, [0.0, 0.0], method="Nelder-Mead",
                       options={"initial_simplex": [[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]], "xatol": 1e-7,
                                "fatol": 1e-13 * start.J, "maxfev": 600})
    found = member(phi1 + res.x[0] * scale, phi2 + res.x[1] * scale)
    if found is None or not res.fun < start.J:
        return start.phi, start.c, start.J, int(res.nfev)
    return found[0], found[1], _family_one(qc, found[0], found[1], eps), int(res.nfev)


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class FamilyOptimum(Optimum):
    """The certified family's optimum (:class:`orchestrator.optimization.Optimum` plus the family).

    Extra fields: ``c`` (the assumed input index of the design, ``0 <= c <= delta_e``),
    ``location`` (``"delta_e"``: the paper's eq. (4) design; ``"zero"``: ``c = 0``, standard
    wave variables when ``eps_e = 0``; ``"interior"``), ``curve`` (:class:`CurvePoint` per grid
    ``c``: ``J*(c)``). ``theta`` solves eq. (4) for ``P(c)``, not for ``P_e``.
    """

    c: float = 0.0
    location: str = ""
    curve: tuple = ()

    @property
    def design_supply(self) -> tuple[float, float]:
        """``(delta', eps')`` that the design is certified with: ``(c, eps_e)``."""
        return float(self.c), float(self.supply[1])

    @property
    def beta(self) -> float | None:
        """Wave impedance applied to ``Z_e - c`` (``eps_e = 0`` only)."""
        return CurvePoint(self.c, self.phi, self.J, self.boundary).beta(self.supply[1])

    def to_dict(self) -> dict:
        delta, eps = self.supply
        ends = {p.c: p.J for p in self.curve}
        return {**super().to_dict(), "c": float(self.c),
                "c_fraction": float(self.c / delta) if delta > 0 else 0.0, "location": self.location,
                "design_supply": list(self.design_supply), "beta": self.beta,
                "J_at_delta_e": ends.get(delta), "J_at_zero": ends.get(0.0),
                "curve": [p.to_dict(eps) for p in self.curve]}


@dataclass(frozen=True)
class WaveOptimum(Optimum):
    """Standard wave variables with the ``J``-optimal impedance ``b`` (``theta = 45 deg``,
    ``B = diag(sqrt b, 1/sqrt b)``; ``b_max`` is the largest entry of that ``B``: no box applies).

    ``certified``: the environment is passive (``delta_e >= 0``), so the channel is passive for any
    constant delay and the test of Section 2.1 applies with the supply ``(0, 0)``.
    """

    b: float = 1.0
    certified: bool = True

    def to_dict(self) -> dict:
        return {**super().to_dict(), "b": float(self.b), "certified": bool(self.certified),
                "design_supply": [0.0, 0.0],
                "family_c": 0.0 if self.supply[1] == 0.0 and self.supply[0] >= 0 else None}


# --------------------------------------------------------------------------- searches
def _setup(env, T, grid, supply):
    grid = grid or Grid()
    if supply is None:
        ind = family_indices(env.polys)
        supply = (ind.delta, ind.eps)
    delta, eps = float(supply[0]), float(supply[1])
    check_supply(supply_matrix(delta, eps))
    return grid, prepare(env, grid, T), (delta, eps)


def _c_grid(delta: float, n_c: int) -> np.ndarray:
    if not delta >= 0:
        raise ValueError(f"the certified family is empty: delta_e = {delta:.6g} < 0 (Z_e - c is passive for "
                         "no c >= 0; the environment is not passive)")
    if n_c < 2:
        raise ValueError(f"n_c must be >= 2, got {n_c}")
    if delta == 0.0:
        return np.zeros(1)
    c = np.linspace(0.0, delta, int(n_c))
    c[-1] = delta  # exactly P_e at the last point
    return c


def family_design(phi: float, c: float, eps: float, bounds: str = "signed", b_max: float = 100.0):
    """The design of the family member ``(phi, c)``: :class:`~orchestrator.analysis.scattering.Scattering`
    with ``B`` of the class (symmetric for ``signed``, diagonal for ``nonneg``,
    :func:`orchestrator.optimization.structure.b_from_phi` for ``P(c)``), ``theta`` from eq. (4) with
    ``P(c)`` and ``M = R(theta) B``, verified (``W = M^-T P(c) M^-1`` diagonal, ``M^T W M = P(c)``).

    Raises
    ------
    ValueError
        When ``phi`` is not reachable at ``c`` (``ScatteringError`` when the verification fails).
    """
    Pc = supply_matrix(c, eps)
    return scattering_matrix(structure.b_from_phi(phi, Pc, _b_class(bounds), bounds, b_max), Pc)


def family_curve(env, T: float, c_values, bounds: str = "signed", grid: Grid | None = None,
                 supply=None) -> tuple:
    """``J*(c)`` at each of ``c_values`` (each in ``[0, delta_e]``): the certified 1-D search over ``phi``.

    Returns a tuple of :class:`CurvePoint`.
    """
    grid, prep, (delta, eps) = _setup(env, T, grid, supply)
    c_values = np.asarray(c_values, dtype=float)
    if np.any(c_values < 0) or np.any(c_values > delta):
        raise ValueError(f"c must lie in [0, delta_e] = [0, {delta:.6g}]")
    curve, _ = _search_curve(BatchCost(prep), c_values, eps, bounds)
    return tuple(curve)


def family_optimum(env, T: float, bounds: str = "signed", b_max: float = 100.0, grid: Grid | None = None,
                   supply=None, n_c: int = N_C) -> FamilyOptimum:
    """Certified minimum of ``J`` over the family ``(phi, c)``, ``0 <= c <= delta_e``.

    Search (docs/analysis.md section 8): the certified 1-D search over ``phi`` of
    :func:`orchestrator.optimization.certified_optimum` (192-point scan per arc, the 3 best scan
    minima polished to 1e-10 rad) at each of ``n_c`` equally spaced ``c`` (``0`` and
    ``delta_e`` included), batched: the curve ``J*(c)``. Then a local refinement over the family
    (:func:`_refine`) from the best ``REFINE_C`` local minima of the curve; an end of the curve
    counts only when ``J`` falls from it into the family (``dJ*/dc = dJ/dc`` at its ``phi``).
    The design is ``B`` of the class (symmetric for ``signed``, diagonal for ``nonneg``) with
    first-row direction ``phi``, scaled to ``max |b_ij| = b_max``, and ``theta`` from eq. (4)
    with ``P(c)`` (verified).

    Raises
    ------
    ValueError
        When ``delta_e < 0`` (the family is empty) or the bounds are unknown.

    Examples
    --------
    >>> from orchestrator.analysis.environment import make_environment
    >>> env = make_environment("SpringDamper", {"k": 500.0, "b": 20.0})
    >>> opt = family_optimum(env, 0.001, "signed", 100.0, Grid("linear", -100, 100, 1000))
    >>> opt.location, round(opt.J, 2), round(opt.curve[-1].J, 2)
    ('zero', 618.56, 733.89)
    """
    _b_class(bounds)
    if not (np.isfinite(b_max) and b_max > 0):
        raise ValueError(f"b_max must be > 0, got {b_max!r}")
    grid, prep, (delta, eps) = _setup(env, T, grid, supply)
    qc = BatchCost(prep)
    c_values = _c_grid(delta, n_c)
    curve, evaluations = _search_curve(qc, c_values, eps, bounds)
    # (J, phi, c, boundary) of every candidate: the curve's points and the refined ones
    candidates = [(p.J, p.phi, p.c, p.boundary) for p in curve]
    values = np.array([p.J for p in curve])
    minima = [k for k in range(len(curve))
              if values[k] <= values[max(k - 1, 0)] and values[k] <= values[min(k + 1, len(curve) - 1)]]
    starts = []
    for k in minima if len(curve) > 1 else []:
        if k in (0, len(curve) - 1):  # an end: refine only if J* falls into the family there
            inward = curve[k].c + (1e-4 if k == 0 else -1e-4) * delta  # dJ*/dc = dJ/dc at phi* (envelope)
            evaluations += 1
            if not _family_one(qc, curve[k].phi, inward, eps) < curve[k].J * (1 + 1e-12):
                continue
        starts.append(k)
    for k in sorted(starts, key=lambda k: values[k])[:REFINE_C]:
        p, c, J, n = _refine(qc, curve[k], delta, eps, bounds)
        evaluations += n
        lo, hi = _edges(*_arc_closed(c, eps, bounds))
        near = 2 * XATOL + 1e-3 * (hi - lo) * _t_grid(N_SCAN)[1]  # as a curve point's boundary flag
        candidates.append((J, p, c, bool(min(p - lo, hi - p) <= near)))
    J0, phi, c, boundary = min(candidates, key=lambda x: x[0])
    # an interior point within rounding of a grid end is that end (whose phi is polished exactly)
    for end in {0.0, delta}:
        k = int(np.argmin(np.abs(c_values - end)))
        if c != end and abs(c - end) <= 1e-7 * max(delta, 1e-300) and curve[k].J <= J0 * (1 + 1e-9):
            J0, phi, c, boundary = curve[k].J, curve[k].phi, curve[k].c, curve[k].boundary
    location = "delta_e" if c == delta else "zero" if c == 0.0 else "interior"  # delta_e = 0: one member
    s = family_design(phi, c, eps, bounds, b_max)
    # the curve's J with the reference kernel (one batched call)
    exact = cost_from(family_matrices([p.phi for p in curve], [p.c for p in curve], eps), prep)
    curve = tuple(CurvePoint(p.c, p.phi, float(J), p.boundary) for p, J in zip(curve, exact))
    return FamilyOptimum(cls="family", bounds=bounds, b_max=float(b_max), B=s.B, theta=s.theta, M=s.M,
                         J=float(cost_from(s.M, prep)), phi=structure.phi_of(s.M), T=float(T), grid=grid,
                         evaluations=int(evaluations), boundary=bool(boundary), method="family",
                         supply=(delta, eps), c=float(c), location=location, curve=curve)


def wave_optimum(env, T: float, grid: Grid | None = None, supply=None) -> WaveOptimum:
    """Standard wave variables with the ``J``-optimal wave impedance ``b``.

    Wave variables are eq. (4) for the passivity supply ``P_0 = [[0, 1/2], [1/2, 0]]``
    (``theta = 45 deg`` for ``B = diag(sqrt b, 1/sqrt b)``); their first-row direction is
    ``phi = atan(1/b)`` on ``(0, 90 deg)``, so the certified 1-D search of
    :func:`orchestrator.optimization.reference.search` over that arc gives the optimal ``b = cot phi``.

    Examples
    --------
    >>> from orchestrator.analysis.environment import make_environment
    >>> env = make_environment("SpringDamper", {"k": 500.0, "b": 20.0})
    >>> opt = wave_optimum(env, 0.001, Grid("linear", -100, 100, 1000))
    >>> round(opt.b, 3), round(opt.J, 2)
    (46.787, 618.56)
    """
    grid, prep, (delta, eps) = _setup(env, T, grid, supply)
    P0 = supply_matrix(0.0, 0.0)
    found = reference.search(prep, P0, structure.reachable_arcs(P0, "diagonal", "nonneg"))
    b = 1.0 / math.tan(found.phi)
    B, theta = wave_variables(b)
    M = rotation(theta) @ B
    return WaveOptimum(cls="wave", bounds="nonneg", b_max=float(np.max(B)), B=B, theta=float(theta), M=M,
                       J=float(cost_from(M, prep)), phi=structure.phi_of(M), T=float(T), grid=grid,
                       evaluations=found.evaluations, boundary=found.boundary, method="reference",
                       supply=(delta, eps), b=float(b), certified=bool(delta >= 0))


def certifying_supply(M, delta_e: float, eps_e: float, tol: float = 1e-9):
    """The supply ``(delta', eps')`` of the certified family for which ``M`` satisfies eq. (4), or None.

    Tries ``P(c) = [[-c, 1/2], [1/2, -eps_e]]`` with the one ``c`` that makes
    ``W(c) = M^-T P(c) M^-1`` diagonal (``W_12(c)`` is affine in ``c``:
    ``W(c) = W(delta_e) + (delta_e - c) x x^T`` with ``x`` the first row of ``M^-1``), accepted
    when ``0 <= c <= delta_e`` (to ``tol``), then passivity
    ``(0, 0)`` (standard wave variables, when ``delta_e >= 0``); in both cases the channel-passive
    root (``W_11 > 0 > W_22``) is required.
    """
    M = np.asarray(M, dtype=float)
    try:
        X = np.linalg.inv(M)
    except np.linalg.LinAlgError:
        return None

    def split(P):
        W = X.T @ P @ X
        scale = np.max(np.abs(W))
        return bool(abs(W[0, 1]) <= tol * scale and W[0, 0] > 0 > W[1, 1])

    x = X[0]                           # W(c) = W(delta_e) + (delta_e - c) x x^T
    We = X.T @ supply_matrix(delta_e, eps_e) @ X
    scale = max(abs(delta_e), 1.0)
    if abs(x[0] * x[1]) > 0:
        c = delta_e + We[0, 1] / (x[0] * x[1])
        if -tol * scale <= c <= delta_e + tol * scale:
            c = 0.0 if abs(c) <= tol * scale else delta_e if abs(c - delta_e) <= tol * scale else c
            if split(supply_matrix(c, eps_e)):
                return float(c), float(eps_e)
    elif split(supply_matrix(delta_e, eps_e)):
        return float(delta_e), float(eps_e)
    if delta_e >= 0 and split(supply_matrix(0.0, 0.0)):
        return 0.0, 0.0
    return None


