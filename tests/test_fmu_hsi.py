"""HSI FMU (m_d xddot_m = f_h - f_m - b_d xdot_m) against scipy's discretisations and lsim:
scheme = zoh against the exact ZOH/FOH solutions, scheme = trapezoid (the default) against
scipy's bilinear discretisation, and discrete-time passivity of both."""

import numpy as np
import pytest
import scipy.signal
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException

from orchestrator.fmu import replay_from_state

# (m_d, b_d, h): the default device, no friction (b_d = 0), and steps whose decay b_d h / m_d
# is 5, 1.2 and 0.75, which exercise both branches of the phi-function evaluation.
CASES = [(0.5, 2.0, 1e-3), (0.5, 0.0, 1e-3), (0.01, 50.0, 1e-3), (0.5, 2.0, 0.3), (0.2, 0.3, 0.5)]
X0, V0 = 0.002, -0.01
N = 400


def state_space(m, b):
    """(A, B, C, D) of the device: state (x_m, xdot_m), inputs (f_h, f_m), output the state."""
    return (np.array([[0.0, 1.0], [0.0, -b / m]]), np.array([[0.0, 0.0], [1 / m, -1 / m]]),
            np.eye(2), np.zeros((2, 2)))


def forces(seed):
    """Random force samples (N+1, 2) for (f_h, f_m), a few newtons."""
    return np.random.default_rng(seed).normal(scale=3.0, size=(N + 1, 2))


def run_hsi(slave, m, b, h, u, slopes=None, scheme="zoh", x0=X0, v0=V0):
    """States (x_m, xdot_m) at the N+1 communication points; input derivatives if slopes given."""
    hsi = slave("HSI").initialize(m_d=m, b_d=b, x0=x0, v0=v0, scheme=scheme)
    states = []
    for k in range(N + 1):
        hsi.set(f_h=u[k, 0], f_m=u[k, 1])
        states.append(hsi.get("x_m", "xdot_m"))
        assert hsi.value("f_sensor") == u[k, 0]
        if k < N:
            if slopes is not None:
                hsi.derivatives(f_h=slopes[k, 0], f_m=slopes[k, 1])
            hsi.step(h)
    return np.array(states)


def assert_matches(states, reference):
    # both sides are exact solutions of the same linear ODE; what differs is rounding in
    # expm (scipy) and the phi functions (FMU), ~1e-16 relative per step, accumulating over
    # 400 steps: 1e-12 of the largest state is a tight bound that any scheme error would break.
    error = np.abs(states - reference).max(axis=0) / np.abs(reference).max(axis=0)
    assert np.all(error < 1e-12), error


@pytest.mark.parametrize("m, b, h", CASES)
def test_held_inputs_match_zoh(slave, m, b, h):
    u = forces(1)
    Ad, Bd, *_ = scipy.signal.cont2discrete(state_space(m, b), h, method="zoh")
    reference = [np.array([X0, V0])]
    for k in range(N):
        reference.append(Ad @ reference[-1] + Bd @ u[k])
    assert_matches(run_hsi(slave, m, b, h, u), np.array(reference))


@pytest.mark.parametrize("m, b, h", CASES)
def test_input_derivatives_match_foh(slave, m, b, h):
    """With the slopes of a piecewise-linear input given, the states are exact for it: f_h (the
    hand, a continuous force) linear between samples, f_m held by the DAC whatever its slope.
    The system is linear, so the reference adds scipy's FOH discretisation of f_h (and lsim,
    linear interpolation between samples) to scipy's ZOH discretisation of f_m."""
    u = forces(2)
    slopes = np.diff(u, axis=0) / h
    states = run_hsi(slave, m, b, h, u, slopes)
    A, B, C, D = state_space(m, b)
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((A, B[:, :1], C, D[:, :1]), h, method="foh")
    # scipy's FOH state is shifted by the input: xi_0 = x_0 - Cd^-1 Dd u_0 (Cd = I)
    _, hand, _ = scipy.signal.dlsim((Ad, Bd, Cd, Dd, h), u[:, :1],
                                    x0=np.array([X0, V0]) - Dd @ u[0, :1])
    Az, Bz, *_ = scipy.signal.cont2discrete((A, B[:, 1:], C, D[:, 1:]), h, method="zoh")
    _, dac, _ = scipy.signal.dlsim((Az, Bz, np.eye(2), np.zeros((2, 1)), h), u[:, 1:])
    assert_matches(states, hand + dac)
    t = h * np.arange(N + 1)
    _, y_lsim, _ = scipy.signal.lsim((A, B[:, :1], C, D[:, :1]), u[:, 0], t, X0=[X0, V0], interp=True)
    assert_matches(states, y_lsim + dac)


@pytest.mark.parametrize("m, b, h", CASES)
def test_trapezoid_matches_bilinear(slave, m, b, h):
    """The default scheme's samples are the bilinear (Tustin) discretisation of the device,
    computed independently by scipy. From rest and with no force at t_0: scipy's realisation
    has another state and answers u_0 at once, as if a step from u_{-1} = 0 led to t_0."""
    u = forces(4)
    u[0] = 0.0
    states = run_hsi(slave, m, b, h, u, scheme="trapezoid", x0=0.0, v0=0.0)
    _, y, _ = scipy.signal.dlsim(scipy.signal.cont2discrete(state_space(m, b), h, method="bilinear"), u)
    error = np.abs(states - y).max(axis=0) / np.abs(y).max(axis=0)
    assert np.all(error < 1e-12), error  # rounding only: the same linear map evaluated twice


def test_trapezoid_is_passive_where_zoh_is_not(slave):
    """Energy h * sum(f v) put into the device from rest. The trapezoidal scheme keeps it >= 0
    for any force sequence (its admittance is the bilinear image of 1/(m s + b): Re >= 0 on the
    unit circle; from rest with no force at t_0 the samples are exactly that transfer function's
    response, see above); the ZOH-exact scheme answers a force alternating at the Nyquist rate one step
    late and returns energy (Re Y_zoh(-1) = -(1 - e^{-ah}) / (b (1 + e^{-ah})) < 0)."""
    m, b, h = 0.5, 2.0, 1e-3
    alternating = np.column_stack([(-1.0) ** np.arange(N + 1), np.zeros(N + 1)])
    alternating[0] = 0.0
    for u in [forces(seed) for seed in range(5, 10)] + [alternating]:
        u[0] = 0.0
        v = run_hsi(slave, m, b, h, u, scheme="trapezoid", x0=0.0, v0=0.0)[:, 1]
        assert np.cumsum((u[:, 0] - u[:, 1]) * v).min() * h >= -1e-15
    v = run_hsi(slave, m, b, h, alternating, scheme="zoh", x0=0.0, v0=0.0)[:, 1]
    assert np.cumsum(alternating[:, 0] * v)[-1] * h < -1e-6


def test_simulate_fmu_against_lsim(fmu):
    """A smooth force through fmpy.simulate_fmu (inputs held over each step) equals lsim of
    the same sampled input held (interp=False)."""
    m, b, h = 0.5, 2.0, 1e-3
    t = h * np.arange(2001)
    f_h = 2.0 * np.sin(3.0 * t) + 0.5 * np.sin(17.0 * t)
    signals = np.array(list(zip(t, f_h)), dtype=[("time", float), ("f_h", float)])
    result = simulate_fmu(fmu("HSI"), start_time=0.0, stop_time=t[-1], step_size=h,
                          output_interval=h, input=signals, output=["x_m", "xdot_m"],
                          start_values=dict(m_d=m, b_d=b, scheme=2))  # zoh, item 2
    A, B, C, D = state_space(m, b)
    _, y, _ = scipy.signal.lsim((A, B[:, :1], C, D[:, :1]), f_h, t, interp=False)
    assert np.allclose(result["time"], t, rtol=0, atol=1e-9)
    states = np.column_stack([result["x_m"], result["xdot_m"]])
    assert_matches(states, y)


@pytest.mark.parametrize("parameters, name", [(dict(m_d=0.0), "m_d"), (dict(m_d=-1.0), "m_d"),
                                              (dict(b_d=-0.1), "b_d"), (dict(scheme=3), "scheme")])
def test_bad_parameter(slave, parameters, name):
    hsi = slave("HSI")
    with pytest.raises(FMICallException):
        hsi.initialize(**parameters)
    assert any(f"parameter {name}" in message for message in hsi.messages), hsi.messages


def test_state_restore_continues_bit_for_bit(slave):
    u = forces(3)

    def point(hsi, k):
        hsi.set(f_h=u[k, 0], f_m=u[k, 1])
        out = hsi.get("x_m", "xdot_m")
        hsi.derivatives(f_h=(u[k + 1, 0] - u[k, 0]) / 1e-3, f_m=0.0)
        hsi.step(1e-3)
        return out

    reference, restored, deserialised = replay_from_state(
        slave("HSI").initialize(m_d=0.3, b_d=1.0, v0=0.1), slave("HSI", "other").initialize(),
        point, 100, N)
    assert np.array_equal(restored, reference) and np.array_equal(deserialised, reference)


# ---------------------------------------------------------------- the physical device (zoh)

M, B, H = 0.5, 2.0, 1e-3


def run_device(slave, n, f_h, f_m, v0=V0, **options):
    """(x_m, xdot_m, x_handle, xdot_handle) of scheme zoh with ``options`` at n points."""
    hsi = slave("HSI").initialize(m_d=M, b_d=B, x0=X0, v0=v0, scheme="zoh", **options)
    return hsi.run(H, ["x_m", "xdot_m", "x_handle", "xdot_handle"], {"f_h": f_h, "f_m": f_m})


def held_motion(f_h, f_dac, v0=V0):
    """The handle's true (x, v) at the points with both forces held over each step, by scipy's
    ZOH discretisation (the DAC's force ``f_dac`` as it is held)."""
    Ad, Bd, *_ = scipy.signal.cont2discrete(state_space(M, B), H, method="zoh")
    _, y, _ = scipy.signal.dlsim((Ad, Bd, np.eye(2), np.zeros((2, 2)), H),
                                 np.column_stack([f_h, f_dac]), x0=[X0, v0])
    return y


def test_difference_and_filter_against_numpy(slave):
    """velocity = difference: xdot_m is np.diff of the measured position over h; filtered: that
    difference through scipy.signal.lfilter of y_k = (1 - alpha) y_k-1 + alpha d_k with alpha =
    1 - exp(-2 pi f_c h); at k = 0 both give the initial velocity v0. The true motion is the ZOH
    response either way. Rounding only separates them: 1e-12 of the largest value (a difference
    quotient loses |x|/(|dx|) ~ 1e3 of the position's relative rounding, still far below)."""
    u = forces(11)[:N]
    f_c = 40.0
    truth = held_motion(u[:, 0], u[:, 1])
    difference = run_device(slave, N, u[:, 0], u[:, 1], velocity="difference")
    filtered = run_device(slave, N, u[:, 0], u[:, 1], velocity="filtered", f_c=f_c)
    for got in (difference, filtered):
        np.testing.assert_allclose(got[:, 2:], truth, rtol=0, atol=1e-12 * np.abs(truth).max())
        np.testing.assert_allclose(got[:, 0], truth[:, 0], rtol=0, atol=1e-12 * abs(truth[:, 0]).max())
    d = np.concatenate([[V0], np.diff(truth[:, 0]) / H])
    scale = np.abs(d).max()
    np.testing.assert_allclose(difference[:, 1], d, rtol=0, atol=1e-9 * scale)
    alpha = 1.0 - np.exp(-2.0 * np.pi * f_c * H)
    y, _ = scipy.signal.lfilter([alpha], [1.0, -(1.0 - alpha)], d[1:], zi=[(1.0 - alpha) * V0])
    np.testing.assert_allclose(filtered[:, 1], np.concatenate([[V0], y]), rtol=0, atol=1e-9 * scale)


def test_encoder_quantises_to_the_nearest_count(slave):
    """counts_per_metre = 2e4 (50 um counts): x_m is x_handle rounded to the nearest count (half
    away from zero), so |x_m - x_handle| <= 1/(2 cpm) and x_m cpm is a whole number; the motion
    is not changed by reading it (velocity sampled: the true one)."""
    cpm = 2e4
    u = forces(12)[:N]
    got = run_device(slave, N, u[:, 0], u[:, 1], counts_per_metre=cpm)
    truth = held_motion(u[:, 0], u[:, 1])
    np.testing.assert_allclose(got[:, 2:], truth, rtol=0, atol=1e-12 * np.abs(truth).max())
    counts = got[:, 0] * cpm
    assert np.max(np.abs(counts - np.round(counts))) < 1e-9
    assert np.max(np.abs(got[:, 0] - got[:, 2])) <= 0.5 / cpm * (1 + 1e-9)
    expected = np.sign(got[:, 2]) * np.floor(np.abs(got[:, 2]) * cpm + 0.5) / cpm
    assert np.max(np.abs(got[:, 0] - expected)) < 1e-12 / cpm
    assert len(np.unique(np.round(counts))) > 10  # the run crosses many counts
    np.testing.assert_allclose(got[:, 1], got[:, 3], rtol=0, atol=1e-15)


def test_dac_saturates_the_displayed_force(slave):
    """f_max = 1 N with |f_m| up to ~10 N: the motion is the ZOH response to clip(f_m, -1, 1)."""
    u = forces(13)[:N]
    got = run_device(slave, N, u[:, 0], u[:, 1], f_max=1.0)
    assert np.mean(np.abs(u[:, 1]) > 1.0) > 0.3  # the saturation acts often
    truth = held_motion(u[:, 0], np.clip(u[:, 1], -1.0, 1.0))
    np.testing.assert_allclose(got[:, 2:], truth, rtol=0, atol=1e-12 * np.abs(truth).max())
    unclipped = held_motion(u[:, 0], u[:, 1])
    assert np.max(np.abs(unclipped[:, 1] - truth[:, 1])) > 1e-3 * np.abs(truth[:, 1]).max()


def test_sample_period_latches_and_holds(slave):
    """T_s = 4 h, the FMU stepped at h: the DAC latches f_m at k = 0, 4, 8, ... only (the motion
    is the ZOH response to f_m held over 4 steps), and x_m, xdot_m (difference over T_s) are
    updated there only and held in between."""
    n, T = 4, 4 * H
    u = forces(14)[:N]
    got = run_device(slave, N, u[:, 0], u[:, 1], velocity="difference", T_s=T)
    latched = u[(np.arange(N) // n) * n, 1]
    truth = held_motion(u[:, 0], latched)
    np.testing.assert_allclose(got[:, 2:], truth, rtol=0, atol=1e-12 * np.abs(truth).max())
    samples = np.arange(0, N, n)
    held = (np.arange(N) // n) * n
    np.testing.assert_allclose(got[:, 0], truth[held, 0], rtol=0, atol=1e-12 * abs(truth[:, 0]).max())
    d = np.concatenate([[V0], np.diff(truth[samples, 0]) / T])
    np.testing.assert_allclose(got[:, 1], d[np.arange(N) // n], rtol=0, atol=1e-9 * np.abs(d).max())


def test_sample_period_of_one_step_is_every_point(slave):
    """T_s = h gives what T_s = 0 gives at step h (the filter's period T = h both ways)."""
    u = forces(15)[:200]
    a = run_device(slave, 200, u[:, 0], u[:, 1], velocity="filtered", T_s=H)
    b = run_device(slave, 200, u[:, 0], u[:, 1], velocity="filtered")
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * np.abs(b).max())


def test_a_step_passing_a_sample_instant_is_refused(slave):
    """The DAC needs f_m at every sample instant: a step that would pass one is fmi2Error,
    naming the instant and the fix; steps ending on it are fine."""
    hsi = slave("HSI").initialize(scheme="zoh", T_s=1e-3)
    hsi.step(0.5e-3)
    hsi.step(0.5e-3)  # ends on the instant 1 ms
    hsi.step(0.6e-3)
    with pytest.raises(FMICallException):
        hsi.step(0.6e-3)  # 1.6 ms -> 2.2 ms passes 2 ms
    assert any("passes the sample instant" in m and "whole fraction of T_s" in m
               for m in hsi.messages), hsi.messages


@pytest.mark.parametrize("option", [dict(velocity="difference"), dict(counts_per_metre=1e4),
                                    dict(f_max=1.0), dict(T_s=1e-3)])
def test_trapezoid_refuses_the_physical_options(slave, option):
    """scheme trapezoid is the idealised device: the sensor and DAC options are refused, naming
    the parameter and the fix."""
    hsi = slave("HSI")
    with pytest.raises(FMICallException):
        hsi.initialize(scheme="trapezoid", **option)
    name = next(iter(option))
    assert any(f"so {name} must keep its default" in m and "scheme = zoh" in m for m in hsi.messages)


def test_trapezoid_handle_outputs_are_the_motion(slave):
    """In scheme trapezoid x_handle, xdot_handle are x_m, xdot_m (both the true motion)."""
    u = forces(16)[:100]
    hsi = slave("HSI").initialize(scheme="trapezoid")
    got = hsi.run(1e-3, ["x_m", "xdot_m", "x_handle", "xdot_handle"], {"f_h": u[:, 0], "f_m": u[:, 1]})
    assert np.array_equal(got[:, :2], got[:, 2:])


def test_physical_device_restores_bit_for_bit(slave):
    """The sensor, estimator and DAC memory is part of the FMU state."""
    u = forces(17)
    options = dict(scheme="zoh", velocity="filtered", f_c=50.0, counts_per_metre=1e5, f_max=2.0,
                   T_s=3e-3)

    def point(hsi, k):
        hsi.set(f_h=u[k, 0], f_m=u[k, 1])
        out = hsi.get("x_m", "xdot_m", "x_handle", "xdot_handle")
        hsi.step(1e-3)
        return out

    reference, restored, deserialised = replay_from_state(
        slave("HSI").initialize(**options), slave("HSI", "other").initialize(**options), point,
        100, N)
    assert np.array_equal(restored, reference) and np.array_equal(deserialised, reference)
