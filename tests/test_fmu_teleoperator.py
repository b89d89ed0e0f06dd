"""Teleoperator FMU against scipy simulations of the same equations and analytic limits."""

import numpy as np
import pytest
import scipy.signal

from orchestrator.validate import behaviour, fmi, references

H = 1e-3
PD = {"mode": "pd", "scheme": "trapezoid", "m_s": 0.5, "b_s": 1.5, "Kp": 4000.0, "Kd": 200.0}


def test_pd_trapezoid_against_scipy(fmu):
    """scheme trapezoid (the default) equals scipy's bilinear discretisation. 1e-9 of the signal
    range: both sides compute the same linear map, only rounding separates them."""
    xdot_cmd, f_env = behaviour.teleoperator_inputs(2000, H, seed=3)
    got = behaviour.teleoperator_run(fmu("Teleoperator"), {**PD, "scheme": "trapezoid"}, xdot_cmd,
                                     f_env, H, False)
    ref = references.teleoperator_reference(PD, xdot_cmd, f_env, H)
    for i in range(2):
        assert np.max(np.abs(got[:, i] - ref[:, i])) <= 1e-9 * np.ptp(ref[:, i])
    assert np.array_equal(got[:, 2], f_env)  # the measured force is passed through


def sampled_pd_loop(p: dict, h: float):
    """The physical slave with ideal sensors (T_s = 0, velocity sampled) as one discrete LTI
    system, built independently of the FMU's and the reference's point-by-point loops: scipy's
    ZOH step of the mass (Ad, Bd) closed by the sampled PD law. State (x_s, xdot_s, x_cmd),
    inputs (xdot_cmd, f_env):
        z+ = [[Ad - Bd [Kp, Kd], Bd Kp], [0, 0, 1]] z + [[Bd Kd, -Bd], [h, 0]] w."""
    m, b, kp, kd = p["m_s"], p["b_s"], p["Kp"], p["Kd"]
    ad, bd, *_ = scipy.signal.cont2discrete((np.array([[0.0, 1.0], [0.0, -b / m]]),
                                             np.array([[0.0], [1.0 / m]]), np.eye(2),
                                             np.zeros((2, 1))), h, method="zoh")
    a = np.zeros((3, 3))
    a[:2, :2] = ad - bd @ np.array([[kp, kd]])
    a[:2, 2:] = bd * kp
    a[2, 2] = 1.0
    b_in = np.vstack([np.hstack([bd * kd, -bd]), [[h, 0.0]]])
    return a, b_in, np.eye(3)[:2], np.zeros((2, 2)), h


def test_physical_slave_against_the_sampled_pd_loop(fmu):
    """scheme zoh: the PD law sampled at each point, its force held, the mass integrated exactly,
    equals dlsim of :func:`sampled_pd_loop`. 1e-9 of the range (rounding only)."""
    xdot_cmd, f_env = behaviour.teleoperator_inputs(2000, H, seed=3)
    got = behaviour.teleoperator_run(fmu("Teleoperator"), {**PD, "scheme": "zoh"}, xdot_cmd, f_env,
                                     H, False)
    _, ref, _ = scipy.signal.dlsim(sampled_pd_loop(PD, H), np.column_stack([xdot_cmd, f_env]))
    for i in range(2):
        assert np.max(np.abs(got[:, i] - ref[:, i])) <= 1e-9 * np.ptp(ref[:, i])
    assert np.array_equal(got[:, 2], f_env)
    # the sampled law is not the continuous one: it differs from the trapezoidal slave by far
    # more than that tolerance (so the comparison above tells the schemes apart)
    trapezoid = references.teleoperator_reference(PD, xdot_cmd, f_env, H)
    assert np.max(np.abs(got[:, 1] - trapezoid[:, 1])) > 1e-3 * np.ptp(trapezoid[:, 1])


@pytest.mark.parametrize("case", behaviour.SAMPLED_CASES[1:], ids=behaviour._case_label)
def test_physical_slave_options(fmu, case):
    """Each option of the physical slave against references.physical_slave_reference (the
    sensors, the controller and the DAC written out point by point on scipy's ZOH step of the
    mass), to 1e-9 of the range; and each option really changes the motion (> 1e-6 of it)."""
    xdot_cmd, f_env = behaviour.teleoperator_inputs(1500, H, seed=5)
    parameters = {**PD, "scheme": "zoh", **case}
    got = behaviour.teleoperator_run(fmu("Teleoperator"), parameters, xdot_cmd, f_env, H, False)
    ref = references.physical_slave_reference(parameters, xdot_cmd, f_env, H)
    ideal = references.physical_slave_reference({**PD, "scheme": "zoh"}, xdot_cmd, f_env, H)
    for i, key in enumerate(("x", "v")):
        assert np.max(np.abs(got[:, i] - ref[key])) <= 1e-9 * np.ptp(ref[key])
        assert np.max(np.abs(ref[key] - ideal[key])) > 1e-6 * np.ptp(ideal[key])
    if case.get("f_max"):
        assert np.max(np.abs(ref["f_act"])) == pytest.approx(case["f_max"], rel=1e-12)


def test_physical_slave_holds_the_force_between_samples(fmu):
    """T_s = 4 steps: the PD force is latched at t = 0, 4h, 8h, ...: over each sample period the
    mass sees one constant force, so its velocity obeys the free response of m xddot = F - b
    xdot - f_env with F, f_env constant: with f_env = 0 and b_s = 0 the acceleration is constant
    within a period (second differences of x_s vanish inside, to rounding), not at its ends."""
    n, T = 400, 4
    xdot_cmd = 0.02 * np.sin(2 * np.pi * 2.0 * np.arange(n) * H)
    got = behaviour.teleoperator_run(fmu("Teleoperator"), {**PD, "b_s": 0.0, "scheme": "zoh",
                                                           "T_s": T * H}, xdot_cmd,
                                     np.zeros(n), H, False)
    accel = np.diff(got[:, 1])[:(n - 1) // T * T] / H  # over the steps k -> k+1
    period = accel.reshape(-1, T)
    inside = np.max(np.abs(period - period[:, :1]))
    assert inside <= 1e-9 * np.max(np.abs(accel))
    assert np.max(np.abs(np.diff(period[:, 0]))) > 1e-3 * np.max(np.abs(accel))


def test_pd_trapezoid_is_passive(fmu):
    """The trapezoidal pd slave with a zero velocity command, seen from the environment, is an
    impedance f_env -> -xdot_s whose bilinear image keeps Re >= 0: the energy the environment
    puts in, -h sum(f_env xdot_s), never goes negative from rest (5 random force sequences)."""
    for seed in range(5):
        f_env = np.random.default_rng(seed).normal(size=1500)
        f_env[0] = 0.0
        got = behaviour.teleoperator_run(fmu("Teleoperator"), PD, np.zeros_like(f_env), f_env, H, False)
        assert np.cumsum(-f_env * got[:, 1]).min() * H >= -1e-15


def test_pd_static_deflection(fmu):
    """At rest under a constant force F the PD spring deflects by -F/Kp (steady state of
    Kp (x_cmd - x_s) = F with x_cmd = 0); the slow poles decay within 2 s to < 1e-9."""
    n = 2000
    got = behaviour.teleoperator_run(fmu("Teleoperator"), PD, np.zeros(n), np.full(n, 2.0), H, False)
    assert got[-1, 0] == pytest.approx(-2.0 / PD["Kp"], rel=1e-6)
    assert abs(got[-1, 1]) < 1e-9


def test_ideal_mode(fmu):
    """ideal: xdot_s = xdot_cmd, x_s = trapezoidal integral of xdot_cmd, f_e = f_env."""
    outcome = behaviour.check_teleoperator(fmu("Teleoperator"))
    assert outcome.passed, outcome.detail
    t = np.arange(1000) * H
    xdot_cmd = 0.05 * np.cos(3.0 * t)
    got = behaviour.teleoperator_run(fmu("Teleoperator"), {"mode": "ideal"}, xdot_cmd, np.zeros_like(t), H, False)
    assert np.array_equal(got[:, 1], xdot_cmd)
    # trapezoidal rule's global error bound h^2 T max|f''| / 12 = 1e-6 * 1 * 0.45 / 12
    assert np.max(np.abs(got[:, 0] - 0.05 * np.sin(3.0 * t) / 3.0)) < 3.75e-8


@pytest.mark.parametrize("parameters, name", [
    ({"mode": "ideal", "T_s": 0.002}, "T_s"),
    ({**PD, "scheme": "trapezoid", "velocity": "difference"}, "velocity"),
    ({**PD, "scheme": "trapezoid", "counts_per_metre": 1e4}, "counts_per_metre"),
    ({**PD, "scheme": "trapezoid", "f_max": 1.0}, "f_max"),
])
def test_the_physical_options_need_pd_zoh(fmu, parameters, name):
    """The sensor and DAC options belong to the physical slave: elsewhere a clear refusal."""
    failed, messages = fmi.bad_parameter_result(fmu("Teleoperator"), parameters)
    assert failed
    assert any(f"so {name} must keep its default" in m and "scheme = zoh" in m for m in messages), messages


def test_bad_parameters(fmu):
    outcome = fmi.check_bad_parameters(fmu("Teleoperator"))
    assert outcome.passed, outcome.detail
    failed, _ = fmi.bad_parameter_result(fmu("Teleoperator"), {"mode": "ideal", "m_s": 0.0})
    assert not failed  # the mass matters only in pd mode
