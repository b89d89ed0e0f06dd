"""The Python reference master: determinism, failures, results files, engines agreeing."""

import json
import os
import re
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from orchestrator.cli import main
from orchestrator.plan import LoopError
from orchestrator.results import read
from orchestrator.simulation import SimulationError, engine_runner, simulate
from orchestrator.paths import CONFIGS_DIR

SECTION5 = Path(__file__).parent / "data" / "loop.toml"
SHORT = ["simulation.stop=0.5"]


def run(overrides=(), **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate(SECTION5, [*SHORT, *overrides], **kwargs)


def test_same_config_gives_identical_results(fmus):
    a, b = run(engine="python"), run(engine="python")
    assert a.names == b.names and a.data.shape == (501, len(a.names))
    assert np.array_equal(a.data, b.data) and np.array_equal(a.times, b.times)
    assert a.summary["config_sha256"] == b.summary["config_sha256"]


def test_compiled_engine_agrees_exactly(fmus):
    runner, name = engine_runner("auto")
    if name != "compiled":
        pytest.skip("orchestrator.engine is not available")
    python, compiled = run(engine="python"), run(engine="compiled")
    assert np.array_equal(python.data, compiled.data)


def test_loop_that_does_not_converge_names_its_signals(fmus):
    with pytest.raises(SimulationError) as info:
        run(["simulation.loop_tolerance=1e-300", "simulation.loop_max_iterations=1"], engine="python")
    assert isinstance(info.value.result.error, LoopError)
    message = str(info.value)
    assert "did not converge" in message and "channel.u_r" in message and "environment.f_e" in message
    assert "at t = " in message


def test_bad_parameter_value_names_instance_and_fmu_message(fmus):
    """A value only the FMU can judge (m_s > 0 in pd mode: it depends on two parameters) stops
    the run at initialisation with the FMU's message, the config's file and the instance's line."""
    with pytest.raises(SimulationError) as info:
        run(['components.teleoperator.mode="pd"', "components.teleoperator.m_s=0.0"], engine="python")
    message = str(info.value)
    assert "instance 'teleoperator'" in message and "fmi2ExitInitializationMode" in message
    assert "parameter m_s = 0 is invalid" in message and "[components.teleoperator]" in message
    line = next(n for n, text in enumerate(SECTION5.read_text().splitlines(), 1)
                if text == "[components.teleoperator]")
    assert message.startswith(f"{SECTION5}:{line}: ") and "Fix: " in message
    assert len(info.value.result.times) == 0


@pytest.mark.parametrize("binary", [None, b"not a shared library"])
def test_fmu_without_a_usable_binary_is_a_clear_failure(fmus, tmp_path, binary):
    """An FMU whose binaries/linux64 library is missing or corrupt passes the interface checks
    (its modelDescription.xml is fine) and fails when loaded: an FMUError naming the instance,
    and the working directory is left as it was (fmpy changes it while loading)."""
    broken = tmp_path / "Broken.fmu"
    with zipfile.ZipFile(fmus["SpringDamper"]) as source, zipfile.ZipFile(broken, "w") as target:
        for name in source.namelist():
            if not name.startswith("binaries/"):
                target.writestr(name, source.read(name))
            elif binary is not None:
                target.writestr(name, binary)
    cwd = os.getcwd()
    with pytest.raises(SimulationError) as info:
        run([f'components.environment.fmu="{broken}"'], engine="python", build=False)
    message = str(info.value)
    assert "instance 'environment'" in message and "shared library" in message
    assert "no usable binary" in message and len(info.value.result.times) == 0
    assert os.getcwd() == cwd


def test_fmu_whose_guid_does_not_match_its_binary_says_so(fmus, tmp_path):
    stale = tmp_path / "Stale.fmu"
    with zipfile.ZipFile(fmus["SpringDamper"]) as source, zipfile.ZipFile(stale, "w") as target:
        for name in source.namelist():
            data = source.read(name)
            if name == "modelDescription.xml":
                data = re.sub(rb'guid="[^"]+"', b'guid="{00000000-0000-0000-0000-000000000000}"', data)
            target.writestr(name, data)
    with pytest.raises(SimulationError) as info:
        run([f'components.environment.fmu="{stale}"'], engine="python", build=False)
    message = str(info.value)
    assert "fmi2Instantiate failed" in message and "does not match" in message
    assert "check the values" not in message        # not a parameter problem


def test_cli_run_refuses_an_output_directory_it_cannot_create(fmus, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    result = CliRunner().invoke(main, ["run", str(SECTION5), "--out", str(blocker / "out")])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "cannot create the output directory" in result.output
    assert "steps of" not in result.output          # refused before anything was simulated


DIRECT = CONFIGS_DIR / "variants" / "section5_direct.toml"
DIVERGING = ["simulation.step=0.001", "simulation.stop=20.0", "components.environment.k=1e7",
             "components.human.K_h=100.0", "components.human.B_h=5.0",
             "components.channel.T1=0.05", "components.channel.T2=0.05"]


def test_run_time_failure_keeps_the_rows_before_it(fmus, tmp_path):
    """Direct force reflection against a very stiff wall (1e7 N/m) with 0.1 s round trip and a
    loose grasp grows by orders of magnitude per round trip until a signal passes the
    divergence bound (1e12, within a few seconds). Everything before is written, finite."""
    result = CliRunner().invoke(main, ["run", str(DIRECT), "--out", str(tmp_path), "--engine", "python",
                                       *sum((["--set", o] for o in DIVERGING), [])])
    assert result.exit_code == 1
    assert "exceeds simulation.divergence_bound = 1e+12" in result.output
    assert "the loop diverges" in result.output and "Fix: " in result.output
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert 0 < summary["steps"] < summary["planned_steps"] == 20000
    frame = read(tmp_path)
    assert len(frame) == summary["steps"] + 1
    assert np.all(np.isfinite(frame.to_numpy()))
    assert (tmp_path / "traces.png").is_file() and (tmp_path / "energy.png").is_file()
    assert summary["energy_J"]["channel"]["final"] is not None   # stopped before any overflow


def test_cli_run_writes_results_with_units(fmus, tmp_path):
    result = CliRunner().invoke(main, ["run", str(SECTION5), "--out", str(tmp_path), "--engine", "python",
                                       "--set", "simulation.stop=0.2"])
    assert result.exit_code == 0, result.output
    for name in ("results.csv", "results.parquet", "summary.json", "traces.png", "energy.png"):
        assert (tmp_path / name).is_file(), name
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["steps"] == 200 and summary["real_time_factor"] > 0
    assert {"config_sha256", "wall_time_s", "energy_J", "loops"} <= set(summary)
    assert "channel" in summary["energy_J"]
    frame = read(tmp_path)
    assert frame.attrs["units"]["hsi.xdot_m"] == "m/s" and frame.attrs["units"]["E:channel"] == "J"
    csv = np.genfromtxt(tmp_path / "results.csv", delimiter=",", names=True)
    assert np.array_equal(csv["time"], frame["time"].to_numpy())   # 17 digits: exact round trip


def test_environment_energy_matches_its_storage_and_dissipation(fmus):
    """E(t) through teleoperator -> environment against the spring-damper's own energy balance:
    1/2 k x^2 + integral b v^2 dt (trapezoidal both, so agreement to O(h^2))."""
    result = run(["simulation.stop=2.0", 'record.signals=["environment.x_e"]'], engine="python")
    v, x, t = result["teleoperator.xdot_s"], result["environment.x_e"], result.times
    dissipated = np.concatenate([[0.0], np.cumsum(0.5 * 20.0 * (v[1:] ** 2 + v[:-1] ** 2) * np.diff(t))])
    balance = 0.5 * 500.0 * x ** 2 + dissipated
    energy = result["E:teleoperator.xdot_s*environment.f_e"]
    assert np.max(np.abs(energy - balance)) < 1e-4 * np.max(np.abs(balance))


def test_dataframe_api(fmus):
    frame = run(engine="python").dataframe()
    assert frame.index.name == "time" and "scattering_l.f_m" in frame and "E:channel" in frame
    assert frame.attrs["units"]["scattering_l.f_m"] == "N"


@pytest.mark.slow
def test_demo_runs_the_eye_loop_and_reports_transparency(fmus, tmp_path):
    result = CliRunner().invoke(main, ["demo", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert "eye_surgery.toml: 1000 Hz" in result.output and "rel.err" in result.output
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["steps"] == 10000 and summary["error"] is None and summary["channel_passive"]
    rows = [line.split() for line in result.output.splitlines() if line[:11].strip().replace(".", "").isdigit()]
    assert len(rows) == 5                       # the Human's five multisine frequencies
    for row in rows:                            # co-simulated |Z_h| of the certified design equals eq. (7) to 0.1 %
        assert abs(float(row[2]) / float(row[3]) - 1) < 1e-3