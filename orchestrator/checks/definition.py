"""The checks of a config as ``telecosim check`` takes them: validated against the system.

Every command checks the ``[checks]`` section as written when it loads a config
(:func:`orchestrator.system.load_system` with :mod:`orchestrator.checks_section`).
``check`` reads it against the system (signals, energies, the Human's excitation, each check's
config at its first point), and on top here: the config at every value of every ``over`` axis,
and the analysis case of the checks that read one.
"""

from __future__ import annotations

from ..checks_section import at_check, point_document, read_checks
from ..config import ConfigError, Document
from ..system import VARIABLE_TABLES, System, load_system


def is_study(doc: Document) -> bool:
    """A study file, not a system config (it has ``[study]`` and no components)."""
    return "study" in doc.data and "components" not in doc.data


def parse_checks(doc: Document, system: System, validate_points: bool = True) -> list:
    """The checks of a validated system config, in the order of the file.

    Parameters
    ----------
    doc : Document
        The config (with its overrides).
    system : System
        ``doc`` validated (:func:`orchestrator.system.load_system`).
    validate_points : bool
        Also validate the config at every point of every check's ``over`` axis: a refused
        assignment is reported at the check.

    Raises
    ------
    ConfigError
        For any mistake, located at the check's key.
    """
    checks = read_checks(doc, VARIABLE_TABLES, system, load_system)
    for check in checks:
        first = point_document(doc, check.assignments,
                               check.axis.assignments(check.axis.values[0]) if check.axis else {})
        if "case" in check.reads:
            _analysis_case(doc, check.key, first)
        if validate_points and check.axis is not None:
            for value in check.axis.values[1:]:
                try:
                    load_system(point_document(doc, check.assignments, check.axis.assignments(value)))
                except ConfigError as exc:
                    raise at_check(doc, check.key, "over", exc, value) from None
    return checks


def _analysis_case(doc: Document, key: str, at: Document) -> None:
    """The checks that read the analysis case (``cost``, ``transparency`` from eq. 7: their
    :attr:`~orchestrator.checks_section.Kind.reads`) need one: the config's refusal is
    reported at the check, before any work."""
    from ..case import load_case

    try:
        load_case(at)
    except ConfigError as exc:
        raise doc.error(f"reads the analysis case of the config, which refuses it: {exc.message}",
                        key, exc.fix or "remove the check.") from None
