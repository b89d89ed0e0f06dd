"""What the comparison measures of one design in one loop, each from the part of the package that
owns it.

- **Frequency domain** (:func:`frequency`), from the continuous model of what the hand feels
  (:meth:`orchestrator.experiment.designs.Applied.displayed`: eq. 7, ``Z_e e^{-sT}`` for direct
  force reflection, which is eq. 7 with ``M = I``): the cost ``J`` on the loop's ``[grid]``
  (eq. 14, over the environment family), the static stiffness felt ``K_h(0)``
  (:func:`orchestrator.analysis.impedance.static_stiffness`) and the first peak of ``|Z_h|``
  (:func:`first_peak`, nominal environment) between the grid's low end and the step's Nyquist
  frequency ``pi / h``.
- **Any constant delay** (:func:`certificate`): the supply the design satisfies eq. (4) for
  (:func:`orchestrator.optimization.family.certifying_supply`) and the test of Section 2.1 with it.
- **Disturbance rejection** (:func:`disturbance`): the peak of ``|f_m / d|`` (eqs. 9-12 as
  corrected, docs/analysis.md section 5) over the grid's band, ``M`` normalised for that supply.
- **The sampled loop** (:func:`stability`, :func:`delay_sweep`): the spectral radius at the
  loop's step and delays, with a long run where it is near 1, above 1 or not linear
  (:func:`orchestrator.experiment.stability.assess`); the spectral radius over the sweep of
  one-way delays, with its rounding bound where it is within 1e-6 of 1.
- **The passivity observer** (:func:`channel_energy`): ``E:channel`` of a co-simulation of the
  loop's own ``[simulation]``, at the constant delay and with the channel's jitter, one run per
  seed (:func:`over_seeds`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize_scalar

from ..analysis.cost import Grid, cost_from, poles_in_band
from ..analysis.dissipativity import Indices, stability_test
from ..analysis.disturbance import disturbance_peak
from ..analysis.impedance import static_stiffness
from ..analysis.sampled import NotLinear, sampled_loop
from ..optimization.family import certifying_supply
from ..simulation import simulate
from ..system import load_system
from ..experiment.stability import assess

#: Log-spaced points of the first-peak scan, and the relative residual of the characteristic
#: function below which a refined peak is a pole on the imaginary axis (its refined value is
#: rounding-limited, ~3e-9 for the eq. (4) designs on a spring-damper).
PEAK_SCAN, POLE_TOL = 20000, 1e-6
#: A spectral radius within this of 1 is compared with its rounding error bound.
NEAR_ONE = 1e-6
#: ``E:channel`` below ``-ENERGY_TOL max(1, max |E|)`` counts as negative (as ``channel_passive``).
ENERGY_TOL = 1e-9


def peak_band(loop) -> tuple:
    """Where the first peak is looked for: from the low end of ``[grid]``'s band up to the
    Nyquist frequency ``pi / h`` of the loop's step (what its sampled implementation can render)."""
    return loop.case.grid.band()[0], math.pi / loop.h


def _loop_matrix(applied) -> np.ndarray:
    """``M`` of the design, ``I`` for direct force reflection (eq. 7 with ``M = I`` is
    ``Z_e e^{-sT}``: velocity forward, force back)."""
    return np.eye(2) if applied.M is None else applied.M


def first_peak(impedance, lo: float, hi: float, n: int = PEAK_SCAN):
    """The first local maximum of ``|Z(jw)|`` on ``[lo, hi]`` (rad/s), or None.

    ``impedance`` is a callable of ``s``. A scan of ``n`` log-spaced points finds the first interior
    local maximum; bounded Brent on ``log |Z|`` refines it within its two neighbours (to 1e-12
    relative). Returns ``(w, |Z|, bracket)``.
    """
    w = np.logspace(np.log10(lo), np.log10(hi), int(n))
    magnitude = np.abs(impedance(1j * w))
    found = np.flatnonzero((magnitude[1:-1] > magnitude[:-2]) & (magnitude[1:-1] >= magnitude[2:]))
    if not len(found):
        return None
    i = int(found[0]) + 1
    res = minimize_scalar(lambda x: -math.log(abs(complex(impedance(np.array([1j * x]))[0]))),
                          bounds=(w[i - 1], w[i + 1]), method="bounded", options={"xatol": 1e-12 * w[i]})
    peak = float(res.x) if -res.fun >= math.log(magnitude[i]) else float(w[i])
    value = float(abs(complex(impedance(np.array([1j * peak]))[0])))
    return peak, value, (float(w[i - 1]), float(w[i + 1]))


def frequency(applied, loop, band) -> dict:
    """``J``, ``K_h(0)`` and the first peak of ``|Z_h|`` of a design (module docstring).

    ``band``: ``(lo, hi)`` of the peak search. ``J`` of direct force reflection is eq. (7)'s with
    ``M = I`` on the same prepared grid.
    """
    case = loop.case
    env = case.env.nominal()
    M = _loop_matrix(applied)
    J = applied.J if applied.J is not None else float(cost_from(M, loop.prepared))

    def Zh(s):
        return applied.displayed(env.response(s)[0], s, case.T)

    peak = first_peak(Zh, *band)
    out = {"J": float(J), "static_stiffness": static_stiffness(Zh), "peak": None}
    if peak is not None:
        w, value, bracket = peak
        poles = poles_in_band(M, env, Grid("log", *bracket, 2), case.T, n_scan=64, tol=POLE_TOL)
        out["peak"] = {"w": w, "value": value, "pole": bool(poles), "at": poles[0] if poles else None}
    return out


def environment_reference(loop, band) -> dict:
    """What the designs are compared with: the environment's ``K_e(0)``, the first peak of
    ``|Z_e|``, its IF-OFP indices and its description."""
    env = loop.case.env.nominal()

    def Ze(s):
        return env.response(s)[0]

    peak = first_peak(Ze, *band)
    delta, eps = -float(loop.supply[0, 0]), -float(loop.supply[1, 1])
    params = ", ".join(f"{k} = {v:g}" for k, v in env.params.items())
    family = loop.case.env
    return {"environment": f"{env.fmu} ({params})", "family": (
                {"parameter": family.family, "values": list(family.values)} if family.family else None),
            "delta_e": delta, "eps_e": eps, "static_stiffness": static_stiffness(Ze),
            "peak": {"w": peak[0], "value": peak[1]} if peak else None,
            "T1": loop.case.T1, "T2": loop.case.T2, "h": loop.h, "grid": loop.case.grid.to_dict(),
            "peak_band": list(band), "teleoperator": env.teleoperator}


def certificate(applied, loop, left: Indices) -> dict | None:
    """The IF-OFP certificate for any constant delay, or None: the supply ``(delta', eps')`` the
    design satisfies eq. (4) for (its channel then displays ``P_t = P(delta', eps')`` for every
    constant delay, eq. 6) and the test of Section 2.1 with it (margins, verdict)."""
    if applied.M is None:
        return None
    delta, eps = -float(loop.supply[0, 0]), -float(loop.supply[1, 1])
    supply = certifying_supply(applied.M, delta, eps)
    if supply is None:
        return None
    test = stability_test(Indices(*supply), left)
    return {"supply": list(supply), "margins": list(test.margins), "verdict": test.verdict}


def disturbance(applied, loop, supply, band, w0: float = 1e-3) -> dict | None:
    """The peak of ``|f_m / d|`` over ``band`` (every environment member), ``M`` normalised for
    the design's certified ``supply``; None without one (direct force reflection: no wave
    supply to measure ``d`` in).

    With a spring in ``Z_e`` the peak is at the band's low edge: ``|f_m / d| ~ A / w`` as
    ``w -> 0`` (``d`` on the forward wave is a velocity command at the teleoperator, which the
    spring integrates into a growing force). Then ``low_frequency`` is ``A = lim w |f_m / d|``
    (``w |f_m/d|`` is even in ``w``: Richardson extrapolation on ``w0`` and ``w0 / 2``).
    """
    if applied.M is None or supply is None:
        return None
    case = loop.case

    def peak(band_, n=None):
        args = (applied.M, supply, case.env, case.left, case.T1, case.T2, band_)
        return disturbance_peak(*args) if n is None else disturbance_peak(*args, n=n)

    value, w = peak(band)
    out = {"peak": value, "w": w, "low_frequency": None}
    if w == band[0]:
        g1, g2 = (x * peak((x, x), 1)[0] for x in (w0, w0 / 2))
        out["low_frequency"] = (4.0 * g2 - g1) / 3.0
    return out


def stability(doc, settings: dict, engine: str):
    """The design's loop at its own step and delays: the sampled loop's spectral radius, a long
    run where it is near 1 or above, or where the loop is not linear
    (:class:`orchestrator.experiment.stability.Stability`); ``doc`` is validated once."""
    system = load_system(doc)
    try:
        loop, why = sampled_loop(system), None
    except NotLinear as exc:
        loop, why = None, str(exc)
    return assess(system, loop, why, {"warmup": 0.0, "long_run": settings["long_run"],
                                   "near": settings["near"]}, engine)


def delay_sweep(doc, delays) -> list:
    """The sampled loop's spectral radius at each one-way delay ``T1 = T2`` of ``delays``: one
    dict per delay, ``T1``, ``rho``, ``error`` (its rounding bound, 0 unless within
    :data:`NEAR_ONE` of 1) and ``stable`` (None: undecided by rounding, or not linear)."""
    out = []
    for T in delays:
        point = [f"components.channel.T1={T!r}", f"components.channel.T2={T!r}"]
        try:
            rho, error = sampled_loop(load_system(doc, point)).spectral_radius_near(1.0, NEAR_ONE)
        except NotLinear as exc:
            out.append({"T1": T, "rho": None, "error": None, "stable": None, "not_linear": str(exc)})
            continue
        stable = True if rho < 1.0 - error else False if rho > 1.0 + error else None
        out.append({"T1": T, "rho": rho, "error": error, "stable": stable})
    return out


def channel_energy(doc, overrides, engine: str) -> dict:
    """``E:channel`` of a co-simulation of the design's loop with ``overrides`` (nothing but the
    energies recorded): its minimum, final value, the points where it is negative, and the
    run's error if it failed (the energy up to there)."""
    result = simulate(doc, [*overrides, "record.signals=[]"], engine=engine, build=False,
                      raise_errors=False, progress=False, warn=False)
    energy = np.asarray(result["E:channel"], dtype=float)
    finite = energy[np.isfinite(energy)]
    tol = ENERGY_TOL * max(1.0, float(np.max(np.abs(finite)))) if len(finite) else 0.0
    return {"min": float(finite.min()) if len(finite) else None,
            "final": float(finite[-1]) if len(finite) else None,
            "negative_points": int(np.sum(finite < -tol)), "points": int(len(energy)),
            "passive": result.summary["channel_passive"], "error": result.summary["error"],
            "removed": float(result["E:pc"][-1]) if "E:pc" in result.energy and len(result.times) else None}


def over_seeds(runs: list, seeds) -> dict:
    """The jittered runs of one design together: the smallest ``E:channel`` over the seeds, how
    many seeds went negative, the most negative points of one run, and every run by its seed."""
    mins = [r["min"] for r in runs if r["min"] is not None]
    return {"min": min(mins) if mins else None,
            "seeds_negative": sum(1 for r in runs if r["negative_points"]), "seeds": len(runs),
            "negative_points": max(r["negative_points"] for r in runs),
            "points": max(r["points"] for r in runs),
            "error": next((r["error"] for r in runs if r["error"]), None),
            "removed": max((r["removed"] for r in runs if r["removed"] is not None), default=None),
            "runs": [{"seed": s, **r} for s, r in zip(seeds, runs)]}
