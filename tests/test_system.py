"""The wired graph: feedthrough components, tearing, step order, and no hidden delay."""

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from orchestrator.paths import CONFIGS_DIR
from orchestrator.plan import Get, Set, SolveLoop, make_plan
from orchestrator.results import channel_group, power_ports
from orchestrator.simulation import simulate
from orchestrator.graph import feedthrough_graph, is_loop, strongly_connected, tear
from orchestrator.system import ConfigWarning, load_system

DATA = Path(__file__).parent / "data"
SECTION5 = DATA / "loop.toml"
# the eye loop on one rate: Jacobi has no multi-rate plan, so not the shipped eye's substeps
EYE_SINGLE_RATE = DATA / "eye_single_rate.toml"
DIRECT = CONFIGS_DIR / "variants" / "section5_direct.toml"
LOOP = {"scattering_l.u_l", "channel.u_r", "channel.v_l", "scattering_r.xdot_s",
        "scattering_r.v_r", "teleoperator.xdot_s", "teleoperator.f_e", "environment.f_e"}


def loops(system):
    nodes, edges = feedthrough_graph(system)
    return [c for c in strongly_connected(nodes, edges) if is_loop(c, edges)], edges


# The HSI and the human join the loop: the trapezoidal HSI completes its step with the forces
# of the point it is read at, so x_m and xdot_m depend on f_h and f_m directly
# (docs/components.md), and the human's f_h depends on x_m and xdot_m.
LOOP_WITH_OPERATOR = LOOP | {"human.f_h", "hsi.x_m", "hsi.xdot_m", "scattering_l.f_m"}


def test_section5_is_one_algebraic_loop():
    """The channel declares u_r(u_l) and v_l(v_r) feedthrough (needed for T = 0), so the
    scattering blocks, channel, teleoperator and environment form one loop at every step."""
    found, edges = loops(load_system(SECTION5))
    assert len(found) == 1
    assert {f"{i}.{v}" for i, v in found[0]} == LOOP_WITH_OPERATOR
    torn = tear(found[0], edges)
    # one tear per independent cycle (wave, environment, hsi <-> scattering_l, human <-> hsi):
    # a minimum feedback vertex set here
    assert len(torn) == 4


def flatten(ops):
    for op in ops:
        if isinstance(op, SolveLoop):
            yield from flatten(op.ops)
        else:
            yield op


def test_gauss_seidel_reads_every_output_after_its_inputs():
    """Walking the point's operations in order: every output read depends only on inputs
    already set at this point (from a computed slot or a loop's current guess), and every
    connected input is set by the end: no connection adds a delay."""
    system = load_system(SECTION5)
    plan = make_plan(system)
    names = [i.name for i in plan.instances]
    by_vr = {(c.name, p.vr, p.causality): p.name for c in system.components.values()
             for p in c.interface.ports.values()}
    computed = set()
    for op in plan.point:
        if isinstance(op, SolveLoop):
            computed |= set(op.unknowns)
    is_set = set()
    for op in flatten(plan.point):
        inst = names[op.instance]
        if isinstance(op, Set):
            is_set |= {(inst, by_vr[(inst, vr, "input")]) for vr in op.vrs}
            continue
        for vr in op.vrs:
            out = by_vr[(inst, vr, "output")]
            for inp in system.components[inst].interface.depends(out):
                assert (inst, inp) in is_set or (inst, inp) not in system.sources, (inst, out, inp)
    assert set(system.sources) <= is_set
    (solve,) = [op for op in plan.point if isinstance(op, SolveLoop)]
    assert set(solve.signals) == LOOP_WITH_OPERATOR
    assert len(solve.unknowns) == len(solve.computed) == 4
    assert all(isinstance(sub, (Get, Set)) for sub in solve.ops)


def test_jacobi_reads_everything_then_sets_everything():
    system = load_system(SECTION5, ['simulation.method="jacobi"'])
    plan = make_plan(system)
    assert len(plan.warnings) == 1 and "cannot solve the algebraic loop" in plan.warnings[0]
    kinds = [type(op) for op in plan.point]
    assert SolveLoop not in kinds
    first_set = kinds.index(Set)
    assert all(k is Get for k in kinds[:first_set]) and all(k is Set for k in kinds[first_set:])


def test_direct_force_reflection_loops_only_through_the_hsi():
    """Without scattering blocks the only feedthrough cycles pass through the HSI (its
    trapezoidal step makes x_m, xdot_m depend on the end-of-step forces)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        found, _ = loops(load_system(DIRECT))
    assert found and all(any(inst == "hsi" for inst, _ in comp) for comp in found)


def test_tearing_on_small_graphs():
    a, b, c = ("x", "a"), ("x", "b"), ("x", "c")
    # two cycles through b: a <-> b, b <-> c; tearing b alone breaks both
    edges = {a: [b], b: [a, c], c: [b]}
    (comp,) = strongly_connected([a, b, c], edges)
    assert sorted(comp) == [a, b, c] and tear(comp, edges) == [b]
    # a self-loop is a loop, a lone node is not
    assert is_loop([a], {a: [a]}) and not is_loop([a], {a: []})
    # order: sources first, ties by position
    assert strongly_connected([c, b, a], {a: [], b: [a], c: []}) == [[c], [b], [a]]


def test_power_ports_and_channel_of_section5():
    system = load_system(SECTION5)
    names = [p.name for p in power_ports(system)]
    assert names == ["hsi.xdot_m*human.f_h", "hsi.xdot_m*scattering_l.f_m",
                     "scattering_r.xdot_s*teleoperator.f_e", "teleoperator.xdot_s*environment.f_e"]
    assert channel_group(system) == {"scattering_l", "channel", "scattering_r"}


CHAIN = """
connections = [
  "human.xdot_d -> scattering_l.xdot_m",
  "scattering_l.u_l -> scattering_r.u_r",
  "scattering_r.v_r -> scattering_l.v_l",
]
[simulation]
stop = 0.05
step = 0.001
method = "{method}"
[components.human]
fmu = "Human"
profile = "ramp"
amplitude = 0.01
duration = 1.0
t_start = 0.0105
x_m = 0.0
xdot_m = 0.0
[components.scattering_l]
fmu = "ScatteringLeft"
b11 = 76.51
b12 = -2.8
b21 = -2.8
b22 = 4.28
theta = -1.4025422086044537
[components.scattering_r]
fmu = "ScatteringRight"
b11 = 76.51
b12 = -2.8
b21 = -2.8
b22 = 4.28
theta = -1.4025422086044537
f_e = 0.0
[record]
signals = ["human.xdot_d", "scattering_r.xdot_s", "scattering_l.f_m"]
"""


def chain(tmp_path, method, raise_errors=True):
    path = tmp_path / f"chain_{method}.toml"
    path.write_text(CHAIN.format(method=method))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate(path, engine="python", raise_errors=raise_errors)


def test_no_hidden_delay_through_a_chain_of_static_fmus(fmus, tmp_path):
    """A velocity step (the ramp's start, between t = 0.010 and 0.011) through M and M^-1 back
    to back (a static algebraic loop) arrives at the teleoperator side in the same step."""
    result = chain(tmp_path, "gauss-seidel")
    sent, arrived = result["human.xdot_d"], result["scattering_r.xdot_s"]
    assert np.flatnonzero(sent)[0] == 11
    assert np.flatnonzero(np.abs(arrived) > 1e-12)[0] == 11
    # equal up to the loop tolerance (1e-10 on the tears' relative residual, times the
    # conditioning of M): 2e-11 measured
    np.testing.assert_allclose(arrived, sent, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(result["scattering_l.f_m"], 0.0, atol=1e-9)


def test_jacobi_delays_each_connection_by_a_step(fmus, tmp_path):
    result = chain(tmp_path, "jacobi", raise_errors=False)
    # the delays make this static loop diverge: the run stops at the divergence bound
    assert result.summary["failure"]["kind"] == "signal" and len(result.times) > 20
    arrived = result["scattering_r.xdot_s"]
    # two connections from human to scattering_r's output (xdot_d -> xdot_m, u_l -> u_r),
    # one step each: the step sent at row 11 arrives at row 13
    assert np.flatnonzero(np.abs(arrived) > 1e-12)[0] == 13


def test_jacobi_on_an_algebraic_loop_warns_at_plan_time_and_in_the_summary():
    """The loop is algebraic and Jacobi does not iterate: said before the run, and kept in
    summary.json; the default method solves it and says nothing."""
    from orchestrator.simulation import simulate

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConfigWarning)
        result = simulate(EYE_SINGLE_RATE, ["simulation.stop=0.01", 'simulation.method="jacobi"'],
                          progress=False)
    shown = [str(w.message) for w in caught if issubclass(w.category, ConfigWarning)]
    assert len(shown) == 1, shown  # the Python API's top call shows it, once
    assert re.search(r'jacobi" cannot solve the algebraic loop of this system \(12 signals: human.f_h', shown[0])
    assert result.summary["warnings"] == shown
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConfigWarning)
        plan = make_plan(load_system(SECTION5))
    assert plan.warnings == []


def test_a_config_whose_choices_are_given_by_name_runs_as_by_value():
    """configs/eye_surgery.toml names its choices (mode = "wave", profile = "multisine"); by
    their items' values it is the same system and runs to the same record, bit for bit (the
    shipped configs' records are those of before the choices were Enumerations)."""
    by_name = simulate(CONFIGS_DIR / "eye_surgery.toml", ["simulation.stop=0.2"], progress=False)
    by_value = simulate(CONFIGS_DIR / "eye_surgery.toml",
                        ["simulation.stop=0.2", "components.scattering_l.mode=2",
                         "components.scattering_r.mode=2", "components.human.profile=7",
                         "components.teleoperator.mode=1"], progress=False)
    assert by_name.system.components["scattering_l"].values["mode"] == 2
    assert by_name.data.tobytes() == by_value.data.tobytes()


# ---------------------------------------------------------------- dependencies by parameter

def test_the_physical_hsi_takes_the_operator_out_of_the_loop():
    """scheme zoh: no HSI output but f_sensor depends on an input (depends_when of its spec), so
    the loop is the channel's and the slave's alone; with the physical pd slave too, the
    teleoperator and the environment leave it as well."""
    found, _ = loops(load_system(SECTION5, ['components.hsi.scheme="zoh"']))
    assert len(found) == 1 and {f"{i}.{v}" for i, v in found[0]} == LOOP
    both = ['components.hsi.scheme="zoh"', 'components.teleoperator.mode="pd"',
            'components.teleoperator.scheme="zoh"']
    found, _ = loops(load_system(SECTION5, both))
    members = {i for comp in found for i, _ in comp}
    assert members and not members & {"human", "hsi", "teleoperator", "environment"}
    system = load_system(SECTION5, ['components.hsi.scheme="zoh"'])
    ports = system.components["hsi"].interface
    assert ports.depends("x_m") == () and ports.depends("f_sensor") == ("f_h",)


def test_the_model_description_declares_the_dependencies_of_every_scheme(fmu):
    """FMI 2.0's dependencies are static: the modelDescription.xml keeps the trapezoidal
    scheme's (a superset, true in both), and an HSI loaded from its .fmu file plans with it."""
    from fmpy import read_model_description

    description = read_model_description(fmu("HSI"))
    depends = {u.variable.name: sorted(v.name for v in u.dependencies) for u in description.outputs}
    assert depends["x_m"] == depends["x_handle"] == ["f_h", "f_m"]
    system = load_system(SECTION5, [f'components.hsi.fmu="{fmu("HSI")}"',
                                    'components.hsi.scheme="zoh"'])
    assert set(system.components["hsi"].interface.depends("x_m")) == {"f_h", "f_m"}


def test_a_parameter_that_decides_the_dependencies_cannot_be_exported():
    from orchestrator.config import ConfigError

    with pytest.raises(ConfigError, match="decides which outputs of hsi depend") as error:
        load_system(SECTION5, ['export.parameters={scheme = "hsi.scheme"}'])
    assert "leave it out of [export] parameters" in str(error.value)


def test_depends_when_is_checked(tmp_path):
    from orchestrator.spec import SpecError, load_spec

    base = (Path(__file__).parents[1] / "components" / "HSI" / "spec.toml").read_text()
    for wrong, words in [('{ when = { scheme = "euler" }, depends = [] }', "item of an Enumeration"),
                         ('{ when = { m_d = "zoh" }, depends = [] }', "item of an Enumeration"),
                         ('{ when = { scheme = "zoh" }, depends = ["f_x"] }', "subset"),
                         ('{ scheme = "zoh" }', "each depends_when entry")]:
        path = tmp_path / wrong.replace(" ", "").replace('"', "")[:20] / "spec.toml"
        path.parent.mkdir()
        path.write_text(base.replace('depends_when = [{ when = { scheme = "zoh" }, depends = [] }]',
                                     f"depends_when = [{wrong}]", 1))
        with pytest.raises(SpecError, match=words):
            load_spec(path)
