"""telecosim experiment (orchestrator.experiment) against independent expectations: the sampled
loop's exact FRF and eq. (7) computed here, a mass-spring-damper's own parameters, the growth
of long co-simulated runs, the HSI's own discrete impedance, and the scale factors' algebra.

Short: each run takes a few designs of configs/eye_experiment.toml (10 s record, 2 s warm-up:
about 0.2 s of co-simulation and identification per design)."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import tomlkit
from click.testing import CliRunner

from orchestrator import identify
from orchestrator.analysis.impedance import displayed_impedance
from orchestrator.analysis.sampled import sampled_loop
from orchestrator.cli import main
from orchestrator.experiment import load_experiment, run_experiment
from orchestrator.system import load_system

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "eye_experiment.toml"
H = 1e-3
WAVE = ["components.scattering_l.mode=\"wave\"", "components.scattering_r.mode=\"wave\"",
        "components.scattering_l.b=10.0", "components.scattering_r.b=10.0"]


def run(out, overrides=(), names=(), config=CONFIG):
    """Run the experiment (no plots); return its report and experiment.json."""
    report = run_experiment(load_experiment(config, list(overrides), list(names)), out,
                            plots=False, progress=False)
    return report, json.loads((Path(out) / "experiment.json").read_text())


def design(document, name):
    return next(d for d in document["designs"] if d["name"] == name)


def frf(entry):
    return np.array(entry["frf"]["re"]) + 1j * np.array(entry["frf"]["im"])


@pytest.fixture(scope="module")
def shipped(tmp_path_factory, fmus):
    """The shipped experiment through the command, every output: wave variables, the diagonal
    optimum and direct force reflection."""
    out = tmp_path_factory.mktemp("experiment")
    result = CliRunner().invoke(main, ["experiment", str(CONFIG), "--out", str(out),
                                       "--design", "wave_b10", "--design", "diagonal_nonneg",
                                       "--design", "direct"])
    assert result.exit_code == 0, result.output
    return out, json.loads((out / "experiment.json").read_text()), result.output


def test_outputs(shipped):
    """Every file, the per-design fields, Tables 2 and 3 with the paper's printed values."""
    out, document, output = shipped
    for name in ("experiment.json", "table2.md", "table2.csv", "table3.md", "table3.csv",
                 "bode.png", "traces.png"):
        assert (out / name).stat().st_size > 0, name
    entry = design(document, "wave_b10")
    assert entry["stable"] is True and entry["identified"] and entry["skipped"] is None
    assert entry["warnings"] == []
    assert set(entry["ls3"]) == {"K", "D", "M", "c", "residual"}
    assert set(identify.PARAMETERS) | {"residual", "spread", "at_bound"} <= set(entry["fit6"])
    assert set(entry["rendering_error"]) == set(identify.PARAMETERS)
    assert len(entry["frf"]["w"]) == 29 and np.shape(entry["M"]) == (2, 2)
    rows = (out / "table2.csv").read_text().splitlines()
    assert rows[0] == "element,unit,original,paper: diagonal B,paper: symmetric B,diagonal_nonneg,wave_b10,direct"
    assert rows[1].startswith("M,g,8.2,10.87,9.24,") and rows[1].endswith(",unstable")
    assert (out / "table3.csv").read_text().splitlines()[1].startswith("M,32,12,")
    assert "direct: unstable" in output and "wrote experiment.json" in output


def test_frf_is_the_sampled_loops_and_eq7(shipped):
    """At the 29 excited bins the FRF identified from the co-simulation equals the sampled
    loop's exact discrete FRF (computed here from the design's system) to 1e-6 relative (the
    2 s warm-up leaves rho^2000 of the slowest mode: measured 3e-8 and 1e-8), and the
    continuous eq. (7) for the eye (identify.double_circuit) within 0.5 % and 0.5 deg (the
    Tustin warping and the backward-difference tissue mass: measured 0.17 %, 0.13 deg)."""
    _, document, _ = shipped
    for name, overrides in [("wave_b10", WAVE), ("diagonal_nonneg", None)]:
        entry = design(document, name)
        Z, w = frf(entry), np.array(entry["frf"]["w"])
        if overrides is None:  # the optimum's B and theta as the experiment applied them
            (b11, b12), (b21, b22) = entry["B"]
            values = dict(mode="'generalized'", b11=b11, b12=b12, b21=b21, b22=b22,
                          theta=math.radians(entry["theta_deg"]))
            overrides = [f"components.{side}.{key}={value}" for side in ("scattering_l", "scattering_r")
                         for key, value in values.items()]
        loop = sampled_loop(load_system(CONFIG, overrides))
        exact = (loop.frequency_response("human.x_d", "hsi.f_m", w)
                 / loop.frequency_response("human.x_d", "hsi.xdot_m", w))
        assert np.max(np.abs(Z / exact - 1)) < 1e-6, name
        Zh = displayed_impedance(np.array(entry["M"]), identify.double_circuit(identify.EYE, 1j * w),
                                 1j * w, 0.02)
        assert np.max(np.abs(np.abs(Z / Zh) - 1)) < 5e-3, name
        assert np.max(np.abs(np.angle(Z / Zh, deg=True))) < 0.5, name
        assert entry["checks"]["vs_sampled"] < 1e-6


def test_unstable_design_is_reported_unstable_and_grows(shipped):
    """Direct force reflection through 10 ms each way at 1 kHz: spectral radius 1.00397 > 1, so
    unstable, identification skipped with the reason; the 60 s free response of the
    co-simulation grows at ln(rho)/h within 1 % (measured 1e-4)."""
    _, document, _ = shipped
    entry = design(document, "direct")
    assert entry["stable"] is False and entry["spectral_radius"] > 1.001
    assert not entry["identified"] and entry["fit6"] is None and entry["frf"] is None
    assert entry["skipped"].startswith("not identified: unstable: spectral radius")
    long_run = entry["stability"]["long_run"]
    assert long_run["duration_s"] == pytest.approx(60.0)
    expected = math.log(entry["spectral_radius"]) / H
    assert long_run["growth_per_s"] == pytest.approx(expected, rel=0.01)


@pytest.mark.parametrize("T, stable", [(0.006, True), (0.0065, False)])
def test_near_boundary_designs_get_a_long_run(tmp_path, fmus, T, stable):
    """Direct force reflection with 6 ms (rho 0.99950) and 6.5 ms (rho 1.00020) each way: both
    within 1e-3 of 1, so both get a 60 s long run, whose growth is ln(rho)/h within 2 %
    (measured: the same to 4 digits). At 6.5 ms the 10 s record would have grown only by e^2;
    at 6 ms the record is identified, with a warning: rho^2000 = 0.37 of the start-up is left
    after the 2 s warm-up, and the FRF is percent-level off the exact one."""
    _, document = run(tmp_path, [f"components.channel.T1={T}", f"components.channel.T2={T}"],
                      ["direct"])
    entry = design(document, "direct")
    rho = entry["spectral_radius"]
    assert abs(rho - 1) <= 1e-3 and entry["stable"] is stable and (rho < 1) is stable
    assert "near the boundary" in entry["stability"]["verdict"]
    assert entry["stability"]["basis"] == "eigenvalues and long run"
    growth = entry["stability"]["long_run"]["growth_per_s"]
    assert growth == pytest.approx(math.log(rho) / H, rel=0.02)
    assert entry["identified"] is stable
    if stable:
        assert entry["checks"]["vs_sampled"] > 1e-3
        assert len(entry["warnings"]) == 1 and "start-up transient" in entry["warnings"][0]


def test_a_loop_the_sampled_model_cannot_represent_is_judged_by_the_long_run(tmp_path, fmus):
    """A channel with jitter is not LTI: no spectral radius; the long run alone decides, and the
    verdict says so (direct force reflection still grows, at about 4/s)."""
    _, document = run(tmp_path, ["components.channel.jitter1=0.0005"], ["direct"])
    entry = design(document, "direct")
    assert entry["spectral_radius"] is None and entry["stable"] is False
    assert entry["stability"]["basis"] == "long run (not modelled)"
    assert "jitter1" in entry["stability"]["not_linear"]
    assert "cannot model it" in entry["stability"]["verdict"]
    assert entry["stability"]["long_run"]["growth_per_s"] > 3.0


def test_experiment_is_deterministic(tmp_path, fmus):
    """Two runs of the same designs write byte-identical experiment.json files."""
    names = ["wave_b10", "direct"]
    run(tmp_path / "a", names=names)
    run(tmp_path / "b", names=names)
    assert (tmp_path / "a" / "experiment.json").read_bytes() == (tmp_path / "b" / "experiment.json").read_bytes()


def idealised_config(path: Path, doc=None) -> Path:
    """configs/eye_experiment.toml (or ``doc``) on the idealised device at one rate (HSI scheme
    trapezoid, no [simulation.substeps]): the HSI's ideal sensors, whose ``x_m`` is the
    trapezoidal integral of ``xdot_m`` as the environment's own, and a device whose discrete
    impedance is known in closed form."""
    doc = doc if doc is not None else tomlkit.parse(CONFIG.read_text())
    doc["simulation"].pop("substeps")
    doc["components"]["hsi"]["scheme"] = "trapezoid"
    path.write_text(tomlkit.dumps(doc))
    return path


def msd_config(path: Path, m: float, b: float, k: float) -> Path:
    """configs/eye_experiment.toml with a mass-spring-damper environment and no delay, on the
    idealised device (:func:`idealised_config`: LS3 reads x_m, which on the device as built is
    the exact sample of the handle's motion, not the environment's trapezoidal integral; M then
    moves by 1.7 %)."""
    doc = tomlkit.parse(CONFIG.read_text())
    doc["components"]["environment"] = {"fmu": "MassSpringDamper", "m": m, "b": b, "k": k}
    doc["components"]["channel"]["T1"] = doc["components"]["channel"]["T2"] = 0.0
    doc.pop("environment_family")
    return idealised_config(path, doc)


def test_zero_delay_identifies_the_environment(tmp_path, fmus):
    """No delay, wave variables: the hand feels the environment, and LS3 recovers a
    mass-spring-damper's K, D, M within 0.5 % (measured: K 6e-8, M 8e-6; D is raised by the
    environment's backward-difference mass, m w^2 h / 2 at each line: 0.29 %)."""
    m, b, k = 0.01, 20.0, 800.0
    _, document = run(tmp_path, names=["wave_b10"], config=msd_config(tmp_path / "msd.toml", m, b, k))
    ls3 = design(document, "wave_b10")["ls3"]
    for found, expected in ((ls3["K"], k), (ls3["D"], b), (ls3["M"], m)):
        assert found == pytest.approx(expected, rel=5e-3)


def test_handle_sensor_adds_the_device(tmp_path, fmus):
    """force = "f_sensor" (the HSI's handle sensor, f_sensor = f_h): what is identified is the
    displayed impedance plus the whole device, m_d s' + b_d with the trapezoidal HSI's
    s' = j (2/h) tan(w h/2), to 1e-6 relative (measured 1e-8). On the idealised device
    (:func:`idealised_config`); the device as built has no such closed form under the
    substepped hand."""
    config = idealised_config(tmp_path / "idealised.toml")
    _, document = run(tmp_path / "sensor", ['experiment.force="f_sensor"'], ["wave_b10"], config=config)
    _, shown = run(tmp_path / "displayed", [], ["wave_b10"], config=config)
    sensed, displayed = frf(design(document, "wave_b10")), frf(design(shown, "wave_b10"))
    w = np.array(design(document, "wave_b10")["frf"]["w"])
    device = 0.3 * 1j * (2 / H) * np.tan(w * H / 2) + 0.5
    np.testing.assert_allclose(sensed - displayed, device, rtol=1e-6)


def test_scaling(tmp_path, fmus):
    """Master-side scale factors in the left block: the hand feels s_v s_f Z_h
    (docs/components.md, "Scaling"). Against the unscaled loop (10 s warm-up, so that no
    transient is left in any record): a consistent pair (s_v = 0.1, s_f = 10) leaves the FRF
    (1e-12; measured 3e-15) and the spectral radius (1e-12) as they are; an inconsistent pair
    (s_v = 0.1, s_f = 20) doubles the FRF (1e-12) and every double-circuit parameter (1e-5: the
    fit is ill-conditioned, d the weakest direction, measured 8e-7) and moves the eigenvalues."""
    found = {}
    for s_v, s_f in ((1.0, 1.0), (0.1, 10.0), (0.1, 20.0)):
        _, document = run(tmp_path / str(s_f), ["experiment.warmup=10.0", f"components.scattering_l.s_v={s_v}",
                                                f"components.scattering_l.s_f={s_f}"], ["wave_b10"])
        found[s_f] = design(document, "wave_b10")
    plain, consistent, doubled = found[1.0], found[10.0], found[20.0]
    assert consistent["scale"] == pytest.approx(1.0) and doubled["scale"] == pytest.approx(2.0)
    np.testing.assert_allclose(frf(consistent), frf(plain), rtol=1e-12)
    assert consistent["spectral_radius"] == pytest.approx(plain["spectral_radius"], abs=1e-12)
    np.testing.assert_allclose(frf(doubled), 2 * frf(plain), rtol=1e-12)
    for name in identify.PARAMETERS:
        assert doubled["fit6"][name] == pytest.approx(2 * plain["fit6"][name], rel=1e-5)
    assert abs(doubled["spectral_radius"] - plain["spectral_radius"]) > 1e-4


MISTAKES = [
    ("warmup = 2.0", "warmpu = 2.0", r"\[experiment\.warmpu\] unknown key 'warmpu'.*Fix: use one of warmup"),
    ('bounds = "nonneg"\n', 'bound = "nonneg"\n', r"\[experiment\.design\[0\]\.bound\] unknown key 'bound'"),
    ('recipe = "optimum"', 'recipe = "optimal"', r"\[experiment\.design\[0\]\.recipe\] must be one of optimum, eq4"),
    ("record = 10.0", "record = 15.0", r"\[experiment\.record\] .*not a whole number of periods"),
    ('name = "table1_eq4"\nrecipe = "eq4"\nB = [[76.51, -2.8], [-2.8, 4.28]]',
     'name = "table1_eq4"\nrecipe = "eq4"', r"\[experiment\.design\[4\]\] recipe 'eq4' needs B"),
]


@pytest.mark.parametrize("old, new, message", MISTAKES, ids=["key", "design key", "recipe", "record", "missing B"])
def test_config_mistakes_are_one_line_errors(tmp_path, old, new, message):
    """A misspelt [experiment] or design key, an unknown recipe, a record that is not whole
    periods, a missing recipe key: one line naming file, line, key and fix; exit 2, nothing run."""
    text = CONFIG.read_text()
    assert old in text
    path = tmp_path / "mistake.toml"
    path.write_text(text.replace(old, new, 1))
    result = CliRunner().invoke(main, ["experiment", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and re.search(message, lines[0]), result.output
    assert re.match(rf"error: {re.escape(str(path))}:\d+: \[", lines[0]) and "Fix:" in lines[0]
    assert not (tmp_path / "out").exists()


def test_unknown_design_name_is_an_error():
    result = CliRunner().invoke(main, ["experiment", str(CONFIG), "--design", "nope"])
    assert result.exit_code == 2 and "has no design 'nope'" in result.output
    assert "choose from diagonal_nonneg" in result.output
