"""End to end: the co-simulation displays the impedance eq. (7)/(8) predicts.

Z_h(jw) = F_m / Xdot_m is estimated from the co-simulated f_m and xdot_m of the Section 5 loop
(Z_e = 500/s + 20, 10 ms each way) under a multisine from the Human (1..50 rad/s, six
frequencies), by a least-squares fit after the transient, and compared with eq. (8) computed
here with numpy from the same M and round trip T (an independent expectation: the simulated
blocks are C code, eq. (8) is the paper's formula).
"""

import warnings

import numpy as np
import pytest

from orchestrator.simulation import simulate
from orchestrator.transparency import estimate_impedance, multisine_frequencies, scattering_matrix_of
from orchestrator.paths import CONFIGS_DIR

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

CONFIGS = CONFIGS_DIR
CONFIG = CONFIGS / "section5.toml"
# the Section 5 loop with a delay that matters (10 ms each way) at a 1 ms step
LOOP = ["simulation.step=0.001", "components.channel.T1=0.01", "components.channel.T2=0.01"]
MULTISINE = LOOP + ['components.human.profile="multisine"', "components.human.w0=1.0",
                    "components.human.w1=50.0", "components.human.n_sines=6", "simulation.stop=8.0"]
SETTLE = 3.0  # s: start of the fitting window
# The paper prints theta = 44.50 deg for Table 1's B; configs/section5.toml carries the eq. (4)
# root (-80.36 deg), whose Z_h has poles very close to the imaginary axis: slowly decaying
# transients (time constant ~4 s) then limit the least-squares estimate to ~1e-5. For the
# convergence and exactness checks below the printed angle is used: its transients die within
# a second, so the estimate is exact to ~1e-9 and the residual that remains is the model's.
PRINTED_THETA = [f"components.{side}.theta=0.7766715171374766" for side in ("scattering_l", "scattering_r")]


def eq8(M, Ze, s, T):
    """Eq. (8) of the paper, written out here independently of orchestrator.analysis."""
    (m11, m12), (m21, m22) = M
    e = np.exp(-s * T)
    num = Ze * (m12 * m21 - m11 * m22 * e) + m11 * m21 * (1 - e)
    den = (m12 * m21 * e - m11 * m22) + Ze * m22 * m12 * (e - 1)
    return num / den


def displayed(step, extra=()):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = simulate(CONFIG, MULTISINE + [f"simulation.step={step}", *extra], engine="python")
    system = result.system
    w = np.array(multisine_frequencies(system.components["human"]))
    Zh = estimate_impedance(result.times, result["hsi.xdot_m"], result["scattering_l.f_m"], w, SETTLE)
    channel = system.components["channel"]
    return w, Zh, scattering_matrix_of(system), channel.value("T1") + channel.value("T2")


def errors(Zh, Zref):
    return np.abs(np.abs(Zh) / np.abs(Zref) - 1), np.abs(np.degrees(np.angle(Zh / Zref)))


@pytest.fixture(scope="module")
def runs(fmus):
    return {h: displayed(h, PRINTED_THETA) for h in (0.002, 0.001, 0.0005)}


@pytest.mark.parametrize("theta", ["eq. (4), as shipped", "printed"])
def test_displayed_impedance_matches_eq8_at_1ms(fmus, runs, theta):
    w, Zh, M, T = runs[0.001] if theta == "printed" else displayed(0.001)
    assert len(w) >= 5 and w.min() >= 1.0 and w.max() <= 50.0
    Ze = 500.0 / (1j * w) + 20.0
    mag, phase = errors(Zh, eq8(M, Ze, 1j * w, T))
    # the acceptance bound: 2 % in magnitude, 2 degrees in phase
    assert mag.max() < 0.02 and phase.max() < 2.0
    # what is measured is far tighter (docs/orchestrator.md): <= 2e-5 and 0.01 degree
    assert mag.max() < 1e-4 and phase.max() < 0.02


def test_residual_shrinks_with_the_step_as_h_squared(runs):
    worst = []
    for h in (0.002, 0.001, 0.0005):
        w, Zh, M, T = runs[h]
        mag, phase = errors(Zh, eq8(M, 500.0 / (1j * w) + 20.0, 1j * w, T))
        worst.append(max(mag.max(), np.radians(phase.max())))
    assert worst[0] > worst[1] > worst[2]
    # second order: halving h divides the residual by about 4 (3..5 allows the fit's noise)
    assert 3.0 < worst[0] / worst[1] < 5.0 and 3.0 < worst[1] / worst[2] < 5.0


def test_residual_is_the_tustin_warping_of_the_environment(runs):
    """The sampled loop is exact at the communication points (integer-sample delays, static
    scattering, ideal teleoperator), except the environment, which is the bilinear transform of
    Z_e: Z_d(e^{jwh}) = Z_e(j w'), w' = (2/h) tan(wh/2). With that, eq. (8) matches to 1e-7."""
    for h, (w, Zh, M, T) in runs.items():
        wp = 2.0 / h * np.tan(w * h / 2.0)
        mag, phase = errors(Zh, eq8(M, 500.0 / (1j * wp) + 20.0, 1j * w, T))
        assert mag.max() < 1e-7 and phase.max() < 1e-5


def test_zero_delay_displays_the_environment(fmus):
    w, Zh, M, T = displayed(0.001, ["components.channel.T1=0.0", "components.channel.T2=0.0",
                                    *PRINTED_THETA])
    assert T == 0.0
    h = 0.001
    Ze = 500.0 / (1j * w) + 20.0
    Zd = 500.0 / (1j * 2.0 / h * np.tan(w * h / 2.0)) + 20.0
    mag, phase = errors(Zh, Zd)
    assert mag.max() < 1e-8 and phase.max() < 1e-6       # exactly the sampled environment
    mag, phase = errors(Zh, Ze)
    assert mag.max() < 1e-3 and phase.max() < 0.1        # and Z_e up to the O((wh)^2) warping


SOFT_GRASP = ['components.human.profile="step"', "components.human.t_start=0.1",
              "components.human.K_h=100.0", "components.human.B_h=5.0"]
WAVE_AS_GENERALIZED = [f"components.{side}.{name}={value!r}"
                       for side in ("scattering_l", "scattering_r")
                       for name, value in (("b11", 20.0 ** 0.5), ("b12", 0.0), ("b21", 0.0),
                                           ("b22", 20.0 ** -0.5), ("theta", np.pi / 4))]


def quarter_peaks(config, T, stop, extra=()):
    overrides = SOFT_GRASP + ["simulation.step=0.001", f"simulation.stop={stop}", f"components.channel.T1={T / 2}",
                              f"components.channel.T2={T / 2}", *extra]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = simulate(config, overrides, engine="python", raise_errors=False)
    x = np.abs(result["hsi.xdot_m"])
    n = len(x)
    return [x[k * n // 4:(k + 1) * n // 4].max() for k in range(4)], result


@pytest.mark.parametrize("T", [0.1, 0.5])
def test_direct_force_reflection_diverges_where_scattering_stays_bounded(fmus, T):
    """A loosely held handle (K_h = 100 N/m, B_h = 5 N s/m) against Z_e = 500/s + 20: the
    delayed force loop has a DC gain Z_e/Z_m = 5 > 1, so direct force reflection diverges;
    the scattering blocks (generalized mode, M = R(45 deg) diag(sqrt 20, 1/sqrt 20)) keep the
    channel passive, and the same loop settles. Judged over 40 s of closed-loop behaviour."""
    direct, run = quarter_peaks(CONFIGS / "variants" / "section5_direct.toml", T, 20.0)
    assert run.error is None or run.summary["failure"]["kind"] == "signal"  # the bound
    assert direct[-1] > 1e6 * direct[0] or run.error is not None
    scattered, run = quarter_peaks(CONFIG, T, 40.0, WAVE_AS_GENERALIZED)
    assert run.error is None
    assert scattered[0] < 0.1                     # m/s: the step response of the handle
    # decays to the rounding floor (~1e-10 m/s) and stays there
    assert max(scattered[1:]) < 1e-3 * scattered[0] and scattered[3] < 1e-6 * scattered[0]
    assert run.summary["channel_passive"]


STEP_RESPONSE = ['components.human.profile="step"', "components.human.t_start=0.1"]


@pytest.mark.parametrize("config", ["section5.toml", "eye_surgery.toml", "msd.toml",
                                    "variants/eye_generalized.toml", "variants/section5_pd.toml",
                                    "variants/eye_pd.toml"])
def test_shipped_loops_settle_over_long_runs(fmus, config):
    """A step of the intended position, then 60 s: the handle's velocity must decay to the
    rounding floor and stay there (a spectral radius of 1.0004 per step would grow it by e^24
    over these 60,000 steps at 1 ms). The compiled master is used when available."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = simulate(CONFIGS / config, STEP_RESPONSE + ["simulation.stop=60.0"], raise_errors=False)
    assert result.error is None
    x = np.abs(result["hsi.xdot_m"])
    n = len(x)
    q = [x[k * n // 4:(k + 1) * n // 4].max() for k in range(4)]
    assert q[1] < 1e-3 * q[0] and q[3] < 1e-6 * q[0], q


THETA_FOR_ZE_ALONE = -1.4025422086044537  # eq. (4) for Table 1's B and Z_e = 500/s + 20


@pytest.mark.parametrize("overrides", [
    [f"components.{side}.theta={THETA_FOR_ZE_ALONE}" for side in ("scattering_l", "scattering_r")],
    ['components.teleoperator.scheme="zoh"']])
def test_pd_loop_needs_sigma_t_design_and_a_passive_slave(fmus, overrides):
    """configs/variants/section5_pd.toml settles (test above) with theta from eq. (4) for
    Sigma_t (PD slave + environment) and the trapezoidal slave. Either design flaw alone makes
    the same loop diverge: theta computed for Z_e alone (the environment's delta_e = 20, which
    the slave hides), or the slave integrated with its inputs held (not passive in discrete
    time). Divergence shows as growth by > 1e6 or a non-finite signal within 20 s."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = simulate(CONFIGS / "variants" / "section5_pd.toml", overrides + ["simulation.stop=20.0"],
                          raise_errors=False)
    x = np.abs(result["hsi.xdot_m"])
    assert result.error is not None or x[-1000:].max() > 1e6 * x[:1000].max()
