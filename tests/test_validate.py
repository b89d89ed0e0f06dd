"""`telecosim validate` and orchestrator.validate.run_validation: the table, the exit status,
and robustness (a broken or wrong FMU is a FAIL row, never a traceback)."""

import zipfile

import pytest
from click.testing import CliRunner

from orchestrator import build as build_module
from orchestrator.validate import behaviour, runner
from orchestrator.cli import main

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

GENERIC = ["fmpy validation", "standalone simulation", "two instances", "fmi2Reset", "zero step", "FMU state",
           "bad parameters"]


def test_run_validation_passes_for_a_good_fmu(fmu):
    fmu("SpringDamper")
    rows = runner.run_validation(["SpringDamper"], build=False)
    assert [r.check for r in rows][:len(GENERIC)] == GENERIC
    assert {"impedance, input derivatives", "Tustin reference", "discrete passivity"} <= {r.check for r in rows}
    assert all(r.passed for r in rows), [runner.format_row(r) for r in rows if not r.passed]


def test_every_component_has_passing_behaviour_checks(fmus):
    """validate checks each of the twelve components' behaviour, not only the generic FMI part
    (the DevicePort's against device-sim, in a thread)."""
    assert len(fmus) == 12
    for name in fmus:
        checks = behaviour.behaviour_checks(name, fmus)
        assert checks, name
        for label, thunk in checks:
            outcome = thunk()
            assert outcome.passed, f"{name} {label}: {outcome.detail}"


def _broken_copy(source, target):
    """The FMU with its shared library replaced by garbage bytes."""
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(target, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename.endswith(".so"):
                data = b"not a shared library"
            dst.writestr(item, data)
    return target


def test_broken_fmu_gives_fail_rows_not_a_traceback(fmu, tmp_path, monkeypatch):
    broken = _broken_copy(fmu("SpringDamper"), tmp_path / "SpringDamper.fmu")
    monkeypatch.setattr(build_module, "fmu_path", lambda name: broken)
    rows = runner.run_validation(["SpringDamper"], build=False)
    by_check = {r.check: r for r in rows}
    assert by_check["fmpy validation"].passed  # the XML itself is fine
    assert not by_check["standalone simulation"].passed
    assert not by_check["FMU state"].passed
    assert all(r.detail for r in rows)


def test_wrong_behaviour_is_detected(fmu, monkeypatch):
    """A MassSpringDamper posing as SpringDamper fails the impedance check (the checks have teeth)."""
    impostor = fmu("MassSpringDamper")
    monkeypatch.setattr(build_module, "fmu_path", lambda name: impostor)
    rows = {r.check: r for r in runner.run_validation(["SpringDamper"], build=False)}
    assert not rows["impedance, input derivatives"].passed
    assert "misses" in rows["impedance, input derivatives"].detail


def test_missing_fmu_is_a_fail_row(tmp_path, monkeypatch):
    monkeypatch.setattr(build_module, "fmu_path", lambda name: tmp_path / f"{name}.fmu")
    rows = runner.run_validation(["Teleoperator"], build=False)
    assert len(rows) == 1 and not rows[0].passed and "telecosim build" in rows[0].detail


def test_cli_table_and_exit_status(fmu):
    fmu("ScatteringLeft"), fmu("ScatteringRight")
    result = CliRunner().invoke(main, ["validate", "ScatteringLeft", "ScatteringRight"])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0].split()[:3] == ["component", "check", "result"]
    assert any("right after left = identity" in line and "PASS" in line for line in lines)
    assert lines[-1].endswith("0 failed")


def test_cli_exit_status_1_on_failure(fmu, tmp_path, monkeypatch):
    broken = _broken_copy(fmu("SpringDamper"), tmp_path / "SpringDamper.fmu")
    monkeypatch.setattr(build_module, "fmu_path", lambda name: broken)
    result = CliRunner().invoke(main, ["validate", "--no-build", "SpringDamper"])
    assert result.exit_code == 1
    assert "FAIL" in result.output and "Traceback" not in result.output


def test_cli_unknown_component():
    result = CliRunner().invoke(main, ["validate", "Flux"])
    assert result.exit_code == 2
    assert "unknown component" in result.output and "SpringDamper" in result.output
