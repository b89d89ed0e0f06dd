"""Co-simulation results: energy through the power ports, files and plots.

Files written by :func:`write` into one directory:

``results.csv``
    ``time`` and every recorded signal, then the energies ``E:<port>`` (17 significant
    digits, so the numbers read back exactly).
``results.parquet``
    The same columns, compressed; every field carries its unit in the field metadata
    (``unit``), the file metadata holds the summary (key ``telecosim``). Parquet rather than
    ``.npz`` because it is columnar, compressed and typed, stores per-column metadata for the
    units, and opens directly in pandas, polars, R (arrow), Julia and MATLAB, not only in numpy.
``summary.json``
    Config hash, steps, wall time, real-time factor, loop statistics, the energy through each
    power port and through the channel (final value and minimum), the lateness of a real-time
    run (``realtime``, :func:`summary_realtime`), and the error if the run failed.
``traces.png``, ``energy.png``
    The recorded signals grouped by unit, and the energies (matplotlib, Agg backend).

Energy. A *power port* is a pair of connections between two instances carrying a velocity
(``m/s``) one way and a force (``N``) the other way; its energy is the passivity observer
``E(t) = integral_0^t f v dt`` (trapezoidal rule over the communication points), positive when
energy flows in the direction of the velocity signal (for the reaction forces ``f_m``, ``f_e``:
into the environment side; for ``f_h -> hsi``: the work of the hand on the handle). The
*channel* is the group of the DelayChannel and scattering instances; its energy is the power
flowing into that group at both ends, in the physical variables at the scattering ports:
``E_channel(t) = integral (f_m xdot_m - f_e xdot_s) dt`` for the shipped loops. A passive
channel keeps ``E_channel(t) >= 0``. A TdpaChannel belongs to the channel with its passivity
controllers: ``E_channel`` is then the energy of the compensated channel, and ``E:pc`` is the
energy its controllers removed (the sum of its outputs ``E_pc_l`` and ``E_pc_r``).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CHANNEL_FMUS = ("DelayChannel", "TdpaChannel", "ScatteringLeft", "ScatteringRight")
#: The files :func:`write` writes into its directory.
FILES = ("results.csv", "results.parquet", "summary.json", "traces.png", "energy.png")


@dataclass(frozen=True)
class PowerPort:
    """A velocity/force pair between two instances; ``E = integral force * velocity dt``."""

    velocity: str  # "instance.output" of the velocity signal
    force: str     # "instance.output" of the force signal
    sender: str    # instance that sends the velocity
    receiver: str  # instance that receives it

    @property
    def name(self) -> str:
        return f"{self.velocity}*{self.force}"


def _kind(system, connection) -> str | None:
    units = {system.port(connection.source).unit, system.port(connection.target).unit} - {None, ""}
    return {"m/s": "velocity", "N": "force"}.get(units.pop()) if len(units) == 1 else None


def power_ports(system) -> list:
    """The power ports of a system (see the module docstring), in connection order."""
    ports = []
    for v in system.connections:
        if _kind(system, v) != "velocity":
            continue
        a, b = v.source[0], v.target[0]
        for f in system.connections:
            if f.source[0] == b and f.target[0] == a and _kind(system, f) == "force":
                port = PowerPort(".".join(v.source), ".".join(f.source), a, b)
                if port not in ports:
                    ports.append(port)
                break
    return ports


def channel_group(system) -> set:
    """Instances forming the channel: every DelayChannel and scattering block."""
    return {c.name for c in system.components.values() if c.builtin in CHANNEL_FMUS}


def controller_signals(system) -> list:
    """The ``(instance, output)`` energies the passivity controllers of the TdpaChannels
    removed (``E_pc_l``, ``E_pc_r``)."""
    return [(c.name, side) for c in system.components.values() if c.builtin == "TdpaChannel"
            for side in ("E_pc_l", "E_pc_r")]


def energy_signals(system) -> list:
    """The ``(instance, output)`` signals the energies need (always recorded)."""
    signals = []
    for port in power_ports(system):
        for text in (port.velocity, port.force):
            signal = tuple(text.split("."))
            if signal not in signals:
                signals.append(signal)
    return signals + [s for s in controller_signals(system) if s not in signals]


def integrate(times: np.ndarray, power: np.ndarray) -> np.ndarray:
    """Cumulative trapezoidal integral, 0 at the first point."""
    out = np.zeros_like(power)
    if len(power) > 1:
        out[1:] = np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(times))
    return out


def energies(system, names: list, times: np.ndarray, data: np.ndarray) -> dict:
    """``{"E:<port>": E(t)}`` for every power port, ``"E:channel"`` when there is one, and
    ``"E:pc"`` (what the passivity controllers removed) when there are TdpaChannels."""
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged run: inf/nan energies
        return _energies(system, names, times, data)


def _energies(system, names, times, data) -> dict:
    column = {n: data[:, k] for k, n in enumerate(names)}
    group = channel_group(system)
    out, channel = {}, None
    for port in power_ports(system):
        power = column[port.force] * column[port.velocity]
        out[f"E:{port.name}"] = integrate(times, power)
        inside = (port.receiver in group, port.sender in group)
        if group and inside[0] != inside[1]:
            signed = power if inside[0] else -power
            channel = signed if channel is None else channel + signed
    if channel is not None:
        out["E:channel"] = integrate(times, channel)
    removed = [column[".".join(s)] for s in controller_signals(system)]
    if removed:
        out["E:pc"] = np.sum(removed, axis=0)
    return out


def summary_energy(series: dict) -> dict:
    """Final value and minimum of each energy (J); None where a diverged run left inf/nan."""
    def number(value):
        return float(value) if np.isfinite(value) else None

    return {name[2:]: {"final": number(e[-1]) if len(e) else 0.0,
                       "min": number(e.min()) if len(e) else 0.0} for name, e in series.items()}


def summary_realtime(pacing: dict | None) -> dict | None:
    """A paced run's ``Trace.stats["realtime"]`` in numbers (None: the run was not paced).

    ``points``: the points whose deadline was waited for; ``overruns``: those whose deadline
    had already passed when the engine came to wait (the previous point's work took longer
    than ``step / speed``); ``lateness_max``, ``lateness_p99``: the maximum and the 99th
    percentile (numpy's linear interpolation) of the points' lateness, s (None without a
    point); ``max_lateness``: the bound (None: none)."""
    if pacing is None:
        return None
    lateness = pacing["lateness"]
    some = len(lateness) > 0
    return {"speed": pacing["speed"], "points": len(lateness),
            "overruns": int(np.count_nonzero(pacing["overrun"])),
            "lateness_max": float(lateness.max()) if some else None,
            "lateness_p99": float(np.percentile(lateness, 99)) if some else None,
            "max_lateness": pacing["max_lateness"]}


def unwritable(directory: Path) -> str | None:
    """Why :func:`write` could not write into ``directory`` (None: it can), checked before a
    run so that a run is never lost for want of a place to write it."""
    directory = Path(directory)
    for name in FILES:
        if (directory / name).is_dir():
            return f"{directory / name} is a directory"
    if directory.is_dir() and not os.access(directory, os.W_OK | os.X_OK):
        return f"{directory} is not writable"
    return None


@dataclass
class Record:
    """What :func:`write` writes: the times, the recorded signals (``names``, ``units``, one
    column of ``data`` each), the energies (``energy``: name -> series) and ``summary``. A
    co-simulation's :class:`orchestrator.simulation.Result` is one; so is a split loop's joined
    record (:func:`orchestrator.deploy.pair.join`)."""

    times: np.ndarray
    names: list
    units: list
    data: np.ndarray
    energy: dict
    summary: dict


def write(directory: Path, result: Record, plots: bool = True) -> list:
    """Write CSV, Parquet, summary.json and (optionally) the plots of ``result``; return the
    paths."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    times, names, units, data = result.times, result.names, result.units, result.data
    series, summary = result.energy, result.summary
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    columns = ["time"] + list(names) + list(series)
    column_units = ["s"] + list(units) + ["J"] * len(series)
    table = np.column_stack([times, data] + [series[k] for k in series]) if len(times) else \
        np.zeros((0, len(columns)))
    csv = directory / "results.csv"
    np.savetxt(csv, table, delimiter=",", header=",".join(columns), comments="", fmt="%.17g")
    fields = [pa.field(name, pa.float64(), metadata={"unit": unit})
              for name, unit in zip(columns, column_units)]
    schema = pa.schema(fields, metadata={"telecosim": json.dumps(summary)})
    arrow = pa.Table.from_arrays([pa.array(table[:, k]) for k in range(len(columns))], schema=schema)
    parquet = directory / "results.parquet"
    pq.write_table(arrow, parquet, compression="zstd")
    summary_path = directory / "summary.json"
    summary_path.write_text(json.dumps(summary, indent=2) + "\n")
    paths = [csv, parquet, summary_path]
    if plots and len(times) > 1:
        paths += plot(directory, result)
    return paths


def read(directory: Path):
    """Read ``results.parquet`` back as a pandas DataFrame (units in ``df.attrs['units']``)."""
    import pyarrow.parquet as pq

    table = pq.read_table(Path(directory) / "results.parquet")
    frame = table.to_pandas()
    frame.attrs["units"] = {f.name: f.metadata[b"unit"].decode() for f in table.schema}
    frame.attrs["summary"] = json.loads(table.schema.metadata[b"telecosim"])
    return frame


def plot(directory: Path, result) -> list:
    """``traces.png`` of ``result`` (as for :func:`write`; one panel per unit, none when nothing
    is recorded) and ``energy.png`` (none without power ports); returns the files written."""
    import matplotlib

    matplotlib.use("Agg")

    times, names, units = result.times, result.names, result.units

    # a diverged run ends in inf/nan (and values near overflow): plot what is finite and sane
    sane = lambda a: np.where(np.isfinite(a) & (np.abs(a) < 1e150), a, np.nan)  # noqa: E731
    data = sane(np.asarray(result.data, dtype=float))
    series = {k: sane(np.asarray(v, dtype=float)) for k, v in result.energy.items()}

    groups = {}
    for k, (name, unit) in enumerate(zip(names, units)):
        groups.setdefault(unit or "1", []).append(k)
    written = []
    if groups:  # (a system without connections may record nothing)
        written.append(_plot_traces(directory, times, names, data, groups))
    if series:
        written.append(_plot_energy(directory, times, series))
    return written


def _plot_traces(directory, times, names, data, groups) -> Path:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(groups), 1, sharex=True, squeeze=False,
                             figsize=(9, 2.2 * len(groups) + 0.8))
    for ax, (unit, ks) in zip(axes[:, 0], groups.items()):
        for k in ks:
            ax.plot(times, data[:, k], label=names[k], lw=1)
        ax.set_ylabel(unit if unit != "1" else "wave / -")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right", ncol=2)
    axes[-1, 0].set_xlabel("time / s")
    fig.tight_layout()
    traces = Path(directory) / "traces.png"
    fig.savefig(traces, dpi=110)
    plt.close(fig)
    return traces


def _plot_energy(directory, times, series) -> Path:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4))
    for name, e in series.items():
        ax.plot(times, e, label=name[2:], lw=2 if name == "E:channel" else 1)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("time / s")
    ax.set_ylabel("energy E(t) = integral f v dt / J")
    ax.set_title("passivity observer (channel: E >= 0 when passive)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    energy = Path(directory) / "energy.png"
    fig.savefig(energy, dpi=110)
    plt.close(fig)
    return energy

