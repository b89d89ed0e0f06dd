"""Environment FMUs (SpringDamper, MassSpringDamper, EyeTissue) against independent expectations.

The analytic impedances below are written from the formulas of docs/conventions.md, independently of the
polynomial form that ``orchestrator.validate`` builds; the discrete reference is scipy's
bilinear discretisation (``validate.tustin_reference``), independent of the C code.
"""

import math

import numpy as np
import pytest

from orchestrator.validate import behaviour, references

H = 1e-3
EYE = dict(m=0.278e-3, k=1312.0, d=0.483, M=8.2e-3, K=951.0, D=3.03)


def z_spring_damper(s, k=500.0, b=20.0):
    return k / s + b


def z_mass_spring_damper(s, m=1.0, b=100.0, k=2000.0):
    return m * s + b + k / s


def z_eye(s, m=EYE["m"], k=EYE["k"], d=EYE["d"], M=EYE["M"], K=EYE["K"], D=EYE["D"]):
    """The corrected eq. (13) (docs/conventions.md, "Eye model")."""
    return m * s + 1.0 / (1.0 / (M * s + D + K / s) + 1.0 / (d + k / s))


CLOSED_FORM = {"SpringDamper": z_spring_damper, "MassSpringDamper": z_mass_spring_damper,
               "EyeTissue": z_eye}
MASS = {"SpringDamper": 0.0, "MassSpringDamper": 1.0, "EyeTissue": EYE["m"]}

# Frequencies (rad/s) where the backward-difference mass term (no input derivatives) misses
# 1 % / 1 deg at h = 1 ms: its error m w^2 h / 2 (real part) is a visible fraction of |Z_e|
# only for the 1 kg mass of MassSpringDamper. Listed explicitly so nothing else can miss silently.
NO_DERIVATIVE_MISSES = {"SpringDamper": [], "MassSpringDamper": [50.0, 100.0, 200.0],
                        "EyeTissue": []}


def test_eye_reading_of_eq13():
    """Eq. (13) as printed, with D, K, d, k replaced by their reciprocals, is the admittance
    1/Z_e of the corrected model (the erratum in docs/conventions.md). Units: M s + D + K/s and d + k/s are
    impedances (N s/m), and so is Z_e. Limits: the series stiffness k K/(k + K) at low
    frequency, m s + d at high frequency."""
    m, k, d, M, K, D = (EYE[n] for n in ("m", "k", "d", "M", "K", "D"))

    def printed(s, D, K, d, k):  # eq. (13) as printed
        return 1.0 / (m * s + 1.0 / (D * K * s / (D * K * M * s ** 2 + K * s + D) + d * k * s / (d + k * s)))

    s = 1j * np.logspace(-2, 5, 50)
    assert np.allclose(printed(s, 1 / D, 1 / K, 1 / d, 1 / k) * z_eye(s), 1.0, rtol=1e-12)
    low = 1j * 1e-4
    assert abs(z_eye(low) * low / (k * K / (k + K)) - 1) < 1e-6
    high = 1j * 1e9
    assert abs((z_eye(high) - m * high) / d - 1) < 1e-3


@pytest.mark.parametrize("name", references.ENVIRONMENTS)
def test_polynomial_model_matches_closed_form(name):
    w = np.logspace(-1, 4, 40)
    assert np.allclose(references.analytic_impedance(name, w), CLOSED_FORM[name](1j * w), rtol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("name", references.ENVIRONMENTS)
def test_impedance_with_input_derivatives(fmu, name):
    """1 % / 1 deg at 1 ms over 0.1-200 rad/s (the acceptance bound) with dv/dt supplied."""
    outcome = behaviour.check_impedance(fmu(name), name, derivatives=True)
    assert outcome.passed, outcome.detail
    for w, z, _, _ in outcome.data["rows"]:
        expected = CLOSED_FORM[name](1j * w)
        assert abs(abs(z) / abs(expected) - 1) <= 0.01
        assert abs(math.degrees(np.angle(z / expected))) <= 1.0


@pytest.mark.parametrize("name", references.ENVIRONMENTS)
def test_fitted_impedance_is_the_warped_continuous_one(fmu, name):
    """With input derivatives the FMU is the Tustin model: Z_d(e^{jwh}) = Z_p(j w') + j w m,
    w' = (2/h) tan(wh/2) (Z_p = Z_e without the mass). The fit recovers it to 1e-6 relative
    (least squares over >= 1000 samples of an exactly periodic steady state; the limit covers
    the decayed transient and rounding)."""
    for w in (10.0, 200.0):
        z = behaviour.impedance_response(fmu(name), w, H, derivatives=True)
        warped = 2 / H * math.tan(w * H / 2)
        expected = CLOSED_FORM[name](1j * warped) - MASS[name] * 1j * warped + MASS[name] * 1j * w
        assert abs(z - expected) <= 1e-6 * abs(expected)


@pytest.mark.slow
@pytest.mark.parametrize("name", references.ENVIRONMENTS)
def test_impedance_without_derivatives(fmu, name):
    """Without dv/dt the mass term is a backward difference: only the listed frequencies may
    miss 1 % / 1 deg, each converging at first order when h is halved twice, and every fit
    equals the discrete model Z_p(jw') + m (1 - e^{-jwh})/h."""
    path = fmu(name)
    outcome = behaviour.check_no_derivatives(path, name)
    assert outcome.passed, outcome.detail
    assert outcome.data["misses"] == NO_DERIVATIVE_MISSES[name], outcome.detail
    for w, z, _, _ in outcome.data["rows"]:
        warped = 2 / H * math.tan(w * H / 2)
        expected = (CLOSED_FORM[name](1j * warped) - MASS[name] * 1j * warped
                    + MASS[name] * (1 - np.exp(-1j * w * H)) / H)
        assert abs(z - expected) <= 1e-6 * abs(expected)
    for w in outcome.data["misses"]:
        convergence = behaviour.mass_convergence(path, name, w)
        assert convergence.passed, convergence.detail
        errors = convergence.data["errors"]
        assert errors[0] > errors[1] > errors[2]
        # the leading error term is the backward difference's real part m w^2 h / 2
        predicted = MASS[name] * w ** 2 * H / 2 / abs(CLOSED_FORM[name](1j * w))
        assert errors[0] == pytest.approx(predicted, rel=0.1)


@pytest.mark.parametrize("name", references.ENVIRONMENTS)
def test_samples_equal_the_tustin_reference(fmu, name):
    """FMU samples == scipy bilinear model + mass scheme to 1e-10 relative (only rounding
    separates two implementations of the same recurrence)."""
    outcome = behaviour.check_tustin_reference(fmu(name), name)
    assert outcome.passed, outcome.detail
    v, dv = behaviour.reference_velocity(3000, H, seed=7)
    for derivative in (dv, None):
        f = behaviour.fmu_force(fmu(name), v, H, derivative)
        ref = references.tustin_reference(name, v, H, derivative)
        assert np.max(np.abs(f - ref)) <= 1e-10 * np.max(np.abs(ref))


@pytest.mark.parametrize("name", references.ENVIRONMENTS)
@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_input_energy_never_negative(fmu, name, seed):
    """h sum_{i<=k} f_i v_i >= 0 at every k for a random velocity from rest. Rounding slack:
    1e-12 of the accumulated |f v| (the sums are of order 1e-3 J, rounding 1e-16 each)."""
    energy, scale = behaviour.input_energy(fmu(name), seed)
    assert np.all(energy >= -1e-12 * scale)
    assert energy[-1] > 0


@pytest.mark.parametrize("name", references.ENVIRONMENTS)
def test_discrete_min_real_part_at_least_delta(name):
    """min Re Z_d(e^{jwh}) over (0, pi/h] >= delta_e = inf Re Z_e(jw) within 1e-9, for the
    FMU's scheme with the backward-difference mass and for the proper part alone (mass 0)."""
    delta = references.continuous_delta(name)
    expected_delta = {"SpringDamper": 20.0, "MassSpringDamper": 100.0, "EyeTissue": EYE["d"]}[name]
    assert delta == pytest.approx(expected_delta, abs=1e-9)
    assert references.discrete_min_real(name, H)[0] >= delta - 1e-9
    proper_only = {"m": 0.0}
    assert references.discrete_min_real(name, H, parameters=proper_only)[0] >= delta - 1e-9


def test_eye_delta_is_the_high_frequency_limit():
    """Re Z_e(jw) of the eye decreases towards d: its infimum d = 0.483 is approached as w -> inf
    (1.104 at low frequency, 0.751 at 1000 rad/s)."""
    w = np.logspace(-2, 7, 2000)
    re = z_eye(1j * w).real
    assert np.all(re >= EYE["d"])
    assert re[-1] == pytest.approx(EYE["d"], abs=1e-6)
    assert z_eye(1j * 0.01).real == pytest.approx(1.1037, abs=1e-3)


def test_zoh_discretisation_of_the_eye_is_not_passive_enough():
    """The counter-example of docs/conventions.md ("Discrete time", rule 1): holding the input over a 1 ms step and integrating the
    eye exactly (ZOH) gives min Re Z_d = -0.165 (proper part) < 0 < delta_e = 0.483; with the
    backward-difference mass still only 0.098 < delta_e. Tustin keeps >= delta_e."""
    delta = references.continuous_delta("EyeTissue")
    zoh_proper, _ = references.discrete_min_real("EyeTissue", H, "zoh", parameters={"m": 0.0})
    zoh_with_mass, _ = references.discrete_min_real("EyeTissue", H, "zoh")
    assert zoh_proper == pytest.approx(-0.1646, abs=1e-3)
    assert zoh_proper < 0.0 < delta
    assert zoh_with_mass < delta
    # the damping ZOH removes from the spring part is about k_series h / 2 at low frequency
    k_series = EYE["k"] * EYE["K"] / (EYE["k"] + EYE["K"])
    w_low = np.array([0.5])
    removed = (references.discrete_impedance("EyeTissue", w_low, H, "bilinear", {"m": 0.0})
               - references.discrete_impedance("EyeTissue", w_low, H, "zoh", {"m": 0.0})).real[0]
    assert removed == pytest.approx(k_series * H / 2, rel=1e-3)
