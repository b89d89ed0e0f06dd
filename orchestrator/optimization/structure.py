"""The structure of the design space (proved in docs/analysis.md, section "How many numbers matter").

1. ``Z_h`` (eq. 7) is unchanged when a row of ``M`` is scaled, so only the directions of the two
   rows count.
2. Eq. (4) makes ``W = M^-T P_e M^-1`` diagonal, i.e. ``m1^T P_e^-1 m2 = 0``: the second row is
   fixed by the first, ``m2 ~ J P_e^-1 m1`` (``J`` the 90 degree rotation). The channel-passive
   root (``a > 0``) needs ``m1^T P_e^-1 m1 > 0``.
3. Hence ``Z_h`` depends on ``B`` through one number only: the angle ``phi`` of the first row
   ``m1 = (cos phi, sin phi)`` of ``M``, on the open arc where ``m1^T P_e^-1 m1 > 0``.
4. ``phi`` depends on ``B`` only through ``G = B^T B`` up to scale: ``m1 ~ G n`` with
   ``n = P_e^-1 m1``. A class reaches ``phi`` iff some admissible ``G`` maps ``n`` onto the ray of
   ``m1``: diagonal ``B`` iff ``m1`` and ``n`` lie in the same open quadrant; non-negative
   (symmetric or full) ``B`` (``G_12 >= 0``) iff that, or ``n`` lies in the 2nd/4th quadrant;
   signed symmetric or full ``B`` (any ``G``): the whole admissible arc.
"""

from __future__ import annotations

import numpy as np

CLASSES = ("diagonal", "symmetric", "full")
BOUNDS = ("nonneg", "signed")
#: Design sets that are not classes of ``B`` (:mod:`orchestrator.optimization.family`): only
#: ``telecosim optimize --class`` and the study kind ``optimize`` offer them; the config's
#: ``[optimize] class``, ``demo`` and the other study kinds keep to :data:`CLASSES`.
DESIGNS = ("family", "wave")
_J = np.array([[0.0, -1.0], [1.0, 0.0]])


def first_row(phi) -> np.ndarray:
    """``m1 = (cos phi, sin phi)``, shape ``phi.shape + (2,)``."""
    phi = np.asarray(phi, dtype=float)
    return np.stack([np.cos(phi), np.sin(phi)], -1)


def second_row_map(Pe) -> np.ndarray:
    """``(J P_e^-1)^T``: the second row of :func:`matrices` is ``m1 @ second_row_map(Pe)``."""
    return (_J @ np.linalg.inv(Pe)).T


def matrices(phi, Pe, row_map=None) -> np.ndarray:
    """A representative ``M`` for each ``phi``: rows ``m1`` and ``J P_e^-1 m1`` (``Z_h`` is the same
    for every ``M`` the eq.-(4) construction gives with that first-row direction). ``row_map``:
    :func:`second_row_map` of ``Pe`` when the caller keeps it (many calls with the same ``Pe``)."""
    m1 = first_row(phi)
    m2 = m1 @ (second_row_map(Pe) if row_map is None else row_map)
    return np.stack([m1, m2], -2)


def phi_of(M) -> float:
    """Direction of the first row of ``M``, in ``[0, pi)``."""
    M = np.asarray(M, dtype=float)
    return float(np.arctan2(M[0, 1], M[0, 0]) % np.pi)


def admissible_arc(Pe) -> tuple[float, float]:
    """Open arc ``(lo, hi)``, ``hi - lo < pi``, of ``phi`` with ``m1^T P_e^-1 m1 > 0``."""
    P = np.linalg.inv(Pe)
    mean, half = (P[0, 0] + P[1, 1]) / 2, (P[0, 0] - P[1, 1]) / 2
    radius = np.hypot(half, P[0, 1])
    psi = 0.5 * np.arctan2(P[0, 1], half)  # direction of the positive eigenvector
    gamma = 0.5 * np.arccos(np.clip(-mean / radius, -1.0, 1.0))
    return float(psi - gamma), float(psi + gamma)


def reachable(phi, Pe, cls: str, bounds: str) -> np.ndarray:
    """Whether a ``B`` of the class reaches the first-row direction ``phi`` (open conditions)."""
    m1 = first_row(phi)
    n = m1 @ np.linalg.inv(Pe).T
    ok = np.sum(m1 * n, -1) > 0
    same_quadrant = (m1[..., 0] * n[..., 0] > 0) & (m1[..., 1] * n[..., 1] > 0)
    if cls == "diagonal":
        return ok & same_quadrant
    if bounds == "signed":
        return ok
    return ok & (same_quadrant | (n[..., 0] * n[..., 1] < 0))


def reachable_arcs(Pe, cls: str, bounds: str) -> list[tuple[float, float]]:
    """The reachable set of ``phi`` as disjoint open arcs inside :func:`admissible_arc`."""
    check_class(cls, bounds)
    lo, hi = admissible_arc(Pe)
    P = np.linalg.inv(Pe)
    # where a component of m1 or of n = P_e^-1 m1 vanishes
    critical = [0.0, np.pi / 2, np.arctan2(P[0, 0], -P[0, 1]), np.arctan2(P[1, 0], -P[1, 1])]
    cuts = sorted({lo + ((c - lo) % np.pi) for c in critical} - {lo})
    edges = [lo] + [c for c in cuts if c < hi] + [hi]
    arcs = []
    for a, b in zip(edges[:-1], edges[1:]):
        if bool(reachable((a + b) / 2, Pe, cls, bounds)):
            if arcs and arcs[-1][1] == a:
                arcs[-1] = (arcs[-1][0], b)
            else:
                arcs.append((a, b))
    return arcs


def check_class(cls: str, bounds: str) -> None:
    """Raise ``ValueError`` for an unknown class or bounds name."""
    if cls not in CLASSES:
        raise ValueError(f"class must be one of {CLASSES}, got {cls!r}")
    if bounds not in BOUNDS:
        raise ValueError(f"bounds must be one of {BOUNDS}, got {bounds!r}")


def _sqrtm_spd(G):
    root = np.sqrt(np.linalg.det(G))
    return (G + root * np.eye(2)) / np.sqrt(np.trace(G) + 2 * root)


def b_from_phi(phi: float, Pe, cls: str, bounds: str, b_max: float) -> np.ndarray:
    """A ``B`` of the class whose eq.-(4) ``M`` has first-row direction ``phi``, scaled to ``max |b_ij| = b_max``.

    Construction (docs/analysis.md): with ``n = P_e^-1 m1`` (``m1 . n > 0``) every ``G`` with
    ``G n = m1`` is ``G(t) = m1 m1^T / (m1 . n) + t (J n)(J n)^T``; diagonal ``B`` uses
    ``G = diag(m11/n1, m12/n2)``; otherwise ``B = G^(1/2)`` (symmetric, hence also in the full class).

    Raises
    ------
    ValueError
        When ``phi`` is not reachable by the class.
    """
    check_class(cls, bounds)
    if not bool(reachable(phi, Pe, cls, bounds)):
        raise ValueError(f"phi = {np.degrees(phi):.6g} deg is not reachable by {cls}/{bounds} B")
    m1 = first_row(phi)
    n = np.linalg.inv(Pe) @ m1
    same_quadrant = m1[0] * n[0] > 0 and m1[1] * n[1] > 0
    if same_quadrant and (cls == "diagonal" or bounds == "nonneg"):
        B = np.diag(np.sqrt([m1[0] / n[0], m1[1] / n[1]]))
    else:
        dot = float(m1 @ n)
        w = _J @ n
        tau = 1.0 / (dot * float(n @ n))
        t = tau
        if bounds == "nonneg":  # make G_12 = m11 m12 / dot - t n1 n2 >= 0 (n1 n2 < 0 here)
            t = max(0.0, -m1[0] * m1[1] / (dot * abs(n[0] * n[1]))) + tau
        B = _sqrtm_spd(np.outer(m1, m1) / dot + t * np.outer(w, w))
    return np.clip(B * (b_max / np.max(np.abs(B))), -b_max, b_max)  # clip: rounding only
