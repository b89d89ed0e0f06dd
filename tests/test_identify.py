"""orchestrator.identify: FRF by FFT, LS3, six-parameter fit, equation error, rendering error.

Every expectation is independent of the code under test: the eye's impedance from the
python-control polynomials of orchestrator.analysis.environment, a record from scipy.signal
(lsim, lfilter, freqz), the coefficient map from sympy, Table 3 as printed.
"""

from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from orchestrator import identify
from orchestrator.analysis.environment import make_environment
from orchestrator.analysis.impedance import displayed_impedance
from orchestrator.simulation import simulate
from orchestrator.spec import load_spec
from orchestrator.transparency import multisine_frequencies, scattering_matrix_of

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "eye_surgery.toml"
H = 1e-3
DF, F_MIN, F_MAX, N_LINES = 0.1, 0.5, 20.0, 29      # the excitation, period 10 s
LINES = identify.grid_multisine(DF, F_MIN, F_MAX, N_LINES, 1.0)[0]
W = 2 * np.pi * LINES
# the guess of the nonlinear fit, away from the truth by factors 0.3..4 in every parameter
FAR = dict(zip(identify.PARAMETERS, np.array(list(identify.EYE.values())) * [3, 0.5, 4, 0.3, 2, 0.4]))


def multisine(t, df, f_min, f_max, n_lines, rms):
    """The grid multisine at the times t."""
    f, a, phi = identify.grid_multisine(df, f_min, f_max, n_lines, rms)
    return np.sin(2 * np.pi * np.outer(t, f) + phi) @ a


def relative_errors(found, expected):
    return {name: abs(found[name] / expected[name] - 1) for name in expected}


def eye_response(w):
    """Z_e(jw) of the EyeTissue spec's parameters, python-control's polynomials."""
    return np.asarray(make_environment("EyeTissue").response(1j * np.asarray(w))).ravel()


def test_eye_is_the_spec():
    """EYE holds the EyeTissue spec's start values; double_circuit is its impedance (1e-12)."""
    start = {v.name: v.start for v in load_spec("EyeTissue").variables}
    assert {name: start[name] for name in identify.PARAMETERS} == identify.EYE
    np.testing.assert_allclose(identify.double_circuit(identify.EYE, 1j * W), eye_response(W), rtol=1e-12)


@pytest.mark.slow
def test_double_circuit_fit_recovers_the_eye():
    """Noise-free Z_e at the 29 excited lines, starts around a guess off by factors 0.3..4:
    the best start recovers every parameter within 1e-6 relative (measured 2e-12); the
    starts that reach it agree within 1e-6."""
    fit = identify.fit_double_circuit(W, eye_response(W), guess=FAR, n_starts=8, seed=1)
    errors = relative_errors(fit.params, identify.EYE)
    assert max(errors.values()) < 1e-6, errors
    assert fit.residual < 1e-10 and fit.n_best >= 1 and max(fit.spread.values()) < 1e-6
    assert fit.at_bound == []
    assert len(fit.starts) == 8 and fit.costs.shape == (8,) and fit.params == fit.starts[int(np.argmin(fit.costs))]
    again = identify.fit_double_circuit(W, eye_response(W), guess=FAR, n_starts=8, seed=1)
    assert again.params == fit.params  # deterministic


@pytest.mark.slow
def test_double_circuit_fit_of_a_degenerate_circuit():
    """A mass-spring-damper M s + D + K/s is the double circuit with the eyeball branch open
    (M, K, D of the fit -> 0 or infinity): the tissue branch takes it, m, k, d = M, K, D, and
    at_bound names parameters of the open branch. Tolerance 1e-5 relative: the box leaves the
    open branch an admittance ~ 1/(1e6 D_eye) = 3e-7 s/N against the 0.25 of 1/D (measured
    1.3e-6)."""
    M, D, K = 0.02, 4.0, 800.0
    fit = identify.fit_double_circuit(W, M * 1j * W + D + K / (1j * W), guess=identify.EYE)
    assert max(relative_errors(fit.params, {"m": M, "k": K, "d": D}).values()) < 1e-5, fit.params
    assert fit.residual < 1e-10 and fit.at_bound and set(fit.at_bound) <= {"M", "K", "D"}


def test_equation_error_recovers_the_eye():
    """The linear equation-error fit and the coefficient map, same data: within 1e-6 relative
    (measured 9e-11); its estimate is the default guess of the nonlinear fit."""
    found = identify.fit_equation_error(W, eye_response(W))
    errors = relative_errors(found, identify.EYE)
    assert max(errors.values()) < 1e-6, errors
    fit = identify.fit_double_circuit(W, eye_response(W))
    assert max(relative_errors(fit.params, identify.EYE).values()) < 1e-6


@pytest.mark.slow
def test_coefficient_map_symbolically():
    """sympy: circuit_polynomials is Z's N/D with D monic, and the inverse map of
    circuit_from_polynomials (its docstring's formulas) gives back every parameter
    identically, 1/M being a root of the quadratic and b0 = K k / M the seventh equation."""
    sp = pytest.importorskip("sympy")
    m, k, d, M, K, D, s, mu = sp.symbols("m k d M K D s mu", positive=True)
    params = dict(m=m, k=k, d=d, M=M, K=K, D=D)
    Z = m * s + 1 / (1 / (M * s + D + K / s) + 1 / (d + k / s))
    num, den = (sp.Poly(sp.expand(p), s).all_coeffs() for p in sp.fraction(sp.together(Z)))
    num, den = [c / den[0] for c in num], [c / den[0] for c in den]
    ours_num, ours_den = identify.circuit_polynomials(params)
    assert all(sp.simplify(a - b) == 0 for a, b in zip(list(ours_num) + list(ours_den), num + den))
    b4, b3, b2, b1, b0 = num
    a2, a1 = den[1], den[2]
    d_ = b3 - b4 * a2
    c0 = b2 - b4 * a1 - d_ * a2
    quadratic = 2 * d_**3 * mu**2 - d_ * (d_ * a2 - 2 * c0) * mu - (d_ * a1 + c0 * a2 - b1)
    k_ = c0 + d_**2 / M
    assert sp.simplify(quadratic.subs(mu, 1 / M)) == 0
    for found, expected in [(b4, m), (d_, d), (k_, k), (M * a2 - d_, D), (M * a1 - k_, K),
                            ((M * a1 - k_) * k_ / M, b0)]:
        assert sp.simplify(found - expected) == 0


def test_coefficient_map_numerically():
    """circuit_from_polynomials inverts circuit_polynomials, coefficients on any common scale,
    for the eye and 200 random circuits within a decade of it in every parameter (in ~20 % of
    them both roots of the quadratic are positive, so the choice by b0 is exercised): to 1e-9
    relative (measured 3e-11 over 2000). Far more unequal branches lose digits to cancellation
    (d = b3 - m a2, K = M a1 - k): 1e-4 within two decades."""
    rng = np.random.default_rng(5)
    eye = np.array(list(identify.EYE.values()))
    cases = [identify.EYE] + [dict(zip(identify.PARAMETERS, eye * 10 ** rng.uniform(-1, 1, 6)))
                              for _ in range(200)]
    for params in cases:
        num, den = identify.circuit_polynomials(params)
        found = identify.circuit_from_polynomials(7.0 * num, 7.0 * den)
        assert max(relative_errors(found, params).values()) < 1e-9, (params, found)


def test_ls3_recovers_a_mass_spring_damper():
    """A mass-spring-damper f = M xddot + D xdot + K x driven by the grid multisine force
    (scipy.signal.lsim, exact for the piecewise-linear input it interpolates), 2 s warm-up
    dropped, 10 s record: LS3 recovers K, D, M within 0.5 % (central differences are low by
    (wh)^2/6 and (wh)^2/12 at most: 0.26 %, 0.13 % at 20 Hz); c ~ 0, residual small."""
    M, D, K = 0.02, 4.0, 800.0
    t = np.arange(12000) * H
    force = multisine(t, DF, F_MIN, F_MAX, N_LINES, 1.0)
    _, x, _ = scipy.signal.lsim(([1.0], [M, D, K]), force, t)
    fit = identify.fit_ls3(x[2000:], force[2000:], H)
    errors = relative_errors({"K": fit.K, "D": fit.D, "M": fit.M}, {"K": K, "D": D, "M": M})
    assert max(errors.values()) < 5e-3, errors
    assert abs(fit.c) < 1e-3 and fit.residual < 5e-3


def test_frf_of_a_filter_is_its_discrete_frf():
    """A linear filter's periodic steady state (lfilter over 3 periods of 2 s, the first
    dropped: its transient decays as 0.9^2000): the FFT FRF over the two remaining periods
    equals scipy.signal.freqz at the bins to 1e-9 relative (measured 8e-13)."""
    df = 0.5
    b, a = scipy.signal.butter(4, 0.05)
    n = int(round(1 / df / H))
    t = np.arange(3 * n) * H
    velocity = multisine(t, df, F_MIN, F_MAX, 20, 0.01)
    force = scipy.signal.lfilter(b, a, velocity)
    lines = identify.grid_multisine(df, F_MIN, F_MAX, 20, 1.0)[0]
    Z = identify.frf(velocity[n:], force[n:], H, lines, 1 / df)
    _, expected = scipy.signal.freqz(b, a, worN=2 * np.pi * lines * H)
    np.testing.assert_allclose(Z, expected, rtol=1e-9, atol=0)


def test_etfe_of_a_whole_period_record_is_the_discrete_frf():
    """The same filter's periodic steady state, two whole periods: the ratio of the whole
    record's DFTs is reported exactly at the excited lines (the bins between them hold
    rounding errors only: |V| below 1e-9 of its peak) and equals freqz there (1e-9 relative,
    measured 8e-13). A record cut from a chirp has no such property (docs/reproduction.md)."""
    df = 0.5
    b, a = scipy.signal.butter(4, 0.05)
    n = int(round(1 / df / H))
    t = np.arange(3 * n) * H
    velocity = multisine(t, df, F_MIN, F_MAX, 20, 0.01)
    force = scipy.signal.lfilter(b, a, velocity)
    lines = identify.grid_multisine(df, F_MIN, F_MAX, 20, 1.0)[0]
    f, Z = identify.etfe(velocity[n:], force[n:], H, F_MIN, F_MAX)
    np.testing.assert_allclose(f, lines, rtol=1e-12)
    _, expected = scipy.signal.freqz(b, a, worN=2 * np.pi * lines * H)
    np.testing.assert_allclose(Z, expected, rtol=1e-9, atol=0)
    with pytest.raises(ValueError, match="no DFT bin"):
        identify.etfe(velocity[:100], force[:100], H, 1.0, 2.0)


def test_frf_of_the_eye_loop_is_eq7(fmus):
    """The pieces in the pipeline: configs/eye_surgery.toml (1 kHz, 10 ms each way, wave
    variables b = 10) under the issue's multisine_grid, 2 s warm-up dropped, one 10 s period:
    the FRF is eq. (7) for the applied M within 0.5 % in magnitude and 0.5 deg (the sampled
    loop's own FRF differs from the continuous formula; measured 0.23 %, 0.13 deg), and
    multisine_frequencies gives the grid lines."""
    grid = ['components.human.profile="multisine_grid"', "components.human.n_sines=29",
            "simulation.stop=12.0"]
    result = simulate(CONFIG, grid)
    human = result.system.components["human"]
    np.testing.assert_allclose(multisine_frequencies(human), W, rtol=1e-15)
    record = slice(2000, 12000)
    assert result.times[record][0] == pytest.approx(2.0) and result.times.size == 12001
    Z = identify.frf(np.asarray(result["hsi.xdot_m"])[record], np.asarray(result["scattering_l.f_m"])[record],
                     H, LINES, 1 / DF)
    channel = result.system.components["channel"]
    Zh = displayed_impedance(scattering_matrix_of(result.system), eye_response(W), 1j * W,
                             channel.value("T1") + channel.value("T2"))
    assert np.max(np.abs(np.abs(Z / Zh) - 1)) < 5e-3
    assert np.max(np.abs(np.angle(Z / Zh, deg=True))) < 0.5


def test_rendering_error_reproduces_table3():
    """Table 2's M, K, D against the eye give Table 3's percentages truncated (erratum 9 of
    docs/reproduction.md; m against Table 2's rounded 0.27 g)."""
    table2 = {"diagonal": dict(M=10.87e-3, K=313.0, D=4.39, m=0.63e-3),
              "symmetric": dict(M=9.24e-3, K=625.0, D=4.01, m=0.51e-3)}
    table3 = {"diagonal": dict(M=32, K=67, D=44, m=133), "symmetric": dict(M=12, K=34, D=32, m=88)}
    for design, values in table2.items():
        errors = identify.rendering_error(values, {**identify.EYE, "m": 0.27e-3})
        assert {name: int(e) for name, e in errors.items()} == table3[design]
    assert identify.rendering_error(identify.EYE) == dict.fromkeys(identify.PARAMETERS, 0.0)


N_PERIOD = int(round(1 / DF / H))
RECORD = np.sin(2 * np.pi * 0.5 * np.arange(N_PERIOD) * H)
WITH_NAN = RECORD.copy()
WITH_NAN[17] = np.nan
BAD_FRF = [
    (dict(h=3e-4), "not an integer.*choose a step that divides the period"),
    (dict(velocity=np.tile(RECORD, 2)[:N_PERIOD + 5], force=np.tile(RECORD, 2)[:N_PERIOD + 5]),
     "not a whole number of periods.*drop its first 5 samples"),
    (dict(velocity=RECORD[:500], force=RECORD[:500]), "shorter than one period.*at least one whole period"),
    (dict(velocity=WITH_NAN), "velocity holds NaN or inf \\(first at sample 17\\)"),
    (dict(force=RECORD[:-1]), "differ in length"),
    (dict(frequencies=[0.5, 0.55]), "line 0.55 Hz lies between DFT bins.*multisine_grid"),
    (dict(frequencies=[0.5, 600.0]), "below Nyquist"),
    (dict(h=0.0), "step h"),
]


@pytest.mark.parametrize("change, message", BAD_FRF)
def test_frf_refuses_bad_records(change, message):
    arguments = dict(velocity=RECORD, force=RECORD, h=H, frequencies=[0.5], period=1 / DF)
    with pytest.raises(ValueError, match=message):
        identify.frf(**{**arguments, **change})


def test_other_bad_input():
    with pytest.raises(ValueError, match="too short for 4 unknowns"):
        identify.fit_ls3(RECORD[:5], RECORD[:5], H)
    with pytest.raises(ValueError, match="position holds NaN"):
        identify.fit_ls3(WITH_NAN, RECORD, H)
    with pytest.raises(ValueError, match="pass guess="):
        identify.fit_double_circuit(W, eye_response(W), guess={**identify.EYE, "d": -1.0})
    with pytest.raises(ValueError, match="not those of a double circuit"):
        identify.circuit_from_polynomials([1.0, 1.0, 1.0, 1.0, 1.0], [1.0, 1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="at least 3 frequencies"):
        identify.fit_double_circuit(W[:2], eye_response(W[:2]), guess=identify.EYE)
