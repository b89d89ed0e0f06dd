"""split-run's join of the two halves' records (orchestrator.deploy.pair): by communication
point, the link's columns and each end's channel energy by side, E:channel their sum, a failed
side's columns NaN where it has no rows and the joint summary naming it."""

import numpy as np
import pytest

from orchestrator.deploy.pair import Side, join
from orchestrator.results import Record, integrate, write

H = 0.001


def half(directory, rows, signals, link_stats, share_power, failure=None):
    """Write a half's results as `telecosim run` does: its signals, its link's statistics, its
    E:channel (the integral of ``share_power``)."""
    times = np.arange(rows) * H
    names = list(signals) + [f"channel.{k}" for k in link_stats]
    data = np.column_stack([signals[n] for n in signals] + [link_stats[k] for k in link_stats])
    energy = {"E:channel": integrate(times, share_power)}
    summary = {"status": "failed" if failure else "ok", "steps": rows - 1,
               "error": failure["message"] if failure else None, "failure": failure}
    write(directory, Record(times, names, ["N"] * len(signals) + ["s"] * len(link_stats), data,
                           energy, summary), plots=False)
    return energy["E:channel"]


def side(name, directory, returncode):
    s = Side(name, directory / f"{name}.toml", directory, [], "channel")
    s.returncode = returncode
    import json

    s.summary = json.loads((directory / "summary.json").read_text())
    return s


def test_the_records_join_by_point_with_the_channel_energy_of_both_ends(tmp_path):
    t = np.arange(6) * H
    f_m, f_e = np.sin(50 * t), np.cos(30 * t)
    E_op = half(tmp_path / "operator", 6, {"scattering_l.f_m": f_m, "channel.v_l": f_m},
                {"delay": np.where(t < 2 * H, 0.0, 0.01), "lost": np.arange(6.0),
                 "rtt": np.where(t < 2 * H, 0.0, 0.02)}, 2.0 * f_m)
    patient_delay = 0.010 + 0.002 * (np.arange(6) % 2)  # alternating 10 and 12 ms
    E_pa = half(tmp_path / "patient", 6, {"environment.f_e": f_e, "channel.u_r": f_e},
                {"delay": patient_delay, "lost": np.zeros(6)}, -f_e)
    joint = join({"operator": side("operator", tmp_path / "operator", 0),
                  "patient": side("patient", tmp_path / "patient", 0)})
    names = joint.names
    assert names == ["scattering_l.f_m", "channel.v_l", "operator:channel.delay",
                     "operator:channel.lost", "operator:channel.rtt", "environment.f_e",
                     "channel.u_r", "patient:channel.delay", "patient:channel.lost"]
    np.testing.assert_array_equal(joint.data[:, 0], f_m)  # the rows, unchanged
    np.testing.assert_array_equal(joint.data[:, 5], f_e)
    # the channel energy: the sum of the two ends' shares (trapezoid of the summed power)
    np.testing.assert_allclose(joint.energy["E:channel"], integrate(t, 2.0 * f_m - f_e),
                               rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(joint.energy["E:operator:channel"], E_op)
    np.testing.assert_array_equal(joint.energy["E:patient:channel"], E_pa)
    s = joint.summary
    assert s["status"] == "ok" and not s["failed"] and s["rows"] == 6
    assert set(s["energy_J"]) == {"operator:channel", "patient:channel", "channel"}
    # the delay over the points after the first round trip (before it the link says 0)
    assert s["halves"]["operator"]["link"]["delay_mean"] == pytest.approx(0.01, rel=1e-12)
    assert s["halves"]["operator"]["link"]["delay_std"] == pytest.approx(0.0, abs=1e-15)  # 0.01 at each
    assert s["halves"]["operator"]["link"]["lost"] == 5.0
    assert s["halves"]["patient"]["link"]["delay_max"] == pytest.approx(0.012, rel=1e-12)
    # the jitter: the standard deviation of the delivered delays (1 ms for 10, 12, 10, ... ms)
    assert s["halves"]["patient"]["link"]["delay_std"] == pytest.approx(0.001, rel=1e-9)


def test_a_failed_side_keeps_the_others_rows_and_is_named(tmp_path):
    t = np.arange(8) * H
    half(tmp_path / "operator", 8, {"scattering_l.f_m": t}, {"delay": np.full(8, 0.01)}, t)
    failure = {"kind": "fmu", "step": 3, "time": 0.003, "message": "no packet from the peer"}
    half(tmp_path / "patient", 3, {"environment.f_e": t[:3]}, {"delay": np.full(3, 0.01)}, t[:3],
         failure)
    joint = join({"operator": side("operator", tmp_path / "operator", 0),
                  "patient": side("patient", tmp_path / "patient", 1)})
    data, names = joint.data, joint.names
    np.testing.assert_array_equal(data[:, names.index("scattering_l.f_m")], t)  # all 8 kept
    patient = data[:, names.index("environment.f_e")]
    np.testing.assert_array_equal(patient[:3], t[:3])
    assert np.isnan(patient[3:]).all()
    s = joint.summary
    assert s["status"] == "failed" and s["rows"] == 8
    assert s["failed"] == [{"side": "patient", "step": 3, "time": 0.003, "error": "no packet from the peer"}]
    assert s["halves"]["operator"]["status"] == "ok"
