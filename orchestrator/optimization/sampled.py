"""Design under the sampled-data certificate (``telecosim optimize --certify sampled``).

``J`` (eq. 14) and the sampled certificate (:func:`orchestrator.analysis.certificate.certify`)
depend on ``M`` only through the directions of its two rows (a row's scale cancels in ``Z_h`` and
between ``S_l`` and ``S_r``); eq. (4) ties the second to the first (docs/analysis.md, sections 3
and 9). Each design set is therefore a curve (or a surface) of row directions, and its
sampled-certified optimum is the smallest ``J`` on it that the certificate accepts:

* ``diagonal``, ``symmetric``, ``full``: the eq. (4) classes, ``phi`` over the class's reachable arcs;
* ``family``: eq. (4) with ``delta' = c``, ``0 <= c <= delta_e`` (``(c, phi)``);
* ``wave``: standard wave variables, the wave impedance ``b``;
* ``free``: both row directions ``(phi, psi)`` free, the second no longer tied to the first by
  eq. (4): what the sampled certificate adds to the paper's classes (it contains them all).

The search scans the set, orders the scan by ``J``, prefilters with ``|L|`` on a frequency grid (a
necessary condition only: the exact certificate decides every accepted design), takes the first
certified point and refines it towards lower ``J`` (a bisection to the certificate's boundary,
or a bounded 1-D minimum when the scan's best certified point is a local minimum of ``J``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import polar
from scipy.optimize import minimize, minimize_scalar

from ..analysis.certificate import Certificate, Sides, certify
from ..analysis.cost import cost_from
from ..analysis.scattering import rotation, scattering_matrix, supply_matrix
from . import structure
from .family import _arc, family_design, family_matrices

#: Design sets ``--certify sampled`` searches (the classes, the family, wave variables, any ``M``).
SAMPLED_SETS = ("diagonal", "symmetric", "full", "family", "wave", "free")
#: Scan points per arc of ``phi``; per axis of the free ``(phi, psi)`` scan; values of ``c``.
N_SCAN = 400
N_FREE = 80
#: Evaluations of the free design's polish.
N_POLISH = 300
N_C = 11
#: Frequencies of the ``|L|`` prefilter (a necessary condition; never used to accept).
N_PREFILTER = 256
#: The certificate margin a design must have (``(1 - |L|^2) / (1 - cos wh)`` at its tightest).
MARGIN = 0.01
#: Bisection steps towards the certificate's boundary.
N_BISECT = 40


@dataclass(frozen=True)
class SampledOptimum:
    """The sampled-certified optimum of one design set."""

    cls: str
    M: np.ndarray
    B: np.ndarray
    theta: float
    J: float
    certificate: Certificate
    parameters: dict
    evaluations: int

    @property
    def values(self) -> dict:
        """The scattering blocks' parameters that apply it (wave: ``mode = "wave"``, ``b``)."""
        if self.cls == "wave":
            return {"mode": "wave", "b": float(self.parameters["b"])}
        return {"mode": "generalized", "b11": float(self.B[0, 0]), "b12": float(self.B[0, 1]),
                "b21": float(self.B[1, 0]), "b22": float(self.B[1, 1]), "theta": float(self.theta)}

    def to_dict(self) -> dict:
        return {"class": self.cls, "certify": "sampled", "M": self.M.tolist(), "B": self.B.tolist(),
                "theta": float(self.theta), "theta_deg": float(np.degrees(self.theta)), "J": float(self.J),
                "parameters": {k: float(v) for k, v in self.parameters.items()},
                "certificate": self.certificate.to_dict(), "evaluations": int(self.evaluations)}


class NoSampledDesign(ValueError):
    """No member of the design set passes the sampled certificate."""


def _prefilter(Ms: np.ndarray, sides: Sides) -> np.ndarray:
    """``max |L|`` on a frequency grid for a stack of ``M`` (a necessary condition only)."""
    w = np.linspace(0.0, np.pi / sides.h, N_PREFILTER + 2)[1:-1]
    gl = sides.scale * sides.operator.response(w)
    gr = sides.remote.response(w)
    m = Ms[..., None]
    m11, m12, m21, m22 = m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1]
    with np.errstate(all="ignore"):
        L = (m11 * gl + m12) / (m22 + m21 * gl) * (m21 + m22 * gr) / (m11 + m12 * gr)
    peak = np.max(np.abs(L), axis=1)
    return np.where(np.isfinite(peak), peak, np.inf)


def _accepts(cert: Certificate, margin: float) -> bool:
    return cert.certified and cert.margin >= margin


def _walk(Ms: np.ndarray, J: np.ndarray, sides: Sides, margin: float):
    """The scan point of smallest ``J`` that the certificate accepts: ``(index, Certificate,
    evaluations)`` or ``(None, None, evaluations)``."""
    peak = _prefilter(Ms, sides)
    order = [i for i in np.argsort(J) if np.isfinite(J[i]) and peak[i] < 1.0 + 1e-9]
    evaluations = 0
    for i in order:
        cert = certify(Ms[i], sides)
        evaluations += 1
        if _accepts(cert, margin):
            return int(i), cert, evaluations
    return None, None, evaluations


def _refine_1d(make, x_best: float, neighbours, prep, sides: Sides, margin: float) -> tuple:
    """From a certified ``x_best``, towards lower ``J``: bisection to the certificate's boundary
    against an uncertified neighbour of lower ``J``, or the bounded minimum of ``J`` between the
    neighbours when both have higher ``J``. ``make(x)`` gives ``M``; returns ``(x, Certificate, evaluations)``."""
    J = lambda x: float(cost_from(make(x), prep))  # noqa: E731
    best_cert, evaluations = certify(make(x_best), sides), 1
    lower = [x for x in neighbours if x is not None and J(x) < J(x_best)]
    if lower:
        good, bad = x_best, min(lower, key=J)
        for _ in range(N_BISECT):
            mid = 0.5 * (good + bad)
            cert = certify(make(mid), sides)
            evaluations += 1
            if _accepts(cert, margin) and J(mid) <= J(good):
                good, best_cert = mid, cert
            else:
                bad = mid
        return good, best_cert, evaluations
    bounds = [x for x in neighbours if x is not None]
    if len(bounds) == 2:
        res = minimize_scalar(J, bounds=(min(bounds), max(bounds)), method="bounded", options={"xatol": 1e-10})
        cert = certify(make(res.x), sides)
        evaluations += 1 + int(res.nfev)
        if _accepts(cert, margin) and res.fun < J(x_best):
            return float(res.x), cert, evaluations
    return x_best, best_cert, evaluations


def _neighbours(grid: np.ndarray, i: int) -> tuple:
    return (grid[i - 1] if i > 0 else None, grid[i + 1] if i + 1 < len(grid) else None)


def _eq4(cls: str, bounds: str, b_max: float, Pe, prep, sides: Sides, margin: float) -> SampledOptimum:
    arcs = structure.reachable_arcs(Pe, cls, bounds)
    best, evaluations = None, 0
    for lo, hi in arcs:
        t = (1 - np.cos(np.pi * np.linspace(0.0, 1.0, N_SCAN))) / 2
        phi = lo + (hi - lo) * (1e-6 + (1 - 2e-6) * t)
        Ms = structure.matrices(phi, Pe)
        J = cost_from(Ms, prep)
        i, cert, n = _walk(Ms, J, sides, margin)
        evaluations += n
        if i is None:
            continue
        x, cert, n = _refine_1d(lambda p: structure.matrices(np.array(p), Pe), float(phi[i]),
                                _neighbours(phi, i), prep, sides, margin)
        evaluations += n
        Jx = float(cost_from(structure.matrices(np.array(x), Pe), prep))
        if best is None or Jx < best[1]:
            best = (x, Jx, cert)
    if best is None:
        raise NoSampledDesign(f"no {cls}/{bounds} B with eq. (4) passes the sampled certificate")
    s = scattering_matrix(structure.b_from_phi(best[0], Pe, cls, bounds, b_max), Pe)
    return SampledOptimum(cls, s.M, s.B, s.theta, best[1], best[2], {"phi": best[0]}, evaluations)


def _family(bounds: str, b_max: float, Pe, prep, sides: Sides, margin: float) -> SampledOptimum:
    delta, eps = float(-Pe[0, 0]), float(-Pe[1, 1])
    if delta < 0:
        raise NoSampledDesign("the certified family is empty (delta_e < 0)")
    best, evaluations = None, 0
    for c in np.linspace(0.0, delta, N_C):
        lo, hi = _arc(float(c), eps, bounds)
        phi = lo + (hi - lo) * np.linspace(1e-6, 1 - 1e-6, N_SCAN)
        Ms = family_matrices(phi, c, eps)
        J = cost_from(Ms, prep)
        i, cert, n = _walk(Ms, J, sides, margin)
        evaluations += n
        if i is None:
            continue
        x, cert, n = _refine_1d(lambda p, c=c: family_matrices(np.array(p), c, eps), float(phi[i]),
                                _neighbours(phi, i), prep, sides, margin)
        evaluations += n
        Jx = float(cost_from(family_matrices(np.array(x), c, eps), prep))
        if best is None or Jx < best[1]:
            best = (x, float(c), Jx, cert)
    if best is None:
        raise NoSampledDesign("no member of the certified family passes the sampled certificate")
    s = family_design(best[0], best[1], eps, bounds, b_max)
    return SampledOptimum("family", s.M, s.B, s.theta, best[2], best[3], {"phi": best[0], "c": best[1]},
                          evaluations)


def _wave_matrix(log_b) -> np.ndarray:
    b = np.exp(np.asarray(log_b, float))
    B = np.zeros(b.shape + (2, 2))
    B[..., 0, 0], B[..., 1, 1] = np.sqrt(b), 1 / np.sqrt(b)
    return rotation(np.pi / 4) @ B


def _wave(prep, sides: Sides, margin: float) -> SampledOptimum:
    grid = np.linspace(np.log(1e-3), np.log(1e5), N_SCAN)
    Ms = _wave_matrix(grid)
    i, cert, evaluations = _walk(Ms, cost_from(Ms, prep), sides, margin)
    if i is None:
        raise NoSampledDesign("no wave impedance b in [1e-3, 1e5] N s/m passes the sampled certificate")
    x, cert, n = _refine_1d(_wave_matrix, float(grid[i]), _neighbours(grid, i), prep, sides, margin)
    M = _wave_matrix(x)
    b = float(np.exp(x))
    return SampledOptimum("wave", M, np.diag([np.sqrt(b), 1 / np.sqrt(b)]), np.pi / 4,
                          float(cost_from(M, prep)), cert, {"b": b}, evaluations + n)


def _rows(phi, psi) -> np.ndarray:
    phi, psi = np.broadcast_arrays(np.asarray(phi, float), np.asarray(psi, float))
    return np.stack([np.stack([np.cos(phi), np.sin(phi)], -1), np.stack([np.cos(psi), np.sin(psi)], -1)], -2)


def _free(prep, sides: Sides, margin: float) -> SampledOptimum:
    """Both row directions free: a scan of ``(phi, psi)`` walked in ``J`` order, then a
    Nelder-Mead polish of ``J`` among the designs the certificate accepts (``+inf`` elsewhere)."""
    phi = np.linspace(0.0, np.pi, N_FREE, endpoint=False)
    psi = phi + np.pi / (2 * N_FREE)
    P, Q = (x.ravel() for x in np.meshgrid(phi, psi, indexing="ij"))
    Ms = _rows(P, Q)
    with np.errstate(all="ignore"):
        J = np.where(np.abs(np.sin(Q - P)) > 1e-3, cost_from(Ms, prep), np.inf)
    i, cert, evaluations = _walk(Ms, J, sides, margin)
    if i is None:
        raise NoSampledDesign("no scattering matrix passes the sampled certificate")
    evaluations += 1

    def penalised(x):  # J where the certificate accepts with the margin, else +inf
        nonlocal evaluations
        M = _rows(x[0], x[1])
        evaluations += 1
        return float(cost_from(M, prep)) if _accepts(certify(M, sides), margin) else np.inf

    step = np.pi / N_FREE
    res = minimize(penalised, [P[i], Q[i]], method="Nelder-Mead",
                   options={"initial_simplex": [[P[i], Q[i]], [P[i] + step, Q[i]], [P[i], Q[i] + step]],
                            "xatol": 1e-10, "fatol": 1e-9 * float(J[i]), "maxfev": N_POLISH})
    a, b = (float(v) for v in (res.x if np.isfinite(res.fun) and res.fun <= J[i] else (P[i], Q[i])))
    cert = certify(_rows(a, b), sides)
    M = _rows(a, b)
    if np.linalg.det(M) < 0:  # a polar factor in SO(2): flip the second row (same directions)
        M = M * np.array([[1.0], [-1.0]])
    R, B = polar(M, side="right")
    theta = float(np.arctan2(R[0, 1], R[0, 0]))  # R(theta) = [[cos, sin], [-sin, cos]]
    return SampledOptimum("free", M, B, theta, float(cost_from(M, prep)), cert,
                          {"phi": a, "psi": b}, evaluations)


def sampled_optimum(cls: str, sides: Sides, prep, supply, bounds: str = "signed",
                    b_max: float = 100.0, margin: float = MARGIN) -> SampledOptimum:
    """The smallest ``J`` of a design set that the sampled certificate accepts.

    Parameters
    ----------
    cls : str
        One of :data:`SAMPLED_SETS`.
    sides : Sides
        The loop cut at its scattering blocks (:func:`orchestrator.analysis.certificate.sides`).
    prep : orchestrator.analysis.cost.Prepared
        The cost on the grid.
    supply : tuple
        ``(delta_e, eps_e)`` of the environment (eq. 4's ``P_e``).
    bounds, b_max
        Of ``B`` for the eq. (4) classes and the family.
    margin : float
        The smallest certificate margin accepted (:attr:`Certificate.margin`): a design on the
        certificate's boundary is stable but decays arbitrarily slowly.

    Raises
    ------
    NoSampledDesign
        When no member passes.
    """
    Pe = supply_matrix(*supply)
    if cls in ("diagonal", "symmetric", "full"):
        return _eq4(cls, bounds, b_max, Pe, prep, sides, margin)
    if cls == "family":
        return _family(bounds, b_max, Pe, prep, sides, margin)
    if cls == "wave":
        return _wave(prep, sides, margin)
    if cls == "free":
        return _free(prep, sides, margin)
    raise ValueError(f"unknown design set {cls!r} (one of {SAMPLED_SETS})")
