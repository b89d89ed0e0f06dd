"""Run a study on Dask: a local cluster by default, or an existing scheduler by address.

The client expands the study into points, skips those already in the store, cuts the rest
into batches (one Dask task each, so that scheduling overhead stays small against the work),
and writes each batch's rows to the store as soon as the batch finishes. Workers only compute;
the store lives with the client, so workers need no shared file system.

A batch whose worker dies is rescheduled by Dask on another worker; when it keeps killing
workers (``KilledWorker``) or fails for another reason outside the task, its points are
retried one by one, so that only the point that crashes is recorded as failed.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..config import ConfigError
from . import kinds
from .definition import Study, point_seed
from .store import STORE_NAME, Store
from .tasks import run_batch

#: Automatic ``batch_size``: at least this many batches per worker thread (load balance) ...
BATCHES_PER_THREAD = 8
#: ... and at most this many points per batch, so that results reach the store and the progress
#: bar every few seconds and the last batches leave no worker idle for long. With points of a
#: millisecond or more, Dask's per-task overhead (about 1 ms) stays within a few percent.
MAX_BATCH = 25

#: Seconds to wait for the first worker of an existing scheduler.
WORKER_TIMEOUT = 120.0


@dataclass
class StudyRun:
    """What :func:`run_study` did.

    Attributes
    ----------
    out : Path
        The output directory.
    store : Path
        The results store.
    n_points : int
        Points in the study.
    computed : int
        Points computed in this run (0 when everything was already stored).
    counts : dict
        Stored points per status after the run.
    plots : list of Path
        Plot files written.
    wall_s : float
        Wall time of the computation (seconds).
    workers : int
        Worker threads used (0 when nothing was computed).
    """

    out: Path
    store: Path
    n_points: int
    computed: int = 0
    counts: dict = field(default_factory=dict)
    plots: list = field(default_factory=list)
    wall_s: float = 0.0
    workers: int = 0


def output_dir(study: Study, out=None) -> Path:
    """The study's output directory: ``out``, else ``[output] dir``, else ``out/studies/NAME``."""
    return Path(out or study.output.get("dir") or Path("out") / "studies" / study.name)


def run_study(study: Study, out=None, *, scheduler: str | None = None, workers: int | None = None,
              threads_per_worker: int | None = None, processes: bool = True,
              resume: bool = False, retry_failed: bool = False, batch_size: int | None = None,
              progress: bool = True, plots: bool = True, log=None) -> StudyRun:
    """Compute every point of ``study`` not yet stored, then draw its plots.

    Parameters
    ----------
    study : Study
        From :func:`orchestrator.study.load_study`.
    out : path, optional
        Output directory (see :func:`output_dir`); the store is ``out/results.sqlite``.
    scheduler : str, optional
        Address of a running Dask scheduler (e.g. ``tcp://127.0.0.1:8786``); default: start a
        :class:`distributed.LocalCluster`.
    workers : int, optional
        Local workers (default ``[execution] workers``, else one per core).
    threads_per_worker : int, optional
        Threads per local worker (default ``[execution] threads_per_worker``, else 1).
    processes : bool
        Local workers as processes (default) or threads of this process.
    resume : bool
        Continue an existing store (it must come from the same study definition).
    retry_failed : bool
        With ``resume``: compute failed points again.
    batch_size : int, optional
        Points per Dask task (default ``[execution] batch_size``, else automatic).
    progress : bool
        Show a progress bar with the estimated time left (on stderr).
    plots : bool
        Draw the ``[[plot]]`` figures afterwards.
    log : callable, optional
        Receives one-line status messages (default: discard).

    Returns
    -------
    StudyRun

    Raises
    ------
    ConfigError
        On a mistake in the study, an existing store without ``resume``, a store of another
        study, or a scheduler that cannot be reached.
    KeyboardInterrupt
        Passed on after the cluster is shut down; finished points stay stored.
    """
    log = log or (lambda message: None)
    kinds.check(study)
    out = output_dir(study, out)
    path = out / STORE_NAME
    if resume and path.exists():
        store = Store.open(path, study)
    else:
        store = Store.create(path, study)
    points = study.points()
    result = StudyRun(out=out, store=path, n_points=len(points))
    try:
        if retry_failed:
            dropped = store.delete("error")
            if dropped:
                log(f"retrying {dropped} failed points")
        done = store.finished_ids()
        todo = [i for i in range(len(points)) if i not in done]
        if done:
            log(f"resuming: {len(done)} of {len(points)} points already stored")
        if todo:
            start = time.perf_counter()
            result.workers = _compute(study, store, points, todo, scheduler=scheduler,
                                      workers=workers, threads_per_worker=threads_per_worker,
                                      processes=processes, batch_size=batch_size,
                                      progress=progress, log=log)
            result.wall_s = time.perf_counter() - start
            result.computed = len(todo)
        result.counts = store.counts()
        if plots and study.plots:
            from .plots import make_plots

            result.plots = make_plots(study, store.frame(), out)
    finally:
        store.close()
    return result


def batches(todo: list, size: int) -> list:
    """Consecutive slices of ``todo`` of at most ``size`` points."""
    return [todo[i:i + size] for i in range(0, len(todo), size)]


def auto_batch_size(n_points: int, threads: int) -> int:
    """Points per task: :data:`BATCHES_PER_THREAD` tasks per thread, at most :data:`MAX_BATCH`."""
    return max(1, min(MAX_BATCH, math.ceil(n_points / (max(threads, 1) * BATCHES_PER_THREAD))))


def _compute(study, store, points, todo, *, scheduler, workers, threads_per_worker, processes,
             batch_size, progress, log) -> int:
    from distributed import as_completed
    from tqdm import tqdm

    client, cluster = _connect(study, scheduler, workers, threads_per_worker, processes, log)
    try:
        threads = sum(client.nthreads().values())
        size = batch_size or study.execution.get("batch_size") or auto_batch_size(len(todo), threads)
        reserved = tuple(p.name for p in study.parameters)

        def submit(ids):
            items = [(i, points[i], study.overrides(points[i]), point_seed(study.seed, i))
                     for i in ids]
            future = client.submit(run_batch, study.base, study.task, items, reserved,
                                   pure=False, key=f"study-{study.name}-{ids[0]}-{len(ids)}-"
                                   f"{os.urandom(4).hex()}")
            pending[future.key] = ids
            return future

        pending = {}
        log(f"{len(todo)} points in batches of {size} on {threads} worker threads")
        bar = tqdm(total=len(points), initial=len(points) - len(todo), unit="pt",
                   desc=study.name, disable=not progress, smoothing=0.05, dynamic_ncols=True)
        failed = 0
        with bar:
            queue = as_completed([submit(ids) for ids in batches(todo, int(size))])
            for future in queue:
                ids = pending.pop(future.key)
                if future.status == "finished":
                    rows = future.result()
                elif len(ids) > 1:       # isolate the point that broke the batch
                    for i in ids:
                        queue.add(submit([i]))
                    continue
                else:
                    rows = [_infrastructure_error(ids[0], points[ids[0]], point_seed(study.seed, ids[0]),
                                                 future)]
                future.release()
                store.write(rows)
                failed += sum(row["status"] != "ok" for row in rows)
                bar.set_postfix(failed=failed, refresh=False)
                bar.update(len(rows))
        return threads
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _connect(study, scheduler, workers, threads_per_worker, processes, log):
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout=30)
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"cannot reach the Dask scheduler at {scheduler}: {exc}", study.path,
                              None, None, "start one with `dask scheduler` (and `dask worker "
                              "ADDRESS`), or leave out --scheduler for a local cluster.") from None
        try:
            client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
        except TimeoutError:
            client.close()
            raise ConfigError(f"no Dask worker joined the scheduler at {scheduler} within "
                              f"{WORKER_TIMEOUT:.0f} s.", study.path, None, None,
                              f"start workers with `dask worker {scheduler}`.") from None
        log(f"connected to {scheduler}")
        return client, None
    n = workers or study.execution.get("workers") or os.cpu_count() or 1
    threads = threads_per_worker or study.execution.get("threads_per_worker") or 1
    cluster = LocalCluster(n_workers=int(n), threads_per_worker=int(threads), processes=processes,
                           dashboard_address=_dashboard(),
                           **({"host": "127.0.0.1"} if processes else {}))
    client = Client(cluster)
    log(f"local cluster: {n} workers as {'processes' if processes else 'threads'}"
        + (f", dashboard {client.dashboard_link}" if _dashboard() else ""))
    return client, cluster


def _dashboard():
    """':0' (any free port) when the dashboard's dependency bokeh is installed, else None."""
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return None
    return ":0"


def _infrastructure_error(point_id, point, seed, future) -> dict:
    exc = future.exception()
    return {"point_id": point_id, **point, "status": "error",
            "error": f"{type(exc).__name__}: {exc}", "traceback": None, "seed": seed,
            "started": None, "duration_s": None, "worker": None}
