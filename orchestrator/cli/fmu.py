"""The ``telecosim export-fmu`` command (:mod:`orchestrator.system_fmu`)."""

from __future__ import annotations

from pathlib import Path

import click

from .common import overrides_option, user_errors


@click.command("export-fmu")
@click.argument("config", type=click.Path(dir_okay=False))
@click.option("-o", "--out", "target", type=click.Path(dir_okay=False),
              help="The .fmu file to write (default: the config's name with .fmu, here).")
@overrides_option()
@click.option("--force", is_flag=True, help="Replace the target even if telecosim did not write it.")
@user_errors
def export_fmu_command(config, target, overrides, force):
    """Export a system CONFIG as one FMI 2.0 co-simulation FMU that solves its algebraic loops.

    Its inputs, outputs and parameters are the config's [export] table (default: the free
    inputs, the recorded signals, no parameters). It runs at the config's step (or whole
    multiples of it), on Linux x86-64.
    """
    from ..system_fmu import export_fmu

    target = Path(target) if target else Path(Path(config).stem + ".fmu")
    path = export_fmu(config, target, overrides, force=force)  # (shows the warnings)
    click.echo(f"wrote {path}")
