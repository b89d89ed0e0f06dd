"""Real-time pacing (``telecosim run --realtime``, engine_pace in engine.h).

No test here depends on how fast the machine is: pacing must not change a value (records
compared bit for bit), the lateness statistics must agree with the recorded lateness array,
and lateness is forced deterministically where a test needs it: at a speed of 1e9 every
deadline after the first falls within a nanosecond of the first point's start (step / speed =
1e-12 s), before the first point's FMI calls have returned, so every point but the first
overruns and, with a bound of 0 s, the run stops at step 1.
"""

import contextlib
import json
import signal
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from orchestrator.cli import main
from orchestrator.config import ConfigError
from orchestrator.engine import run_plan
from orchestrator.master_choice import engine_runner
from orchestrator.paths import CONFIGS_DIR
from orchestrator.plan import Interrupted, LateError, make_plan
from orchestrator.results import summary_realtime
from orchestrator.simulation import simulate
from orchestrator.system import ConfigWarning, Realtime, load_system

EYE = CONFIGS_DIR / "eye_surgery.toml"  # the shipped loop: multi-rate, an algebraic loop
SHORT = ("simulation.stop=0.5",)
# far beyond any machine: every deadline after point 0 has passed before the engine waits for it
UNKEEPABLE = 1e9
LOOP = Path(__file__).parent / "data" / "loop.toml"


def plan_of(config=EYE, *overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConfigWarning)
        return make_plan(load_system(config, [*SHORT, *overrides]))


def run(plan, pacing=None):
    plan.instantiate()
    try:
        return run_plan(plan, progress=False, pacing=pacing)
    finally:
        plan.free()


def assert_invariants(paced, n_points):
    """The statistics agree with the arrays they come from."""
    lateness, overrun = paced["lateness"], paced["overrun"]
    assert lateness.shape == overrun.shape == (n_points,)
    assert np.all(np.isfinite(lateness)) and np.all(lateness >= 0.0)
    assert lateness[0] == 0.0 and not overrun[0]  # t0 is the first point's start
    assert np.all(lateness[overrun] > 0.0)  # an overrun point started after its deadline
    s = summary_realtime(paced)
    assert s["points"] == n_points and s["overruns"] == int(overrun.sum())
    assert s["lateness_max"] == lateness.max()
    ranked = np.sort(lateness)  # the 99th percentile lies between its two neighbouring ranks
    rank = 0.99 * (n_points - 1)
    assert ranked[int(np.floor(rank))] <= s["lateness_p99"] <= ranked[int(np.ceil(rank))]
    assert s["lateness_p99"] <= s["lateness_max"]
    return s


def test_a_paced_record_equals_the_unpaced_one_bit_for_bit(fmus):
    plan = plan_of()
    free = run(plan)
    paced = run(plan, Realtime(speed=20.0))
    assert free.error is None and paced.error is None
    assert paced.data.tobytes() == free.data.tobytes() and paced.times.tobytes() == free.times.tobytes()
    assert paced.stats["loops"] == free.stats["loops"]  # the same Newton iterations
    assert "realtime" not in free.stats
    s = assert_invariants(paced.stats["realtime"], plan.n_steps + 1)
    assert s["speed"] == 20.0 and s["max_lateness"] is None


def test_at_an_unkeepable_speed_every_point_after_the_first_overruns(fmus):
    plan = plan_of()
    trace = run(plan, Realtime(speed=UNKEEPABLE))
    assert trace.error is None and len(trace.times) == plan.n_steps + 1  # no bound: it runs on
    s = assert_invariants(trace.stats["realtime"], plan.n_steps + 1)
    assert s["overruns"] == plan.n_steps


def test_a_point_later_than_the_bound_stops_the_run_there_with_the_rows_before(fmus):
    plan = plan_of()
    free = run(plan)
    trace = run(plan, Realtime(speed=UNKEEPABLE, max_lateness=0.0))
    error = trace.error
    assert isinstance(error, LateError) and error.step == 1 and error.time == plan.start + plan.step
    assert trace.data.tobytes() == free.data[:1].tobytes()  # row 0 kept, row 1 never computed
    paced = trace.stats["realtime"]
    assert_invariants(paced, 2)  # point 1's lateness was measured: it is what failed
    assert error.lateness == paced["lateness"][1] > 0.0 and error.max_lateness == 0.0
    assert error.details() | {"kind": "late", "step": 1} == error.details()


@contextlib.contextmanager
def alarms(handler, every: float):
    """SIGALRM to ``handler`` every ``every`` s of wall time while the block runs."""
    previous = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, every, every)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0, 0)
        signal.signal(signal.SIGALRM, previous)


def test_a_signal_during_a_wait_loses_no_point(fmus):
    """A signal interrupts clock_nanosleep (EINTR): engine_advance returns before the point,
    Python runs the handler, the run resumes at the same deadline: same record, every point."""
    plan = plan_of(EYE, "simulation.stop=0.2")
    free = run(plan)
    calls = []
    with alarms(lambda *_: calls.append(1), every=0.003):
        trace = run(plan, Realtime(speed=1.0))
    assert calls  # the run lasts 0.2 s of wall time at least: alarms came during it
    assert trace.error is None and trace.data.tobytes() == free.data.tobytes()
    assert_invariants(trace.stats["realtime"], plan.n_steps + 1)


def test_ctrl_c_during_a_paced_run_keeps_the_rows(fmus):
    """A Ctrl-C while the engine waits: the rows computed stand. The interrupt is raised at the
    first alarm that finds run_plan in its stepping loop (its frame has ``done``), and the run is
    paced to 0.5 s of wall time, so alarms every 10 ms find it there."""
    plan = plan_of()
    free = run(plan)

    def interrupt(number, frame):
        if frame is not None and frame.f_code.co_name == "run_plan" and "done" in frame.f_locals:
            raise KeyboardInterrupt

    with alarms(interrupt, every=0.01):
        trace = run(plan, Realtime(speed=1.0))
    assert isinstance(trace.error, Interrupted)
    rows = len(trace.times)
    assert rows < plan.n_steps + 1 and trace.data.tobytes() == free.data[:rows].tobytes()


def test_the_thread_timer_slack_is_restored_after_a_paced_run(fmus):
    """Paced, the engine sets the thread's timer slack to 1 ns (prctl); engine_free restores it."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    PR_SET_TIMERSLACK, PR_GET_TIMERSLACK = 29, 30  # <linux/prctl.h>
    before = libc.prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0)
    libc.prctl(PR_SET_TIMERSLACK, 123_000, 0, 0, 0)  # a value the engine does not set
    try:
        run(plan_of(EYE, "simulation.stop=0.01"), Realtime(speed=1.0))
        assert libc.prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0) == 123_000
    finally:
        libc.prctl(PR_SET_TIMERSLACK, before, 0, 0, 0)


@pytest.mark.parametrize("pacing", [Realtime(float("nan")), Realtime(0.0), Realtime(1.0, -1.0)])
def test_run_plan_refuses_a_pacing_the_engine_cannot_keep(fmus, pacing):
    plan = plan_of()
    with pytest.raises(ValueError, match="pacing needs a finite speed"):
        run(plan, pacing)


def test_the_python_master_refuses_realtime_and_auto_picks_compiled():
    with pytest.raises(ConfigError) as info:
        engine_runner("python", realtime=True)
    assert info.value.fix and "--engine compiled" in info.value.fix
    assert engine_runner("auto", realtime=True)[1] == "compiled"


# ------------------------------------------------------------------ [simulation.realtime]

def test_the_table_sets_speed_and_bound_and_defaults_to_real_time_unbounded():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConfigWarning)
        assert load_system(LOOP).realtime == Realtime(1.0, None)
        system = load_system(LOOP, ["simulation.realtime.speed=2.5",
                                    "simulation.realtime.max_lateness=0.002"])
    assert system.realtime == Realtime(2.5, 0.002)


@pytest.mark.parametrize("table, key, words", [
    ("speed = 0.0", "simulation.realtime.speed", ">= 0.001"),
    ("speed = nan", "simulation.realtime.speed", "finite"),
    ("speed = \"fast\"", "simulation.realtime.speed", "must be a number"),
    ("max_lateness = -0.001", "simulation.realtime.max_lateness", ">= 0"),
    ("max_lateness = inf", "simulation.realtime.max_lateness", "finite"),
    ("lateness = 0.001", "simulation.realtime.lateness", "unknown key"),
])
def test_bad_realtime_settings_name_the_file_line_and_fix(tmp_path, table, key, words):
    text = LOOP.read_text() + f"\n[simulation.realtime]\n{table}\n"
    path = tmp_path / "system.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConfigWarning)
            load_system(path)
    err = info.value
    assert err.key == key and words in err.message and err.fix and str(path) in str(err), str(err)
    assert err.line == len(text.splitlines())


# ------------------------------------------------------------------ the command

def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_a_late_run_fails_at_its_step_with_the_rows_and_summary_written(fmus, tmp_path):
    result = invoke("run", EYE, "--out", tmp_path, "--set", SHORT[0], "--no-plots", "--realtime",
                    "--speed", UNKEEPABLE, "--max-lateness", 0)
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output
    error = next(line for line in result.output.splitlines() if line.startswith("error: "))
    assert "step 1 " in error and "max_lateness" in error and "Fix: " in error
    assert "real time at speed 1e+09: 2 points, 1 overruns" in result.output
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["failure"]["kind"] == "late" and summary["failure"]["step"] == 1
    assert summary["realtime"]["points"] == 2 and summary["realtime"]["max_lateness"] == 0.0
    assert len((tmp_path / "results.csv").read_text().splitlines()) == 1 + 1  # header, row 0


def test_the_command_line_overrides_the_file(fmus, tmp_path):
    config = tmp_path / "eye.toml"
    config.write_text(EYE.read_text() + "\n[simulation.realtime]\nspeed = 0.5\nmax_lateness = 0.0\n")
    result = invoke("run", config, "--out", tmp_path / "out", "--set", "simulation.stop=0.1",
                    "--no-plots", "--realtime", "--speed", 50, "--max-lateness", 10)
    assert result.exit_code == 0, result.output
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["realtime"]["speed"] == 50.0 and summary["realtime"]["max_lateness"] == 10.0
    assert summary["realtime"]["points"] == 101


@pytest.mark.parametrize("args, words", [
    (("--speed", 2), "--speed paces a run: it needs --realtime"),
    (("--max-lateness", 0.01), "--max-lateness paces a run"),
    (("--realtime", "--engine", "python"), "does not pace a run"),
    (("--realtime", "--speed", -1), "[simulation.realtime.speed] must be >= 0.001"),
])
def test_bad_command_lines_are_one_line_errors(tmp_path, args, words):
    result = invoke("run", EYE, "--out", tmp_path, *args)
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.startswith("error: ")]
    assert len(lines) == 1 and words in lines[0] and "Fix: " in lines[0], result.output
    assert not (tmp_path / "summary.json").exists()


def test_an_unpaced_summary_says_so(fmus):
    result = simulate(EYE, ["simulation.stop=0.01"], progress=False)
    assert result.summary["realtime"] is None
