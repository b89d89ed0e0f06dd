"""Design under the sampled-data certificate (orchestrator.optimization.sampled, optimize --certify).

Independent checks: the recommended designs' sampled loops (orchestrator.analysis.sampled, the exact
linear model of the co-simulation) at several delays, the continuous-certified optima of the same
sets, and the bilinear map's preservation of the IF-OFP indices."""

import json
import warnings

import numpy as np
import pytest
from click.testing import CliRunner

from orchestrator.analysis import blocks, certificate, sampled
from orchestrator.case import analysis_case
from orchestrator.cli import main
from orchestrator.config import load_document
from orchestrator.optimization import design_assignments
from orchestrator.optimization.sampled import MARGIN, SAMPLED_SETS, sampled_optimum
from orchestrator.system import load_system

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

EYE = "configs/eye_surgery.toml"
PHYSICAL = ['components.hsi.scheme="zoh"']
# the eye loop with the hand sampled at the loop's rate (no substeps): there the operator side is
# the HSI block and the hand at one step, whose indices have the closed forms the tests state
EYE_SINGLE_RATE = "tests/data/eye_single_rate.toml"


@pytest.fixture(scope="module")
def eye():
    doc = load_document(EYE, PHYSICAL)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        case, Pe, prep = analysis_case(doc)
        cut = certificate.sides(load_system(EYE, PHYSICAL))
    return case, (-Pe[0, 0], -Pe[1, 1]), prep, cut


def _applied(values: dict, N: int = 20):
    """The eye loop with the design applied as a config writes it, ``N`` steps round trip."""
    half = N // 2
    sets = [f"{k}={v!r}" for k, v in design_assignments(values).items()]
    sets += [f"components.channel.T1={half * 1e-3!r}", f"components.channel.T2={(N - half) * 1e-3!r}"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_system(EYE, PHYSICAL + sets)


def _rho(values: dict, N: int) -> float:
    return sampled.sampled_loop(_applied(values, N)).spectral_radius()


@pytest.mark.parametrize("cls", SAMPLED_SETS)
def test_each_sampled_optimum_is_certified_and_its_loop_decays_at_every_tried_delay(eye, cls):
    case, supply, prep, cut = eye
    best = sampled_optimum(cls, cut, prep, supply)
    assert best.certificate.certified and best.certificate.margin >= MARGIN * (1 - 1e-9)
    # the certificate as the design is applied (B, theta or b as the blocks compute M)
    M = blocks._scattering_matrix(_applied(best.values).components["scattering_l"])
    assert certificate.certify(M, cut).certified
    # independent: the sampled loop's eigenvalues (drift modes set apart), 1 to 200 steps round trip;
    # rho < 1 - 1e-9 is far outside the eigenvalues' rounding (spectral_radius_error ~1e-12 here)
    for N in (1, 7, 20, 64, 200):
        assert _rho(best.values, N) < 1 - 1e-9, (cls, N)


def test_the_sampled_constraint_costs_J_and_the_free_set_contains_the_others(eye):
    case, supply, prep, cut = eye
    found = {cls: sampled_optimum(cls, cut, prep, supply) for cls in ("symmetric", "family", "wave", "free")}
    continuous = {"symmetric": case.optimum("symmetric", "signed").J, "family": case.family_optimum().J,
                  "wave": case.wave_optimum().J}
    for cls, J in continuous.items():  # the same set, one constraint more: J cannot drop (1e-6: the searches' tolerances)
        assert found[cls].J >= J * (1 - 1e-6), cls
    assert found["free"].J <= min(f.J for f in found.values()) * (1 + 1e-9)
    # the paper's eq. (4) optimum is refused on the physical device, and it is unstable at 10 ms each way
    paper = case.optimum()
    assert not certificate.certify(paper.M, cut).certified
    assert _rho({"mode": "generalized", **{f"b{i + 1}{j + 1}": float(paper.B[i, j]) for i in range(2) for j in range(2)},
                 "theta": float(paper.theta)}, 20) > 1 + 1e-9


def test_bilinear_device_keeps_its_continuous_indices_and_the_held_one_loses_passivity():
    """The trapezoidal HSI is the bilinear image of the continuous one (positive realness kept):
    its sampled indices are the continuous (0, b_d + B_h); the held force on the device makes
    delta_l < 0 (Re Y of a held mass is negative on the circle), at one rate and in the shipped
    loop, where the hand acts on the handle at step/10 but the DAC still holds f_m over the step."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        trap = certificate.sides(load_system(EYE_SINGLE_RATE))
        zoh = certificate.sides(load_system(EYE_SINGLE_RATE, PHYSICAL))
        shipped = certificate.sides(load_system(EYE))
    system = load_system(EYE_SINGLE_RATE)
    damping = float(system.components["hsi"].value("b_d")) + float(system.components["human"].value("B_h"))
    ind = certificate.sampled_indices(trap.operator, -1.0)
    assert abs(ind.delta) <= 1e-9 and ind.eps == pytest.approx(damping, rel=1e-6)
    assert certificate.sampled_indices(zoh.operator, -1.0).delta < -1e-4
    assert certificate.sampled_indices(shipped.operator, -1.0).delta < -1e-4


def test_optimize_cli_sampled_by_default_for_the_physical_device(tmp_path):
    runner = CliRunner()
    out = tmp_path / "opt"
    res = runner.invoke(main, ["optimize", EYE, "--set", PHYSICAL[0], "--class", "wave", "--out", str(out),
                               "--apply"])
    assert res.exit_code == 0, res.output
    data = json.loads((out / "optimum.json").read_text())
    assert data["certify"] == "sampled" and data["certificate"]["certified"]
    assert data["certificate"]["margin"] >= MARGIN * (1 - 1e-9) and "b = " in res.output
    applied = (out / "eye_surgery_optimized.toml").read_text()
    assert 'mode = "wave"' in applied
    res = runner.invoke(main, ["optimize", EYE, "--class", "free", "--certify", "continuous", "--out", str(out)])
    assert res.exit_code != 0 and "Traceback" not in res.output and "--certify sampled" in res.output


def test_a_device_too_light_for_the_rate_is_a_clear_error_that_says_what_would_pass(tmp_path):
    """A 10 g device at 1 kHz: the held force's shortage of passivity (about h / (2 m_d) in its
    admittance) is more than the loop can absorb; the error names the rate or damping that is
    enough, and each named change does pass (checked by running optimize with it). The hand
    sampled at the loop's rate (EYE_SINGLE_RATE), where the shortage is h / (2 m_d); in the
    shipped loop the hand at step/10 on the handle absorbs part of it and 10 g passes."""
    runner = CliRunner()
    base = ["optimize", EYE_SINGLE_RATE, "--set", PHYSICAL[0], "--set", "components.hsi.m_d=0.01", "--class", "symmetric",
            "--out", str(tmp_path)]
    res = runner.invoke(main, base)
    assert res.exit_code != 0 and "Traceback" not in res.output
    assert "passes the sampled certificate" in res.output and "Fix: one of these passes:" in res.output
    first = res.output.split("Fix: one of these passes:")[1].split(";")[0].split("(")[0].strip()
    key, value = (part.strip() for part in first.split("="))
    fixed = runner.invoke(main, base + ["--set", f"{key}={float(value.split()[0])!r}"])
    assert fixed.exit_code == 0, fixed.output
    assert json.loads((tmp_path / "optimum.json").read_text())["certificate"]["certified"]
