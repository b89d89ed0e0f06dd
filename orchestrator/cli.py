"""The ``telecosim`` command. Each subcommand lives with its concern; this module only
groups them and turns user errors into one clear message and a non-zero exit status."""

from __future__ import annotations

import functools
import importlib
import sys

import click

from .config import ConfigError


def user_errors(func):
    """Print a user's mistake (config, parameter, file, failed FMU) without a traceback."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        from .build import BuildError

        try:
            return func(*args, **kwargs)
        except (ConfigError, BuildError) as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(2)
        except OSError as exc:  # e.g. an output directory that cannot be created or written
            click.echo(f"error: {exc}", err=True)
            sys.exit(2)

    return wrapper


# Subcommands living in other modules, imported only when used (so `telecosim --help` and
# `telecosim build` do not import dask, cvxpy or matplotlib).
LAZY_COMMANDS = {
    "validate": "orchestrator.validate:validate",
    "run": "orchestrator.run_cli:run",
    "demo": "orchestrator.run_cli:demo",
    "analyze": "orchestrator.optimize.commands:analyze",
    "optimize": "orchestrator.optimize.commands:optimize",
    "study": "orchestrator.study.cli:study",
    "export-ssp": "orchestrator.ssp_cli:export_ssp_command",
    "import-ssp": "orchestrator.ssp_cli:import_ssp_command",
}


class LazyGroup(click.Group):
    """A click group that imports a subcommand's module on first use."""

    def list_commands(self, ctx):
        return sorted(set(super().list_commands(ctx)) | set(LAZY_COMMANDS))

    def get_command(self, ctx, name):
        if name in LAZY_COMMANDS:
            module, attribute = LAZY_COMMANDS[name].split(":")
            return getattr(importlib.import_module(module), attribute)
        return super().get_command(ctx, name)


@click.group(cls=LazyGroup)
@click.version_option(package_name="telecosim")
def main():
    """telecosim: co-simulate and tune time-delayed haptic teleoperation."""


@main.command()
@click.argument("names", nargs=-1)
@click.option("--force", is_flag=True, help="Rebuild even when the sources did not change.")
@user_errors
def build(names, force):
    """Compile the C components into fmus/<Name>.fmu (only what changed)."""
    from .build import build_all

    for result in build_all(list(names) or None, force=force):
        state = "built" if result.rebuilt else "up to date"
        click.echo(f"{result.name:18s} {state:10s} {result.fmu}")
    if not names:  # and the compiled master (orchestrator/engine)
        from .engine.library import build_engine

        path, rebuilt = build_engine(force=force)
        click.echo(f"{'engine':18s} {'built' if rebuilt else 'up to date':10s} {path}")
