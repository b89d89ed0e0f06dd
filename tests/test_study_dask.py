"""Studies on a real Dask deployment: scheduler and workers as separate processes, a killed
client and a killed worker, then resume. Every wait has a generous timeout; nothing is timed.
"""

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from orchestrator.cli import main
from orchestrator.study import load_results, load_study, run_study

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
BIN = Path(sys.executable).parent
MODULE = Path(__file__).stem
WAIT = 180.0                      # seconds: generous for a loaded 2-core machine
N = 4                             # 4 x 4 = 16 points


def slow(config, point, seed, options):
    """A deterministic task that takes a while, so that a study can be interrupted; with a
    ``gate`` (a file name), only the points of the first ``k`` run before that file exists."""
    time.sleep(options.get("sleep", 0.0))
    gate = options.get("gate")
    while gate and point["k"] != 2.0 and not Path(gate).exists():
        time.sleep(0.05)
    env = config["components"]["environment"]
    return {"y": env["k"] * 1e3 + env["b"] + (seed % 997) * 1e-6}


def expected(n=N, seed=5):
    from orchestrator.study.definition import point_seed
    import numpy as np

    ks, bs = np.linspace(2.0, 20.0, n), np.linspace(100.0, 2000.0, n)
    return {i: float(k) * 1e3 + float(b) + (point_seed(seed, i) % 997) * 1e-6
            for i, (k, b) in enumerate((k, b) for k in ks for b in bs)}


def write_study(directory, sleep, gate=None):
    directory = Path(directory)
    (directory / "base.toml").write_text('[simulation]\nstop = 1.0\nstep = 0.1\n'
                                         '[components.environment]\nfmu = "MassSpringDamper"\n'
                                         'k = 1.0\nb = 1.0\nxdot_s = 0.0\n')
    path = directory / "study.toml"
    path.write_text(f"""
[study]
name = "slow"
base = "base.toml"
seed = 5
[[parameter]]
name = "k"
path = "components.environment.k"
linspace = [2.0, 20.0, {N}]
[[parameter]]
name = "b"
path = "components.environment.b"
linspace = [100.0, 2000.0, {N}]
[task]
kind = "python"
function = "{MODULE}:slow"
sleep = {sleep}
{f'gate = "{gate}"' if gate else ""}
[execution]
batch_size = 1
""")
    return path


@pytest.fixture
def env(monkeypatch):
    """Environment for child processes: they import this module and the project."""
    path = os.pathsep.join([str(TESTS), str(ROOT)])
    monkeypatch.setenv("PYTHONPATH", path)
    monkeypatch.syspath_prepend(str(TESTS))
    return {**os.environ, "PYTHONPATH": path}


def wait_for(condition, what):
    deadline = time.monotonic() + WAIT
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def stored(store):
    """Number of rows in a store that another process is writing (0 before it exists)."""
    try:
        with sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=30) as db:
            return db.execute("SELECT COUNT(*) FROM points").fetchone()[0]
    except sqlite3.OperationalError:
        return 0


def check_complete(out):
    """Every point exactly once, with the values of an uninterrupted run."""
    frame = load_results(out)
    assert list(frame.point_id) == list(range(N * N))
    assert set(frame.status) == {"ok"}
    assert dict(zip(frame.point_id, frame.y)) == expected()


@pytest.fixture
def cluster(tmp_path, env):
    """A `dask scheduler` and two `dask worker` processes on loopback; yields
    (address, [worker processes]) and stops them all afterwards."""
    scheduler_file = tmp_path / "scheduler.json"
    procs = []
    try:
        procs.append(subprocess.Popen(
            [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--scheduler-file", str(scheduler_file)],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        wait_for(scheduler_file.exists, "the scheduler file")
        for _ in range(2):
            procs.append(subprocess.Popen(
                [str(BIN / "dask"), "worker", "--scheduler-file", str(scheduler_file),
                 "--nthreads", "1", "--no-nanny", "--no-dashboard", "--host", "127.0.0.1"],
                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        import json

        address = json.loads(scheduler_file.read_text())["address"]
        from distributed import Client

        with Client(address, timeout=WAIT) as client:
            client.wait_for_workers(2, timeout=WAIT)
        yield address, procs[1:]
    finally:
        for proc in reversed(procs):
            if proc.poll() is None:
                proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def test_study_through_an_existing_scheduler(tmp_path, cluster):
    address, _ = cluster
    path = write_study(tmp_path, sleep=0.0)
    result = CliRunner().invoke(main, ["study", str(path), "--scheduler", address,
                                       "--out", str(tmp_path / "out"), "--no-progress"])
    assert result.exit_code == 0, result.output
    assert f"{N * N} points: {N * N} ok, 0 failed" in result.output
    check_complete(tmp_path / "out")
    workers = set(load_results(tmp_path / "out").worker)
    assert workers and all(w.startswith("tcp://127.0.0.1:") for w in workers)


def test_killed_worker_loses_nothing(tmp_path, cluster):
    """SIGKILL one of two workers part-way: its batch moves to the other, nothing is lost.
    The points past the first N wait for a gate: the worker dies holding one of them, the gate
    opens after it died."""
    address, workers = cluster
    gate = tmp_path / "gate"
    path = write_study(tmp_path, sleep=0.0, gate=gate)
    store = tmp_path / "out" / "results.sqlite"
    import threading

    def kill_when_started():
        wait_for(lambda: stored(store) >= N, "the first points")
        workers[0].send_signal(signal.SIGKILL)
        workers[0].wait(timeout=WAIT)
        gate.touch()

    killer = threading.Thread(target=kill_when_started, daemon=True)
    killer.start()
    run = run_study(load_study(path), tmp_path / "out", scheduler=address, progress=False)
    killer.join(timeout=WAIT)
    assert workers[0].poll() is not None                 # the worker really died
    assert run.counts == {"ok": N * N}
    check_complete(tmp_path / "out")
    assert run_study(load_study(path), tmp_path / "out", scheduler=address, resume=True,
                     progress=False).computed == 0


def start_study(path, out, workers: int, env, cwd, *extra):
    """`telecosim study PATH` in a session of its own (so a signal reaches the client and its
    local cluster together), output and errors on one pipe."""
    command = [sys.executable, "-c", "from orchestrator.cli import main; main()", "study",
               str(path), "--out", str(out), "--workers", str(workers), "--no-progress", *extra]
    return subprocess.Popen(command, env=env, cwd=cwd, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["ctrl-c", "kill-9"])
def test_interrupted_client_resumes(tmp_path, env, sig):
    """Interrupt `telecosim study` (Ctrl-C, or kill -9 of the client and its local cluster)
    part-way; --resume computes only the rest; every point ends stored once, same values.
    The points past the first N wait for a gate file: the signal comes when those N are stored
    (a condition, not a sleep) and finds the others unfinished, however loaded the machine."""
    gate = tmp_path / "gate"
    path = write_study(tmp_path, sleep=0.0, gate=gate)
    out = tmp_path / "out"
    proc = start_study(path, out, 1, env, tmp_path)
    try:
        wait_for(lambda: stored(out / "results.sqlite") >= N or proc.poll() is not None,
                 "the first points")
        assert proc.poll() is None, proc.communicate()[0]
        os.killpg(proc.pid, sig)                         # the whole group, as a terminal does
        output = proc.communicate(timeout=WAIT)[0]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    before = stored(out / "results.sqlite")
    assert before == N                                   # the gate held the others
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and "--resume" in output
        # the local workers got the signal too: they ignore it, the client stops the cluster
        assert "Traceback" not in output and "KeyboardInterrupt" not in output, output
    gate.touch()
    run = run_study(load_study(path), out, resume=True, workers=1, processes=False,
                    progress=False)
    assert run.computed == N * N - before
    check_complete(out)


def test_ctrl_c_while_the_local_cluster_starts_stops_the_study(tmp_path, env):
    """Ctrl-C while the local workers are spawned used to be lost (SIGINT was ignored then, so
    that the workers would inherit the ignore): the study ran to its end, exit 0. It is sent
    when the command says it starts the cluster; the command stops with 130 once the workers
    are up, without a traceback (of the client or of a worker), and leaves no empty store."""
    path = write_study(tmp_path, sleep=0.0)
    out = tmp_path / "out"
    proc = start_study(path, out, 1, env, tmp_path)
    lines = []
    try:
        for line in proc.stdout:                         # the readiness line
            lines.append(line)
            if line.startswith("starting a local cluster"):
                os.killpg(proc.pid, signal.SIGINT)
                break
        output = "".join(lines) + proc.communicate(timeout=WAIT)[0]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert any(line.startswith("starting a local cluster") for line in lines), output
    assert proc.returncode == 130 and "interrupted" in output, output
    assert "Traceback" not in output and "KeyboardInterrupt" not in output, output
    assert "points:" not in output                       # no point was computed
    assert not (out / "results.sqlite").exists()


def test_a_second_run_on_the_same_out_is_refused(tmp_path, env):
    """Two `study --resume` on one --out at once used to compute the same points and die with
    sqlite3.IntegrityError; the second is refused with a message (a lock on the folder), the
    first completes, and the lock goes with it (the first waits at a gate until then)."""
    gate = tmp_path / "gate"
    path = write_study(tmp_path, sleep=0.0, gate=gate)
    out = tmp_path / "out"
    proc = start_study(path, out, 1, env, tmp_path, "--resume")
    try:
        wait_for(lambda: stored(out / "results.sqlite") >= 1 or proc.poll() is not None,
                 "the first point")
        second = CliRunner().invoke(main, ["study", str(path), "--out", str(out), "--resume",
                                           "--workers", "1", "--no-progress"])
        assert proc.poll() is None, "the first run ended before the second started"
        assert second.exit_code == 2 and "Traceback" not in second.output
        assert "another `telecosim study`" in second.output and f"pid {proc.pid}" in second.output
        assert "Fix: wait for it to finish" in second.output
        gate.touch()
        assert proc.wait(timeout=WAIT) == 0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    check_complete(out)
    again = CliRunner().invoke(main, ["study", str(path), "--out", str(out), "--resume",
                                      "--workers", "1", "--no-progress"])
    assert again.exit_code == 0, again.output


def test_ctrl_c_prints_no_worker_warnings(tmp_path, env):
    """Ctrl-C of a study with points in flight printed the local workers' shutdown noise
    (`Async instruction for <Task cancelled ...> ended with CancelledError`) after the resume
    line. The user sees that line, and nothing from the workers' cancelled tasks."""
    path = write_study(tmp_path, sleep=2.0)   # every point in flight when the signal comes
    out = tmp_path / "out"
    proc = start_study(path, out, 2, env, tmp_path)
    try:
        wait_for(lambda: stored(out / "results.sqlite") >= 1 or proc.poll() is not None,
                 "the first point")
        assert proc.poll() is None, proc.communicate()[0]
        os.killpg(proc.pid, signal.SIGINT)
        output = proc.communicate(timeout=WAIT)[0]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130 and "--resume" in output, output
    assert "Async instruction" not in output and "CancelledError" not in output, output
