"""The ``telecosim check`` command: the ``[checks]`` of configs, a table, a JUnit report."""

from __future__ import annotations

import os
import sys
from pathlib import Path

# The eigenvalue problems of `stable` are small (< 1000 states): BLAS threads only contend (on
# 2 loaded cores a 410-state eigvals took 0.67 s with 2 threads, 0.125 s with 1; Dask's workers
# run with 1 anyway). Set when the command is loaded, before numpy is first imported (the
# command's error handling imports it); a value already in the environment is kept.
for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import click  # noqa: E402

from .common import cluster_options, out_option, overrides_option, user_errors  # noqa: E402

STATUS = {"pass": "PASS", "fail": "FAIL", "error": "ERROR"}


def _echo_config(report) -> None:
    if report.error is not None:
        click.echo(f"{report.label}\n  CONFIG ERROR  {report.error}")
        return
    if report.skipped is not None:
        if report.skipped_kind != "not a config":
            click.echo(f"{report.label}: skipped ({report.skipped})")
        return
    click.echo(f"{report.label}")
    width = max(len(r.name) for r in report.results)
    for result in report.results:
        at = f" at {result.where}" if result.where else ""
        click.echo(f"  {STATUS[result.status]:5s} {result.name:{width}s}  {result.kind:12s} "
                   f"{result.text}{at}  [{result.limit}]  {result.seconds:.2f} s")
        if result.status != "pass":
            for note in result.notes[:4]:
                click.echo(f"        {note.splitlines()[0] if note else note}")


@click.command("check")
@click.argument("paths", nargs=-1, required=True, metavar="PATH...")
@click.option("--junit", "junit", type=click.Path(dir_okay=False), default=None,
              help="JUnit XML report (default: OUT/junit.xml).")
@out_option("out/checks")
@click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
              help="1: run in this process; N > 1: the points of checks with an `over` axis on a "
                   "local Dask cluster of N workers (as studies run).")
@cluster_options
@click.option("--update-golden", is_flag=True,
              help="Write the reference files of the golden checks (with the config and FMU "
                   "hashes) instead of comparing with them.")
@click.option("--force", is_flag=True,
              help="With --update-golden: also write references outside a config's folder or "
                   "over files that are not golden references.")
@overrides_option()
@user_errors
def check(paths, junit, out, workers, cluster, update_golden, force, overrides):
    """Evaluate the [checks] of the configs PATH... (configs, or folders of them searched
    recursively; study files are skipped), print a table and write a JUnit XML report.

    Exit status: 0 when every check passed, 1 when one failed or could not be evaluated, 2 for
    a mistake in a config (reported for that config; the others still run) or nothing to check.
    """
    from ..checks import run_checks, write_junit, write_summary

    if cluster["scheduler"] and workers > 1:
        raise click.UsageError("--workers sizes the local cluster; with --scheduler the "
                               "cluster's own workers run the points of `over` axes.")

    out = Path(out or "out/checks")
    report = run_checks(paths, out=out, workers=workers, overrides=overrides,
                        update_golden=update_golden, force=force, on_config=_echo_config,
                        log=lambda message: click.echo(message, err=True), **cluster)
    counts = report.counts()
    junit_path = write_junit(report, Path(junit) if junit else out / "junit.xml")
    summary = write_summary(report, out / "checks.json")
    configs = sum(c.skipped is None for c in report.configs)
    click.echo(f"{len(report.results)} checks in {configs} configs: {counts['pass']} passed, "
               f"{counts['fail']} failed, {counts['error']} not evaluated, "
               f"{counts['config errors']} config errors ({counts['skipped']} files skipped) in "
               f"{report.seconds:.1f} s; JUnit {junit_path}, results {summary}")
    if not report.results and not counts["config errors"]:
        click.echo("error: no check found: add [checks.NAME] tables to the configs (docs/ci.md).",
                   err=True)
    sys.exit(report.exit_code)
