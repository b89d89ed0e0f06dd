"""`[checks]` and `telecosim check`: each kind passes and fails against an expectation found
independently of the checks (the paper, the docs, a closed form, the raw traces), the golden
diagnosis, the JUnit report against the common schema, exit codes, located config errors, Dask
against serial, and the shipped configs' checks."""

import json
import re
import shutil
import tomllib
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from orchestrator.analysis.sampled import sampled_loop
from orchestrator.checks import parse_checks, run_checks
from orchestrator.checks.definition import is_study
from orchestrator.cli import main
from orchestrator.config import ConfigError, load_document
from orchestrator.paths import CONFIGS_DIR
from orchestrator.system import load_system

DATA = Path(__file__).parent / "data"
#: Everything from this line on is a shipped config's checks (removed to write the tests' own).
CHECKS_MARK = "\n# ---------------------------------------------------------------- checks"
#: Table 1's B with the eq. (4) rotation for the spring-damper (-80.36 deg), in both blocks.
TABLE1 = [f"components.{side}.{key}={value}" for side in ("scattering_l", "scattering_r")
          for key, value in (("mode", '"generalized"'), ("b11", 76.51), ("b12", -2.8),
                             ("b21", -2.8), ("b22", 4.28), ("theta", -1.4025422086044537))]
BOTH_DELAYS = '["components.channel.T1", "components.channel.T2"]'


def config(tmp_path, name, checks, replace=(), stem=None) -> Path:
    """A shipped config without its own checks, with ``checks`` appended, written to tmp_path."""
    text = (CONFIGS_DIR / name).read_text().split(CHECKS_MARK)[0]
    for old, new in replace:
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / f"{stem or Path(name).stem}.toml"
    path.write_text(text + "\n" + checks)
    return path


def run(tmp_path, *paths, **options):
    return run_checks(list(paths), out=tmp_path / "out", **options)


def by_name(report) -> dict:
    return {r.name: r for r in report.results}


def toml_list(items) -> str:
    return "[" + ", ".join(json.dumps(i) for i in items) + "]"


# ---------------------------------------------------------------- stable

def test_stable_passes_for_the_eye_loop_and_fails_with_table1_B(tmp_path):
    path = config(tmp_path, "eye_surgery.toml", f"""
[checks.stable]
[checks.table1]
kind = "stable"
set = {toml_list(TABLE1)}
""")
    results = by_name(run(tmp_path, path))
    assert results["stable"].status == "pass"
    # orchestrator.analysis.sampled on the physical device: the config's [checks.stable] comment
    assert results["stable"].value == pytest.approx(0.993247, abs=5e-6)
    table1 = results["table1"]  # Table 1's M on the eye (the physical device): its sampled loop's
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rho = sampled_loop(load_system(CONFIGS_DIR / "eye_surgery.toml", TABLE1)).spectral_radius()
    assert rho > 1.3  # (1.34065 on the idealised device)
    assert table1.status == "fail" and table1.value == pytest.approx(rho, rel=1e-12)
    assert f"rho = {rho:.6g}" in table1.message and "rho < 1" in table1.message


def test_stable_over_delays_finds_where_direct_force_reflection_goes_unstable(tmp_path):
    path = config(tmp_path, "variants/section5_direct.toml", f"""
[checks.any_delay]
kind = "stable"
over = {{paths = {BOTH_DELAYS}, values = [0.0005, 0.01, 0.02]}}

[checks.unstable_at_20ms]
kind = "stable"
expect = "unstable"
set = ["components.channel.T1=0.02", "components.channel.T2=0.02"]

[checks.unstable_at_config]
kind = "stable"
expect = "unstable"
""")
    results = by_name(run(tmp_path, path))
    sweep = results["any_delay"]
    assert sweep.status == "fail" and sweep.where == "T1 = 0.02"
    assert sweep.value == pytest.approx(1.0031, abs=1e-4)             # 20 ms each way
    assert [p["status"] for p in sweep.points] == ["pass", "pass", "fail"]
    assert results["unstable_at_20ms"].status == "pass"
    assert results["unstable_at_config"].status == "fail"              # 0.5 ms: stable
    store = tmp_path / "out" / "section5_direct" / "any_delay" / "results.sqlite"
    assert store.is_file()                                              # the axis ran as a study


def test_stable_is_undecided_where_rho_is_closer_to_1_than_its_rounding(tmp_path):
    """section5 at 0.5 ms: 1 - rho = 9.6e-12 at 100 ms each way, below the eigenvalues' error."""
    path = config(tmp_path, "section5.toml", """
[checks.at_100ms]
kind = "stable"
set = ["components.channel.T1=0.1", "components.channel.T2=0.1"]
""")
    result = by_name(run(tmp_path, path))["at_100ms"]
    assert result.status == "fail" and result.value < 1.0
    assert any("undecided" in note for note in result.notes)


def test_stable_falls_back_to_a_long_run_for_a_users_fmu(tmp_path, fmu):
    shutil.copy(fmu("HSI"), tmp_path / "my_hsi.fmu")
    own = ('fmu = "HSI"', 'fmu = "my_hsi.fmu"')
    stable = config(tmp_path, "eye_surgery.toml", "[checks.stable]\nrun_for = 20.0\n", [own])
    diverging = config(tmp_path, "variants/section5_eye.toml", "[checks.stable]\nrun_for = 5.0\n",
                       [own], stem="eye_own")
    results = run(tmp_path, stable, diverging).results
    assert [r.status for r in results] == ["pass", "fail"]
    assert "no sampled loop" in results[0].notes[0] and "my_hsi.fmu" in results[0].notes[0]
    assert results[0].limit == "growth <= 2" and results[0].value < 1.5
    assert results[1].value == np.inf                                   # diverges within 0.25 s
    assert any("diverged" in note for note in results[1].notes)


# ---------------------------------------------------------------- passive

def test_passive_holds_for_a_wave_loop_and_fails_with_channel_jitter(tmp_path):
    from orchestrator.simulation import simulate

    jitter = ["components.human.frequency=100.0", "components.channel.jitter1=0.003",
              "components.channel.jitter2=0.003", "simulation.stop=2.0"]
    path = config(tmp_path, "variants/section5_wave.toml", f"""
[checks.passive]
[checks.jitter]
kind = "passive"
set = {toml_list(jitter)}
""")
    results = by_name(run(tmp_path, path))
    assert results["passive"].status == "pass" and results["passive"].value == 0.0
    failed = results["jitter"]
    expected = simulate(CONFIGS_DIR / "variants/section5_wave.toml", jitter,
                        progress=False).summary["energy_J"]["channel"]["min"]
    assert failed.status == "fail" and failed.value < -1e-3
    assert failed.value == pytest.approx(expected, rel=1e-12)
    assert (tmp_path / "out" / "section5_wave" / "jitter" / "results.csv").is_file()


# ---------------------------------------------------------------- transparency

def lossless_line_error(b, T, w):
    """|Z_h - Z_e|/|Z_e| of wave variables, Z_h = b (Z_e + b tanh(sT/2)) / (b + Z_e tanh(sT/2))
    (docs/conventions.md), for Z_e = 500/s + 20."""
    s = 1j * np.asarray(w)
    Ze, t = 500 / s + 20, np.tanh(s * T / 2)
    return np.abs(b * (Ze + b * t) / (b + Ze * t) - Ze) / np.abs(Ze)


def test_transparency_from_eq7_and_from_the_cosimulation_match_the_lossless_line(tmp_path):
    w = 2.0 * 25.0 ** (np.arange(4) / 3)                                # the Human's multisine
    expected = lossless_line_error(20.0, 0.001, w).max()               # 0.0228 at 50 rad/s
    path = config(tmp_path, "variants/section5_wave.toml", f"""
[checks.cosim]
kind = "transparency"
limit = {expected * 1.01}
[checks.eq7]
kind = "transparency"
source = "eq7"
limit = {expected * 1.01}
[checks.eq7_tight]
kind = "transparency"
source = "eq7"
at = [50.0]
limit = {expected * 0.99}
""", [('profile = "sine"', 'profile = "multisine"\nw0 = 2.0\nw1 = 50.0\nn_sines = 4')])
    results = by_name(run(tmp_path, path))
    assert results["eq7"].status == "pass"
    assert results["eq7"].value == pytest.approx(expected, rel=1e-9)
    assert results["cosim"].status == "pass"
    assert results["cosim"].value == pytest.approx(expected, rel=1e-3)  # Tustin's warping
    tight = results["eq7_tight"]
    assert tight.status == "fail" and "at 50 rad/s" in tight.text


def test_transparency_of_a_multisine_grid_is_read_by_the_frf(tmp_path):
    grid = 'profile = "multisine_grid"\ndf = 0.5\nf_min = 0.5\nf_max = 8.0\nrms = 0.001'
    path = config(tmp_path, "eye_surgery.toml", """
[checks.cosim]
kind = "transparency"
limit = 1.0
[checks.eq7]
kind = "transparency"
source = "eq7"
limit = 1.0
""", [('profile = "multisine"', grid), ('w0 = 2.0                # rad/s\nw1 = 50.0\n', '')])
    results = by_name(run(tmp_path, path))
    assert {r.status for r in results.values()} == {"pass"}
    assert results["cosim"].value == pytest.approx(results["eq7"].value, rel=1e-3)
    assert "at 50.27 rad/s" in results["cosim"].text                    # the 8 Hz line


def test_transparency_at_a_frequency_the_human_does_not_excite_is_a_config_error(tmp_path):
    path = config(tmp_path, "section5.toml", "[checks.transparency]\nat = [3.0]\nlimit = 1.0\n")
    report = run(tmp_path, path).configs[0]
    assert "[checks.transparency.at] 3.0 rad/s is not a frequency the Human excites" in report.error


# ---------------------------------------------------------------- cost, and what is computed

def test_cost_passes_and_fails_around_J_of_table1(tmp_path, monkeypatch):
    import orchestrator.simulation

    def no_run(*args, **kwargs):
        raise AssertionError("cost and stable checks must not co-simulate")

    monkeypatch.setattr(orchestrator.simulation, "simulate", no_run)
    path = config(tmp_path, "section5.toml", """
[checks.cost]
limit = 2800.0
[checks.cost_tight]
kind = "cost"
limit = 2700.0
[checks.stable]
""")
    results = by_name(run(tmp_path, path))
    assert results["cost"].status == "pass" and results["stable"].status == "pass"
    assert results["cost"].value == pytest.approx(2756, abs=0.5)        # docs/reproduction.md
    assert results["cost_tight"].status == "fail"
    assert "J = 2756.19" in results["cost_tight"].message and "J <= 2700" in results["cost_tight"].message


def test_cost_of_a_loop_without_scattering_is_a_config_error_at_the_check(tmp_path):
    path = config(tmp_path, "variants/section5_direct.toml", "[checks.cost]\nlimit = 1.0\n")
    error = run(tmp_path, path).configs[0].error
    assert "[checks.cost] reads the analysis case" in error and "scattering_l" in error


# ---------------------------------------------------------------- bounded

def test_bounded_reads_peak_rms_and_final_of_the_traces(tmp_path):
    from orchestrator.simulation import simulate

    traces = simulate(CONFIGS_DIR / "section5.toml", progress=False)
    peak = float(np.max(np.abs(traces["environment.f_e"])))
    rms = float(np.sqrt(np.mean(traces["hsi.xdot_m"][traces.times >= 5.0] ** 2)))
    final = float(traces["E:channel"][-1])
    path = config(tmp_path, "section5.toml", f"""
[checks.peak]
kind = "bounded"
signal = "environment.f_e"
max = {peak * 1.001}
[checks.peak_low]
kind = "bounded"
signal = "environment.f_e"
max = {peak * 0.999}
[checks.rms]
kind = "bounded"
signal = "hsi.xdot_m"
measure = "rms"
t_from = 5.0
min = {rms * 0.999}
max = {rms * 1.001}
[checks.final]
kind = "bounded"
signal = "E:channel"
measure = "final"
min = {final * 1.001}
""")
    results = by_name(run(tmp_path, path))
    assert [results[n].status for n in ("peak", "peak_low", "rms", "final")] == ["pass", "fail", "pass", "fail"]
    assert results["peak"].value == peak and results["rms"].value == pytest.approx(rms, rel=1e-12)
    assert results["final"].value == final


# ---------------------------------------------------------------- golden

GOLDEN = """
[checks.golden]
file = "golden/{name}"
set = ["simulation.stop=0.2"]
signals = ["hsi.xdot_m", "environment.f_e"]
"""


@pytest.mark.parametrize("name", ["section5.csv", "section5.parquet"])
def test_golden_passes_when_recorded_and_says_config_changed_on_a_parameter(tmp_path, name):
    path = config(tmp_path, "section5.toml", GOLDEN.format(name=name))
    missing = by_name(run(tmp_path, path))["golden"]
    assert missing.status == "error" and "--update-golden" in missing.notes[0]
    written = by_name(run(tmp_path, path, update_golden=True))["golden"]
    assert written.status == "pass" and (tmp_path / "golden" / name).is_file()
    again = by_name(run(tmp_path, path))["golden"]
    assert again.status == "pass" and again.value == 0.0 and "identical" in again.text
    changed = by_name(run(tmp_path, path, overrides=["components.environment.k=510.0"]))["golden"]
    assert changed.status == "fail" and changed.value > 1
    assert "config changed" in changed.notes[-1] and "model changed" not in changed.notes[-1]
    # the key that changed, with both values (issue 20.5): the config's k against the --set one
    k = tomllib.loads((CONFIGS_DIR / "section5.toml").read_text())["components"]["environment"]["k"]
    assert changed.notes[-1] == f"cause: config changed: components.environment.k: {json.dumps(k)} -> 510.0"


def test_a_failing_check_names_its_set_and_the_count_is_singular(tmp_path):
    """Issue 20.5: a failing check's lines name the overrides it ran with (its `set`), in the
    console, the JUnit message and checks.json; one check of one config is "1 check in 1
    config"."""
    path = config(tmp_path, "section5.toml", GOLDEN.format(name="s5.csv"))
    assert by_name(run(tmp_path, path, update_golden=True))["golden"].status == "pass"
    out = tmp_path / "cli"
    result = CliRunner().invoke(main, ["check", str(path), "--out", str(out),
                                       "--set", "components.environment.k=510.0"])
    assert result.exit_code == 1, result.output
    assert "        ran with set = ['simulation.stop=0.2']" in result.output.splitlines()
    assert "1 check in 1 config: 0 passed, 1 failed, 0 not evaluated, 0 config errors (0 files skipped)" \
        in result.output
    failure = ET.parse(out / "junit.xml").getroot().find(".//testcase[@name='golden']/failure")
    assert failure.get("message").endswith("(with set = ['simulation.stop=0.2'])")
    summary = json.loads((out / "checks.json").read_text())
    assert summary["configs"][0]["checks"][0]["set"] == ["simulation.stop=0.2"]


def test_a_reference_without_key_values_says_how_to_have_them_named():
    """A reference written before the keys were recorded (the shipped ones) still says that the
    config changed, and how to have the keys named."""
    from orchestrator.checks.golden import diagnosis

    now = {"config_sha256": "b" * 64, "config": {"simulation.stop": 1.0}, "fmus": {}, "engine": "c"}
    causes = diagnosis({"config_sha256": "a" * 64, "fmus": {}}, now)
    assert causes == ["config changed (its SHA-256 differs from the reference's, which records no "
                      "keys: write the reference again with --update-golden to have them named)"]


def test_golden_says_model_changed_when_an_fmu_differs(tmp_path, fmu):
    shutil.copy(fmu("SpringDamper"), tmp_path / "env.fmu")
    path = config(tmp_path, "section5.toml", GOLDEN.format(name="own.parquet"),
                  [('fmu = "SpringDamper"', 'fmu = "env.fmu"')])
    assert by_name(run(tmp_path, path, update_golden=True))["golden"].status == "pass"
    shutil.copy(fmu("MassSpringDamper"), tmp_path / "env.fmu")         # m = 1 kg by default
    result = by_name(run(tmp_path, path))["golden"]
    assert result.status == "fail"
    cause = result.notes[-1]
    assert "model changed: 'environment': FMU env.fmu differs" in cause
    assert "config changed" not in cause


def test_the_shipped_golden_references_hold_their_provenance():
    from orchestrator.checks.golden import read_reference

    for name in ("section5.csv", "eye_surgery.parquet"):
        columns, meta = read_reference(CONFIGS_DIR / "golden" / name)
        assert {"time", "hsi.xdot_m", "environment.f_e"} <= set(columns)
        assert len(meta["config_sha256"]) == 64
        assert {v["fmu"] for v in meta["fmus"].values()} >= {"HSI", "DelayChannel"}
        assert all(len(v["build_hash"]) == 64 for v in meta["fmus"].values())


# ---------------------------------------------------------------- config errors

def test_a_misspelt_check_key_is_located(tmp_path):
    path = config(tmp_path, "msd.toml", '[checks.peak]\nkind = "bounded"\nsignl = "environment.f_e"\nmax = 1.0\n')
    line = path.read_text().splitlines().index('signl = "environment.f_e"') + 1
    with pytest.raises(ConfigError) as caught:
        doc = load_document(path)
        parse_checks(doc, load_system(doc))
    assert str(caught.value).startswith(f"{path}:{line}: [checks.peak.signl] unknown key 'signl'.")
    assert "Fix: use one of kind, set, over, signal" in str(caught.value)


@pytest.mark.parametrize("checks, message", [
    ('[checks.stabel]\nmax_radius = 0.9\n', "[checks.stabel] has no kind"),
    ('[checks.x]\nkind = "stabel"\n', "[checks.x.kind] unknown kind 'stabel'"),
    ('[checks.x]\nkind = ["stable"]\n', "[checks.x.kind] unknown kind ['stable']"),
    ('[checks.stable]\nmin_radius = 2.0\n', "[checks.stable.min_radius] min_radius is for expect"),
    ('[checks.passive]\ntol = "small"\n', "[checks.passive.tol] must be a number"),
    ('[checks.peak]\nkind = "bounded"\nsignal = "environment.fe"\nmax = 1.0\n',
     "[checks.peak.signal] 'environment.fe' is not a signal"),
    ('[checks.s]\nkind = "stable"\nover = {path = "components.chanel.T1", values = [0.0]}\n',
     "[checks.s.over] 'components.chanel.T1' names no instance"),
    ('[checks.s]\nkind = "stable"\nset = ["simulation.stop=-1.0"]\n',
     "[checks.s.set] the config with this set is refused: [simulation.stop]"),
    ('[checks.golden]\nfile = "ref.txt"\n', "[checks.golden.file] must be the path of a reference"),
    ('[checks.golden]\nfile = "r.csv"\nover = {path = "components.channel.T1", values = [0.0]}\n',
     "[checks.golden.over] a golden check"),
    ('[checks]\nstable = 1\n', "[checks.stable] must be a table"),
    ('[checks.s]\nkind = "stable"\nover = {path = "components.channel.T1", linspace = [0.0, 0.1, 1e9]}\n',
     "[checks.s.over] linspace asks for 1000000000 points, more than the 1000"),
])
def test_mistakes_in_checks_are_config_errors_at_their_key(tmp_path, checks, message):
    path = config(tmp_path, "msd.toml", checks)
    report = run(tmp_path, path)
    assert report.exit_code == 2 and message in report.configs[0].error
    assert f"{path}:" in report.configs[0].error


# ---------------------------------------------------------------- a kind is one record

def measure_step(check, point):
    """The measurement of the toy kind below: the config's communication step."""
    from orchestrator.checks.measurement import judged

    step = point.system.step
    return judged(step, check.options["max_step"] - step, f"h = {step:g} s")


def test_a_kind_added_as_one_record_is_validated_measured_and_printed(tmp_path, monkeypatch):
    """The generic code reads everything of a kind from its record in KINDS: a toy kind (the
    step is at most max_step) added as one record has its keys checked, its options parsed, its
    measurement run and its limit printed, with no other change."""
    from orchestrator import checks_section

    step = checks_section.Kind(
        "step", ("max_step",),
        lambda doc, key, body, system: {"max_step": doc.number(f"{key}.max_step", positive=True)},
        lambda o: f"h <= {o['max_step']:g}", f"{__name__}:measure_step")
    monkeypatch.setitem(checks_section.KINDS, "step", step)
    path = config(tmp_path, "msd.toml", '[checks.fine]\nkind = "step"\nmax_step = 1.0\n'
                                        '[checks.coarse]\nkind = "step"\nmax_step = 1e-6\n')
    h = tomllib.loads(path.read_text())["simulation"]["step"]  # read from the file itself
    results = by_name(run(tmp_path, path))
    assert results["fine"].status == "pass" and results["coarse"].status == "fail"
    assert results["coarse"].value == pytest.approx(h, rel=1e-15)  # the same float, as parsed
    assert results["coarse"].limit == "h <= 1e-06" and "h <= 1e-06" in results["coarse"].message
    wrong = config(tmp_path, "msd.toml", '[checks.fine]\nkind = "step"\nmax_stp = 1.0\n', stem="wrong")
    report = run(tmp_path, wrong)
    assert report.exit_code == 2 and "Fix: use one of kind, set, over, max_step" in report.configs[0].error


def test_every_kind_names_a_measurement_that_exists():
    from orchestrator.checks.evaluate import measure_of
    from orchestrator.checks_section import KINDS

    assert all(callable(measure_of(name)) for name in KINDS)


# ---------------------------------------------------------------- the command

def test_the_command_writes_junit_in_the_common_schema_and_exits_by_the_outcome(tmp_path, monkeypatch):
    from lxml import etree

    monkeypatch.chdir(tmp_path)
    good = config(tmp_path, "section5.toml", "[checks.stable]\n[checks.cost]\nlimit = 2800.0\n")
    bad = config(tmp_path, "msd.toml", "[checks.cost]\nlimit = 1.0\n"
                 '[checks.golden]\nfile = "missing.csv"\n')
    config(tmp_path, "msd.toml", "[checks.cost]\nlimt = 1.0\n", stem="broken")
    study = tmp_path / "studies"
    study.mkdir()
    shutil.copy(CONFIGS_DIR / "studies" / "eye_delay.toml", study / "eye_delay.toml")
    cli = CliRunner()
    passed = cli.invoke(main, ["check", str(good), "--junit", "ok.xml"])
    assert passed.exit_code == 0, passed.output
    failed = cli.invoke(main, ["check", str(good), str(bad)])
    assert failed.exit_code == 1
    assert "FAIL  cost" in failed.output and "J = 3.65391e+07" in failed.output
    everything = cli.invoke(main, ["check", ".", "--junit", "all.xml", "--out", "o"])
    assert everything.exit_code == 2                                     # broken.toml
    assert "broken.toml:" in everything.output and "unknown key 'limt'" in everything.output
    assert "eye_delay.toml: skipped (a study file" in everything.output

    schema = etree.XMLSchema(etree.parse(str(DATA / "junit-common.xsd")))
    for name in ("ok.xml", "all.xml"):
        document = etree.parse(str(tmp_path / name))
        assert schema.validate(document), schema.error_log
    root = ET.parse(tmp_path / "all.xml").getroot()
    suites = {s.get("name"): s for s in root.findall("testsuite")}
    assert set(suites) == {"broken.toml", "msd.toml", "section5.toml"}  # the study is not a suite
    assert [root.get(k) for k in ("tests", "failures", "errors")] == ["5", "1", "2"]
    msd = suites["msd.toml"]
    assert [msd.get(k) for k in ("tests", "failures", "errors", "skipped")] == ["2", "1", "1", "0"]
    failure = msd.find("testcase[@name='cost']/failure")
    message = re.fullmatch(r"J = (\S+): outside the limit J <= 1", failure.get("message"))
    assert message and float(message.group(1)) == pytest.approx(3.65391e7, rel=1e-5)  # 6 digits
    assert failure.get("type") == "cost" and msd.find("testcase[@name='cost']").get("classname") == "msd"
    assert "--update-golden" in msd.find("testcase[@name='golden']/error").text
    assert suites["broken.toml"].find("testcase[@name='config']/error").get("type") == "ConfigError"
    assert all(re.fullmatch(r"\d+\.\d{3}", case.get("time")) for case in root.iter("testcase"))
    summary = json.loads((tmp_path / "o" / "checks.json").read_text())
    assert summary["exit_code"] == 2 and summary["counts"]["fail"] == 1


def test_nothing_to_check_is_an_error(tmp_path):
    path = config(tmp_path, "msd.toml", "")
    result = CliRunner().invoke(main, ["check", str(path), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "skipped (no [checks]" in result.output
    missing = CliRunner().invoke(main, ["check", str(tmp_path / "nowhere")])
    assert missing.exit_code == 2 and "no such file or folder" in missing.output


@pytest.mark.slow
def test_two_dask_workers_give_the_results_of_one_process(tmp_path):
    path = config(tmp_path, "eye_surgery.toml", f"""
[checks.any_delay]
kind = "stable"
over = {{paths = {BOTH_DELAYS}, values = [0.0, 0.05, 0.1]}}
[checks.cost_any_delay]
kind = "cost"
limit = 1e9
over = {{paths = {BOTH_DELAYS}, values = [0.0, 0.05, 0.1]}}
[checks.passive]
""")
    serial = run(tmp_path, path)
    parallel = run_checks([path], out=tmp_path / "dask", workers=2)
    for a, b in zip(serial.results, parallel.results, strict=True):
        assert (a.name, a.status, a.where) == (b.name, b.status, b.where)
        # equal to rounding: the eigenvalues may come out 1e-15 apart (the workers' BLAS
        # runs single-threaded, this process' maybe not)
        assert [p["value"] for p in a.points] == pytest.approx([p["value"] for p in b.points], rel=1e-12)
        assert [p["at"] for p in a.points] == [p["at"] for p in b.points]
    assert len(serial.results[0].points) == 3 and serial.results[0].where == "T1 = 0.1"
    assert (tmp_path / "dask" / "eye_surgery" / "any_delay" / "results.sqlite").is_file()


# ---------------------------------------------------------------- shipped

def test_every_shipped_config_carries_checks_that_validate():
    configs = [p for p in sorted(CONFIGS_DIR.rglob("*.toml"))]
    checked = 0
    for path in configs:
        doc = load_document(path)
        if is_study(doc):
            assert "checks" not in doc.data
            continue
        system = load_system(doc)
        if "deployed" in path.parts:  # a half of the split eye loop: no checks of its own
            assert "checks" not in doc.data and "NetworkLink" in {c.builtin for c in system.components.values()}
            continue
        checks = parse_checks(doc, system)
        assert {"stable"} & {c.kind for c in checks}, f"{path} has no stable check"
        checked += 1
    assert checked  # (every system config of configs/ was read above)


def test_the_ci_jobs_of_the_doc_are_the_shipped_files_and_run_the_checks():
    import yaml

    root = CONFIGS_DIR.parent
    doc = (root / "docs" / "ci.md").read_text()
    for name, steps in (("github-actions.yml", lambda job: [s.get("run", "") for s in job["jobs"]["checks"]["steps"]]),
                        ("gitlab-ci.yml", lambda job: job["telecosim-checks"]["before_script"]
                         + job["telecosim-checks"]["script"])):
        text = (root / "docs" / "ci" / name).read_text()
        assert f"```yaml\n{text}```" in doc, f"docs/ci.md and docs/ci/{name} differ"
        commands = " ".join(steps(yaml.safe_load(text)))
        assert "pip install" in commands and "telecosim build" in commands
        assert "telecosim check $CONFIGS" in commands and "--junit reports/telecosim-checks.xml" in commands
    assert "telecosim check configs/" in (root / ".ci" / "run").read_text()


@pytest.mark.parametrize("file, words", [
    ("../outside.csv", "leaves the folder"),
    ("{tmp}/elsewhere/abs.csv", "is an absolute path"),
    ("golden/notes.csv", "not a golden reference"),
])
def test_update_golden_replaces_only_golden_references_inside_the_config_folder(tmp_path, file, words):
    """`check --update-golden` wrote any file a golden check named, `../` or absolute, even one
    that was no reference (a user's notes.csv). Now such a check is a config error, nothing
    written; --force (force=True) writes it."""
    (tmp_path / "cfg").mkdir()
    (tmp_path / "elsewhere").mkdir()
    target = (tmp_path / "cfg" / file.replace("{tmp}", str(tmp_path))).resolve()
    target.parent.mkdir(parents=True, exist_ok=True)
    if "notes" in file:
        target.write_text("my,own\n1,2\n")
    path = config(tmp_path / "cfg", "section5.toml",
                  GOLDEN.format(name="x").replace('"golden/x"', f'"{file.replace("{tmp}", str(tmp_path))}"'))
    report = run(tmp_path, path, update_golden=True)
    assert report.configs[0].error is not None and words in report.configs[0].error
    assert "--force" in report.configs[0].error
    assert (target.read_text() == "my,own\n1,2\n") if "notes" in file else not target.exists()
    assert by_name(run(tmp_path, path, update_golden=True, force=True))["golden"].status == "pass"
    assert target.read_text().startswith("# telecosim-golden ")
