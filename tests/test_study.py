"""Parameter studies: study configs, the store, the Dask runner, failures, resume, plots.

The task functions live in this module so that Dask workers (processes) can import them; the
expected values are computed by plain loops over ``numpy.linspace``, not by the study code.
"""

import math
import re
import os
from pathlib import Path

import numpy as np
import pytest

from orchestrator.config import ConfigError
from orchestrator.study import load_results, load_study, run_study
from orchestrator.study.definition import point_seed
from orchestrator.study.plots import heatmap_data

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
MODULE = Path(__file__).stem


def wavy(config, point, seed, options):
    """A cheap deterministic task of (k, b) and the point's seed."""
    env = config["components"]["environment"]
    k, b = env["k"], env["b"]
    if [k, b] in options.get("fail_at", []):
        raise ValueError(f"refusing k={k}, b={b}")
    return {"y": math.sin(k) * math.exp(-b / 100.0) + seed * 2.0**-40, "ratio": k / b,
            "pair": [k, b]}


def expected_wavy(k, b, seed):
    return math.sin(k) * math.exp(-b / 100.0) + seed * 2.0**-40


BASE = """
[simulation]
stop = 1.0
step = 0.1
[components.environment]
fmu = "MassSpringDamper"
m = 1.0
k = 1.0
b = 1.0
xdot_s = 0.0
"""


def write_study(directory, *, n=3, task=None, extra=""):
    """A k x b study of the ``wavy`` task in ``directory``; returns the study file."""
    directory = Path(directory)
    (directory / "base.toml").write_text(BASE)
    task = task or f'kind = "python"\nfunction = "{MODULE}:wavy"'
    path = directory / "study.toml"
    path.write_text(f"""
[study]
name = "wavy"
base = "base.toml"
seed = 7

[[parameter]]
name = "k"
path = "components.environment.k"
linspace = [2.0, 20.0, {n}]
unit = "N/m"

[[parameter]]
name = "b"
path = "components.environment.b"
linspace = [100.0, 2000.0, {n}]
unit = "N s/m"

[task]
{task}

[[plot]]
kind = "heatmap"
file = "y.png"
x = "b"
y = "k"
value = "y"
label = "y"
unit = "1"
{extra}
""")
    return path


@pytest.fixture(autouse=True)
def importable_tasks(monkeypatch):
    """Worker processes import this module: put tests/ and the project on their path."""
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(TESTS), str(ROOT)]))
    monkeypatch.syspath_prepend(str(TESTS))


def serial_expectation(n):
    """{(k, b): y} from a plain loop in the grid order (k slowest), seeds by point index."""
    expected = {}
    for i, (k, b) in enumerate((k, b) for k in np.linspace(2.0, 20.0, n)
                               for b in np.linspace(100.0, 2000.0, n)):
        expected[(float(k), float(b))] = expected_wavy(float(k), float(b), point_seed(7, i))
    return expected


def test_points_grid_order_and_assignments(tmp_path):
    study = load_study(write_study(tmp_path, n=3))
    points = study.points()
    assert len(points) == 9
    assert [p["k"] for p in points[:3]] == [2.0, 2.0, 2.0]          # last parameter fastest
    assert [p["b"] for p in points[:3]] == [100.0, 1050.0, 2000.0]
    assert study.overrides(points[4]) == {"components.environment.k": 11.0,
                                          "components.environment.b": 1050.0}


@pytest.mark.slow
def test_local_cluster_matches_serial_loop(tmp_path):
    """3 x 3 on a LocalCluster of 2 worker processes: bit-identical to a serial loop."""
    study = load_study(write_study(tmp_path, n=3))
    run = run_study(study, tmp_path / "out", workers=2, batch_size=2, progress=False)
    assert run.counts == {"ok": 9}
    frame = load_results(tmp_path / "out")
    assert list(frame.point_id) == list(range(9))
    expected = serial_expectation(3)
    got = {(k, b): y for k, b, y in zip(frame.k, frame.b, frame.y)}
    assert got == expected                                           # exact, not approximate
    assert frame.pair.tolist() == [[k, b] for k, b in expected]      # JSON column decoded


MB_DOUBLES = 1 << 17                 # 1 MiB of doubles: 256 pages of 4 kB


def malloc_faults(repeat=50):
    """Minor page faults of ``repeat`` 1 MiB temporaries (allocated, written, freed) in this
    process, and its glibc malloc variables."""
    import resource

    from orchestrator.study.allocator import WORKER_MALLOC

    np.ones(MB_DOUBLES)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(repeat):
        np.ones(MB_DOUBLES)
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
    return faults, {name: os.environ.get(name) for name in WORKER_MALLOC}


@pytest.mark.slow
def test_local_workers_keep_large_temporaries_on_the_heap():
    """A local study worker reuses the heap for repeated 1 MiB temporaries: far fewer than one
    page fault per page (a fresh mmap per temporary: 256 each), which is what a process started
    as Dask's nanny starts it (MALLOC_TRIM_THRESHOLD_=65536) pays, measured here too."""
    import subprocess
    import sys

    from orchestrator.study.allocator import WORKER_MALLOC
    from orchestrator.study.cluster import local_cluster

    client, cluster = local_cluster(1, 1, True)
    try:
        faults, variables = next(iter(client.run(malloc_faults).values()))
    finally:
        client.close()
        cluster.close()
    assert variables == WORKER_MALLOC
    assert faults < 50 * 256 / 10
    env = {k: v for k, v in os.environ.items() if k not in WORKER_MALLOC}
    dask_like = subprocess.run([sys.executable, "-c", f"import {MODULE}; print({MODULE}.malloc_faults()[0])"],
                               env={**env, "MALLOC_TRIM_THRESHOLD_": "65536"}, cwd=TESTS,
                               capture_output=True, text=True, check=True)
    assert int(dask_like.stdout) > 50 * 256 / 2


def test_failing_point_is_recorded_and_others_complete(tmp_path):
    task = f'kind = "python"\nfunction = "{MODULE}:wavy"\nfail_at = [[11.0, 1050.0]]'
    study = load_study(write_study(tmp_path, n=3, task=task))
    run = run_study(study, tmp_path / "out", workers=1, processes=False, progress=False)
    assert run.counts == {"ok": 8, "error": 1}
    frame = load_results(tmp_path / "out")
    bad = frame[frame.status == "error"]
    assert bad[["k", "b"]].values.tolist() == [[11.0, 1050.0]]
    assert bad.error.iloc[0] == "ValueError: refusing k=11.0, b=1050.0"
    assert "Traceback" in bad.traceback.iloc[0]
    assert math.isnan(bad.y.iloc[0])
    good = frame[frame.status == "ok"]
    expected = serial_expectation(3)
    assert {(k, b): y for k, b, y in zip(good.k, good.b, good.y)} == {
        key: value for key, value in expected.items() if key != (11.0, 1050.0)}
    # the heat map shows the failed cell as missing, every other cell filled
    data = heatmap_data(study, frame, study.plots[0])
    assert np.isnan(data.z[1, 1]) and np.isfinite(np.delete(data.z.ravel(), 4)).all()


def test_resume_recomputes_nothing_and_retry_failed(tmp_path):
    task = f'kind = "python"\nfunction = "{MODULE}:wavy"\nfail_at = [[2.0, 100.0]]'
    study = load_study(write_study(tmp_path, n=2, task=task))
    first = run_study(study, tmp_path / "out", workers=1, processes=False, progress=False)
    assert first.computed == 4 and first.counts == {"ok": 3, "error": 1}
    again = run_study(study, tmp_path / "out", resume=True, processes=False, progress=False)
    assert again.computed == 0 and again.counts == first.counts
    retried = run_study(study, tmp_path / "out", resume=True, retry_failed=True,
                        processes=False, progress=False)
    assert retried.computed == 1 and retried.counts == first.counts


def test_existing_store_needs_resume(tmp_path):
    study = load_study(write_study(tmp_path, n=2))
    run_study(study, tmp_path / "out", workers=1, processes=False, progress=False, plots=False)
    with pytest.raises(ConfigError, match="already exists.*--resume"):
        run_study(study, tmp_path / "out", workers=1, processes=False, progress=False)


def test_resume_refuses_a_changed_study(tmp_path):
    path = write_study(tmp_path, n=2)
    run_study(load_study(path), tmp_path / "out", workers=1, processes=False, progress=False)
    path.write_text(path.read_text().replace("linspace = [2.0, 20.0, 2]", "linspace = [2.0, 30.0, 2]"))
    with pytest.raises(ConfigError, match=r"study config changed.*changed: parameter"):
        run_study(load_study(path), tmp_path / "out", resume=True, processes=False, progress=False)
    # plots, execution and output settings do not define the results: resuming is allowed
    path.write_text(path.read_text().replace("linspace = [2.0, 30.0, 2]", "linspace = [2.0, 20.0, 2]")
                    .replace('label = "y"', 'label = "wavy y"') + "\n[execution]\nbatch_size = 3\n")
    assert run_study(load_study(path), tmp_path / "out", resume=True, processes=False,
                     progress=False).computed == 0


def test_base_config_change_is_detected(tmp_path):
    path = write_study(tmp_path, n=2)
    run_study(load_study(path), tmp_path / "out", workers=1, processes=False, progress=False)
    (tmp_path / "base.toml").write_text(BASE.replace("m = 1.0", "m = 2.0"))
    with pytest.raises(ConfigError, match="changed: base"):
        run_study(load_study(path), tmp_path / "out", resume=True, processes=False, progress=False)


def test_heat_map_file_covers_the_grid(tmp_path):
    study = load_study(write_study(tmp_path, n=4))
    run = run_study(study, tmp_path / "out", workers=1, processes=False, progress=False)
    assert run.plots == [tmp_path / "out" / "y.png"]
    assert run.plots[0].stat().st_size > 0
    data = heatmap_data(study, load_results(tmp_path / "out"), study.plots[0])
    assert data.z.shape == (4, 4) and np.isfinite(data.z).all()
    expected = serial_expectation(4)
    assert data.z[3, 0] == expected[(20.0, 100.0)]      # row: k (y axis), column: b (x axis)


@pytest.mark.parametrize("text, message", [
    ('[study]\nbase = "nope.toml"\n', "base config 'nope.toml' not found"),
    ('[study]\nbase = "base.toml"\n[task]\nkind = "python"\n', "at least one \\[\\[parameter\\]\\]"),
    ('[study]\nbase = "base.toml"\n[[parameter]]\nname = "k"\npath = "a.b"\nvalues = [1]\n'
     'logspace = [1, 2, 3]\n[task]\nkind = "python"\n', "exactly one of"),
    ('[study]\nbase = "base.toml"\n[[parameter]]\nname = "k"\npath = "a.b"\nlogspace = [0, 2, 3]\n'
     '[task]\nkind = "python"\n', "logspace needs start, stop > 0"),
    ('[study]\nbase = "base.toml"\n[[parameter]]\nname = "k-1"\npath = "a.b"\nvalues = [1]\n'
     '[task]\nkind = "python"\n', "must be a Python identifier"),
    # misspelt keys are errors, not silently ignored (a lost seed changes every random axis)
    ('[study]\nbase = "base.toml"\nsed = 3\n[[parameter]]\nname = "k"\npath = "a.b"\n'
     'values = [1]\n[task]\nkind = "python"\n', r"\[study.sed\] unknown key 'sed'"),
    ('[study]\nbase = "base.toml"\n[[parameter]]\nname = "k"\npath = "a.b"\nvalues = [1]\n'
     'unti = "N"\n[task]\nkind = "python"\n', r"bad.toml:7: \[parameter\[0\]\.unti\] unknown key 'unti'"),
    ('[study]\nbase = "base.toml"\n[[parameter]]\nname = "k"\npath = "a.b"\nvalues = [1]\n'
     '[task]\nkind = "python"\n[[plots]]\nx = "k"\n', r"\[plots\] unknown key 'plots'"),
    ('[study]\nbase = "base.toml"\n[[parameter]]\nname = "k"\npath = "a.b"\nvalues = [1]\n'
     '[task]\nkind = "python"\n[execution]\nworker = 2\n', "unknown key 'worker'"),
    ('[study]\nbase = "base.toml"\n[[parameter]]\nname = "k"\npath = "a.b"\nvalues = [1]\n'
     '[task]\nkind = "python"\n[execution]\nworkers = "two"\n', r"\[execution.workers\] must be a number"),
    # wrong types are errors, not tracebacks
    ('[study]\nbase = "base.toml"\n[[parameter]]\nname = "k"\npath = "a.b"\n'
     'random = {low = "a", high = 2, n = 2}\n[task]\nkind = "python"\n', "random must be"),
    ('[study]\nbase = "base.toml"\n[[parameter]]\nname = "k"\npath = "a.b"\nvalues = [1]\n'
     'display_scale = "x"\n[task]\nkind = "python"\n', "display_scale must be a number"),
    (BASE, r"\[components\] is a system config, not a study file"),
    ('[study]\nbase = "base.toml"\n[[parameter]]\nname = "k"\npath = "a.b"\nvalues = [1]\n'
     '[task]\nkind = "python"\n[execution]\nworkers = 1e6\n', r"\[execution.workers\] must be <= 1024"),
    ('[study]\nbase = "base.toml"\n[[parameter]]\nname = "k"\npaths = 1.0\nvalues = [1]\n'
     '[task]\nkind = "python"\n', r"\[parameter\[0\]\] parameter 'k': needs `path`"),
    ('[study]\nbase = "base.toml"\nbase_set = ["stop"]\n[[parameter]]\nname = "k"\npath = "a.b"\n'
     'values = [1]\n[task]\nkind = "python"\n', r"\[study.base_set\] override 'stop' has no '='"),
    # its default output directory is out/studies/NAME: a name may not climb out of it
    ('[study]\nname = "../../N"\nbase = "base.toml"\n[[parameter]]\nname = "k"\n'
     'path = "components.environment.k"\nvalues = [1]\n[task]\nkind = "python"\n',
     r"\[study.name\] .*'../../N' leaves the folder"),
    ('[study]\nname = "/tmp/N"\nbase = "base.toml"\n[[parameter]]\nname = "k"\n'
     'path = "components.environment.k"\nvalues = [1]\n[task]\nkind = "python"\n',
     r"\[study.name\] .*is an absolute path"),
])
def test_study_config_errors_name_the_problem(tmp_path, text, message):
    (tmp_path / "base.toml").write_text(BASE)
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(ConfigError, match=message) as info:
        load_study(tmp_path / "bad.toml")
    assert "bad.toml" in str(info.value)


def test_unknown_task_is_a_config_error(tmp_path):
    study = load_study(write_study(tmp_path, n=2, task='kind = "python"\nfunction = "nosuch:fn"'))
    with pytest.raises(ConfigError, match=r"\[task.function\] No module named 'nosuch'"):
        run_study(study, tmp_path / "out", processes=False, progress=False)


@pytest.mark.parametrize("plot, message", [
    ('kind = "pie"\nx = "b"', "kind must be heatmap or line"),
    ('x = "b"\ny = "k"', "has no 'value'"),
    ('x = "b"\ny = "kk"\nvalue = "y"', "y = 'kk' is not a parameter"),
    ('x = "b"\ny = "k"\nvalue = "y"\nlable = "Y"', r"\[plot\[1\]\.lable\] unknown key 'lable'"),
    ('kind = "line"\nx = "b"\ny = ["y"]\ncolour = "red"', r"\[plot\[1\]\.colour\] unknown key"),
    ('x = "b"\ny = "k"\nvalue = "y"\nnorm = "logarithmic"', "norm must be one of linear, diverging, log"),
    ('x = "b"\ny = "k"\nvalue = "y"\nfile = 5', r"\[plot\[1\]\.file\] .*file must be a relative file name"),
    ('kind = "line"\nx = "b"\ny = ["y", "ratio"]\nlabels = ["y"]', "1 labels for 2 lines"),
    ('kind = "line"\nx = "b"\ny = 3', "y must be a string or a list of strings"),
    ('x = "b"\ny = "k"\nvalue = "y"\nfile = "../x/y.png"', r"\[plot\[1\]\.file\] .*'../x/y.png' leaves the folder"),
    ('x = "b"\ny = "k"\nvalue = "y"\nfile = "a/../../y.png"', r"\[plot\[1\]\.file\] .*leaves the folder"),
])
def test_plot_mistakes_are_told_before_computing(tmp_path, plot, message):
    with pytest.raises(ConfigError, match=message):  # when the study is read
        load_study(write_study(tmp_path, n=2, extra=f"[[plot]]\n{plot}\n"))
    assert not (tmp_path / "out" / "results.sqlite").exists()   # nothing was computed


def test_random_and_choice_axes_zip(tmp_path):
    (tmp_path / "base.toml").write_text(BASE)
    path = tmp_path / "s.toml"
    path.write_text("""
[study]
base = "base.toml"
seed = 11
[[parameter]]
name = "k"
path = "components.environment.k"
random = {low = 1.0, high = 100.0, n = 2, log = true}
[[parameter]]
name = "design"
[parameter.choices.soft]
"components.environment.b" = 1.0
"components.environment.m" = 0.5
[parameter.choices.hard]
"components.environment.b" = 9.0
[sampling]
combine = "zip"
[task]
kind = "python"
""")
    study = load_study(path)
    rng = np.random.default_rng(11)
    expected_k = np.exp(rng.uniform(np.log(1.0), np.log(100.0), 2))
    points = study.points()
    assert [p["k"] for p in points] == expected_k.tolist()
    assert [p["design"] for p in points] == ["soft", "hard"]
    assert study.overrides(points[0]) == {"components.environment.k": expected_k[0],
                                          "components.environment.b": 1.0,
                                          "components.environment.m": 0.5}


@pytest.mark.slow
def test_unreachable_scheduler_leaves_no_store(tmp_path, monkeypatch):
    from orchestrator.study import cluster

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 2.0)   # nothing listens there: fail fast
    study = load_study(write_study(tmp_path, n=2))
    with pytest.raises(ConfigError, match="cannot reach the Dask scheduler"):
        run_study(study, tmp_path / "out", scheduler="tcp://127.0.0.1:9", progress=False)
    assert not (tmp_path / "out" / "results.sqlite").exists()


def test_malformed_scheduler_address_is_a_config_error(tmp_path):
    study = load_study(write_study(tmp_path, n=2))
    with pytest.raises(ConfigError, match="cannot reach the Dask scheduler at notanaddress"):
        run_study(study, tmp_path / "out", scheduler="notanaddress", progress=False)


def test_interrupted_study_tells_the_full_resume_command(tmp_path, monkeypatch):
    """The hint repeats --out and every --set: without them --resume would meet another digest."""
    from click.testing import CliRunner

    from orchestrator.cli import main
    from orchestrator.study import execute

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(execute, "run_study", interrupted)
    path = write_study(tmp_path, n=2)
    result = CliRunner().invoke(main, ["study", str(path), "--out", str(tmp_path / "o"),
                                       "--set", "study.seed=9", "--set", 'task.note="a b"'])
    assert result.exit_code == 130
    assert (f"telecosim study {path} --resume --out {tmp_path / 'o'} --set=study.seed=9 "
            "'--set=task.note=\"a b\"'") in result.output


@pytest.mark.parametrize("change, key, message", [
    # a misspelt instance: every point used to be "ok", the axis ignored
    (('path = "components.environment.b"', 'path = "components.enviroment.b"'), "parameter[1].path",
     r"components.enviroment.b = 100.0 does not fit the base config base.toml: \[components.enviroment\] has no fmu"),
    (('path = "components.environment.b"', 'path = "components.environment.bb"'), "parameter[1].path",
     "'bb' is not a variable of MassSpringDamper"),
    (('linspace = [100.0, 2000.0, 3]', 'linspace = [-100.0, 2000.0, 3]'), "parameter[1].path",
     "b of MassSpringDamper must be >= 0, got -100.0"),
    (('linspace = [100.0, 2000.0, 3]', 'values = ["soft", "hard"]\nfactor = 2.0'), "parameter[1].factor",
     "factor multiplies numbers, but the axis holds non-numbers"),
    (('unit = "N s/m"', 'unit = "N s/m"\ndisplay_scale = -1e308'), "parameter[1].display_scale",
     "display_scale must be > 0"),
])
def test_a_study_axis_is_checked_against_the_base_config(tmp_path, change, key, message):
    """Like --set: the study file and the axis's line are named, before any point runs."""
    path = write_study(tmp_path, n=3)
    text = path.read_text()
    old, new = change
    text = text[::-1].replace(old[::-1], new[::-1], 1)[::-1]   # the second axis (b)
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_study(path)
    assert info.value.key == key and info.value.fix, str(info.value)
    assert str(path) in str(info.value) and info.value.line
    assert re.search(message, info.value.message), str(info.value)


def test_a_choice_is_checked_against_the_base_config(tmp_path):
    """Every choice, not only the first point's (`components.ghost.mode`: no such instance)."""
    path = write_study(tmp_path, n=2)
    path.write_text(path.read_text().replace("[task]", """[[parameter]]
name = "design"
[parameter.choices.plain]
"components.environment.m" = 1.0
[parameter.choices.ghostly]
"components.ghost.mode" = "wave"

[task]"""))
    with pytest.raises(ConfigError) as info:
        load_study(path)
    assert info.value.key == "parameter[2].choices.ghostly" and "[components.ghost] has no fmu" in info.value.message


def test_plot_expressions_compute_what_pandas_computes():
    """The expressions of the shipped studies (and the other allowed forms) give, row by row,
    what pandas.eval/query give for the same text (trusted here, never in the package): equal
    masks, values to 1e-12 relative (the same float operations, numpy's functions)."""
    import pandas as pd

    from orchestrator.study.expressions import evaluate, parse

    rng = np.random.default_rng(3)
    n = 40
    frame = pd.DataFrame({"J_diagonal_nonneg": rng.uniform(1, 10, n), "J_symmetric_nonneg": rng.uniform(1, 10, n),
                          "loss": rng.choice([0.0, 0.1], n), "net_seed": rng.choice([1, 3], n),
                          "design": rng.choice(["wave", "direct", "tdpa_direct"], n)})
    values = ["J_diagonal_nonneg - J_symmetric_nonneg", "J_diagonal_nonneg / J_symmetric_nonneg",
              "log10(J_diagonal_nonneg) ** 2 - sqrt(abs(-J_symmetric_nonneg)) % 3",
              "arctan2(J_diagonal_nonneg, 2) * -1.5e-3", "2"]
    conditions = ["design == 'wave' and net_seed == 3",
                  "loss == 0 and net_seed == 3 and (design == 'direct' or design == 'tdpa_direct')",
                  "not (J_diagonal_nonneg > 5) or 1 < J_symmetric_nonneg <= 4",
                  "design in ['wave', 'direct'] and design not in ['direct']"]
    for text in values:
        expected = np.broadcast_to(np.asarray(frame.eval(text), float), (n,))
        np.testing.assert_allclose(evaluate(parse(text), frame, n), expected, rtol=1e-12)
    for text in conditions:
        expected = frame.index.isin(frame.query(text).index)
        assert (evaluate(parse(text), frame, n) == expected).all(), text


def test_the_lock_file_does_not_follow_a_symlink(tmp_path):
    """OUT/results.sqlite.lock was opened with "a+" and truncated: a symlink planted there
    emptied its target. Now it is refused (O_NOFOLLOW), the target untouched, nothing computed."""
    study = load_study(write_study(tmp_path, n=2))
    victim = tmp_path / "precious.txt"
    victim.write_text("keep me\n")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "results.sqlite.lock").symlink_to(victim)
    with pytest.raises(ConfigError, match=r"results\.sqlite\.lock is a symbolic link"):
        run_study(study, tmp_path / "out", processes=False, progress=False, plots=False)
    assert victim.read_text() == "keep me\n"
    assert not (tmp_path / "out" / "results.sqlite").exists()


@pytest.mark.parametrize("resume", [False, True])
def test_an_empty_store_left_by_a_kill_is_a_new_store(tmp_path, resume):
    """A study killed right after it created results.sqlite (before the schema) left 0 bytes:
    the rerun said "add --resume", --resume "not a telecosim study store". An empty file holds
    no point: the study starts afresh either way (and creates its store atomically now)."""
    study = load_study(write_study(tmp_path, n=2))
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "results.sqlite").write_bytes(b"")
    run = run_study(study, tmp_path / "out", processes=False, progress=False, plots=False,
                    resume=resume)
    assert run.computed == 4 and run.counts == {"ok": 4}


def test_a_store_is_created_whole_or_not_at_all(tmp_path, monkeypatch):
    """The store appears under its name only with its schema and meta (a link of a finished
    temporary file): a failure while writing the meta leaves no results.sqlite behind."""
    import orchestrator.study.store as store_module

    study = load_study(write_study(tmp_path, n=2))
    monkeypatch.setattr(store_module, "canonical_json", lambda data: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        store_module.Store.create(tmp_path / "results.sqlite", study)
    assert list(tmp_path.glob("results.sqlite*")) == []


def test_a_damaged_store_on_resume_is_a_config_error(tmp_path):
    """A store whose pages were overwritten in the middle ended --resume in a traceback
    ("database disk image is malformed"); now one line naming the store and what to do."""
    import sqlite3

    study = load_study(write_study(tmp_path, n=12))
    run_study(study, tmp_path / "out", processes=False, progress=False, plots=False)
    path = tmp_path / "out" / "results.sqlite"
    with sqlite3.connect(path) as db:
        root = dict(db.execute("SELECT name, rootpage FROM sqlite_master"))["meta"]
        size = db.execute("PRAGMA page_size").fetchone()[0]
    data = bytearray(path.read_bytes())
    data[size * (root - 1):size * (root - 1) + 12] = b"\xff" * 12  # the meta table's b-tree page
    path.write_bytes(bytes(data))
    with pytest.raises(ConfigError, match=r"results\.sqlite is damaged.*Fix: .*another --out"):
        run_study(study, tmp_path / "out", processes=False, progress=False, plots=False, resume=True)


def test_an_element_of_a_list_column_is_read_by_whole_number_indexes():
    """`Zh_abs[i]` is row r's list element i (numpy's own indexing is the expectation); only a
    column name with whole numbers >= 0 may be indexed; an index past a row's list, or into a
    number, is an error that names it."""
    from orchestrator.study.expressions import ExpressionError, evaluate, parse

    rng = np.random.default_rng(5)
    lists, matrices = rng.uniform(1, 9, (6, 4)), rng.uniform(-1, 1, (6, 2, 2))
    columns = {"Zh_abs": lists.tolist(), "B": matrices.tolist(), "J": rng.uniform(1, 2, 6)}
    got = evaluate(parse("Zh_abs[3] / J - B[1][0]"), columns, 6)
    np.testing.assert_allclose(got, lists[:, 3] / columns["J"] - matrices[:, 1, 0], rtol=1e-15)
    for text in ["Zh_abs[-1]", "Zh_abs[0:2]", "Zh_abs[1.0]", "Zh_abs[True]", "Zh_abs[J]", "log10(J)[0]"]:
        with pytest.raises(ExpressionError, match="whole-number indexes from 0"):
            parse(text)
    with pytest.raises(ExpressionError, match=r"Zh_abs\[4\]: a row's Zh_abs has 4 elements"):
        evaluate(parse("Zh_abs[4]"), columns, 6)
    with pytest.raises(ExpressionError, match=r"J\[0\]: J is not a list"):
        evaluate(parse("J[0]"), columns, 6)
