"""Benchmark of the Fig. 7/8 parameter study (a benchmark, not a test: run it by hand).

Side by side in one run, on the same machine one after the other:

1. ``serial``: every ``--serial-every``-th point of the study computed in this process
   (:func:`orchestrator.study.tasks.run_batch`): CPU time per point, the single-process floor.
2. ``dask defaults``: the whole study on a plain :class:`distributed.LocalCluster` of
   ``--workers`` processes, whose nannies start the workers with Dask's
   ``MALLOC_TRIM_THRESHOLD_=65536`` (what telecosim did before its allocator set-up).
3. ``telecosim``: the same on :func:`orchestrator.study.cluster.local_cluster` (the workers'
   allocator set-up of :mod:`orchestrator.study.allocator`), as ``telecosim study`` runs.

For each: points per second (wall time of :func:`orchestrator.study.run_study` on the running
cluster: workers started and imported before the clock starts), the user and system CPU time
the worker processes spent on it (``getrusage`` on every worker before and after), its system
share, and the mean compute per point from the store. ``--rounds R`` repeats 2 and 3
alternately. ``--n-swarm N`` adds the paper's method (the swarm, 10 runs per class and bounds)
on an ``N x N`` sub-grid on the telecosim cluster, extrapolated to 2025 points.

    python benchmarks/bench_study.py [--n 45] [--workers 2] [--rounds 1] [--n-swarm 0] [--json FILE]

Run it with ``PYTHONPATH`` set to another checkout to measure that code the same way (e.g. the
commit before a change).
"""

from __future__ import annotations

import argparse
import json
import re
import resource
import tempfile
import time
from pathlib import Path

from orchestrator.paths import CONFIGS_DIR
from orchestrator.study import load_results, load_study, run_study
from orchestrator.study.definition import point_seed
from orchestrator.study.tasks import run_batch

STUDY = CONFIGS_DIR / "studies" / "fig7_fig8.toml"


def variant(directory: Path, n: int = 45, swarm_runs: int = 0) -> Path:
    """A copy of the shipped study (in ``directory``) with an n x n grid and swarm runs."""
    text = STUDY.read_text()
    text = re.sub(r"(linspace = \[[^,]+, [^,]+, )45\]", rf"\g<1>{n}]", text)
    if swarm_runs:
        text = text.replace('bounds = ["nonneg", "signed"]',
                            f'bounds = ["nonneg", "signed"]\nswarm_runs = {swarm_runs}')
    text = text.replace('base = "../msd.toml"', f'base = "{(CONFIGS_DIR / "msd.toml").as_posix()}"')
    path = directory / f"study_{n}_{swarm_runs}.toml"
    path.write_text(text)
    return path


def _usage() -> tuple[float, float]:
    """User and system CPU seconds of the calling process (run on each worker)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime, usage.ru_stime


def serial(path: Path, every: int) -> dict:
    """Every ``every``-th point in this process: wall and CPU time per point."""
    study = load_study(path)
    points = study.points()
    items = [(i, points[i], study.overrides(points[i]), point_seed(study.seed, i))
             for i in range(0, len(points), every)]
    run_batch(study.base, study.task, items[:1])           # imports and caches warm
    before, start = _usage(), time.perf_counter()
    rows = run_batch(study.base, study.task, items)
    wall, after = time.perf_counter() - start, _usage()
    if any(row["status"] != "ok" for row in rows):
        raise SystemExit("a point failed in the serial run")
    n = len(items)
    return {"points": n, "wall_s": wall, "points_per_s": n / wall,
            "user_s": after[0] - before[0], "system_s": after[1] - before[1],
            "compute_ms": 1e3 * wall / n}


def on_cluster(path: Path, setup: str, workers: int, out: Path) -> dict:
    """The whole study on a local cluster started with ``setup`` (``dask`` or ``telecosim``)."""
    from distributed import Client, LocalCluster

    try:
        from orchestrator.study.cluster import local_cluster
    except ImportError:  # a checkout from before orchestrator/study/cluster.py (PYTHONPATH)
        from orchestrator.study.execute import local_cluster

    if setup == "dask":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=":0")
        client = Client(cluster)
    else:
        client, cluster = local_cluster(workers, 1, True)
    try:
        client.wait_for_workers(workers)
        study = load_study(path)
        first = study.points()[0]
        # one point on every worker first: its imports and caches warm
        client.run(run_batch, study.base, study.task, [(0, first, study.overrides(first), 0)])
        before = client.run(_usage)
        start = time.perf_counter()
        run = run_study(study, out, scheduler=cluster.scheduler_address, progress=False,
                        plots=False)
        wall = time.perf_counter() - start
        after = client.run(_usage)
    finally:
        client.close()
        cluster.close()
    if run.counts.get("ok", 0) != run.n_points:
        raise SystemExit(f"{run.n_points - run.counts.get('ok', 0)} points failed: see {run.store}")
    user = sum(after[w][0] - before[w][0] for w in after)
    system = sum(after[w][1] - before[w][1] for w in after)
    return {"points": run.n_points, "wall_s": wall, "points_per_s": run.n_points / wall,
            "user_s": user, "system_s": system,
            "compute_ms": 1e3 * float(load_results(out).duration_s.mean())}


def row(name: str, r: dict) -> str:
    cpu = r["user_s"] + r["system_s"]
    return (f"| {name} | {r['points']} | {r['wall_s']:.1f} | {r['points_per_s']:.1f} | "
            f"{r['user_s']:.1f} | {r['system_s']:.1f} | {r['system_s'] / cpu:.0%} | "
            f"{1e3 * cpu / r['points']:.1f} | {r['compute_ms']:.1f} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=45, help="grid size n (n x n points; 45: the shipped study)")
    parser.add_argument("--workers", type=int, default=2, help="local worker processes")
    parser.add_argument("--rounds", type=int, default=1, help="alternate rounds of the two clusters")
    parser.add_argument("--serial-every", type=int, default=20, help="every k-th point in-process")
    parser.add_argument("--n-swarm", type=int, default=0, help="sub-grid size for the swarm (0: skip)")
    parser.add_argument("--json", help="write the figures to this file")
    args = parser.parse_args()
    results = {}
    print("| run | points | wall s | points/s | user CPU s | system CPU s | system share | "
          "CPU ms per point | compute ms per point |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        path = variant(tmp, args.n)
        results["serial"] = serial(path, args.serial_every)
        print(row("serial, this process", results["serial"]), flush=True)
        for k in range(args.rounds):
            for setup in ("dask", "telecosim"):
                name = f"{setup}-{k}"
                results[name] = on_cluster(path, setup, args.workers, tmp / name)
                label = "Dask's worker defaults" if setup == "dask" else "telecosim's workers"
                print(row(f"{label}, {args.workers} workers", results[name]), flush=True)
        if args.n_swarm:
            name = "swarm"
            results[name] = on_cluster(variant(tmp, args.n_swarm, swarm_runs=10), "telecosim",
                                       args.workers, tmp / name)
            print(row(f"swarm 10 runs x 4 + certified, {args.workers} workers", results[name]))
            per_point = results[name]["compute_ms"] / 1e3
            print(f"swarm: 2025 points about {2025 * per_point / 60:.0f} min of compute, "
                  f"{2025 * per_point / 60 / args.workers:.0f} min on {args.workers} workers")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
