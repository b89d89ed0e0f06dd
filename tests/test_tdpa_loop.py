"""The time-domain passivity approach in the loop (TdpaChannel): what the channel's passivity
observer E:channel shows with and without it, under jitter and at a constant delay; direct
force reflection made bounded; the config checks and the sampled model."""

import warnings

import numpy as np
import pytest

from orchestrator.analysis.sampled import NotLinear, sampled_loop
from orchestrator.case import load_case
from orchestrator.config import ConfigError, load_document
from orchestrator.paths import CONFIGS_DIR
from orchestrator.simulation import simulate
from orchestrator.system import load_system

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

WAVE = CONFIGS_DIR / "eye_surgery.toml"
TDPA_WAVE = CONFIGS_DIR / "variants" / "eye_tdpa_wave.toml"
TDPA_DIRECT = CONFIGS_DIR / "variants" / "eye_tdpa_direct.toml"
H = 1e-3
# a jitter of 3 ms each way (seed 3) on the eye loop's 10 ms: the wave loop's channel gives out
# more energy than it took at 465 points (docs/reproduction.md, "Beyond the paper")
JITTER = ["components.channel.jitter1=0.003", "components.channel.jitter2=0.003",
          "components.channel.seed=3"]
RECORD = ['record.signals=["hsi.xdot_m", "scattering_l.u_l", "scattering_r.v_r", "channel.E_obs"]']


def run(config, overrides=()):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate(config, list(overrides), progress=False)


def moved(result) -> float:
    """Energy moved through the channel's ports, the scale of a rounding bound on E:channel."""
    port = [k for k in result.energy if k not in ("E:channel", "E:pc")]
    return max(float(np.max(np.abs(result.energy[k]))) for k in port)


@pytest.fixture(scope="module")
def wave(fmus):
    return run(WAVE)


def test_jitter_makes_the_wave_channel_generate_and_tdpa_keeps_it_passive(fmus):
    """With jitter the wave loop's E:channel goes negative; with the TdpaChannel it stays >= 0
    at every point, in particular at every point where the wave loop alone is negative (bound:
    rounding, 1e-12 of the energy moved through the ports; observed 0)."""
    alone, tdpa = run(WAVE, JITTER), run(TDPA_WAVE, JITTER + RECORD)
    e_alone, e_tdpa = alone.energy["E:channel"], tdpa.energy["E:channel"]
    negative = e_alone < 0
    assert negative.sum() > 100 and e_alone.min() < -1e-6
    bound = 1e-12 * moved(tdpa)
    assert np.all(e_tdpa[negative] >= -bound) and np.all(e_tdpa >= -bound)
    assert tdpa.energy["E:pc"][-1] > 0.0
    # E:channel (trapezoidal, physical port powers) is the mean of the observer's consecutive
    # rectangle sums (the loop starts at rest: P_0 = 0)
    e_obs = tdpa["channel.E_obs"]
    assert np.all(e_obs >= 0.0)
    np.testing.assert_allclose(e_tdpa[1:], 0.5 * (e_obs[1:] + e_obs[:-1]), rtol=0, atol=bound)


def test_constant_delay_passive_environment_stable_and_idle(wave, fmus):
    """At the constant delay of the eye loop the controllers only remove the waves sent at the
    first point (their senders weight it 0): exactly h (u_l(t_0)^2 + v_r(t_0)^2)/2, 6e-39 J here
    (the Newton solve leaves u_l(t_0) = 3.5e-18). The loop is the wave loop's (1e-15 relative)
    and stable: the exact sampled model (passive-off) has the wave loop's spectral radius < 1."""
    tdpa = run(TDPA_WAVE, RECORD)
    u0, v0 = tdpa["scattering_l.u_l"][0], tdpa["scattering_r.v_r"][0]
    first = H * 0.5 * v0 * v0 + H * 0.5 * u0 * u0   # E_pc_l + E_pc_r, in the FMU's order
    assert tdpa.energy["E:pc"][-1] == first and first < 1e-30
    scale = np.max(np.abs(wave["hsi.xdot_m"]))
    assert np.max(np.abs(tdpa["hsi.xdot_m"] - wave["hsi.xdot_m"])) <= 1e-15 * scale
    assert tdpa.energy["E:channel"].min() >= 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model, plain = sampled_loop(load_system(TDPA_WAVE)), sampled_loop(load_system(WAVE))
    assert np.array_equal(model.A, plain.A)
    assert model.spectral_radius() == plain.spectral_radius() < 1.0


def test_the_sign_split_would_flag_the_passive_wave_loop(wave):
    """Why the observer splits into waves: splitting the physical port powers by their sign
    (Artigas et al.), the HSI side of the passive wave loop at its constant delay gives out more
    than the teleoperator side put in at almost every point (reflections)."""
    n = 10                                  # steps of the 10 ms delay
    left = wave["scattering_l.f_m"] * wave["hsi.xdot_m"]
    right = -wave["teleoperator.f_e"] * wave["scattering_r.xdot_s"]
    weight = np.r_[0.0, np.full(len(left) - 1, H)]
    out_l = np.cumsum(weight * np.maximum(-left, 0.0))
    in_r = np.cumsum(weight * np.maximum(right, 0.0))
    budget = np.r_[np.zeros(n), in_r[:-n]] - out_l
    assert (budget < 0).mean() > 0.9 and budget.min() < -1e-4


def test_tdpa_bounds_direct_force_reflection_that_diverges(fmus):
    """Section 5's direct force reflection with a loosely held handle and 50 ms each way
    diverges (the run stops at simulation.divergence_bound); the TdpaChannel keeps it bounded
    with E:channel >= 0."""
    loose = ["components.human.K_h=100", "components.human.B_h=5", "components.channel.T1=0.05",
             "components.channel.T2=0.05"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        alone = simulate(CONFIGS_DIR / "variants" / "section5_direct.toml", loose, progress=False,
                         raise_errors=False)
    tdpa = run(CONFIGS_DIR / "variants" / "section5_tdpa_direct.toml", loose)
    assert alone.summary["status"] == "failed" and alone.summary["failure"]["kind"] == "signal"
    assert "simulation.divergence_bound" in alone.summary["error"]
    assert np.max(np.abs(alone["hsi.xdot_m"])) > 1e3 * np.max(np.abs(tdpa["hsi.xdot_m"]))
    v = np.abs(tdpa["hsi.xdot_m"])
    quarter = len(v) // 4
    assert v.max() < 0.1 and v[-quarter:].max() <= 1.05 * v[:quarter].max()
    assert tdpa.energy["E:channel"].min() >= -1e-12 * moved(tdpa)
    assert tdpa.energy["E:pc"][-1] > 0.0 and alone.energy["E:channel"].min() < 0.0


def test_eye_direct_force_reflection_with_tdpa(fmus):
    """The eye loop's direct force reflection: the channel generates energy (E:channel < 0)
    without TDPA, never with it."""
    alone = run(CONFIGS_DIR / "variants" / "eye_direct.toml")
    tdpa = run(TDPA_DIRECT)
    assert alone.energy["E:channel"].min() < -1e-3
    assert tdpa.energy["E:channel"].min() >= -1e-12 * moved(tdpa)
    assert tdpa.energy["E:pc"][-1] > 0.0


@pytest.mark.parametrize("config, overrides, key, fix", [
    (TDPA_WAVE, ["components.channel.lanes=velocity_force"], "components.channel.lanes", 'lanes = "wave"'),
    (TDPA_DIRECT, ["components.channel.lanes=wave"], "components.channel.lanes", 'lanes = "velocity_force"'),
    (CONFIGS_DIR / "variants" / "eye_generalized.toml", ["components.channel.fmu=TdpaChannel"],
     "components.channel.fmu", 'mode = "wave"'),
])
def test_lanes_must_match_the_neighbours(config, overrides, key, fix):
    with pytest.raises(ConfigError) as error:
        load_system(config, overrides)
    assert error.value.key == key and fix in error.value.fix


def test_sampled_model_passive_off_or_not_linear(fmus):
    """Passive-off (the DelayChannel's lanes) only where the controllers provably never act;
    NotLinear, with the reason, everywhere else."""
    cases = {
        (TDPA_DIRECT, ()): "position-force",
        (TDPA_WAVE, ("components.channel.T1=0.0105",)): "whole number of steps",
        (TDPA_WAVE, ("components.channel.d=0.1",)): "disturbance",
        (TDPA_WAVE, ('components.channel.d_kind="step"',)): "disturbance",
        (TDPA_WAVE, ("components.hsi.v0=0.01",)): "first point",
        (TDPA_WAVE, tuple(JITTER)): "random delay",
    }
    for (config, overrides), reason in cases.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            system = load_system(config, list(overrides))
        with pytest.raises(NotLinear, match=reason):
            sampled_loop(system)


def test_analysis_case_of_a_tdpa_channel():
    """The analysis reads a TdpaChannel with wave lanes as its (idle) DelayChannel and refuses
    velocity_force lanes."""
    case = load_case(load_document(TDPA_WAVE))
    assert case.T == pytest.approx(0.02)
    with pytest.raises(ConfigError) as error:
        load_case(load_document(WAVE, ["components.channel.fmu=TdpaChannel",
                                       "components.channel.lanes=velocity_force",
                                       "components.scattering_l.mode=generalized",
                                       "components.scattering_r.mode=generalized",
                                       "components.scattering_l.theta=0.0",
                                       "components.scattering_r.theta=0.0"]))
    assert error.value.key == "components.channel.lanes"


def test_run_reports_the_energy_the_passivity_controllers_removed(tmp_path, fmus):
    """Issue 20.5: `run` showed no sign of the TDPA's work (only summary.json had `E:pc`). The
    console line is the channel's own outputs E_pc_l + E_pc_r at the end of results.csv
    (printed to 4 significant digits: 5e-4 relative), and it is not 0 for the direct TDPA eye."""
    import re

    import pandas as pd
    from click.testing import CliRunner

    from orchestrator.cli import main

    result = CliRunner().invoke(main, ["run", str(TDPA_DIRECT), "--set", "simulation.stop=2.0",
                                       "--out", str(tmp_path), "--no-plots"])
    assert result.exit_code == 0, result.output
    printed = re.search(r"passivity controllers removed E_pc\(T\) = (\S+) J", result.output)
    last = pd.read_csv(tmp_path / "results.csv").iloc[-1]
    removed = last["channel.E_pc_l"] + last["channel.E_pc_r"]
    assert printed and removed > 0 and float(printed.group(1)) == pytest.approx(removed, rel=5e-4)
    plain = CliRunner().invoke(main, ["run", str(WAVE), "--set", "simulation.stop=0.2",
                                      "--out", str(tmp_path / "wave"), "--no-plots"])
    assert plain.exit_code == 0 and "passivity controllers" not in plain.output  # no TdpaChannel
