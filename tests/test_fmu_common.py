"""What importers expect of every FMU, for all twelve components (a DevicePort, which needs its
device to step, in what needs no step: tests/test_device_port.py steps it).

Each test calls the shared check of ``orchestrator.validate`` (the same as ``telecosim
validate``) and adds its own assertions. Inputs are deterministic multisines per input.
"""

import math
import zipfile

import numpy as np
import pytest

from orchestrator.fmu import Fmu
from orchestrator.validate import fmi
from orchestrator.spec import component_names, load_spec

NAMES = component_names()
STEPPED = [name for name in NAMES if name not in fmi.NEEDS_A_DEVICE]
"""The components a test can step alone (a DevicePort needs its device: tests/test_device_port.py)."""


def test_all_twelve_components_are_covered():
    assert len(NAMES) == 12
    assert set(fmi.BAD_PARAMETERS) == set(NAMES)
    assert set(NAMES) - set(STEPPED) == {"DevicePort"}


@pytest.mark.parametrize("name", NAMES)
def test_fmpy_validation(fmus, name):
    outcome = fmi.check_fmpy_validation(fmus[name])
    assert outcome.passed, outcome.detail


@pytest.mark.parametrize("name", NAMES)
def test_fmu_layout(fmus, name):
    """binaries/linux64, sources/ (rebuildable) and modelDescription.xml; capabilities declared."""
    with zipfile.ZipFile(fmus[name]) as archive:
        files = set(archive.namelist())
        xml = archive.read("modelDescription.xml").decode()
    assert {"modelDescription.xml", f"binaries/linux64/{name}.so", "sources/build.sh",
            "sources/model.c", "sources/runtime.c"} <= files
    stateful = "true" if load_spec(name).can_get_fmu_state else "false"  # a NetworkLink: false
    for capability in ("canGetAndSetFMUstate", "canSerializeFMUstate"):
        assert f'{capability}="{stateful}"' in xml


@pytest.mark.parametrize("name", STEPPED)
def test_standalone_simulation(fmus, name):
    outcome = fmi.check_standalone(fmus[name])
    assert outcome.passed, outcome.detail
    result = outcome.data["result"]
    assert result["time"][-1] == pytest.approx(0.2)
    outputs = [v.name for v in load_spec(name).of("output") if v.type == "Real"]
    assert set(outputs) <= set(result.dtype.names)


@pytest.mark.parametrize("name", STEPPED)
def test_two_instances_do_not_interfere(fmus, name):
    outcome = fmi.check_two_instances(fmus[name])
    assert outcome.passed, outcome.detail


def test_instances_with_different_parameters(fmus):
    """Two instances with different parameters in one process keep their own values."""
    with Fmu(fmus["SpringDamper"]) as fmu:
        soft, stiff = fmu.instance("soft", {"k": 10.0, "b": 1.0}), fmu.instance("stiff", {"k": 1e4, "b": 50.0})
        for inst in (soft, stiff):
            inst.set(xdot_s=0.1)
        assert soft.get("f_e")[0] == pytest.approx(0.1)
        assert stiff.get("f_e")[0] == pytest.approx(5.0)
        soft.close()
        stiff.close()


@pytest.mark.parametrize("name", STEPPED)
def test_reset_returns_to_the_start(fmus, name):
    outcome = fmi.check_reset(fmus[name])
    assert outcome.passed, outcome.detail


@pytest.mark.parametrize("name", STEPPED)
def test_a_zero_step_changes_nothing(fmus, name):
    """fmi2DoStep with h = 0 (legal in FMI 2.0) must leave the run as it was (the trapezoidal
    blocks once committed their open point there and then integrated the last step twice)."""
    outcome = fmi.check_zero_step(fmus[name])
    assert outcome.passed, outcome.detail


@pytest.mark.parametrize("name", STEPPED)
def test_fmu_state_reproduces_the_run(fmus, name):
    """Get/set and serialise/deserialise restore everything (delay buffers included)."""
    outcome = fmi.check_fmu_state(fmus[name])
    assert outcome.passed, outcome.detail


@pytest.mark.parametrize("name", STEPPED)
def test_state_restore_after_long_run(fmus, name):
    """Restoring an early state after the internal buffers have grown (and been trimmed)
    still reproduces the continuation bit for bit."""
    outcome = fmi.check_fmu_state(fmus[name], n=3000, split=200)
    assert outcome.passed, outcome.detail


@pytest.mark.parametrize("name", NAMES)
def test_bad_parameters_and_inputs(fmus, name):
    """Every listed bad parameter and every NaN/inf input: fmi2Error and a message naming it."""
    outcome = fmi.check_bad_parameters(fmus[name])
    assert outcome.passed, outcome.detail
    inputs = [v for v in load_spec(name).of("input") if v.type == "Real"]
    assert outcome.data["checked"] == len(fmi.BAD_PARAMETERS[name]) + 3 * len(inputs)


@pytest.mark.parametrize("name", STEPPED)
def test_error_state_needs_reset(fmus, name):
    """After a refused parameter the instance stays refused until fmi2Reset, then works."""
    from fmpy.fmi1 import FMICallException

    parameters, _ = next(iter(fmi.BAD_PARAMETERS[name].values()))
    with Fmu(fmus[name]) as fmu:
        inst = fmu.instance(initialize=False)
        with pytest.raises(FMICallException):
            inst.initialize(**parameters)
        with pytest.raises(FMICallException):
            inst.step(1e-3)
        inst.reset()
        inst.initialize()
        inst.step(1e-3)
        values = inst.get(*[n for n in fmu.names("output") if fmu.variables[n].type == "Real"])
        assert all(math.isfinite(v) for v in values)
        inst.close()


@pytest.mark.parametrize("name", STEPPED)
def test_default_inputs_give_finite_outputs(fmus, name):
    with Fmu(fmus[name]) as fmu:
        inst = fmu.instance()
        rows = fmi.record(inst, fmi.input_signals(fmu, 500, 1e-3, seed=9), 1e-3)
        inst.close()
    assert np.all(np.isfinite(rows))


def _serialised_state(fmu) -> bytes:
    inst = fmu.instance("source")
    fmi.record(inst, fmi.input_signals(fmu, 20, 1e-3, seed=1), 1e-3)
    state = inst.slave.getFMUstate()
    blob = bytes(inst.slave.serializeFMUstate(state))
    inst.slave.freeFMUstate(state)
    inst.close()
    return blob


def _refused(fmu, blob: bytes) -> list[str]:
    """Deserialise ``blob`` into a fresh instance: it must fail; return the error messages."""
    from fmpy.fmi1 import FMICallException

    inst = fmu.instance("target")
    with pytest.raises(FMICallException):
        inst.slave.deSerializeFMUstate(blob)
    errors = inst.errors()
    inst.close()
    return errors


def test_corrupt_serialised_state_is_refused(fmus):
    """Length fields that point beyond the bytes (or wrap around) and truncated bytes are
    refused with a message, never read out of bounds or accepted as a state."""
    huge = (2**64 - 2**40).to_bytes(8, "little")  # p + n wraps to far before the buffer
    with Fmu(fmus["Human"]) as fmu:  # ends with its one string, csv_file: (1, "\0"), then two
        blob = _serialised_state(fmu)  # empty buffers (profile sine): (0), (0)
        tail = b"\x00" + bytes(16)
        assert blob.endswith((1).to_bytes(8, "little") + tail)
        corrupt = blob[:-len(tail) - 8] + huge + tail
        assert any("corrupt" in m for m in _refused(fmu, corrupt))
        assert any("corrupt" in m for m in _refused(fmu, blob[:-1]))
        assert blob.endswith(bytes(16))
        corrupt = blob[:-8] + (2**61).to_bytes(8, "little")  # 2**61 doubles: n * 8 wraps to 0
        assert any("corrupt" in m for m in _refused(fmu, corrupt))


def test_state_of_another_fmu_is_refused(fmus):
    with Fmu(fmus["SpringDamper"]) as fmu:
        blob = _serialised_state(fmu)
    with Fmu(fmus["MassSpringDamper"]) as fmu:
        assert any("another FMU" in m for m in _refused(fmu, blob))


def test_outputs_after_terminate_are_the_final_ones(fmus):
    """fmi2GetReal after fmi2Terminate gives the outputs at the final time, as a get before
    it does (outputs are computed lazily: not those of the point before the last step)."""
    values = []
    with Fmu(fmus["HSI"]) as fmu:
        for read_before in (True, False):
            inst = fmu.instance(f"read_before_{read_before}")
            inst.set(f_h=1.0)
            for _ in range(10):
                inst.get("x_m")
                inst.step(1e-3)
            if read_before:
                before = inst.get("x_m", "xdot_m")
            inst.slave.terminate()
            values.append(inst.get("x_m", "xdot_m"))
            inst.free()
    assert values[0] == before
    assert values[1] == before


def test_inputs_after_terminate_are_refused_with_a_message(fmus):
    from fmpy.fmi1 import FMICallException

    with Fmu(fmus["HSI"]) as fmu:
        inst = fmu.instance()
        inst.step(1e-3)
        inst.slave.terminate()
        with pytest.raises(FMICallException):
            inst.set(f_h=1.0)
        with pytest.raises(FMICallException):
            inst.derivatives(f_h=1.0)
        errors = inst.errors()
        inst.free()
    assert any("f_h" in e and "fmi2Terminate" in e for e in errors)
    assert any("fmi2SetRealInputDerivatives" in e for e in errors)


def test_string_start_values_are_escaped_in_the_c_header(tmp_path):
    """A String start value with quotes, a backslash and a newline reaches the C code intact."""
    import subprocess

    from orchestrator.spec import c_header

    text = 'say "hi" \\ there\nnext line'
    spec_file = tmp_path / "Quoted" / "spec.toml"
    spec_file.parent.mkdir()
    spec_file.write_text('[model]\nname = "Quoted"\n[[variable]]\nname = "label"\n'
                         f"causality = 'parameter'\ntype = 'String'\nstart = '''{text}'''\n")
    (tmp_path / "vr.h").write_text(c_header(load_spec(spec_file)))
    (tmp_path / "main.c").write_text('#include <stdio.h>\n#include "vr.h"\n'
                                     'static const char *S[] = START_S;\n'
                                     'int main(void) { fputs(S[0], stdout); return 0; }\n')
    subprocess.run(["gcc", "-Wall", "-Werror", "-o", str(tmp_path / "main"), str(tmp_path / "main.c")],
                   check=True, capture_output=True)
    out = subprocess.run([str(tmp_path / "main")], check=True, capture_output=True, text=True).stdout
    assert out == text


def test_the_shipped_sources_rebuild_the_binary(fmus, tmp_path):
    """sources/build.sh compiles the FMU's sources into a library exporting the FMI functions
    (without -Werror: a user's newer gcc may warn about more)."""
    import subprocess

    with zipfile.ZipFile(fmus["SpringDamper"]) as archive:
        archive.extractall(tmp_path)
    script = tmp_path / "sources" / "build.sh"
    assert "-Werror" not in script.read_text()
    subprocess.run(["sh", str(script)], check=True, capture_output=True)
    symbols = subprocess.run(["nm", "-D", "--defined-only", str(tmp_path / "sources" / "SpringDamper.so")],
                             check=True, capture_output=True, text=True).stdout
    assert " fmi2DoStep" in symbols and " fmi2Instantiate" in symbols


@pytest.mark.parametrize("name, same, other", [
    ("K_h", 200.0, 300.0),   # fmi2SetReal
    ("n_sines", 5, 6),       # fmi2SetInteger
    ("csv_file", "profile.csv", "./profile.csv"),  # fmi2SetString (the same file by another name)
])
def test_setters_run_the_setup_again_only_for_a_changed_parameter(fmus, tmp_path, monkeypatch, name, same, other):
    """Every setter marks the setup to run again when it changes a parameter's value, and only
    then (fmi2SetInteger and fmi2SetString did for any value, fmi2SetReal only for a changed
    one; no component has a Boolean parameter, fmi2SetBoolean is the same definition). Human
    reads its CSV profile in model_setup: the file rewritten between two reads in
    initialization mode shows whether the setup ran again."""
    monkeypatch.chdir(tmp_path)  # csv_file is relative to the working directory
    profile = tmp_path / "profile.csv"
    profile.write_text("t, x_d\n0, 1\n10, 1\n")
    with Fmu(fmus["Human"]) as fmu:
        inst = fmu.instance(initialize=False)
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.enterInitializationMode()
        inst.set(profile="csv", csv_file="profile.csv", K_h=200.0, n_sines=5)
        assert inst.get("x_d") == [1.0]  # the setup ran: the file is read
        profile.write_text("t, x_d\n0, 2\n10, 2\n")
        inst.set(**{name: same})
        assert inst.get("x_d") == [1.0], f"{name} set to its value ran the setup again"
        inst.set(**{name: other})
        assert inst.get("x_d") == [2.0], f"{name} changed did not run the setup again"
        inst.slave.exitInitializationMode()
        inst.close()


def test_values_stay_readable_in_the_error_state(fmus):
    """FMI 2.0 allows fmi2GetXXX in the error state (values for debugging only): the refused
    parameter can be read back, while stepping stays refused until fmi2Reset."""
    from fmpy.fmi1 import FMICallException

    with Fmu(fmus["HSI"]) as fmu:
        inst = fmu.instance(initialize=False)
        with pytest.raises(FMICallException):
            inst.initialize(m_d=-0.5, scheme="zoh")
        assert inst.get("m_d", "scheme") == [-0.5, 2]  # zoh, its second item
        with pytest.raises(FMICallException):
            inst.step(1e-3)
        inst.free()


def test_messages_reach_their_instance_whatever_was_opened_after(slave, fmus):
    """fmpy's logger proxy has one target per process: an instance opened later (here through
    orchestrator.validate) must not take the messages of an earlier one."""
    hsi = slave("HSI")
    with Fmu(fmus["SpringDamper"]) as other:
        later = other.instance()
        with pytest.raises(Exception):
            hsi.initialize(m_d=-1.0)
        later.close()
    assert any("parameter m_d" in message for message in hsi.messages), hsi.messages


@pytest.mark.parametrize("name, variable, items", [
    ("ScatteringLeft", "mode", ["generalized", "wave"]),
    ("ScatteringRight", "mode", ["generalized", "wave"]),
    ("Teleoperator", "mode", ["ideal", "pd"]),
    ("Teleoperator", "scheme", ["trapezoid", "zoh"]),
    ("HSI", "scheme", ["trapezoid", "zoh"]),
    ("Human", "profile", ["constant", "step", "ramp", "sine", "chirp_lin", "chirp_log", "multisine",
                          "multisine_grid", "csv"]),
    ("DelayChannel", "d_kind", ["none", "step", "sine", "noise"]),
])
def test_a_choice_is_an_enumeration_documented_in_the_model_description(fmu, name, variable, items):
    """Every choice from a fixed list is an FMI Enumeration: its items (values 1, 2, ..., each
    with a description) are in the modelDescription.xml, as fmpy reads it."""
    from fmpy import read_model_description

    description = read_model_description(fmu(name))
    (var,) = [v for v in description.modelVariables if v.name == variable]
    assert var.type == "Enumeration" and var.declaredType.name == f"{name}.{variable}"
    assert [i.name for i in var.declaredType.items] == items
    assert [int(i.value) for i in var.declaredType.items] == list(range(1, len(items) + 1))
    assert all(i.description for i in var.declaredType.items)
    strings = [v.name for v in description.modelVariables if v.type == "String"]
    assert strings in ([], ["csv_file"])  # Strings only for free text


def test_fmi2SetInteger_refuses_a_value_that_is_not_an_item(slave):
    from fmpy.fmi1 import FMICallException

    left = slave("ScatteringLeft")
    left.slave.setupExperiment(startTime=0.0)
    with pytest.raises(FMICallException):
        left.set(mode=3)
    assert any("parameter mode = 3 is not one of its items (1 generalized, 2 wave)" in m
               for m in left.messages), left.messages
    left.set(mode="wave")  # by name through orchestrator.fmu: the item's value
    assert left.value("mode") == 2
