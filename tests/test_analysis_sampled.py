"""The sampled loop (orchestrator.analysis.sampled) against co-simulations, the paper's eq. (7)
and its own time-domain recursion."""

import math
import warnings

import numpy as np
import pytest

from orchestrator.analysis.environment import make_environment
from orchestrator.analysis.impedance import displayed_impedance
from orchestrator.analysis.blocks import BLOCKS
from orchestrator.analysis.sampled import NotLinear, sampled_loop
from orchestrator.build import fmu_path
from orchestrator.simulation import simulate
from orchestrator.spec import load_spec
from orchestrator.system import load_system
from orchestrator.validate.references import discrete_impedance

# Both sides compute the same linear recursion; they differ by rounding and by the Newton solve
# of the algebraic loops, which stops once its residual is <= loop_tolerance (1e-10) relative to
# 1 + |tear| (observed 2e-11 of each signal's peak). Hence 1e-9 of the peak.
RTOL = 1e-9
TABLE1 = {"b11": 76.51, "b12": -2.8, "b21": -2.8, "b22": 4.28}
WAVE10 = [f"components.{side}.{key}={value}" for side in ("scattering_l", "scattering_r")
          for key, value in (("mode", '"wave"'), ("b", 10.0))]
# the free response of the loop: the hand holds still, the handle starts at 1 m/s (the loop
# is linear: the size only has to keep the signals far above the loop solver's tolerance)
KICK = ['components.human.profile="constant"', "components.hsi.v0=1.0"]
W_HUMAN = 30.0  # rad/s, the sine of the start-up case
STARTUP = ["components.channel.T1=0.0104",           # fractional: 10.4 steps
           "components.channel.T2=0.0003",           # below one step: interpolates to the input
           "components.channel.d=0.002",             # unconnected input held at its value
           'components.channel.d_kind="sine"', "components.channel.d_amplitude=0.01",
           "components.channel.d_frequency=20.0", "components.channel.d_start=0.05",
           "components.hsi.x0=0.001", "components.hsi.v0=0.01",
           "components.human.m_h=0.05", 'components.human.profile="sine"',
           f"components.human.frequency={W_HUMAN}"]


# The eye loop as it was before the device as built: the idealised device, one rate. The tests of
# the machinery (the recursion, Jacobi, drift, frequency response) start from it; the shipped
# configs (physical device, hand and device at step/10) are the multi-rate cases beside them.
EYE = "tests/data/eye_single_rate.toml"
SHIPPED_EYE = "configs/eye_surgery.toml"
EYE_PD = "configs/variants/eye_pd.toml"  # shipped: both devices physical, four blocks at step/10


# eye_surgery.toml with the hand wired to the handle's true motion (the physical device's x_m,
# xdot_m are the measured signals the controller uses)
HANDLE = ("connections=[" + ", ".join(f'"{c}"' for c in [
    "human.f_h -> hsi.f_h", "hsi.x_handle -> human.x_m", "hsi.xdot_handle -> human.xdot_m",
    "hsi.xdot_m -> scattering_l.xdot_m", "scattering_l.f_m -> hsi.f_m",
    "scattering_l.u_l -> channel.u_l", "channel.v_l -> scattering_l.v_l",
    "channel.u_r -> scattering_r.u_r", "scattering_r.v_r -> channel.v_r",
    "scattering_r.xdot_s -> teleoperator.xdot_cmd", "teleoperator.f_e -> scattering_r.f_e",
    "teleoperator.xdot_s -> environment.xdot_s", "environment.f_e -> teleoperator.f_env"]) + "]")
PHYSICAL_HSI = {velocity: ["simulation.stop=0.3", 'components.hsi.scheme="zoh"', HANDLE,
                           f'components.hsi.velocity="{velocity}"', "components.hsi.v0=0.01"]
                for velocity in ("sampled", "difference", "filtered")}


def table1_printed():
    """Overrides for Table 1's B with the paper's printed theta = 44.50 deg."""
    values = {**TABLE1, "theta": math.radians(44.50)}
    return [f"components.{side}.{key}={value}" for side in ("scattering_l", "scattering_r")
            for key, value in [("mode", '"generalized"'), *values.items()]]


def loop_of(config, overrides=()):
    """The sampled loop of a config (its unconnected-input warnings silenced)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sampled_loop(load_system(config, list(overrides)))


def multisine(human, t):
    """The Human's multisine ``x_d, xdot_d, xddot_d`` at times ``t``, from its definition
    (docs/components.md "Profiles": log-spaced lines, Schroeder phases, the gain from the peak
    over the first period of the slowest line on N = ceil(64 w1/w0) + 1 points)."""
    A, w0, w1, n = (human.value(k) for k in ("amplitude", "w0", "w1", "n_sines"))
    n = int(n)
    i = np.arange(1, n + 1)
    w = w0 * (w1 / w0) ** ((i - 1) / (n - 1)) if n > 1 else np.array([w0])
    phase = -np.pi * i * (i - 1) / n
    grid = 2 * np.pi / w0 * np.arange(min(math.ceil(64 * w1 / w0), 2 ** 22) + 1) / min(
        math.ceil(64 * w1 / w0), 2 ** 22)
    a = A / np.max(np.abs(np.sin(np.outer(grid, w) + phase).sum(1)))
    tau = np.asarray(t) - human.value("t_start")
    on = (tau >= 0)[:, None]
    arg = np.outer(tau, w) + phase
    x = human.value("offset") + a * np.sum(on * np.sin(arg), 1)
    return x, a * np.sum(on * w * np.cos(arg), 1), -a * np.sum(on * w ** 2 * np.sin(arg), 1)


def hand_inputs(config, overrides, loop, result):
    """The Human's intended motion as the sampled loop takes it: at the points, recorded by the
    co-simulation; in a multi-rate plan also at every substep (``name@j`` at ``t_k + j h/n``),
    which the record does not hold: computed from the profile, and checked against the record
    at the points (the same times: 1e-15 of the amplitude)."""
    inputs = {"human.x_d": result["human.x_d"], "human.xdot_d": result["human.xdot_d"]}
    n = loop.substeps.get("human", 1)
    if n == 1:
        return inputs
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        human = load_system(config, list(overrides)).components["human"]
    assert human.choice("profile") == "multisine"
    x, _, _ = multisine(human, result["time"])
    np.testing.assert_allclose(x, result["human.x_d"], rtol=0, atol=1e-15 * human.value("amplitude"))
    for j in range(1, n):
        x, v, a = multisine(human, result["time"] + j * (loop.h / n))
        inputs |= {f"human.x_d@{j}": x, f"human.xdot_d@{j}": v, f"human.xddot_d@{j}": a}
    return inputs


def startup_inputs(result):
    """The exogenous signals of the STARTUP case the co-simulation does not record."""
    t = result["time"]
    d_b = np.where(t >= 0.05, 0.01 * np.sin(20.0 * (t - 0.05)), 0.0)
    return {"human.xddot_d": -W_HUMAN ** 2 * result["human.x_d"], "channel.d_b": d_b}


@pytest.mark.parametrize("config, overrides, more", [
    (EYE, ["simulation.stop=0.3"], None),
    ("configs/section5.toml", ["simulation.stop=0.1"], None),
    ("configs/msd.toml", ["simulation.stop=0.3"], None),
    ("configs/variants/section5_wave.toml", ["simulation.stop=0.1"], None),
    ("configs/variants/section5_pd.toml", ["simulation.stop=0.1"], None),
    (EYE_PD, ["simulation.stop=0.3"], None),
    # the idealised devices under the same four substepped blocks
    (EYE_PD, ["simulation.stop=0.3", 'components.hsi.scheme="trapezoid"',
              'components.teleoperator.scheme="trapezoid"'], None),
    (EYE, ["simulation.stop=0.3", 'simulation.method="jacobi"',
           "components.hsi.f_m=0.5"], None),  # a held input's start value
    (EYE, ["simulation.stop=0.3", "components.scattering_l.s_v=0.1",
           "components.scattering_l.s_f=20.0"], None),  # master-side scaling
    (EYE, ["simulation.stop=0.3", *STARTUP], startup_inputs),
    (EYE, ["simulation.stop=0.3", 'simulation.method="jacobi"', *STARTUP], startup_inputs),
    *[(EYE, overrides, None) for overrides in PHYSICAL_HSI.values()],  # the device at one rate
    *[(SHIPPED_EYE, ["simulation.stop=0.3", f'components.hsi.velocity="{velocity}"',
                     "components.hsi.v0=0.01"], None) for velocity in PHYSICAL_HSI],
    (EYE_PD, [*PHYSICAL_HSI["difference"], 'components.teleoperator.velocity="filtered"',
              "components.teleoperator.f_c=60.0"], None),
], ids=["eye", "section5", "msd", "section5_wave", "section5_pd", "eye_pd", "eye_pd_idealised",
        "eye_jacobi", "eye_scaled", "eye_startup", "eye_startup_jacobi",
        *(f"eye_hsi_zoh_{velocity}" for velocity in PHYSICAL_HSI),
        *(f"shipped_eye_{velocity}" for velocity in PHYSICAL_HSI), "eye_pd_physical_estimates"])
def test_simulate_reproduces_the_cosimulation(config, overrides, more):
    loop = loop_of(config, overrides)
    record = ",".join(f'"{name}"' for name in loop.output_names)
    result = simulate(config, [*overrides, f"record.signals=[{record}]"])
    inputs = hand_inputs(config, overrides, loop, result)
    inputs |= more(result) if more else {}
    model = loop.simulate(inputs)
    for j, name in enumerate(loop.output_names):
        reference = result[name]
        scale = np.max(np.abs(reference))
        assert np.max(np.abs(model[:, j] - reference)) <= RTOL * scale, name


def test_every_port_of_every_component_is_modelled():
    from orchestrator.system import load_system

    config = {"simulation": {"stop": 0.01, "step": 0.001},
              "components": {name.lower(): {"fmu": name} for name in BLOCKS}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # every input is unconnected
        loop = sampled_loop(load_system(config))
    for name in BLOCKS:
        ports = {f"{name.lower()}.{v.name}" for v in load_spec(name).variables
                 if v.type == "Real" and v.causality in ("input", "output")}
        assert ports == {n for n in loop.output_names if n.startswith(f"{name.lower()}.")}, name
        inputs = {f"{name.lower()}.{v.name}" for v in load_spec(name).of("input")}
        assert inputs <= set(loop.input_names), name


@pytest.mark.parametrize("override, why", [
    ("components.channel.jitter1=0.001", "jitter1"),
    ("components.channel.loss2=0.1", "loss2"),
    ('components.channel.d_kind="noise"', "noise"),
    (f'components.environment.fmu="{fmu_path("EyeTissue")}"', "not a shipped component"),
])
def test_what_is_not_linear_is_refused_naming_the_instance(override, why):
    with pytest.raises(NotLinear, match=why) as error:
        loop_of("configs/eye_surgery.toml", [override])
    assert error.value.instance == override.split(".")[1]


def test_drift_modes_are_the_equilibria_positions_are_free_to_take():
    loop = loop_of(EYE)
    drift = loop.drift_basis()
    np.testing.assert_allclose(loop.A @ drift, drift, atol=1e-12)
    modes = loop.drift_modes()
    assert {"teleoperator.x_s": 1.0} in modes and {"environment.x_e": 1.0} in modes
    # a constant force F through the loop at rest: the hand's spring holds x_m = -F/K_h, the
    # tissue's springs y = F/k and X = F/K (scattering: f_m = f_e at zero velocity)
    offset, = [m for m in modes if "hsi.x_m" in m]
    expected = {"hsi.x_m": -951.0 / 1000.0, "environment.y": 951.0 / 1312.0, "environment.X": 1.0}
    assert offset.keys() == expected.keys()
    for name, value in expected.items():
        assert offset[name] == pytest.approx(value, rel=1e-8)
    # the drift eigenvalues are the eigenvalues at 1 of A; the rest is strictly inside
    everything, rest = loop.eigenvalues(), loop.eigenvalues(exclude_drift=True)
    assert len(everything) == len(rest) + 3
    assert np.sum(np.abs(everything - 1.0) < 1e-9) == 3
    assert loop.spectral_radius(exclude_drift=False) == pytest.approx(1.0, abs=1e-12)
    assert loop.spectral_radius() < 0.995


def growth_rate(result, signal="hsi.xdot_m"):
    """Slope of log(peak |signal| per window) over time (1/s), after the first 20 %."""
    x, t = result[signal], result["time"]
    x, t = x[len(x) // 5:], t[len(t) // 5:]
    n = 30
    size = len(x) // n
    peaks = [np.max(np.abs(x[i * size:(i + 1) * size])) for i in range(n)]
    return np.polyfit(t[:n * size:size], np.log(peaks), 1)[0]


@pytest.mark.parametrize("config, overrides, stop", [
    # eye_pd.toml: "standard wave variables ... the loop diverges" (on the devices as built at
    # rho = 1.0075, 7.5 /s: it passes 1e12 at 3.6 s)
    (EYE_PD, [*WAVE10, "simulation.divergence_bound=1e300"], 4.0),
    # direct force reflection once the delay is long enough (stable at the shipped 0.5 ms)
    ("configs/variants/section5_direct.toml",
     ["components.channel.T1=0.02", "components.channel.T2=0.02",
      "simulation.divergence_bound=1e300"], 4.0),  # (it passes 1e12 within the 4 s)
    # Jacobi breaks the right block's loop with the eye by a step
    (EYE, ['simulation.method="jacobi"'], 1.0),  # (no multi-rate plan under Jacobi)
], ids=["eye_pd_wave", "direct_20ms", "eye_jacobi"])
def test_unstable_designs_grow_at_the_spectral_radius(config, overrides, stop):
    overrides = [*overrides, *KICK, f"simulation.stop={stop}"]
    loop = loop_of(config, overrides)
    rho = loop.spectral_radius()
    assert rho > 1.001
    measured = growth_rate(simulate(config, overrides))
    assert measured == pytest.approx(math.log(rho) / loop.h, rel=0.01)


@pytest.mark.parametrize("config, overrides, stop", [
    ("configs/eye_surgery.toml", [], 3.0),  # Section 6: standard wave variables, b = 10
    ("configs/eye_surgery.toml", table1_printed(), 0.7),  # Table 1's M as printed, eye loop
    ("configs/variants/section5_direct.toml", [], 0.75),  # direct force reflection, 0.5 ms
], ids=["eye", "eye_table1_printed", "direct_0.5ms"])
def test_stable_designs_decay_at_the_spectral_radius(config, overrides, stop):
    # each run decays by about e^-23; the loop solver's tolerance is absolute for small signals
    # (|r| / (1 + |x|)): at 1e-13 the co-simulation follows the linear recursion that far down
    overrides = [*overrides, *KICK, f"simulation.stop={stop}", "simulation.loop_tolerance=1e-13"]
    loop = loop_of(config, overrides)
    rho = loop.spectral_radius()
    assert rho < 0.995
    result = simulate(config, overrides)
    x = result["hsi.xdot_m"]
    assert np.max(np.abs(x[-100:])) < 1e-8 * np.max(np.abs(x))
    assert growth_rate(result) == pytest.approx(math.log(rho) / loop.h, rel=0.02)


@pytest.mark.parametrize("config", [EYE, SHIPPED_EYE], ids=["eye", "shipped_eye"])
def test_frequency_response_is_the_periodic_steady_state(config):
    """Periodic inputs at the FFT bins of N points: the last period's DFT ratio is the frequency
    response. In the shipped multi-rate plan the hand's x_d is also sampled at the substeps
    (``human.x_d@j`` at ``t_k + j h/n``): the same sinusoids at those times."""
    loop = loop_of(config)
    N, periods, bins = 1000, 8, np.array([1, 3, 7, 20, 50, 160])  # 2 pi k rad/s at h = 1 ms
    t = np.arange(N * periods) * loop.h
    phases = np.random.default_rng(0).uniform(0, 2 * np.pi, len(bins))

    def x_d(times):
        return 1e-3 * np.sum(np.sin(2 * np.pi * np.outer(times, bins) / (N * loop.h) + phases), 1)

    n = loop.substeps.get("human", 1)
    inputs = {"human.x_d": x_d(t)} | {f"human.x_d@{j}": x_d(t + j * loop.h / n) for j in range(1, n)}
    y = loop.simulate(inputs)[-N:]  # rho^7000 ~ 1e-21: transient gone
    U = np.fft.rfft(x_d(t)[-N:])[bins]
    w = 2 * np.pi * bins / (N * loop.h)
    for output in ("hsi.xdot_m", "scattering_l.f_m", "channel.u_r", "environment.f_e"):
        measured = np.fft.rfft(y[:, loop.output_names.index(output)])[bins] / U
        np.testing.assert_allclose(measured, loop.frequency_response("human.x_d", output, w),
                                   rtol=1e-9, err_msg=output)


def test_displayed_impedance_is_eq7_of_the_discrete_environment():
    system = load_system("configs/eye_surgery.toml")
    loop = sampled_loop(system)
    w = np.array([0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 100.0, 1000.0])
    Zh = (loop.frequency_response("human.x_d", "scattering_l.f_m", w)
          / loop.frequency_response("human.x_d", "hsi.xdot_m", w))
    eye = {k: system.components["environment"].value(k) for k in ("m", "k", "d", "M", "K", "D")}
    b = 10.0  # standard wave variables: M = R(45 deg) diag(sqrt b, 1/sqrt b)
    M = np.array([[1.0, 1.0], [-1.0, 1.0]]) / math.sqrt(2) @ np.diag([math.sqrt(b), 1 / math.sqrt(b)])
    T = 0.02  # 20 steps: the delay is exactly z^-20
    # exactly eq. (7) with the environment's discrete impedance (Tustin + backward-difference mass)
    Ze = discrete_impedance("EyeTissue", w, loop.h, "bilinear", eye)
    np.testing.assert_allclose(Zh, displayed_impedance(M, Ze, 1j * w, T), rtol=1e-11)
    # and the continuous eq. (7) up to the discretisation: Tustin warps a stiffness by (wh)^2/12
    low = w <= 20.0
    Ze = make_environment("EyeTissue", eye).response(1j * w[low])[0]
    continuous = displayed_impedance(M, Ze, 1j * w[low], T)
    assert np.all(np.abs(Zh[low] / continuous - 1) <= (w[low] * loop.h) ** 2 / 6)


# ---------------------------------------------------------------- the physical device

def component(fmu_name: str, **values):
    """One instance (a system of it alone) with ``values``, for :func:`block`."""
    from orchestrator.system import load_system

    config = {"simulation": {"stop": 0.01, "step": 0.001},
              "components": {"x": {"fmu": fmu_name, **values}}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # every input is unconnected
        return load_system(config).components["x"]


@pytest.mark.parametrize("fmu_name, values", [
    ("HSI", dict(scheme="zoh", velocity="difference", T_s=0.003, v0=0.02)),
    ("HSI", dict(scheme="zoh", velocity="filtered", f_c=40.0, x0=0.001)),
    ("HSI", dict(scheme="zoh", velocity="filtered", f_c=25.0, T_s=0.002)),
    ("HSI", dict(scheme="zoh", T_s=0.004)),
    ("Teleoperator", dict(mode="pd", scheme="zoh", velocity="filtered", f_c=50.0, T_s=0.002)),
    ("Teleoperator", dict(mode="pd", scheme="zoh", velocity="difference", b_s=1.0)),
    ("Teleoperator", dict(mode="pd", scheme="zoh", T_s=0.003)),
], ids=["hsi_difference_3", "hsi_filtered", "hsi_filtered_2", "hsi_sampled_4", "pd_filtered_2",
        "pd_difference", "pd_sampled_3"])
def test_device_blocks_reproduce_the_fmu(fmu, fmu_name, values):
    """The block's maps (periodic in k when T_s is several steps) run on random inputs give the
    FMU's outputs point by point. Both compute the same linear maps (scipy's expm against the
    FMU's phi functions): 1e-9 of each output's range."""
    from orchestrator.analysis.blocks import block
    from orchestrator.fmu import Fmu

    h, n = 0.001, 600
    comp = component(fmu_name, **values)
    b = block(comp, h)
    expected_period = max(1, round(values.get("T_s", 0.0) / h))
    assert b.period == expected_period
    rng = np.random.default_rng(7)
    u = rng.normal(scale=[1.0, 0.5] if fmu_name == "HSI" else [0.02, 0.5], size=(n, len(b.inputs)))
    with Fmu(fmu(fmu_name)) as archive:
        inst = archive.instance(parameters=values)
        got = inst.run(h, list(b.outputs), {name: u[:, j] for j, name in enumerate(b.inputs)})
        inst.close()
    s, model = b.initial.copy(), np.empty_like(got)
    for k in range(n):
        m = b.maps(k)
        model[k] = m.C @ s + m.D @ u[k]
        s = m.A @ s + m.B @ u[k]
    for j, name in enumerate(b.outputs):
        scale = np.ptp(got[:, j]) or 1.0
        assert np.max(np.abs(model[:, j] - got[:, j])) <= 1e-9 * scale, name
    for k in range(len(b.startup), len(b.startup) + 2 * b.period):  # periodic in k alone
        assert b.maps(k) is b.maps(k + b.period)


@pytest.mark.parametrize("overrides, why", [
    (['components.hsi.scheme="zoh"', "components.hsi.counts_per_metre=1e4"], "quantise"),
    (['components.hsi.scheme="zoh"', "components.hsi.f_max=1.0"], "saturates"),
    (['components.hsi.velocity="difference"'], "FMU refuses it"),
    (['components.hsi.scheme="zoh"', "components.hsi.T_s=0.0025"], "not a whole number"),
    (['components.hsi.scheme="zoh"', "components.hsi.T_s=0.003"], "samples every 3"),
    (['components.teleoperator.T_s=0.002'], "FMU refuses it"),
    (['components.teleoperator.mode="pd"', 'components.teleoperator.scheme="zoh"',
      "components.teleoperator.f_max=2.0"], "saturates"),
])
def test_the_device_options_that_are_not_linear_time_invariant_are_refused(overrides, why):
    """The encoder's resolution and the DAC's saturation are not linear; T_s of several steps
    makes the loop periodic (the blocks model it, sampled_loop does not compose it); options the
    FMU refuses are refused; each names the instance."""
    with pytest.raises(NotLinear, match=why) as error:
        loop_of(EYE, overrides)  # (the idealised device's scheme refuses velocity, as the FMU)
    assert error.value.instance == overrides[-1].split(".")[1]
