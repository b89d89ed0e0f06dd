"""Both halves of a split loop on one machine, and their two records joined into one.

:func:`run_pair` (``telecosim split-run DIR``) starts each half as an ordinary ``telecosim run``
in its own process (the patient half first), waits for each to say that it listens for its
peer (:data:`READY`, the line ``telecosim run`` prints for a half: never a fixed sleep), waits
for both to end, and joins their records by communication point (:func:`join`): the whole
loop's signals (the channel's among them: ``channel.v_l`` from the operator's link,
``channel.u_r`` from the patient's), each end's link statistics (``operator:channel.delay``,
...) and channel energy (``E:operator:channel``, ``E:patient:channel``), and the channel's
energy ``E:channel``, the sum of the two ends' shares (each
half's ``E:channel`` is the power into its scattering block: the whole loop's
``integral (f_m xdot_m - f_e xdot_s) dt`` split at the network), and with TDPA ``E:pc``, what
both ends' controllers removed (the TdpaChannel's ``E_pc_l + E_pc_r``). A side that fails keeps the
other's rows (its own columns are NaN where it has none), and the joint summary says which
side failed, at which step and why.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import ConfigError
from ..outputs import record, refuse_foreign
from ..results import FILES, Record, summary_energy, write
from .split import ENDS, LINK, SIDES

#: What ``telecosim run`` prints (stderr) for a half before it connects (:func:`listening`)
READY = "listens on UDP port"
#: The longest wait for a half to say :data:`READY` (it loads and checks its FMUs first), s
READY_TIMEOUT = 120.0


def link_of(system):
    """The NetworkLink instance of a half (None for a system without one)."""
    return next((c for c in system.components.values() if c.builtin == LINK), None)


def listening(system) -> str | None:
    """The line a half's ``telecosim run`` prints before it connects (None: no link)."""
    link = link_of(system)
    if link is None:
        return None
    return (f"{link.name} ({link.setting('end')} end) {READY} {link.value('local_port')} for its "
            f"peer at {link.value('peer_host')}:{link.value('peer_port')}: start the other half "
            "now")


@dataclass
class Side:
    """One half's process: the command, its output lines, exit code and summary."""

    name: str
    config: Path
    out: Path
    command: list
    link: str  # the link's instance name
    lines: list = field(default_factory=list)
    ready: threading.Event = field(default_factory=threading.Event)
    process: subprocess.Popen | None = None
    returncode: int | None = None
    summary: dict | None = None

    def start(self) -> None:
        self.process = subprocess.Popen(self.command, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True, bufsize=1)
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.process.stdout:
            self.lines.append(line.rstrip("\n"))
            if READY in line:
                self.ready.set()
        self.ready.set()  # ended: whoever waits for it looks at returncode

    def wait_ready(self, timeout: float) -> bool:
        """Whether the half said :data:`READY` (False: it ended, or said nothing in time)."""
        self.ready.wait(timeout)
        return any(READY in line for line in self.lines)

    def finish(self) -> None:
        self.returncode = self.process.wait()
        try:
            self.summary = json.loads((self.out / "summary.json").read_text())
        except (OSError, ValueError):
            self.summary = None

    def stop(self) -> None:
        """End the half's process (it was started here)."""
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()

    def failure(self) -> str | None:
        """Why the half failed (None when it ran to its end)."""
        if self.returncode == 0:
            return None
        if self.process is None and self.returncode is None:
            return "not started: the patient half did not say it listens (see its error)"
        if self.summary is not None and self.summary.get("error"):
            return self.summary["error"]
        errors = [line for line in self.lines if line.startswith("error: ")]
        return (errors[-1][len("error: "):] if errors else
                f"exited with {self.returncode}: {' / '.join(self.lines[-3:]) or 'no output'}")


def check_pair(systems: dict) -> None:
    """Refuse two halves that cannot talk to each other on this machine: each with one link,
    the operator's the left end, the same session, each sending to the other's port on a
    loopback address."""
    links = {side: link_of(system) for side, system in systems.items()}
    for side, link in links.items():
        doc = systems[side].doc
        if link is None:
            raise ConfigError(f"the {side} half has no {LINK}: it is not a half of a split loop.",
                              doc.path, None, None, "write the halves with `telecosim split`.")
        want = "left" if side == "operator" else "right"
        if link.setting("end") != want:
            raise doc.error(f"the {side} half's link is the {link.setting('end')} end.",
                            f"{link.key}.end", f"the {side} side is the {want} end: split again.")
    op, pa = links["operator"], links["patient"]
    if op.value("session") != pa.value("session"):
        raise systems["patient"].doc.error(
            f"session {pa.value('session')!r} differs from the operator half's "
            f"{op.value('session')!r}: the halves come from two splits.", f"{pa.key}.session",
            "split the config again and run the two halves it writes.")
    for side, link, other in (("operator", op, pa), ("patient", pa, op)):
        doc = systems[side].doc
        if link.value("peer_port") != other.value("local_port"):
            raise doc.error(f"peer_port = {link.value('peer_port')} but the other half listens on "
                            f"{other.value('local_port')}.", f"{link.key}.peer_port",
                            "split again (--operator-port, --patient-port).")
        host = link.value("peer_host")
        if host not in ("127.0.0.1", "localhost", "::1") and not host.startswith("127."):
            raise doc.error(f"peer_host = {host!r}: split-run runs both halves on this machine.",
                            f"{link.key}.peer_host", "split with the default hosts (127.0.0.1) "
                            "for one machine, or run each half on its own machine with "
                            "`telecosim run`.")


def run_pair(directory, out=None, *, realtime: bool = False, engine: str = "auto",
             force: bool = False, overrides=(), log=None) -> dict:
    """Run ``DIRECTORY/operator.toml`` and ``DIRECTORY/patient.toml`` against each other.

    Parameters
    ----------
    directory : str or Path
        The folder ``telecosim split`` wrote.
    out : str or Path, optional
        Where the halves' results (``OUT/operator``, ``OUT/patient``) and the joined record go
        (default: the folder of the operator half's ``[output] dir``).
    realtime : bool
        Run both halves with ``--realtime`` (their links' mode realtime needs it).
    engine : str
        The master of both halves.
    force : bool
        Replace results files that telecosim did not write.
    overrides : iterable of str
        ``--set`` overrides given to both halves (e.g. ``simulation.stop=1``).
    log : callable, optional
        Called with each line of progress.

    Returns
    -------
    dict
        The joint summary (also written to ``OUT/summary.json``).
    """
    from ..simulation import build_shipped
    from ..system import load_system

    log = log or (lambda line: None)
    directory = Path(directory)
    configs = {side: directory / f"{side}.toml" for side in SIDES}
    systems = {side: load_system(path, overrides) for side, path in configs.items()}
    check_pair(systems)
    if out is None:
        own = systems["operator"].output_dir
        out = own.parent if own else Path("out") / directory.resolve().name
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    refuse_foreign(out, FILES, force, directory)
    for system in systems.values():  # before either starts: neither waits for the other's build
        build_shipped(system)
    sides = {}
    for side in ("patient", "operator"):  # the patient listens first, the operator connects
        command = [sys.executable, "-m", "orchestrator", "run", str(configs[side]), "--out",
                   str(out / side), "--no-plots", "--engine", engine]
        command += [f"--set={o}" for o in overrides] + (["--realtime"] if realtime else [])
        command += ["--force"] if force else []
        sides[side] = Side(side, configs[side], out / side, command, link_of(systems[side]).name)
    try:
        for name in ("patient", "operator"):
            sides[name].start()
            if not sides[name].wait_ready(READY_TIMEOUT):
                log(f"{name}: did not say it listens (it ended or took more than "
                    f"{READY_TIMEOUT:g} s)")
                break
            log(f"{name}: {next(line for line in sides[name].lines if READY in line)}")
        for side in sides.values():
            if side.process is not None:
                side.finish()
    finally:
        for side in sides.values():
            side.stop()
    joint = join(sides)
    record(out, write(out, joint, plots=False))
    return joint.summary


def _read_side(side: Side):
    """A half's record as (times, names, units, data, energies); empty when it wrote none."""
    from ..results import read

    try:
        frame = read(side.out)
    except (OSError, KeyError, ValueError):
        return np.zeros(0), [], [], np.zeros((0, 0)), {}
    units = frame.attrs["units"]
    names = [n for n in frame.columns if n != "time" and not n.startswith("E:")]
    energies = {n: frame[n].to_numpy() for n in frame.columns if n.startswith("E:")}
    return (frame["time"].to_numpy(), names, [units[n] for n in names],
            frame[names].to_numpy(dtype=float).reshape(len(frame), len(names)), energies)


def join(sides: dict) -> Record:
    """The two halves' records joined by communication point (module docstring)."""
    read = {name: _read_side(side) for name, side in sides.items()}
    rows = max(len(r[0]) for r in read.values())
    times = next(r[0] for r in read.values() if len(r[0]) == rows)
    names, units, columns, energy = [], [], [], {}

    def padded(values):
        out = np.full(rows, np.nan)
        out[:len(values)] = values
        return out

    for name, (t, signals, signal_units, data, energies) in read.items():
        if len(t) and not np.array_equal(t, times[:len(t)]):
            raise ConfigError(f"the {name} half's communication points are not the other's.",
                              sides[name].config, "simulation", None,
                              "split again: both halves must have the same [simulation].")
        ports = ENDS[name][1]
        for k, (signal, unit) in enumerate(zip(signals, signal_units)):
            instance, _, variable = signal.partition(".")
            own = instance == sides[name].link and variable not in ports  # its statistics
            names.append(f"{name}:{signal}" if own else signal)
            units.append(unit)
            columns.append(padded(data[:, k]))
        for key, values in energies.items():
            energy[f"E:{name}:channel" if key == "E:channel" else key] = padded(values)
    shares = [energy.get(f"E:{name}:channel") for name in read]
    if all(share is not None for share in shares):
        energy["E:channel"] = shares[0] + shares[1]
    removed = [f"{name}:{sides[name].link}.E_pc" for name in read]
    if all(r in names for r in removed):  # TDPA at both ends: what their controllers removed
        energy["E:pc"] = sum(columns[names.index(r)] for r in removed)
    data = np.column_stack(columns) if columns else np.zeros((rows, 0))
    return Record(times, names, units, data, energy, _summary(sides, times, names, data, energy))


def _summary(sides: dict, times, names, data, energy) -> dict:
    failed = []
    halves = {}
    for name, side in sides.items():
        s = side.summary or {}
        halves[name] = {"config": str(side.config), "status": s.get("status", "failed"),
                        "steps": s.get("steps", 0), "returncode": side.returncode,
                        "error": side.failure(), "failure": s.get("failure"),
                        "realtime": s.get("realtime"), "link": _link_figures(name, names, data)}
        if side.returncode != 0:
            failure = s.get("failure") or {}
            failed.append({"side": name, "step": failure.get("step"), "time": failure.get("time"),
                           "error": side.failure()})
    channel = energy.get("E:channel")
    complete = channel[np.isfinite(channel)] if channel is not None else np.zeros(0)
    return {"status": "ok" if not failed else "failed", "failed": failed, "rows": len(times),
            "step": float(times[1] - times[0]) if len(times) > 1 else None,
            "energy_J": summary_energy({k: v[np.isfinite(v)] for k, v in energy.items()}),
            "channel_passive": (bool(complete.min() >= -1e-9 * max(1.0, np.abs(complete).max()))
                                if len(complete) else None),
            "halves": halves}


def _link_figures(side: str, names: list, data) -> dict:
    """What one end's link measured: the delivered packets' one-way delay (mean, max; over the
    points with a clock offset, after the first round trip), their age in points (max), and at
    the end the counts, the offset and the round trip (the link's estimate of the smallest round
    trip seen)."""
    def column(stat):
        name = next((n for n in names if n.startswith(f"{side}:") and n.endswith(f".{stat}")), None)
        if name is None:
            return np.full(len(data), np.nan)
        return data[:, names.index(name)]

    rtt = column("rtt")
    timed = (rtt > 0) | np.isnan(rtt)  # the link's delay is 0 before its first round trip
    out = {}
    for stat, reduce in (("delay", ("mean", "std", "max")), ("age", ("max",)), ("rtt", ("last",)),
                         ("offset", ("last",)), ("received", ("last",)), ("lost", ("last",)),
                         ("stale", ("last",))):
        values = column(stat)
        values = values[np.isfinite(values) & (timed if stat == "delay" else True)]
        for how in reduce:
            value = (None if not len(values) else float(values[-1]) if how == "last" else
                     float(getattr(np, how)(values)))
            out[stat if len(reduce) == 1 else f"{stat}_{how}"] = value
    return out

