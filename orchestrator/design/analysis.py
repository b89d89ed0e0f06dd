"""``telecosim analyze``: a config's own design, its certificates and its loop's stability."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..analysis.certificate import (CertificateError, NotLinear, certify, sampled_indices,
                                    sampled_indices_lmi, sides)
from ..analysis.cost import cost_from, poles_in_band
from ..analysis.dissipativity import Indices, stability_test
from ..analysis.disturbance import disturbance_peak
from ..analysis.sampled import sampled_loop
from ..analysis.scattering import ScatteringError, scattering_matrix, supply_matrix, transformed_supply
from ..case import load_case
from ..optimization.family import certifying_supply
from ..system import load_system, show_warnings
from .inputs import config_indices, grid_check, prepared_cost
from .records import write_json


@dataclass(frozen=True)
class Analysis:
    """What :func:`analyze` found and wrote.

    Attributes
    ----------
    result : dict
        The record written to ``analysis.json``.
    path : Path
        ``analysis.json``.
    case : Case
        The config's analysis case.
    indices : ConfigIndices
        The IF-OFP indices of both sides.
    scattering : Scattering
        The config's design (``B``, ``theta``, ``M``).
    passive_theta_deg : float or None
        The channel-passive root of eq. (4) for the environment's supply, when the config's
        ``theta`` certifies no member of the family (else None).
    grid_check : GridCheck
    """

    result: dict
    path: Path
    case: object
    indices: object
    scattering: object
    passive_theta_deg: float | None
    grid_check: object


def analyze(config, overrides=(), out=None) -> Analysis:
    """Evaluate the config's own ``B``: IF-OFP indices, ``theta`` (eq. 4), ``M``, ``J``, poles,
    stability, the sampled loop; write ``analysis.json`` and ``analysis_bode.png`` to ``out``
    (default the config's ``[output] dir``).

    Raises
    ------
    ConfigError
        For a config that cannot be analysed (the message names the key and the fix).
    """
    from ..analysis.plot import bode

    system = load_system(config, overrides)
    show_warnings(system.warnings)
    doc = system.doc
    case = load_case(system)
    indices = config_indices(case, doc)
    env_idx, left_idx, lmi = indices.env, indices.left, indices.lmi
    Pe = supply_matrix(env_idx.delta, env_idx.eps)
    try:
        s = scattering_matrix(case.B, Pe, theta=case.theta)
    except ScatteringError as exc:
        raise doc.error(f"{exc}.", "components.scattering_l", "use an invertible, well-conditioned B.") from None
    W = s.W
    eq4 = bool(abs(W[0, 1]) <= 1e-9 * np.max(np.abs(W)) and W[0, 0] > 0 > W[1, 1])
    # a member of the certified family (eq. 4 for P(c), 0 <= c <= delta_e; wave variables: passivity)
    design = (env_idx.delta, env_idx.eps) if eq4 else certifying_supply(s.M, env_idx.delta, env_idx.eps)
    passive = None if design is not None else scattering_matrix(case.B, Pe).theta_deg
    prep = prepared_cost(case, doc)
    J = float(cost_from(s.M, prep))
    poles = poles_in_band(s.M, case.env, case.grid, case.T)
    test = stability_test(Indices(*design) if design else env_idx, left_idx)
    lo, hi = case.grid.band()
    dist = (disturbance_peak(s.M, design, case.env, case.left, case.T1, case.T2, (lo, hi))[0]
            if design else None)
    out_dir = doc.output_dir(out)
    check = grid_check(s.M, case)
    result = {"config": str(config), "delta_e": env_idx.delta, "eps_e": env_idx.eps,
              "delta_e_lmi": lmi.delta, "eps_e_lmi": lmi.eps,
              "delta_l": left_idx.delta, "eps_l": left_idx.eps, "B": s.B.tolist(),
              "P_B": transformed_supply(s.B, Pe).tolist(), "theta_deg": s.theta_deg,
              "theta_source": "config" if case.theta is not None else "eq4", "theta_satisfies_eq4": eq4,
              "certified_supply": list(design) if design else None,
              "M": s.M.tolist(), "W": W.tolist(), "J": J, "T": case.T, "grid": case.grid.to_dict(),
              "poles_in_band": poles, "grid_check": check.to_dict(), "stable": bool(design and test.stable),
              "stability": {"margins": list(test.margins), "verdict": test.verdict if design else "not certified",
                            "test": "eps_l + delta' > 0 and eps' + delta_l > 0 (Section 2.1) with (delta', eps') "
                                    "the certified supply: (delta_e, eps_e) for eq. (4)"},
              "disturbance_peak": dist}
    result["sampled"] = sampled_analysis(system, s.M)
    path = out_dir / "analysis.json"
    write_json(path, result)
    bode(out_dir / "analysis_bode.png", s.M, case.env, case.T, lo, hi, title=f"{Path(config).name}: config B")
    return Analysis(result, path, case, indices, s, passive, check)


def sampled_analysis(system, M) -> dict:
    """The sampled loop's spectral radius (its own stability at the config's delay,
    docs/analysis.md section 7), its IF-OFP indices (unit circle and discrete KYP LMI) and the
    sampled certificate of ``M`` (section 9), or the reasons it has none."""
    try:
        loop = {"spectral_radius": sampled_loop(system).spectral_radius()}
    except NotLinear as exc:
        loop = {"spectral_radius": None, "loop_reason": str(exc)}
    try:
        cut = sides(system)
    except (CertificateError, NotLinear) as exc:
        return {**loop, "reason": str(exc)}
    indices = {}
    for name, side, sign in (("operator", cut.operator, -1.0), ("remote", cut.remote, 1.0)):
        exact = sampled_indices(side, sign)
        entry = {"delta": exact.delta, "eps": exact.eps}
        try:
            lmi = sampled_indices_lmi(side, sign)
            entry.update(delta_lmi=lmi.delta, eps_lmi=lmi.eps)
        except (ValueError, ArithmeticError) as exc:  # a solver failure: the exact value stands
            entry["lmi_error"] = str(exc)
        indices[name] = entry
    return {**loop, "rate": 1.0 / cut.h, "delay_steps": cut.delay_steps, "indices": indices,
            "certificate": certify(M, cut).to_dict(),
            "convention": "operator side: -G_l = the admittance f_m -> xdot_m; remote: G_r = f_e / xdot_s; "
                          "supply u y - delta u^2 - eps y^2"}
