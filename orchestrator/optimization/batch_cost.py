"""``J`` of many scattering matrices at once: the cost kernel of the family search.

:class:`BatchCost` evaluates the cost of eq. (14) (:func:`orchestrator.analysis.cost.cost_from`)
for stacks of ``M`` on prepared data with two BLAS products per block of candidates
(docs/analysis.md, section 8, "The kernel"); :func:`coefficient_rows` gives the two rows of
coefficients a candidate enters it by, so that a search can build them without building ``M``
(:mod:`orchestrator.optimization.family`).
"""

from __future__ import annotations

import math

import numpy as np

from ..analysis.cost import WORKSPACE, Prepared

#: Candidates per block of :class:`BatchCost`: about this many frequency points (the
#: temporaries stay in cache; 32k points per block was 2-3x slower per candidate on the 2-core machine).
BLOCK_POINTS = 16384


class BatchCost:
    """``J`` of stacks of ``M`` on prepared data, two BLAS products per block of candidates.

    With ``a = mu12 mu21``, ``b = mu11 mu22``, ``c = mu11 mu21``, ``d = mu12 mu22`` the factorised
    error of docs/analysis.md section 1 is ``(1 - e) N / D`` with ``N = c + (a + b) Z + d Z^2`` and
    ``D = a e - b + d Q`` (``Q = Z (e - 1)``): the real and imaginary parts of ``N`` and ``D`` are
    products of the coefficient rows ``(c, a + b, d)`` and ``(a, b, d)`` with fixed ``3 x 2N``
    bases, so a block of candidates costs two matrix products, the squares, one division and one
    weighted sum: the arithmetic of :func:`orchestrator.analysis.cost.cost_from` (``|N|^2`` and
    ``|D|^2`` as sums of squares, no cancellation near a pole), re-associated into BLAS calls;
    a two-sided grid symmetric about ``w = 0`` is folded onto ``w >= 0`` (:func:`_folded`). Agrees
    with ``cost_from`` to ~1e-13 relative (summation order), at a quarter to a half of its cost.
    (Expanding ``|N|^2`` and ``|D|^2`` as quadratic forms would save two more passes but loses up
    to 1e-4 relative next to an axis pole: tried and rejected.)
    """

    def __init__(self, prep: Prepared):
        zr, zi, z2r, z2i, er, ei, qr, qi, weight = prep.parts
        folded = _folded(prep)
        if folded is not None:  # a two-sided grid symmetric about 0: |dZ(-jw)| = |dZ(jw)|, fold it
            kept, mirror = folded
            shape = prep.Ze.shape
            w = weight.reshape(shape)
            weight = (w[:, kept] + np.where(mirror == kept, 0.0, w[:, mirror])).ravel()
            zr, zi, z2r, z2i, er, ei, qr, qi = (x.reshape(shape)[:, kept].ravel()
                                                for x in (zr, zi, z2r, z2i, er, ei, qr, qi))
        n = zr.size
        self.BN = np.ascontiguousarray(np.stack([np.concatenate([np.ones(n), np.zeros(n)]),
                                                 np.concatenate([zr, zi]), np.concatenate([z2r, z2i])]))
        self.BD = np.ascontiguousarray(np.stack([np.concatenate([er, ei]),
                                                 np.concatenate([-np.ones(n), np.zeros(n)]),
                                                 np.concatenate([qr, qi])]))
        self.n = n
        self.weight = np.ascontiguousarray(weight)
        self.step = max(1, BLOCK_POINTS // n)

    @staticmethod
    def forms(M):
        """The coefficient rows ``(V, U)`` of a stack of ``M``: ``(c, a + b, d)`` and ``(a, b, d)``."""
        M = np.asarray(M, dtype=float).reshape(-1, 2, 2)
        return coefficient_rows(M[:, 0, 0], M[:, 0, 1], M[:, 1, 0], M[:, 1, 1])

    def of_forms(self, V, U) -> np.ndarray:
        """``J`` from coefficient rows (:meth:`forms`), ``inf`` where it is not finite.

        The block temporaries are :data:`orchestrator.analysis.cost.WORKSPACE`'s (nothing of
        the grid's size is allocated per call)."""
        out = np.empty(len(V))
        n = self.n
        for i in range(0, len(V), self.step):
            rows = len(V[i:i + self.step])
            num = np.matmul(V[i:i + self.step], self.BN, out=WORKSPACE.get("bn", (rows, 2 * n)))
            den = np.matmul(U[i:i + self.step], self.BD, out=WORKSPACE.get("bd", (rows, 2 * n)))
            num *= num
            den *= den
            ratio = np.add(num[:, :n], num[:, n:], out=WORKSPACE.get("bq", (rows, n)))
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                ratio /= np.add(den[:, :n], den[:, n:], out=WORKSPACE.get("bs", (rows, n)))
            out[i:i + self.step] = ratio @ self.weight
        return np.where(np.isfinite(out), out, np.inf)

    def __call__(self, M) -> np.ndarray:
        """``J`` of a stack of ``M`` (shape ``(..., 2, 2)``), shape ``M.shape[:-2]``."""
        M = np.asarray(M, dtype=float)
        return self.of_forms(*self.forms(M)).reshape(M.shape[:-2])

    def one(self, m11: float, m12: float, m21: float, m22: float) -> float:
        """``J`` of one ``M`` given by its entries (scalar arithmetic for the coefficients)."""
        a, b, c, d = m12 * m21, m11 * m22, m11 * m21, m12 * m22
        n = self.n
        num = np.matmul(np.array([c, a + b, d]), self.BN, out=WORKSPACE.get("bn", (2 * n,)))
        den = np.matmul(np.array([a, b, d]), self.BD, out=WORKSPACE.get("bd", (2 * n,)))
        num *= num
        den *= den
        ratio = np.add(num[:n], num[n:], out=WORKSPACE.get("bq", (n,)))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            ratio /= np.add(den[:n], den[n:], out=WORKSPACE.get("bs", (n,)))
            J = float(ratio @ self.weight)
        return J if math.isfinite(J) else math.inf


def _folded(prep: Prepared):
    """``(kept, mirror)`` column indices when the grid is two-sided and symmetric about ``w = 0``
    (the paper's ``int_{-w0}^{w0}``): every ``w > 0`` (and ``w = 0``) is kept and its mirror's
    weight added; the integrand is even in ``w`` (``Z(-jw) = conj Z(jw)`` for real coefficients),
    so ``J`` is unchanged up to rounding and costs half. None otherwise."""
    w = np.asarray(prep.s).imag
    weights = prep.weights
    scale = float(np.max(np.abs(w))) if w.size else 0.0
    if w.size < 2 or not np.allclose(w[::-1], -w, rtol=0.0, atol=1e-12 * scale) \
            or not np.allclose(weights[::-1], weights, rtol=1e-12, atol=0.0):
        return None
    kept = np.nonzero(w >= 0)[0]
    return kept, (w.size - 1 - kept)


def coefficient_rows(m11, m12, m21, m22):
    """The coefficient rows ``(V, U)``, ``(c, a + b, d)`` and ``(a, b, d)``, of the entries of a
    stack of ``M`` (flat arrays; :class:`BatchCost`)."""
    a, b, c, d = m12 * m21, m11 * m22, m11 * m21, m12 * m22
    V, U = np.empty((a.size, 3)), np.empty((a.size, 3))
    V[:, 0], V[:, 1], V[:, 2] = c, a + b, d
    U[:, 0], U[:, 1], U[:, 2] = a, b, d
    return V, U
