"""``[checks]`` of a system config and ``telecosim check``: validation runs for CI.

Named assertions in a config (``[checks.NAME]``, of the kinds of
:data:`orchestrator.checks_section.KINDS`, one record each) read what a run and its analysis
produce; ``telecosim check PATH...`` evaluates them, prints a table, writes a JUnit XML report and exits
0 only when every check passed. See docs/ci.md.

Public API::

    from orchestrator.checks import run_checks, write_junit

    report = run_checks(["configs/"], out="out/checks", workers=1)   # Report (runner.py)
    write_junit(report, "out/checks/junit.xml")                       # (junit.py)
    report.exit_code, [r.message for r in report.results]

Modules: :mod:`orchestrator.checks_section` (the section, read and validated with the config
by every command), :mod:`.definition` (what ``check`` validates on top: every point of every
axis, the analysis case), :mod:`.measurement` (what one evaluation gives), :mod:`.evaluate`
(the kinds' measurements, the point and the study task), :mod:`.golden` (reference files and
what made them), :mod:`.junit` (the report), :mod:`.runner` (configs, points, Dask, results).
"""

from ..checks_section import KINDS, Check
from .definition import parse_checks
from .junit import write_junit
from .runner import CheckResult, ConfigReport, Report, discover, run_checks, write_summary

__all__ = ["KINDS", "Check", "CheckResult", "ConfigReport", "Report", "discover", "parse_checks",
           "run_checks", "write_junit", "write_summary"]
