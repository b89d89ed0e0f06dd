"""Bad input fuzzed (property-based, hypothesis): the shipped configs and study files, mutated
(keys deleted, renamed and retyped; numbers as strings, NaN, inf, negative, zero, huge; broken
TOML; wrong table shapes; unknown instances and ports), give either a clean result or one
ConfigError of one line that names the file and the key (or, for broken TOML, the line), with
a fix, and on the command line a non-zero exit status without a traceback.

The work is capped: configs are loaded, validated and planned (no simulation), the analysis
case is loaded (no optimisation), studies are loaded and checked, and the tables that other
commands read are mutated on their own too (``[checks]``: parsed and every point validated,
no check evaluated; ``[export]``: the system FMU's generated spec, nothing compiled;
``[experiment]``: the experiment's definition, nothing run); ``test_run_*`` runs
``telecosim run`` on at most 20 steps and ``test_analyze_*`` ``telecosim analyze`` on at most
200 grid points (``capped``). The examples are derandomised (the ``ci`` profile in
conftest.py): the same ones on every run, about 11 s in all; ``HYPOTHESIS_PROFILE=explore``
draws new ones.
"""

import math
import os
import warnings
from pathlib import Path

import pytest
import tomlkit
import tomllib
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orchestrator.case import load_case
from orchestrator.cli import main
from orchestrator.config import ConfigError, load_document
from orchestrator.paths import CONFIGS_DIR
from orchestrator.plan import make_plan
from orchestrator.study import load_study
from orchestrator.study.kinds import check as check_task
from orchestrator.study.plots import check as check_plots
from orchestrator.system import load_system

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

# (not configs/deployed: a half runs only with its peer, tests/test_deploy_*.py)
SYSTEMS = sorted(p for p in CONFIGS_DIR.rglob("*.toml") if not {"studies", "deployed"} & set(p.parts))
ANALYSIS = [CONFIGS_DIR / name for name in ("section5.toml", "eye_surgery.toml",
                                            "eye_transparency.toml", "msd.toml")]
STUDIES = sorted((CONFIGS_DIR / "studies").glob("*.toml"))


def _with_table(table: str) -> list:
    return [p for p in SYSTEMS if table in tomllib.loads(p.read_text())]


WITH_CHECKS, WITH_EXPORT, WITH_EXPERIMENT = (_with_table(t) for t in ("checks", "export", "experiment"))

NUMBERS = [float("nan"), float("inf"), float("-inf"), -1.0, 0.0, -0.0, 1e308, -1e308, 1e-300,
           2**63, -(2**31) - 1, 4294967296, 1e9]
WORDS = ["", "x", "ghost", "nan", "1.0", "components.ghost.mode", "hsi.nosuch", "ghost.f -> hsi.f_h"]

# settings for the fast properties (pure validation), the slow ones (a run, a study check) and
# those of one table of a config (fewer keys to mutate)
FAST = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SLOW = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
TABLE = settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def leaves(node, prefix=()):
    """Every key path of a TOML document (tables, arrays and their items, values)."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield prefix + (key,)
            yield from leaves(value, prefix + (key,))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield prefix + (i,)
            yield from leaves(value, prefix + (i,))


def parent_of(data, path):
    node = data
    for part in path[:-1]:
        node = node[part]
    return node


def replacement(draw, old):
    """A value of another type or an extreme number for ``old``."""
    if isinstance(old, bool):
        return draw(st.sampled_from(["true", 1, 0.5]))
    if isinstance(old, (int, float)):
        return draw(st.one_of(st.sampled_from(NUMBERS), st.just(str(old)), st.just([old]),
                              st.just({"value": old})))
    if isinstance(old, str):
        return draw(st.one_of(st.sampled_from(WORDS), st.sampled_from(NUMBERS[3:]), st.just([old])))
    if isinstance(old, list):
        return draw(st.sampled_from([[], {"a": 1}, "list", 1.0, [[1.0]], [{"x": 1}]]))
    return draw(st.sampled_from([[], "table", 1.0, [old]]))  # a table


@st.composite
def mutated(draw, files, table=None):
    """``(path, text)`` of one shipped file with one or two mutations (``table``: of the keys
    of that top-level table only, the table itself included)."""
    path = draw(st.sampled_from(files))
    text = path.read_text()
    data = tomllib.loads(text)
    for _ in range(draw(st.integers(1, 2))):
        kinds = ["delete", "rename", "retype", "retype"] + (["break", "connection"] if table is None else [])
        kind = draw(st.sampled_from(kinds))
        if kind == "break":  # broken TOML: the text itself
            lines = tomlkit.dumps(data).splitlines()
            line = draw(st.integers(0, len(lines) - 1))
            lines[line] += draw(st.sampled_from([" =", "[", '"', " = [1,", "]]", "= =", "\x00"]))
            return path, "\n".join(lines)
        mutate(draw, data, kind, table)
    return path, tomlkit.dumps(data)


def mutate(draw, data, kind, table=None):
    """One mutation of ``kind`` of the parsed document ``data``, in place (of a key of the
    top-level ``table`` only, when given)."""
    connections = data.get("connections")
    if kind == "connection" and isinstance(connections, list) and connections \
            and all(isinstance(c, str) and " -> " in c and "." in c for c in connections):
        i = draw(st.integers(0, len(connections) - 1))
        source, target = connections[i].split(" -> ")
        connections[i] = draw(st.sampled_from([
            f"ghost.{source.split('.')[-1]} -> {target}",          # an unknown instance
            f"{source} -> {target.split('.')[0]}.nosuch",          # an unknown port
            f"{source} <- {target}", f"{target} -> {source}"]))    # not a connection, reversed
        return
    keys = [k for k in leaves(data) if table is None or k[0] == table]
    if not keys:
        return
    key = draw(st.sampled_from(keys))
    parent = parent_of(data, key)
    if kind == "delete":
        del parent[key[-1]]
    elif kind == "rename" and isinstance(key[-1], str):
        parent[key[-1] + draw(st.sampled_from(["_", "x", "s"]))] = parent.pop(key[-1])
    else:
        parent[key[-1]] = replacement(draw, parent[key[-1]])


def write(tmp_path_factory, source: Path, text: str) -> Path:
    """The mutated file, next to a copy of what it refers to (a study's base config)."""
    folder = tmp_path_factory.mktemp("fuzz")
    target = folder / source.name
    target.write_text(text)
    for config in CONFIGS_DIR.glob("*.toml"):  # a study names "../<config>.toml"
        (folder.parent / config.name).write_text(config.read_text())
    golden = folder / "golden"  # a golden check's reference, relative to its config
    if not golden.exists():
        golden.symlink_to(CONFIGS_DIR / "golden", target_is_directory=True)
    return target


def assert_located(error: ConfigError, path: Path) -> None:
    """One line naming the file and the key (a TOML syntax error: the line), with a fix."""
    text = str(error)
    assert "\n" not in text, text
    assert text.startswith(str(path)) or text.startswith(str(path.parent.parent)), text
    if error.message.startswith("not valid TOML"):
        assert error.line, text                # broken TOML: the line (there is no key yet)
    else:
        assert error.key, text
    assert error.fix and " Fix: " in text, text


def quiet(function, *args):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return function(*args)


@FAST
@given(mutated(SYSTEMS))
def test_a_mutated_system_config_loads_or_says_why(tmp_path_factory, example):
    source, text = example
    path = write(tmp_path_factory, source, text)
    try:
        system = quiet(load_system, path)
    except ConfigError as error:
        assert_located(error, path)
        return
    make_plan(system)


@FAST
@given(mutated(ANALYSIS))
def test_a_mutated_analysis_case_loads_or_says_why(tmp_path_factory, example):
    source, text = example
    path = write(tmp_path_factory, source, text)
    try:
        case = quiet(load_case, load_document(path))
    except ConfigError as error:
        assert_located(error, path)
        return
    assert case.T >= 0 and case.grid.n >= 2


@TABLE
@given(mutated(WITH_CHECKS, "checks"))
def test_a_mutated_checks_table_parses_or_says_why(tmp_path_factory, example):
    """``[checks]`` (read by telecosim check): parsed, every point of every check validated,
    the analysis case loaded where a check reads it; nothing evaluated."""
    from orchestrator.checks.definition import parse_checks

    source, text = example
    path = write(tmp_path_factory, source, text)
    try:
        doc = load_document(path)
        quiet(parse_checks, doc, quiet(load_system, doc))
    except ConfigError as error:
        assert_located(error, path)


@TABLE
@given(mutated(WITH_EXPORT, "export"))
def test_a_mutated_export_table_gives_a_system_fmu_interface_or_says_why(tmp_path_factory, example):
    """``[export]`` (read by telecosim export-fmu): validated with the system, then the system
    FMU's generated spec and modelDescription.xml (nothing compiled)."""
    from orchestrator.spec import model_description
    from orchestrator.system_fmu import system_spec

    source, text = example
    path = write(tmp_path_factory, source, text)
    try:
        system = quiet(load_system, path)
        spec = system_spec(system, "fuzzed")
    except ConfigError as error:
        assert_located(error, path)
        return
    assert model_description(spec).startswith("<?xml")


@TABLE
@given(mutated(WITH_EXPERIMENT, "experiment"))
def test_a_mutated_experiment_table_loads_or_says_why(tmp_path_factory, example):
    """``[experiment]`` (read by telecosim experiment): its settings, designs and excitation
    checked; nothing run."""
    from orchestrator.experiment.definition import load_experiment

    source, text = example
    path = write(tmp_path_factory, source, text)
    try:
        experiment = quiet(load_experiment, path)
    except ConfigError as error:
        assert_located(error, path)
        return
    assert experiment.designs


@SLOW
@given(mutated(STUDIES))
def test_a_mutated_study_loads_and_checks_or_says_why(fmus, tmp_path_factory, example):
    source, text = example
    path = write(tmp_path_factory, source, text)
    try:
        study = quiet(load_study, path)
        quiet(check_task, study)
        check_plots(study)
    except ConfigError as error:
        assert_located(error, path)
        return
    assert study.points()


def capped(text: str) -> str:
    """Less work, the mutation kept: at most 20 steps (``simulation.stop = start + 20 step``
    when both are numbers) and at most 200 grid points (``grid.n``, when ``[grid]`` is a table)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return text
    sim = data.get("simulation")
    if isinstance(sim, dict):
        start, step = sim.get("start", 0.0), sim.get("step")
        numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                      for v in (start, step))
        if numbers and 0 < step < 1e300:
            sim["stop"] = start + 20 * step
    grid = data.get("grid")
    if isinstance(grid, dict) and isinstance(grid.get("n"), int) and grid["n"] > 200:
        grid["n"] = 200
    return tomlkit.dumps(data)


@SLOW
@given(mutated(SYSTEMS))
def test_run_of_a_mutated_config_is_clean_or_fails_cleanly(fmus, tmp_path_factory, example):
    """exit 0 (a clean run), 1 (a run-time failure: one error line with a fix) or 2 (a config
    error: one line naming the file); never a traceback."""
    source, text = example
    path = write(tmp_path_factory, source, capped(text))
    out = path.parent / "out"
    result = CliRunner().invoke(main, ["run", str(path), "--out", str(out), "--no-plots"])
    assert result.exception is None or isinstance(result.exception, SystemExit), result.output
    assert result.exit_code in (0, 1, 2) and "Traceback" not in result.output, result.output
    errors = [line for line in result.output.splitlines() if line.startswith("error: ")]
    if result.exit_code == 0:
        assert not errors and (out / "summary.json").is_file()
    else:
        assert len(errors) == 1 and " Fix: " in errors[0], result.output
        assert str(path) in errors[0], errors[0]


@pytest.mark.skipif(os.environ.get("HYPOTHESIS_PROFILE", "ci") != "ci", reason="another profile")
def test_the_examples_are_reproducible():
    """CI runs the derandomised profile: the same examples every time (conftest.py)."""
    assert settings.default.derandomize and settings.default.database is None


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated(ANALYSIS))
def test_analyze_of_a_mutated_config_is_clean_or_fails_cleanly(tmp_path_factory, example):
    """The whole analysis (IF-OFP indices, J, stability, the Bode plot) on a coarse grid."""
    source, text = example
    path = write(tmp_path_factory, source, capped(text))
    result = CliRunner().invoke(main, ["analyze", str(path), "--out", str(path.parent / "out")])
    assert result.exception is None or isinstance(result.exception, SystemExit), result.output
    assert result.exit_code in (0, 2) and "Traceback" not in result.output, result.output
    errors = [line for line in result.output.splitlines() if line.startswith("error: ")]
    assert (result.exit_code == 0) == (not errors), result.output
    if errors:
        assert len(errors) == 1 and " Fix: " in errors[0] and str(path) in errors[0], errors[0]
