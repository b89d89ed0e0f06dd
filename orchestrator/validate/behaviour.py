"""Behaviour checks of each component FMU against the references of
:mod:`orchestrator.validate.references`: impedances and their discretisation, discrete
passivity, the scattering algebra, the linear blocks, the Human's profiles, the delays.

:func:`behaviour_checks` lists the checks of one component for the runner.
"""

from __future__ import annotations

import math

import numpy as np

from ..fmu import Fmu, slopes
from .fmi import H, Outcome
from .references import (ENVIRONMENTS, analytic_impedance, constant_delay, continuous_delta,
                         discrete_min_real, hsi_reference, physical_slave_reference,
                         sampled_device_reference, tdpa_reference, teleoperator_reference,
                         tustin_reference, wave_variables)

FREQUENCIES = (0.1, 1.0, 10.0, 50.0, 100.0, 200.0)
"""Test frequencies (rad/s) of the impedance checks, spanning the acceptance band 0.1-200 rad/s."""


def impedance_response(path, w: float, h: float = H, derivatives: bool = True,
                       amplitude: float = 0.01, parameters: dict | None = None,
                       settle: float = 0.3) -> complex:
    """Drive an environment FMU with ``v = amplitude sin(w t)`` and fit its force.

    The force samples f_k, read at the same instants t_k as the velocity is set, are fitted by
    least squares to ``a sin(w t_k) + b cos(w t_k) + c`` over at least one period (and 1000
    samples) after ``settle`` seconds; the constant absorbs the integrators' offset. Returns
    ``Z = (a + j b) / amplitude``. With ``derivatives`` the exact ``dv/dt`` is given to the FMU
    (fmi2SetRealInputDerivatives) before each output read.
    """
    n_settle = int(math.ceil(settle / h))
    n_fit = max(int(math.ceil(2 * math.pi / w / h)), 1000)
    t = np.arange(n_settle + n_fit) * h
    v = amplitude * np.sin(w * t)
    dv = amplitude * w * np.cos(w * t)
    f = fmu_force(path, v, h, dv if derivatives else None, parameters)
    tf = t[n_settle:]
    basis = np.column_stack([np.sin(w * tf), np.cos(w * tf), np.ones_like(tf)])
    (a, b, _), *_ = np.linalg.lstsq(basis, f[n_settle:], rcond=None)
    return complex(a, b) / amplitude


def impedance_error(measured: complex, expected: complex) -> tuple[float, float]:
    """(relative magnitude error, phase error in degrees) of ``measured`` against ``expected``."""
    mag = abs(abs(measured) / abs(expected) - 1.0)
    phase = abs(math.degrees(np.angle(measured / expected)))
    return mag, phase


MAG_TOL, PHASE_TOL = 0.01, 1.0
"""The acceptance bound: within 1 % in magnitude and 1 degree in phase."""


def check_impedance(path, name: str, derivatives: bool = True, h: float = H,
                    frequencies=FREQUENCIES) -> Outcome:
    """Fitted steady-state force against the analytic Z_e(jw) at each frequency (1 %, 1 deg)."""
    rows, misses = [], []
    for w in frequencies:
        z = impedance_response(path, w, h, derivatives)
        mag, phase = impedance_error(z, complex(analytic_impedance(name, w)))
        rows.append((w, z, mag, phase))
        if mag > MAG_TOL or phase > PHASE_TOL:
            misses.append(w)
    worst_mag = max(r[2] for r in rows)
    worst_phase = max(r[3] for r in rows)
    detail = (f"h = {h:g} s, {'with' if derivatives else 'without'} input derivatives: worst "
              f"{100 * worst_mag:.3f} % / {worst_phase:.3f} deg"
              + (f"; misses at w = {misses} rad/s" if misses else ""))
    return Outcome(not misses, detail, {"rows": rows, "misses": misses})


def mass_convergence(path, name: str, w: float, h: float = H, levels: int = 3) -> Outcome:
    """Without input derivatives, the impedance error at ``w`` for h, h/2, h/4...: its order.

    The backward-difference mass term errs by O(h) (``m (1 - e^{-jwh})/h = jwm + w^2 h m/2 + ...``),
    so the observed order log2(e(h)/e(h/2)) must be close to 1.
    """
    expected = complex(analytic_impedance(name, w))
    errors = [abs(impedance_response(path, w, h / 2 ** i, False) - expected) / abs(expected)
              for i in range(levels)]
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(levels - 1)]
    ok = all(0.9 <= q <= 1.1 for q in orders)
    return Outcome(ok, f"w = {w:g} rad/s: |Z - Z_e|/|Z_e| = "
                   + ", ".join(f"{e:.3g}" for e in errors) + " at h/2^i; orders "
                   + ", ".join(f"{q:.3f}" for q in orders), {"errors": errors, "orders": orders})


def check_no_derivatives(path, name: str, h: float = H) -> Outcome:
    """Without input derivatives: the 1 % / 1 deg acceptance, and at every frequency that
    misses it (the backward-difference mass term) a first-order convergence in h."""
    outcome = check_impedance(path, name, False, h)
    convergence = [mass_convergence(path, name, w, h) for w in outcome.data["misses"]]
    ok = all(c.passed for c in convergence)
    detail = outcome.detail + "".join(f"; {c.detail}" for c in convergence)
    return Outcome(ok, detail, {**outcome.data, "convergence": convergence})


def fmu_force(path, v: np.ndarray, h: float, dv: np.ndarray | None = None,
              parameters: dict | None = None) -> np.ndarray:
    """The FMU's force samples for the velocity samples ``v`` (and derivatives ``dv``)."""
    with Fmu(path) as fmu:
        inst = fmu.instance(parameters=parameters)
        f = inst.run(h, ["f_e"], {"xdot_s": v}, None if dv is None else {"xdot_s": dv})[:, 0]
        inst.close()
    return f


def reference_velocity(n: int, h: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A velocity starting at rest (multisine) and its exact derivative."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * h
    w = rng.uniform(1.0, 300.0, 4)
    a = rng.uniform(0.002, 0.01, 4)
    return (np.sum(a[:, None] * np.sin(w[:, None] * t), axis=0),
            np.sum((a * w)[:, None] * np.cos(w[:, None] * t), axis=0))


def check_tustin_reference(path, name: str, h: float = H, n: int = 2000) -> Outcome:
    """FMU samples equal the independently computed scheme (both mass variants) to 1e-10."""
    v, dv = reference_velocity(n, h)
    worst = 0.0
    for derivative in (dv, None):
        f = fmu_force(path, v, h, derivative)
        ref = tustin_reference(name, v, h, derivative)
        worst = max(worst, float(np.max(np.abs(f - ref)) / np.max(np.abs(ref))))
    return Outcome(worst <= 1e-10, f"max |f - f_ref| / max |f_ref| = {worst:.2e} (limit 1e-10)",
                   {"error": worst})


def input_energy(path, seed: int, n: int = 4000, h: float = H, scale: float = 0.01) -> np.ndarray:
    """Cumulative energy h * sum_{i<=k} f_i v_i put in by a random velocity (from rest)."""
    rng = np.random.default_rng(seed)
    v = scale * rng.standard_normal(n)
    v[0] = 0.0  # the FMU starts at rest
    f = fmu_force(path, v, h)
    return h * np.cumsum(f * v), h * np.cumsum(np.abs(f * v))


def check_passivity(path, name: str, seeds=(0, 1, 2, 3, 4), h: float = H) -> Outcome:
    """Discrete passivity: input energy never negative (random inputs), and the discrete
    model's min Re Z_d >= the continuous delta_e within 1e-9."""
    worst = math.inf  # smallest E_k after the first point (E_0 = 0: the tool starts at rest)
    for seed in seeds:
        energy, scale = input_energy(path, seed, h=h)
        worst = min(worst, float(np.min(energy[1:] + 1e-12 * scale[1:])))
    delta = continuous_delta(name)
    dmin, where = discrete_min_real(name, h)
    ok = worst >= 0.0 and dmin >= delta - 1e-9
    return Outcome(ok, f"min energy {worst:.3g} J over {len(seeds)} seeds; min Re Z_d = {dmin:.6g} "
                   f"(at {where:.4g} rad/s) vs delta_e = {delta:.6g}",
                   {"min_energy": worst, "delta_e": delta, "min_re_zd": dmin})


def scattering_pair(left_path, right_path, parameters: dict, xdot_m: np.ndarray,
                    f_e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ScatteringLeft and ScatteringRight connected directly (u_r = u_l, v_l = v_r).

    The loop through v_l is algebraic and affine; at each point it is solved exactly from two
    evaluations (v_l = 0 and v_l = 1). Returns (xdot_s, f_m).
    """
    with Fmu(left_path) as lf, Fmu(right_path) as rf:
        left, right = lf.instance("left", parameters), rf.instance("right", parameters)

        def v_r_of(v_l, xm, fe):
            left.set(xdot_m=xm, v_l=v_l)
            right.set(u_r=left.get("u_l")[0], f_e=fe)
            return right.get("v_r")[0]

        xdot_s, f_m = np.empty(len(xdot_m)), np.empty(len(xdot_m))
        for k, (xm, fe) in enumerate(zip(xdot_m, f_e)):
            g0 = v_r_of(0.0, xm, fe)
            slope = v_r_of(1.0, xm, fe) - g0
            v_l = g0 / (1.0 - slope)  # v_l = g0 + slope v_l
            v_r_of(v_l, xm, fe)
            xdot_s[k], f_m[k] = right.get("xdot_s")[0], left.get("f_m")[0]
        left.close()
        right.close()
    return xdot_s, f_m


def random_scattering(rng) -> dict:
    """Random generalized-scattering parameters with a moderately conditioned B."""
    while True:
        b = rng.uniform(-5.0, 5.0, 4)
        if abs(b[0] * b[3] - b[1] * b[2]) > 0.5:
            return {"mode": "generalized", "b11": b[0], "b12": b[1], "b21": b[2], "b22": b[3],
                    "theta": rng.uniform(-math.pi, math.pi)}


def check_scattering_identity(left_path, right_path, cases: int = 20, seed: int = 0) -> Outcome:
    """Right after left with nothing between them is the identity, for random B and theta.

    Tolerance 1e-12 relative: each block is a 2x2 solve with cond(M) below about 1e3 here,
    so rounding stays near cond(M) * 1e-16.
    """
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(cases):
        parameters = random_scattering(rng)
        xm, fe = rng.standard_normal(5), rng.standard_normal(5)
        xs, fm = scattering_pair(left_path, right_path, parameters, xm, fe)
        worst = max(worst, float(np.max(np.abs(xs - xm))), float(np.max(np.abs(fm - fe))))
    return Outcome(worst <= 1e-12, f"{cases} random (B, theta): max |xdot_s - xdot_m|, |f_m - f_e| "
                   f"= {worst:.2e} (limit 1e-12)", {"error": worst})


def check_wave_mode(path, b: float = 7.5, seed: int = 0) -> Outcome:
    """In mode "wave" each block maps its inputs as the closed-form wave variables do."""
    rng = np.random.default_rng(seed)
    xdot, f = rng.standard_normal(10), rng.standard_normal(10)
    u, v = wave_variables(xdot, f, b)
    worst = 0.0
    with Fmu(path) as fmu:
        inst = fmu.instance(parameters={"mode": "wave", "b": b, "b11": 3.0, "theta": 0.1})
        for k in range(len(xdot)):
            if fmu.name == "ScatteringLeft":
                inst.set(xdot_m=xdot[k], v_l=v[k])
                got, want = inst.get("u_l", "f_m"), (u[k], f[k])
            else:
                inst.set(u_r=u[k], f_e=f[k])
                got, want = inst.get("xdot_s", "v_r"), (xdot[k], v[k])
            worst = max(worst, max(abs(g - e) for g, e in zip(got, want)))
        inst.close()
    return Outcome(worst <= 1e-13, f"b = {b}: max deviation from closed-form wave variables "
                   f"{worst:.2e} (limit 1e-13)", {"error": worst})


def teleoperator_run(path, parameters: dict, xdot_cmd: np.ndarray, f_env: np.ndarray,
                     h: float, derivatives: bool) -> np.ndarray:
    """FMU samples (x_s, xdot_s, f_e); with ``derivatives`` the slopes to the next samples."""
    inputs = {"xdot_cmd": xdot_cmd, "f_env": f_env}
    with Fmu(path) as fmu:
        inst = fmu.instance(parameters=parameters)
        out = inst.run(h, ["x_s", "xdot_s", "f_e"], inputs,
                       {k: slopes(v, h) for k, v in inputs.items()} if derivatives else None)
        inst.close()
    return out


def teleoperator_inputs(n: int, h: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A velocity command and an environment force to drive the teleoperator."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * h
    xdot_cmd = 0.02 * np.sin(2 * math.pi * 1.5 * t) + 0.005 * rng.standard_normal(n)
    f_env = 0.5 * np.sin(2 * math.pi * 3.0 * t + 0.3) + 0.05 * rng.standard_normal(n)
    xdot_cmd[0] = f_env[0] = 0.0  # from rest (the bilinear reference starts so)
    return xdot_cmd, f_env


#: The options of the physical device (scheme zoh) that the checks below cover, each with
#: another sample period: the velocity estimates, the encoder and the DAC's saturation.
SAMPLED_CASES = (
    {},
    {"velocity": "difference", "T_s": 5 * H},
    {"velocity": "filtered", "f_c": 30.0},
    {"velocity": "filtered", "f_c": 80.0, "T_s": 2 * H, "counts_per_metre": 2e4, "f_max": 0.4},
    {"velocity": "difference", "counts_per_metre": 5e4, "f_max": 0.2},
)


def _worst(got: np.ndarray, ref: np.ndarray) -> float:
    """Largest error of each column relative to its range (0 for a constant column)."""
    return float(max(np.max(np.abs(g - r)) / (np.ptp(r) or 1.0) for g, r in zip(got.T, ref.T)))


def _case_label(case: dict) -> str:
    return ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}"
                     for k, v in case.items()) or "ideal sensors"


def check_teleoperator(path, h: float = H, n: int = 1500) -> Outcome:
    """pd mode: scheme trapezoid against scipy's bilinear discretisation; scheme zoh (the physical
    slave) against :func:`physical_slave_reference` (scipy's ZOH step of the mass, the sampled
    PD law written out) for each option of :data:`SAMPLED_CASES`, the mass's force f_env given
    its derivatives in the first (first-order hold: against lsim); the ideal mode's identities.

    Tolerance 1e-9 relative to the signal range: both sides compute the same maps, only
    rounding separates them (an encoder count flips only within rounding of a half count, which
    random signals do not meet)."""
    xdot_cmd, f_env = teleoperator_inputs(n, h)
    pd = {"mode": "pd", "m_s": 0.5, "b_s": 1.5, "Kp": 4000.0, "Kd": 200.0}
    errors = {}
    got = teleoperator_run(path, {**pd, "scheme": "trapezoid"}, xdot_cmd, f_env, h, False)
    ref = teleoperator_reference(pd, xdot_cmd, f_env, h)
    errors["trapezoid"] = _worst(got[:, :2], ref)
    errors["trapezoid f_e"] = float(np.max(np.abs(got[:, 2] - f_env)))
    for case in SAMPLED_CASES:
        parameters = {**pd, "scheme": "zoh", **case}
        got = teleoperator_run(path, parameters, xdot_cmd, f_env, h, False)
        ref = physical_slave_reference(parameters, xdot_cmd, f_env, h)
        errors[f"zoh ({_case_label(case)})"] = _worst(got[:, :2], np.column_stack([ref["x"], ref["v"]]))
        errors[f"zoh ({_case_label(case)}) f_e"] = float(np.max(np.abs(got[:, 2] - f_env)))
    ideal = teleoperator_run(path, {"mode": "ideal"}, xdot_cmd, f_env, h, False)
    trapezoid = np.concatenate([[0.0], np.cumsum(0.5 * h * (xdot_cmd[1:] + xdot_cmd[:-1]))])
    errors["ideal"] = float(max(np.max(np.abs(ideal[:, 1] - xdot_cmd)),
                                np.max(np.abs(ideal[:, 0] - trapezoid)) / np.ptp(trapezoid),
                                np.max(np.abs(ideal[:, 2] - f_env))))
    ok = all(e <= 1e-9 for e in errors.values())
    return Outcome(ok, ", ".join(f"{k}: {v:.1e}" for k, v in errors.items()) + " (limit 1e-9)",
                   {"errors": errors})


def hsi_forces(n: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    """The hand's force and the displayed force to drive the HSI with, from rest."""
    rng = np.random.default_rng(21)
    t = np.arange(n) * h
    f_h = 0.8 * np.sin(2 * math.pi * 2.0 * t) + 0.1 * rng.standard_normal(n)
    f_m = 0.3 * np.cos(2 * math.pi * 5.0 * t) + 0.1 * rng.standard_normal(n)
    f_h[0] = f_m[0] = 0.0  # from rest, so the bilinear realisation and the FMU start alike
    return f_h, f_m


def check_hsi(path, h: float = H, n: int = 1500) -> Outcome:
    """HSI m_d xddot = f_h - f_act - b_d xdot. scheme = zoh against scipy lsim, the forces held
    (no derivatives) and f_h linear (derivatives of both forces to the next samples given: the
    DAC holds f_m whatever its derivative): both integrate the same linear system exactly.
    scheme = trapezoid (the default) against scipy's bilinear discretisation from rest.
    Tolerance 1e-9 of the signal range."""
    f_h, f_m = hsi_forces(n, h)
    m_d, b_d = 0.4, 3.0
    errors = {}
    with Fmu(path) as fmu:
        for hold in ("zoh", "foh", "trapezoid"):
            scheme = "trapezoid" if hold == "trapezoid" else "zoh"
            inst = fmu.instance(parameters={"m_d": m_d, "b_d": b_d, "scheme": scheme})
            forces = {"f_h": f_h, "f_m": f_m}
            got = inst.run(h, ["x_m", "xdot_m", "f_sensor", "x_handle", "xdot_handle"], forces,
                           {k: slopes(v, h) for k, v in forces.items()} if hold == "foh" else None)
            inst.close()
            ref = hsi_reference(m_d, b_d, np.column_stack([f_h, f_m]), h, hold)
            errors[hold] = max(_worst(got[:, :2], ref), _worst(got[:, 3:], ref))
            errors[hold + " f_sensor"] = float(np.max(np.abs(got[:, 2] - f_h)))
    ok = all(e <= 1e-9 for e in errors.values())
    return Outcome(ok, ", ".join(f"{k}: {v:.1e}" for k, v in errors.items()) + " (limit 1e-9)",
                   {"errors": errors})


def check_device_port(path, hsi_path, h: float = H, n: int = 500) -> Outcome:
    """DevicePort in lock-step with device-sim (in a thread, the HSI FMU of ``hsi_path``)
    behind it: the outputs of the HSI FMU driven by the same forces, bit for bit (the same C
    model on both sides; every float64 travels as its bits), for each physical device of
    :data:`SAMPLED_CASES`."""
    from ..device_sim import MEASUREMENT, serving

    f_h, f_m = hsi_forces(n, h)
    forces = {"f_h": f_h, "f_m": f_m}
    differing = []
    with serving(hsi_path) as port, Fmu(path) as port_fmu, Fmu(hsi_path) as hsi_fmu:
        for case in SAMPLED_CASES:
            parameters = {**case, "m_d": 0.4, "b_d": 3.0, "scheme": "zoh"}
            inst = port_fmu.instance("port", parameters={**parameters, "peer_port": port})
            got = inst.run(h, list(MEASUREMENT), forces)
            inst.close()
            inst = hsi_fmu.instance("hsi", parameters=parameters)
            expected = inst.run(h, list(MEASUREMENT), forces)
            inst.close()
            if not np.array_equal(got, expected):
                differing.append(_case_label(case))
    return Outcome(not differing, f"{len(SAMPLED_CASES)} devices bit for bit" if not differing
                   else f"differ: {', '.join(differing)}")


def check_hsi_sampled(path, h: float = H, n: int = 1500) -> Outcome:
    """The physical device (scheme zoh) with each option of :data:`SAMPLED_CASES` against
    :func:`sampled_device_reference`: the measured x_m, xdot_m and the true x_handle,
    xdot_handle. Tolerance 1e-9 of the signal range (as :func:`check_teleoperator`)."""
    f_h, f_m = hsi_forces(n, h)
    m_d, b_d, v0 = 0.4, 3.0, 0.05
    errors = {}
    with Fmu(path) as fmu:
        for case in SAMPLED_CASES:
            inst = fmu.instance(parameters={"m_d": m_d, "b_d": b_d, "v0": v0, "scheme": "zoh", **case})
            got = inst.run(h, ["x_m", "xdot_m", "x_handle", "xdot_handle"], {"f_h": f_h, "f_m": f_m})
            inst.close()
            ref = sampled_device_reference(m_d, b_d, f_h, lambda k, x, v: f_m[k], h, sign=-1.0,
                                           v0=v0, **case)
            expected = np.column_stack([ref["x_meas"], ref["v_meas"], ref["x"], ref["v"]])
            errors[_case_label(case)] = _worst(got, expected)
    ok = all(e <= 1e-9 for e in errors.values())
    return Outcome(ok, ", ".join(f"{k}: {v:.1e}" for k, v in errors.items()) + " (limit 1e-9)",
                   {"errors": errors})


def check_human(path, h: float = H, n: int = 1000) -> Outcome:
    """Human with a sine profile: x_d = A sin(w t) and f_h = K_h (x_d - x_m) + B_h (xdot_d -
    xdot_m) at each point for arbitrary x_m, xdot_m (1e-12 relative: a closed form evaluated
    twice)."""
    rng = np.random.default_rng(22)
    p = {"profile": "sine", "amplitude": 0.02, "frequency": 5.0, "K_h": 800.0, "B_h": 40.0,
         "m_h": 0.0, "offset": 0.0, "t_start": 0.0}
    x_m, xdot_m = 0.01 * rng.standard_normal(n), 0.1 * rng.standard_normal(n)
    with Fmu(path) as fmu:
        inst = fmu.instance(parameters=p)
        got = inst.run(h, ["f_h", "x_d"], {"x_m": x_m, "xdot_m": xdot_m})
        inst.close()
    times = np.arange(n) * h  # the instance sums its steps: equal to rounding (1e-16 relative)
    x_d = p["amplitude"] * np.sin(p["frequency"] * times)
    xdot_d = p["amplitude"] * p["frequency"] * np.cos(p["frequency"] * times)
    f_h = p["K_h"] * (x_d - x_m) + p["B_h"] * (xdot_d - xdot_m)
    error = float(max(np.max(np.abs(got[:, 1] - x_d)) / p["amplitude"],
                      np.max(np.abs(got[:, 0] - f_h)) / np.max(np.abs(f_h))))
    return Outcome(error <= 1e-12, f"sine profile and impedance law: max relative error "
                   f"{error:.1e} (limit 1e-12)", {"error": error})


def check_delay_channel(path, h: float = H, n: int = 200) -> Outcome:
    """Delays of 5 steps (forward) and 7.5 steps (backward) on ramps, plus the input d.

    Linear interpolation is exact on a ramp, so u_r(t) = u_l(t - T1) + d(t) and
    v_l(t) = v_r(t - T2) once t >= T (0 before); tolerance 1e-12 (rounding of t - T).
    """
    t1, t2 = 5 * h, 7.5 * h
    t = np.arange(n) * h
    u_l, v_r, d = 0.3 + 2.0 * t, -0.1 + 3.0 * t, 0.05 * np.sin(40.0 * t)
    with Fmu(path) as fmu:
        inst = fmu.instance(parameters={"T1": t1, "T2": t2})
        got = inst.run(h, ["u_r", "v_l"], {"u_l": u_l, "v_r": v_r, "d": d})
        inst.close()
    want_u = np.where(t >= t1 - 1e-12, 0.3 + 2.0 * (t - t1), 0.0) + d
    want_v = np.where(t >= t2 - 1e-12, -0.1 + 3.0 * (t - t2), 0.0)
    error = float(max(np.max(np.abs(got[:, 0] - want_u)), np.max(np.abs(got[:, 1] - want_v))))
    return Outcome(error <= 1e-12, f"T1 = 5 h, T2 = 7.5 h on ramps, with d: max error {error:.1e} "
                   "(limit 1e-12)", {"error": error})


def check_link_loopback(path, h: float = H, n: int = 200) -> Outcome:
    """A NetworkLink looped back to itself (its defaults: peer_port 0), in lock step with N = 1
    and 4: each end delivers what it sent N points before (0 before point N), bit for bit (the
    values cross as their IEEE 754 bytes); the right end adds d."""
    rng = np.random.default_rng(11)
    sent, d = rng.standard_normal(n), rng.standard_normal(n)
    worst = 0.0
    with Fmu(path) as fmu:
        for steps in (1, 4):
            want = np.concatenate([np.zeros(steps), sent[:n - steps]])
            for end, inputs, output, extra in (("left", {"u_l": sent}, "v_l", 0.0),
                                               ("right", {"v_r": sent, "d": d}, "u_r", d)):
                inst = fmu.instance(parameters={"end": end, "delay_steps": steps})
                got = inst.run(h, [output], inputs)[:, 0]
                inst.close()
                worst = max(worst, float(np.max(np.abs(got - (want + extra)))))
    return Outcome(worst == 0.0, f"N = 1, 4, both ends: max difference {worst:.1e} (exact)",
                   {"error": worst})


TDPA_OUTPUTS = ("v_l", "u_r", "E_obs", "W_l", "W_r", "E_pc_l", "E_pc_r")


def tdpa_inputs(n: int, h: float, seed: int = 0) -> tuple:
    """``u_l``, ``v_r``, ``d`` for a TdpaChannel: smooth signals with some noise, from rest, and
    a disturbance that brings energy neither end sent (so the controllers have work)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * h
    s_l = 0.3 * np.sin(2 * math.pi * 3.0 * t) + 0.05 * rng.standard_normal(n)
    s_r = 0.2 * np.sin(2 * math.pi * 5.0 * t + 0.4) + 0.05 * rng.standard_normal(n)
    d = 0.05 * np.sin(2 * math.pi * 17.0 * t)
    s_l[0] = s_r[0] = 0.0
    return s_l, s_r, d


def tdpa_run(path, parameters: dict, s_l, s_r, d, h: float) -> dict:
    """The TdpaChannel's outputs (:data:`TDPA_OUTPUTS`) for the inputs at each point."""
    with Fmu(path) as fmu:
        inst = fmu.instance(parameters=parameters)
        got = inst.run(h, list(TDPA_OUTPUTS), {"u_l": s_l, "v_r": s_r, "d": d})
        inst.close()
    return {name: got[:, i] for i, name in enumerate(TDPA_OUTPUTS)}


def _tdpa_outcome(cases: list) -> Outcome:
    """``cases``: (label, FMU outputs, reference). Equal to 1e-12 (relative to each signal's
    range), the observed energies W >= 0 at every point, and the controllers at work."""
    worst, lowest, removed, details = 0.0, math.inf, [], []
    for label, got, ref in cases:
        error = max(float(np.max(np.abs(got[k] - ref[k]))) / max(1e-300, float(np.max(np.abs(ref[k]))))
                    for k in TDPA_OUTPUTS if np.any(ref[k]))
        worst = max(worst, error)
        lowest = min(lowest, float(np.min(got["W_l"])), float(np.min(got["W_r"])))
        removed.append(float(got["E_pc_l"][-1] + got["E_pc_r"][-1]))
        details.append(f"{label}: {error:.1e}")
    ok = worst <= 1e-12 and lowest >= 0.0 and all(r > 0.0 for r in removed)
    return Outcome(ok, "; ".join(details) + f" (limit 1e-12); min W = {lowest:.3g} J; removed "
                   + ", ".join(f"{r:.3g}" for r in removed) + " J",
                   {"error": worst, "min_W": lowest, "removed": removed})


def check_tdpa_constant(path, h: float = H, n: int = 800) -> Outcome:
    """Both lanes, integer, fractional and sub-step delays: every output against
    :func:`~orchestrator.validate.references.tdpa_reference` with the channel's delivery
    computed in Python (:func:`~orchestrator.validate.references.constant_delay`)."""
    s_l, s_r, d = tdpa_inputs(n, h)
    cases = []
    for lanes in ("wave", "velocity_force"):
        for T1, T2 in ((3 * h, 5 * h), (2.5 * h, 0.4 * h)):
            parameters = {"lanes": lanes, "b": 7.0, "T1": T1, "T2": T2}
            got = tdpa_run(path, parameters, s_l, s_r, d, h)
            ref = tdpa_reference(lanes, 7.0, h, s_l, s_r, d, constant_delay(T1, h),
                                 constant_delay(T2, h))
            cases.append((f"{lanes} T1 = {T1 / h:g} h, T2 = {T2 / h:g} h", got, ref))
    return _tdpa_outcome(cases)


def check_tdpa_jitter(path, channel_path, h: float = H, n: int = 800) -> Outcome:
    """Wave lanes with jitter and packet loss: the reference's channel is a DelayChannel with
    the same seed (the same draws), fed the waves and, in a second instance, the senders' input
    energies (computable up front with wave lanes: sums of h u^2 / 2, nothing at the first
    point); the observers and controllers are the reference's."""
    s_l, s_r, d = tdpa_inputs(n, h, seed=1)
    net = {"T1": 3 * h, "T2": 4 * h, "jitter1": 2.5 * h, "jitter2": 1.5 * h, "loss1": 0.1,
           "loss2": 0.05, "seed": 7}
    energies = []
    for s in (s_l, s_r):
        total, sums = 0.0, []
        for k, value in enumerate(s):
            total = total + (0.0 if k == 0 else h) * 0.5 * value * value
            sums.append(total)
        energies.append(np.array(sums))
    with Fmu(channel_path) as fmu:
        lanes = []
        for u, v in ((s_l, s_r), energies):
            inst = fmu.instance(parameters=net)
            lanes.append(inst.run(h, ["u_r", "v_l"], {"u_l": u, "v_r": v, "d": np.zeros(n)}))
            inst.close()
    (waves, packets) = lanes
    ref = tdpa_reference("wave", 1.0, h, s_l, s_r, d,
                         lambda k, *_: (waves[k, 0], packets[k, 0]),
                         lambda k, *_: (waves[k, 1], packets[k, 1]))
    got = tdpa_run(path, {**net, "lanes": "wave"}, s_l, s_r, d, h)
    return _tdpa_outcome([("wave, jitter and loss", got, ref)])


def behaviour_checks(name: str, fmus: dict) -> list:
    """(label, thunk) of the behaviour checks of component ``name``; ``fmus`` maps names to paths."""
    path = fmus[name]
    if name in ENVIRONMENTS:
        checks = [("impedance, input derivatives", lambda: check_impedance(path, name, True)),
                  ("Tustin reference", lambda: check_tustin_reference(path, name)),
                  ("discrete passivity", lambda: check_passivity(path, name))]
        checks.insert(1, ("impedance, no derivatives", lambda: check_no_derivatives(path, name)))
        return checks
    if name in ("ScatteringLeft", "ScatteringRight"):
        checks = [("wave mode", lambda: check_wave_mode(path))]
        if "ScatteringLeft" in fmus and "ScatteringRight" in fmus:
            checks.append(("right after left = identity", lambda: check_scattering_identity(
                fmus["ScatteringLeft"], fmus["ScatteringRight"])))
        return checks
    if name == "Teleoperator":
        return [("pd vs scipy (bilinear; the physical slave's options), ideal",
                 lambda: check_teleoperator(path))]
    if name == "HSI":
        return [("vs scipy (zoh, foh, bilinear)", lambda: check_hsi(path)),
                ("the physical device's options vs reference", lambda: check_hsi_sampled(path))]
    if name == "Human":
        return [("sine profile, impedance law", lambda: check_human(path))]
    if name == "DelayChannel":
        return [("integer/fractional delays", lambda: check_delay_channel(path))]
    if name == "DevicePort" and "HSI" in fmus:
        return [("vs the HSI through device-sim", lambda: check_device_port(path, fmus["HSI"]))]
    if name == "NetworkLink":
        return [("looped back: lock step delivers k - N", lambda: check_link_loopback(path))]
    if name == "TdpaChannel":
        checks = [("observers, controllers vs reference", lambda: check_tdpa_constant(path))]
        if "DelayChannel" in fmus:
            checks.append(("with jitter and loss vs reference", lambda: check_tdpa_jitter(
                path, fmus["DelayChannel"])))
        return checks
    return []
