"""Deterministic reference optimiser: a global one-dimensional search over ``phi``.

By the structure result (:mod:`orchestrator.optimization.structure`) ``J(B) = J(phi(B))``, so the
minimum over a class is the minimum of ``J(phi)`` over the class's reachable arcs. Each arc is
scanned on ``n_scan`` points clustered towards its (open) ends, then every scan minimum among the
best ``refine`` is polished with bounded Brent to ``xatol``. The scan is one vectorised
evaluation; the whole search costs a few hundred evaluations of ``J``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from ..analysis.cost import Prepared, cost_from
from .structure import matrices, second_row_map

#: Relative distance from an open arc end where the search stops (``B`` becomes singular there).
EDGE = 1e-6


@dataclass(frozen=True)
class Search:
    """Result of the one-dimensional search."""

    phi: float
    J: float
    boundary: bool
    evaluations: int


def search(prep: Prepared, Pe, arcs, n_scan: int = 192, refine: int = 3, xatol: float = 1e-10) -> Search:
    """Minimise ``J(phi)`` over the union of open ``arcs``."""
    t = (1 - np.cos(np.pi * np.linspace(0.0, 1.0, n_scan))) / 2
    candidates = []
    evaluations = 0
    rows = second_row_map(Pe)
    for lo, hi in arcs:
        a, b = lo + EDGE * (hi - lo), hi - EDGE * (hi - lo)
        phi = a + (b - a) * t
        J = cost_from(matrices(phi, Pe, rows), prep)
        evaluations += phi.size
        J = np.where(np.isfinite(J), J, np.inf)
        interior = np.where((J[1:-1] <= J[:-2]) & (J[1:-1] <= J[2:]))[0] + 1
        ends = [i for i in (0, n_scan - 1) if J[i] <= J[max(i - 1, 0)] and J[i] <= J[min(i + 1, n_scan - 1)]]
        for i in list(interior) + ends:
            candidates.append((float(J[i]), phi, int(i), a, b))
    if not candidates:
        raise ValueError("no finite cost on the reachable set")
    candidates.sort(key=lambda c: c[0])
    best = None
    for J0, phi, i, a, b in candidates[:refine]:
        lo, hi = phi[max(i - 1, 0)], phi[min(i + 1, len(phi) - 1)]
        res = minimize_scalar(lambda x: float(cost_from(matrices(x, Pe, rows), prep)), bounds=(lo, hi),
                              method="bounded", options={"xatol": xatol})
        evaluations += int(res.nfev)
        x, fx = (float(res.x), float(res.fun)) if res.fun <= J0 else (float(phi[i]), J0)
        at_edge = min(x - a, b - x) <= 2 * xatol + 1e-3 * (phi[1] - phi[0])
        if best is None or fx < best.J:
            best = Search(phi=x, J=fx, boundary=bool(at_edge), evaluations=0)
    return Search(phi=best.phi, J=best.J, boundary=best.boundary, evaluations=evaluations)
