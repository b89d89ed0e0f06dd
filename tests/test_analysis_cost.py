"""Cost J (eq. 14) on grids, its invariances, the w = 0 behaviour, disturbance rejection."""

import numpy as np
import pytest

from orchestrator.analysis.cost import Grid, GridError, cost, poles_in_band
from orchestrator.analysis.disturbance import disturbance_rejection, normalise
from orchestrator.analysis.environment import make_environment
from orchestrator.analysis.impedance import displayed_impedance
from orchestrator.analysis.scattering import scattering_matrix, supply_matrix

PE5 = supply_matrix(20.0, 0.0)
ENV5 = make_environment("SpringDamper", {"k": 500.0, "b": 20.0})
GRID5 = Grid("linear", -100.0, 100.0, 1000)
TABLE1 = np.array([[76.51, -2.8], [-2.8, 4.28]])


def test_J_is_invariant_under_B_to_cB_and_row_scaling_of_M():
    J0 = cost(scattering_matrix(TABLE1, PE5).M, ENV5, GRID5, 0.02)
    for c in (1e-3, 0.5, 7.0, 1e3):
        J = cost(scattering_matrix(c * TABLE1, PE5).M, ENV5, GRID5, 0.02)
        assert J == pytest.approx(J0, rel=1e-12)  # rounding only
    M = scattering_matrix(TABLE1, PE5).M
    assert cost(np.diag([-3.0, 0.01]) @ M, ENV5, GRID5, 0.02) == pytest.approx(J0, rel=1e-12)


def test_grid_weights_are_trapezoid_and_log_counts_twice():
    f = lambda w: 1.0 / (1.0 + w ** 2)  # noqa: E731
    lin = Grid("linear", -50.0, 50.0, 2001)
    assert np.sum(lin.weights() * f(lin.frequencies())) == pytest.approx(np.trapezoid(f(lin.frequencies()), lin.frequencies()), rel=1e-14)
    log = Grid("log", 1e-3, 1e3, 4001)
    w = log.frequencies()
    assert np.sum(log.weights() * f(w)) == pytest.approx(2 * np.trapezoid(f(w), w), rel=1e-14)
    # and both approximate the two-sided integral 2 atan(w_max) (pi for w_max -> inf)
    assert np.sum(log.weights() * f(w)) == pytest.approx(2 * (np.arctan(1e3) - np.arctan(1e-3)), rel=1e-5)


def test_grid_on_the_pole_is_rejected():
    with pytest.raises(GridError, match="pole"):
        cost(np.eye(2), ENV5, Grid("linear", -100.0, 100.0, 1001), 0.02)  # w = 0 is a grid point
    with pytest.raises(GridError):
        Grid("log", 0.0, 10.0, 10)


def test_integrand_at_zero_is_the_displayed_stiffness_error():
    # derivation in docs/analysis.md: Z_h ~ k_h / s with k_h = k det M / (det M + k T mu12 mu22)
    M = scattering_matrix(TABLE1, PE5).M
    T, k = 0.02, 500.0
    det = np.linalg.det(M)
    k_h = k * det / (det + k * T * M[0, 1] * M[1, 1])
    w = np.array([1e-4, 1e-5])
    Zh = displayed_impedance(M, ENV5.response(1j * w), 1j * w, T)
    np.testing.assert_allclose((Zh * 1j * w).real, k_h, rtol=1e-3)  # O(w) corrections
    assert poles_in_band(M, ENV5, GRID5, T) == [0.0]
    assert poles_in_band(M, ENV5, Grid("log", 1.0, 100.0, 100), T) == []


def test_disturbance_rejection_matches_the_loop_without_delay():
    # T = 0: f_m / d = (mu21 + mu22 Z_e) / (det M (1 + Z_e Y_m))
    M = normalise(scattering_matrix(TABLE1, PE5).M, PE5)
    W = np.linalg.inv(M).T @ PE5 @ np.linalg.inv(M)
    np.testing.assert_allclose(W, np.diag([1.0, -1.0]), atol=1e-12)
    s = 1j * np.logspace(-1, 3, 50)
    Ze, Ym = ENV5.response(s)[0], s / (0.5 * s ** 2 + 10 * s + 1000)
    expected = (M[1, 0] + M[1, 1] * Ze) / (np.linalg.det(M) * (1 + Ze * Ym))
    np.testing.assert_allclose(disturbance_rejection(M, Ze, Ym, s, 0.0, 0.0), expected, rtol=1e-12)
    # and with delay it is the closed loop solved numerically at one frequency
    s0, T1, T2 = 3j, 0.01, 0.015
    Ze0, Ym0 = ENV5.response(np.array([s0]))[0, 0], s0 / (0.5 * s0 ** 2 + 10 * s0 + 1000)
    m11, m12, m21, m22 = M.ravel()
    # unknowns x = [u_l, v_l, u_r, v_r, f_m] for d = 1
    A = np.array([[1, 0, 0, 0, -(m12 - m11 * Ym0)],
                  [0, 1, 0, 0, -(m22 - m21 * Ym0)],
                  [-np.exp(-s0 * T1), 0, 1, 0, 0],
                  [0, 0, -(m21 + m22 * Ze0) / (m11 + m12 * Ze0), 1, 0],
                  [0, 1, 0, -np.exp(-s0 * T2), 0]], dtype=complex)
    x = np.linalg.solve(A, np.array([0, 0, 1, 0, 0], dtype=complex))
    assert disturbance_rejection(M, Ze0, Ym0, s0, T1, T2) == pytest.approx(x[4], rel=1e-12)


def _plain_cost(M, prep):
    """The factorised error of ``cost_from`` as the plain numpy expression (fresh temporaries)."""
    m11, m12, m21, m22 = (M[..., i, j][..., None] for i, j in ((0, 0), (0, 1), (1, 0), (1, 1)))
    a, b, c, d = m12 * m21, m11 * m22, m11 * m21, m12 * m22
    zr, zi, z2r, z2i, er, ei, qr, qi, weight = prep.parts
    nr, ni = c + (a + b) * zr + d * z2r, (a + b) * zi + d * z2i
    dr, di = a * er - b + d * qr, a * ei + d * qi
    return ((nr * nr + ni * ni) / (dr * dr + di * di)) @ weight


def _peak_bytes(f):
    """The most memory traced while ``f()`` runs (numpy reports its buffers to tracemalloc)."""
    import tracemalloc

    tracemalloc.start()
    try:
        f()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_cost_kernel_reuses_its_workspace_and_keeps_the_bits():
    """``cost_from`` on the thread's workspace: the same bits as the plain expression (it runs
    the same IEEE operations in the same order, in place: tolerance zero). After a first
    evaluation it allocates nothing of the grid's size: what tracemalloc sees is at most numpy's
    own iterator buffers of a broadcasting ufunc (two of ``np.getbufsize()`` doubles, whatever
    the grid), where the plain expression allocates several blocks of candidates x points."""
    from orchestrator.analysis.cost import BLOCK_POINTS, cost_from, prepare

    rng = np.random.default_rng(3)
    stack = rng.normal(size=(100, 2, 2))
    ufunc_buffers = 2 * np.getbufsize() * 8 + 4096
    for n in (1000, 8000):                          # blocks of 32 and of 4 candidates
        prep = prepare(ENV5, Grid("linear", -100.0, 100.0, n), 0.02)
        step = BLOCK_POINTS // prep.Ze.size
        plain = lambda: np.concatenate([_plain_cost(stack[i:i + step], prep)  # noqa: E731
                                        for i in range(0, len(stack), step)])
        assert np.array_equal(cost_from(stack, prep), plain())
        assert cost_from(stack[7], prep) == _plain_cost(stack[7], prep)  # one M: a vector dot
        block = step * prep.Ze.size * 8
        assert _peak_bytes(plain) > 2 * block                            # what is avoided
        assert _peak_bytes(lambda: cost_from(stack, prep)) <= ufunc_buffers
        assert _peak_bytes(lambda: cost_from(stack[7], prep)) <= ufunc_buffers
