"""Human FMU: intended-motion profiles and the arm impedance law, against numpy/scipy."""

from pathlib import Path

import numpy as np
import pytest
import scipy.signal
from fmpy.fmi1 import FMICallException

from orchestrator.fmu import replay_from_state
from orchestrator.identify import grid_multisine
from orchestrator.paths import COMPONENTS_DIR

H = 1e-3          # communication step
STOP = 3.0        # long enough to cover t_start, the ramp/sweep and the hold after it
COMMON = dict(amplitude=0.01, offset=0.003, t_start=0.2, duration=1.5, K_h=0.0, B_h=0.0)
# Tolerance of profile comparisons: both sides evaluate the same closed forms in double
# precision; sin/cos of phases up to ~100 rad lose a few ulps of the phase, so 1e-12 m
# (1e-10 relative to the 1 cm amplitude) leaves ample margin and catches any formula error.
TOL = 1e-12


def run_profile(slave, steps=int(round(STOP / H)), **parameters):
    """Times and (x_d, xdot_d) at each communication point, inputs x_m = xdot_m = 0."""
    human = slave("Human").initialize(**{**COMMON, **parameters})
    t, x, v = [], [], []
    for _ in range(steps + 1):
        t.append(human.time)
        xd, vd = human.get("x_d", "xdot_d")
        x.append(xd)
        v.append(vd)
        human.step(H)
    return np.array(t), np.array(x), np.array(v)


def test_constant_step_ramp(slave):
    A, x0, t0, D = COMMON["amplitude"], COMMON["offset"], COMMON["t_start"], COMMON["duration"]
    t, x, v = run_profile(slave, profile="constant")
    assert np.all(x == x0) and np.all(v == 0.0)
    t, x, v = run_profile(slave, profile="step")
    np.testing.assert_allclose(x, np.where(t >= t0, x0 + A, x0), rtol=0, atol=TOL)
    assert np.all(v == 0.0)
    t, x, v = run_profile(slave, profile="ramp")
    tau = t - t0
    np.testing.assert_allclose(x, x0 + A * np.clip(tau / D, 0.0, 1.0), rtol=0, atol=TOL)
    np.testing.assert_allclose(v, np.where((tau >= 0) & (tau < D), A / D, 0.0), rtol=0, atol=TOL)


def test_sine(slave):
    A, x0, t0, w = COMMON["amplitude"], COMMON["offset"], COMMON["t_start"], 7.0
    t, x, v = run_profile(slave, profile="sine", frequency=w)
    tau = t - t0
    on = tau >= 0
    np.testing.assert_allclose(x, x0 + np.where(on, A * np.sin(w * tau), 0.0), rtol=0, atol=TOL)
    np.testing.assert_allclose(v, np.where(on, A * w * np.cos(w * tau), 0.0), rtol=0, atol=1e-11)


@pytest.mark.parametrize("profile, method", [("chirp_lin", "linear"), ("chirp_log", "logarithmic")])
def test_chirp_against_scipy(slave, profile, method):
    """During the sweep x_d matches scipy.signal.chirp (in Hz, cosine phase -90 deg = sine);
    after it the profile is a sine at w1 continuing the phase; xdot_d is the derivative."""
    A, x0, t0, D = COMMON["amplitude"], COMMON["offset"], COMMON["t_start"], COMMON["duration"]
    w0, w1 = 2.0, 30.0
    t, x, v = run_profile(slave, profile=profile, w0=w0, w1=w1)
    tau = t - t0
    sweep = (tau >= 0) & (tau <= D)
    expected = A * scipy.signal.chirp(tau[sweep], w0 / (2 * np.pi), D, w1 / (2 * np.pi),
                                      method=method, phi=-90.0)
    np.testing.assert_allclose(x[sweep], x0 + expected, rtol=0, atol=1e-11)
    # after the sweep: A sin(phi_D + w1 (tau - D)), phi_D read from the end of the sweep
    phase_end = (w0 * D + (w1 - w0) * D / 2 if method == "linear"
                 else w0 * D * (w1 / w0 - 1) / np.log(w1 / w0))
    after = tau > D
    np.testing.assert_allclose(x[after], x0 + A * np.sin(phase_end + w1 * (tau[after] - D)),
                               rtol=0, atol=1e-11)
    # xdot_d = A w(tau) cos(phase): scipy's cosine chirp times the instantaneous frequency
    s = np.clip(tau, 0.0, D) / D
    w = w0 + (w1 - w0) * s if method == "linear" else w0 * (w1 / w0) ** s
    cosine = scipy.signal.chirp(tau[sweep], w0 / (2 * np.pi), D, w1 / (2 * np.pi), method=method)
    np.testing.assert_allclose(v[sweep], A * w[sweep] * cosine, rtol=0, atol=1e-10)


def test_multisine(slave):
    """Log-spaced frequencies with Schroeder phases; the peak over one period of w0 is the
    amplitude (within the 64-samples-per-period grid of w1: 1 - cos(pi/64) < 0.13%)."""
    A, x0, t0 = COMMON["amplitude"], COMMON["offset"], COMMON["t_start"]
    n, w0, w1 = 6, 2.0, 40.0
    t, x, v = run_profile(slave, profile="multisine", n_sines=n, w0=w0, w1=w1)
    i = np.arange(1, n + 1)
    w = w0 * (w1 / w0) ** ((i - 1) / (n - 1))
    phase = -np.pi * i * (i - 1) / n
    tau = t - t0
    on = tau >= 0
    shape = np.sin(np.outer(tau[on], w) + phase).sum(axis=1)
    dshape = (w * np.cos(np.outer(tau[on], w) + phase)).sum(axis=1)
    gain = np.dot(x[on] - x0, shape) / np.dot(shape, shape)  # least-squares amplitude per sine
    np.testing.assert_allclose(x[on], x0 + gain * shape, rtol=0, atol=TOL)
    np.testing.assert_allclose(v[on], gain * dshape, rtol=0, atol=1e-11)
    assert np.all(x[~on] == x0)
    fine = np.linspace(0, 2 * np.pi / w0, 200001)
    peak = gain * np.abs(np.sin(np.outer(fine, w) + phase).sum(axis=1)).max()
    assert abs(peak - A) <= 1.3e-3 * A


@pytest.mark.parametrize("grid", [
    dict(df=0.1, f_min=0.5, f_max=20.0, n_sines=29, rms=0.002),  # the (lines pushed up)
    dict(df=1.0, f_min=3.0, f_max=10.0, n_sines=8, rms=0.001),   # a full band (pulled down)
])
def test_multisine_grid_matches_python_and_is_periodic(slave, grid):
    """x_d and xdot_d equal the closed form of orchestrator.identify.grid_multisine (TOL as
    above: same formulas, phases up to ~1500 rad lose a few ulps), x_d repeats after 1/df
    (10000 or 1000 steps), and its RMS over one period is exactly the requested one (distinct
    lines below Nyquist are orthogonal over the period's samples: 1e-12 relative is rounding)."""
    x0, t0 = COMMON["offset"], COMMON["t_start"]
    n = int(round(1.0 / grid["df"] / H))
    t, x, v = run_profile(slave, steps=n + 400, profile="multisine_grid", **grid)
    f, a, phi = grid_multisine(grid["df"], grid["f_min"], grid["f_max"], grid["n_sines"], grid["rms"])
    tau = t - t0
    on = tau >= 0
    arg = 2 * np.pi * np.outer(tau[on], f) + phi
    np.testing.assert_allclose(x[on], x0 + np.sin(arg) @ a, rtol=0, atol=TOL)
    np.testing.assert_allclose(v[on], np.cos(arg) @ (2 * np.pi * f * a), rtol=0, atol=1e-11)
    assert np.all(x[~on] == x0)
    first = np.flatnonzero(on)[0]
    period = x[first:first + n]
    np.testing.assert_allclose(x[first + n:first + n + 200], period[:200], rtol=0, atol=TOL)
    assert np.sqrt(np.mean((period - x0) ** 2)) == pytest.approx(grid["rms"], rel=1e-12)


def test_multisine_grid_lines():
    """Lines snapped to distinct grid lines inside the band, whatever the crowding at its low
    end: the issue's 29 lines; a band that holds exactly n lines takes every one; n = 1."""
    f, a, phi = grid_multisine(0.1, 0.5, 20.0, 29, 0.002)
    k = np.round(f / 0.1).astype(int)
    assert np.allclose(f, k * 0.1, rtol=0, atol=1e-12) and np.all(np.diff(k) > 0)
    assert k[0] == 5 and k[-1] == 200 and len(k) == 29
    assert np.allclose(a, 0.002 * np.sqrt(2 / 29)) and phi[0] == 0.0
    assert np.array_equal(np.round(grid_multisine(1.0, 3.0, 10.0, 8, 1.0)[0]), np.arange(3, 11))
    assert grid_multisine(0.5, 2.2, 7.0, 1, 1.0)[0].tolist() == [2.0]
    with pytest.raises(ValueError, match="holds only 8 lines"):
        grid_multisine(1.0, 3.0, 10.0, 9, 1.0)
    with pytest.raises(ValueError, match="f_min >= df/2"):
        grid_multisine(1.0, 0.4, 10.0, 3, 1.0)


def test_impedance_law(slave):
    """f_h = K (x_d - x_m) + B (xdot_d - xdot_m) + m (xddot_d - xddot_m) for arbitrary inputs,
    xddot_m from the given input derivative, or else the backward difference of xdot_m."""
    K, B, m, A, w = 800.0, 30.0, 0.7, 0.01, 5.0
    rng = np.random.default_rng(7)
    xm, vm, am = rng.normal(size=(3, 40)) * [[0.01], [0.05], [0.5]]
    for with_derivative in (True, False):
        human = slave("Human").initialize(profile="sine", frequency=w, amplitude=A, K_h=K, B_h=B, m_h=m)
        for k in range(40):
            human.set(x_m=xm[k], xdot_m=vm[k])
            if with_derivative:
                human.derivatives(xdot_m=am[k])
                accel = am[k]
            else:
                accel = (vm[k] - vm[k - 1]) / H if k > 0 else 0.0
            t = human.time
            expected = (K * (A * np.sin(w * t) - xm[k]) + B * (A * w * np.cos(w * t) - vm[k])
                        + m * (-A * w * w * np.sin(w * t) - accel))
            # rounding: terms up to ~40 N summed, relative 1e-15 of them
            assert human.value("f_h") == pytest.approx(expected, rel=0, abs=1e-12)
            human.step(H)


def read_table(path):
    """(t, x) of a trajectory CSV: '#' comments and blank lines skipped, one header line."""
    lines = [line for line in open(path).read().splitlines()
             if line.strip() and not line.lstrip().startswith("#")]
    if lines[0].lstrip()[0].isalpha():
        lines = lines[1:]
    return np.loadtxt(lines, delimiter=",", unpack=True)


def check_csv_run(t, x, v, table_t, table_x, t_start, offset):
    tau = t - t_start
    np.testing.assert_allclose(x, offset + np.interp(tau, table_t, table_x), rtol=0, atol=TOL)
    segment = np.clip(np.searchsorted(table_t, tau, side="right") - 1, 0, len(table_t) - 2)
    slope = np.diff(table_x)[segment] / np.diff(table_t)[segment]
    inside = (tau >= table_t[0]) & (tau < table_t[-1])
    np.testing.assert_allclose(v, np.where(inside, slope, 0.0), rtol=0, atol=1e-11)


def test_csv_from_resources(slave):
    table_t, table_x = read_table(COMPONENTS_DIR / "Human" / "resources" / "example_trajectory.csv")
    t, x, v = run_profile(slave, steps=3600, profile="csv", csv_file="example_trajectory.csv")
    check_csv_run(t, x, v, table_t, table_x, COMMON["t_start"], COMMON["offset"])


def test_csv_from_path(slave, tmp_path):
    path = tmp_path / "motion.csv"
    path.write_text("time, position\n0, 0\n0.25, 0.004\n\n0.6, -0.002\n# note\n1.0, 0.001\n")
    t, x, v = run_profile(slave, steps=1500, profile="csv", csv_file=str(path))
    check_csv_run(t, x, v, *read_table(path), COMMON["t_start"], COMMON["offset"])


BAD = [
    (dict(K_h=-1.0), "K_h"),
    (dict(B_h=-0.5), "B_h"),
    (dict(m_h=-0.1), "m_h"),
    (dict(profile=10), "profile"),
    (dict(profile="ramp", duration=0.0), "duration"),
    (dict(profile="chirp_log", w0=0.0), "w0"),
    (dict(profile="multisine", n_sines=0), "n_sines"),
    (dict(profile="multisine_grid", df=0.0), "df"),
    (dict(profile="multisine_grid", df=0.1, f_min=0.04), "f_min"),
    (dict(profile="multisine_grid", f_min=2.0, f_max=1.0), "f_max"),
    (dict(profile="multisine_grid", df=0.1, f_min=0.5, f_max=1.0, n_sines=7), "n_sines"),
    (dict(profile="multisine_grid", rms=-0.001), "rms"),
    (dict(profile="csv"), "csv_file"),
    (dict(profile="csv", csv_file="no_such_file.csv"), "csv_file"),
]
BAD_CSV = [
    ("t,x_d\n0,0\n0.1,abc\n", "line 3 is malformed"),
    ("0,0\n0.1,0.2,0.3\n", "line 2 is malformed"),
    ("0,0\n0.2,1\n0.2,2\n", "times must increase"),
    ("0,0\n0.2,1\n0.1,2\n", "times must increase"),
    ("t,x_d\n", "no data rows"),
    ("0,nan\n", "line 1 is malformed"),
]


@pytest.mark.parametrize("parameters, name", BAD)
def test_bad_parameter(slave, parameters, name):
    human = slave("Human")
    with pytest.raises(FMICallException):
        human.initialize(**parameters)
    assert any(f"parameter {name}" in message for message in human.messages), human.messages


@pytest.mark.parametrize("text, detail", BAD_CSV)
def test_bad_csv(slave, tmp_path, text, detail):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    human = slave("Human")
    with pytest.raises(FMICallException):
        human.initialize(profile="csv", csv_file=str(path))
    assert any("parameter csv_file" in m and detail in m for m in human.messages), human.messages


def test_state_restore_continues_bit_for_bit(slave):
    """The CSV table (buffers) and the backward-difference memory come back with the state."""
    parameters = dict(profile="csv", csv_file="example_trajectory.csv", m_h=0.4)
    inputs = np.random.default_rng(3).normal(scale=0.01, size=(400, 2))

    def point(human, k):
        human.set(x_m=inputs[k, 0], xdot_m=inputs[k, 1])
        out = human.get("f_h", "x_d", "xdot_d")
        human.step(H)
        return out

    reference, restored, deserialised = replay_from_state(
        slave("Human").initialize(**parameters), slave("Human", "other").initialize(),
        point, 150, 400)
    assert np.array_equal(restored, reference) and np.array_equal(deserialised, reference)


@pytest.mark.slow
def test_csv_reads_decimal_points_in_a_comma_locale(slave, tmp_path, monkeypatch):
    """An importer running in a locale with a decimal comma (setlocale in the process) still
    gets the table as written: the FMU parses it in the C locale."""
    import locale
    import shutil
    import subprocess

    if shutil.which("localedef") is None:
        pytest.skip("localedef is not available to make a de_DE locale")
    subprocess.run(["localedef", "-i", "de_DE", "-f", "UTF-8", str(tmp_path / "de_DE.UTF-8")],
                   capture_output=True)  # exit status 1 means warnings only
    monkeypatch.setenv("LOCPATH", str(tmp_path))
    saved = locale.setlocale(locale.LC_NUMERIC)
    try:
        locale.setlocale(locale.LC_NUMERIC, "de_DE.UTF-8")
    except locale.Error:
        pytest.skip("the de_DE.UTF-8 locale could not be made")
    try:
        assert locale.localeconv()["decimal_point"] == ","
        path = tmp_path / "motion.csv"
        path.write_text("t, x_d\n0, 0\n0.5, 0.004\n1.0, -0.002\n")
        t, x, v = run_profile(slave, steps=1500, profile="csv", csv_file=str(path))
    finally:
        locale.setlocale(locale.LC_NUMERIC, saved)
    check_csv_run(t, x, v, *read_table(path), COMMON["t_start"], COMMON["offset"])


@pytest.mark.parametrize("uri, found", [
    ("{res_uri}", True),                                  # file:///abs/resources
    ("file://localhost{res_path}", True),                 # the local host named
    ("file:{res_path}", True),                            # RFC 8089's short form
    ("file:///%%%%", False),                              # malformed escapes: not "/"
    ("file:///tmp/%00x", False),                          # an escaped NUL
    ("file://fileserver/share{res_path}", False),         # another host: not //fileserver/share
    ("http://localhost{res_path}", False),                # another scheme
])
def test_the_resource_location_is_read_as_a_local_file_uri_or_refused(fmu, tmp_path, monkeypatch, uri, found):
    """fmuResourceLocation (FMI 2.0, 2.1.7: a URI) names the folder where a relative csv_file is
    looked up; anything that is not a local file URI is refused with a warning (the file is then
    looked up as given), never turned into another path."""
    from ctypes import byref
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, fmi2CoSimulation

    from orchestrator.fmu import _callbacks

    folder = extract(str(fmu("Human")), unzipdir=str(tmp_path / "human"))
    resources = Path(folder) / "resources"
    (resources / "mine.csv").write_text("t,x_d\n0,0\n1,0.01\n")
    monkeypatch.chdir(tmp_path)  # "mine.csv" as given: not here
    md = read_model_description(folder)
    messages = []
    slave = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="h")
    callbacks = _callbacks(messages)  # the project's driver: the variadic messages formatted
    text = uri.format(res_uri=resources.as_uri(), res_path=str(resources))
    slave.callbacks = callbacks
    slave.component = slave.fmi2Instantiate(b"h", fmi2CoSimulation, md.guid.encode(), text.encode(),
                                            byref(callbacks), 0, 1)
    assert slave.component
    try:
        vr = {v.name: v.valueReference for v in md.modelVariables}
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.setString([vr["csv_file"]], ["mine.csv"])
        profile = next(v for v in md.modelVariables if v.name == "profile")
        slave.setInteger([vr["profile"]], [int(next(i.value for i in profile.declaredType.items if i.name == "csv"))])
        try:
            slave.exitInitializationMode()
            loaded = True
        except Exception:
            loaded = False
        assert loaded == found, messages
        if not found:
            assert any("fmuResourceLocation" in m and "is not used" in m for m in messages), messages
    finally:
        slave.fmi2FreeInstance(slave.component)
