"""Designs and baselines side by side, on the same cost, in the same loops: ``telecosim compare``.

Public API::

    from orchestrator.compare import load_comparison, run_comparison

    comparison = load_comparison("configs/compare.toml")
    report = run_comparison(comparison, "out/compare")      # writes the files
    [[d.frequency["J"] for d in loop.designs] for loop in report.loops]

Per loop (an environment with its device, hand, delays and ``[grid]``) and design (the eq. (4)
optima of diagonal and symmetric ``B``, the certified family's optimum, wave variables with the
``J``-optimal and with the config's ``b``, TDPA on the latter, direct force reflection): ``J``,
the static stiffness felt, the first peak of ``|Z_h|``, the stability at the config's step and
over a sweep of delays, the IF-OFP certificate for any constant delay, disturbance rejection,
and the passivity observer's minimum with and without jitter.

Modules, one concern each: :mod:`.definition` (the ``[compare]`` table, its loops and designs),
:mod:`.measures` (each measure, from the module that owns it), :mod:`.run` (every design in every
loop, timed per stage, as a run of :mod:`orchestrator.experiment.design_run`), :mod:`.report` (``compare.json``, ``compare.md``), :mod:`.plots`
(``bode_<loop>.png``). The designs are applied by the recipes of
:mod:`orchestrator.experiment.designs`. The command is ``telecosim compare``
(:mod:`orchestrator.cli.compare`); the shipped comparison, ``configs/compare.toml``, and what it
shows are in docs/reproduction.md ("Beyond the paper: the designs side by side").
"""

from .definition import DESIGNS, Comparison, Loop, load_comparison
from .run import DesignResult, LoopResult, Report, run_comparison

__all__ = ["DESIGNS", "Comparison", "DesignResult", "Loop", "LoopResult", "Report", "load_comparison",
           "run_comparison"]
