"""The choice of master: which of the two that run a co-simulation plan (the compiled master,
:mod:`orchestrator.engine`, and the Python reference master, :mod:`orchestrator.master`) a
command uses, by the name ``--engine`` gives (the one list every command uses)."""

from __future__ import annotations

from .config import ConfigError

#: ``auto``: the compiled master when it is available, else the Python reference master.
ENGINES = ("auto", "compiled", "python")


def engine_runner(engine: str = "auto", realtime: bool = False):
    """The ``run(plan, progress) -> Trace`` function of an engine, and its name.

    ``auto`` takes the compiled master (:mod:`orchestrator.engine`) when it imports and
    reports itself available, else the Python reference master. ``realtime``: a paced run
    (``run(plan, progress, pacing=...)``), which only the compiled master does.
    """
    from . import master

    if engine not in ENGINES:
        raise ConfigError(f"unknown engine {engine!r}.", "--engine", fix=f"use one of {', '.join(ENGINES)}.")
    if engine == "python" and realtime:
        raise ConfigError("the Python reference master does not pace a run to the wall clock (it runs "
                          "the shipped eye loop at 0.8 to 5 x real time at 1 kHz, as the machine's "
                          "load goes: it cannot be relied on to keep 1 kHz; docs/performance.md).",
                          "--realtime", fix="use --engine compiled (or auto) with --realtime.")
    if engine == "python":
        return master.run, "python"
    try:
        from . import engine as compiled

        available = compiled.available()
    except ImportError as exc:
        compiled, available, why = None, False, str(exc)
    else:
        why = "orchestrator.engine.available() is False"
    if available:
        return compiled.run, "compiled"
    if engine == "compiled" or realtime:
        raise ConfigError(f"the compiled master is not available ({why}).", "--engine",
                          fix="build the engine (see docs/performance.md)"
                          + (" (--realtime needs it)." if realtime else ", or use --engine python."))
    return master.run, "python"
