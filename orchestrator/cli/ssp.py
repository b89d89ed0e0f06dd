"""The ``telecosim export-ssp`` and ``telecosim import-ssp`` commands (:mod:`orchestrator.ssp`)."""

from __future__ import annotations

from pathlib import Path

import click

from .common import overrides_option, user_errors


@click.command("export-ssp")
@click.argument("config", type=click.Path(dir_okay=False))
@click.option("-o", "--out", "target", type=click.Path(dir_okay=False),
              help="The .ssp file to write (default: the config's name with .ssp, here).")
@overrides_option()
@click.option("--inline", is_flag=True, help="Parameter values inline in the SSD instead of .ssv files.")
@click.option("--force", is_flag=True, help="Replace the target even if telecosim did not write it.")
@user_errors
def export_ssp_command(config, target, overrides, inline, force):
    """Export a system CONFIG as an SSP 1.0 package (SystemStructure.ssd + the FMUs)."""
    from ..ssp import export_ssp

    target = Path(target) if target else Path(Path(config).stem + ".ssp")
    path = export_ssp(config, target, overrides, inline=inline, force=force)  # (shows the warnings)
    click.echo(f"wrote {path}")


@click.command("import-ssp")
@click.argument("package", type=click.Path(dir_okay=False))
@click.option("-o", "--out", "target", type=click.Path(dir_okay=False),
              help="The config to write (default: the package's name with .toml, here).")
@click.option("--step", type=click.FloatRange(min=0.0, min_open=True),
              help="Communication step in s (default: from the package).")
@click.option("--force", is_flag=True,
              help="Replace an existing config (and extracted FMUs) that import-ssp did not write.")
@user_errors
def import_ssp_command(package, target, step, force):
    """Import an SSD (an .ssp PACKAGE or a .ssd file) with FMI 2.0 co-simulation FMUs as a config."""
    from ..config import ConfigError
    from ..ssp import import_ssp, write_config, written_by_import

    from ..system import load_system, show_warnings

    target = Path(target) if target else Path(Path(package).stem + ".toml")
    if target.exists() and not force and not written_by_import(target):
        raise ConfigError(f"{target} exists and was not written by import-ssp: importing would "
                          "replace it.", target, None, None,
                          "add --force to replace it, or give another file with -o.")
    data = import_ssp(package, step=step, config_path=target, force=force)
    write_config(data, target)
    show_warnings(load_system(target).warnings)  # the result checked like `telecosim run`
    click.echo(f"wrote {target} ({len(data['components'])} components, "
               f"{len(data['connections'])} connections)")
