"""`telecosim demo [CONFIG]`: the verdict on any loop (orchestrator.demo), against independent
formulas: the static stiffness of docs/analysis.md (k_h = k det M / (det M + k T mu12 mu22)),
eq. (8) for the RMS relative error, the trapezoid rule for J_e, and the co-simulation for eq. (7)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.integrate import trapezoid

from orchestrator.analysis.impedance import displayed_impedance_eq8
from orchestrator.cli import main
from orchestrator.paths import CONFIGS_DIR
from orchestrator.demo import BAND_POINTS, verdict

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

DOCS = Path(__file__).resolve().parents[1] / "docs"


def lab_config(tmp_path) -> Path:
    """The lab loop of docs/own-loop.md (its first toml block), written to tmp_path/lab.toml."""
    text = (DOCS / "own-loop.md").read_text()
    block = re.search(r"```toml\n(.*?)```", text, re.S).group(1)
    path = tmp_path / "lab.toml"
    path.write_text(block)
    return path


def test_verdict_of_section5_against_the_formulas():
    """Section 5 (spring-damper, idealised device, no multisine: no co-simulation): K_h(0) of each
    design is the spring-in-series formula (1e-6 relative: Richardson's O(w0^4) at w0 = 1e-3 rad/s),
    the RMS relative error eq. (8)'s on the band (1e-9: two forms of one rational function), J_e the
    trapezoid integral of |Z_e|^2 on the linear grid (1e-12), K_e(0) = k."""
    v = verdict(CONFIGS_DIR / "section5.toml", cosimulate=False)
    k, T = 500.0, 0.001
    assert v.stiffness == pytest.approx(k, rel=1e-9) and v.members == 1
    assert [f.design.role for f in v.felt][-1] == "config" and all(f.run is None for f in v.felt)
    lo, hi = v.band
    w = np.logspace(np.log10(lo), np.log10(hi), BAND_POINTS)
    Ze = k / (1j * w) + 20.0
    for f in v.felt:
        M = f.design.M
        det = np.linalg.det(M)
        assert f.stiffness == pytest.approx(k * det / (det + k * T * M[0, 1] * M[1, 1]), rel=1e-6)
        Zh = displayed_impedance_eq8(M, Ze, 1j * w, T)
        assert f.rms == pytest.approx(np.sqrt(np.mean(np.abs((Zh - Ze) / Ze) ** 2)), rel=1e-9)
        assert 0 < v.relative(f) < 1
    grid = np.linspace(-100, 100, 1000)
    assert v.J_e == pytest.approx(trapezoid(np.abs(k / (1j * grid) + 20.0) ** 2, grid), rel=1e-12)


def _rows(output: str) -> list:
    return [line.split() for line in output.splitlines() if re.match(r"\s+\d[\d.e+]*\s+\d", line)
            and len(line.split()) > 6]


def test_demo_of_the_lab_loop(fmus, tmp_path):
    """The lab loop of docs/own-loop.md: the verdict printed and bode.png written; the config's
    share of K_e(0) is the formula's (printed to 0.1 %); co-simulated |Z_h| equals eq. (7) (0.1 %)
    for every design whose loop decays (a growing one has no steady state to fit)."""
    config = lab_config(tmp_path)
    result = CliRunner().invoke(main, ["demo", str(config), "--out", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    out = result.output
    assert (tmp_path / "out" / "bode.png").stat().st_size > 10000
    assert (tmp_path / "out" / "summary.json").is_file()
    k, T, b = 5000.0, 0.05, 10.0  # wave variables: det M = 1, mu12 mu22 = -1/(2 b)... sign from M
    v = verdict(config, cosimulate=False)
    M = v.of("config").design.M
    share = 1.0 / (1.0 + k * T * M[0, 1] * M[1, 1])
    line = next(line for line in out.splitlines() if line.startswith("  the config's ") and "%" in line)
    assert float(line.split()[3].rstrip("%")) == pytest.approx(100 * share, abs=0.051)
    stability = [line for line in out.splitlines() if "rho = " in line]
    decays = ["decays" in line for line in stability]
    rows = _rows(out)
    assert len(rows) == 5 and len(decays) == len(v.felt)
    for row in rows:
        for i, ok in enumerate(decays):
            if ok:
                assert float(row[2 + 3 * i]) / float(row[3 + 3 * i]) == pytest.approx(1, abs=1e-3)
    assert "J sums over" not in out  # one environment: no family


def test_demo_of_a_loop_the_analysis_cannot_read(fmus, tmp_path):
    """Direct force reflection has no scattering blocks: one line naming the key and the fix."""
    result = CliRunner().invoke(main, ["demo", str(CONFIGS_DIR / "variants" / "eye_direct.toml"),
                                       "--out", str(tmp_path)])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "scattering_l" in result.output and "Fix:" in result.output
