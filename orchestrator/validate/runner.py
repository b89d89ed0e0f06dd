"""Run the checks of the named components and print them as a table (``telecosim validate``).

:func:`run_validation` builds what is missing or outdated, then runs every generic check of
:mod:`orchestrator.validate.fmi` and the component's behaviour checks of
:mod:`orchestrator.validate.behaviour`, turning any exception into a failed row: a broken FMU
is reported, never a traceback.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from .behaviour import behaviour_checks
from .fmi import (NEEDS_A_DEVICE, Outcome, check_bad_parameters, check_fmpy_validation, check_fmu_state,
                  check_reset, check_standalone, check_two_instances, check_zero_step)

def _generic_checks(name, path):
    if name in NEEDS_A_DEVICE:  # no point without its device: its behaviour check runs one
        return [("fmpy validation", lambda: check_fmpy_validation(path)),
                ("FMU state", lambda: check_fmu_state(path)),
                ("bad parameters", lambda: check_bad_parameters(path))]
    return [("fmpy validation", lambda: check_fmpy_validation(path)),
            ("standalone simulation", lambda: check_standalone(path)),
            ("two instances", lambda: check_two_instances(path)),
            ("fmi2Reset", lambda: check_reset(path)),
            ("zero step", lambda: check_zero_step(path)),
            ("FMU state", lambda: check_fmu_state(path)),
            ("bad parameters", lambda: check_bad_parameters(path))]


@dataclass
class Row:
    component: str
    check: str
    passed: bool
    detail: str


def _run(component: str, label: str, thunk) -> Row:
    cwd = os.getcwd()
    try:
        outcome = thunk()
    except Exception as exc:  # a broken FMU is a failed row, never a traceback
        return Row(component, label, False, f"{type(exc).__name__}: {exc}")
    finally:
        os.chdir(cwd)
    return Row(component, label, bool(outcome.passed), outcome.detail)


def run_validation(names: list[str] | None = None, build: bool = True, progress=None) -> list[Row]:
    """Build (incrementally) and check the named components (all by default).

    Parameters
    ----------
    names : list of str, optional
        Component names; all components by default.
    build : bool
        Build missing or outdated FMUs first; a build failure is a failed row.
    progress : callable, optional
        Called with each :class:`Row` as soon as it is known.
    """
    from ..build import build_component, fmu_path
    from ..spec import component_names

    names = list(names) if names else component_names()
    rows, fmus = [], {}
    emit = progress or (lambda row: None)
    for name in names:
        if build:
            row = _run(name, "build", lambda: Outcome(True, str(build_component(name).fmu)))
            if not row.passed:
                rows.append(row)
                emit(row)
                continue
        path = fmu_path(name)
        if not Path(path).is_file():
            row = Row(name, "build", False, f"{path} does not exist: run telecosim build")
            rows.append(row)
            emit(row)
            continue
        fmus[name] = str(path)
    for name in (n for n in names if n in fmus):
        for label, thunk in _generic_checks(name, fmus[name]) + behaviour_checks(name, fmus):
            row = _run(name, label, thunk)
            rows.append(row)
            emit(row)
    return rows


def format_row(row: Row, width: int = 18) -> str:
    return f"{row.component:{width}s} {row.check:30s} {'PASS' if row.passed else 'FAIL':5s} {row.detail}"
