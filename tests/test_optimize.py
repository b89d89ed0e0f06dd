"""Optimiser: structure result, certified reference, the swarm against it (Section 5)."""

import numpy as np
import pytest

from orchestrator.analysis.cost import Grid, cost
from orchestrator.analysis.environment import make_environment
from orchestrator.analysis.scattering import scattering_matrix, supply_matrix
from orchestrator.optimization import box, certified_optimum, swarm_optimum
from orchestrator.optimization.structure import b_from_phi, matrices, phi_of, reachable_arcs

PE5 = supply_matrix(20.0, 0.0)
ENV5 = make_environment("SpringDamper", {"k": 500.0, "b": 20.0})
GRID5 = Grid("linear", -100.0, 100.0, 1000)
T5 = 0.001  # configs/section5.toml
VARIANTS = [("diagonal", "nonneg"), ("symmetric", "nonneg"), ("symmetric", "signed"),
            ("full", "nonneg"), ("full", "signed")]


def test_Z_h_depends_on_B_only_through_phi():
    rng = np.random.default_rng(3)
    for _ in range(20):
        B = rng.uniform(-1, 1, (2, 2))
        M = scattering_matrix(B, PE5).M
        rep = matrices(phi_of(M), PE5)
        assert cost(M, ENV5, GRID5, 0.02) == pytest.approx(float(cost(rep, ENV5, GRID5, 0.02)), rel=1e-9)


@pytest.mark.parametrize("cls, bounds", VARIANTS)
def test_b_from_phi_reaches_phi_inside_the_class(cls, bounds):
    lower, upper = box(cls, bounds, 100.0)
    for lo, hi in reachable_arcs(PE5, cls, bounds):
        for phi in np.linspace(lo, hi, 9)[1:-1]:
            B = b_from_phi(phi, PE5, cls, bounds, 100.0)
            assert np.all(B >= -100.0) and np.all(B <= 100.0)
            if bounds == "nonneg":
                assert np.all(B >= 0)
            if cls != "full":
                assert B[0, 1] == B[1, 0]
            if cls == "diagonal":
                assert B[0, 1] == 0
            d = (phi_of(scattering_matrix(B, PE5).M) - phi + np.pi / 2) % np.pi - np.pi / 2
            assert abs(d) < 1e-10


def test_nonneg_classes_reach_exactly_the_diagonal_arc():
    # docs/analysis.md: for delta_e, eps_e >= 0 every non-negative B displays what a diagonal one does
    for Pe in (PE5, supply_matrix(0.483, 0.0), supply_matrix(0.5, 0.3)):
        arcs = {v: reachable_arcs(Pe, *v) for v in VARIANTS}
        for v in VARIANTS:
            expected = arcs[("symmetric", "signed")] if v[1] == "signed" else [(0.0, np.pi / 2)]
            np.testing.assert_allclose(arcs[v], expected, atol=1e-12)


@pytest.mark.parametrize("cls", ["symmetric", "full"])
def test_nonneg_B_beyond_the_diagonal_arc(cls):
    """A supply lacking output passivity (eps_e < 0): where n = P_e^-1 m1 has n1 n2 < 0 the
    non-negative symmetric and full classes reach directions no diagonal B reaches, with a
    B >= 0 (the t-shift of b_from_phi that makes G_12 >= 0) whose eq. (4) M has that direction."""
    from orchestrator.optimization.structure import first_row, reachable

    Pe = supply_matrix(0.1, -1.0)
    beyond = 0
    for lo, hi in reachable_arcs(Pe, cls, "nonneg"):
        for phi in np.linspace(lo, hi, 41)[1:-1]:
            n = np.linalg.solve(Pe, first_row(phi))
            if n[0] * n[1] >= 0:
                continue
            beyond += 1
            assert not reachable(phi, Pe, "diagonal", "nonneg")
            B = b_from_phi(phi, Pe, cls, "nonneg", 100.0)
            assert np.all(B >= 0) and B[0, 1] == B[1, 0] and B[0, 1] > 0
            d = (phi_of(scattering_matrix(B, Pe).M) - phi + np.pi / 2) % np.pi - np.pi / 2
            assert abs(d) < 1e-10
    assert beyond >= 10  # the branch was exercised


@pytest.mark.parametrize("cls, bounds", VARIANTS)
def test_reference_is_not_beaten_by_random_B(cls, bounds):
    best = certified_optimum(ENV5, T5, cls, bounds, 100.0, GRID5)
    assert best.J == pytest.approx(float(cost(best.M, ENV5, GRID5, T5)), rel=1e-12)
    lower, upper = box(cls, bounds, 100.0)
    rng = np.random.default_rng(0)
    from orchestrator.optimization.classes import _unpack
    from orchestrator.analysis.scattering import batch_matrices
    M, valid = batch_matrices(_unpack(rng.uniform(lower, upper, (4000, lower.size)), cls), PE5)
    assert np.min(cost(M[valid], ENV5, GRID5, T5)) >= best.J * (1 - 1e-12)


@pytest.mark.parametrize("cls, bounds", VARIANTS)
def test_swarm_reaches_the_reference_over_ten_seeds(cls, bounds):
    best = certified_optimum(ENV5, T5, cls, bounds, 100.0, GRID5)
    for seed in range(10):
        found = swarm_optimum(ENV5, T5, cls, bounds, 100.0, GRID5, seed=seed, swarm=20, iterations=40, restarts=1)
        assert found.J <= best.J * 1.001, seed
        assert found.J >= best.J * (1 - 1e-9)  # the reference is the global minimum


def test_section5_headline():
    # all five variants share one optimum (phi in the diagonal arc), J = 733.885 on this grid
    values = [certified_optimum(ENV5, T5, *v, 100.0, GRID5).J for v in VARIANTS]
    np.testing.assert_allclose(values, values[0], rtol=1e-9)
    assert values[0] == pytest.approx(733.885, abs=1e-3)
