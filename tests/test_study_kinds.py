"""The built-in study tasks on the shipped configs: the Fig. 7/8 study (small variant) on a
LocalCluster against a serial loop over the optimizer, evaluate_cost, and the co-simulation."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from orchestrator.cli import main
from orchestrator.config import ConfigError, load_document
from orchestrator.study import load_results, load_study, run_study
from orchestrator.study.expressions import evaluate, parse
from orchestrator.study.plots import heatmap_data
from orchestrator.paths import CONFIGS_DIR

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

SMALL = CONFIGS_DIR / "studies" / "fig7_fig8_small.toml"
MSD = CONFIGS_DIR / "msd.toml"
EYE = CONFIGS_DIR / "eye_surgery.toml"


def certified(b, k, cls, bounds):
    """The optimizer called directly on msd.toml with b and k set (the serial reference)."""
    from orchestrator.case import load_case
    from orchestrator.optimization import certified_optimum

    case = load_case(load_document(MSD, [f"components.environment.b={b!r}",
                                         f"components.environment.k={k!r}"]))
    return certified_optimum(case.env, case.T, cls, bounds, case.optimize["b_max"], case.grid).J



def one_axis_study(directory, base, path, values, task):
    """Write a study of one parameter ``path`` over ``values`` on ``base`` with the ``[task]``
    lines ``task``; return its file."""
    name = path.rsplit(".", 1)[-1]
    study = directory / "study.toml"
    study.write_text(f"""
[study]
base = {json.dumps(str(base))}
[[parameter]]
name = "{name}"
path = "{path}"
values = {json.dumps(values)}
[task]
{task}
""")
    return study

def test_fig7_fig8_small_matches_serial_loop_and_draws_heat_maps(tmp_path):
    """3 x 3 on a LocalCluster of 2 processes through the CLI: every J bit-identical to a
    serial loop over the optimizer; four heat maps covering the whole grid."""
    out = tmp_path / "fig"
    result = CliRunner().invoke(main, ["study", str(SMALL), "--out", str(out), "--workers", "2",
                                       "--batch-size", "2", "--no-progress"])
    assert result.exit_code == 0, result.output
    frame = load_results(out)
    assert len(frame) == 9 and set(frame.status) == {"ok"}
    for row in frame.itertuples():
        for cls in ("diagonal", "symmetric"):
            for bounds in ("nonneg", "signed"):
                assert getattr(row, f"J_{cls}_{bounds}") == certified(row.b, row.k, cls, bounds)
    study = load_study(SMALL)
    names = ["fig7_D_nonneg.png", "fig8_R_nonneg.png", "fig7_D_signed.png", "fig8_R_signed.png"]
    assert [spec["file"] for spec in study.plots] == names
    for spec in study.plots:
        assert (out / spec["file"]).stat().st_size > 0
        data = heatmap_data(study, frame, spec)
        assert data.x.tolist() == np.linspace(100.0, 2000.0, 3).tolist()
        assert data.y.tolist() == np.linspace(2000.0, 20000.0, 3).tolist()
        assert np.isfinite(data.z).all()


def test_evaluate_cost_equals_the_cost_function(tmp_path):
    from orchestrator.analysis.cost import cost
    from orchestrator.case import load_case

    M = [[2.0, 1.0], [-0.5, 0.8]]
    path = one_axis_study(tmp_path, MSD, "components.environment.k", [2000.0, 8000.0],
                          f'kind = "evaluate_cost"\nM = {M}')
    run_study(load_study(path), tmp_path / "out", workers=1, processes=False, progress=False)
    frame = load_results(tmp_path / "out")
    for row in frame.itertuples():
        case = load_case(load_document(MSD, [f"components.environment.k={row.k!r}"]))
        assert row.J == float(cost(np.array(M), case.env, case.grid, case.T))
        assert row.M == M


@pytest.mark.parametrize("task, key", [('kind = "optimize"\nclasses = [["diagonal"]]', "task.classes"),
                                       ('kind = "optimize"\nswarm_runs = -1', "task.swarm_runs"),
                                       ('kind = "optimize"\nsupply = "guess"', "task.supply"),
                                       ('kind = ["optimize"]', "task.kind")])
def test_optimize_option_mistakes_are_told_before_computing(tmp_path, task, key):
    """(A list where a name belongs used to be a TypeError: unhashable type.)"""
    path = one_axis_study(tmp_path, CONFIGS_DIR / "msd.toml", "components.environment.b", [100.0], task)
    with pytest.raises(ConfigError) as info:
        run_study(load_study(path), tmp_path / "out", workers=1, processes=False, progress=False)
    assert info.value.key == key and info.value.fix


@pytest.mark.parametrize("M", ["[[1.0, 0.0]]", "[[1.0, 0.0], [0.0, \"x\"]]", "3"])
def test_evaluate_cost_needs_a_2x2_M(tmp_path, M):
    path = one_axis_study(tmp_path, MSD, "components.environment.k", [2000.0],
                          f'kind = "evaluate_cost"\nM = {M}')
    with pytest.raises(ConfigError, match="2x2 matrix") as info:
        run_study(load_study(path), tmp_path / "out", workers=1, processes=False, progress=False)
    assert info.value.key == "task.M"


def test_cosim_metrics_equal_a_direct_simulation(tmp_path):
    """Two delays x wave variables: the stored metrics are those of simulate() itself."""
    from orchestrator.simulation import simulate

    path = tmp_path / "cosim.toml"
    path.write_text(f"""
[study]
base = {json.dumps(str(EYE))}
base_set = ["simulation.stop=0.5"]
[[parameter]]
name = "T"
paths = ["components.channel.T1", "components.channel.T2"]
factor = 0.5
values = [0.02, 0.04]
[task]
kind = "cosim"
impedance_at = [10.0]
""")
    run_study(load_study(path), tmp_path / "out", workers=1, processes=False, progress=False)
    frame = load_results(tmp_path / "out")
    assert set(frame.status) == {"ok"}, frame.error.tolist()
    for row in frame.itertuples():
        half = row.T / 2
        direct = simulate(EYE, ["simulation.stop=0.5", f"components.channel.T1={half!r}",
                                f"components.channel.T2={half!r}"], progress=False)
        assert row.peak_force == float(np.max(np.abs(direct["environment.f_e"])))
        assert row.channel_energy_final == float(direct["E:channel"][-1])
        assert row.sim_error is None and row.sim_time == pytest.approx(0.5, abs=1e-12)
        assert len(row.Zh_abs) == 1


@pytest.mark.parametrize("option, key", [
    ('force = "environment.force"', "task.force"),
    ('settling = {signal = "hsi.speed"}', "task.settling"),
    ('engine = "fast"', "task.engine"),
    ("impedance_at = [0.0, 10.0]", "task.impedance_at"),
    ('force = ["environment.f_e"]', "task.force"),                 # a TypeError before
    ('settling = {signal = "environment.f_e", band = 2.0}', "task.settling"),
    ('t_from = "late"', "task.t_from"),
    ('design = {class = "round"}', "task.design"),
])
def test_cosim_option_mistakes_are_told_before_computing(tmp_path, fmus, option, key):
    path = one_axis_study(tmp_path, EYE, "components.channel.T1", [0.01], f'kind = "cosim"\n{option}')
    with pytest.raises(ConfigError) as info:
        run_study(load_study(path), tmp_path / "out", workers=1, processes=False, progress=False)
    assert info.value.key == key and info.value.line == 10
    assert not (tmp_path / "out" / "results.sqlite").exists()


@pytest.mark.parametrize("path", sorted((CONFIGS_DIR / "studies").glob("*.toml")),
                         ids=lambda p: p.name)
def test_shipped_studies_are_valid(path):
    """Every shipped study loads, its task options and base config pass the checks made before
    a run, and its plots name its parameters."""
    from orchestrator.study import kinds

    study = load_study(path)
    assert study.points()
    if study.task["kind"] != "cosim":          # cosim's check builds the FMUs: covered above
        kinds.check(study)
    names = {p.name for p in study.parameters}
    for spec in study.plots:
        axes = ["x", "y"] if spec.get("kind", "heatmap") == "heatmap" else ["x"]
        assert {spec[axis] for axis in axes} <= names


def test_settling_time_of_a_first_order_step():
    """1 - exp(-t/tau) enters a 2 % band of its final value at tau ln 50 (to one sample)."""
    from orchestrator.study.kinds import settling_time

    tau, dt = 0.3, 1e-4
    t = np.arange(0.0, 30 * tau, dt)
    y = 1 - np.exp(-t / tau)
    # the final value is 1 - exp(-30) and the largest deviation |y(0) - final| = 1 - exp(-30)
    assert settling_time(t, y, 0.02) == pytest.approx(tau * np.log(50), abs=dt)
    assert settling_time(t, np.ones_like(t)) == 0.0


def test_force_growth_separates_growing_from_decaying_records():
    """exp(+t) sin grows (ratio ~ e^{3/4 T}), exp(-t) sin decays; a pure sine stays at ~1."""
    from orchestrator.study.kinds import force_growth

    t = np.linspace(0.0, 8.0, 8001)
    wave = np.sin(20.0 * t)
    assert force_growth(np.exp(t) * wave) == pytest.approx(np.exp(8.0 - 2.0), rel=0.05)
    assert force_growth(np.exp(-t) * wave) < 1e-2
    assert force_growth(wave) == pytest.approx(1.0, abs=1e-3)
    assert force_growth(np.zeros(100)) is None and force_growth(np.ones(4)) is None


def test_the_optimize_task_studies_the_family_and_wave_designs(tmp_path):
    """Issue 20.4: `classes = ["family", "wave"]` (the product's headline designs) over the
    delay. Each point's outputs are the optimizers' own (orchestrator.optimization family_optimum and
    wave_optimum called directly on the point's config: the same code, so equal to rounding,
    1e-12 relative); and wave variables are the family's member c = 0 when eps_e = 0, so the
    family's J is never above the wave optimum's (within the search tolerance, 1e-9)."""
    from orchestrator.case import load_case

    delays = [0.01, 0.05]
    path = one_axis_study(tmp_path, MSD, "components.channel.T1", delays,
                          'kind = "optimize"\nclasses = ["family", "wave"]\nbounds = ["signed"]')
    path.write_text(path.read_text() + '[[plot]]\nkind = "line"\nx = "T1"\nfile = "b.png"\n'
                    'y = ["B_wave[0][0] ** 2", "B_family_signed[1][1]"]\n')
    run = run_study(load_study(path), tmp_path / "out", workers=1, processes=False, progress=False)
    frame = load_results(tmp_path / "out")
    assert list(frame.status) == ["ok", "ok"]
    # a list output plotted by its elements (issue 20.4): B_wave = diag(sqrt b, 1/sqrt b)
    assert [p.name for p in run.plots] == ["b.png"] and run.plots[0].stat().st_size > 0
    squared = evaluate(parse("B_wave[0][0] ** 2"), frame, len(frame))
    assert np.allclose(squared, frame.impedance_wave, rtol=1e-12)
    # the list outputs plot checks know (orchestrator.study.shapes) are the lists stored
    from orchestrator.study.shapes import indexes_to_a_number

    lists = {c for c in frame.columns if isinstance(frame[c].iloc[0], list)}
    assert lists == {c for c in frame.columns if indexes_to_a_number("optimize", c)} == {
        "B_family_signed", "B_wave"}
    for row in frame.itertuples():
        case = load_case(load_document(MSD, [f"components.channel.T1={row.T1!r}"]))
        family, wave = case.family_optimum("signed"), case.wave_optimum()
        assert row.J_family_signed == pytest.approx(family.J, rel=1e-12)
        assert row.c_family_signed == pytest.approx(family.c, rel=1e-12, abs=1e-12)
        assert np.allclose(row.B_family_signed, family.B, rtol=1e-12)
        assert row.J_wave == pytest.approx(wave.J, rel=1e-12)
        assert row.impedance_wave == pytest.approx(wave.b, rel=1e-12)
        assert row.theta_deg_wave == pytest.approx(45.0, abs=1e-9)
        if row.eps_e == 0.0:
            assert row.J_family_signed <= row.J_wave * (1 + 1e-9)


@pytest.mark.parametrize("task, y, message, fix", [
    ('kind = "cosim"\nimpedance_at = "multisine"', "Zh_abs", "Zh_abs is a list per point",
     "write Zh_abs[0]"),
    ('kind = "optimize"', "J_symmetric_signed / B_symmetric_signed[0]",
     r"B_symmetric_signed is a list per point \(2 indexes", "write B_symmetric_signed[0][0]"),
    ('kind = "optimize"', "J_symmetric_signed[0]", "J_symmetric_signed is not a list output",
     "without an index"),
    ('kind = "evaluate_cost"', "M[0][0][0]", "M is a list per point", "write M[0][0]"),
])
def test_a_list_output_plotted_whole_is_told_when_the_study_is_read(tmp_path, task, y, message, fix):
    """Issue 20.4: a line of `Zh_abs` (a list per point) crashed with a traceback after every
    point was stored. A built-in kind's list output is plotted by an element; named whole (or a
    number indexed) it is an error with the plot's key and the fix when the study is read."""
    path = one_axis_study(tmp_path, MSD, "components.environment.k", [2000.0], task)
    path.write_text(path.read_text() + f'[[plot]]\nkind = "line"\nx = "k"\ny = "{y}"\n')
    with pytest.raises(ConfigError, match=message) as info:
        load_study(path)
    assert info.value.key == "plot[0].y" and fix in info.value.fix
    assert not (tmp_path / "out").exists()  # nothing computed
