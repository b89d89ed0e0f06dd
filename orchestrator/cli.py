"""The ``telecosim`` command. Each subcommand lives with its concern; this module only
groups them and turns user errors into one clear message and a non-zero exit status."""

from __future__ import annotations

import functools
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

    return wrapper


@click.group()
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


from .study.cli import study as _study  # noqa: E402  (registration of `telecosim study`)

main.add_command(_study)

from .validate import validate as _validate  # noqa: E402  (registration of `telecosim validate`)

main.add_command(_validate)

from .run_cli import demo as _demo, run as _run  # noqa: E402  (`telecosim run` and `telecosim demo`)

main.add_command(_run)
main.add_command(_demo)

from .ssp_cli import export_ssp_command, import_ssp_command  # noqa: E402  (`export-ssp`, `import-ssp`)

main.add_command(export_ssp_command)
main.add_command(import_ssp_command)

from .optimize.commands import register as _register_analysis  # noqa: E402  (`analyze`, `optimize`)

_register_analysis(main)
