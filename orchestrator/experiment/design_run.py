"""A run of designs: the skeleton ``telecosim experiment`` and ``telecosim compare`` share.

::

    run = DesignRun(doc, out, systems, count, progress=progress)  # the folder checked, FMUs built
    results = run.each(designs, run_design, label=name_of)         # under one progress bar
    run.write(report, [("report", report_module.write)])           # each output timed; total

The seconds of every part go to one :class:`~orchestrator.timing.Stopwatch`
(:attr:`DesignRun.watch`, the report's ``timings``); a design's own stages are its own
(``DesignResult.timings``).
"""

from __future__ import annotations

import sys

from ..simulation import build_shipped
from ..timing import Stopwatch


class DesignRun:
    """One run of designs, from the output folder to the files written.

    Opening it checks the output folder (before any work: a bad one costs no simulation) and
    builds (where their sources changed) the shipped FMUs of ``systems`` and of ``also``: the
    designs' co-simulations run with ``build=False``.

    Parameters
    ----------
    doc : orchestrator.config.Document
        The config (its ``[output] dir``).
    out : str or Path, optional
        The output folder (:meth:`~orchestrator.config.Document.output_dir`).
    systems : iterable of System
        The loops the designs are applied to.
    count : int
        How many designs will run (the progress bar's length).
    progress : bool, optional
        The progress bar (default: when stderr is a terminal).
    also : iterable of str
        Shipped components a design puts in itself (compare's ``tdpa``: the TdpaChannel).
    timings : dict, optional
        Where the seconds go (the report's ``timings``).

    Attributes
    ----------
    directory : Path
    watch : Stopwatch
        Started when the run is.
    """

    def __init__(self, doc, out, systems, count: int, *, progress: bool | None = None, also=(),
                 timings: dict | None = None):
        from tqdm import tqdm

        self.watch = Stopwatch(timings)
        self.directory = doc.output_dir(out)
        build_shipped(*systems, also=also)
        self._bar = tqdm(total=count, unit="design",
                         disable=not (sys.stderr.isatty() if progress is None else progress))

    def each(self, designs, run, label=str) -> list:
        """``[run(design) for design in designs]``, each design's ``label(design)`` on the
        progress bar while it runs."""
        results = []
        for design in designs:
            self._bar.set_postfix_str(label(design))
            results.append(run(design))
            self._bar.update()
        return results

    def write(self, report, outputs) -> None:
        """Close the progress bar, write ``outputs`` in order and time the whole run.

        Parameters
        ----------
        report : object
            The run's report, with a list ``files``.
        outputs : list of (str, callable)
            ``(stage, write)``: ``write(directory, report) -> list of Path``, the files added
            to ``report.files`` and the seconds to the stage.
        """
        self._bar.close()
        for stage, write in outputs:
            with self.watch(stage):
                report.files += write(self.directory, report)
        self.watch.lap("total")
