"""One way to get a System (``orchestrator.system.load_system``) and one channel for a config's
warnings: kept as data (``System.warnings``, ``Plan.warnings``, summary.json), shown once by the
top call: every command prints each as one ``warning:`` line, the Python API issues it as one
``ConfigWarning`` (issue 17, items 1 and 2)."""

import json
import re
import warnings

import pytest
from click.testing import CliRunner

from orchestrator import system as system_module
from orchestrator.cli import main
from orchestrator.config import ConfigError, load_document
from orchestrator.paths import CONFIGS_DIR
from orchestrator.plan import make_plan
from orchestrator.system import ConfigWarning, System, load_system

SECTION5 = CONFIGS_DIR / "section5.toml"
#: the warning of the config below: the channel's disturbance input d is left unconnected
UNCONNECTED = "input channel.d is not connected; its start value 0.0 is used"


@pytest.fixture
def warned(tmp_path):
    """section5 with its channel's d unconnected and unset (a warning), 0.2 s long, one check."""
    text = SECTION5.read_text()
    text = text.replace("d = 0.0                 # disturbance input (eq. 11), unconnected: none\n", "")
    text = text.replace("stop = 10.0", "stop = 0.2")
    text = text.split("# ---------------------------------------------------------------- checks")[0]
    path = tmp_path / "warned.toml"
    path.write_text(text + "\n[checks.passive]\n")
    return path


def test_the_fixture_has_exactly_one_warning(warned):
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConfigWarning)  # loading and planning show nothing
        system = load_system(warned)
        plan = make_plan(system)
    assert len(system.warnings) == 1 and UNCONNECTED in system.warnings[0]
    assert plan.warnings == []


def test_load_system_takes_a_path_a_dict_a_document_or_a_system():
    overrides = ["simulation.stop=0.5"]
    doc = load_document(SECTION5)
    data = json.loads(json.dumps(doc.data))
    from_path = load_system(SECTION5, overrides)
    from_dict = load_system(data, overrides)
    from_doc = load_system(doc, overrides)
    for system in (from_path, from_dict, from_doc):
        assert isinstance(system, System) and system.n_steps == 1000  # 0.5 s / 0.5 ms
        assert system.doc.overridden == {"simulation.stop"}
    # what it is given is not changed (simulate.load changed a Document's data and overrides)
    assert doc.data["simulation"]["stop"] == 10.0 and doc.overridden == set()
    assert data["simulation"]["stop"] == 10.0
    assert from_doc.doc is not doc
    # a Document without overrides is the system's own; a System is returned as it is
    assert load_system(doc).doc is doc
    assert load_system(from_doc) is from_doc
    again = load_system(from_doc, ["simulation.stop=0.25"])
    assert again.n_steps == 500 and from_doc.n_steps == 1000


def test_each_call_validates_once(monkeypatch):
    """compare's stability of a design validated its document three times per call (through
    experiment/stability.py); now the document once, and the kicked long run's own once."""
    from orchestrator.compare import measures

    calls = []
    validate = system_module._validate
    monkeypatch.setattr(system_module, "_validate", lambda doc: calls.append(doc) or validate(doc))
    doc = load_document(SECTION5, ["simulation.stop=0.05"])
    measures.stability(doc, {"long_run": 0.0, "near": 0.0}, "python")
    assert len(calls) == 1
    calls.clear()
    # near = 1: every loop is near the boundary, so the long run of 0.01 s is made
    stability = measures.stability(doc, {"long_run": 0.01, "near": 1.0}, "python")
    assert stability.long_run is not None and len(calls) == 2
    assert calls[0] is doc and calls[1] is not doc  # the design's config, then the kicked one


def test_the_python_api_shows_a_warning_once(warned):
    from orchestrator.simulation import simulate

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConfigWarning)
        result = simulate(warned, progress=False)
        quiet = simulate(warned, progress=False, warn=False)
    shown = [str(w.message) for w in caught if issubclass(w.category, ConfigWarning)]
    assert len(shown) == 1 and UNCONNECTED in shown[0]
    assert result.summary["warnings"] == shown == quiet.summary["warnings"]


def test_a_parameter_the_mode_ignores_is_a_warning_of_the_system():
    """Said by every command, and in summary.json (it was issued while validating and lost)."""
    table = 'export.parameters={T1 = "channel.T1", b = ["scattering_l.b", "scattering_r.b"]}'
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConfigWarning)
        system = load_system(SECTION5, [table])
    assert [p.name for p in system.export.parameters] == ["T1"]
    assert [p.name for p in system.export.left_out] == ["b"]
    assert len(system.warnings) == 1
    assert re.search(r"b sets scattering_l\.b, scattering_r\.b, which mode = 'generalized' ignores",
                     system.warnings[0])


def _once(output: str) -> None:
    lines = [line for line in output.splitlines() if UNCONNECTED in line]
    assert len(lines) == 1, output
    assert lines[0].startswith("warning: ") and "warned.toml" in lines[0]


@pytest.mark.parametrize("command", [
    ["run", "{config}", "-o", "{out}/run", "--no-plots"],
    ["run", "{config}", "--explain"],
    ["analyze", "{config}", "-o", "{out}/analyze"],
    ["optimize", "{config}", "-o", "{out}/optimize", "--set", "optimize.swarm=4",
     "--set", "optimize.iterations=2", "--set", "optimize.restarts=1"],
    ["check", "{config}", "-o", "{out}/check"],
    ["export-ssp", "{config}", "-o", "{out}/warned.ssp"],
    pytest.param(["export-fmu", "{config}", "-o", "{out}/warned.fmu"], marks=pytest.mark.slow),
    ["stability", "{config}", "-o", "{out}/stability", "--delays", "1,2", "--rates", "2000",
     "--masses", "0.5", "--no-plots"],
], ids=["run", "run --explain", "analyze", "optimize", "check", "export-ssp", "export-fmu", "stability"])
def test_every_command_prints_a_warning_once(fmus, warned, tmp_path, command):
    args = [a.format(config=warned, out=tmp_path / "out") for a in command]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    _once(result.output)
    if command[0] == "run" and "--explain" not in command:  # and summary.json keeps it
        summary = json.loads((tmp_path / "out" / "run" / "summary.json").read_text())
        assert len(summary["warnings"]) == 1 and UNCONNECTED in summary["warnings"][0]


def test_a_study_prints_its_base_configs_warning_once(warned, tmp_path, monkeypatch):
    """Shown when the study is read, before its points run (here: not at all)."""
    from orchestrator.study import execute

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(execute, "run_study", interrupted)
    study = tmp_path / "study.toml"
    study.write_text(f'[study]\nname = "w"\nbase = "{warned.name}"\n\n[[parameter]]\nname = "T"\n'
                     'path = "components.channel.T1"\nvalues = [0.0005, 0.001]\n\n'
                     '[task]\nkind = "optimize"\nclasses = ["diagonal"]\nbounds = ["nonneg"]\n')
    result = CliRunner().invoke(main, ["study", str(study), "--out", str(tmp_path / "o")])
    assert result.exit_code == 130, result.output
    _once(result.output)


def test_a_misspelt_experiment_key_is_refused_where_it_is_read(tmp_path):
    """[experiment]'s keys are declared and checked by the experiment (file, line, fix); a
    command that does not read the table checks that it is a table, and a misspelt table."""
    from orchestrator.experiment import load_experiment

    text = (CONFIGS_DIR / "eye_experiment.toml").read_text()
    assert "\nwarmup = 2.0" in text
    path = tmp_path / "eye_experiment.toml"
    path.write_text(text.replace("\nwarmup = 2.0", "\nwarmpu = 2.0"))
    line = next(n for n, text in enumerate(path.read_text().splitlines(), 1) if text.startswith("warmpu"))
    with pytest.raises(ConfigError) as info:
        load_experiment(path)
    assert str(info.value).startswith(f"{path}:{line}: [experiment.warmpu] unknown key 'warmpu'.")
    assert "Fix: use one of warmup, record" in str(info.value)
    assert load_system(path).doc.get("experiment.warmpu") == 2.0  # `run` does not read it
    with pytest.raises(ConfigError, match=r"\[experimnet\] unknown key"):
        load_system(path, ["experimnet.warmup=1.0"])
    with pytest.raises(ConfigError, match=r"\[experiment\] must be a table"):
        load_system(SECTION5, ["experiment=1.0"])
