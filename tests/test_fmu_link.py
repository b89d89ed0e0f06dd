"""NetworkLink: one end of the channel over UDP on loopback (docs/components.md, NetworkLink;
docs/deploy.md, the packet and the link).

Two links run in two threads (fmpy's calls release the GIL, so a lock-step end that waits for
its peer lets the other run), or one link runs against a peer written here from the documented
packet layout with Python's struct (an independent implementation of the format). Nothing is
timed: a test waits on a state (a handshake packet, a count of delivered packets) with a bound
that only turns a hang into a failure.
"""

import math
import re
import socket
import struct
import threading
import time

import numpy as np
import pytest
from click.testing import CliRunner
from fmpy.fmi1 import FMICallException

from orchestrator.fmu import Fmu

H = 1e-3
HEADER = struct.Struct("<4sHHQqdddH6s")  # the 56 bytes of docs/deploy.md
HELLO, DATA, BYE = 1, 2, 3
BOUND = 20.0  # s: a hang fails the test after this long (never reached when the code works)


def fnv1a64(text: str) -> int:
    h = 14695981039346656037
    for byte in text.encode():
        h = ((h ^ byte) * 1099511628211) % 2**64
    return h


def identity(session="", step=H, mode="lockstep", delay_steps=(1, 1), tdpa="none", values=1) -> int:
    """The hash a link sends, from the identity string of docs/deploy.md (``delay_steps``: the
    left end's N, then the right end's)."""
    return fnv1a64(f"{session};step={step:.17g};mode={mode};delay_steps={delay_steps[0]},"
                   f"{delay_steps[1]};tdpa={tdpa};values={values}")


def splitmix64(state: int) -> tuple[int, int]:
    state = (state + 0x9E3779B97F4A7C15) % 2**64
    z = state
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) % 2**64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) % 2**64
    return state, z ^ (z >> 31)


def emulation_draw(seed, seq, delay, jitter, loss) -> tuple[bool, float]:
    """(lost, extra delay) of the DATA packet seq, as docs/deploy.md states the draw."""
    state = (seed + (seq + 1) * 0x9E3779B97F4A7C15) % 2**64
    state, a = splitmix64(state)
    state, b = splitmix64(state)
    u_loss, u_jitter = (a >> 11) * 2.0**-53, (b >> 11) * 2.0**-53
    return loss > 0 and u_loss < loss, delay + jitter * u_jitter


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Peer:
    """The other end, in Python: receives the link's packets, answers its HELLO, sends DATA."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(BOUND)
        self.port = self.sock.getsockname()[1]
        self.link = None  # the link's address
        self.hash = None

    def receive(self):
        """The next datagram from the link (set ``link`` first; one from any other address, a
        stray sender of another test, is skipped)."""
        data, sender = self.sock.recvfrom(4096)
        while self.link is not None and sender != self.link:
            data, sender = self.sock.recvfrom(4096)
        self.link = sender
        fields = HEADER.unpack_from(data)
        values = struct.unpack_from(f"<{fields[8]}d", data, HEADER.size)
        return fields, values, len(data)

    def send(self, kind, seq=0, values=(), hash=None, t_echo=math.nan, t_held=math.nan, size=None,
             **changes):
        """A packet to the link; ``changes`` replace header fields, ``size`` cuts the datagram."""
        fields = {"magic": b"TCSL", "version": 1, "kind": kind, "hash": self.hash if hash is None else hash,
                  "seq": seq, "t_send": time.monotonic(), "t_echo": t_echo, "t_held": t_held,
                  "n": len(values), "reserved": bytes(6), **changes}
        data = HEADER.pack(*fields.values()) + struct.pack(f"<{len(values)}d", *values)
        self.sock.sendto(data[:size], self.link)

    def answer_hello(self, hash=None):
        """Wait for the link's HELLO; answer it (with another hash when given)."""
        fields, _, _ = self.receive()
        while fields[2] != HELLO:
            fields, _, _ = self.receive()
        self.hash = fields[3]
        self.send(HELLO, hash=hash, t_echo=fields[5], t_held=0.0)
        return fields

    def close(self):
        self.sock.close()


@pytest.fixture
def link_fmu(fmu):
    with Fmu(fmu("NetworkLink")) as archive:
        yield archive


def connect(link_fmu, peer, name="link", hash=None, **parameters):
    """A link initialised against ``peer`` (which answers its HELLO in a thread)."""
    answered = {}
    local = free_port()
    peer.link = ("127.0.0.1", local)  # the peer hears this link only
    thread = threading.Thread(target=lambda: answered.update(hello=peer.answer_hello(hash)))
    thread.start()
    try:
        inst = link_fmu.instance(name, {"peer_port": peer.port, "local_port": local, **parameters})
    finally:
        thread.join(BOUND)
    return inst, answered["hello"]


def run_pair(link_fmu, n, left, right, inputs_left, inputs_right, outputs, failing=False):
    """Both ends in two threads over loopback, ``n`` points each: {end: rows of outputs}
    (``failing``: {end: its errors} of the ends that failed)."""
    ports = {"left": free_port(), "right": free_port()}
    rows, errors = {}, {}

    def run(end, parameters, inputs):
        other = "right" if end == "left" else "left"
        inst = link_fmu.instance(end, initialize=False)
        try:
            inst.initialize(end=end, local_port=ports[end], peer_port=ports[other], **parameters)
            rows[end] = inst.run(H, outputs, inputs)
            inst.close()
        except FMICallException:
            errors[end] = " ".join(inst.errors())
            inst.free()

    threads = [threading.Thread(target=run, args=("left", left, inputs_left)),
               threading.Thread(target=run, args=("right", right, inputs_right))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(BOUND)
    if failing:
        return errors
    assert not errors, errors
    return rows


def test_lock_step_delivers_the_peers_value_of_k_minus_n_bit_for_bit(link_fmu):
    n, steps = 300, 5
    rng = np.random.default_rng(3)
    u_l, v_r, d = rng.standard_normal(n), rng.standard_normal(n), rng.standard_normal(n)
    outputs = ["v_l", "u_r", "age", "received", "lost", "stale"]
    rows = run_pair(link_fmu, n, {"delay_steps": steps}, {"delay_steps": steps},
                    {"u_l": u_l}, {"v_r": v_r, "d": d}, outputs)
    left, right = rows["left"], rows["right"]
    before = np.zeros(steps)
    assert np.array_equal(left[:, 0], np.concatenate([before, v_r[:n - steps]]))  # exact: the bytes
    assert np.array_equal(right[:, 1], np.concatenate([before, u_l[:n - steps]]) + d)
    for end in (left, right):
        k = np.arange(n)
        assert np.array_equal(end[steps:, 2], np.full(n - steps, steps))  # age = N
        assert np.array_equal(end[:, 3], np.maximum(k - steps + 1, 0))  # one packet per point
        assert not end[:, 4].any() and not end[:, 5].any()  # nothing lost, nothing stale
    assert not left[:, 1].any() and not right[:, 0].any()  # the other end's port stays 0


def test_lock_step_takes_each_directions_own_delay(link_fmu):
    """T1 != T2: the right end waits N_r = 7 steps for the left's values, the left N_l = 3 for
    the right's; each end knows both (peer_delay_steps), and a pair that disagrees on either is
    refused at the handshake by its identity hash."""
    n, n_l, n_r = 200, 3, 7
    rng = np.random.default_rng(4)
    u_l, v_r, d = rng.standard_normal(n), rng.standard_normal(n), rng.standard_normal(n)
    rows = run_pair(link_fmu, n, {"delay_steps": n_l, "peer_delay_steps": n_r},
                    {"delay_steps": n_r, "peer_delay_steps": n_l}, {"u_l": u_l}, {"v_r": v_r, "d": d},
                    ["v_l", "u_r", "age"])
    assert np.array_equal(rows["left"][:, 0], np.concatenate([np.zeros(n_l), v_r[:n - n_l]]))
    assert np.array_equal(rows["right"][:, 1], np.concatenate([np.zeros(n_r), u_l[:n - n_r]]) + d)
    assert np.array_equal(rows["left"][n_l:, 2], np.full(n - n_l, n_l))
    assert np.array_equal(rows["right"][n_r:, 2], np.full(n - n_r, n_r))
    # the right end believes the left waits 4, not 3: both refuse, each naming the other's hash
    # (the right's string says delay_steps=4,7, the left's 3,7; an end that refuses a HELLO
    # answers it first, so neither waits out its connect_timeout)
    errors = run_pair(link_fmu, n, {"delay_steps": n_l, "peer_delay_steps": n_r},
                      {"delay_steps": n_r, "peer_delay_steps": n_l + 1},
                      {"u_l": u_l}, {"v_r": v_r, "d": d}, ["v_l"], failing=True)
    left, right = identity(delay_steps=(n_l, n_r)), identity(delay_steps=(n_l + 1, n_r))
    assert f"identity hash {right:016x} differs from this end's {left:016x}" in errors["left"], errors
    assert f"identity hash {left:016x} differs from this end's {right:016x}" in errors["right"], errors
    assert all("telecosim split" in e for e in errors.values())


def test_a_hello_takes_no_part_in_the_clock_estimate(link_fmu):
    """The HELLO exchange is not emulated (its round trip is the bare socket's), so neither its
    sample nor an echo of it in DATA feeds the estimate (docs/deploy.md, "The clock offset"):
    the link's DATA echoes only the peer's DATA, and the first estimate is the DATA round trip
    (RFC 5905, section 8), which lies between 0 and what the link's clock saw pass from its send
    to the end of the step that released the answer, less the peer's t_held."""
    peer = Peer()
    inst, _ = connect(link_fmu, peer, mode="realtime", peer_timeout=BOUND)  # HELLO answered, echoed
    inst.step(H)  # DATA 0
    fields, _, _ = peer.receive()
    t1 = fields[5]
    assert fields[2] == DATA and math.isnan(fields[6]) and math.isnan(fields[7])  # no echo of a HELLO
    assert inst.get("rtt", "offset") == [0.0, 0.0]  # and no sample of its round trip
    t_send = time.monotonic()
    held = t_send - t1  # the peer's clock is the link's: what passed since DATA 0 left
    peer.send(DATA, 0, [2.0], t_send=t_send, t_echo=t1, t_held=held)
    step_until(inst, lambda: inst.get("received") == [1.0], "took the answer")
    t4_bound = time.monotonic()
    rtt, offset = inst.get("rtt", "offset")
    assert 0.0 < rtt <= (t4_bound - t1) - held + 1e-9
    assert abs(offset) <= rtt / 2 + 1e-9
    inst.step(H)  # the DATA sent after the release echo the peer's DATA
    while math.isnan(fields[6]):
        fields, _, _ = peer.receive()
    assert fields[2] == DATA and fields[6] == t_send and fields[7] >= 0.0
    peer.close()
    inst.close()


def test_offset_on_one_machine_is_within_half_the_round_trip(link_fmu):
    """One clock: the true offset is 0, and NTP's estimate lies within rtt/2 of the true one
    (RFC 5905, section 8: the offset error is bounded by half the round trip), so |offset| <=
    rtt/2 (plus 1e-9 s for the subtraction of clock readings near 1e5 s); the round trip on
    loopback is positive and below the 0.1 s no loopback takes."""
    n = 200
    rows = run_pair(link_fmu, n, {"delay_steps": 2}, {"delay_steps": 2}, {"u_l": np.ones(n)},
                    {"v_r": np.ones(n)}, ["offset", "rtt", "delay"])
    for end in rows.values():
        offset, rtt, delay = end[-1]
        assert 0.0 < rtt < 0.1
        assert abs(offset) <= rtt / 2 + 1e-9
        assert delay >= 0.0


@pytest.mark.parametrize("lanes", ["wave", "velocity_force"])
def test_tdpa_ends_keep_their_output_energy_below_what_they_received(link_fmu, fmu, lanes):
    """Each end's controller holds E_out <= R exactly (W = R - E_out >= 0, no tolerance) while it
    acts (E_pc > 0), and the pair gives the TdpaChannel's ends with T = N h bit for bit."""
    from orchestrator.validate.behaviour import tdpa_inputs, tdpa_run

    n, steps = 600, 3
    s_l, s_r, d = tdpa_inputs(n, H, seed=2)
    s_l, s_r = 20 * s_l, 20 * s_r  # the disturbance d brings energy neither end sent
    tdpa = {"delay_steps": steps, "tdpa": lanes, "b": 2.0}
    rows = run_pair(link_fmu, n, tdpa, tdpa, {"u_l": s_l}, {"v_r": s_r, "d": d},
                    ["v_l", "u_r", "E_in", "E_out", "E_pc", "W"])
    for end in rows.values():
        assert np.all(end[:, 5] >= 0.0) and np.all(end[:, 3] >= 0.0)
    assert rows["left"][-1, 4] > 0.0 or rows["right"][-1, 4] > 0.0  # a controller acted
    channel = tdpa_run(fmu("TdpaChannel"), {"T1": steps * H, "T2": steps * H, "lanes": lanes, "b": 2.0},
                       s_l, s_r, d, H)
    assert np.array_equal(rows["left"][:, 0], channel["v_l"])
    assert np.array_equal(rows["right"][:, 1], channel["u_r"])
    assert np.array_equal(rows["left"][:, 4], channel["E_pc_l"])
    assert np.array_equal(rows["right"][:, 4], channel["E_pc_r"])


def step_until(inst, done, what):
    """Step a realtime link until ``done()`` (a state, not a time); BOUND s turns a hang into a
    failure."""
    limit = time.monotonic() + BOUND
    while not done():
        assert time.monotonic() < limit, f"never {what}"
        inst.step(H)


def test_realtime_delivers_the_newest_in_order_holds_on_loss_and_drops_stale(link_fmu):
    peer = Peer()
    inst, hello = connect(link_fmu, peer, mode="realtime", peer_timeout=BOUND)
    assert hello[:3] == (b"TCSL", 1, HELLO) and hello[8] == 0
    assert hello[3] == identity(mode="realtime")  # the documented identity string, hashed
    order = [0, 1, 3, 2, 5, 4, 8]  # 2 and 4 after a newer one: stale; 6 and 7 never sent: lost
    for seq in order:
        peer.send(DATA, seq, [10.0 + seq])
    count = lambda: sum(inst.get("received", "stale"))  # noqa: E731
    step_until(inst, lambda: count() == len(order), "took every packet")
    v_l, received, lost, stale = inst.get("v_l", "received", "lost", "stale")
    assert (v_l, received, lost, stale) == (18.0, 5.0, 4.0, 2.0)
    for _ in range(5):  # nothing more arrives: the last value held
        inst.step(H)
        assert inst.get("v_l") == [18.0]
    peer.close()
    inst.close()


def test_a_datagram_from_another_address_is_not_heard(link_fmu):
    """The link's socket is connected to its peer: a stray sender's datagram, even a malformed
    one that the peer's would stop the link with, is dropped, and the peer's DATA still arrive."""
    peer = Peer()
    inst, _ = connect(link_fmu, peer, mode="realtime", peer_timeout=BOUND)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stray:
        stray.sendto(b"not a packet", peer.link)
        stray.sendto(HEADER.pack(b"TCSL", 1, DATA, peer.hash, 0, time.monotonic(), math.nan, math.nan,
                                 1, bytes(6)) + struct.pack("<d", 99.0), peer.link)
    peer.send(DATA, 0, [7.0])
    step_until(inst, lambda: inst.get("received") == [1.0], "took the peer's packet")
    assert inst.get("v_l") == [7.0] and inst.get("lost", "stale") == [0.0, 0.0]
    peer.close()
    inst.close()


def test_the_emulation_loses_and_reorders_as_its_seeded_draws_say(link_fmu):
    """Packets sent in one burst are read by the link's next step together; each is released at
    that time plus its drawn extra delay, so the order of release is that of the draws (seed 6:
    no two closer than 1 ms, far more than the microseconds between reading two datagrams)."""
    seed, delay, jitter, loss, count = 6, 0.01, 0.2, 0.25, 24
    draws = [emulation_draw(seed, seq, delay, jitter, loss) for seq in range(count)]
    kept = sorted((extra, seq) for seq, (lost, extra) in enumerate(draws) if not lost)
    assert min(b[0] - a[0] for a, b in zip(kept, kept[1:])) > 1e-3  # the premise, from the draws
    newest, stale_expected = -1, 0
    for _, seq in kept:  # the release order
        stale_expected += seq < newest
        newest = max(newest, seq)
    assert stale_expected > 0 and len(kept) < count  # the draws do reorder and lose
    peer = Peer()
    inst, _ = connect(link_fmu, peer, mode="realtime", peer_timeout=BOUND, emulate_delay=delay,
                      emulate_jitter=jitter, emulate_loss=loss, seed=seed)
    inst.step(H)  # the link's DATA 0, which the peer's packets echo (the clock's round trip)
    fields, _, _ = peer.receive()
    arrival = time.monotonic()
    for seq in range(count):
        now = time.monotonic()
        peer.send(DATA, seq, [100.0 + seq], t_send=now, t_echo=fields[5], t_held=now - arrival)
    step_until(inst, lambda: sum(inst.get("received", "stale")) == len(kept), "released every kept packet")
    v_l, received, lost, stale, age, link_delay, rtt = inst.get("v_l", "received", "lost", "stale", "age",
                                                                "delay", "rtt")
    assert v_l == 100.0 + newest
    assert stale == stale_expected and received == len(kept) - stale_expected
    assert lost == newest + 1 - received
    # the emulated delay is part of the one measured, which is offset-corrected: the offset's
    # error is at most rtt/2 (the samples: the peer's packets, each echoing the link's DATA 0;
    # their round trip includes the emulated leg back, so it is at least its drawn delay)
    assert rtt >= min(kept)[0] - 1e-9
    assert link_delay >= draws[newest][1] - rtt / 2 - 1e-9
    assert age > 0
    peer.close()
    inst.close()


@pytest.mark.parametrize("change, words", [
    ({"size": 60}, "size 60 is not 56 + 8 n for n = 1 (64)"),
    ({"version": 2}, "version 2 is not 1"),
    ({"magic": b"XXXX"}, 'is not "TCSL"'),
    ({"reserved": b"\0\0\x01\0\0\0"}, "reserved byte 52 is 1"),
    ({"values": [1.0, 2.0, 3.0]}, "carries 3 values, this end expects 1"),
    ({"kind": 7}, "kind 7 is not 1 (HELLO), 2 (DATA) or 3 (BYE)"),
    ({"hash": 12345}, "its identity hash 0000000000003039 differs"),
])
def test_a_malformed_datagram_stops_the_step_with_a_clear_error(link_fmu, change, words):
    peer = Peer()
    inst, _ = connect(link_fmu, peer, mode="realtime", peer_timeout=BOUND)
    values, kind = change.pop("values", [1.0]), change.pop("kind", DATA)
    peer.send(kind, 0, values, **change)
    with pytest.raises(FMICallException):
        step_until(inst, lambda: False, "refused the datagram")
    errors = " ".join(inst.errors())
    assert words in errors and f"127.0.0.1:{peer.sock.getsockname()[1]}" in errors, errors
    assert re.search(r"fmi2DoStep to point \d+ \(t = [0-9.e-]+ s\)", errors), errors
    inst.free()
    peer.close()


def test_a_peer_with_another_configuration_is_refused_at_the_handshake(link_fmu):
    peer, local = Peer(), free_port()
    peer.link = ("127.0.0.1", local)
    thread = threading.Thread(target=peer.answer_hello, args=(identity(session="theirs"),))
    thread.start()
    inst = link_fmu.instance("link", initialize=False)
    with pytest.raises(FMICallException):
        inst.initialize(peer_port=peer.port, local_port=local, session="mine")
    thread.join(BOUND)
    errors = " ".join(inst.errors())
    assert f"{identity(session='theirs'):016x} differs from this end's {identity(session='mine'):016x}" in errors
    assert "telecosim split" in errors and "fmi2ExitInitializationMode" in errors
    inst.free()
    peer.close()


def test_a_local_port_in_use_names_the_parameter(link_fmu):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as holder:
        holder.bind(("0.0.0.0", 0))
        port = holder.getsockname()[1]
        inst = link_fmu.instance("link", initialize=False)
        with pytest.raises(FMICallException):
            inst.initialize(local_port=port, peer_port=free_port())
        errors = " ".join(inst.errors())
        inst.free()
    assert f"port {port} in use (parameter local_port)" in errors and "choose another local_port" in errors


def test_no_peer_within_the_connect_timeout(link_fmu):
    port = free_port()
    inst = link_fmu.instance("link", initialize=False)
    with pytest.raises(FMICallException):
        inst.initialize(peer_port=port, local_port=free_port(), connect_timeout=0.2)
    errors = " ".join(inst.errors())
    inst.free()
    assert f"no peer at 127.0.0.1:{port} within 0.2 s (connect_timeout): start the other half" in errors


def test_a_host_that_does_not_resolve_names_peer_host(link_fmu):
    inst = link_fmu.instance("link", initialize=False)
    with pytest.raises(FMICallException):
        inst.initialize(peer_host="no.such.host.invalid", peer_port=5000)
    errors = " ".join(inst.errors())
    inst.free()
    assert "peer_host 'no.such.host.invalid' does not resolve" in errors


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_a_silent_peer_is_a_fault_that_says_when(link_fmu, mode):
    peer = Peer()
    inst, _ = connect(link_fmu, peer, mode=mode, peer_timeout=0.2)
    for seq in range(5):
        peer.send(DATA, seq, [float(seq)])
    with pytest.raises(FMICallException):
        step_until(inst, lambda: False, "noticed the silence")
    errors = " ".join(inst.errors())
    assert "is silent: nothing for 0.2 s (peer_timeout)" in errors and "silent since point" in errors
    if mode == "lockstep":  # the step to point 6 needs the peer's point 5, which never comes
        assert "in the step to point 6 (t = 0.006 s) waiting for its step 5" in errors, errors
    assert inst.get("received") == [5.0]  # what came before is kept
    inst.free()
    peer.close()


def test_the_link_sends_its_input_of_point_k_and_bye_at_the_end(link_fmu):
    peer = Peer()
    inst, _ = connect(link_fmu, peer, mode="realtime", peer_timeout=BOUND, end="right")
    for k in range(3):
        inst.set(v_r=0.5 * k, u_l=99.0)  # the left port is ignored at the right end
        inst.step(H)
    inst.close()
    packets = [peer.receive() for _ in range(4)]
    assert [(f[2], f[4], v) for f, v, _ in packets] == [(DATA, 0, (0.0,)), (DATA, 1, (0.5,)),
                                                        (DATA, 2, (1.0,)), (BYE, 2, ())]
    assert all(size == 56 + 8 * len(v) for _, v, size in packets)
    assert all(f[9] == bytes(6) for f, _, _ in packets)
    peer.close()


def test_a_silent_peer_stops_telecosim_run_with_the_rows_kept(tmp_path):
    """End to end: the master stops at the faulty step, writes the rows before it and says why."""
    peer = Peer()
    config = tmp_path / "half.toml"
    config.write_text(f"""connections = []
[simulation]
start = 0.0
stop = 1.0
step = 0.001
[components.link]
fmu = "NetworkLink"
peer_port = {peer.port}
local_port = {free_port()}
peer_timeout = 0.2
u_l = 0.0
v_r = 0.0
d = 0.0
""")

    def serve():
        peer.answer_hello()
        for seq in range(10):
            peer.send(DATA, seq, [float(seq)])

    thread = threading.Thread(target=serve)
    thread.start()
    from orchestrator.cli import main

    result = CliRunner().invoke(main, ["run", str(config), "--out", str(tmp_path / "out")])
    thread.join(BOUND)
    peer.close()
    assert result.exit_code != 0 and "Traceback" not in result.output
    assert "is silent" in result.output and "in the step to point 11" in result.output, result.output
    import json

    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "failed" and "silent" in summary["error"]
    lines = (tmp_path / "out" / "results.csv").read_text().splitlines()
    assert len(lines) - 1 == 11  # the points 0..10, whose values had come
