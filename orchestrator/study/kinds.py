"""The built-in task kinds of a study (``[task] kind``) and their option checks.

Each kind is a task function ``(config, point, seed, options) -> dict`` (see
:mod:`orchestrator.study.tasks`). They call the analysis/optimizer and the co-simulation
through their public APIs only.
"""

from __future__ import annotations

from ..config import ConfigError

KINDS: dict = {}


def check(study) -> None:
    """Validate the ``[task]`` table before any work starts.

    Raises
    ------
    ConfigError
        Naming the study file, line and key of the mistake.
    """
    from .tasks import resolve

    doc = study.document
    try:
        resolve(study.task)
    except (ValueError, ImportError) as exc:
        key = "task.function" if study.task.get("kind") == "python" else "task.kind"
        raise doc.error(f"{exc}.", key, "see docs/studies.md for the task kinds.") from None
    checker = CHECKS.get(study.task["kind"])
    if checker is not None:
        checker(study)


CHECKS: dict = {}
