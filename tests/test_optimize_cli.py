"""`telecosim analyze` and `telecosim optimize` on the shipped configs."""

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from orchestrator.cli import main
from orchestrator.paths import CONFIGS_DIR

ROOT = Path(__file__).resolve().parent.parent
SECTION5 = str(CONFIGS_DIR / "section5.toml")
EYE = str(CONFIGS_DIR / "eye_transparency.toml")


def run(*args):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def test_analyze_section5(tmp_path):
    result = run("analyze", SECTION5, "--out", str(tmp_path))
    assert result.exit_code == 0, result.output
    data = json.loads((tmp_path / "analysis.json").read_text())
    assert {"delta_e", "eps_e", "P_B", "theta_deg", "M", "J", "poles_in_band", "stable"} <= set(data)
    assert data["delta_e"] == pytest.approx(20.0, rel=0, abs=1e-12)   # Re Z_e = b exactly, sweep rounding
    assert data["theta_deg"] == pytest.approx(-80.36, abs=0.005) and data["theta_satisfies_eq4"]
    assert data["poles_in_band"] == [0.0]                       # the spring's pole at w = 0
    assert data["stability"]["verdict"] == "marginal"            # eps_e + delta_l = 0 + 0
    assert (tmp_path / "analysis_bode.png").stat().st_size > 0
    # issue 20.5: what is marginal is the certificate; the loop itself is stable (its sampled
    # spectral radius, from sampled_loop directly: printed to 6 digits)
    import re

    from orchestrator.analysis.sampled import sampled_loop
    from orchestrator.system import load_system

    assert "stable = False (marginal)" not in result.output
    assert re.search(r"continuous certificate \(IF-OFP.*\): marginal, margins \(30, 0\) >= 0 but "
                     r"not both > 0: it proves no stability either way", result.output), result.output
    rho = sampled_loop(load_system(SECTION5)).spectral_radius()
    printed = re.search(r"the loop itself, as sampled \(this delay\): spectral radius (\S+) < 1: stable",
                        result.output)
    assert rho < 1 and printed and float(printed.group(1)) == pytest.approx(rho, rel=1e-5)
    assert data["sampled"]["spectral_radius"] == pytest.approx(rho, rel=1e-12)
    assert "J sums over" not in result.output                     # one environment


@pytest.mark.slow
def test_analyze_warns_when_theta_is_not_the_passive_root_for_the_system(tmp_path):
    """The PD variant with the angle computed for Z_e alone (-80.36 deg): for the slave plus
    environment eq. (4) gives 60.55 deg, and analyze says so (the loop then diverges,
    tests/test_cosim_transparency.py)."""
    pd = str(CONFIGS_DIR / "variants" / "section5_pd.toml")
    wrong = [f"--set=components.{side}.theta=-1.4025422086044537" for side in ("scattering_l", "scattering_r")]
    result = CliRunner().invoke(main, ["analyze", pd, "--out", str(tmp_path), *wrong])
    assert result.exit_code == 0, result.output
    assert "not the channel-passive root" in result.stderr and "60.5485 deg" in result.stderr
    assert not json.loads((tmp_path / "analysis.json").read_text())["theta_satisfies_eq4"]
    shipped = CliRunner().invoke(main, ["analyze", pd, "--out", str(tmp_path)])
    assert "not the channel-passive root" not in shipped.stderr


@pytest.mark.slow
def test_optimize_section5_and_apply(tmp_path):
    result = run("optimize", SECTION5, "--out", str(tmp_path), "--class", "diagonal", "--bounds", "nonneg",
                 "--seed", "3", "--set", "optimize.iterations=30", "--set", "optimize.restarts=1", "--apply")
    assert result.exit_code == 0, result.output
    data = json.loads((tmp_path / "optimum.json").read_text())
    assert {"class", "bounds", "B", "theta_deg", "M", "J", "T", "grid", "stable"} <= set(data)
    assert data["class"] == "diagonal" and data["B"][0][1] == 0.0 and data["swarm"]["seed"] == 3
    applied = tomllib.loads((tmp_path / "section5_optimized.toml").read_text())
    for name in ("scattering_l", "scattering_r"):
        table = applied["components"][name]
        assert np.allclose([[table["b11"], table["b12"]], [table["b21"], table["b22"]]], data["B"], rtol=0, atol=0)
        assert table["theta"] == data["theta"]
    assert applied["optimize"]["iterations"] == 30                # the --set overrides are kept
    # the applied config analyses to the same J
    again = run("analyze", str(tmp_path / "section5_optimized.toml"), "--out", str(tmp_path / "a"))
    assert again.exit_code == 0
    assert abs(json.loads((tmp_path / "a" / "analysis.json").read_text())["J"] / data["J"] - 1) < 1e-12


@pytest.mark.slow
def test_eye_family_runs(tmp_path):
    """The eye case of eq. (14): J sums the single-environment cost over the five masses."""
    from orchestrator.analysis.cost import Grid, cost
    from orchestrator.analysis.environment import make_environment

    result = run("analyze", EYE, "--out", str(tmp_path), "--set", "grid.n=400")
    assert result.exit_code == 0, result.output
    data = json.loads((tmp_path / "analysis.json").read_text())
    tissue = tomllib.loads(Path(EYE).read_text())["components"]["environment"]
    params = {k: v for k, v in tissue.items() if k != "fmu"}
    # Re Z_e falls to the tissue damping d as w -> inf; the mass term s m makes Z_e improper
    assert data["delta_e"] == pytest.approx(params["d"], rel=1e-12) and data["eps_e"] == 0.0
    grid = Grid("log", 1.0, 1000.0, 400)
    members = [float(cost(np.array(data["M"]), make_environment("EyeTissue", {**params, "m": params["m"] * f}),
                          grid, data["T"])) for f in np.linspace(0.95, 1.05, 5)]
    assert data["J"] == pytest.approx(sum(members), rel=1e-12)   # same sums, another order at most
    # and the console says so (issue 20.5: the command line's J was 5x a one-member study's)
    assert ("J sums over the 5 environments of [environment_family] (m = " in result.output
            and "one of them alone gives about J / 5" in result.output), result.output


def test_bad_input_is_a_clear_error(tmp_path):
    for override, key in (("grid.n=1001", "[grid.n]"), ("optimize.class=round", "[optimize.class]"),
                          ("components.environment.q=1", "[components.environment.q]"),
                          ("components.channel.T1=-1", "[components.channel.T1]")):
        result = CliRunner().invoke(main, ["analyze", SECTION5, "--out", str(tmp_path), "--set", override])
        assert result.exit_code == 2, (override, result.output)
        assert key in result.output and "Fix:" in result.output and "Traceback" not in result.output
    result = CliRunner().invoke(main, ["analyze", SECTION5, "--out", str(tmp_path), "--set",
                                       "components.environment.k=0", "--set", "components.environment.b=0"])
    assert result.exit_code == 2 and "[components.environment]" in result.output
    assert "free space" in result.output and "Traceback" not in result.output
    result = CliRunner().invoke(main, ["optimize", SECTION5, "--out", str(tmp_path), "--seed", "-1"])
    assert result.exit_code == 2 and "--seed" in result.output           # numpy needs seeds >= 0
    assert "Traceback" not in result.output


def test_unwritable_output_is_a_clear_error(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    result = CliRunner().invoke(main, ["analyze", SECTION5, "--out", str(blocker / "out")])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert result.output.splitlines()[-1].startswith("error: ") and str(blocker) in result.output


def test_applied_copy_keeps_relative_fmu_paths_working(fmus, tmp_path):
    """A component given as an .fmu path relative to the config still resolves from the copy
    that --apply writes into the output directory."""
    import shutil

    from orchestrator.system import load_system

    (tmp_path / "models").mkdir()
    shutil.copy(fmus["Human"], tmp_path / "models" / "MyHuman.fmu")
    config = tmp_path / "section5.toml"
    config.write_text(Path(SECTION5).read_text().replace('fmu = "Human"', 'fmu = "models/MyHuman.fmu"', 1))
    result = run("optimize", str(config), "--out", str(tmp_path / "out" / "deep"), "--set",
                 "optimize.iterations=2", "--set", "optimize.restarts=1", "--apply")
    assert result.exit_code == 0, result.output
    copy = load_system(tmp_path / "out" / "deep" / "section5_optimized.toml")
    assert copy.components["human"].path.resolve() == (tmp_path / "models" / "MyHuman.fmu").resolve()


@pytest.mark.slow
def test_family_at_c0_is_applied_as_wave_variables_and_each_class_keeps_its_file(tmp_path):
    """Section 5 at 25 ms each way: the certified family's optimum lies at c = 0, standard wave
    variables; --apply writes mode = "wave" with b = beta = B11 / B22 (eq. 4 at c = 0 scales the
    wave B) and no b11..theta; the written config's J is the family's (relative 1e-9: the same
    M up to the scale J ignores). A second class into the same folder keeps optimum_family.json."""
    delay = ["--set", "components.channel.T1=0.025", "--set", "components.channel.T2=0.025"]
    result = run("optimize", SECTION5, "--out", str(tmp_path), "--class", "family", "--apply", *delay)
    assert result.exit_code == 0, result.output
    family = json.loads((tmp_path / "optimum_family.json").read_text())
    assert family["c"] == 0.0 and f"b = {family['beta']:.6g} N s/m" in result.output
    B = np.array(family["B"])
    assert family["beta"] == pytest.approx(B[0, 0] / B[1, 1], rel=1e-12)
    applied = tomllib.loads((tmp_path / "section5_optimized.toml").read_text())
    for name in ("scattering_l", "scattering_r"):
        table = applied["components"][name]
        assert table["mode"] == "wave" and table["b"] == pytest.approx(family["beta"], rel=1e-15)
        assert not {"b11", "b12", "b21", "b22", "theta"} & set(table)
    again = run("analyze", str(tmp_path / "section5_optimized.toml"), "--out", str(tmp_path / "a"))
    assert again.exit_code == 0, again.output
    assert json.loads((tmp_path / "a" / "analysis.json").read_text())["J"] == pytest.approx(family["J"], rel=1e-9)
    wave = run("optimize", SECTION5, "--out", str(tmp_path), "--class", "wave", *delay)
    assert wave.exit_code == 0, wave.output
    assert json.loads((tmp_path / "optimum_family.json").read_text()) == family
    assert json.loads((tmp_path / "optimum.json").read_text()) == json.loads((tmp_path / "optimum_wave.json").read_text())
