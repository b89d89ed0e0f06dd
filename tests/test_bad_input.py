"""Bad input found by trying telecosim as a new user would: each used to end in a traceback (or
an exit 0 with a wrong answer); now a one-line error naming the file (and key), with a fix, and
exit status 2. And every clean error of the package carries a fix and names its source."""

import ast
from pathlib import Path

import pytest
from click.testing import CliRunner

from orchestrator.cli import main
from orchestrator.paths import CONFIGS_DIR

ROOT = Path(__file__).resolve().parent.parent
LOOP = Path(__file__).parent / "data" / "loop.toml"
MSD = CONFIGS_DIR / "msd.toml"
EYE = CONFIGS_DIR / "eye_surgery.toml"


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def assert_clean(result, *words, status=2):
    assert result.exit_code == status, result.output
    assert "Traceback" not in result.output and "Fix: " in result.output, result.output
    lines = [line for line in result.output.splitlines() if line.startswith("error: ")]
    assert len(lines) == 1, result.output
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def test_a_config_that_is_not_utf8(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes("# Kalibrierung für den Arm\n[simulation]\n".encode("latin-1"))
    assert_clean(invoke("run", path, "--out", tmp_path / "out"), f"{path}:1:", "not UTF-8")


@pytest.mark.parametrize("command", ["run", "analyze", "study"])
def test_an_fmu_given_as_the_config(fmu, tmp_path, command):
    assert_clean(invoke(command, fmu("HSI")), "is a zip archive", 'fmu = "HSI.fmu"')


def test_a_system_without_connections_runs(fmus, tmp_path):
    """connections = [] used to end in a matplotlib ValueError after the results were written."""
    result = invoke("run", MSD, "--out", tmp_path, "--set", "connections=[]",
                    "--set", "simulation.stop=0.1")
    assert result.exit_code == 0 and "Traceback" not in result.output, result.output
    assert (tmp_path / "results.csv").is_file() and (tmp_path / "summary.json").is_file()


def test_results_csv_that_is_a_directory_is_refused_before_the_run(fmus, tmp_path):
    """It used to be found only when writing: the run was lost ("[Errno 21]")."""
    (tmp_path / "results.csv").mkdir()
    line = assert_clean(invoke("run", MSD, "--out", tmp_path), "results.csv is a directory",
                        str(MSD))
    assert "steps of" not in line


@pytest.mark.parametrize("command, override, key", [
    ("analyze", 'environment_family.parameter=["m"]', "environment_family.parameter"),
    ("analyze", "components.human.K_h=-1e308", "components.human.K_h"),   # LinAlgError
    ("analyze", "components.human.K_h=1e308", "components.human"),        # LinAlgError
    ("optimize", "optimize.b_max=1e308", "optimize.b_max"),               # ScatteringError
    ("optimize", "components.channel.T1=1e308", "components.channel.T1"),  # TypeError
    ("analyze", "components.channel.T1=1e308", "components.channel.T1"),  # exit 0, J = NaN
])
def test_extreme_values_are_refused_with_the_key(tmp_path, command, override, key):
    assert_clean(invoke(command, EYE if "family" in override else MSD, "--out", tmp_path / "out",
                        "--set", override), f"[{key}]")
    assert not (tmp_path / "out" / "analysis.json").exists()


def _calls(name):
    """``(file, line, call)`` of every call of ``.name(...)`` or ``name(...)`` in the package."""
    for path in sorted((ROOT / "orchestrator").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call):
                f = node.func
                called = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
                if called == name:
                    yield f"{path.relative_to(ROOT)}:{node.lineno}", node


@pytest.mark.slow
def test_every_config_error_has_a_fix_and_names_its_source():
    """About 1 in 13 clean errors had no "Fix:" and 1 in 27 named no file: every ConfigError
    is built with a file (or the command-line source, "--set", "--engine") and a fix, and so is
    every Document.error (which adds the document's file)."""
    missing = []
    for where, call in _calls("ConfigError"):
        keywords = {k.arg for k in call.keywords}
        if len(call.args) < 5 and "fix" not in keywords:
            missing.append(f"{where}: no fix")
        if len(call.args) < 2 and "path" not in keywords:
            missing.append(f"{where}: no file")
    for where, call in _calls("error"):
        if isinstance(call.func, ast.Attribute) and len(call.args) < 3 and not call.keywords:
            missing.append(f"{where}: .error(...) without a fix")
    assert not missing, "\n".join(missing)


def _study(tmp_path, plot: str) -> Path:
    """A two-point study of the msd config with one ``[[plot]]`` (``plot``: its keys)."""
    path = tmp_path / "study.toml"
    path.write_text(f'[study]\nbase = "{MSD.as_posix()}"\n[[parameter]]\nname = "k"\n'
                    'path = "components.environment.k"\nvalues = [1000.0, 2000.0]\n'
                    f'[task]\nkind = "evaluate_cost"\n[[plot]]\n{plot}\n')
    return path


@pytest.mark.parametrize("plot, key", [
    ('kind = "line"\nx = "k"\ny = "@pd.io.common.os.system(\'touch {marker}\')"', "plot[0].y"),
    ('kind = "line"\nx = "k"\ny = ["J", "__import__(\'os\').system(\'touch {marker}\')"]', "plot[0].y"),
    ('x = "k"\ny = "k"\nvalue = "J.__class__.__mro__"', "plot[0].value"),
    ('kind = "line"\nx = "k"\ny = "J"\nwhere = "@pd.io.common.os.system(\'touch {marker}\') == 0"',
     "plot[0].where"),
    ('kind = "line"\nx = "k"\ny = "J"\nwhere = "k == k.__class__"', "plot[0].where"),
    ('kind = "line"\nx = "k"\ny = "(lambda: 1)()"', "plot[0].y"),
])
def test_a_plot_expression_is_data_refused_when_the_study_is_read(tmp_path, plot, key):
    """``y``/``value`` went to DataFrame.eval and ``where`` to DataFrame.query: ``@pd.io.common.
    os.system(...)`` ran a shell command. Now anything but columns, numbers, operators and a few
    functions is a one-line error at the plot's key, before any point is computed."""
    marker = tmp_path / "ran"
    study = _study(tmp_path, plot.replace("{marker}", marker.as_posix()))
    assert_clean(invoke("study", study, "--out", tmp_path / "out", "--workers", "1"), f"[{key}]")
    assert not marker.exists() and not (tmp_path / "out" / "results.sqlite").exists()


@pytest.mark.slow
def test_run_replaces_no_results_it_did_not_write(fmus, tmp_path):
    """`run --out DIR` overwrote a results.csv/summary.json the user had there in silence.
    Now it refuses before the run (naming the file and --force); its own files (vouched for by
    the marker it writes, and unchanged since) it replaces, and --force replaces anything."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text('{"mine": true}\n')
    line = assert_clean(invoke("run", MSD, "--out", out, "--set", "simulation.stop=0.01"),
                        "summary.json", "--force")
    assert "steps of" not in line and (out / "summary.json").read_text() == '{"mine": true}\n'
    assert not (out / "results.csv").exists()
    result = invoke("run", MSD, "--out", out, "--set", "simulation.stop=0.01", "--force")
    assert result.exit_code == 0, result.output
    assert invoke("run", MSD, "--out", out, "--set", "simulation.stop=0.02").exit_code == 0  # its own
    (out / "results.csv").write_text("time,x\n0,1\n")   # edited by the user since
    assert_clean(invoke("run", MSD, "--out", out, "--set", "simulation.stop=0.01"), "results.csv")
    assert (out / "results.csv").read_text() == "time,x\n0,1\n"


@pytest.mark.parametrize("text", [
    "x = " + "[" * 100_000 + "]" * 100_000 + "\n",
    "x = " + "{a = " * 100_000 + "1" + "}" * 100_000 + "\n",
    "x = " + "[" * 150 + "]" * 150 + "\n",      # parses, but deeper than a config is
])
@pytest.mark.parametrize("command", ["run", "study", "check"])
def test_a_toml_nested_too_deep_is_a_clean_error(tmp_path, text, command):
    """A TOML nested 100,000 deep ended in a RecursionError traceback (tomllib, then deepcopy)."""
    path = tmp_path / "deep.toml"
    path.write_text(text)
    result = invoke(command, path, "--out", tmp_path / "out")
    if command == "check":  # the config's error is reported for it, in the table
        assert result.exit_code == 2 and "Traceback" not in result.output, result.output
        assert "CONFIG ERROR" in result.output and "nested" in result.output
        return
    assert_clean(result, str(path), "nested")


def test_an_override_nested_too_deep_is_a_clean_error(tmp_path):
    result = invoke("run", MSD, "--out", tmp_path, "--set", "simulation.stop=" + "[" * 100_000)
    assert_clean(result, "--set", "nested")


@pytest.mark.slow
@pytest.mark.parametrize("command, suffix", [("export-ssp", ".ssp"), ("export-fmu", ".fmu")])
def test_an_export_replaces_no_file_it_did_not_write(fmus, tmp_path, monkeypatch, command, suffix):
    """`export-ssp CONFIG` / `export-fmu CONFIG` without -o wrote CONFIG.ssp / CONFIG.fmu here,
    replacing a file of that name whatever it was. Now only an export of telecosim (its
    annotation, its system plan) is replaced without --force."""
    monkeypatch.chdir(tmp_path)
    mine = Path("msd" + suffix)
    mine.write_bytes(b"my own archive")
    result = invoke(command, MSD)
    assert_clean(result, str(mine), "--force")
    assert mine.read_bytes() == b"my own archive"
    assert invoke(command, MSD, "--force").exit_code == 0
    assert invoke(command, MSD).exit_code == 0            # its own export: replaced


@pytest.mark.slow
@pytest.mark.parametrize("command, suffix", [("export-ssp", ".ssp"), ("export-fmu", ".fmu")])
def test_an_export_does_not_write_through_a_planted_link(fmus, tmp_path, command, suffix):
    """The export writes TARGET.part, then renames it: a symbolic link planted at TARGET.part
    had the archive written into its target."""
    victim = tmp_path / "precious.txt"
    victim.write_text("keep me\n")
    target = tmp_path / ("x" + suffix)
    (tmp_path / ("x" + suffix + ".part")).symlink_to(victim)
    assert invoke(command, MSD, "-o", target).exit_code == 0
    assert victim.read_text() == "keep me\n" and target.is_file() and not target.is_symlink()
