"""The whole system as one FMU (orchestrator.system_fmu, `telecosim export-fmu`).

The system FMU is checked the way a user of another tool would meet it: fmpy validates it, and
two independent importers (fmpy's simulate_fmu and libcosim, a Jacobi master that does not
iterate algebraic loops) step it and get `telecosim run`'s results on every recorded signal.
They are in fact identical bit for bit (same FMUs, same plan, same compiled Newton code); the
stated acceptance is 1e-12.
"""

import os
import warnings
import zipfile

import numpy as np
import pytest
from click.testing import CliRunner

from orchestrator.cli import main
from orchestrator.config import ConfigError
from orchestrator.paths import CONFIGS_DIR
from orchestrator.simulation import simulate
from orchestrator.system import ConfigWarning, load_system
from orchestrator.system_fmu import export_fmu

EYE = CONFIGS_DIR / "eye_surgery.toml"
SECTION5 = CONFIGS_DIR / "section5.toml"
STOP = "simulation.stop=0.5"
TOLERANCE = 1e-12


@pytest.fixture(scope="module")
def eye_fmu(tmp_path_factory, fmus):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConfigWarning)
        return export_fmu(EYE, tmp_path_factory.mktemp("system") / "eye_surgery.fmu", [STOP])


def reference(*overrides, config=EYE):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConfigWarning)
        return simulate(config, [STOP, *overrides], progress=False)


def outputs(path):
    from fmpy import read_model_description

    return [v for v in read_model_description(str(path)).modelVariables if v.causality == "output"]


def assert_matches(names, columns, result):
    assert names == list(result.names)  # every recorded signal, in order
    for name, column in zip(names, columns):
        expected = result[name]
        assert len(column) == len(expected)
        assert np.max(np.abs(column - expected)) <= TOLERANCE, name
        assert np.array_equal(column, expected), name  # in fact bit for bit


@pytest.mark.slow
def test_the_system_fmu_passes_fmpy_validation_and_says_what_it_cannot(eye_fmu):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(eye_fmu)) == []
    description = read_model_description(str(eye_fmu))
    cs = description.coSimulation
    assert not cs.canHandleVariableCommunicationStepSize
    assert not cs.canGetAndSetFMUstate and not cs.canSerializeFMUstate
    assert float(description.defaultExperiment.stepSize) == 0.001  # the config's step
    assert float(description.defaultExperiment.stopTime) == 0.5
    causality = {v.name: v.causality for v in description.modelVariables}
    assert causality["channel.d"] == "input"  # the config's free input
    assert [n for n, c in causality.items() if c == "parameter"] == ["T1", "T2", "b"]
    with zipfile.ZipFile(eye_fmu) as archive:
        names = archive.namelist()
    assert "resources/system.plan" in names
    assert "resources/fmus/DelayChannel/binaries/linux64/DelayChannel.so" in names
    assert "resources/fmus/Human/resources/example_trajectory.csv" in names


def test_fmpy_simulate_fmu_reproduces_telecosim_run(eye_fmu):
    from fmpy import simulate_fmu

    result = simulate_fmu(str(eye_fmu), stop_time=0.5, output_interval=0.001)
    names = list(result.dtype.names[1:])
    assert_matches(names, [result[n] for n in names], reference())


def test_libcosim_reproduces_telecosim_run(eye_fmu):
    cosim = pytest.importorskip("libcosimpy.CosimExecution")
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    execution = cosim.CosimExecution.from_step_size(step_size=1_000_000)  # ns: 1 ms
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(eye_fmu), instance_name="eye"))
    observer = CosimObserver.create_time_series(buffer_size=1000)  # (the default holds fewer)
    execution.add_observer(observer)
    variables = outputs(eye_fmu)
    for v in variables:
        observer.start_time_series(index, v.valueReference, CosimVariableType.REAL)
    assert execution.simulate_until(target_time=500_000_000)
    columns = []
    for v in variables:
        _, steps, values = observer.time_series_real_samples(index, v.valueReference, from_step=0,
                                                              sample_count=501)
        assert steps[0] == 0 and list(steps) == list(range(len(steps)))
        columns.append(np.array(values))
    expected = reference()
    n = len(columns[0])  # libcosim's observer holds the points it has seen (500 of 501 here)
    assert n >= 500
    truncated = type("R", (), {"names": expected.names, "__getitem__": lambda s, k: expected[k][:n]})()
    assert_matches([v.name for v in variables], columns, truncated)


def test_exposed_parameters_set_every_target(eye_fmu):
    """T1 sets the channel, b both scattering blocks (the pair must share M)."""
    from fmpy import simulate_fmu

    result = simulate_fmu(str(eye_fmu), stop_time=0.5, output_interval=0.001,
                          start_values={"T1": 0.02, "b": 20.0})
    expected = reference("components.channel.T1=0.02", "components.scattering_l.b=20.0",
                         "components.scattering_r.b=20.0")
    names = list(result.dtype.names[1:])
    assert_matches(names, [result[n] for n in names], expected)
    assert not np.array_equal(result["hsi.xdot_m"], reference()["hsi.xdot_m"])


def test_a_multiple_of_the_step_is_sub_stepped_and_any_other_step_refused(eye_fmu):
    from fmpy import simulate_fmu

    result = simulate_fmu(str(eye_fmu), stop_time=0.5, step_size=0.002, output_interval=0.002)
    expected = reference()
    assert np.array_equal(result["hsi.xdot_m"], expected["hsi.xdot_m"][::2])
    messages = []
    with pytest.raises(Exception):
        simulate_fmu(str(eye_fmu), stop_time=0.5, step_size=0.0015, output_interval=0.0015,
                     logger=lambda *args: messages.append(args[-1].decode()))
    assert any("not a whole multiple of the system's step" in m for m in messages)


def test_each_instance_loads_copies_of_the_nested_libraries_and_leaves_no_files(eye_fmu, tmp_path,
                                                                                monkeypatch):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    description = read_model_description(str(eye_fmu))
    unzipped = extract(str(eye_fmu), unzipdir=str(tmp_path / "unzipped"))
    slaves = [FMU2Slave(guid=description.guid, unzipDirectory=unzipped,
                        modelIdentifier=description.coSimulation.modelIdentifier, instanceName=name)
              for name in ("one", "two")]
    for slave in slaves:
        slave.instantiate()
    assert os.listdir(tmp_path / "tmp") == []  # the copies are removed once loaded
    with open("/proc/self/maps") as maps:
        copies = {line.split()[-2] for line in maps if f"{tmp_path}/tmp/telecosim-system-" in line}
    assert len(copies) == 14  # a library image of its own for each of the 2 x 7 nested instances
    for slave in slaves:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.001)
    assert slaves[0].getReal([0, 1, 2]) == slaves[1].getReal([0, 1, 2])  # independent copies
    for slave in slaves:
        slave.terminate()
        slave.freeInstance()
    assert os.listdir(tmp_path / "tmp") == []


@pytest.mark.slow
def test_export_fmu_command_writes_the_fmu(tmp_path, fmus):
    target = tmp_path / "s5.fmu"
    result = CliRunner().invoke(main, ["export-fmu", str(SECTION5), "-o", str(target),
                                       "--set", "simulation.stop=0.1"])
    assert result.exit_code == 0, result.output
    assert target.is_file() and "wrote" in result.output
    from fmpy import simulate_fmu

    got = simulate_fmu(str(target), stop_time=0.1, output_interval=0.0005, start_values={"T1": 0.02})
    expected = reference("simulation.stop=0.1", "components.channel.T1=0.02", config=SECTION5)
    assert np.array_equal(got["scattering_l.f_m"], expected["scattering_l.f_m"])


def _write(tmp_path, extra: str):
    text = EYE.read_text().split("[export.parameters]")[0] + extra
    path = tmp_path / "eye.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("extra, message", [
    ('[export]\nsignals = []\n', "unknown key 'signals'"),
    ('[export.parameters]\nb = "scattering_l.b"\n', "sets scattering_l.b but not scattering_r.b"),
    ('[export.parameters]\nT = ["channel.T1", "hsi.m_d"]\n', "have different values"),
    ('[export.parameters]\nx = "hsi.xdot_m"\n', "is an output, not a parameter"),
    ('[export]\ninputs = ["hsi.f_h"]\n', "a connected input, not a free input"),
    ('[export]\noutputs = ["hsi.nothing"]\n', "has no variable 'nothing'"),
    ('[export.parameters]\n"hsi.xdot_m" = "channel.T1"\n', "names two variables"),
])
def test_a_bad_export_table_is_a_config_error(tmp_path, extra, message):
    with pytest.raises(ConfigError, match=message):
        load_system(_write(tmp_path, extra))


@pytest.mark.slow
def test_an_exported_parameter_the_mode_ignores_is_left_out_with_a_warning(tmp_path, fmus):
    """Issue 20.3: section5's blocks are in generalized mode, which reads b11 .. theta and not
    `b` (spec.toml; setting b = 200 in the exported FMU changed nothing). An exported `b` is
    left out of the FMU's modelDescription, and the console says so, naming it."""
    from fmpy import read_model_description

    target = tmp_path / "s5.fmu"
    table = ('export.parameters={T1 = "channel.T1", b = ["scattering_l.b", "scattering_r.b"], '
             'b11 = ["scattering_l.b11", "scattering_r.b11"]}')
    result = CliRunner().invoke(main, ["export-fmu", str(SECTION5), "-o", str(target),
                                       "--set", "simulation.stop=0.1", "--set", table])
    assert result.exit_code == 0, result.output
    assert ("warning:" in result.output and "b sets scattering_l.b, scattering_r.b, which mode = "
            "'generalized' ignores: left out of the system FMU" in result.output), result.output
    parameters = {v.name for v in read_model_description(str(target)).modelVariables
                  if v.causality == "parameter"}
    assert parameters == {"T1", "b11"}


def test_a_parameter_is_kept_when_the_mode_is_exported_too():
    """An importer that may switch the mode may need `b`: nothing is left out, no warning."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConfigWarning)
        system = load_system(SECTION5, ['export.parameters={b = ["scattering_l.b", "scattering_r.b"], '
                                        'mode = ["scattering_l.mode", "scattering_r.mode"]}'])
    assert [p.name for p in system.export.parameters] == ["b", "mode"]
