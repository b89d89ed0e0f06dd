"""The ``telecosim`` command: one module per group of subcommands, each a thin layer over the
package's API (errors and shared options in :mod:`.common`).

Subcommands are imported only when used, so ``telecosim --help`` and ``telecosim build`` do
not import dask, cvxpy or matplotlib.
"""

from __future__ import annotations

import importlib

import click

#: subcommand -> "module:attribute" inside orchestrator.cli
COMMANDS = {
    "build": "build:build",
    "validate": "build:validate",
    "configs": "build:configs",
    "run": "run:run",
    "demo": "run:demo",
    "analyze": "design:analyze",
    "optimize": "design:optimize",
    "study": "study:study",
    "check": "check:check",
    "experiment": "experiment:experiment",
    "compare": "compare:compare",
    "stability": "stability:stability",
    "export-ssp": "ssp:export_ssp_command",
    "import-ssp": "ssp:import_ssp_command",
    "export-fmu": "fmu:export_fmu_command",
    "split": "deploy:split",
    "split-run": "deploy:split_run",
    "device-sim": "device:device_sim",
}


class LazyGroup(click.Group):
    """A click group that imports a subcommand's module on first use."""

    def list_commands(self, ctx):
        return sorted(COMMANDS)

    def get_command(self, ctx, name):
        if name not in COMMANDS:
            return None
        module, attribute = COMMANDS[name].split(":")
        return getattr(importlib.import_module(f"{__name__}.{module}"), attribute)

    def invoke(self, ctx):
        """A Ctrl-C that the command does not handle itself (one while it loads or sets up)
        exits 130, as an interrupted command does, not click's "Aborted!" with 1."""
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            ctx.exit(130)


@click.group(cls=LazyGroup)
@click.version_option(package_name="telecosim")
def main():
    """telecosim: co-simulate and tune time-delayed haptic teleoperation."""
