"""The loop split over loopback in lock-step is the whole loop (issue 18 item 2): the eye loop
cut at its channel, both halves run against each other by `split-run` with N = T / h steps
each way, against `telecosim run`'s record of the whole loop with its DelayChannel (and its
TdpaChannel) of T = N h; and the show's path (orchestrator.deploy.show) for 0.3 s.

Not bit for bit, to the loop tolerance (docs/deploy.md, "Lock-step is the whole loop"): the
whole loop's plan solves both sides in one algebraic loop (the channel declares u_r depends on
u_l, so the scattering blocks, the channel, the teleoperator and the environment are one
strongly connected component, Newton on the tears channel.u_r and teleoperator.xdot_s), the
split halves solve only the patient side's (teleoperator.xdot_s alone; the operator half has
none). Newton accepts a point when its residual is within simulation.loop_tolerance (1e-10,
relative to 1 + |x|), so the two plans' values agree to that, not to the last bit (measured:
3e-15)."""

import socket

import numpy as np
import pytest

from orchestrator.deploy.pair import run_pair
from orchestrator.deploy.show import show
from orchestrator.deploy.split import Network, split, write_halves
from orchestrator.paths import CONFIGS_DIR
from orchestrator.simulation import simulate
from orchestrator.system import load_system

pytestmark = pytest.mark.slow  # two processes of seconds each per run

SHORT = ["simulation.stop=0.3"]


def free_ports() -> Network:
    """Two UDP ports free now (another session's tests may hold 5001/5002)."""
    sockets = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
    for s in sockets:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in sockets]
    for s in sockets:
        s.close()
    return Network(operator_port=ports[0], patient_port=ports[1])


def split_run(config, overrides, tmp_path):
    system = load_system(config, overrides)
    write_halves(split(system, network=free_ports()), tmp_path / "split")
    summary = run_pair(tmp_path / "split", tmp_path / "out")
    from orchestrator.results import read

    return summary, read(tmp_path / "out")


def whole(config, overrides):
    return simulate(config, overrides, warn=False)


#: the TdpaChannel's outputs and the links' that are the same energies
ENDS = {"channel.E_pc_l": "operator:channel.E_pc", "channel.E_pc_r": "patient:channel.E_pc"}


def worst(result, joined) -> float:
    """max over the whole loop's signals and energies of |whole - split| / (1 + |whole|)."""
    out = 0.0
    for name in result.names + list(result.energy):
        a, b = result[name], joined[ENDS.get(name, name)].to_numpy()
        out = max(out, float(np.max(np.abs(a - b) / (1.0 + np.abs(a)))))
    return out


@pytest.mark.parametrize("config", ["eye_surgery.toml", "variants/eye_tdpa_wave.toml"])
def test_the_split_loop_in_lockstep_is_the_whole_loop(config, tmp_path):
    path = CONFIGS_DIR / config
    summary, joined = split_run(path, SHORT, tmp_path)
    assert summary["status"] == "ok" and summary["rows"] == 301, summary["failed"]
    result = whole(path, SHORT)
    tolerance = result.system.loop_tolerance
    np.testing.assert_array_equal(joined["time"].to_numpy(), result.times)
    assert worst(result, joined) <= tolerance
    # the channel energy of the two ends is the whole channel's
    np.testing.assert_allclose(joined["E:channel"], result["E:channel"], rtol=0, atol=tolerance)
    # the test tells a step apart: the whole loop one step slower forward is far off
    slower = whole(path, SHORT + ["components.channel.T1=0.011"])
    assert worst(slower, joined) > 1e3 * tolerance


def test_the_split_loop_with_two_delays_in_lockstep_is_the_whole_loop(tmp_path):
    """T1 = 10 ms forward, T2 = 20 ms backward: each end waits its own direction's N (the
    patient 10, the operator 20), and the joined record is the whole loop's to the loop
    tolerance (module docstring), as with one delay."""
    path = CONFIGS_DIR / "eye_surgery.toml"
    delays = SHORT + ["components.channel.T1=0.01", "components.channel.T2=0.02"]
    summary, joined = split_run(path, delays, tmp_path)
    assert summary["status"] == "ok" and summary["rows"] == 301, summary["failed"]
    result = whole(path, delays)
    assert worst(result, joined) <= result.system.loop_tolerance
    assert joined["operator:channel.age"].iloc[-1] == 20 and joined["patient:channel.age"].iloc[-1] == 10
    # the test tells the directions apart: the whole loop with the delays swapped is far off
    swapped = whole(path, SHORT + ["components.channel.T1=0.02", "components.channel.T2=0.01"])
    assert worst(swapped, joined) > 1e3 * result.system.loop_tolerance


def test_a_half_whose_delays_are_not_its_peers_is_refused_by_its_identity(tmp_path):
    """The patient half edited to wait 11 steps where the operator's believes 10: the two
    identity strings differ in their delay_steps pair, and both halves fail at start-up naming
    the peer's hash and the fix (split again), the operator's too (the patient answers the
    HELLO it refuses), long before the connect time-out."""
    import json

    from click.testing import CliRunner

    from orchestrator.cli import main

    system = load_system(CONFIGS_DIR / "eye_surgery.toml", SHORT)
    write_halves(split(system, network=free_ports()), tmp_path / "split")
    patient = tmp_path / "split" / "patient.toml"
    text = patient.read_text()
    assert text.count("\ndelay_steps = 10\n") == 1
    patient.write_text(text.replace("\ndelay_steps = 10\n", "\ndelay_steps = 11\n"))
    result = CliRunner().invoke(main, ["split-run", str(tmp_path / "split"), "--out",
                                       str(tmp_path / "out"), "--force"])
    assert result.exit_code == 1 and "Traceback" not in result.output, result.output
    failed = {f["side"]: f["error"] for f in json.loads((tmp_path / "out" / "summary.json").read_text())["failed"]}
    for side in ("operator", "patient"):
        assert "runs another configuration: its identity hash" in failed[side], failed
        assert "run both halves written by one `telecosim split`" in failed[side]


def test_the_show_runs_the_three_designs_split_in_lockstep(tmp_path):
    figures = show(tmp_path, seconds=0.3, mode="lockstep", network=free_ports())
    assert set(figures) == {"eq4", "certified", "tdpa"}
    for name, f in figures.items():
        assert f["status"] == "ok" and f["points"] == 301, (name, f["failed"])
        assert np.isfinite(f["peak_force_N"]) and f["peak_force_N"] > 0
        for side, link in f["link"].items():
            # one clock on one machine: NTP's offset error is at most half the round trip
            assert 0 < link["rtt"] < 0.1 and abs(link["offset"]) <= link["rtt"] / 2 + 1e-9, (name, side)
            assert link["lost"] == 0 and link["stale"] == 0 and link["delay_mean"] >= 0
    # TDPA keeps the channel passive (to the rounding of summary.json's passive test)
    assert figures["tdpa"]["channel_passive"] and figures["tdpa"]["channel_min_J"] >= -1e-9


def test_a_half_that_cannot_start_is_named_and_nothing_is_lost(tmp_path):
    """The patient's port is taken: it fails at once, naming the port; the operator, whose peer
    never answers, fails after its connect_timeout; split-run exits 1 naming both, and writes
    the joint summary."""
    import json

    from click.testing import CliRunner

    from orchestrator.cli import main

    network = free_ports()
    system = load_system(CONFIGS_DIR / "eye_surgery.toml", SHORT)
    write_halves(split(system, network=network), tmp_path / "split")
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("0.0.0.0", network.patient_port))
    try:
        result = CliRunner().invoke(main, ["split-run", str(tmp_path / "split"), "--out",
                                           str(tmp_path / "out"), "--set",
                                           "components.channel.connect_timeout=1"])
    finally:
        taken.close()
    assert result.exit_code == 1, result.output
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    failed = {f["side"]: f["error"] for f in summary["failed"]}
    assert str(network.patient_port) in failed["patient"] and "in use" in failed["patient"]
    assert "no peer" in failed["operator"]
    assert "error: the patient half failed" in result.output
