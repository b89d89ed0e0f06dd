"""Faults surfaced, nothing lost (docs/orchestrator.md, "Faults"; the contract: "Faults" in
orchestrator/plan.py).

An FMU returning fmi2Discard, fmi2Error or fmi2Fatal, a NaN or infinity at a port and a
diverging loop stop the run with the instance, the variable, the step and the time; the rows
before are kept and written; summary.json says the run failed and why. Both masters stop at the
same row with the same message. The failures come from the test-only FMU tests/fmus/Faulty
(the ``faulty`` fixture) put in the loop as the environment, told to fail at a given time.
"""

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from orchestrator.cli import main
from orchestrator.engine import run_plan
from orchestrator.master import run as python_run
from orchestrator.paths import CONFIGS_DIR
from orchestrator.plan import DIVERGENCE_BOUND, FMUError, Interrupted, SignalError, make_plan
from orchestrator.results import read
from orchestrator.simulation import SimulationInterrupted, simulate
from orchestrator.system import ConfigWarning, load_system

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

LOOP = (Path(__file__).parent / "data" / "loop.toml").read_text()
FAIL_AT = 0.0505   # between the points 50 and 51 (1 ms steps): the first failing point is 51


def faulty_config(tmp_path, faulty, **parameters):
    """The Section 5 test loop with the Faulty FMU as its environment (f = 20 v)."""
    text = LOOP.replace('fmu = "SpringDamper"\nk = 500.0\nb = 20.0', f'fmu = "{faulty}"')
    text = text.replace('"teleoperator.xdot_s -> environment.xdot_s"', '"teleoperator.xdot_s -> environment.v"')
    text = text.replace('"environment.f_e -> teleoperator.f_env"', '"environment.f -> teleoperator.f_env"')
    text = text.replace("stop = 2.0", "stop = 0.2")
    for name, value in parameters.items():
        text += f"{name} = {value!r}\n".replace("'", '"')
    path = tmp_path / "faulty.toml"
    path.write_text(text)
    return path


def both(config, *overrides):
    """The traces of the Python and the compiled master for the same plan."""
    plan = make_plan(load_system(config, overrides))
    traces = []
    for runner in (python_run, run_plan):
        plan.instantiate()
        try:
            traces.append(runner(plan, progress=False))
        finally:
            error = traces[-1].error if traces else None
            plan.free(fatal=("environment",) if getattr(error, "status", None) == 4 else ())
    return traces


def assert_same_stop(python, compiled):
    assert str(python.error) == str(compiled.error)
    assert python.error.details() == compiled.error.details()
    assert python.data.tobytes() == compiled.data.tobytes()
    assert python.times.tobytes() == compiled.times.tobytes()


@pytest.mark.parametrize("function", ["doStep", "getReal", "setReal"])
@pytest.mark.parametrize("failure, status", [("discard", "fmi2Discard"), ("error", "fmi2Error"),
                                             ("fatal", "fmi2Fatal")])
def test_a_failing_status_stops_both_masters_at_the_same_row(fmus, faulty, tmp_path, function,
                                                             failure, status):
    config = faulty_config(tmp_path, faulty, failure=failure, fail_in=function, fail_at=FAIL_AT)
    python, compiled = both(config)
    assert_same_stop(python, compiled)
    error = compiled.error
    assert isinstance(error, FMUError) and error.instance == "environment"
    assert error.function == f"fmi2{function[0].upper()}{function[1:]}" and error.step == 51
    assert f"returned {status}" in str(error) and "at step 51 (t = 0.051 s)" in str(error)
    assert "failing on purpose" in str(error)                  # the FMU's own message
    if function == "doStep":
        assert len(compiled.times) == 52 and error.variables == ()   # row 51 was recorded
    else:
        assert len(compiled.times) == 51 and "(f)" in str(error) or "(v)" in str(error)
    assert np.all(np.isfinite(compiled.data))


@pytest.mark.parametrize("failure, value", [("nan", "nan"), ("inf", "inf"), ("huge", "1000000000000000.0")])
def test_a_bad_value_is_reported_where_it_appears(fmus, faulty, tmp_path, failure, value):
    """The output is checked as it is read, so the FMU that produced the value is named (not
    the one it would have been handed to, which might have rejected it or not)."""
    config = faulty_config(tmp_path, faulty, failure=failure, fail_at=FAIL_AT)
    python, compiled = both(config)
    assert_same_stop(python, compiled)
    error = compiled.error
    assert isinstance(error, SignalError)
    assert (error.instance, error.variable, error.causality, error.step) == ("environment", "f", "output", 51)
    assert f"output environment.f = {value} at step 51 (t = 0.051 s)" in str(error)
    assert ("divergence_bound" in str(error)) == (failure == "huge")
    assert len(compiled.times) == 51 and np.all(np.abs(compiled.data) <= DIVERGENCE_BOUND)


MSD_UNSTABLE = ["components.scattering_l.theta=0.0", "components.scattering_r.theta=0.0"]


@pytest.mark.parametrize("bound", [None, 1e6])
def test_a_diverging_loop_stops_at_the_bound_in_both_masters(fmus, bound):
    """configs/msd.toml with theta = 0 (not the channel-passive rotation) diverges; both masters
    stop at the first signal beyond simulation.divergence_bound (default 1e12), at the same row
    and with the same message; every recorded value is within the bound."""
    extra = [f"simulation.divergence_bound={bound}"] if bound else []
    python, compiled = both(CONFIGS_DIR / "msd.toml", *MSD_UNSTABLE, *extra)
    assert_same_stop(python, compiled)
    error, limit = compiled.error, bound or DIVERGENCE_BOUND
    assert isinstance(error, SignalError) and abs(error.value) > limit
    assert f"exceeds simulation.divergence_bound = {limit:g}: the loop diverges" in str(error)
    assert np.all(np.abs(compiled.data) <= limit) and len(compiled.times) == error.step
    if bound:  # a lower bound stops earlier
        default, _ = both(CONFIGS_DIR / "msd.toml", *MSD_UNSTABLE)
        assert len(compiled.times) < len(default.times)


def test_a_value_about_to_be_set_is_checked_too(fmus):
    """Inputs are checked before the call: a tear variable's warm start of 1e300 (a doctored
    plan: Newton iterates are the values no Get has checked) stops both masters at point 0,
    naming the input it was to be written to."""
    from orchestrator.plan import SolveLoop

    plan = make_plan(load_system(CONFIGS_DIR / "msd.toml"))
    loop = next(op for op in plan.point if isinstance(op, SolveLoop))
    plan.initial[loop.unknowns[0]] = 1e300
    traces = []
    for runner in (python_run, run_plan):
        plan.instantiate()
        try:
            traces.append(runner(plan, progress=False))
        finally:
            plan.free()
    assert_same_stop(*traces)
    error = traces[1].error
    assert isinstance(error, SignalError) and error.causality == "input" and error.step == 0
    assert error.value == 1e300 and len(traces[1].times) == 0


def test_the_run_writes_the_rows_and_says_why_it_failed(fmus, faulty, tmp_path):
    config = faulty_config(tmp_path, faulty, failure="discard", fail_at=FAIL_AT)
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["run", str(config), "--out", str(out)])
    assert result.exit_code == 1 and "Traceback" not in result.output
    line = next(n for n, text in enumerate(config.read_text().splitlines(), 1)
                if text == "[components.environment]")
    assert f"error: {config}:{line}: [components.environment] instance 'environment': fmi2DoStep " \
           "returned fmi2Discard at step 51 (t = 0.051 s)" in result.output
    assert "Fix: " in result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "fmi2Discard" in summary["error"]
    assert summary["failure"] == {"kind": "fmu", "instance": "environment", "function": "fmi2DoStep",
                                  "status": "fmi2Discard", "variables": [], "step": 51, "time": 51 * 0.001,
                                  "messages": summary["failure"]["messages"]}
    assert len(read(out)) == 52 == summary["steps"] + 1
    assert (out / "traces.png").is_file()


def test_a_diverging_run_says_so_with_finite_results(fmus, tmp_path):
    """The example of the issue: it used to exit 0 with |xdot_m| = 1.7e73 and E = -1.5e147."""
    out = tmp_path / "out"
    args = sum((["--set", o] for o in MSD_UNSTABLE), [])
    result = CliRunner().invoke(main, ["run", str(CONFIGS_DIR / "msd.toml"), "--out", str(out), *args])
    assert result.exit_code == 1, result.output
    assert "the loop diverges" in result.output and "raise simulation.divergence_bound" in result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["failure"]["kind"] == "signal"
    frame = read(out)
    assert np.all(np.isfinite(frame.to_numpy())) and frame.abs().max().max() < 1e30


def test_jacobi_divergence_stops_at_the_bound(fmus, tmp_path):
    """section5_msd with jacobi used to exit 0 with 1e304 and NaN energies in results.csv."""
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["run", str(CONFIGS_DIR / "variants" / "section5_msd.toml"),
                                       "--out", str(out), "--set", 'simulation.method="jacobi"'])
    assert result.exit_code == 1 and "divergence_bound" in result.output
    csv = np.genfromtxt(out / "results.csv", delimiter=",", skip_header=1)
    assert np.all(np.isfinite(csv))


class _InterruptAfter:
    """A stand-in for a callable that raises KeyboardInterrupt on its ``n``-th call (as Ctrl-C
    would, arriving at that moment), after doing the real work."""

    def __init__(self, function, n):
        self.function, self.n, self.calls = function, n, 0

    def __call__(self, *args):
        result = self.function(*args)
        self.calls += 1
        if self.calls == self.n:
            raise KeyboardInterrupt
        return result


def test_an_interrupt_keeps_the_rows_in_both_masters(fmus, monkeypatch):
    from orchestrator import engine

    plan = make_plan(load_system(CONFIGS_DIR / "msd.toml", ["simulation.stop=1.0"]))
    plan.instantiate()
    try:  # Python master: Ctrl-C during the 300th step of the environment
        slave = plan.instances[-1].slave
        monkeypatch.setattr(slave, "fmi2DoStep", _InterruptAfter(slave.fmi2DoStep, 300))
        trace = python_run(plan, progress=False)
    finally:
        plan.free()
    assert isinstance(trace.error, Interrupted) and trace.error.step == 300 == len(trace.times)
    library = engine._library()

    class Library:  # compiled master: Ctrl-C noticed after the third chunk
        engine_advance = _InterruptAfter(library.engine_advance, 3)

        def __getattr__(self, name):
            return getattr(library, name)

    monkeypatch.setattr(engine, "_library", Library)
    monkeypatch.setattr(engine, "CHUNK", 100)
    plan.instantiate()
    try:
        compiled = run_plan(plan, progress=False)
    finally:
        plan.free()
    assert isinstance(compiled.error, Interrupted) and len(compiled.times) == 300
    assert compiled.data.tobytes() == trace.data.tobytes()


def test_simulate_raises_an_interrupt_with_the_rows(fmus, monkeypatch):
    """For the API a Ctrl-C stays a KeyboardInterrupt (a script stops), carrying the rows."""
    import orchestrator.simulation as api

    real = api.engine_runner

    def interrupted_runner(engine, realtime=False):
        run, name = real(engine, realtime)

        def interrupt(plan, progress):
            trace = run(plan, progress)
            trace.error = Interrupted(len(trace.times), plan.start)
            return trace
        return interrupt, name

    monkeypatch.setattr(api, "engine_runner", interrupted_runner)
    with pytest.raises(SimulationInterrupted) as info:
        simulate(CONFIGS_DIR / "msd.toml", ["simulation.stop=0.01"])
    assert isinstance(info.value, KeyboardInterrupt)
    assert info.value.result.summary["status"] == "interrupted" and len(info.value.result.times) == 11


def _read_until(fd: int, pattern, text: str = "", timeout: float = 120.0):
    """Read a pty until ``pattern`` matches what was read (or the other side closes, or
    ``timeout`` passes without output); return (match or None, everything read)."""
    import os
    import re
    import select

    while not (found := re.search(pattern, text)):
        ready, _, _ = select.select([fd], [], [], timeout)
        try:
            chunk = os.read(fd, 4096) if ready else b""
        except OSError:   # EIO: the child closed its end
            chunk = b""
        if not chunk:
            return None, text
        text += chunk.decode(errors="replace")
    return found, text


def test_ctrl_c_during_run_writes_the_rows_and_exits_130(fmus, tmp_path):
    """A real SIGINT to `telecosim run` (Python master, a long run): exit status 130, a message,
    the rows computed so far written and summary.json saying it was interrupted. Its stderr is
    a terminal, so the run shows its progress bar: the signal is sent once the bar counts
    steps (the loop runs), not after a sleep that a loaded machine may outlast in set-up."""
    import fcntl
    import os
    import pty
    import signal
    import struct
    import subprocess
    import sys
    import termios

    out = tmp_path / "out"
    terminal, stderr = pty.openpty()
    # a terminal of 24 x 120 characters (a new pty has 0 x 0: tqdm would draw nothing)
    fcntl.ioctl(stderr, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))
    process = subprocess.Popen([sys.executable, "-m", "orchestrator", "run",
                                str(CONFIGS_DIR / "msd.toml"), "--out", str(out), "--engine",
                                "python", "--no-plots", "--set", "simulation.stop=500.0"],
                               stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=stderr,
                               text=True, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    os.close(stderr)
    try:
        found, text = _read_until(terminal, r"\| *([1-9]\d*)/500000 ")  # steps done > 0
        assert found, text
        process.send_signal(signal.SIGINT)
        _, text = _read_until(terminal, r"(?!)", text)   # to the end of its output
        stdout = process.communicate(timeout=120)[0]
    finally:
        os.close(terminal)
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 130, stdout + text
    assert "Traceback" not in text and "interrupted: " in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["failure"]["kind"] == "interrupt"
    # every row computed is written: at least as many as the bar had counted (it counts rows)
    assert len(read(out)) == summary["steps"] + 1 >= int(found.group(1))


def test_ctrl_c_while_a_command_sets_up_exits_130(monkeypatch, tmp_path):
    """A Ctrl-C before the run loop (here: while the config loads) is an interrupt like any
    other: exit 130 and one line, not click's "Aborted!" with exit status 1."""
    from orchestrator import system as api

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(api, "load_system", interrupted)
    result = CliRunner().invoke(main, ["run", str(CONFIGS_DIR / "msd.toml"), "--out",
                                       str(tmp_path / "out"), "--no-plots"])
    assert result.exit_code == 130 and result.output.strip() == "interrupted", result.output
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------- the system FMU

def _system_fmu_failure(config, target, overrides=(), stop=1.0):
    """Export ``config`` as a system FMU, step it in fmpy until it fails; return the messages
    it logged (fmpy raises on the fmi2Error)."""
    from fmpy import simulate_fmu
    from fmpy.fmi1 import FMICallException

    from orchestrator.system_fmu import export_fmu

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConfigWarning)
        path = export_fmu(config, target, list(overrides))
    messages = []
    with pytest.raises(FMICallException) as info:
        simulate_fmu(str(path), stop_time=stop, step_size=0.001, output_interval=0.001,
                     logger=lambda *args: messages.append(args[-1].decode()))
    assert info.value.status in (2, 3)  # fmi2Discard or fmi2Error
    return messages


def _run_error(config, overrides=()):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConfigWarning)
        return simulate(config, list(overrides), progress=False, raise_errors=False).error


def test_a_diverging_system_fmu_stops_where_telecosim_run_does(fmus, tmp_path):
    """The system FMU steps its nested FMUs with engine_point/engine_step of engine.c, so the
    divergence bound stops it at the same step, naming the same inner instance and variable."""
    error = _run_error(CONFIGS_DIR / "msd.toml", MSD_UNSTABLE)
    assert isinstance(error, SignalError)
    messages = _system_fmu_failure(CONFIGS_DIR / "msd.toml", tmp_path / "msd.fmu", MSD_UNSTABLE,
                                   stop=error.time + 1.0)
    expected = (f"{error.causality} {error.instance}.{error.variable} = ",
                f" at step {error.step} (t = {error.time:.6g} s): |{error.variable}| exceeds "
                f"simulation.divergence_bound = {error.bound:g}: the loop diverges")
    assert any(all(part in m for part in expected) for m in messages), messages


@pytest.mark.parametrize("failure", ["discard", "fatal", "nan"])
def test_a_failing_nested_fmu_fails_the_system_fmu_with_telecosim_runs_message(fmus, faulty,
                                                                               tmp_path, failure):
    """A nested FMU's status (fmi2Discard, fmi2Fatal) or NaN: the system FMU's call returns
    fmi2Error with the message of `telecosim run` (FMUError's, up to the FMU's own log, which
    arrives through the logger; SignalError's in full)."""
    config = faulty_config(tmp_path, faulty, failure=failure, fail_at=FAIL_AT)
    error = _run_error(config)
    messages = _system_fmu_failure(config, tmp_path / "faulty_system.fmu", stop=0.2)
    expected = str(error).split(": [")[0] if isinstance(error, FMUError) else str(error)
    assert error.step == 51 and any(expected in m for m in messages), (expected, messages)
    if failure == "fatal":  # the nested FMU's own error message (a Discard's is a warning)
        assert any("failing on purpose" in m for m in messages)
