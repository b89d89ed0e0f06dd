"""Scattering algebra (eqs. 3-6) and the displayed impedance (eqs. 7, 8)."""

import numpy as np
import pytest

from orchestrator.analysis.environment import make_environment
from orchestrator.analysis.impedance import displayed_impedance, displayed_impedance_eq8
from orchestrator.analysis.scattering import (ScatteringError, scattering_matrix, supply_matrix, theta_roots,
                                              transformed_supply, wave_variables)

PE5 = supply_matrix(20.0, 0.0)             # Section 5: delta_e = 20, eps_e = 0
TABLE1 = np.array([[76.51, -2.8], [-2.8, 4.28]])
W_GRID = np.concatenate([-np.logspace(-1, 3, 200)[::-1], np.logspace(-1, 3, 200)])


def test_table1_gives_the_printed_P_B():
    # the paper prints P_B = [[-0.0035, -0.0007], [-0.0007, 0.0006]] (4 decimals)
    P_B = transformed_supply(TABLE1, PE5)
    np.testing.assert_array_equal(np.round(P_B, 4), [[-0.0035, -0.0007], [-0.0007, 0.0006]])


def test_returned_M_satisfies_eq4_and_eq6():
    s = scattering_matrix(TABLE1, PE5)
    P_B = s.P_B
    # eq. (4): cot 2 theta = (eps_B - delta_B) / (2 eta_B), eps_B = -P22, delta_B = -P11, eta_B = P12
    lhs, rhs = 1 / np.tan(2 * s.theta), (P_B[0, 0] - P_B[1, 1]) / (2 * P_B[0, 1])
    assert abs(lhs - rhs) <= 1e-12 * abs(rhs)
    W = np.linalg.inv(s.M).T @ PE5 @ np.linalg.inv(s.M)
    assert abs(W[0, 1]) <= 1e-12 * np.max(np.abs(W))
    assert W[0, 0] > 0 > W[1, 1]
    # eq. (6): M^T W M = P_e (relative to |P_e| = 20)
    assert np.max(np.abs(s.M.T @ np.diag(np.diag(W)) @ s.M - PE5)) <= 1e-12 * 20


def test_both_roots_are_90_degrees_apart_and_only_one_is_passive():
    passive, other = theta_roots(TABLE1, PE5)
    assert abs(abs(passive - other) - np.pi / 2) < 1e-15
    for theta, sign in ((passive, 1), (other, -1)):
        R = np.array([[np.cos(theta), np.sin(theta)], [-np.sin(theta), np.cos(theta)]])
        W = R @ transformed_supply(TABLE1, PE5) @ R.T
        assert np.sign(W[0, 0]) == sign


def test_nearly_singular_B_keeps_eq6_and_ill_conditioned_is_rejected():
    # det B = 1e-6 (cond 4e6): P_B is huge, but theta comes from adj(B) without cancellation;
    # eq. (4) holds to rounding and eq. (6) to rounding relative to |M|^2 |W| (backward error)
    B = np.array([[1.0, 1.0], [1.0, 1.0 + 1e-6]])
    s = scattering_matrix(B, PE5)
    assert abs(s.W[0, 1]) <= 1e-15 * np.max(np.abs(s.W))
    backward = np.max(np.abs(s.M)) ** 2 * np.max(np.abs(s.W))
    assert np.max(np.abs(s.M.T @ np.diag(np.diag(s.W)) @ s.M - PE5)) <= 1e-15 * backward
    with pytest.raises(ScatteringError):
        scattering_matrix([[1.0, 1.0], [1.0, 1.0 + 1e-12]], PE5)
    with pytest.raises(ScatteringError):
        scattering_matrix(TABLE1, supply_matrix(1.0, 1.0))  # delta eps >= 1/4: not indefinite


def test_wave_variables_are_eq4_for_a_passive_supply():
    B, theta = wave_variables(10.0)
    s = scattering_matrix(B, supply_matrix(0.0, 0.0))
    assert abs(s.theta - theta) < 1e-15


def test_eq7_equals_eq8():
    env = make_environment("EyeTissue")
    s = 1j * W_GRID
    Ze = env.response(s)
    M = scattering_matrix(TABLE1, supply_matrix(0.483, 0.0)).M
    for T in (0.0, 0.003, 0.02):
        np.testing.assert_allclose(displayed_impedance_eq8(M, Ze, s, T), displayed_impedance(M, Ze, s, T),
                                   rtol=1e-10)  # same rational function, different rounding


def test_no_delay_is_transparent():
    env = make_environment("MassSpringDamper")
    s = 1j * W_GRID
    Ze = env.response(s)
    M = scattering_matrix(TABLE1, PE5).M
    np.testing.assert_allclose(displayed_impedance(M, Ze, s, 0.0), Ze, rtol=1e-12)


def test_wave_variables_free_space_and_spring_closed_forms():
    b, T, k = 10.0, 0.02, 500.0
    B, theta = wave_variables(b)
    M = scattering_matrix(B, supply_matrix(0.0, 0.0), theta=theta).M
    s = 1j * W_GRID
    tanh = np.tanh(s * T / 2)
    # free space: a lossless line of impedance b, open at the far end
    np.testing.assert_allclose(displayed_impedance(M, np.zeros_like(s), s, T), b * tanh, rtol=1e-12, atol=1e-12)
    # spring Z_e = k/s: transmission-line formula Z_h = b (Z_e + b tanh) / (b + Z_e tanh)
    Ze = k / s
    np.testing.assert_allclose(displayed_impedance(M, Ze, s, T), b * (Ze + b * tanh) / (b + Ze * tanh), rtol=1e-12)
