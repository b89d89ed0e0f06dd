"""``telecosim device-sim``: the HSI model behind the device port, the reference a lab's
device driver is tested against (docs/deploy.md, "A device port").

The ``DevicePort`` FMU (components/DevicePort) stands in an operator config where the HSI
stood; its device is a process at the other end of a UDP socket that speaks the version-1
packet (:mod:`orchestrator.packet`). This module is such a process whose device is the HSI
FMU itself, driven through fmpy: the same C model, so a loop through the port in lock-step
gives the record of the loop with the HSI FMU, bit for bit.

The exchange (one session per port; ``seq`` is the point whose values a packet holds, the
port's points ``k = 0, 1, ...``, one per step):

- port -> device ``HELLO``: ``[t0, *parameters]``, the start time and the HSI's parameters
  (:func:`device_parameters`, as the port's config gives them); the device answers ``HELLO``
  (no values), then ``DATA`` ``seq = 0``: its measurement at ``t0`` (:data:`MEASUREMENT`).
- port -> device ``DATA`` ``seq = k``: ``[t, h, f_m, f_h]`` (:data:`COMMAND`): the force
  command of point ``k``, to hold over ``[t, t + h]``; the device answers ``DATA``
  ``seq = k + 1``: its measurement at ``t + h``, the point ``k + 1``.
- port -> device ``BYE`` (no values): the run ended. A device answers a datagram it refuses
  (bad layout, no session) with ``BYE``, and sends ``BYE`` when it stops.

Both ends hash :func:`identity` into every packet, so a port and a device that disagree on
the layout (another version of the HSI's parameters) refuse each other at ``HELLO``.
"""

from __future__ import annotations

import contextlib
import errno
import math
import socket
import threading
import time
from dataclasses import dataclass

from .fmu import Fmu
from .packet import BYE, DATA, HELLO, Packet, PacketError, decode, encode, fnv1a64
from .spec import TYPES, SpecError, base_type, load_spec

PROTOCOL = "DevicePort/1"
COMMAND = ("t", "h", "f_m", "f_h")
"""The values of a command (port -> device DATA)."""
MEASUREMENT = ("x_m", "xdot_m", "x_handle", "xdot_handle")
"""The values of a measurement (device -> port HELLO and DATA): the HSI's outputs."""
DEVICE = "HSI"
"""The component whose parameters the port declares and sends, and whose model this runs."""
DEFAULT_PORT = 5010
"""The UDP port device-sim listens on, and the DevicePort's ``peer_port``, by default."""


def device_parameters() -> list:
    """The HSI's parameters in the order of the port's HELLO: the Real ones in their order,
    then the Integer and Enumeration ones, then the Booleans (the order of the value
    references, one type after the other, that the port's C code walks)."""
    spec = load_spec(DEVICE)
    parameters = [v for v in spec.variables if v.causality == "parameter"]
    strings = [v.name for v in parameters if base_type(v.type) == "String"]
    if strings:
        raise SpecError(f"{spec.path}: parameters {strings} are Strings, which a packet of "
                        "float64 values cannot carry to the device")
    return sorted(parameters, key=lambda v: (TYPES.index(base_type(v.type)), v.vr))


def identity() -> str:
    """The string both ends hash into every packet: the protocol and the names of the values
    of a HELLO, a command and a measurement."""
    hello = ",".join(["t0"] + [v.name for v in device_parameters()])
    return f"{PROTOCOL} hello={hello} command={','.join(COMMAND)} measurement={','.join(MEASUREMENT)}"


class DeviceSimError(Exception):
    """device-sim cannot serve (its socket) or a session cannot go on (the model's error)."""


def _address(peer) -> str:
    return f"{peer[0]}:{peer[1]}"


def hello_parameters(values) -> dict:
    """The HSI's parameters of a port's HELLO values (after ``t0``), by name: Reals as they
    are, Integers and Enumerations as ints (an Enumeration's item value).

    Raises
    ------
    DeviceSimError
        A value that is not finite, or an Integer that is not a whole number.
    """
    out = {}
    for variable, value in zip(device_parameters(), values):
        if not math.isfinite(value):
            raise DeviceSimError(f"parameter {variable.name} = {value} is not finite")
        if base_type(variable.type) == "Real":
            out[variable.name] = value
        elif value != int(value):
            raise DeviceSimError(f"parameter {variable.name} = {value} is not a whole number")
        else:
            out[variable.name] = int(value) if base_type(variable.type) == "Integer" else bool(value)
    return out


def _device_fmu(path) -> Fmu:
    """The HSI FMU at ``path``, checked: built by telecosim, with the HSI's parameters and
    measurements (DeviceSimError otherwise)."""
    from .fmu import LoadError

    try:
        fmu = Fmu(path, verify=True)
    except (LoadError, ValueError, OSError) as exc:
        raise DeviceSimError(f"{path} cannot be loaded: {exc}. Fix: give the HSI FMU (telecosim "
                             "build HSI) or leave --fmu out") from None
    missing = [name for name in [v.name for v in device_parameters()] + list(MEASUREMENT)
               if name not in fmu.variables]
    if missing:
        fmu.close()
        raise DeviceSimError(f"{path} is not the HSI: it has no {', '.join(missing)}. Fix: give "
                             "the HSI FMU (telecosim build HSI) or leave --fmu out")
    return fmu


class Session:
    """One port's session: an HSI instance set up from the port's HELLO and stepped by its
    commands.

    Parameters
    ----------
    fmu : Fmu
        The HSI FMU.
    hello : tuple of float
        The HELLO's values, ``[t0, *parameters]``.

    Raises
    ------
    DeviceSimError
        The parameters are not a device the model accepts (the model's message).
    """

    def __init__(self, fmu: Fmu, hello):
        from fmpy.fmi1 import FMICallException

        self.hello = tuple(hello)
        self.parameters = hello_parameters(hello[1:])
        self.instance = fmu.instance("device", initialize=False)
        try:
            self.instance.initialize(hello[0], **self.parameters)
        except FMICallException:
            self.close()
            raise DeviceSimError("; ".join(self.instance.errors()) or "the HSI refused its parameters") from None
        self.time = hello[0]
        self.last_seq = -1
        self.last_command = None
        self.commands = self.stale = self.held = 0

    def measurement(self) -> tuple:
        return tuple(self.instance.get(*MEASUREMENT))

    def _step(self, t: float, h: float, f_m: float, f_h: float) -> None:
        from fmpy.fmi1 import FMICallException

        self.instance.set(f_m=f_m, f_h=f_h)
        try:
            self.instance.slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        except FMICallException:
            raise DeviceSimError("; ".join(self.instance.errors()) or "the HSI's step failed") from None
        self.time = t + h

    def command(self, seq: int, values) -> tuple | None:
        """Apply the command ``seq`` (``[t, h, f_m, f_h]``) and return the measurement at
        ``t + h``; None for a stale command (``seq`` not after the last applied one, dropped).
        Commands lost before it are made up as a DAC does: the last command held, for its
        step, once per lost command."""
        if seq <= self.last_seq:
            self.stale += 1
            return None
        if self.last_command is not None:
            _, h_last, f_m_last, f_h_last = self.last_command
            for _ in range(seq - self.last_seq - 1):
                self._step(self.time, h_last, f_m_last, f_h_last)
                self.held += 1
        t, h, f_m, f_h = values
        self._step(t, h, f_m, f_h)
        self.last_seq, self.last_command = seq, tuple(values)
        self.commands += 1
        return self.measurement()

    def close(self) -> None:
        self.instance.free()


@dataclass
class Served:
    """What :meth:`DeviceSim.serve` did: sessions ended by the port's BYE, datagrams refused."""
    sessions: int = 0
    refused: int = 0


class DeviceSim:
    """A UDP socket bound to ``host:port`` (``port = 0``: a free one, see :attr:`address`)
    serving the HSI model of ``fmu_path`` to one port at a time.

    Raises
    ------
    DeviceSimError
        The port is in use or the address cannot be bound.
    """

    def __init__(self, host: str, port: int, fmu_path, log=print):
        self.log = log
        self.fmu = _device_fmu(fmu_path)
        self.hash = fnv1a64(identity())
        self.n_hello = 1 + len(device_parameters())
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.socket.bind((host, port))
        except OSError as exc:
            self.close()
            if exc.errno == errno.EADDRINUSE:
                raise DeviceSimError(f"port {port} in use on {host}: another device-sim or program "
                                     "listens there. Fix: stop it or pass another --port (and set "
                                     "the DevicePort's peer_port to it)") from None
            raise DeviceSimError(f"cannot listen on {host}:{port}: {exc.strerror}. Fix: give an "
                                 "address of this machine with --host") from None
        self.session: Session | None = None
        self.peer = None
        self._stopping = False

    @property
    def address(self) -> tuple:
        return self.socket.getsockname()

    def _send(self, peer, kind: int, seq: int, values=(), received=None) -> None:
        """Send a packet to ``peer``; ``received``: ``(t_send, arrival)`` of the packet it
        answers (its t_echo and t_held), None for none."""
        now = time.monotonic()
        echo, held = (received[0], now - received[1]) if received else (math.nan, math.nan)
        self.socket.sendto(encode(Packet(kind, self.hash, seq, now, tuple(values), echo, held)), peer)

    def _end(self, why: str) -> None:
        if self.session is not None:
            self.log(f"device-sim: session of {_address(self.peer)} {why} after "
                     f"{self.session.commands} commands ({self.session.stale} stale dropped, "
                     f"{self.session.held} lost ones held)")
            self.session.close()
        self.session, self.peer = None, None

    def _hello(self, peer, packet: Packet, received) -> None:
        if (self.session is not None and peer == self.peer and self.session.last_seq < 0
                and self.session.hello == packet.values):  # a repeated HELLO: answer it again
            self._welcome(peer, received)
            return
        if self.session is not None:
            self._end(f"replaced by a HELLO from {_address(peer)}")
        try:
            session = Session(self.fmu, packet.values)
        except DeviceSimError as exc:
            self.log(f"device-sim: refused the session of {_address(peer)}: {exc}")
            self._send(peer, BYE, 0, (), received)
            return
        self.session, self.peer = session, peer
        described = ", ".join(f"{k} = {v:g}" for k, v in session.parameters.items())
        self.log(f"device-sim: session of {_address(peer)} from t0 = {packet.values[0]:g}: {described}")
        self._welcome(peer, received)

    def _welcome(self, peer, received) -> None:
        """Answer the HELLO of the session's port: HELLO, then the measurement at t0."""
        self._send(peer, HELLO, 0, (), received)
        self._send(peer, DATA, 0, self.session.measurement(), received)

    def serve(self, sessions: int = 0) -> Served:
        """Answer packets until ``sessions`` sessions have ended by the port's BYE (0: until
        interrupted or :meth:`stop`). A refused datagram is logged and answered by BYE; on the way out a
        session still open is sent BYE."""
        served = Served()
        expect = {HELLO: self.n_hello, DATA: len(COMMAND), BYE: 0}
        try:
            while not sessions or served.sessions < sessions:
                data, peer = self.socket.recvfrom(65536)
                if self._stopping and not data:  # woken by stop(), from another thread
                    break
                arrival = time.monotonic()
                try:
                    packet = decode(data, _address(peer), self.hash, expect)
                except PacketError as exc:
                    served.refused += 1
                    self.log(f"device-sim: {exc}")
                    self._send(peer, BYE, 0)
                    continue
                received = (packet.t_send, arrival)
                if packet.kind == HELLO:
                    self._hello(peer, packet, received)
                    continue
                if self.session is None or peer != self.peer:
                    if packet.kind == DATA:
                        self.log(f"device-sim: DATA from {_address(peer)}, which has no session "
                                 "(a port starts one with HELLO)")
                        self._send(peer, BYE, packet.seq, (), received)
                    continue
                if packet.kind == BYE:
                    self._end("ended by its BYE")
                    served.sessions += 1
                    continue
                try:
                    answer = self.session.command(packet.seq, packet.values)
                except DeviceSimError as exc:
                    self.log(f"device-sim: the model failed at command {packet.seq} of "
                             f"{_address(peer)}: {exc}")
                    self._send(peer, BYE, packet.seq, (), received)
                    self._end("stopped by the model's error")
                    continue
                if answer is not None:
                    self._send(peer, DATA, packet.seq + 1, answer, received)
        finally:
            if self.session is not None:
                self._send(self.peer, BYE, max(self.session.last_seq, 0))
                self._end("stopped: device-sim ends")
        return served

    def stop(self) -> None:
        """Make a :meth:`serve` in another thread return: it is woken by an empty datagram
        (closing a socket does not wake a thread blocked on it)."""
        self._stopping = True
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as waker:
            waker.sendto(b"", self.address)

    def close(self) -> None:
        if getattr(self, "socket", None) is not None:
            self.socket.close()
        self.fmu.close()


@contextlib.contextmanager
def serving(fmu_path, host: str = "127.0.0.1"):
    """device-sim in a thread of this process on a free port of ``host``, for checks and
    tests: yields the port; stopped on the way out."""
    sim = DeviceSim(host, 0, fmu_path, log=lambda line: None)
    thread = threading.Thread(target=sim.serve, daemon=True)
    thread.start()
    try:
        yield sim.address[1]
    finally:
        sim.stop()
        thread.join()
        sim.close()

