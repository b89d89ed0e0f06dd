"""The sampled certificate (orchestrator.analysis.certificate) checked by computations that do not
trust it: the spectral radius of the exact sampled loop over delays and rates, 60 s
co-simulations, a dense evaluation of the loop gain on the unit circle, the discrete KYP LMI and
a textbook sampled-data fact."""

import dataclasses
import functools
import math
import warnings

import numpy as np
import pytest

from orchestrator.analysis.certificate import Side, certify, sampled_indices, sampled_indices_lmi, sides
from orchestrator.analysis.sampled import sampled_loop
from orchestrator.analysis.scattering import scattering_matrix, wave_variables, rotation
from orchestrator.case import analysis_case
from orchestrator.config import load_document
from orchestrator.experiment.stability import long_run
from orchestrator.optimization import design_assignments, design_overrides, design_values
from orchestrator.stability_map import point, variant
from orchestrator.system import load_system

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

CONFIGS = ["configs/eye_surgery.toml", "configs/section5.toml", "configs/msd.toml", "configs/eye_experiment.toml"]
EYE_SINGLE_RATE = "tests/data/eye_single_rate.toml"  # the eye loop with every block at the one step
DEVICE = ['components.hsi.scheme="zoh"']  # the physical device: force held by the DAC
TABLE1 = np.array([[76.51, -2.8], [-2.8, 4.28]])
RATES = (250.0, 1000.0, 2500.0, 10000.0)
# Round trips (steps, T1 = floor(N/2) h, T2 = N h - T1): every N to 10, then to 200 about
# log-spaced (the whole loop's eigenvalues cost ~5 min for 1..200 at every rate); every N from 1
# to 200 at the loop's rate is in tests/test_certificate_delays.py.
DELAYS = tuple(range(1, 11)) + (14, 20, 50, 100, 200)


def quiet(doc):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_system(doc)


@functools.lru_cache(maxsize=None)
def designs(config):
    """``{name: (doc, M)}``: the designs the product recommends on the physical device."""
    doc = load_document(config, DEVICE)
    case, Pe, _ = analysis_case(doc)
    found = {cls: case.optimum(cls) for cls in ("diagonal", "symmetric")}
    try:
        found["family"] = case.family_optimum()
    except ValueError:  # delta_e < 0: no certified family
        pass
    found["table1"] = scattering_matrix(TABLE1, Pe)
    out = {name: design_overrides(design_values(d.B, d.theta)) for name, d in found.items()}
    b = float(case.wave_optimum().b)
    out["wave_optimal"] = design_overrides({"mode": "wave", "b": b})
    Ms = {name: rotation(d.theta) @ d.B for name, d in found.items()}
    B, theta = wave_variables(b)
    Ms["wave_optimal"] = rotation(theta) @ B
    return {name: (doc.with_overrides(o), Ms[name]) for name, o in out.items()}


@functools.lru_cache(maxsize=None)
def verdicts(config):
    """``{(design, rate): (certified, [Point per delay])}`` for every design and rate."""
    from threadpoolctl import threadpool_limits

    out = {}
    with threadpool_limits(1):  # eigenvalue problems of ~200 states: 1 BLAS thread is faster
        for name, (doc, M) in designs(config).items():
            system = quiet(doc)
            for rate in RATES:
                at = variant(system, h=1.0 / rate)
                out[name, rate] = (certify(M, sides(at)), [point(variant(at, steps=N)) for N in DELAYS])
    return out


@pytest.mark.parametrize("config", CONFIGS)
def test_no_design_the_certificate_accepts_is_unstable(config):
    for (name, rate), (cert, points) in verdicts(config).items():
        unstable = [N for N, p in zip(DELAYS, points) if p.rho - p.error >= 1.0]
        if cert.certified:  # every delay: rho < 1 established (beyond its rounding bound)
            assert all(p.rho + p.error < 1.0 for p in points), (name, rate, [p.rho for p in points])
        if unstable:  # the certificate must refuse what the sampled loop shows unstable
            assert not cert.certified, (name, rate, unstable)


@pytest.mark.parametrize("config", CONFIGS)
def test_certified_designs_decay_in_60_s_cosimulations_at_their_tightest_delay(config):
    system = quiet(load_document(config, DEVICE))
    h = float(system.step)
    rate = min(RATES, key=lambda r: abs(r - 1.0 / h))  # the config's own rate
    ran = 0
    for name, (doc, M) in designs(config).items():
        cert, points = verdicts(config)[name, rate]
        if abs(rate - 1.0 / h) > 1e-9 or not cert.certified:
            continue
        N = DELAYS[int(np.argmax([p.rho for p in points]))]
        T1 = (N // 2) * h
        run = long_run(load_system(doc, [f"components.channel.T1={T1!r}", f"components.channel.T2={N * h - T1!r}"]),
                       {"long_run": 60.0}, "auto")
        assert run.diverged_at is None and run.duration == pytest.approx(60.0, abs=2 * h), name
        assert run.peaks[-1] < run.peaks[0], (name, N)  # the free response decays
        ran += 1
    if config in ("configs/eye_surgery.toml", "configs/eye_experiment.toml"):
        assert ran >= 1  # the eye loops have certified designs at their rate (not vacuous)


def test_the_paper_designs_that_fail_on_the_device_are_refused():
    # eq. (4)'s symmetric optimum on the eye at 1 kHz (rho 1.00026 at N = 7) and Table 1's B with
    # eq. (4) in the experiment's loop (1.0024 at N = 3): unstable on the physical device
    for config, name, N in (("configs/eye_surgery.toml", "symmetric", 7),
                            ("configs/eye_experiment.toml", "table1", 3)):
        cert, points = verdicts(config)[name, 1000.0]
        assert points[DELAYS.index(N)].rho > 1.0 + 1e3 * points[DELAYS.index(N)].error
        assert not cert.certified and cert.margin < 0


# ---------------------------------------------------------------- against independent computations

def side_response(system, instances, drive, measure, w):
    """The FRF of one side from the full sampled model of its instances alone (the cut inputs
    exogenous, a fast group keeping its members among them): independent of the certificate's
    reduction to polynomials."""
    groups = [(n, tuple(m for m in members if m in instances)) for n, members in system.fast_groups]
    part = dataclasses.replace(system, components={n: c for n, c in system.components.items() if n in instances},
                               connections=[c for c in system.connections
                                            if c.source[0] in instances and c.target[0] in instances],
                               fast_groups=[(n, members) for n, members in groups if members])
    return sampled_loop(part).frequency_response(drive, measure, w)


@pytest.mark.parametrize("config, name", [("configs/eye_surgery.toml", "family"),
                                          ("configs/eye_surgery.toml", "symmetric"),
                                          ("configs/eye_experiment.toml", "symmetric")])
def test_margin_and_tightest_frequency_against_a_dense_unit_circle(config, name):
    doc, M = designs(config)[name]
    system = quiet(doc)
    s = sides(system)
    h = s.h
    w = np.linspace(1e-4, 1.0, 20001) * math.pi / h  # 20001 points up to Nyquist
    Gl = side_response(system, {"human", "hsi"}, "hsi.f_m", "hsi.xdot_m", w) * s.scale
    Gr = side_response(system, {"teleoperator", "environment"}, "teleoperator.xdot_cmd", "teleoperator.f_e", w)
    (m11, m12), (m21, m22) = M
    L = (m11 * Gl + m12) / (m22 + m21 * Gl) * (m21 + m22 * Gr) / (m11 + m12 * Gr)
    cert = certify(M, s)
    value = 1 - np.abs(L) ** 2
    if cert.dc == "drift":
        value = value / (1 - np.cos(w * h))
    i = int(np.argmin(value))
    # the grid can only miss the minimum from above; between grid points the function moves by
    # at most its slope times the spacing (observed < 1e-5 relative here): 1e-4 of the scale
    tol = 1e-4 * max(1.0, abs(value[i]))
    assert cert.margin <= value[i] + 1e-9
    assert cert.margin >= value[i] - tol
    assert cert.certified == (value[i] > 0)
    assert abs(cert.frequency - w[i]) <= 5e-3 * math.pi / h  # the minimum is well separated here


@pytest.mark.parametrize("config", ["configs/eye_surgery.toml", "configs/eye_experiment.toml"])
def test_sampled_indices_unit_circle_against_the_discrete_kyp_lmi(config):
    s = sides(quiet(designs(config)["family"][0]))
    for side, sign in ((s.operator, -1.0), (s.remote, 1.0)):
        exact, lmi = sampled_indices(side, sign), sampled_indices_lmi(side, sign)
        # delta: the solver's accuracy (Clarabel reports "optimal_inaccurate" on the eye's remote
        # side, 2e-5 relative observed; the unit-circle value is exact to the roots' rounding)
        assert lmi.delta == pytest.approx(exact.delta, rel=1e-4, abs=1e-7)
        # the LMI's eps is computed at delta backed off by 1e-7: it may only be larger
        assert lmi.eps >= exact.eps - 1e-5 * max(1.0, abs(exact.eps))


@pytest.mark.parametrize("m, h", [(0.5, 1e-3), (0.3, 4e-3), (2.0, 1e-4)])
def test_zoh_mass_has_delta_minus_h_over_2m(m, h):
    # a mass behind a zero-order hold, velocity sampled: v_{k+1} = v_k + h f_k / m, so
    # Y(z) = (h/m) / (z - 1) and Re Y(e^{jwh}) = -h / (2m) at every w (the hold's half-step lag);
    # the HSI block alone at the loop's rate (the shipped eye steps it at step/10)
    doc = load_document(EYE_SINGLE_RATE, [*DEVICE, f"components.hsi.m_d={m}", "components.hsi.b_d=0.0",
                                                     f"simulation.step={h}", "components.channel.T1=0.0",
                                                     "components.channel.T2=0.0"])
    system = quiet(doc)
    w = np.linspace(0.01, 0.99, 7) * math.pi / h
    Y = side_response(system, {"hsi"}, "hsi.f_h", "hsi.xdot_m", w)
    np.testing.assert_allclose(Y.real, -h / (2 * m), rtol=1e-9)
    side = Side.from_z("operator", np.array([h / m]), np.array([1.0, -1.0]), h, ("hsi",))
    idx = sampled_indices(side)
    assert idx.delta == pytest.approx(-h / (2 * m), rel=1e-9)
    assert idx.eps == pytest.approx(0.0, abs=1e-9)  # Re Y - delta = 0 on the whole circle


@pytest.mark.parametrize("rate", [2500.0, 5000.0, 10000.0])
def test_high_rates_keep_the_certificate_accurate(rate):
    """At high rates the sides' poles crowd z = 1; in the bilinear form the certificate still
    certifies the eye's family optimum (a channel-passive design that decays at every delay
    checked), with its offset mode found at DC; the sampled loop agrees at short delays."""
    h = 1.0 / rate
    doc = load_document("configs/eye_surgery.toml", DEVICE)
    case, _, _ = analysis_case(doc)
    best = case.family_optimum()
    sets = [f"{k}={v!r}" for k, v in design_assignments(design_values(best.B, best.theta)).items()]
    for N in (1, 5, 20):
        system = quiet(load_document("configs/eye_surgery.toml", [*DEVICE, *sets, f"simulation.step={h!r}",
                                                                 f"components.channel.T1={(N // 2) * h!r}",
                                                                 f"components.channel.T2={(N - N // 2) * h!r}"]))
        c = certify(rotation(best.theta) @ best.B, sides(system))
        assert c.certified and c.dc == "drift" and c.margin > 0, (rate, N, c.reason)
        assert sampled_loop(system).spectral_radius() < 1.0
