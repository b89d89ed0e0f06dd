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

import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..config import ConfigError
from . import cluster, kinds
from .definition import DEFAULT_OUT, Study, point_seed
from .store import STORE_NAME, Store, store_exists
from .tasks import run_batch

#: Automatic batch size: each batch should take about this long on a worker (seconds): long
#: enough that Dask's per-task overhead (about 1 ms) is negligible, short enough that rows reach
#: the store and the progress bar every few seconds and no worker idles long at the end.
TARGET_BATCH_S = 2.0
#: Largest automatic batch (points), for very cheap points.
MAX_BATCH = 1000
#: Batches kept in flight per worker thread: one running, one queued (no idle gap between them).
IN_FLIGHT_PER_THREAD = 2
#: Point durations the automatic size is estimated from (the most recent ones; median).
DURATION_WINDOW = 200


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


@dataclass(frozen=True)
class Execution:
    """Where and how a study's points are computed: the cluster and batching options of
    :func:`run_study`. None leaves a value to the study's ``[execution]`` (:meth:`merged`).

    Attributes
    ----------
    scheduler : str or None
        Address of a running Dask scheduler; None: a local cluster.
    tls : orchestrator.study.cluster.Tls or None
        The client's credentials for a ``tls://`` scheduler.
    dashboard : str
        ``HOST:PORT`` of the local cluster's dashboard.
    workers, threads_per_worker : int or None
        The local cluster's size.
    processes : bool
        Local workers as processes or threads of this process.
    batch_size : int or None
        Points per Dask task (None: automatic, :class:`Batcher`).
    """

    scheduler: str | None = None
    tls: cluster.Tls | None = None
    dashboard: str = cluster.LOCAL_DASHBOARD
    workers: int | None = None
    threads_per_worker: int | None = None
    processes: bool = True
    batch_size: int | None = None

    def merged(self, table: dict) -> "Execution":
        """These options over the study's ``[execution]`` ``table``, with the defaults of a
        local cluster: one worker per core, one thread each (a batch size stays None:
        automatic)."""
        fixed = self.batch_size or table.get("batch_size")
        return replace(self, workers=self.workers or table.get("workers") or cluster.cores(),
                       threads_per_worker=self.threads_per_worker or table.get("threads_per_worker") or 1,
                       batch_size=int(fixed) if fixed else None)


def output_dir(study: Study, out=None) -> Path:
    """The study's output directory: ``out``, else ``[output] dir``, else ``out/studies/NAME``."""
    return Path(out or study.output.get("dir") or DEFAULT_OUT / study.name)


def run_study(study: Study, out=None, *, scheduler: str | None = None,
              tls: cluster.Tls | None = None, dashboard: str = cluster.LOCAL_DASHBOARD,
              workers: int | None = None, threads_per_worker: int | None = None,
              processes: bool = True,
              resume: bool = False, retry_failed: bool = False, batch_size: int | None = None,
              progress: bool = True, plots: bool = True, log=None) -> StudyRun:
    """Compute every point of ``study`` not yet stored, then draw its plots.

    The cluster and batching options (``scheduler`` .. ``batch_size``) are one
    :class:`Execution`, merged with the study's ``[execution]`` (:meth:`Execution.merged`).

    Parameters
    ----------
    study : Study
        From :func:`orchestrator.study.load_study`.
    out : path, optional
        Output directory (see :func:`output_dir`); the store is ``out/results.sqlite``.
    scheduler : str, optional
        Address of a running Dask scheduler (e.g. ``tcp://127.0.0.1:8786``); default: start a
        :class:`distributed.LocalCluster`.
    tls : orchestrator.study.cluster.Tls, optional
        The client's credentials for a ``tls://`` scheduler (default: Dask's configuration).
    dashboard : str
        ``HOST:PORT`` of the local cluster's dashboard (default: 127.0.0.1, any free port).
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
        study, a scheduler that cannot be reached, or TLS credentials missing or unreadable.
    KeyboardInterrupt
        Passed on after the cluster is shut down; finished points stay stored.
    """
    log = log or (lambda message: None)
    execution = Execution(scheduler, tls, dashboard, workers, threads_per_worker, processes,
                          batch_size).merged(study.execution)
    kinds.check(study)
    if plots:
        from .plots import check

        check(study)
    out = output_dir(study, out)
    path = out / STORE_NAME
    lock = _lock(study, out)
    try:
        created = not (resume and store_exists(path))
        store = Store.create(path, study) if created else Store.open(path, study)
    except BaseException:
        lock.close()
        raise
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
            result.workers = _compute(study, store, points, todo, execution, progress, log)
            result.wall_s = time.perf_counter() - start
            result.computed = len(todo)
        result.counts = store.counts()
        if plots and study.plots:
            from .plots import make_plots

            result.plots = make_plots(study, store.frame(), out)
        store.close()
    except BaseException:
        # a new store that received nothing (e.g. the scheduler was unreachable) is removed,
        # so that the same command can simply be run again
        empty = created and not store.counts()
        store.close()
        if empty:
            path.unlink()
        raise
    finally:
        lock.close()
    return result


#: The lock file next to the store: one run of a study per output directory at a time.
LOCK_NAME = STORE_NAME + ".lock"


def _lock(study: Study, out: Path):
    """Take the output directory's lock (an exclusive ``flock`` on ``OUT/results.sqlite.lock``,
    released when the returned file is closed or the process ends, however it ends). The lock
    file is opened without following a symbolic link (``O_NOFOLLOW``) and must be a regular
    file: a link planted there is refused, its target untouched.

    Raises
    ------
    ConfigError
        When another process holds it (e.g. a second ``study --resume`` on the same ``--out``,
        which would compute the same points and fail to store them twice), or the lock's name
        is a symbolic link or not a regular file.
    """
    import fcntl
    import stat

    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        what = "is a symbolic link" if path.is_symlink() else f"cannot be opened ({exc.strerror})"
        raise ConfigError(f"the study's lock file {path} {what}.", study.path, None, None,
                          f"remove {path} (telecosim creates it), or use another --out.") from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise ConfigError(f"the study's lock file {path} is not a regular file.", study.path, None,
                          None, f"remove {path} (telecosim creates it), or use another --out.")
    handle = os.fdopen(fd, "r+")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.seek(0)
        holder = handle.read().strip() or "another process"
        handle.close()
        raise ConfigError(f"another `telecosim study` ({holder}) is running on {out}: two runs "
                          "would compute the same points and store them twice.", study.path, None,
                          None, "wait for it to finish (then --resume), or use another --out.") from None
    handle.seek(0)
    handle.truncate()
    handle.write(f"pid {os.getpid()}")
    handle.flush()
    return handle


class Batcher:
    """Cuts the points to compute into batches, in order.

    With a fixed ``size`` every batch has that many points. Otherwise the first batches hold one
    point each, and later ones ``TARGET_BATCH_S / median point duration`` (within
    ``1 .. MAX_BATCH``), from the durations measured so far, so that the batching adapts to
    studies whose points take microseconds or minutes alike.
    """

    def __init__(self, todo: list, size: int | None = None):
        from collections import deque

        self.todo, self.position, self.fixed = todo, 0, size
        self.durations = deque(maxlen=DURATION_WINDOW)

    def record(self, rows: list) -> None:
        """Learn from finished rows (their ``duration_s``)."""
        self.durations.extend(r["duration_s"] for r in rows if r.get("duration_s") is not None)

    def size(self) -> int:
        """Points in the next batch."""
        if self.fixed:
            return self.fixed
        if not self.durations:
            return 1
        median = float(np.median(self.durations))
        return int(min(MAX_BATCH, max(1, TARGET_BATCH_S // max(median, 1e-9))))

    def next(self) -> list:
        """The ids of the next batch (empty when all are handed out)."""
        ids = self.todo[self.position:self.position + self.size()]
        self.position += len(ids)
        return ids


def _compute(study, store, points, todo, execution: Execution, progress: bool, log) -> int:
    """Compute the points ``todo`` (ids into ``points``) on the cluster of ``execution`` (merged
    with the study's ``[execution]``), writing each batch's rows to ``store``; returns the
    worker threads used."""
    from distributed import as_completed
    from tqdm import tqdm

    client, local = _connect(execution, study.path, log)
    try:
        threads = sum(client.nthreads().values())
        fixed = execution.batch_size
        batcher = Batcher(todo, fixed)
        reserved = tuple(p.name for p in study.parameters)
        pending = {}

        def submit(ids):
            items = [(i, points[i], study.overrides(points[i]), point_seed(study.seed, i))
                     for i in ids]
            future = client.submit(run_batch, study.base, study.task, items, reserved,
                                   pure=False, key=f"study-{study.name}-{ids[0]}-{len(ids)}-"
                                   f"{os.urandom(4).hex()}")
            pending[future.key] = ids
            return future

        def refill(queue):
            window = IN_FLIGHT_PER_THREAD * max(sum(client.nthreads().values()), 1)
            while len(pending) < window:
                ids = batcher.next()
                if not ids:
                    break
                queue.add(submit(ids))

        sizing = f"batches of {fixed}" if fixed else f"batches of about {TARGET_BATCH_S:g} s"
        log(f"{len(todo)} points in {sizing} on {threads} worker threads")
        bar = tqdm(total=len(points), initial=len(points) - len(todo), unit="pt",
                   desc=study.name, disable=not progress, smoothing=0.05, dynamic_ncols=True)
        failed = 0
        with bar:
            queue = as_completed()
            refill(queue)
            for future in queue:
                ids = pending.pop(future.key)
                if future.status == "finished":
                    rows = future.result()
                elif len(ids) > 1:       # isolate the point that broke the batch
                    for i in ids:
                        queue.add(submit([i]))
                    continue
                else:
                    rows = [_infrastructure_error(ids[0], points[ids[0]],
                                                  point_seed(study.seed, ids[0]), future)]
                future.release()
                store.write(rows)
                batcher.record(rows)
                refill(queue)
                failed += sum(row["status"] != "ok" for row in rows)
                bar.set_postfix(failed=failed, refresh=False)
                bar.update(len(rows))
        return threads
    finally:
        client.close()
        if local is not None:
            local.close()


def _connect(execution: Execution, where, log):
    """``(client, local cluster or None)``: the scheduler of ``execution`` (errors name
    ``where``), else a new local cluster of its size (:meth:`Execution.merged`)."""
    if execution.scheduler:
        return cluster.connect(execution.scheduler, execution.tls, where, log), None
    return cluster.local_cluster(execution.workers, execution.threads_per_worker,
                                 execution.processes, log, execution.dashboard)


def _infrastructure_error(point_id, point, seed, future) -> dict:
    exc = future.exception()
    return {"point_id": point_id, **point, "status": "error",
            "error": f"{type(exc).__name__}: {exc}", "traceback": None, "seed": seed,
            "started": None, "duration_s": None, "worker": None}
