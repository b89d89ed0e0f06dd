"""The eye's double circuit (eq. 13, read as an impedance) fitted to an FRF (the paper's Section 6).

:func:`double_circuit` is the impedance of the six parameters :data:`PARAMETERS` (the eye's:
:data:`EYE`), :func:`circuit_polynomials` its rational form and :func:`circuit_from_polynomials`
the map back; :func:`fit_equation_error` fits the six parameters by linear least squares on
``N(jw) - Z D(jw) = 0`` (:func:`fit_polynomials`), :func:`fit_double_circuit` by a nonlinear
fit from several seeded starts, and :func:`rendering_error` compares them with reference values
(Table 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

#: Parameter names of the double circuit, in the paper's order (Section 6.1).
PARAMETERS = ("m", "k", "d", "M", "K", "D")

#: The eye's parameters (Section 6.1, from [16]), SI units: kg, N/m, N s/m.
EYE = {"m": 0.278e-3, "k": 1312.0, "d": 0.483, "M": 8.2e-3, "K": 951.0, "D": 3.03}

#: Half-width (decades) of the box around the guess that holds the nonlinear fit's parameters.
_BOUND_DECADES = 6.0


# ---------------------------------------------------------------------------- double circuit

def double_circuit(params: dict, s) -> np.ndarray:
    """``Z(s) = m s + [1/(M s + D + K/s) + 1/(d + k/s)]^-1`` (eq. 13 read as an impedance).

    Parameters
    ----------
    params : dict
        ``m, k, d, M, K, D`` (kg, N/m, N s/m, kg, N/m, N s/m).
    s : array_like of complex
        Laplace variable, ``j w`` on the imaginary axis.
    """
    s = np.asarray(s, dtype=complex)
    p = params
    return p["m"] * s + 1.0 / (1.0 / (p["M"] * s + p["D"] + p["K"] / s) + 1.0 / (p["d"] + p["k"] / s))


def circuit_polynomials(params: dict):
    """``Z = N(s) / D(s)`` of :func:`double_circuit`, the denominator monic.

    ``N = m s^4 + b3 s^3 + b2 s^2 + b1 s + b0``, ``D = s^3 + a2 s^2 + a1 s`` with
    ``a2 = (D + d)/M``, ``a1 = (K + k)/M``, ``b3 = m a2 + d``, ``b2 = m a1 + k + D d/M``,
    ``b1 = (D k + K d)/M``, ``b0 = K k/M``.

    Returns
    -------
    num, den : ndarray
        Coefficients, highest power first (``den = [1, a2, a1, 0]``).
    """
    m, k, d, M, K, D = (params[name] for name in PARAMETERS)
    a2, a1 = (D + d) / M, (K + k) / M
    num = [m, m * a2 + d, m * a1 + k + D * d / M, (D * k + K * d) / M, K * k / M]
    return np.array(num), np.array([1.0, a2, a1, 0.0])


def circuit_from_polynomials(num, den) -> dict:
    """Map the polynomial coefficients of :func:`circuit_polynomials` back to ``m, k, d, M, K, D``.

    With ``den`` scaled monic (``[1, a2, a1, 0]``) and ``num = [b4, b3, b2, b1, b0]``:
    ``m = b4``, ``d = b3 - m a2``, ``c0 = b2 - m a1 - d a2`` (``= k - d^2/M``), and ``mu = 1/M``
    is a root of ``2 d^3 mu^2 - d (d a2 - 2 c0) mu - (d a1 + c0 a2 - b1) = 0``; then
    ``k = c0 + d^2 mu``, ``D = M a2 - d``, ``K = M a1 - k``. Of the two roots the one whose
    parameters best satisfy the seventh equation ``b0 = K k / M`` is taken (the other is
    ``mu = (D d + d^2 - 2 M k) / (2 M d^2)``). Derivation and sympy check: docs/reproduction.md
    and tests/test_identify.py.

    Parameters
    ----------
    num : array_like
        ``[b4, b3, b2, b1, b0]`` (any common scale with ``den``).
    den : array_like
        ``[a3, a2, a1, a0]`` with ``a3 != 0``; ``a0`` should be 0 (the circuit has no
        constant term in ``D``) and is ignored.

    Returns
    -------
    dict
        ``m, k, d, M, K, D``; not checked for sign.

    Raises
    ------
    ValueError
        When no real positive ``1/M`` exists or ``d = 0``: the coefficients are not those of a
        double circuit.
    """
    num = np.asarray(num, dtype=float)
    den = np.asarray(den, dtype=float)
    b4, b3, b2, b1, b0 = num / den[0]
    a2, a1 = den[1] / den[0], den[2] / den[0]
    m = b4
    d = b3 - m * a2
    c0 = b2 - m * a1 - d * a2
    if d == 0:
        raise ValueError("d = b3 - m a2 = 0: the coefficients are not those of a double circuit")
    roots = np.roots([2 * d**3, -d * (d * a2 - 2 * c0), -(d * a1 + c0 * a2 - b1)])
    candidates = []
    for mu in roots[(np.abs(roots.imag) <= 1e-9 * np.abs(roots)) & (roots.real > 0)].real:
        M = 1.0 / mu
        k = c0 + d * d * mu
        K = M * a1 - k
        params = {"m": m, "k": k, "d": d, "M": M, "K": K, "D": M * a2 - d}
        candidates.append((abs(b0 - K * k * mu) / max(abs(b0), 1e-300), params))
    if not candidates:
        raise ValueError(f"no real positive 1/M solves the map (roots {roots}): the coefficients "
                         f"are not those of a double circuit")
    return min(candidates, key=lambda item: item[0])[1]


def fit_polynomials(w, Z):
    """Equation-error ("polynomial regression") fit of ``Z = N(s)/D(s)``, the circuit's structure.

    Linear least squares (Levy's method) on ``N(jw) - Z D(jw) = 0`` with ``N`` of degree 4 and
    ``D = s^3 + a2 s^2 + a1 s`` (monic, no constant term): seven unknowns, real and imaginary
    parts stacked, in the scaled variable ``s / w_max`` for conditioning. The equation error is
    the output error ``Z_fit - Z`` weighted by ``|D(jw)|`` (which grows like ``w^3``); exact
    for data of the structure.

    Parameters
    ----------
    w : array_like
        Frequencies (rad/s), at least 4 distinct (7 real unknowns).
    Z : array_like of complex
        Impedance at ``w``.

    Returns
    -------
    num, den : ndarray
        ``[b4, b3, b2, b1, b0]`` and ``[1, a2, a1, 0]``.
    """
    w = np.asarray(w, dtype=float)
    Z = np.asarray(Z, dtype=complex)
    if w.size < 4 or w.shape != Z.shape:
        raise ValueError(f"need at least 4 frequencies (7 real unknowns) and Z of the same shape; got "
                         f"{w.size} frequencies, Z of shape {Z.shape}")
    scale = np.max(np.abs(w))
    s = 1j * w / scale
    columns = [s**4, s**3, s**2, s, np.ones_like(s), -Z * s**2, -Z * s]
    A = np.column_stack(columns)
    theta, *_ = np.linalg.lstsq(np.vstack([A.real, A.imag]),
                                np.concatenate([(Z * s**3).real, (Z * s**3).imag]), rcond=None)
    # Z = scale^3 sum beta_j (s/scale)^j ... / (s^3 + alpha2 scale s^2 + alpha1 scale^2 s)
    num = theta[:5] * scale ** (3 - np.arange(4, -1, -1))
    den = np.array([1.0, theta[5] * scale, theta[6] * scale**2, 0.0])
    return num, den


def fit_equation_error(w, Z) -> dict:
    """``m, k, d, M, K, D`` by :func:`fit_polynomials`, mapped by :func:`circuit_from_polynomials`."""
    return circuit_from_polynomials(*fit_polynomials(w, Z))


@dataclass(frozen=True)
class DoubleCircuitFit:
    """Result of :func:`fit_double_circuit`.

    Attributes
    ----------
    params : dict
        Best parameters ``m, k, d, M, K, D``.
    residual : float
        Relative RMS error ``sqrt(mean |Z_fit/Z - 1|^2)`` of the best fit.
    n_best : int
        Number of starts that reached the best cost (within 1e-6 relative or 1e-20 absolute).
    spread : dict
        Per parameter, ``(max - min) / best`` over those starts.
    at_bound : list of str
        Parameters of the best fit at the edge of the box (6 decades from the guess, within
        0.01 decade): the data prefer a degenerate circuit (a branch shorted or open); those
        values are the box's, not identified.
    starts : list of dict
        Every start's fitted parameters, in order (start 0 is the guess).
    costs : ndarray
        Every start's final cost ``0.5 sum |Z_fit/Z - 1|^2``.
    """

    params: dict
    residual: float
    n_best: int
    spread: dict
    at_bound: list
    starts: list
    costs: np.ndarray


def _relative_residual(theta, s, Z):
    """Stacked real/imaginary ``Z_model / Z - 1`` and its Jacobian in log-parameters."""
    m, k, d, M, K, D = np.exp(theta)
    A = M * s + D + K / s
    C = d + k / s
    Y = 1.0 / A + 1.0 / C
    r = (m * s + 1.0 / Y) / Z - 1.0
    gA, gC = 1.0 / (Y * A) ** 2, 1.0 / (Y * C) ** 2   # dZ/dA, dZ/dC
    dZ = np.column_stack([m * s, k * gC / s, d * gC, M * gA * s, K * gA / s, D * gA])  # p dZ/dp
    J = dZ / Z[:, None]
    return np.concatenate([r.real, r.imag]), np.vstack([J.real, J.imag])


def fit_double_circuit(w, Z, guess: dict | None = None, n_starts: int = 8, seed: int = 0,
                       decades: float = 1.0) -> DoubleCircuitFit:
    """The six double-circuit parameters by a nonlinear least-squares fit to an FRF.

    Minimises ``sum |Z_model(jw)/Z(jw) - 1|^2`` (relative complex error: every line counts by
    its relative, not absolute, misfit) over the log-parameters (positive by construction,
    scale-free), held within 6 decades of the guess by ``ln p = ln p_guess + L tanh(u)``, with
    ``scipy.optimize.least_squares`` over ``u`` (Levenberg-Marquardt, analytic Jacobian). The
    box keeps a fit that drifts towards a degenerate circuit (a branch shorted or open: some
    parameters towards 0 or infinity, e.g. ``M -> 0`` with ``K -> inf``) finite, and
    ``at_bound`` names what reached its edge. Start 0 is ``guess``; starts ``1..n_starts-1``
    multiply each of its parameters by ``10^u``, ``u`` uniform in ``[-decades, decades]`` from
    ``numpy.random.default_rng(seed)`` (deterministic). The best start is reported, and the
    spread of the starts that reached it; the others end in local minima, mostly such
    degenerate circuits (the eye's FRF on the 29 lines 0.5..20 Hz: 2 to 5 of 8 starts).

    Parameters
    ----------
    w : array_like
        Frequencies (rad/s), at least 3 (6 real unknowns).
    Z : array_like of complex
        Impedance at ``w`` (nonzero).
    guess : dict, optional
        Centre of the starts (``m, k, d, M, K, D``, all > 0). Default: the equation-error
        estimate :func:`fit_equation_error`; pass one (e.g. :data:`EYE`) when that does not
        give six positive parameters.
    n_starts : int
        Number of starts, >= 1.
    seed : int
        Seed of the random starts.
    decades : float
        Half-width of the starts' box, in decades.

    Returns
    -------
    DoubleCircuitFit
    """
    w = np.asarray(w, dtype=float)
    Z = np.asarray(Z, dtype=complex)
    if w.size < 3 or w.shape != Z.shape or not np.all(np.isfinite(Z)) or np.any(Z == 0):
        raise ValueError(f"need at least 3 frequencies (6 real unknowns) and finite nonzero Z of the "
                         f"same shape; got {w.size} frequencies, Z of shape {Z.shape}")
    if n_starts < 1:
        raise ValueError(f"n_starts = {n_starts} must be >= 1")
    if guess is None:
        guess = fit_equation_error(w, Z)
    if not all(guess.get(name, 0) > 0 for name in PARAMETERS):
        raise ValueError(f"the guess {guess} does not hold six positive parameters {PARAMETERS}: "
                         f"pass guess= (e.g. orchestrator.identify.EYE)")
    centre = np.log([guess[name] for name in PARAMETERS])
    width = _BOUND_DECADES * np.log(10.0)
    rng = np.random.default_rng(seed)
    offsets = rng.uniform(-decades, decades, size=(n_starts - 1, len(PARAMETERS))) * np.log(10.0)
    s = 1j * w

    def residual(u):
        r, J = _relative_residual(centre + width * np.tanh(u), s, Z)
        return r, J * (width / np.cosh(u) ** 2)

    starts, costs, edges = [], [], []
    for offset in np.vstack([np.zeros(len(PARAMETERS)), offsets]):
        with np.errstate(all="ignore"):  # near the box's edge tanh saturates, cosh overflows
            result = least_squares(lambda u: residual(u)[0], np.arctanh(offset / width),
                                   jac=lambda u: residual(u)[1], method="lm",
                                   xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=1000)
        starts.append(dict(zip(PARAMETERS, np.exp(centre + width * np.tanh(result.x)).tolist())))
        costs.append(result.cost)
        edges.append([n for n, u in zip(PARAMETERS, result.x) if abs(np.tanh(u)) > 1 - 0.01 / _BOUND_DECADES])
    costs = np.array(costs)
    best = int(np.argmin(costs))
    at_best = [p for p, c in zip(starts, costs) if c - costs[best] <= 1e-6 * costs[best] + 1e-20]
    spread = {name: (max(p[name] for p in at_best) - min(p[name] for p in at_best)) / starts[best][name]
              for name in PARAMETERS}
    rms = math.sqrt(2.0 * costs[best] / w.size)
    return DoubleCircuitFit(starts[best], rms, len(at_best), spread, edges[best], starts, costs)


# ---------------------------------------------------------------------------- Table 3

def rendering_error(identified: dict, reference: dict = EYE) -> dict:
    """Per parameter, ``100 |identified - reference| / reference`` (%), as in Table 3.

    Parameters
    ----------
    identified : dict
        Identified values (any subset of the reference's keys, SI units).
    reference : dict
        Reference values, nonzero (default :data:`EYE`).

    Returns
    -------
    dict
        Error in % per key of ``identified``; not truncated (Table 3 truncates to whole
        percent, docs/reproduction.md erratum 9).
    """
    return {name: 100.0 * abs(value - reference[name]) / abs(reference[name])
            for name, value in identified.items()}
