"""The ``telecosim study`` command."""

from __future__ import annotations

import shlex
import sys

import click

from .common import cluster_options, overrides_option, user_errors


@click.command("study")
@click.argument("study_file", metavar="STUDY", type=click.Path(dir_okay=False))
@cluster_options
@click.option("--workers", type=click.IntRange(min=1, max=1024),
              help="Local worker processes (default: [execution] workers, else one per core).")
@click.option("--threads-per-worker", type=click.IntRange(min=1, max=1024),
              help="Threads per local worker (default 1).")
@click.option("--out", type=click.Path(file_okay=False),
              help="Output directory (default: [output] dir, else out/studies/NAME).")
@click.option("--resume", is_flag=True,
              help="Continue an interrupted study: compute only the points not yet stored.")
@click.option("--retry-failed", is_flag=True, help="With --resume: compute failed points again.")
@click.option("--batch-size", type=click.IntRange(min=1, max=100_000),
              help="Points per Dask task (default: automatic).")
@overrides_option("task.swarm_runs=5 (a value of the study file)")
@click.option("--no-progress", is_flag=True,
              help="No progress bar (it is off anyway when stderr is not a terminal).")
@user_errors
def study(study_file, cluster, workers, threads_per_worker, out, resume, retry_failed,
          batch_size, overrides, no_progress):
    """Run the parameter study STUDY (a TOML file) on Dask, store one row per point in
    OUT/results.sqlite and draw its plots."""
    from ..study.definition import load_study
    from ..study.execute import output_dir, run_study

    definition = load_study(study_file, overrides)
    if retry_failed and not resume:
        raise click.UsageError("--retry-failed needs --resume.")
    if cluster["scheduler"] and (workers or threads_per_worker):
        raise click.UsageError("--workers and --threads-per-worker size the local cluster; with "
                               "--scheduler the cluster's own workers are used.")
    echo = lambda message: click.echo(message, err=True)  # noqa: E731
    try:
        run = run_study(definition, out, **cluster, workers=workers,
                        threads_per_worker=threads_per_worker, resume=resume,
                        retry_failed=retry_failed, batch_size=batch_size,
                        progress=not no_progress and sys.stderr.isatty(), log=echo)
    except KeyboardInterrupt:
        again = [study_file, "--resume"] + (["--out", out] if out else [])
        again += [f"--set={item}" for item in overrides]  # the same study (same digest)
        echo(f"interrupted: the finished points are in {output_dir(definition, out)}; "
             f"continue with: telecosim study {shlex.join(str(a) for a in again)}")
        sys.exit(130)
    ok = run.counts.get("ok", 0)
    failed = run.n_points - ok
    timing = f" in {run.wall_s:.1f} s on {run.workers} worker threads" if run.computed else ""
    click.echo(f"{run.n_points} points: {ok} ok, {failed} failed; computed {run.computed}"
               f"{timing}; store {run.store}")
    for path in run.plots:
        click.echo(f"plot {path}")
    if failed:
        click.echo("failed points keep their error in the store (columns status, error); "
                   "compute them again with --resume --retry-failed", err=True)
