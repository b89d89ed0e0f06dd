"""The telecosim packet, version 1 (docs/deploy.md): one UDP datagram, little-endian, no padding.

This is the Python implementation of the layout that ``components/common/packet.c`` implements
in C (the NetworkLink and DevicePort FMUs), written from the documented table and not from the
C code, so that the two check each other (``tests/test_device_port.py``). ``telecosim
device-sim`` (:mod:`orchestrator.device_sim`) speaks it.

=========  ====  ===========================================================================
offset     size  field
=========  ====  ===========================================================================
0          4     magic ``TCSL``
4          2     version (uint16, 1)
6          2     kind (uint16): 1 HELLO, 2 DATA, 3 BYE
8          8     hash (uint64): FNV-1a 64 of the sender's identity string
16         8     seq (int64)
24         8     t_send (float64, the sender's CLOCK_MONOTONIC, s)
32         8     t_echo (float64: t_send of the newest packet received from this peer; NaN)
40         8     t_held (float64: from that packet's arrival to this send, s; NaN)
48         2     n (uint16): number of values
50         6     reserved, zero
56         8n    values (float64)
=========  ====  ===========================================================================
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

MAGIC = b"TCSL"
VERSION = 1
HELLO, DATA, BYE = 1, 2, 3
KIND_NAMES = {HELLO: "HELLO", DATA: "DATA", BYE: "BYE"}
HEADER = struct.Struct("<4sHHQqdddH6s")
"""The 56 bytes before the values (``<``: little-endian, no padding)."""
VALUE = struct.Struct("<d")
MAX_VALUES = 0xFFFF

FNV_OFFSET, FNV_PRIME = 0xCBF29CE484222325, 0x100000001B3


def fnv1a64(text: str) -> int:
    """FNV-1a, 64 bits, of the UTF-8 bytes of ``text`` (the packet's ``hash``)."""
    value = FNV_OFFSET
    for byte in text.encode():
        value = ((value ^ byte) * FNV_PRIME) & 0xFFFFFFFFFFFFFFFF
    return value


class PacketError(Exception):
    """A datagram that is not a version-1 packet this end expects (the message names the peer
    and what was wrong)."""


@dataclass(frozen=True)
class Packet:
    kind: int
    hash: int
    seq: int
    t_send: float
    values: tuple = ()
    t_echo: float = math.nan
    t_held: float = math.nan


def encode(packet: Packet) -> bytes:
    """The datagram of ``packet``."""
    if len(packet.values) > MAX_VALUES:
        raise ValueError(f"a packet holds at most {MAX_VALUES} values, not {len(packet.values)}")
    head = HEADER.pack(MAGIC, VERSION, packet.kind, packet.hash, packet.seq, packet.t_send,
                       packet.t_echo, packet.t_held, len(packet.values), bytes(6))
    return head + struct.pack(f"<{len(packet.values)}d", *packet.values)


def decode(data: bytes, peer: str, expect_hash: int, expect_n: dict) -> Packet:
    """The packet in ``data`` from ``peer`` (``HOST:PORT``, for the message).

    Parameters
    ----------
    expect_hash : int
        This end's hash: a packet with another is refused.
    expect_n : dict
        ``{kind: n}``: the kinds this end accepts and the number of values of each.

    Raises
    ------
    PacketError
        The size is not 56 + 8 n, the magic, version or reserved bytes are wrong, the kind is
        not one of ``expect_n``, n is not what is expected for the kind, or the hash differs.
    """
    def refused(what: str) -> PacketError:
        return PacketError(f"a datagram from {peer} is refused: {what}")

    if len(data) < HEADER.size:
        raise refused(f"{len(data)} bytes, shorter than the {HEADER.size}-byte header")
    magic, version, kind, hash_, seq, t_send, t_echo, t_held, n, reserved = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise refused(f"magic {magic!r}, not {MAGIC!r} (not a telecosim packet)")
    if version != VERSION:
        raise refused(f"version {version}, this end speaks version {VERSION}")
    if reserved != bytes(6):
        raise refused("reserved bytes 50..55 are not zero (a later version's flags)")
    if len(data) != HEADER.size + VALUE.size * n:
        raise refused(f"{len(data)} bytes for n = {n} values (expected {HEADER.size + VALUE.size * n})")
    if kind not in expect_n:
        raise refused(f"kind {KIND_NAMES.get(kind, kind)}, expected "
                      f"{' or '.join(KIND_NAMES.get(k, str(k)) for k in expect_n)}")
    if hash_ != expect_hash:
        raise refused(f"hash {hash_:016x}, this end's is {expect_hash:016x} (the peer speaks "
                      "another layout or config)")
    if n != expect_n[kind]:
        raise refused(f"{KIND_NAMES[kind]} with {n} values, expected {expect_n[kind]}")
    values = struct.unpack_from(f"<{n}d", data, HEADER.size)
    return Packet(kind, hash_, seq, t_send, values, t_echo, t_held)
