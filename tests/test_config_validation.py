"""Every config error class: a ConfigError naming the file, the key (and line) and a fix."""

import re
import warnings
from pathlib import Path

import pytest
from click.testing import CliRunner

from orchestrator.cli import main
from orchestrator.config import ConfigError, load_document
from orchestrator.system import ConfigWarning, Interface, Port, _connections, load_system

BASE = (Path(__file__).parent / "data" / "loop.toml").read_text()


def write(tmp_path, text, name="system.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def error_of(tmp_path, text, overrides=()):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_system(path, overrides)
    err = info.value
    assert str(path) in str(err) and err.fix, str(err)
    return err


def replace(old, new, text=BASE):
    assert old in text, old
    return text.replace(old, new, 1)


def line_of(text, fragment):
    return next(n for n, line in enumerate(text.splitlines(), 1) if fragment in line)


def test_base_config_is_valid(tmp_path):
    system = load_system(write(tmp_path, BASE))
    assert list(system.components) == ["human", "hsi", "scattering_l", "channel", "scattering_r",
                                       "teleoperator", "environment"]
    assert system.n_steps == 2000 and system.warnings == []


def test_unknown_instance(tmp_path):
    text = replace('"human.f_h -> hsi.f_h"', '"hand.f_h -> hsi.f_h"')
    err = error_of(tmp_path, text)
    assert err.key == "connections[0]" and "hand" in err.message
    assert err.line == line_of(text, "hand.f_h")


def test_unknown_fmu(tmp_path):
    text = replace('fmu = "SpringDamper"', 'fmu = "SpringDampr"')
    err = error_of(tmp_path, text)
    assert err.key == "components.environment.fmu" and "SpringDampr" in err.message
    assert "SpringDamper" in err.fix
    assert err.line == line_of(text, "SpringDampr")


def test_missing_fmu_file(tmp_path):
    err = error_of(tmp_path, replace('fmu = "SpringDamper"', 'fmu = "nowhere/Env.fmu"'))
    assert err.key == "components.environment.fmu" and "not found" in err.message


def test_unknown_port(tmp_path):
    text = replace('"hsi.x_m -> human.x_m"', '"hsi.position -> human.x_m"')
    err = error_of(tmp_path, text)
    assert err.key == "connections[1]" and "position" in err.message and "x_m" in err.fix


def test_output_to_output(tmp_path):
    err = error_of(tmp_path, replace('"hsi.x_m -> human.x_m"', '"hsi.x_m -> human.f_h"'))
    assert err.key == "connections[1]" and "output to an output" in err.message


def test_input_to_input(tmp_path):
    err = error_of(tmp_path, replace('"hsi.x_m -> human.x_m"', '"hsi.f_h -> human.x_m"'))
    assert err.key == "connections[1]" and "input to an input" in err.message


def test_input_to_output_names_the_reversed_connection(tmp_path):
    err = error_of(tmp_path, replace('"hsi.x_m -> human.x_m"', '"human.x_m -> hsi.x_m"'))
    assert err.key == "connections[1]" and "hsi.x_m -> human.x_m" in err.fix


def test_unit_mismatch(tmp_path):
    text = replace('"hsi.x_m -> human.x_m"', '"hsi.x_m -> human.xdot_m"')
    text = replace('"hsi.xdot_m -> human.xdot_m"', '"hsi.xdot_m -> human.x_m"', text)
    err = error_of(tmp_path, text)
    assert err.key == "connections[1]" and "unit mismatch" in err.message and "m/s" in err.message


def test_type_mismatch(tmp_path):
    """No shipped FMU has a non-Real port: check the rule on a made-up interface."""
    doc = load_document(write(tmp_path, 'connections = ["a.n -> b.x"]\n'))

    class Fake:
        def __init__(self, ports):
            self.interface = Interface("Fake", {p.name: p for p in ports})

    components = {"a": Fake([Port("n", "Integer", "output", None, 0, 0)]),
                  "b": Fake([Port("x", "Real", "input", None, 0, 0.0)])}
    with pytest.raises(ConfigError) as info:
        _connections(doc, components)
    assert info.value.key == "connections[0]" and "type mismatch" in info.value.message


def test_two_sources_for_one_input(tmp_path):
    text = replace('"scattering_l.f_m -> hsi.f_m",', '"scattering_l.f_m -> hsi.f_m",\n  "human.f_h -> hsi.f_m",')
    err = error_of(tmp_path, text)
    assert err.key == "connections[5]" and "two sources" in err.message
    assert "connections[4]" in err.message


def test_unconnected_input_warns_and_uses_the_start_value(tmp_path):
    """The warning is data (System.warnings): loading shows nothing, a top call shows it."""
    text = replace('  "hsi.x_m -> human.x_m",\n', "")
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConfigWarning)
        system = load_system(write(tmp_path, text))
    assert len(system.warnings) == 1
    assert re.search(r"human\.x_m is not connected; its start value 0\.0", system.warnings[0])


def test_explicit_start_value_silences_the_warning(tmp_path):
    system = load_system(write(tmp_path, BASE))   # channel.d is unconnected but set (d = 0.0)
    assert system.warnings == []


@pytest.mark.parametrize("key, value, words", [
    ("simulation.step", "0.0", "> 0"),
    ("simulation.step", "-0.001", "> 0"),
    ("simulation.stop", "0.0", "later than start"),
    ("simulation.stop", "2.0005", "whole number of steps"),
    ("simulation.start", "nan", "finite"),
    ("simulation.method", '"newton"', "unknown method"),
    ("simulation.loop_max_iterations", "0", ">= 1"),
    ("simulation.loop_max_iterations", "1e30", "<= 10000"),   # an int64 in C: it wrapped
    ("simulation.divergence_bound", "0.0", "> 0"),
    ("components.environment.k", "inf", "finite"),
    ("components.environment.k", '"stiff"', "must be a number"),
    ("components.human.csv_file", "3", "must be a string"),
    ("components.human.profile", "true", "profile of Human must be one of constant, step"),
    ("components.human.n_sines", "2.5", "must be an integer"),
    ("components.environment.stiffness", "1.0", "not a variable"),
    ("components.environment.f_e", "1.0", "an output"),
])
def test_bad_numbers_and_parameters(tmp_path, key, value, words):
    err = error_of(tmp_path, BASE, [f"{key}={value}"])
    assert err.key == key and words in err.message, str(err)


def test_non_finite_parameter_in_the_file_names_the_line(tmp_path):
    text = replace("k = 500.0", "k = nan")
    err = error_of(tmp_path, text)
    assert err.key == "components.environment.k" and err.line == line_of(text, "k = nan")


def test_unknown_simulation_key(tmp_path):
    err = error_of(tmp_path, replace("step = 0.001", "step = 0.001\nstpo = 3"))
    assert err.key == "simulation.stpo" and "step" in err.fix


@pytest.mark.parametrize("text, key", [
    ("[simulaton]\nstop = 1.0\n", "simulaton"),
    ("[record]\nsignal = [\"hsi.xdot_m\"]\n", "record.signal"),
    ("[output]\ndri = \"out/x\"\n", "output.dri"),
])
def test_misspelt_keys_are_errors_not_ignored(tmp_path, text, key):
    err = error_of(tmp_path, BASE + "\n" + text)
    assert err.key == key and "unknown key" in err.message
    assert err.line == line_of(BASE + "\n" + text, key.split(".")[-1])


def test_a_study_file_given_as_system_config_says_so(tmp_path):
    err = error_of(tmp_path, '[study]\nbase = "base.toml"\n[[parameter]]\nname = "k"\n')
    assert err.key == "study" and "study file" in err.message and "telecosim study" in err.fix


def test_misspelt_analysis_keys_are_errors(tmp_path):
    from orchestrator.case import load_case

    for text, key in (("[grid]\nnn = 10\n", "grid.nn"),
                      ("[environment_family]\nparameter = \"k\"\nsprd = 0.1\n",
                       "environment_family.sprd")):
        doc = load_document(write(tmp_path, BASE + "\n" + text))
        with pytest.raises(ConfigError, match="unknown key") as info:
            load_case(doc)
        assert info.value.key == key


@pytest.mark.parametrize("command", ["run", "analyze", "optimize"])
@pytest.mark.parametrize("text, key", [
    ("[optimise]\nclass = \"full\"\n", "optimise"),
    ("[simulation.extra]\n", "simulation.extra"),
    ("[optimize]\nsead = 1\n", "optimize.sead"),
])
def test_every_command_rejects_what_run_rejects(tmp_path, command, text, key):
    """One validation serves run, analyze and optimize: the same one-line error, with the
    line, for a misspelt section or key (analyze and optimize used to skip what they do not
    read)."""
    path = write(tmp_path, BASE + "\n" + text)
    result = CliRunner().invoke(main, [command, str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "Traceback" not in result.output
    line = line_of(BASE + "\n" + text, key.split(".")[-1])
    assert f"{path}:{line}: [{key}] unknown key" in result.output


def test_analysis_refuses_a_teleoperator_mode_it_does_not_know(tmp_path):
    from orchestrator.case import load_case

    doc = load_document(write(tmp_path, BASE), ['components.teleoperator.mode="telepathic"'])
    with pytest.raises(ConfigError, match="mode of Teleoperator must be one of ideal, pd, got 'telepathic'") as info:
        load_case(doc)
    assert info.value.key == "components.teleoperator.mode"


@pytest.mark.parametrize("key, value, items", [
    ("scattering_l.mode", '"sideways"', "generalized, wave"),
    ("hsi.scheme", '"euler"', "trapezoid, zoh"),
    ("human.profile", '"square"', "constant, step, ramp, sine, chirp_lin, chirp_log, multisine, "
                                  "multisine_grid, csv"),
    ("channel.d_kind", '"gust"', "none, step, sine, noise"),
    ("teleoperator.scheme", "7", "trapezoid, zoh"),
])
def test_a_choice_is_one_of_its_items_by_name(tmp_path, key, value, items):
    """A choice is an Enumeration: the config gives the item's name (or its value); any other
    is refused with the list, from the component's spec, in the one format of every declared
    constraint (orchestrator.spec.violation)."""
    err = error_of(tmp_path, BASE, [f"components.{key}={value}"])
    assert err.key == f"components.{key}" and f"{key.split('.')[1]} of " in err.message
    assert f"must be one of {items}, got {value.replace(chr(34), chr(39))}." in err.message
    assert err.fix.startswith("use one of " + ", ".join(f'"{i}"' for i in items.split(", ")))


def test_choices_given_by_name_are_their_items_values(tmp_path):
    system = load_system(write(tmp_path, BASE), ['components.hsi.scheme="zoh"', "components.teleoperator.mode=2"])
    assert system.components["hsi"].values["scheme"] == 2  # zoh, the second item
    assert system.components["teleoperator"].choice("mode") == "pd"
    assert system.components["scattering_l"].choice("mode") == "generalized"


def test_scattering_pair_must_share_M(tmp_path):
    text = BASE.replace("b11 = 76.51", "b11 = 75.0", 2).replace("b11 = 75.0", "b11 = 76.51", 1)
    err = error_of(tmp_path, text)
    assert err.key == "components.scattering_r.b11" and "share M" in err.message
    err = error_of(tmp_path, BASE, ['components.scattering_r.mode="wave"'])
    assert err.key == "components.scattering_r.mode"


def test_unknown_record_signal(tmp_path):
    err = error_of(tmp_path, BASE + '\n[record]\nsignals = ["hsi.xdot_m", "hsi.speed"]\n')
    assert err.key == "record.signals" and "speed" in err.message


def test_cli_prints_the_error_without_traceback(tmp_path):
    path = write(tmp_path, replace('fmu = "SpringDamper"', 'fmu = "SpringDampr"'))
    result = CliRunner().invoke(main, ["run", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert "[components.environment.fmu]" in result.output and "Traceback" not in result.output
    assert re.search(rf"{re.escape(str(path))}:\d+:", result.output)
    assert not (tmp_path / "out").exists()


def test_override_error_has_no_line(tmp_path):
    err = error_of(tmp_path, BASE, ["components.environment.k=-inf"])
    assert err.line is None and err.key == "components.environment.k"


def test_the_line_of_a_table_whose_header_has_a_comment(tmp_path):
    """`[components.scattering_l] # Table 1` (as in configs/section5.toml) is found too."""
    text = replace("[components.environment]", "[components.environment]   # the wall")
    doc = load_document(write(tmp_path, text))
    assert doc.line_of("components.environment") == line_of(text, "[components.environment]")


def test_an_os_error_names_its_file_and_a_fix(tmp_path):
    """A file that cannot be written (analysis.json is a directory) used to print only
    "[Errno 21] ..."."""
    out = tmp_path / "out"
    (out / "analysis.json").mkdir(parents=True)
    result = CliRunner().invoke(main, ["analyze", str(write(tmp_path, BASE)), "--out", str(out)])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert f"error: {out / 'analysis.json'}: Is a directory. Fix: " in result.output


@pytest.mark.parametrize("command", ["run", "analyze", "export-ssp", "export-fmu", "check"])
@pytest.mark.parametrize("text, key, fragment", [
    ("[checks.s]\nKIND = \"stable\"\n", "checks.s", "[checks.s]"),  # has no kind
    ("[checks.s]\nkin = \"stable\"\n", "checks.s", "[checks.s]"),
    ("[checks.stable]\n\"limitß\" = 1.0\n", "checks.stable.limitß", "[checks.stable]"),  # (a quoted key: its table's line)
    ("[checks.b]\nkind = \"bounded\"\nSIGNAL = \"hsi.xdot_m\"\nmax = 1.0\n", "checks.b.SIGNAL", "SIGNAL"),
    ("[checks.s]\nkind = \"STABLE\"\n", "checks.s.kind", "kind ="),
    ("[checks.s]\nkind = \"stable\"\nmethod = \"\"\n", "checks.s.method", "method ="),
    ("[optimize]\nclass = \" symmetric\"\n", "optimize.class", "class ="),
    ("[grid]\nkind = \"LOG\"\n", "grid.kind", "kind ="),
])
def test_a_config_is_checked_whole_by_every_command(tmp_path, command, text, key, fragment):
    """`run` (and export-ssp, export-fmu) took a config whose [checks] had a misspelt or
    non-ASCII key or a bad value, and `run` and `check` one whose [optimize] or [grid] held a
    bad choice: every command that loads a config validates every table of it as written, with
    the error `check` gives."""
    path = write(tmp_path, BASE + "\n" + text)
    out = ["--out", str(tmp_path / "out")] if command in ("run", "analyze", "check") else \
        ["-o", str(tmp_path / ("x.ssp" if command == "export-ssp" else "x.fmu"))]
    result = CliRunner().invoke(main, [command, str(path)] + out)
    assert result.exit_code == 2 and "Traceback" not in result.output, result.output
    assert f"{path}:{line_of(BASE + chr(10) + text, fragment)}: [{key}]" in result.output, result.output
    assert not (tmp_path / "out" / "results.csv").exists() and not list(tmp_path.glob("x.*"))


def test_a_check_the_overrides_make_inapplicable_does_not_stop_a_run(fmus, tmp_path):
    """What a check needs of the system (here: the Human's excitation of a transparency check)
    is `check`'s to validate: `run --set components.human.profile="step"` runs; `check` says why
    its transparency check cannot be evaluated."""
    from orchestrator.paths import CONFIGS_DIR

    override = ["--set", 'components.human.profile="step"', "--set", "simulation.stop=0.01"]
    config = str(CONFIGS_DIR / "eye_surgery.toml")
    result = CliRunner().invoke(main, ["run", config, "--out", str(tmp_path / "run")] + override)
    assert result.exit_code == 0, result.output
    result = CliRunner().invoke(main, ["check", config, "--out", str(tmp_path / "check")] + override)
    assert result.exit_code == 2 and "[checks.transparency] the frequencies come from the Human" in result.output
