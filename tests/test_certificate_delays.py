"""The sampled certificate against every round trip from 1 to 200 steps.

tests/test_certificate.py checks it against the eigenvalues of the whole sampled loop at 15
delays (the expensive, independent model). Here every delay 1..200 at the loop's rate: the roots
of the loop's characteristic polynomial ``z^N d(z) - n(z)`` (``L = n/d`` from the cut sides,
mapped back to ``z`` by Tustin's map), found by numpy's companion matrix, a computation that
shares only the side models with the certificate (whose test is on the imaginary axis of the
bilinear variable, without any delay). A certified design must have every root inside the unit
circle except the simple DC offset root at ``z = 1``; a design with a root outside for some ``N``
must be refused.
"""

import functools
import warnings

import numpy as np
import pytest
import scipy.signal
from threadpoolctl import threadpool_limits

from orchestrator.analysis.certificate import certify, reflections, sides
from orchestrator.analysis.scattering import rotation, scattering_matrix, wave_variables
from orchestrator.case import analysis_case
from orchestrator.config import load_document
from orchestrator.optimization.sampled import NoSampledDesign, sampled_optimum
from orchestrator.system import load_system

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

DEVICE = ['components.hsi.scheme="zoh"']
TABLE1 = np.array([[76.51, -2.8], [-2.8, 4.28]])
CONFIGS = ["configs/eye_surgery.toml", "configs/eye_experiment.toml", "configs/section5.toml"]
#: A root this close to z = 1 is the DC offset mode (the polynomial's rounding at degree ~200
#: moves a simple root by ~1e-12; 1e-7 leaves room for it and is far from any physical mode).
DRIFT = 1e-7
#: Stable/unstable beyond rounding: |z| < 1 - 1e-10 or > 1 + 1e-10 (roots of the characteristic
#: polynomial are accurate to ~1e-12 here; a root within the band is neither, and fails both).
BAND = 1e-10


@functools.lru_cache(maxsize=None)
def loop(config):
    doc = load_document(config, DEVICE)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        case, Pe, prepared = analysis_case(doc)
        cut = sides(load_system(doc))
    Ms = {cls: case.optimum(cls).M for cls in ("diagonal", "symmetric")}
    Ms["table1"] = scattering_matrix(TABLE1, Pe).M
    B, theta = wave_variables(float(case.wave_optimum().b))
    Ms["wave_optimal"] = rotation(theta) @ B
    try:
        Ms["family"] = case.family_optimum().M
    except ValueError:
        pass
    supply = (-float(Pe[0, 0]), -float(Pe[1, 1]))
    for cls in ("symmetric", "free"):
        try:
            Ms[f"sampled_{cls}"] = sampled_optimum(cls, cut, prepared, supply).M
        except NoSampledDesign:
            pass
    return cut, Ms


def worst_roots(M, cut):
    """Per N = 1..200 the largest root modulus of z^N d - n, the DC root set apart."""
    (nl, dl), (nr, dr) = reflections(M, cut)
    fs = 1.0 / cut.h
    n, d = scipy.signal.bilinear(np.polymul(nl, nr), np.polymul(dl, dr), fs=fs)
    n, d = n / d[0], d / d[0]
    out = []
    for N in range(1, 201):
        roots = np.roots(np.polysub(np.concatenate([d, np.zeros(N)]), n))
        near = np.abs(roots - 1.0)
        if near.min() <= DRIFT:
            roots = np.delete(roots, int(np.argmin(near)))
        out.append(float(np.abs(roots).max()))
    return np.array(out)


@pytest.mark.parametrize("config", CONFIGS)
def test_every_delay_from_1_to_200_steps_agrees_with_the_certificate(config):
    cut, Ms = loop(config)
    seen = {"certified": 0, "refused_unstable": 0}
    with threadpool_limits(1):
        for name, M in Ms.items():
            cert = certify(M, cut)
            worst = worst_roots(M, cut)
            if cert.certified:
                assert worst.max() < 1 - BAND, (config, name, int(np.argmax(worst)) + 1, worst.max())
                seen["certified"] += 1
            if worst.max() > 1 + BAND:
                assert not cert.certified, (config, name)
                seen["refused_unstable"] += 1
    # the comparison is not empty: each loop has certified designs, and the paper's eq. (4)
    # optimum (or Table 1's design) is unstable on the physical eye and in Section 5
    assert seen["certified"] >= 1 and (seen["refused_unstable"] >= 1 or config.endswith("eye_experiment.toml"))
