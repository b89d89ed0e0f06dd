"""The list-valued outputs of the built-in task kinds (:mod:`orchestrator.study.kinds`), so that
a plot of one is checked when the study is read: a list is plotted by an element
(``Zh_abs[2]``, :mod:`orchestrator.study.expressions`), never whole.
"""

from __future__ import annotations

from fnmatch import fnmatchcase

#: Per kind, the list-valued outputs (``*``: any class and bounds tag) and how many indexes
#: reach a number (``B_symmetric_signed[0][1]``, ``Zh_abs[2]``); their other outputs are numbers.
LIST_OUTPUTS = {"optimize": {"B_*": 2}, "evaluate_cost": {"M": 2},
                "cosim": {"Zh_w": 1, "Zh_abs": 1, "Zh_phase_deg": 1}}


def indexes_to_a_number(kind, name: str) -> int | None:
    """How many indexes reach a number in output ``name`` of a built-in ``kind`` (0: a number,
    or a parameter of the study); None for a ``python`` task, whose outputs are known only
    once computed."""
    if kind not in LIST_OUTPUTS:
        return None
    return next((depth for pattern, depth in LIST_OUTPUTS[kind].items()
                 if fnmatchcase(name, pattern)), 0)
