"""What a study computes at every point, and the batch function the Dask workers run.

A task is a function ``task(config, point, seed, options) -> dict`` that takes the point's
system config (the base config with the point's assignments applied, a plain dict as read
from TOML), the point itself ({parameter name: value}), the point's seed and the ``[task]``
table's options, and returns the point's outputs: a flat dict of numbers, strings, or lists
(stored as JSON). Kinds (``[task] kind``):

``optimize``
    The certified optimum of ``B`` per class and bound variant (:mod:`orchestrator.optimization`);
    see :func:`orchestrator.study.kinds.optimize`.
``evaluate_cost``
    The cost ``J`` of a given ``M`` (or the config's own ``B``).
``cosim``
    A co-simulation of the point's config reduced to metrics.
``python``
    Any importable function with the task signature: ``function = "package.module:name"``
    (it must be importable on every worker).

A task that raises fails its point only: :func:`run_batch` records the error and goes on.
"""

from __future__ import annotations

import time
import traceback

from . import kinds
from .definition import apply_point
from .store import FIXED_COLUMNS

#: Longest traceback kept per failed point (characters, from the end).
TRACEBACK_CHARS = 4000


def options(task: dict) -> dict:
    """The options a task function receives: the ``[task]`` table without ``kind``/``function``."""
    return {k: v for k, v in task.items() if k not in ("kind", "function")}


def run_batch(base: dict, task: dict, items: list, reserved: tuple = ()) -> list:
    """Compute a batch of points; never raises for a failing point.

    Parameters
    ----------
    base : dict
        The base system config data.
    task : dict
        The ``[task]`` table.
    items : list of (int, dict, dict, int)
        ``(point_id, point, assignments, seed)`` per point.
    reserved : tuple of str
        Column names a task output must not use (the parameters' names).

    Returns
    -------
    list of dict
        One store row per point: the fixed columns, the point's parameters and its outputs.
    """
    worker = _worker_address()
    try:
        function, opts, setup_error = kinds.resolve(task), options(task), None
    except Exception as exc:  # every point of the batch fails with the same message
        function, opts, setup_error = None, None, exc
    rows = []
    for point_id, point, assignments, seed in items:
        row = {"point_id": point_id, **point, "seed": seed, "worker": worker,
               "started": time.time(), "error": None, "traceback": None}
        start = time.perf_counter()
        try:
            if setup_error is not None:
                raise setup_error
            outputs = function(apply_point(base, assignments), dict(point), seed, opts)
            _check_outputs(outputs, reserved)
            row.update(outputs)
            row["status"] = "ok"
        except Exception as exc:
            row["status"] = "error"
            row["error"] = f"{type(exc).__name__}: {exc}"
            row["traceback"] = traceback.format_exc()[-TRACEBACK_CHARS:]
        row["duration_s"] = time.perf_counter() - start
        rows.append(row)
    return rows


def _check_outputs(outputs, reserved):
    if not isinstance(outputs, dict):
        raise TypeError(f"a task must return a dict of outputs, got {type(outputs).__name__}")
    clash = set(outputs) & (set(FIXED_COLUMNS) | set(reserved))
    if clash:
        raise ValueError(f"task outputs {sorted(clash)} clash with store columns")
    bad = [k for k in outputs if not (isinstance(k, str) and k.isidentifier())]
    if bad:
        raise ValueError(f"task output names must be identifiers, got {bad}")


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return "local"
