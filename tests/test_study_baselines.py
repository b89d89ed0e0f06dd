"""The shipped study configs/studies/baselines_jitter.toml: its designs are what it says (the
generalized one is the certified optimum of its base), every design's config is valid, and the
co-simulation task reports the passivity observer and the TDPA controllers' energy."""

import warnings

import numpy as np
import pytest

from orchestrator.paths import CONFIGS_DIR
from orchestrator.system import load_system
from orchestrator.study import load_study
from orchestrator.study.definition import apply_point
from orchestrator.study.kinds import cosim

STUDY = CONFIGS_DIR / "studies" / "baselines_jitter.toml"
DESIGNS = ["wave", "generalized", "tdpa_wave", "tdpa_direct", "direct"]


@pytest.fixture(scope="module")
def study():
    return load_study(STUDY)


def config_of(study, **point):
    return apply_point(study.base, study.overrides(point))


def test_grid_and_designs(study):
    assert len(study.points()) == 4 * 3 * 4 * 5
    assert study.parameter("design").values == DESIGNS


def test_generalized_design_is_the_certified_optimum_of_the_base(study):
    """The B and theta the study carries are what `telecosim demo` computes for the base.

    To 1e-6 relative (1e-9 absolute for an entry near 0): at its minimum the cost is flat to
    second order, so any floating-point search fixes the argmin to about sqrt(machine epsilon)
    (1.5e-8) relative only, and its last digits differ between machines (0.1424203597813903
    carried, 0.14242036417094844 recomputed elsewhere); another design (class, bounds, delay)
    differs in the second or third digit."""
    from orchestrator.study.kinds import _with_optimum

    optimum, _ = _with_optimum(study.base, {"class": "symmetric", "bounds": "signed"})
    carried = study.parameter("design").overrides("generalized")
    for side in ("scattering_l", "scattering_r"):
        for key in ("b11", "b12", "b21", "b22", "theta"):
            assert carried[f"components.{side}.{key}"] == pytest.approx(
                optimum["components"][side][key], rel=1e-6, abs=1e-9), (side, key)


def test_every_design_is_a_valid_loop(study, fmus):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        systems = {d: load_system(config_of(study, jitter=0.0, loss=0.0, net_seed=1, design=d))
                   for d in DESIGNS}
    channel = {d: s.components["channel"] for d, s in systems.items()}
    assert {d for d in DESIGNS if channel[d].builtin == "TdpaChannel"} == {"tdpa_wave", "tdpa_direct"}
    assert channel["tdpa_direct"].choice("lanes") == "velocity_force"
    for d in ("direct", "tdpa_direct"):  # M = I: velocity forward, force back
        assert systems[d].components["scattering_l"].value("theta") == 0.0


def test_cosim_task_reports_the_observer_and_the_controllers(study, fmus):
    """Jitter 3 ms, seed 3: the wave loop's E:channel is negative at some points, the TDPA
    loop's at none, and the controllers removed energy."""
    point = dict(jitter=0.003, loss=0.0, net_seed=3)
    options = {k: v for k, v in study.task.items() if k != "kind"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        wave = cosim(config_of(study, **point, design="wave"), {}, 0, options)
        tdpa = cosim(config_of(study, **point, design="tdpa_wave"), {}, 0, options)
    assert wave["sim_error"] is None and tdpa["sim_error"] is None
    assert wave["channel_negative_points"] > 0 and wave["channel_energy_min"] < 0
    assert tdpa["channel_negative_points"] == 0 and tdpa["pc_energy"] > 0
    assert "pc_energy" not in wave
    assert np.allclose(tdpa["Zh_abs"], wave["Zh_abs"], rtol=0.05)
