"""Environment impedances from the components' parameters (python-control transfer functions)."""

import numpy as np
import pytest

from orchestrator.analysis.environment import EnvironmentModelError, make_environment
from orchestrator.spec import load_spec


def test_spec_defaults_fill_missing_parameters():
    env = make_environment("MassSpringDamper", {"b": 300.0})
    defaults = load_spec("MassSpringDamper").defaults()
    assert env.params == {"m": defaults["m"], "b": 300.0, "k": defaults["k"]}


def test_transfer_functions_match_the_closed_forms():
    w = np.logspace(-1, 4, 50)
    s = 1j * w
    m, k, d, M, K, D = 0.000278, 1312.0, 0.483, 0.0082, 951.0, 3.03
    cases = [("SpringDamper", {"k": 500.0, "b": 20.0}, 500.0 / s + 20.0),
             ("MassSpringDamper", {"m": 2.0, "b": 30.0, "k": 400.0}, 2.0 * s + 30.0 + 400.0 / s),
             ("EyeTissue", {}, m * s + 1 / (1 / (M * s + D + K / s) + 1 / (d + k / s)))]
    for fmu, params, expected in cases:
        env = make_environment(fmu, params)
        np.testing.assert_allclose(env.response(s)[0], expected, rtol=1e-12)
        tf = env.transfer_functions()[0]
        np.testing.assert_allclose(np.array([complex(tf(x)) for x in s]), expected, rtol=1e-9)


def test_eye_limits_series_stiffness_and_tissue_mass():
    env = make_environment("EyeTissue")
    low, high = env.response(np.array([1e-4j, 1e7j]))[0]
    assert (low * 1e-4j).real == pytest.approx(951.0 * 1312.0 / (951.0 + 1312.0), rel=1e-6)
    assert (high / 1e7j).real == pytest.approx(0.000278, rel=1e-3)
    assert env.axis_poles() == [0.0]


def test_family_of_m():
    env = make_environment("EyeTissue", {}, {"parameter": "m", "spread": 0.05, "n": 5})
    np.testing.assert_allclose(env.values, 0.000278 * np.array([0.95, 0.975, 1.0, 1.025, 1.05]), rtol=1e-15)
    assert env.size == 5 and [p["m"] for p in env.members()] == list(env.values)
    with pytest.raises(EnvironmentModelError):
        make_environment("EyeTissue", {}, {"parameter": "q", "spread": 0.05, "n": 5})
    with pytest.raises(EnvironmentModelError):
        make_environment("SpringDamper", {"k": -1.0})
