"""The compiled master (orchestrator.engine) against the Python reference master.

The contract (orchestrator/plan.py) is bit-identity: same operation order, same Newton
iterations, same IEEE arithmetic. So every comparison here is exact (``tobytes`` equality,
tolerance zero), never approximate.
"""

from pathlib import Path

import numpy as np
import pytest

from orchestrator import engine
from orchestrator.engine import library, run_plan
from orchestrator.master import run as python_run
from orchestrator.plan import LoopError, SignalError
from orchestrator.plan import make_plan
from orchestrator.system import load_system
from orchestrator.paths import CONFIGS_DIR

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = CONFIGS_DIR
# the eye loop on one rate, the idealised device: one algebraic loop through every block
EYE_SINGLE_RATE = ROOT / "tests" / "data" / "eye_single_rate.toml"


def plan_of(config, *overrides):
    return make_plan(load_system(config, overrides))


def run_with(plan, runner, **kwargs):
    plan.instantiate()
    try:
        return runner(plan, progress=False, **kwargs)
    finally:
        plan.free()


def assert_same(a, b):
    assert a.data.shape == b.data.shape
    assert a.data.tobytes() == b.data.tobytes()
    assert a.times.tobytes() == b.times.tobytes()
    assert a.stats == b.stats


CASES = [
    (CONFIGS / "section5.toml", ("simulation.stop=1.0",)),
    (CONFIGS / "eye_surgery.toml", ("simulation.stop=1.0",)),
    (CONFIGS / "msd.toml", ("simulation.stop=1.0",)),
    (CONFIGS / "variants" / "section5_pd.toml", ("simulation.stop=1.0",)),
    (CONFIGS / "variants" / "section5_direct.toml", ("simulation.stop=1.0",)),
    # a time-varying channel: jitter, packet loss and a noise disturbance (seeded)
    (CONFIGS / "section5.toml", ("simulation.stop=1.0", "components.channel.jitter1=0.002",
                                 "components.channel.loss2=0.1", 'components.channel.d_kind="noise"',
                                 "components.channel.d_amplitude=0.01")),
    # Jacobi adds a step of delay per connection: this loop then diverges after ~0.5 s
    (CONFIGS / "section5.toml", ("simulation.stop=0.3", "simulation.method=\"jacobi\"")),
    # the TDPA controllers (a nonlinear loop: clips switching under jitter and loss, and the
    # piecewise-linear position-force controllers that take Newton several iterations)
    (CONFIGS / "variants" / "eye_tdpa_wave.toml", ("simulation.stop=1.0",
                                                   "components.channel.jitter1=0.003",
                                                   "components.channel.loss2=0.1")),
    (CONFIGS / "variants" / "eye_tdpa_direct.toml", ("simulation.stop=1.0",)),
]


@pytest.mark.parametrize("config,overrides", CASES,
                         ids=["section5", "eye_surgery", "msd", "pd", "direct", "channel-jitter-loss",
                              "jacobi", "tdpa-wave-jitter-loss", "tdpa-direct"])
def test_compiled_equals_python_master_exactly(fmus, config, overrides):
    """Same rows, statistics and (for a variant that diverges) the same error at the same point."""
    plan = plan_of(config, *overrides)
    expected = run_with(plan, python_run)
    actual = run_with(plan, run_plan)
    if config.parent == CONFIGS and "jacobi" not in "".join(overrides):  # the shipped loops run
        assert expected.error is None and actual.data.shape == (plan.n_steps + 1, len(plan.record))
    assert str(actual.error) == str(expected.error)
    assert_same(actual, expected)


def test_loop_statistics_match_the_linear_loop(fmus):
    """These FMUs are linear, so an exact Jacobian converges in one Newton iteration. The one of
    t = 0 lacks the feedthrough that needs a step size (trapezoidal HSI, the environment's mass
    term): at the second point it falls short once and is replaced, then it holds."""
    plan = plan_of(EYE_SINGLE_RATE, "simulation.stop=0.5")
    trace = run_with(plan, run_plan)
    (loop,) = trace.stats["loops"]
    assert loop["jacobians"] == 2
    assert loop["max_iterations_per_point"] == 2
    assert plan.n_steps <= loop["newton_iterations"] <= plan.n_steps + 2


def test_chunk_boundaries_do_not_change_the_result(fmus, monkeypatch):
    plan = plan_of(CONFIGS / "section5.toml", "simulation.stop=0.2")
    whole = run_with(plan, run_plan)
    monkeypatch.setattr(engine, "CHUNK", 7)  # 201 points: 28 full chunks and a partial one
    chunked = run_with(plan, run_plan)
    assert_same(chunked, whole)


def test_records_into_a_given_array(fmus):
    plan = plan_of(CONFIGS / "section5.toml", "simulation.stop=0.1")
    out = np.full((plan.n_steps + 1, len(plan.record)), np.nan)
    trace = run_with(plan, run_plan, out=out)
    assert np.shares_memory(trace.data, out)
    assert np.isfinite(out).all()
    with pytest.raises(ValueError, match="shape"):
        run_with(plan, run_plan, out=np.empty((3, 3)))


def test_a_non_finite_output_is_reported_by_the_fmu_that_produced_it(fmus):
    """A step of x_d to 1e308 at t = 0.5 makes the hand's force overflow to inf: the masters stop
    at the Get that reads it (before any FMU is handed it), naming the Human's output, the step
    and the time; both at the same point, with the same message."""
    plan = plan_of(CONFIGS / "section5.toml", "simulation.stop=1.0",
                   'components.human.profile="step"', "components.human.amplitude=1e308",
                   "components.human.t_start=0.5")
    expected = run_with(plan, python_run)
    actual = run_with(plan, run_plan)
    assert isinstance(actual.error, SignalError)
    assert (actual.error.instance, actual.error.variable, actual.error.causality) == \
        ("human", "f_h", "output")
    assert actual.error.value == float("inf") and actual.error.step == 1000
    assert "output human.f_h = inf at step 1000 (t = 0.5 s)" in str(actual.error)
    assert str(actual.error) == str(expected.error)
    assert_same(actual, expected)
    assert actual.data.shape[0] == 1000  # rows 0 .. 999: the point that failed is not recorded


def test_a_loop_that_does_not_converge_is_reported(fmus):
    """A tolerance no residual can meet: Newton stops after max_iterations at the same point."""
    plan = plan_of(CONFIGS / "section5.toml", "simulation.stop=0.5",
                   "simulation.loop_tolerance=1e-300", "simulation.loop_max_iterations=3")
    expected = run_with(plan, python_run)
    actual = run_with(plan, run_plan)
    assert isinstance(actual.error, LoopError) and isinstance(expected.error, LoopError)
    message = str(actual.error)
    assert message == str(expected.error)  # the same failure, point and iteration count
    assert "did not converge" in message and "scattering_r.xdot_s" in message
    assert "after 3 Newton iterations" in message  # exactly max_iterations, not one more
    failed_at = plan.start + len(actual.times) * plan.step  # the point after the last row
    assert f"t = {failed_at:.6g} s" in message
    assert_same(actual, expected)


def test_the_library_is_rebuilt_when_the_source_changes(tmp_path, monkeypatch):
    source = tmp_path / "engine.c"
    source.write_text(library.SOURCE.read_text())
    monkeypatch.setattr(library, "SOURCE", source)
    monkeypatch.setenv("TELECOSIM_CACHE_DIR", str(tmp_path / "cache"))
    first, built = library.build_engine()
    assert built and first.is_file()
    assert library.build_engine() == (first, False)
    source.write_text(source.read_text() + "\n/* edited */\n")
    second, built = library.build_engine()
    assert built and second != first and second.is_file()
    assert not first.exists()  # the stale library is removed


def test_a_missing_compiler_is_a_build_error(tmp_path, monkeypatch):
    """No gcc on the PATH: a BuildError that says so (not a FileNotFoundError traceback),
    which available() turns into a warning."""
    from orchestrator.build import BuildError

    monkeypatch.setenv("TELECOSIM_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(BuildError, match="gcc was not found"):
        library.build_engine()
    with pytest.warns(RuntimeWarning, match="gcc was not found"):
        assert not engine.available()
    assert list((tmp_path / "cache" / "engine").iterdir()) == []  # no partial library left


@pytest.mark.parametrize("damage", ["record", "initial", "slots", "instance", "tears"])
def test_an_inconsistent_plan_is_refused_before_the_c_code_runs(fmus, damage):
    """Indices out of range would read or write outside the C tables: a ValueError instead."""
    import dataclasses

    from orchestrator.plan import Get, SolveLoop

    plan = plan_of(CONFIGS / "section5.toml", "simulation.stop=0.01")
    k, loop = next((k, op) for k, op in enumerate(plan.point) if isinstance(op, SolveLoop))
    j, get = next((j, op) for j, op in enumerate(loop.ops) if isinstance(op, Get))
    if damage == "record":
        plan = dataclasses.replace(plan, record=np.array([plan.n_slots]))
    elif damage == "initial":
        plan = dataclasses.replace(plan, initial=plan.initial[:-1])
    elif damage == "tears":
        plan.point[k] = dataclasses.replace(loop, computed=loop.computed[:-1])
    else:
        bad = (dataclasses.replace(get, slots=get.slots + (0,)) if damage == "slots"
               else dataclasses.replace(get, instance=len(plan.instances)))
        plan.point[k] = dataclasses.replace(loop, ops=loop.ops[:j] + (bad,) + loop.ops[j + 1:])
    with pytest.raises(ValueError, match="inconsistent plan"):
        run_with(plan, run_plan)



def test_the_python_enums_mirror_engine_h():
    """Every named code of engine.h (``enum EngineOpKind``, ``EngineCode``, ``EngineFunction``)
    has its Python IntEnum member of the same value, and no member is missing on either side
    (the header parsed as text: the names and values as the C compiler reads them)."""
    import re

    text = library.HEADER.read_text()
    mirrors = {"EngineOpKind": (engine.OpKind, "OP_"), "EngineCode": (engine.Code, "ENGINE_"),
               "EngineFunction": (engine.Function, "FN_")}
    for tag, (python, prefix) in mirrors.items():
        body = re.search(rf"enum {tag}\s*{{(.*?)}};", text, re.S)
        assert body, f"enum {tag} is not in engine.h"
        body = re.sub(r"/\*.*?\*/", "", body.group(1), flags=re.S)
        in_c = {name.removeprefix(prefix): int(value)
                for name, value in re.findall(r"(\w+)\s*=\s*(\d+)", body)}
        assert in_c == {member.name: member.value for member in python}, tag
