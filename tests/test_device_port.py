"""The DevicePort FMU and ``telecosim device-sim`` (docs/deploy.md, "A device port").

The port and device-sim run the same C model (the HSI FMU) on both sides of a UDP socket, so
in lock-step the loop through the port is the loop with the HSI, bit for bit (no tolerance:
the same IEEE operations on the same values, the packet carrying every float64 as its bits).
A fake device in a thread of the test (a Python socket, :mod:`orchestrator.packet`) sends the
bad packets and the silences. Nothing here waits on the clock: device-sim is waited for by its
readiness line, the fake device by its socket, and every time-out is the port's parameter.
"""

import math
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from fmpy.fmi1 import FMICallException

from orchestrator.cli import main
from orchestrator.device_sim import (COMMAND, MEASUREMENT, DeviceSim, DeviceSimError, Session,
                                     device_parameters, identity)
from orchestrator.fmu import Fmu
from orchestrator.packet import (BYE, DATA, HEADER, HELLO, Packet, PacketError, decode, encode,
                                 fnv1a64)
from orchestrator.paths import CONFIGS_DIR
from orchestrator.simulation import simulate

EYE = CONFIGS_DIR / "eye_surgery.toml"
HASH = fnv1a64(identity())
OUTPUTS = list(MEASUREMENT)
N_HELLO = 1 + len(device_parameters())


class FakeDevice:
    """A device in a thread: a UDP socket that answers the port by ``answer(packet)``, a list
    of datagrams to send back (bytes), or nothing. ``received`` keeps every datagram."""

    def __init__(self, answer):
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socket.bind(("127.0.0.1", 0))
        self.port = self.socket.getsockname()[1]
        self.answer, self.received = answer, []
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while True:
            data, peer = self.socket.recvfrom(65536)
            if not data:  # close()'s wake-up (a packet is never empty)
                return
            self.received.append(data)
            packet = decode(data, "port", HASH, {HELLO: N_HELLO, DATA: len(COMMAND), BYE: 0})
            for reply in self.answer(packet):
                self.socket.sendto(reply, peer)

    def close(self):
        """Stop the thread (an empty datagram wakes it: closing a socket does not) and close."""
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as waker:
            waker.sendto(b"", ("127.0.0.1", self.port))
        self.thread.join()
        self.socket.close()


def reply(kind, seq, values=(), to=None, hash=HASH):
    """A device's datagram; ``to``: the port's packet it answers (its t_send echoed, as the
    layout asks: a HELLO not echoed is one the port has not been heard by, and it answers)."""
    echo = to.t_send if to is not None else 0.0
    return encode(Packet(kind, hash, seq, time.monotonic(), tuple(values), echo, 0.0))


def welcome(packet):
    """The answer of a device at rest: HELLO, its measurement (zeros) at t0, zeros to every
    command."""
    if packet.kind == HELLO:
        return [reply(HELLO, 0, to=packet), reply(DATA, 0, [0.0] * 4, to=packet)]
    if packet.kind == DATA:
        return [reply(DATA, packet.seq + 1, [0.0] * 4, to=packet)]
    return []


@pytest.fixture
def fake_device():
    devices = []

    def start(answer):
        devices.append(FakeDevice(answer))
        return devices[-1]

    yield start
    for device in devices:
        device.close()


def port_instance(archive, port, **parameters):
    inst = archive.instance("port", initialize=False)
    inst.initialize(0.0, peer_port=port, **parameters)
    return inst


# ---------------------------------------------------------------- the loop, bit for bit

def _eye(tmp_path, substeps: bool) -> Path:
    """The eye loop, with the hand and the device at step/10 (as shipped) or at the loop rate
    (a lab's config: no [simulation.substeps])."""
    text = EYE.read_text()
    if not substeps:
        start = text.index("[simulation.substeps]")
        text = text[:start] + text[text.index("[components.human]"):]
    path = tmp_path / "eye.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("substeps", [True, False], ids=["substeps", "loop-rate"])
@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_the_loop_through_the_port_is_the_loop_with_the_hsi(device_sim, tmp_path, engine, substeps):
    """configs/eye_surgery.toml (0.3 s) with `fmu = "DevicePort"` and device-sim in lock-step:
    every recorded signal equal to the run with the HSI FMU, bit for bit."""
    config = _eye(tmp_path, substeps)
    base = ["simulation.stop=0.3"]
    reference = simulate(config, base, engine=engine)
    ported = simulate(config, base + ['components.hsi.fmu="DevicePort"',
                                      f"components.hsi.peer_port={device_sim}"], engine=engine)
    assert ported.names == reference.names and len(ported.times) == 301
    assert np.array_equal(ported.data, reference.data)
    assert np.ptp(reference.data[:, reference.names.index("hsi.xdot_m")]) > 1e-4  # it moved


@pytest.mark.parametrize("parameters, h", [
    ({}, 1e-3),
    ({"velocity": "filtered", "f_c": 30.0, "counts_per_metre": 2e4, "f_max": 1.5, "m_d": 0.2,
      "b_d": 0.0, "x0": 0.01, "v0": -0.02}, 1e-3),
    ({"velocity": "difference", "T_s": 2e-3}, 5e-4),  # the device sampled every 4th step
])
def test_the_port_alone_measures_what_the_hsi_does(fmu, device_sim, parameters, h):
    """Random forces into the port and into the HSI FMU, every HSI option: the same outputs,
    bit for bit; the port's age is 0 (each answer awaited)."""
    rng = np.random.default_rng(7)
    forces = {"f_m": rng.normal(0, 2, 600), "f_h": rng.normal(0, 2, 600)}
    with Fmu(fmu("DevicePort")) as port_fmu, Fmu(fmu("HSI")) as hsi_fmu:
        port = port_instance(port_fmu, device_sim, **parameters)
        hsi = hsi_fmu.instance("hsi", parameters=parameters)
        ported = port.run(h, OUTPUTS + ["age"], forces)
        expected = hsi.run(h, OUTPUTS, forces)
        port.close()
        hsi.close()
    assert np.array_equal(ported[:, :4], expected)
    assert np.all(ported[:, 4] == 0.0)


def test_reset_and_a_zero_step(fmu, device_sim):
    """What the generic checks ask of every FMU, with the device: after fmi2Reset (the session
    ended by BYE, a new one opened at the next point) a run repeats the first, and a step of
    size 0 (no command sent) changes nothing, bit for bit."""
    rng = np.random.default_rng(5)
    forces = {"f_m": rng.normal(0, 1, 200), "f_h": rng.normal(0, 1, 200)}
    with Fmu(fmu("DevicePort")) as archive:
        port = port_instance(archive, device_sim)
        first = port.run(1e-3, OUTPUTS, forces)
        port.reset()
        port.initialize(0.0, peer_port=device_sim)
        before = port.run(1e-3, OUTPUTS, forces, stop=100)
        port.step(0.0)
        after = port.run(1e-3, OUTPUTS, forces, start=100)
        port.close()
    assert np.array_equal(first, np.vstack([before, after]))


def test_realtime_outputs_the_newest_answer(fmu, device_sim):
    """mode = realtime, as fast as the master goes (no pacing): the port does not wait, so a
    point may hold an older answer; whatever the timing, the outputs at point k are the HSI's
    at point k - age_k, bit for bit, and age_k >= 0 (the forces are given, so the device's
    trajectory does not depend on when the answers arrive)."""
    rng = np.random.default_rng(3)
    forces = {"f_m": rng.normal(0, 1, 400), "f_h": rng.normal(0, 1, 400)}
    with Fmu(fmu("DevicePort")) as port_fmu, Fmu(fmu("HSI")) as hsi_fmu:
        port = port_instance(port_fmu, device_sim, mode="realtime")
        ported = port.run(1e-3, OUTPUTS + ["age", "missed"], forces)
        port.close()
        expected = hsi_fmu.instance("hsi").run(1e-3, OUTPUTS, forces)
    age = ported[:, 4].astype(int)
    assert np.all(age >= 0) and age[0] == 0
    k = np.arange(len(age))
    assert np.array_equal(ported[:, :4], expected[k - age])
    assert ported[-1, 5] == np.count_nonzero(np.diff(k - age) == 0)  # points with no new answer


# ---------------------------------------------------------------- the packet, C against Python

def test_fnv1a64_known_values():
    """The published FNV-1a 64 test vectors (Fowler, Noll, Vo)."""
    assert fnv1a64("") == 0xCBF29CE484222325
    assert fnv1a64("a") == 0xAF63DC4C8601EC8C
    assert fnv1a64("foobar") == 0x85944171F73967E8


def test_python_and_c_encoders_agree_byte_for_byte(fmu, fake_device):
    """The port's HELLO, commands and BYE (C) are the bytes the Python encoder makes of the
    fields the port must send: kind, hash of identity(), seq, values (t0 and the parameters;
    t, h, f_m, f_h); the three clock fields are taken from the datagram and checked for
    plausibility (t_send on this machine's CLOCK_MONOTONIC, t_echo NaN before any answer)."""
    device = fake_device(welcome)
    before = time.monotonic()
    with Fmu(fmu("DevicePort")) as archive:
        port = port_instance(archive, device.port, m_d=0.25, velocity="difference", T_s=0.002)
        port.run(0.001, OUTPUTS, {"f_m": [1.5, -2.25], "f_h": [0.125, 3.0]})
        port.close()
    device.close()
    after = time.monotonic()
    parameters = {v.name: v.start for v in device_parameters()}
    parameters.update(m_d=0.25, velocity=2, T_s=0.002)
    expected = [(HELLO, 0, [0.0] + [float(parameters[v.name]) for v in device_parameters()]),
                (DATA, 0, [0.0, 0.001, 1.5, 0.125]), (DATA, 1, [0.001, 0.001, -2.25, 3.0]),
                (BYE, 1, [])]
    assert len(device.received) == len(expected)
    for data, (kind, seq, values) in zip(device.received, expected):
        _, _, _, _, _, t_send, t_echo, t_held, _, _ = HEADER.unpack_from(data)
        assert before <= t_send <= after
        assert math.isnan(t_echo) == (kind == HELLO) and (kind == HELLO or t_echo <= t_send)
        assert data == encode(Packet(kind, HASH, seq, t_send, tuple(values), t_echo, t_held))


def test_the_python_decoder_refuses_what_the_layout_forbids():
    good = encode(Packet(DATA, HASH, 3, 1.0, (1.0, 2.0, 3.0, 4.0)))
    expect = {DATA: 4}
    assert decode(good, "p", HASH, expect).values == (1.0, 2.0, 3.0, 4.0)
    for bad, words in [(good[:-1], "bytes for n = 4"), (b"XCSL" + good[4:], "magic"),
                       (good[:4] + b"\x02\x00" + good[6:], "version 2"),
                       (good[:52] + b"\x01" + good[53:], "reserved"),
                       (good[:6] + b"\x01\x00" + good[8:], "kind HELLO")]:
        with pytest.raises(PacketError, match=words):
            decode(bad, "p", HASH, expect)
    with pytest.raises(PacketError, match="hash"):
        decode(good, "p", HASH + 1, expect)
    with pytest.raises(PacketError, match="DATA with 4 values, expected 3"):
        decode(good, "p", HASH, {DATA: 3})


# ---------------------------------------------------------------- bad packets, no device, silence

def _bad(data):
    """A device that answers the HELLO with ``data``."""
    return lambda packet: [data] if packet.kind == HELLO else []


GOOD_HELLO = reply(HELLO, 0)


@pytest.mark.parametrize("datagram, words", [
    (GOOD_HELLO[:50], "size 50 is below the header"),
    (GOOD_HELLO[:4] + b"\x07\x00" + GOOD_HELLO[6:], "version 7 is not 1"),
    (b"TCSX" + GOOD_HELLO[4:], "is not \"TCSL\""),
    (GOOD_HELLO[:55] + b"\x01", "reserved byte 55"),
    (GOOD_HELLO + bytes(3), "size 59 is not 56 + 8 n"),
    (reply(HELLO, 0, hash=HASH ^ 1), "identity hash"),
    (reply(DATA, 0, [0.0] * 3), "carries 3 values, this end expects 4"),
    (reply(DATA, 0, [0.0, math.nan, 0.0, 0.0]), "a value is not finite"),
], ids=["short", "version", "magic", "reserved", "size", "hash", "n", "nan"])
def test_a_bad_packet_is_a_clear_error(fmu, fake_device, datagram, words):
    device = fake_device(_bad(datagram))
    with Fmu(fmu("DevicePort")) as archive:
        port = port_instance(archive, device.port, connect_timeout=30.0)
        with pytest.raises(FMICallException):
            port.get("x_m")
        message = " ".join(port.errors())
        port.free()
    assert words in message and f"127.0.0.1:{device.port}" in message, message


def test_no_device_is_a_clear_error_naming_the_fix(tmp_path):
    """Nothing answers on the peer's port (a socket bound there that never replies):
    `telecosim run` fails within connect_timeout, naming the address and device-sim."""
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))
    port = silent.getsockname()[1]
    try:
        result = CliRunner().invoke(main, [
            "run", str(EYE), "--out", str(tmp_path / "out"), "--set", "simulation.stop=0.01",
            "--set", 'components.hsi.fmu="DevicePort"', "--set", f"components.hsi.peer_port={port}",
            "--set", "components.hsi.connect_timeout=0.2"])
    finally:
        silent.close()
    assert result.exit_code != 0 and "Traceback" not in result.output, result.output
    assert f"no device at 127.0.0.1:{port} within 0.2 s" in result.output, result.output
    assert f"telecosim device-sim --port {port}" in result.output


def test_a_silent_device_stops_the_run_with_the_rows_kept(fake_device, tmp_path):
    """The device answers commands 0..3, then nothing: the run stops in the step of point 4,
    rows 0..4 kept, the error naming the command and peer_timeout."""
    def answer(packet):
        if packet.kind == DATA and packet.seq >= 4:
            return []
        return welcome(packet)

    device = fake_device(answer)
    result = simulate(_eye(tmp_path, substeps=False),
                      ["simulation.stop=0.1", 'components.hsi.fmu="DevicePort"',
                       f"components.hsi.peer_port={device.port}", "components.hsi.peer_timeout=0.2"],
                      raise_errors=False)
    assert len(result.times) == 5
    assert result.error.instance == "hsi" and result.error.step == 4
    assert "is silent: no answer to command 4" in result.summary["error"]
    assert "within 0.2 s (peer_timeout)" in result.summary["error"]


def test_a_device_that_stops_is_a_clear_error(fmu, fake_device):
    def answer(packet):
        if packet.kind == DATA and packet.seq == 2:
            return [reply(BYE, 2, to=packet)]
        return welcome(packet)

    device = fake_device(answer)
    with Fmu(fmu("DevicePort")) as archive:
        port = port_instance(archive, device.port)
        with pytest.raises(FMICallException):
            port.run(0.001, OUTPUTS, {"f_m": np.zeros(5), "f_h": np.zeros(5)})
        message = " ".join(port.errors())
        port.free()
    assert f"the device at 127.0.0.1:{device.port} stopped (BYE after command 2)" in message


def test_the_fmu_state_is_refused(fmu, device_sim):
    """The device's state is not the FMU's: canGetAndSetFMUstate is false and
    fmi2GetFMUstate says so."""
    with Fmu(fmu("DevicePort")) as archive:
        assert archive.description.coSimulation.canGetAndSetFMUstate is False
        port = port_instance(archive, device_sim)
        with pytest.raises(FMICallException):
            port.slave.getFMUstate()
        assert "fmi2GetFMUstate: not provided by this FMU" in port.errors()[-1]
        port.free()


@pytest.mark.parametrize("parameters, words", [
    ({"scheme": "trapezoid"}, "parameter scheme = trapezoid is the idealised device"),
    ({"m_d": 0.0}, "parameter m_d = 0 is invalid"),
    ({"f_c": -1.0}, "parameter f_c = -1 is invalid"),
    ({"peer_port": 0}, "parameter peer_port = 0 is invalid"),
])
def test_the_port_refuses_what_the_hsi_refuses_before_any_device(fmu, parameters, words):
    """The parameters are checked in fmi2ExitInitializationMode, with the HSI's own code for
    the sensors and the DAC; no device is reached for that."""
    with Fmu(fmu("DevicePort")) as archive:
        port = archive.instance("port", initialize=False)
        with pytest.raises(FMICallException):
            port.initialize(0.0, **parameters)
        assert words in " ".join(port.errors())
        port.free()


# ---------------------------------------------------------------- device-sim itself

def test_device_sim_answers_a_bad_datagram_with_bye(device_sim):
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.settimeout(30)
    client.sendto(b"not a packet", ("127.0.0.1", device_sim))
    answer = decode(client.recv(4096), "device-sim", HASH, {BYE: 0})
    client.close()
    assert answer.kind == BYE


def test_device_sim_holds_the_last_command_over_a_lost_one(fmu):
    """Commands 0 and 2 (1 lost): the device holds command 0 for step 1, as the DAC does;
    a stale command (seq 1 after 2) is dropped."""
    t0, h = 0.0, 1e-3
    commands = {0: (1.0, 0.5), 2: (-3.0, 0.25)}
    hello = [t0] + [float(v.start) for v in device_parameters()]
    with Fmu(fmu("HSI"), verify=True) as archive:
        session = Session(archive, hello)
        for seq, (f_m, f_h) in commands.items():
            measured = session.command(seq, (t0 + seq * h, h, f_m, f_h))
        assert session.command(1, (h, h, 9.0, 9.0)) is None and session.stale == 1
        session.close()
        expected = archive.instance("hsi").run(h, OUTPUTS, {"f_m": [1.0, 1.0, -3.0, 0.0],
                                                             "f_h": [0.5, 0.5, 0.25, 0.0]})
    assert measured == tuple(expected[3])


def test_device_sim_reports_a_port_in_use(fmu):
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    port = taken.getsockname()[1]
    try:
        with pytest.raises(DeviceSimError, match=f"port {port} in use.*Fix: "):
            DeviceSim("127.0.0.1", port, fmu("HSI"))
    finally:
        taken.close()


def test_device_sim_refuses_an_fmu_that_is_not_the_hsi(fmu):
    with pytest.raises(DeviceSimError, match="is not the HSI: it has no m_d.*Fix: "):
        DeviceSim("127.0.0.1", 0, fmu("SpringDamper"))
