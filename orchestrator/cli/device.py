"""``telecosim device-sim``: the HSI model behind the device port (:mod:`orchestrator.device_sim`)."""

from __future__ import annotations

import sys

import click

from .common import user_errors


@click.command("device-sim")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="The address to listen on (0.0.0.0: every interface, for a port on another machine).")
@click.option("--port", type=click.IntRange(0, 65535), default=None,
              help="The UDP port to listen on; 0 picks a free one (printed)  [default: the "
                   "DevicePort's peer_port, 5010].")
@click.option("--fmu", "fmu_path", type=click.Path(dir_okay=False, exists=True), default=None,
              help="The HSI FMU to run (default: the shipped HSI, built if needed).")
@click.option("--sessions", type=click.IntRange(0), default=0, show_default=True,
              help="Stop after this many sessions ended by the port's BYE (0: run until Ctrl-C).")
@user_errors
def device_sim(host, port, fmu_path, sessions):
    """Serve the HSI model behind the port: the device a DevicePort FMU talks to, and the
    reference a lab's device driver is tested against (docs/deploy.md, "A device port").

    Prints one line when it listens ("device-sim: listening on HOST:PORT ..."), one per
    session, and every refused datagram."""
    from ..build import build_component, fmu_path as shipped
    from ..device_sim import DEFAULT_PORT, DEVICE, DeviceSim, DeviceSimError

    if fmu_path is None:
        build_component(DEVICE)
        fmu_path = shipped(DEVICE)
    log = lambda line: click.echo(line, err=True)  # noqa: E731
    try:
        sim = DeviceSim(host, DEFAULT_PORT if port is None else port, fmu_path, log)
    except DeviceSimError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    try:
        address = sim.address
        click.echo(f"device-sim: listening on {address[0]}:{address[1]} (the HSI model of "
                   f"{fmu_path}); stop with Ctrl-C", err=True)
        served = sim.serve(sessions)
        click.echo(f"device-sim: {served.sessions} sessions served, {served.refused} datagrams "
                   "refused", err=True)
    finally:
        sim.close()
