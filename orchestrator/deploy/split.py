"""A system config cut at its channel into two halves joined by a network link.

:func:`split` takes a validated system and the name of its channel (a DelayChannel or a
TdpaChannel) and returns the two halves (:class:`Half`): the **operator** half (every instance
connected to the channel's left end, ``u_l``/``v_l``: human, HSI, left scattering) and the
**patient** half (the right end, ``u_r``/``v_r``/``d``: right scattering, teleoperator,
environment). In each half the channel's instance is one end of a NetworkLink (same instance
name, same port names), so every connection of the half is the source's, unchanged.

The link's settings come from the channel and the step (docs/deploy.md, "Splitting a loop"):

- ``mode = "lockstep"``: each end waits for its peer's packet of point ``k - N``; ``N`` is the
  delay of the direction it receives over the step (operator: ``T2 / step``, patient:
  ``T1 / step``), which must be a whole number ``N >= 1`` (else refused, with the nearest ``N``);
  ``peer_delay_steps`` is the other direction's, so each end knows both (the ends compare the
  pair at start-up, and T1 and T2 may differ).
  The channel's jitter and loss have no lock-step counterpart: refused.
- ``mode = "realtime"``: packets used as they arrive; the channel's delay, jitter and loss become
  the receiving end's emulation (``emulate = False``: none, the network's own only).
- A TdpaChannel's observers go to the ends: ``tdpa`` = its ``lanes``, ``b`` its ``b``.
- ``session``: the source config's hash (:func:`orchestrator.simulation.config_hash`), which the
  ends exchange at start-up: halves of different splits refuse each other.

The tables that are about the whole loop (``[checks]``, ``[optimize]``, ``[grid]``,
``[environment_family]``, ``[export]``, ``[experiment]``, ``[compare]``) are dropped from both
halves, with a comment saying so.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import tomlkit

from ..config import ConfigError
from ..outputs import record, refuse_foreign
from ..paths import CONFIGS_DIR
from ..simulation import config_hash
from ..system import System

SIDES = ("operator", "patient")
CHANNELS = ("DelayChannel", "TdpaChannel")
LINK = "NetworkLink"
MODES = ("lockstep", "realtime")
#: The channel's ports at each end (the link's end "left" on the operator side)
ENDS = {"operator": ("left", ("u_l", "v_l")), "patient": ("right", ("u_r", "v_r", "d"))}
#: The link's outputs recorded in each half (for the joined record, docs/deploy.md)
LINK_STATISTICS = ("delay", "age", "received", "lost", "stale", "offset", "rtt")
TDPA_STATISTICS = ("E_in", "E_out", "E_pc", "W")
#: The channel's parameters of the direction each side receives: (delay, jitter, loss)
RECEIVED = {"operator": ("T2", "jitter2", "loss2"), "patient": ("T1", "jitter1", "loss1")}
#: The link's emulation parameters, in the order of RECEIVED
EMULATION = ("emulate_delay", "emulate_jitter", "emulate_loss")
#: Tables of a system config about the whole loop: not in a half
WHOLE_LOOP_TABLES = ("checks", "optimize", "grid", "environment_family", "export", "experiment",
                     "compare")
FILES = tuple(f"{side}.toml" for side in SIDES)


@dataclass(frozen=True)
class Network:
    """Where each half listens (its link's ``local_port``) and how the other reaches it."""

    operator_host: str = "127.0.0.1"
    patient_host: str = "127.0.0.1"
    operator_port: int = 5001
    patient_port: int = 5002

    def of(self, side: str) -> dict:
        """The link parameters of ``side``: its own port, its peer's host and port."""
        other = SIDES[1 - SIDES.index(side)]
        return {"local_port": getattr(self, f"{side}_port"),
                "peer_host": getattr(self, f"{other}_host"),
                "peer_port": getattr(self, f"{other}_port")}


@dataclass
class Half:
    """One half of a split loop: its side, the config (a dict, as a config file holds it) and
    the text written (TOML with comments)."""

    side: str
    data: dict
    text: str


def source_label(path) -> str:
    """How a written half names its source: ``configs/NAME`` for a shipped config, else the
    path as given (so that the text does not depend on where the checkout is)."""
    if path is None:
        return "<config>"
    try:
        return "configs/" + Path(path).resolve().relative_to(CONFIGS_DIR.resolve()).as_posix()
    except ValueError:
        return str(path)


def split(system: System, at: str = "channel", *, mode: str = "lockstep",
          network: Network = Network(), emulate: bool = True) -> dict:
    """The two halves of ``system`` cut at the channel instance ``at``.

    Parameters
    ----------
    system : System
        The validated whole loop (:func:`orchestrator.system.load_system`).
    at : str
        The channel's instance name (a DelayChannel or TdpaChannel).
    mode : {"lockstep", "realtime"}
        The links' mode (module docstring).
    network : Network
        Hosts and ports of the two ends.
    emulate : bool
        In real time: emulate the channel's delay, jitter and loss at the receiving ends.

    Returns
    -------
    dict
        ``{"operator": Half, "patient": Half}``.

    Raises
    ------
    ConfigError
        When ``at`` is not a channel, the loop is joined elsewhere than through it, or its delays
        have no lock-step counterpart.
    """
    doc = system.doc
    if mode not in MODES:
        raise ConfigError(f"unknown mode {mode!r}.", doc.path, None, None,
                          f"use one of {', '.join(MODES)}.")
    channel = system.components.get(at)
    if channel is None or channel.builtin not in CHANNELS:
        what = (f"{at!r} is an instance of {channel.fmu}" if channel is not None else
                f"there is no instance {at!r}")
        names = [c.name for c in system.components.values() if c.builtin in CHANNELS]
        raise ConfigError(f"{what}: a loop is split at its channel (a DelayChannel or "
                          "TdpaChannel).", doc.path, f"components.{at}" if channel else None,
                          doc.line_of(f"components.{at}") if channel else None,
                          f"give --at {names[0]}." if names else
                          "the config has no DelayChannel or TdpaChannel to split at.")
    sides = _sides(system, at)
    session = config_hash(system)[:16]
    label = source_label(doc.path)
    return {side: _half(system, channel, side, sides, mode, network, emulate, session, label)
            for side in SIDES}


def _sides(system: System, at: str) -> dict:
    """``{instance: side}`` for every instance but the channel: the side of the channel's end it
    is connected to, directly or through others (refused: both sides, or neither)."""
    doc = system.doc
    end_of = {port: side for side, (_, ports) in ENDS.items() for port in ports}
    neighbours = {name: set() for name in system.components if name != at}
    sides = {}
    for c in system.connections:
        (a, out), (b, inp) = c.source, c.target
        if at in (a, b):
            port, other = (out, b) if a == at else (inp, a)
            if other == at or port not in end_of:
                raise doc.error(f"{c.text!r} connects the channel's {port}, which a network link "
                                "does not carry.", c.key, "connect only the channel's u_l, v_l "
                                "(operator side) and u_r, v_r, d (patient side) to split it.")
            if sides.setdefault(other, end_of[port]) != end_of[port]:
                raise doc.error(f"{other} is connected to both ends of {at} ({c.text!r}): it "
                                "cannot be on one side of the network.", c.key,
                                f"connect {other} to one end of {at} only.")
        else:
            neighbours[a].add((b, c))
            neighbours[b].add((a, c))
    for side in SIDES:
        if side not in sides.values():
            port = ", ".join(ENDS[side][1][:2])
            raise doc.error(f"nothing is connected to the {side} end of {at} ({port}): there is "
                            "no loop to split.", f"components.{at}",
                            f"connect the {side} side to {at}.{ENDS[side][1][0]}.")
    stack = list(sides)
    while stack:
        name = stack.pop()
        for other, c in neighbours[name]:
            if other not in sides:
                sides[other] = sides[name]
                stack.append(other)
            elif sides[other] != sides[name]:
                raise doc.error(f"{c.text!r} joins the operator and the patient side outside "
                                f"{at}: the loop cannot be cut at it alone.", c.key,
                                f"route every signal between the sides through {at}.")
    lonely = [name for name in neighbours if name not in sides]
    if lonely:
        raise doc.error(f"{lonely[0]} is connected to neither end of {at}: it belongs to no side.",
                        f"components.{lonely[0]}", "connect it into the loop or remove it.")
    return sides


def _delay_steps(system: System, channel, name: str) -> int:
    """``N = T / step`` of the channel's delay ``name``, refused unless a whole ``N >= 1``."""
    T, h = float(channel.value(name)), system.step
    n = round(T / h)
    if n < 1 or abs(T - n * h) > 1e-9 * h:
        nearest = max(1, n)
        raise system.doc.error(f"{name} = {T!r} s is not a whole number N >= 1 of steps of {h!r} s: "
                               "in lock-step each end waits for the packet of point k - N.",
                               f"{channel.key}.{name}",
                               f"use {name} = {nearest * h!r} (N = {nearest}), or --mode realtime.")
    return n


def _link(system: System, channel, side: str, mode: str, network: Network, emulate: bool,
          session: str) -> tuple:
    """The link's table of ``side`` and a comment saying where its values come from."""
    end = ENDS[side][0]
    delay, jitter, loss = RECEIVED[side]
    body = {"fmu": LINK, "end": end, "mode": mode, "step": system.step, "session": session}
    if channel.choice("d_kind") != "none":
        raise system.doc.error(f"d_kind = {channel.choice('d_kind')!r}: a network link has no "
                               "built-in disturbance.", f"{channel.key}.d_kind",
                               "set d_kind = \"none\" (or feed the link's input d from an "
                               "instance of the patient side).")
    if mode == "lockstep":
        for name in (jitter, loss):
            if channel.value(name) != 0.0:
                raise system.doc.error(f"{name} = {channel.value(name)!r}: lock-step delivers every "
                                       "packet after exactly N steps, with no jitter or loss.",
                                       f"{channel.key}.{name}", f"use --mode realtime to emulate "
                                       f"it, or set {name} = 0.")
        sent = RECEIVED[SIDES[1 - SIDES.index(side)]][0]  # the direction the peer receives
        body["delay_steps"] = _delay_steps(system, channel, delay)
        body["peer_delay_steps"] = _delay_steps(system, channel, sent)
        why = f"delay_steps = {delay} / step, peer_delay_steps = {sent} / step"
    elif emulate:
        body.update({key: float(channel.value(name))
                     for key, name in zip(EMULATION, RECEIVED[side])})
        body["seed"] = int(channel.value("seed"))
        why = f"the emulation from {delay}, {jitter}, {loss} and seed"
    else:
        why = "no emulation: the network's own delay"
    body |= network.of(side)
    if channel.builtin == "TdpaChannel":
        body["tdpa"] = channel.choice("lanes")
        body["b"] = float(channel.value("b"))
        why += ", tdpa = its lanes, b its b"
    unused = [port for port in ("u_l", "v_r", "d") if port not in ENDS[side][1]]
    for port in ("u_l", "v_r", "d"):  # inputs: this end's as the channel's, the other's 0
        if port in unused:
            body[port] = 0.0
        elif port in channel.values:
            body[port] = channel.values[port]
    why += f"; {', '.join(unused)}: the other end's, unused"
    return body, f"the link's {end} end in place of the {channel.fmu}: {why}"


def _record(system: System, channel, side: str, mine: set, connections: list) -> list:
    """The half's ``[record] signals``: the source's (its default: every connection's source)
    on this side, then the link's statistics."""
    ports = ENDS[side][1]
    if system.doc.get("record.signals") is None:
        sources = [c.split("->")[0].strip() for c in connections]
        signals = list(dict.fromkeys(sources))
    else:
        signals = [f"{i}.{v}" for i, v in system.record
                   if i in mine or (i == channel.name and v in ports)]
    extra = LINK_STATISTICS + (TDPA_STATISTICS if channel.builtin == "TdpaChannel" else ())
    return signals + [f"{channel.name}.{name}" for name in extra
                      if f"{channel.name}.{name}" not in signals]


def _half(system: System, channel, side: str, sides: dict, mode: str, network: Network,
          emulate: bool, session: str, label: str) -> Half:
    data = system.doc.data
    mine = {name for name, s in sides.items() if s == side}
    connections = [c.text for c in system.connections
                   if (c.source[0] if c.source[0] != channel.name else c.target[0]) in mine]
    simulation = {k: v for k, v in data["simulation"].items() if k != "substeps"}
    substeps = {k: v for k, v in data["simulation"].get("substeps", {}).items() if k in mine}
    if substeps:
        simulation["substeps"] = substeps
    link, why = _link(system, channel, side, mode, network, emulate, session)
    # the link last: instances are set up in config order, so each half connects to its peer
    # (fmi2ExitInitializationMode of the link) when all else is ready and steps right after,
    # and the two halves' points start together (in real time, to the processes' wake-up)
    components = {name: dict(data["components"][name]) for name in data["components"] if name in mine}
    components[channel.name] = link
    out = {"connections": connections, "simulation": simulation, "components": components,
           "record": {"signals": _record(system, channel, side, mine, connections)}}
    stem = Path(system.doc.path).stem if system.doc.path else "config"
    out["output"] = {"dir": f"out/{stem}/{side}"}
    if "limits" in data:
        out["limits"] = data["limits"]
    dropped = [t for t in WHOLE_LOOP_TABLES if t in data]
    return Half(side, out, _text(out, side, label, channel.name, mode, session, why, dropped))


def _text(data: dict, side: str, label: str, at: str, mode: str, session: str, why: str,
          dropped: list) -> str:
    """The half as TOML, with comments saying where it came from and how to run it."""
    other = SIDES[1 - SIDES.index(side)]
    doc = tomlkit.document()
    for line in (f"The {side} half of {label}, written by",
                 f"  telecosim split {label} --at {at} --mode {mode}",
                 f"(session {session}: the source's hash; the two halves of a split carry the same",
                 "and refuse any other peer). Split again rather than edit: the halves must agree.",
                 "Run both on one machine: telecosim split-run DIR (DIR: this folder); on two",
                 f"machines: telecosim run {other}.toml there and telecosim run {side}.toml here",
                 "(with --realtime in mode realtime). docs/deploy.md says more."):
        doc.add(tomlkit.comment(line))
    connections = tomlkit.array()
    connections.extend(data["connections"])
    connections.multiline(True)
    doc.add("connections", connections)
    doc.add(tomlkit.nl())
    doc.add("simulation", data["simulation"])
    components = tomlkit.table(is_super_table=True)
    for name, body in data["components"].items():
        table = tomlkit.table()
        if body.get("fmu") == LINK:
            table.add(tomlkit.comment(why))
        for key, value in body.items():
            table.add(key, value)
        components.add(name, table)
    doc.add("components", components)
    signals = tomlkit.array()
    signals.extend(data["record"]["signals"])
    signals.multiline(True)
    doc.add("record", {"signals": signals})
    for key in ("output", "limits"):
        if key in data:
            doc.add(key, data[key])
    if dropped:
        doc.add(tomlkit.nl())
        doc.add(tomlkit.comment(f"Not in a half: [{'], ['.join(dropped)}] of the source, about the"))
        doc.add(tomlkit.comment("whole loop (check or analyse the source for them)."))
    return tomlkit.dumps(doc)


def write_halves(halves: dict, out, *, force: bool = False, source=None) -> list:
    """Write ``operator.toml`` and ``patient.toml`` into ``out``; files of those names that
    telecosim did not write (:mod:`orchestrator.outputs`) are replaced only with ``force``.

    Returns
    -------
    list of Path
    """
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create {str(out)!r}: {exc.strerror}.", source, None, None,
                          "give a writable --out directory.") from None
    refuse_foreign(out, FILES, force, source)
    paths = []
    for side in SIDES:
        path = out / f"{side}.toml"
        path.write_text(halves[side].text, encoding="utf-8")
        paths.append(path)
    record(out, paths)
    return paths

