"""Seconds per stage of a piece of work: one stopwatch instead of ``perf_counter`` pairs.

::

    watch = Stopwatch()
    with watch("apply"):
        ...                     # watch.seconds["apply"]: the block's seconds
    watch.lap("setup")          # watch.seconds["setup"]: seconds since the watch started
"""

from __future__ import annotations

from time import perf_counter
from contextlib import contextmanager


class Stopwatch:
    """Wall-clock seconds per stage, in the order the stages end.

    Parameters
    ----------
    seconds : dict, optional
        Where the seconds go (a record's ``timings``); a new dict by default.
    """

    def __init__(self, seconds: dict | None = None):
        self.seconds = {} if seconds is None else seconds
        self.started = perf_counter()

    @contextmanager
    def __call__(self, stage: str):
        """Time the block as ``stage`` (added to what the stage has: a stage may run in parts).
        A block that raises records nothing: its work is not done."""
        began = perf_counter()
        yield
        self.seconds[stage] = self.seconds.get(stage, 0.0) + perf_counter() - began

    def lap(self, stage: str) -> float:
        """``stage`` takes the seconds since the watch started; returns them."""
        self.seconds[stage] = perf_counter() - self.started
        return self.seconds[stage]
