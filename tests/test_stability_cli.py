"""telecosim stability: output files, stability.json against the sampled loop, bad input."""

import json
import warnings

import numpy as np
import pytest
from click.testing import CliRunner

from orchestrator.analysis.sampled import sampled_loop
from orchestrator.cli import main
from orchestrator.system import load_system

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

ARGS = ["configs/eye_surgery.toml", "--set", 'components.hsi.scheme="zoh"', "--delays", "1,7,40",
        "--rates", "500,1000", "--masses", "0.2,0.5"]


@pytest.fixture(scope="module")
def mapped(tmp_path_factory):
    out = tmp_path_factory.mktemp("stability")
    result = CliRunner().invoke(main, ["stability", *ARGS, "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out, result.output, json.loads((out / "stability.json").read_text())


def test_writes_the_json_the_maps_and_the_table(mapped):
    out, output, data = mapped
    names = [d["name"] for d in data["designs"]]
    assert names == ["config", "optimum", "family", "wave_optimum", "sampled", "free"]
    assert all((out / f"stability_{n}.png").stat().st_size > 0 for n in names)
    assert "| optimum | no |" in output  # the paper's eq. (4) optimum is refused on the device


def test_json_agrees_with_the_sampled_loop(mapped):
    _, _, data = mapped
    for design in data["designs"]:
        plane = design["planes"][0]  # (delay, rate)
        for i, j in ((0, 0), (1, 1), (2, 1)):
            N, rate = plane["delays"][i], plane["values"][j]
            h = 1.0 / rate
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                system = load_system("configs/eye_surgery.toml", [
                    'components.hsi.scheme="zoh"', *design["overrides"], f"simulation.step={h!r}",
                    f"components.channel.T1={(N // 2) * h!r}", f"components.channel.T2={(N - N // 2) * h!r}"])
            # the same loop built from the file: equal to rounding of the eigenvalues
            assert plane["rho"][i][j] == pytest.approx(sampled_loop(system).spectral_radius(), rel=1e-9)
        worst = design["worst"]
        assert worst["rho"] == pytest.approx(max(np.max(p["rho"]) for p in design["planes"]), rel=1e-15)
        assert design["contradictions"] == []


@pytest.mark.parametrize("option, value", [("--delays", "0,5"), ("--delays", "a:b"), ("--rates", "-5"),
                                           ("--masses", "nan"), ("--delays", "1:5000")])
def test_bad_grid_is_a_one_line_error_with_a_fix(option, value, tmp_path):
    result = CliRunner().invoke(main, ["stability", "configs/eye_surgery.toml", option, value, "--out", str(tmp_path)])
    assert result.exit_code == 2
    assert option in result.output and "Fix:" in result.output and "Traceback" not in result.output
