"""The size of the work is bounded before any of it is done: the limit, and how to lift it
([limits] in the config or study file; docs/orchestrator.md and docs/studies.md, "Limits")."""

import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from orchestrator.case import load_case
from orchestrator.cli import main
from orchestrator.config import ConfigError, load_document
from orchestrator.paths import CONFIGS_DIR
from orchestrator.study import load_study
from orchestrator.study.kinds import check
from orchestrator.system import load_system

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

LOOP = Path(__file__).parent / "data" / "loop.toml"
EYE = CONFIGS_DIR / "eye_surgery.toml"


def refused(load, *overrides):
    """The ConfigError of ``load(overrides)``, which must come at once (no work done)."""
    began = time.perf_counter()
    with pytest.raises(ConfigError) as info:
        load(list(overrides))
    assert time.perf_counter() - began < 10.0
    error = info.value
    assert "is more than the limit limits." in error.message and "Fix: " in str(error), str(error)
    return error


@pytest.mark.parametrize("overrides, key", [
    (["simulation.stop=1e6"], "simulation.stop"),          # 1e9 steps, 89 GiB of rows
    (["simulation.stop=1e308"], "simulation.stop"),        # OverflowError
    (["simulation.step=1e-300"], "simulation.stop"),
])
def test_too_many_steps(overrides, key):
    error = refused(lambda o: load_system(LOOP, o), *overrides)
    assert error.key == key and "limits.steps = 10000000" in error.message


def test_a_limit_is_lifted_in_the_config():
    error = refused(lambda o: load_system(LOOP, o), "simulation.stop=20000.0")
    assert "[limits] steps = 20000000 (or --set limits.steps=20000000)" in error.fix
    assert load_system(LOOP, ["simulation.stop=20000.0", "limits.steps=20000000"]).n_steps == 20_000_000


def test_the_record_in_memory_is_bounded():
    signals = '["' + '", "'.join(["hsi.xdot_m", "hsi.x_m", "human.f_h", "channel.u_r", "channel.v_l",
                                  "scattering_l.u_l", "scattering_r.v_r", "teleoperator.x_s"]) + '"]'
    error = refused(lambda o: load_system(LOOP, o), "simulation.stop=9000.0",
                    f"record.signals={signals}", "limits.record_mb=1000")
    assert "limits.record_mb = 1000" in error.message and "record fewer signals" in error.fix


def test_a_step_longer_than_the_run_is_refused():
    """It used to exit 0 after "0 steps"."""
    with pytest.raises(ConfigError, match="longer than the run") as info:
        load_system(LOOP, ["simulation.step=5.0"])
    assert info.value.key == "simulation.step" and "at most 2.0 s" in info.value.fix


@pytest.mark.parametrize("override, key", [
    ("grid.n=1e9", "grid.n"),
    ("environment_family.n=100000000", "grid.n"),
    ("optimize.iterations=1000000000", "optimize.iterations"),
    ("optimize.restarts=1000000", "optimize.restarts"),
    ("optimize.swarm=1000000000", "optimize.swarm"),
])
def test_the_analysis_work_is_bounded(override, key):
    error = refused(lambda o: load_case(load_document(EYE, o)), override)
    assert error.key == key


def write(path, text):
    path.write_text(text)
    return path


STUDY = """
[study]
base = "{base}"
[[parameter]]
name = "b"
path = "components.environment.b"
{axis}
[task]
kind = "{kind}"
{task}
"""


@pytest.mark.parametrize("axis", ["linspace = [100.0, 2000.0, 1e9]", "logspace = [1.0, 2.0, 2e6]",
                                  "random = {low = 1.0, high = 2.0, n = 1e8}"])
def test_a_study_axis_is_bounded_before_its_values_are_made(tmp_path, axis):
    path = write(tmp_path / "s.toml", STUDY.format(base=CONFIGS_DIR / "msd.toml", axis=axis,
                                                    kind="evaluate_cost", task=""))
    error = refused(lambda o: load_study(path, o))
    assert "limits.points = 1000000" in error.message and error.key.startswith("parameter[0].")


def test_the_points_of_a_study_are_bounded(tmp_path):
    axis = 'linspace = [100.0, 2000.0, 2000]\n[[parameter]]\nname = "k"\npath = "components.environment.k"\nlinspace = [1.0, 2.0, 1000]'
    path = write(tmp_path / "s.toml", STUDY.format(base=CONFIGS_DIR / "msd.toml", axis=axis,
                                                    kind="evaluate_cost", task=""))
    error = refused(lambda o: load_study(path, o))
    assert "(2000 x 1000) = 2e+06" in error.message
    assert len(load_study(path, ["limits.points=2000000"]).points()) == 2_000_000


def test_swarm_runs_are_bounded(tmp_path):
    path = write(tmp_path / "s.toml", STUDY.format(base=CONFIGS_DIR / "msd.toml",
                                                    axis="values = [100.0]", kind="optimize",
                                                    task="swarm_runs = 1000000"))
    error = refused(lambda o: check(load_study(path, o)))
    assert error.key == "task.swarm_runs" and "limits.swarm_runs = 1000" in error.message


def test_the_cli_refuses_before_any_work(tmp_path):
    result = CliRunner().invoke(main, ["run", str(LOOP), "--out", str(tmp_path / "out"),
                                       "--set", "simulation.stop=1e308"])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "limits.steps" in result.output and not (tmp_path / "out").exists()
