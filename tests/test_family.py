"""The certified family (docs/analysis.md section 8): eq. (4) with the assumed index delta' = c,
0 <= c <= delta_e, and standard wave variables with the J-optimal b."""

import doctest
import json
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from orchestrator.analysis.cost import Grid, cost_from, prepare
from orchestrator.analysis.dissipativity import family_indices
from orchestrator.analysis.environment import make_environment
from orchestrator.case import load_case
from orchestrator.analysis.impedance import displayed_impedance
from orchestrator.analysis.scattering import rotation, scattering_matrix, supply_matrix, wave_variables
from orchestrator.cli import main
from orchestrator.config import ConfigError, load_document
from orchestrator.optimization import CLASSES, batch_cost, certified_optimum, family, family_optimum, wave_optimum
from orchestrator.optimization.batch_cost import BatchCost
from orchestrator.optimization.family import (_arc, _arc_closed, _golden, certifying_supply, family_curve, family_design,
                                          family_matrices)
from orchestrator.optimization.reference import EDGE

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

ROOT = Path(__file__).resolve().parent.parent
SECTION5, EYE, MSD = (ROOT / "configs" / name for name in ("section5.toml", "eye_surgery.toml", "msd.toml"))
VARIANTS = [("diagonal", "nonneg"), ("diagonal", "signed"), ("symmetric", "nonneg"), ("symmetric", "signed"),
            ("full", "nonneg"), ("full", "signed")]
LINEAR = Grid("linear", -100.0, 100.0, 1000)
# environments found by a survey of random spring-damper / mass-spring-damper cases whose family
# optimum is interior (A, B) or at c = delta_e (C), all off the arc's open edge
INTERIOR_A = (make_environment("MassSpringDamper", {"m": 0.01026, "b": 3.007, "k": 6.345}), 0.0457)
INTERIOR_B = (make_environment("MassSpringDamper", {"m": 0.0365, "b": 0.987, "k": 10.26}), 0.0136)
AT_DELTA_E = (make_environment("MassSpringDamper", {"m": 0.9666, "b": 6.653, "k": 4.459}), 0.0104)


def case(config, *overrides):
    c = load_case(load_document(config, list(overrides)))
    return c.env, c.T, c.grid


def shipped():
    return [case(SECTION5), case(EYE), case(MSD)]


def test_module_examples():
    assert doctest.testmod(family).failed == 0


# --------------------------------------------------------------------------- the kernel and the arcs
@pytest.mark.parametrize("env, T, grid", [case(SECTION5), case(EYE), case(MSD),
                                          case(ROOT / "configs" / "variants" / "eye_pd.toml")])
def test_batch_cost_is_cost_from(env, T, grid):
    prep = prepare(env, grid, T)
    rng = np.random.default_rng(5)
    M = rng.normal(size=(300, 2, 2))
    J = cost_from(M, prep)
    assert np.allclose(BatchCost(prep)(M), J, rtol=1e-12, atol=0)
    assert BatchCost(prep).one(*M[7].ravel()) == pytest.approx(float(J[7]), rel=1e-12)


def test_closed_form_arc_is_the_reachable_arc():
    for eps in (0.0, 0.01, 0.3):
        for c in (0.0, 0.3, 0.8, 20.0):
            if c * eps >= 0.25:  # P(c) not indefinite: outside every family (delta_e eps_e < 1/4)
                continue
            for bounds in ("signed", "nonneg"):
                np.testing.assert_allclose(_arc_closed(c, eps, bounds), _arc(c, eps, bounds), atol=1e-12)


def test_golden_minimises_many_brackets_at_once():
    centres = np.array([0.3, -1.0, 2.5])
    x, fx, n = _golden(lambda x: (x - centres) ** 2, centres - 0.7, centres + 0.2, 1e-10)
    np.testing.assert_allclose(x, centres, atol=1e-9)
    assert n == 3 * (2 + int(np.ceil(np.log(1e-10 / 0.9) / np.log((np.sqrt(5) - 1) / 2))))


# --------------------------------------------------------------------------- the derivation
def test_family_rows_satisfy_eq4_for_P_c():
    """W(c) = M^-T P(c) M^-1 is diagonal with a > 0 > c for every member; M^T W M = P(c) (eq. 6)."""
    rng = np.random.default_rng(1)
    for eps in (0.0, 0.01):
        for _ in range(50):
            c = rng.uniform(0, 20)   # c eps < 1/4
            lo, hi = _arc(c, eps, "signed")
            phi = rng.uniform(lo, hi)
            M = family_matrices(phi, c, eps)
            X = np.linalg.inv(M)
            W = X.T @ supply_matrix(c, eps) @ X
            assert abs(W[0, 1]) <= 1e-12 * np.max(np.abs(W)) and W[0, 0] > 0 > W[1, 1]
            s = family_design(phi, c, eps, "signed")  # B, theta from eq. (4) for P(c), verified
            assert abs((structure_phi(s.M) - phi + np.pi / 2) % np.pi - np.pi / 2) < 1e-9


def structure_phi(M):
    from orchestrator.optimization.structure import phi_of

    return phi_of(M)


def test_closed_form_symbolically():
    """The derivation of docs/analysis.md section 8 in sympy (not a dependency: skipped without it):
    m2 = J adj(P(c)) m1 makes eq. (4) hold, and eq. (7) with rows (b, 1), (-(b + 2c), 1) is
    c + beta (1 + Gamma e) / (1 - Gamma e), beta = b + c, Gamma = (Z - c - beta) / (Z - c + beta)."""
    sp = pytest.importorskip("sympy")
    c, eps, b, beta, Z, e = sp.symbols("c epsilon b beta Z e")
    P = sp.Matrix([[-c, sp.Rational(1, 2)], [sp.Rational(1, 2), -eps]])
    m1 = sp.Matrix([b, 1])
    m2 = -2 * sp.Matrix([[0, -1], [1, 0]]) * P.adjugate() * m1
    assert sp.simplify(m2 - sp.Matrix([-(b + 2 * c), 1 + 2 * eps * b])) == sp.zeros(2, 1)
    assert sp.simplify((m1.T * P.inv() * m2)[0]) == 0
    m11, m12, m21, m22 = sp.Matrix.vstack(m1.T, m2.T)
    Phi = (m21 + m22 * Z) / (m11 + m12 * Z)
    Zh = (m21 - m11 * Phi * e) / (-m22 + m12 * Phi * e)
    gamma = (Z - c - beta) / (Z - c + beta)
    assert sp.simplify(Zh.subs(eps, 0).subs(b, beta - c) - (c + beta * (1 + gamma * e) / (1 - gamma * e))) == 0


@pytest.mark.parametrize("env, T, grid", shipped())
def test_c_zero_is_standard_wave_variables(env, T, grid):
    """At c = 0 (eps_e = 0) the family displays b (1 + Gamma e^{-sT}) / (1 - Gamma e^{-sT}),
    Gamma = (Z_e - b) / (Z_e + b), b = cot(phi): standard wave variables of impedance b."""
    s = 1j * np.logspace(-1, 4, 400)
    Ze = env.response(s)
    e = np.exp(-s * T)
    for bounds in ("signed", "nonneg"):
        for phi in np.radians([0.5, 10.0, 45.0, 80.0]):
            b = 1 / np.tan(phi)
            gamma = (Ze - b) / (Ze + b)
            wave = b * (1 + gamma * e) / (1 - gamma * e)
            design = family_design(phi, 0.0, 0.0, bounds)
            np.testing.assert_allclose(displayed_impedance(design.M, Ze, s, T), wave, rtol=1e-9)
            B, theta = wave_variables(b)  # and the wave blocks themselves
            np.testing.assert_allclose(displayed_impedance(rotation(theta) @ B, Ze, s, T), wave, rtol=1e-9)


def test_every_member_is_wave_variables_on_Z_e_minus_c_and_passive_above_c():
    """eps_e = 0: Z_h(phi, c) = c + beta (1 + Gamma e) / (1 - Gamma e), beta = cot(phi) + c,
    Gamma = (Z_e - c - beta) / (Z_e - c + beta); |Gamma| <= 1 since Z_e - c is passive, hence
    Re Z_h(jw) >= c at every w and delay (Sigma_t is IF-OFP(c, 0): P_t = P(c))."""
    rng = np.random.default_rng(2)
    s = 1j * np.logspace(-2, 4, 3000)
    for env, T, _ in [case(SECTION5), case(EYE)]:
        delta = family_indices(env.polys).delta
        Ze = env.response(s)
        for _ in range(12):
            c = rng.uniform(0, delta)
            lo, hi = _arc(c, 0.0, "signed")
            phi = rng.uniform(lo + 1e-3, hi - 1e-3)
            beta = 1 / np.tan(phi) + c
            for delay in (T, 0.1, 0.5):
                e = np.exp(-s * delay)
                gamma = (Ze - c - beta) / (Ze - c + beta)
                closed = c + beta * (1 + gamma * e) / (1 - gamma * e)
                Zh = displayed_impedance(family_design(phi, c, 0.0, "signed").M, Ze, s, delay)
                np.testing.assert_allclose(Zh, closed, rtol=1e-7)
                assert np.all(np.abs(gamma) <= 1 + 1e-12)
                assert np.min(Zh.real) >= c - 1e-9 * max(1.0, c)


def test_stability_margins_of_a_member():
    """Section 2.1 with the design's supply (c, eps_e): margins eps_l + c and eps_e + delta_l."""
    from orchestrator.analysis.dissipativity import Indices, ifofp_sweep, stability_test

    doc_case = load_case(load_document(SECTION5))
    left = ifofp_sweep(*doc_case.left)
    assert (left.delta, left.eps) == pytest.approx((0.0, 10.0), abs=1e-9)
    for c in (0.0, 5.0, 20.0):
        test = stability_test(Indices(c, 0.0), left)
        assert test.margins == pytest.approx((10.0 + c, 0.0), abs=1e-9)
        assert test.verdict == "marginal"      # as the paper's design: eps_e + delta_l = 0


# --------------------------------------------------------------------------- the two ends
@pytest.mark.parametrize("env, T, grid", shipped())
def test_c_delta_e_reproduces_the_eq4_optima(env, T, grid):
    """The family's curve at c = delta_e is the certified eq. (4) optimum of each class: signed
    bounds reach what symmetric and full signed B reach, non-negative what every non-negative
    class and diagonal B reach (docs/analysis.md section 3)."""
    fam = {b: family_optimum(env, T, b, 100.0, grid) for b in ("signed", "nonneg")}
    delta = fam["signed"].supply[0]
    for cls, bounds in VARIANTS:
        ref = certified_optimum(env, T, cls, bounds, 100.0, grid)
        end = fam["nonneg" if cls == "diagonal" else bounds].curve[-1]
        assert end.c == delta
        assert end.J == pytest.approx(ref.J, rel=1e-10) and end.J <= ref.J * (1 + 1e-12)
        assert abs(end.phi - ref.phi) < 1e-7
    (point,) = family_curve(env, T, [delta], "signed", grid)
    assert point.J == pytest.approx(fam["signed"].curve[-1].J, rel=1e-12)


def test_an_optimum_at_c_delta_e_is_the_eq4_design():
    env, T = AT_DELTA_E
    best = family_optimum(env, T, "signed", 100.0, LINEAR)
    assert best.location == "delta_e" and not best.boundary
    ref = certified_optimum(env, T, "symmetric", "signed", 100.0, LINEAR)
    # both polish phi to 1e-10 rad (golden section in lockstep here, Brent there): J agrees to that
    assert best.J == pytest.approx(ref.J, rel=1e-10) and best.J <= ref.J * (1 + 1e-12)
    # the same design: phi agrees to the polish (J is flat there, 1e-7 rad moves B by ~1e-6)
    assert abs(best.phi - ref.phi) < 1e-7
    np.testing.assert_allclose(best.B, ref.B, rtol=1e-5)
    assert best.theta == pytest.approx(ref.theta, abs=1e-6)
    np.testing.assert_allclose(best.M, ref.M, rtol=1e-5)


@pytest.mark.parametrize("env, T, grid", shipped())
def test_c_zero_of_the_curve_is_the_wave_optimum(env, T, grid):
    wave = wave_optimum(env, T, grid)
    for bounds in ("signed", "nonneg"):
        start = family_optimum(env, T, bounds, 100.0, grid).curve[0]
        assert start.c == 0.0 and start.J == pytest.approx(wave.J, rel=1e-12)
        assert start.beta(0.0) == pytest.approx(wave.b, rel=1e-6)   # J is flat there: phi to ~1e-9 rad
    assert wave.certified and wave.theta == np.pi / 4
    np.testing.assert_allclose(wave.B, np.diag([np.sqrt(wave.b), 1 / np.sqrt(wave.b)]))


# --------------------------------------------------------------------------- the optimum
@pytest.mark.parametrize("env, T, grid", shipped() + [(*INTERIOR_A, LINEAR), (*INTERIOR_B, LINEAR),
                                                      (*AT_DELTA_E, LINEAR)])
def test_family_is_never_worse_than_any_class(env, T, grid):
    classes = {v: certified_optimum(env, T, *v, 100.0, grid).J for v in VARIANTS}
    wave = wave_optimum(env, T, grid).J
    signed = family_optimum(env, T, "signed", 100.0, grid)
    nonneg = family_optimum(env, T, "nonneg", 100.0, grid)
    assert signed.J <= min(min(classes.values()), wave, nonneg.J) * (1 + 1e-12)
    nonneg_classes = [J for (c, b), J in classes.items() if b == "nonneg" or c == "diagonal"]
    assert nonneg.J <= min(min(nonneg_classes), wave) * (1 + 1e-12)
    for best in (signed, nonneg):  # the reported J is the reported design's
        assert best.J == pytest.approx(float(cost_from(best.M, prepare(env, grid, T))), rel=1e-12)
        assert min(p.J for p in best.curve) >= best.J * (1 - 1e-12)


def dense_family(env, T, grid, bounds, nc=81, nu=3001):
    """Brute force over the family (eps_e = 0): on nc equally spaced c, J on nu log-spaced values of
    beta = cot(phi) + c (signed B) or of b = cot(phi) (non-negative B) over the arc trimmed as the
    search trims it, the three best grid minima golden-polished; then 41 values of c around the
    two best minima of that curve, each searched the same way on nu // 4 points."""
    ind = family_indices(env.polys)
    delta = ind.delta
    assert ind.eps == 0.0
    cost = BatchCost(prepare(env, grid, T))
    shift = bounds == "signed"

    def rows(u, c):
        b = np.exp(u) - (c if shift else 0.0)
        one = np.ones_like(b)
        return np.stack([np.stack([b, one], -1), np.stack([-(b + 2 * c), one], -1)], -2)

    def best_at(c, n):
        lo, hi = _arc(c, 0.0, bounds)
        a, b = lo + EDGE * (hi - lo), hi - EDGE * (hi - lo)
        extra = c if shift else 0.0
        u = np.linspace(np.log(extra + 1 / np.tan(b)), np.log(extra + 1 / np.tan(a)), n)
        J = cost(rows(u, c))
        minima = [i for i in range(n) if J[i] <= J[max(i - 1, 0)] and J[i] <= J[min(i + 1, n - 1)]]
        minima = sorted(minima, key=lambda i: J[i])[:3]
        x, fx, _ = _golden(lambda v: cost(rows(v, c)), [u[max(i - 1, 0)] for i in minima],
                           [u[min(i + 1, n - 1)] for i in minima], 1e-12)
        return float(np.min(fx))

    cs = np.linspace(0.0, delta, nc)
    curve = np.array([best_at(c, nu) for c in cs])
    found = float(curve.min())
    minima = [i for i in range(nc) if curve[i] <= curve[max(i - 1, 0)] and curve[i] <= curve[min(i + 1, nc - 1)]]
    for i in sorted(minima, key=lambda i: curve[i])[:2]:
        for c in np.linspace(cs[max(i - 1, 0)], cs[min(i + 1, nc - 1)], 41):
            found = min(found, best_at(c, nu // 4))
    return found


@pytest.mark.parametrize("env, T, grid, bounds", [
    (*case(SECTION5), "signed"), (*case(SECTION5), "nonneg"), (*case(EYE, "grid.n=200"), "signed"),
    (*INTERIOR_A, LINEAR, "signed"), (*INTERIOR_B, LINEAR, "signed"), (*AT_DELTA_E, LINEAR, "signed")])
def test_family_optimum_matches_a_dense_brute_force(env, T, grid, bounds):
    best = family_optimum(env, T, bounds, 100.0, grid)
    assert best.J == pytest.approx(dense_family(env, T, grid, bounds), rel=1e-6)


@pytest.mark.parametrize("env, T, grid", shipped() + [(*INTERIOR_A, LINEAR)])
def test_wave_optimum_matches_a_dense_brute_force_over_b(env, T, grid):
    prep = prepare(env, grid, T)
    b = np.logspace(-4, 7, 50001)
    M = np.stack([np.stack([b, np.ones_like(b)], -1), np.stack([-b, np.ones_like(b)], -1)], -2)
    J = BatchCost(prep)(M)
    i = int(np.argmin(J))
    u, fu, _ = _golden(lambda v: BatchCost(prep)(np.stack([np.stack([np.exp(v), np.ones_like(v)], -1),
                                                         np.stack([-np.exp(v), np.ones_like(v)], -1)], -2)),
                       [np.log(b[i - 1])], [np.log(b[i + 1])], 1e-13)
    best = wave_optimum(env, T, grid)
    assert best.J == pytest.approx(float(fu[0]), rel=1e-6)
    assert best.J <= float(fu[0]) * (1 + 1e-10) and best.b == pytest.approx(np.exp(u[0]), rel=1e-4)


def test_interior_optimum_beats_both_ends():
    """Case A: the best certified design is neither the paper's (c = delta_e) nor wave variables."""
    env, T = INTERIOR_A
    best = family_optimum(env, T, "signed", 100.0, LINEAR)
    assert best.location == "interior" and 0.5 < best.c / best.supply[0] < 0.6
    assert best.J < 0.96 * best.curve[0].J and best.J < 0.2 * best.curve[-1].J
    data = best.to_dict()
    assert data["class"] == "family" and data["location"] == "interior" and len(data["curve"]) == family.N_C
    assert data["J_at_delta_e"] == best.curve[-1].J and data["J_at_zero"] == best.curve[0].J
    assert data["beta"] == pytest.approx(1 / np.tan(best.phi) + best.c)
    json.dumps(data)


def test_empty_family_and_uncertified_wave():
    env, T, grid = case(ROOT / "configs" / "variants" / "eye_pd.toml")   # PD slave: delta_e < 0
    with pytest.raises(ValueError, match="family is empty"):
        family_optimum(env, T, "signed", 100.0, grid)
    assert not wave_optimum(env, T, grid).certified


def test_certifying_supply():
    Pe = supply_matrix(20.0, 0.0)
    for c in (0.0, 3.0, 20.0):
        lo, hi = _arc(c, 0.0, "signed")
        M = family_design((lo + hi) / 2, c, 0.0, "signed").M
        assert certifying_supply(M, 20.0, 0.0) == pytest.approx((c, 0.0), abs=1e-9)
    B, theta = wave_variables(46.8)
    assert certifying_supply(rotation(theta) @ B, 20.0, 0.0) == (0.0, 0.0)
    table1 = scattering_matrix([[76.51, -2.8], [-2.8, 4.28]], Pe).M
    assert certifying_supply(table1, 20.0, 0.0) == pytest.approx((20.0, 0.0), abs=1e-9)
    assert certifying_supply(rotation(0.3) @ np.array([[1.0, 0.2], [0.1, 2.0]]), 20.0, 0.0) is None
    assert certifying_supply(rotation(theta) @ B, -1.0, 0.0) is None      # wave needs passivity


# --------------------------------------------------------------------------- the command
def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


@pytest.mark.parametrize("cls", ["family", "wave"])
def test_optimize_class_family_and_wave_apply(tmp_path, cls):
    result = run("optimize", SECTION5, "--class", cls, "--out", tmp_path, "--apply")
    assert result.exit_code == 0, result.output
    data = json.loads((tmp_path / "optimum.json").read_text())
    assert data["class"] == cls and {"J", "B", "theta", "M", "T", "grid", "stability"} <= set(data)
    applied = tomllib.loads((tmp_path / "section5_optimized.toml").read_text())
    for name in ("scattering_l", "scattering_r"):
        table = applied["components"][name]
        if cls == "wave":
            assert table["mode"] == "wave" and table["b"] == data["b"]
        else:  # the optimum at c = 0 is standard wave variables: applied in that form (b = beta)
            assert table["mode"] == "wave" and table["b"] == data["beta"]
            assert data["beta"] == pytest.approx(data["B"][0][0] / data["B"][1][1], rel=1e-12)
    if cls == "family":
        assert {"c", "location", "curve", "J_at_delta_e", "J_at_zero", "design_supply"} <= set(data)
        assert data["location"] == "zero" and data["J_at_delta_e"] == pytest.approx(733.885, abs=1e-3)
        assert "J*(c)" in result.output and (tmp_path / "optimum_family.png").stat().st_size > 0
    # the applied copy analyses to the same J, certified with the design's own supply
    again = CliRunner().invoke(main, ["analyze", str(tmp_path / "section5_optimized.toml"),
                                      "--out", str(tmp_path / "a")])
    assert again.exit_code == 0, again.output
    assert "not the channel-passive root" not in again.stderr
    analysis = json.loads((tmp_path / "a" / "analysis.json").read_text())
    assert analysis["J"] == pytest.approx(data["J"], rel=1e-12)
    assert analysis["certified_supply"] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert analysis["stability"]["verdict"] == data["stability"]["verdict"] == "marginal"


def test_applied_family_member_runs_and_displays_eq8(tmp_path):
    """The family optimum of the Section 5 loop at 10 ms each way, applied to the config and
    co-simulated: Z_h estimated from f_m and xdot_m matches eq. (7) with the Tustin-warped
    environment (as tests/test_cosim_transparency.py does for the other designs)."""
    from orchestrator.simulation import simulate
    from orchestrator.transparency import estimate_impedance, multisine_frequencies, scattering_matrix_of

    loop = ["simulation.step=0.001", "components.channel.T1=0.01", "components.channel.T2=0.01"]
    env, T, grid = case(SECTION5, *loop)
    best = family_optimum(env, T, "signed", 100.0, grid)
    overrides = loop + ['components.human.profile="multisine"', "components.human.w0=1.0",
                        "components.human.w1=50.0", "components.human.n_sines=6", "simulation.stop=8.0"]
    sets = [arg for o in overrides for arg in ("--set", o)]
    result = run("optimize", SECTION5, "--class", "family", "--out", tmp_path, "--apply", *sets)
    assert result.exit_code == 0, result.output
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = simulate(tmp_path / "section5_optimized.toml", engine="python")
    applied = scattering_matrix_of(sim.system)  # written as wave variables (c = 0): M up to its scale
    np.testing.assert_allclose(applied / applied[0, 0], best.M / best.M[0, 0], rtol=1e-12)
    w = np.array(multisine_frequencies(sim.system.components["human"]))
    Zh = estimate_impedance(sim.times, sim["hsi.xdot_m"], sim["scattering_l.f_m"], w, 3.0)
    h = 0.001
    warped = 500.0 / (1j * 2.0 / h * np.tan(w * h / 2.0)) + 20.0
    expected = displayed_impedance(best.M, warped, 1j * w, T)
    assert np.max(np.abs(Zh / expected - 1)) < 1e-6
    assert sim.summary["channel_passive"]


def test_family_and_wave_are_not_B_classes(tmp_path):
    """They are offered by `optimize --class` and the study kind `optimize` (issue 20.4: its
    outputs, tests/test_study_kinds.py); the config's [optimize] class (used by demo and the
    other study kinds) keeps to the B classes."""
    from orchestrator.study import load_study
    from orchestrator.study.kinds import check

    assert "family" not in CLASSES and "wave" not in CLASSES
    with pytest.raises(ConfigError, match="optimize.class"):
        load_case(load_document(SECTION5, ['optimize.class="family"']))
    study = tmp_path / "study.toml"
    study.write_text(f"""
[study]
base = {json.dumps(str(SECTION5))}
[[parameter]]
name = "k"
path = "components.environment.k"
values = [500.0]
[task]
kind = "optimize"
classes = ["family", "wave"]
""")
    check(load_study(study))  # accepted
    study.write_text(study.read_text().replace('"wave"]', '"waves"]'))
    with pytest.raises(ConfigError, match="task.classes"):
        check(load_study(study))


def test_empty_family_is_a_clear_error(tmp_path):
    result = CliRunner().invoke(main, ["optimize", str(ROOT / "configs" / "variants" / "eye_pd.toml"),
                                       "--class", "family", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "family is empty" in result.output and "Traceback" not in result.output


def test_batch_cost_allocates_nothing_of_the_grid_size():
    """After a first call, :class:`BatchCost` evaluates stacks and single ``M`` on the thread's
    workspace: tracemalloc (numpy reports its buffers to it) sees at most numpy's own iterator
    buffers of a ufunc on strided halves (two of ``np.getbufsize()`` doubles, whatever the grid),
    against one block's product of 2 x 16384 doubles (two of them per block before); and
    the values do not change between calls (the workspace's old contents do not leak into a
    result: tolerance zero)."""
    import tracemalloc

    env = make_environment("SpringDamper", {"k": 500.0, "b": 20.0})
    qc = BatchCost(prepare(env, Grid("linear", -100.0, 100.0, 1000), 0.02))
    M = np.random.default_rng(5).normal(size=(70, 2, 2))
    first, one = qc(M), qc.one(*M[3].ravel())
    peaks = []
    for f in (lambda: qc(M), lambda: qc.one(*M[3].ravel())):
        tracemalloc.start()
        try:
            value = f()
            peaks.append(tracemalloc.get_traced_memory()[1])
        finally:
            tracemalloc.stop()
        assert np.array_equal(value, first if np.ndim(value) else one)
    assert max(peaks) <= 2 * np.getbufsize() * 8 + 4096 < 2 * batch_cost.BLOCK_POINTS * 8, peaks
