"""Multi-rate plans ([simulation.substeps], orchestrator/plan.py "Multi-rate"): validation, the
two masters bit for bit, the substep semantics against single-rate runs, faults in a substep."""

import warnings
from pathlib import Path

import numpy as np
import pytest

from orchestrator.config import ConfigError
from orchestrator.engine import run_plan
from orchestrator.master import run as python_run
from orchestrator.paths import CONFIGS_DIR
from orchestrator.plan import SignalError, SolveLoop, make_plan
from orchestrator.simulation import SimulationError, simulate
from orchestrator.system import ConfigWarning, load_system

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

EYE = Path(__file__).parent / "data" / "eye_single_rate.toml"  # trapezoid, single rate
FAST = ["simulation.substeps.human=10", "simulation.substeps.hsi=10"]
SHORT = ["simulation.stop=0.3"]


def plan_of(config, overrides):
    return make_plan(load_system(config, overrides))


def run_with(plan, runner):
    plan.instantiate()
    try:
        return runner(plan, progress=False)
    finally:
        plan.free()


def test_the_hand_and_the_device_form_one_fast_group_with_its_own_loop():
    plan = plan_of(EYE, [*SHORT, *FAST])
    names = [inst.name for inst in plan.instances]
    group, = plan.groups
    assert group.n == 10 and [names[i] for i in group.do_step] == ["human", "hsi"]
    assert [names[i] for i in plan.do_step] == ["scattering_l", "channel", "scattering_r",
                                                 "teleoperator", "environment"]
    # the trapezoidal device feeds its force through: the hand and the device are a loop of their own
    loop, = group.point
    assert isinstance(loop, SolveLoop)
    assert set(loop.signals) == {"human.f_h", "hsi.x_m", "hsi.xdot_m"}
    # nothing from outside the group is set in a substep (the zero-order hold)
    inside = {names.index("human"), names.index("hsi")}
    assert {op.instance for op in loop.ops} <= inside


@pytest.mark.parametrize("overrides", [
    [],                                                   # the hand-device loop in the substeps
    ['components.hsi.scheme="zoh"'],                      # no loop: the hand acts on the state
    ["simulation.substeps.human=3", "simulation.substeps.hsi=3",
     "simulation.substeps.environment=7", "simulation.substeps.teleoperator=7"],  # two groups
], ids=["trapezoid", "zoh", "two-groups"])
def test_compiled_equals_python_master_exactly(fmus, overrides):
    plan = plan_of(EYE, [*SHORT, *FAST, *overrides])
    expected, actual = run_with(plan, python_run), run_with(plan, run_plan)
    assert expected.error is None and actual.error is None
    assert actual.data.tobytes() == expected.data.tobytes()
    assert actual.stats == expected.stats
    # the group's loop is solved at each of the 9 later substeps of every step
    if not overrides:
        assert expected.stats["loops"][1]["newton_iterations"] >= 9 * plan.n_steps


def test_n_equal_to_one_everywhere_is_the_single_rate_plan(fmus):
    single = plan_of(EYE, SHORT)
    ones = plan_of(EYE, [*SHORT, "simulation.substeps.human=1", "simulation.substeps.hsi=1"])
    assert ones.groups == [] and ones.point == single.point and ones.do_step == single.do_step
    assert run_with(ones, run_plan).data.tobytes() == run_with(single, run_plan).data.tobytes()


# the hand and the device alone, pushed by a constant force f_m: nothing outside the group
# changes, so the zero-order hold is exact and n substeps of h/n are a single-rate run at h/n
# (the device's outputs depend on f_h in its ModelStructure, so hand and device are a loop; its
# Newton solve is taken to 1e-14 so that the two runs' solves, from different Jacobians, agree
# to rounding rather than to the default loop_tolerance of 1e-10)
GROUP = {"simulation": {"stop": 0.2, "step": 0.001, "loop_tolerance": 1e-14},
         "components": {"human": {"fmu": "Human", "profile": "sine", "amplitude": 0.01,
                                  "frequency": 40.0},
                        "hsi": {"fmu": "HSI", "f_m": 3.0}},
         "connections": ["human.f_h -> hsi.f_h", "hsi.x_m -> human.x_m",
                         "hsi.xdot_m -> human.xdot_m"],
         "record": {"signals": ["hsi.x_m", "hsi.xdot_m", "human.f_h"]}}


def group_config(n, scheme="trapezoid", profile="sine", **simulation):
    config = {**GROUP, "simulation": {**GROUP["simulation"], **simulation}}
    config["components"] = {"human": {**GROUP["components"]["human"], "profile": profile},
                            "hsi": {**GROUP["components"]["hsi"], "scheme": scheme}}
    if n:
        config["simulation"]["substeps"] = {"human": n, "hsi": n}
    return config


@pytest.mark.parametrize("scheme", ["trapezoid", "zoh"])
def test_an_isolated_group_is_the_single_rate_run_at_the_substep(fmus, scheme):
    """Tolerance 1e-12 of each signal's peak: the two runs differ only in the rounding of the
    substep times (t_k + j h/n against k' h/n), which the Human's sine sees, and in the loop's
    Newton solves (1e-14); observed 1e-14."""
    n = 10
    multi = simulate(group_config(n, scheme), progress=False)
    single = simulate(group_config(0, scheme, step=0.001 / n), progress=False)
    assert len(multi.times) == 201 and len(single.times) == 2001
    for name in multi.names:
        reference = single[name][::n]
        assert np.max(np.abs(multi[name] - reference)) <= 1e-12 * np.max(np.abs(reference)), name
    # and it is not the single-rate run at h (the substeps do change the result)
    coarse = simulate(group_config(0, scheme), progress=False)
    assert np.max(np.abs(coarse["human.f_h"] - multi["human.f_h"])) > 1e-6


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_a_signal_out_of_bounds_in_a_substep_names_the_substep_and_its_time(fmus, engine):
    """The hand holds still (x_d = 0) against f_m = 3 N: its force grows from 0 towards 3 N and
    first exceeds the bound between two communication points. The error names that substep,
    as the single-rate run at h/n finds it (the index of its first |f_h| > bound is k n + j)."""
    n, bound = 10, 2.5
    single = simulate(group_config(0, "zoh", "constant", step=0.001 / n), progress=False)
    first = int(np.argmax(np.abs(single["human.f_h"]) > bound))
    k, j = divmod(first, n)
    assert j > 0  # (the case tests a substep, not a communication point)
    with pytest.raises(SimulationError) as info:
        simulate(group_config(n, "zoh", "constant", divergence_bound=bound), engine=engine,
                 progress=False)
    error = info.value.result.error
    assert isinstance(error, SignalError) and (error.instance, error.variable) == ("human", "f_h")
    assert (error.step, error.substep) == (k, j)
    assert error.time == pytest.approx(single.times[first], abs=1e-15)
    assert f"at step {k}, substep {j} (t = {single.times[first]:.6g} s)" in str(error)
    assert len(info.value.result.times) == k + 1  # row k was recorded before its substeps
    assert error.details()["substep"] == j


def _config_text(tmp_path, table):
    text = EYE.read_text().replace("[components.human]", f"{table}\n\n[components.human]", 1)
    path = tmp_path / "eye.toml"
    path.write_text(text)
    return path, text


@pytest.mark.parametrize("table, key, message", [
    ("[simulation.substeps]\nhand = 10", "simulation.substeps.hand", "unknown instance 'hand'"),
    ("[simulation.substeps]\nhsi = 0", "simulation.substeps.hsi", "must be >= 1"),
    ("[simulation.substeps]\nhsi = 2.5", "simulation.substeps.hsi", "must be an integer"),
    ("[simulation.substeps]\nhsi = true", "simulation.substeps.hsi", "must be a number"),
    ("[simulation.substeps]\nhuman = 10\nhsi = 5", "simulation.substeps.hsi",
     "substepped at different rates"),
    ("[simulation.substeps]\nhsi = 100000", "simulation.substeps.hsi", "limits.substeps"),
], ids=["unknown", "zero", "fraction", "boolean", "different-rates", "limit"])
def test_a_bad_substeps_table_is_a_config_error_with_its_line_and_fix(tmp_path, table, key, message):
    path, text = _config_text(tmp_path, table)
    with pytest.raises(ConfigError, match=message) as info:
        load_system(path)
    error = info.value
    assert error.key == key and error.fix and error.path == path
    name = key.split(".")[-1]
    line = next(n for n, row in enumerate(text.splitlines(), 1) if row.startswith(f"{name} = "))
    assert error.line == line


def test_jacobi_has_no_multi_rate_plan():
    with pytest.raises(ConfigError, match="jacobi") as info:
        load_system(EYE, [*FAST, 'simulation.method="jacobi"'])
    assert info.value.key == "simulation.substeps" and "gauss-seidel" in info.value.fix


# ---------------------------------------------------------------- the sampled loop

W_HAND = 30.0  # rad/s
SINE = ['components.human.profile="sine"', f"components.human.frequency={W_HAND}",
        "components.human.amplitude=0.001"]


def sine_inputs(loop, times):
    """The Human's intended motion at every communication point and every substep."""
    n = loop.substeps.get("human", 1)
    inputs = {}
    for j in range(n):
        t = times + j * (loop.h / n)
        tag = f"@{j}" if j else ""
        x = 0.001 * np.sin(W_HAND * t)
        inputs |= {f"human.x_d{tag}": x, f"human.xdot_d{tag}": 0.001 * W_HAND * np.cos(W_HAND * t),
                   f"human.xddot_d{tag}": -W_HAND ** 2 * x}
    return inputs


@pytest.mark.parametrize("overrides", [
    [],
    ['components.hsi.scheme="zoh"'],
    ["components.human.m_h=0.05", "components.hsi.x0=0.001", "components.hsi.v0=0.01"],
    ["simulation.substeps.environment=7", "simulation.substeps.teleoperator=7"],
], ids=["trapezoid", "zoh", "hand-mass", "two-groups"])
def test_the_sampled_loop_reproduces_a_multirate_cosimulation(fmus, overrides):
    """As tests/test_analysis_sampled.py for the single-rate plan, and with its tolerance: both
    compute the same linear recursion, up to rounding and the Newton solves, which stop at a
    residual <= loop_tolerance (1e-10) relative to 1 + |tear|: 1e-9 of each signal's peak."""
    from orchestrator.analysis.sampled import sampled_loop

    overrides = [*SHORT, *FAST, *SINE, *overrides]
    loop = sampled_loop(load_system(EYE, overrides))
    record = ",".join(f'"{name}"' for name in loop.output_names)
    result = simulate(EYE, [*overrides, f"record.signals=[{record}]"], progress=False)
    model = loop.simulate(sine_inputs(loop, result["time"]))
    for j, name in enumerate(loop.output_names):
        reference = result[name]
        assert np.max(np.abs(model[:, j] - reference)) <= 1e-9 * np.max(np.abs(reference)), name
    # and the single-rate model does not (the substeps change the loop by more than that)
    single = sampled_loop(load_system(EYE, [*SHORT, *SINE, *overrides[len(SHORT) + len(FAST) + len(SINE):]]))
    if not overrides[-1].startswith("simulation.substeps"):
        other = single.simulate(sine_inputs(single, result["time"]))
        column = loop.output_names.index("hsi.xdot_m")
        assert np.max(np.abs(other[:, column] - result["hsi.xdot_m"])) > 1e-6 * np.max(np.abs(result["hsi.xdot_m"]))


# The continuous hand on the device, m_d xddot = -(b_d + B_h) xdot - K_h x - f_m (x_d = 0, the
# Human's and the HSI's defaults), discretised exactly with f_m held over the loop's step (the
# DAC): what a multi-rate plan approaches as n grows. Its substeps hold the hand's force over
# h/n while the device integrates exactly under it: a splitting of order 1 (local error
# (h/n)^2, n of them per step), so the error times n tends to a constant. Observed: n err(n)
# within 3 % of n = 20's from n = 2 on; the tests allow 10 %.
K_H, B_H, M_D, B_D = 1000.0, 50.0, 0.5, 2.0
ORDERS = (1, 2, 5, 10, 20)


def continuous_hand(h):
    import scipy.signal

    a = np.array([[0.0, 1.0], [-K_H / M_D, -(B_D + B_H) / M_D]])
    b = np.array([[0.0], [-1.0 / M_D]])
    phi, gamma, *_ = scipy.signal.cont2discrete((a, b, np.eye(2), np.zeros((2, 1))), h, "zoh")
    return phi, gamma


def assert_first_order(errors):
    errors = np.array(errors)
    assert np.all(np.diff(errors) < 0)
    scaled = errors * np.array(ORDERS)
    assert np.all(np.abs(scaled[1:] / scaled[-1] - 1) <= 0.10), scaled


def test_the_device_under_a_held_force_converges_to_the_continuous_hand_at_first_order():
    from orchestrator.analysis.sampled import sampled_loop

    h = 0.001
    phi, gamma = continuous_hand(h)
    errors = []
    for n in ORDERS:
        config = {"simulation": {"stop": 0.01, "step": h, "substeps": {"human": n, "hsi": n}},
                  "components": {"human": {"fmu": "Human", "profile": "constant"},
                                 "hsi": {"fmu": "HSI", "scheme": "zoh"}},
                  "connections": ["human.f_h -> hsi.f_h", "hsi.x_m -> human.x_m",
                                  "hsi.xdot_m -> human.xdot_m"]}
        loop = sampled_loop(load_system(config))
        assert loop.state_names == ["hsi.x_handle", "hsi.xdot_handle"]
        held = loop.B[:, [loop.input_names.index("hsi.f_m")]]
        errors.append(np.linalg.norm(loop.A - phi) + np.linalg.norm(held - gamma) / h)
    assert_first_order(errors)


def test_the_loops_spectral_radius_converges_to_that_of_the_continuous_hand():
    """configs/eye_surgery.toml with the device's zoh scheme: the rest of the loop (scattering,
    channel, teleoperator, tissue) from xdot_m to f_m at the loop's rate, joined to the exact
    discretisation of the continuous hand on the device."""
    from orchestrator.analysis.sampled import sampled_loop
    from orchestrator.config import load_document

    doc = load_document(EYE)
    rest = {"simulation": doc.data["simulation"],
            "components": {k: v for k, v in doc.data["components"].items() if k not in ("human", "hsi")},
            "connections": [c for c in doc.data["connections"] if "human" not in c and "hsi" not in c]}
    side = sampled_loop(load_system(rest))
    i, o = side.input_names.index("scattering_l.xdot_m"), side.output_names.index("scattering_l.f_m")
    phi, gamma = continuous_hand(side.h)
    velocity = np.array([[0.0, 1.0]])  # xdot_m at t_k: the device's state (zoh)
    joined = np.block([[phi + gamma * side.D[o, i] @ velocity, gamma @ side.C[[o]]],
                       [side.B[:, [i]] @ velocity, side.A]])
    eigenvalues = np.linalg.eigvals(joined)
    drift = np.abs(eigenvalues - 1.0) < 1e-8  # x_s, x_e and the force offset (as drift_modes)
    assert np.sum(drift) == 3
    reference = np.max(np.abs(eigenvalues[~drift]))
    errors = []
    for n in ORDERS:
        loop = sampled_loop(load_system(EYE, ['components.hsi.scheme="zoh"',
                                              f"simulation.substeps.human={n}",
                                              f"simulation.substeps.hsi={n}"]))
        errors.append(loop.spectral_radius() - reference)
    assert errors[-1] > 0 and errors[-1] < 2e-6  # (observed 1.85e-6; 3.9e-5 at n = 1)
    assert_first_order(errors)


# ---------------------------------------------------------------- commands

def test_run_explain_prints_the_plan_with_its_loops_and_substeps_and_runs_nothing(tmp_path):
    from click.testing import CliRunner

    from orchestrator.cli import main

    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["run", str(EYE), "--explain", "--out", str(out),
                                       *sum((["--set", o] for o in FAST), [])])
    assert result.exit_code == 0, result.output
    text = result.output
    assert "human         Human            step/10 = 0.0001 s (fast group)" in text
    assert "scattering_l  ScatteringLeft   step = 0.001 s" in text
    # the point's loop, with its tears and Newton settings
    assert ("algebraic loop through human.f_h, hsi.x_m, hsi.xdot_m, scattering_l.u_l" in text
            and "tolerance 1e-10, at most 20 iterations" in text)
    # the fast group: its substeps, its own loop, what it holds and what is sampled from it
    assert "fast group 1 (human, hsi): 10 substeps of 0.0001 s at t_kj = t_k + j * 0.0001 s" in text
    assert "algebraic loop through human.f_h, hsi.x_m, hsi.xdot_m: Newton on the tear human.f_h" in text
    assert "held from t_k (zero-order hold): scattering_l.f_m->hsi.f_m" in text
    assert "sampled at t_k only: hsi.xdot_m->scattering_l.xdot_m" in text
    assert not out.exists()  # nothing ran, nothing written


def test_export_ssp_refuses_a_multirate_config_and_points_to_export_fmu(tmp_path):
    from orchestrator.ssp import export_ssp

    with pytest.raises(ConfigError, match="SSP 1.0 has no multi-rate") as info:
        export_ssp(EYE, tmp_path / "eye.ssp", FAST)
    assert info.value.key == "simulation.substeps" and "export-fmu" in info.value.fix
    assert not (tmp_path / "eye.ssp").exists()


@pytest.fixture(scope="module")
def multirate_fmu(tmp_path_factory, fmus):
    from orchestrator.system_fmu import export_fmu

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConfigWarning)
        return export_fmu(EYE, tmp_path_factory.mktemp("system") / "eye.fmu", [*SHORT, *FAST])


@pytest.mark.parametrize("step", [0.001, 0.003])
def test_the_system_fmu_carries_the_substeps_bit_for_bit(multirate_fmu, step):
    """fmpy steps the exported FMU (by the config's step, and by 3 of them at once) and gets
    `telecosim run`'s record bit for bit: the same plan file, the same compiled code."""
    from fmpy import simulate_fmu

    got = simulate_fmu(str(multirate_fmu), stop_time=0.3, step_size=step, output_interval=step)
    expected = simulate(EYE, [*SHORT, *FAST], progress=False)
    every = round(step / 0.001)
    single = simulate(EYE, SHORT, progress=False)
    for name in got.dtype.names[1:]:
        assert np.array_equal(got[name], expected[name][::every]), name
    assert not np.array_equal(got["hsi.xdot_m"], single["hsi.xdot_m"][::every])


@pytest.mark.parametrize("edit, message", [
    (lambda line: "0" + line[line.index(" "):], "a group's substeps are out of range"),
    (lambda line: line.rsplit(" ", 1)[0] + " 99", "a group's instance is out of range"),
    (lambda line: line.split(" ", 1)[0] + " 0 " + line.split(" ", 2)[2], "a group's operations are out of range"),
    (lambda line: line.replace(" steps 2 ", " steps 1 "), "expected 'parameters'"),
], ids=["n-zero", "instance", "first-op", "count"])
def test_the_plan_loader_refuses_a_damaged_group(multirate_fmu, tmp_path, edit, message):
    from fmpy import extract, simulate_fmu

    folder = extract(str(multirate_fmu), unzipdir=str(tmp_path / "fmu"))
    plan = tmp_path / "fmu" / "resources" / "system.plan"
    lines = plan.read_text().splitlines()
    at = lines.index("groups 1") + 1
    lines[at] = edit(lines[at])
    plan.write_text("\n".join(lines) + "\n")
    messages = []
    with pytest.raises(Exception):
        simulate_fmu(folder, stop_time=0.01, logger=lambda *args: messages.append(args[-1].decode()))
    assert any(message in m and "system.plan" in m for m in messages), messages
