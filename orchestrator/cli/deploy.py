"""The ``telecosim split`` and ``telecosim split-run`` commands (:mod:`orchestrator.deploy`)."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from .common import engine_option, overrides_option, user_errors


@click.command("split")
@click.argument("config", type=click.Path(dir_okay=False))
@click.option("--at", "at", default="channel", show_default=True,
              help="The channel instance to cut at (a DelayChannel or TdpaChannel).")
@click.option("--out", "-o", "out", type=click.Path(file_okay=False), default=None,
              help="Folder of operator.toml and patient.toml (default: out/<config name>/split).")
@click.option("--mode", type=click.Choice(["lockstep", "realtime"]), default="lockstep",
              show_default=True,
              help="lockstep: each end waits for the packet of point k - N (T = N step); "
                   "realtime: packets used as they arrive (run the halves with --realtime).")
@click.option("--no-emulation", is_flag=True,
              help="realtime: no emulated delay, jitter or loss at the receiving ends (the "
                   "network's own only; for two machines).")
@click.option("--operator-host", default="127.0.0.1", show_default=True,
              help="The operator machine's address (where the patient half sends).")
@click.option("--patient-host", default="127.0.0.1", show_default=True,
              help="The patient machine's address (where the operator half sends).")
@click.option("--operator-port", type=click.IntRange(1, 65535), default=5001, show_default=True,
              help="The UDP port the operator half listens on.")
@click.option("--patient-port", type=click.IntRange(1, 65535), default=5002, show_default=True,
              help="The UDP port the patient half listens on.")
@overrides_option()
@click.option("--force", is_flag=True,
              help="Replace operator.toml/patient.toml in OUT that telecosim did not write.")
@user_errors
def split(config, at, out, mode, no_emulation, operator_host, patient_host, operator_port,
          patient_port, overrides, force):
    """Write the two halves of the loop CONFIG, cut at its channel: operator.toml (human, HSI,
    left scattering, the link's left end) and patient.toml (the link's right end, right
    scattering, teleoperator, environment). docs/deploy.md."""
    from ..deploy.split import Network, split as split_loop, write_halves
    from ..system import load_system, show_warnings

    system = load_system(config, overrides)
    show_warnings(system.warnings)
    network = Network(operator_host, patient_host, operator_port, patient_port)
    halves = split_loop(system, at, mode=mode, network=network, emulate=not no_emulation)
    out = Path(out) if out else Path("out") / Path(config).stem / "split"
    paths = write_halves(halves, out, force=force, source=config)
    click.echo(f"wrote {', '.join(p.name for p in paths)} to {out} (mode {mode}; run both with "
               f"`telecosim split-run {out}`)")


@click.command("split-run")
@click.argument("directory", type=click.Path(file_okay=False, exists=True))
@click.option("--out", "-o", "out", type=click.Path(file_okay=False), default=None,
              help="Where the halves' results and the joined record go (default: the folder of "
                   "the operator half's [output] dir).")
@click.option("--realtime", is_flag=True, help="Run both halves with --realtime (needed by "
                                               "halves split with --mode realtime).")
@engine_option
@overrides_option("simulation.stop=1.0")
@click.option("--force", is_flag=True, help="Replace results files that telecosim did not write.")
@user_errors
def split_run(directory, out, realtime, engine, overrides, force):
    """Run the two halves in DIRECTORY (operator.toml, patient.toml, as `telecosim split` wrote
    them) on this machine, each an ordinary `telecosim run` in its own process, and join their
    records by communication point: OUT/results.csv, results.parquet and summary.json (the
    whole loop's signals, both ends' link statistics and channel energy); each half's own
    results in OUT/operator and OUT/patient."""
    from ..deploy.pair import run_pair

    summary = run_pair(directory, out, realtime=realtime, engine=engine, force=force,
                       overrides=overrides, log=lambda line: click.echo(line, err=True))
    channel = summary["energy_J"].get("channel")
    click.echo(f"{summary['rows']} points joined"
               + (f"; channel energy E(T) = {channel['final']:.4g} J, min E(t) = {channel['min']:.4g} J"
                  if channel and channel["final"] is not None else ""))
    for side, half in summary["halves"].items():
        link = half["link"]
        delay = link.get("delay_mean")
        click.echo(f"{side}: {half['status']}, {half['steps']} steps"
                   + (f"; delay {delay * 1e3:.3f} ms mean, {link['delay_std'] * 1e3:.3f} ms jitter (std), "
                      f"{link['delay_max'] * 1e3:.3f} ms max, "
                      f"{link['lost']:g} lost, {link['stale']:g} stale" if delay is not None else ""))
    for failure in summary["failed"]:
        click.echo(f"error: the {failure['side']} half failed"
                   + (f" at step {failure['step']}" if failure["step"] is not None else "")
                   + f": {failure['error']}", err=True)
    if summary["failed"]:
        sys.exit(1)
