"""The ``[checks]`` section of a system config: named assertions, read and validated in one place.

:func:`orchestrator.system.load_system` reads it (:func:`read_checks`), so that every
command that loads a config (``run``, ``analyze``, ``export-ssp``, ...) refuses a mistake in it
with the error ``telecosim check`` gives; :func:`orchestrator.checks.parse_checks` adds what
only ``check`` needs (every point of every ``over`` axis, the analysis case).

Each check is a table ``[checks.NAME]`` (``NAME``: letters, digits, ``_`` and ``-``; it names
the JUnit test case). ``kind`` says what it asserts; it may be left out when the name is itself
a kind (``[checks.passive]``). A kind is one :class:`Kind` record of :data:`KINDS` (its keys,
the parser of its options, its limit as printed, what it reads of its point, the signals its
co-simulation records, and its measurement); docs/ci.md has the full reference of their keys.
Every kind may have ``set`` (``DOTTED.PATH=VALUE`` strings, applied for this check only) and
``over`` (one axis: ``path`` or ``paths`` with ``values``, ``linspace`` or ``logspace``; the check
must hold at every value). A misspelt kind, key, signal, energy or path, a value of the wrong
type and an assignment the config refuses are :class:`~orchestrator.config.ConfigError` naming
the file, line and key, raised before anything runs.

Without a system (``system=None``, as :func:`orchestrator.system.load_system` reads
it) the section is checked as written: names, kinds, keys, and each value's type, choice and
range. What depends on the system the config (and its overrides) make, a signal's name, the
channel of a ``passive`` check, the Human that excites a ``transparency`` check, a time inside the
run, a check's config at its points, is ``check``'s to validate: a ``--set`` that changes the
loop (``components.human.profile="step"``) does not make the config unusable for ``run``.

This module is of the co-simulation layer and imports no :mod:`orchestrator.system` (which
imports it): the system and a function validating a point's document are passed in.
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .config import ConfigError, Document, apply_overrides, set_path
from .results import channel_group, energy_signals, power_ports

#: Keys every check may have.
COMMON_KEYS = ("kind", "set", "over")
OVER_KEYS = ("name", "path", "paths", "values", "linspace", "logspace")
MEASURES = ("peak", "rms", "final")
STABLE_METHODS = ("auto", "sampled", "run")
SOURCES = ("cosim", "eq7")
GOLDEN_SUFFIXES = (".csv", ".parquet")
#: The study store's own columns: an axis may not be called like them.
RESERVED_AXIS_NAMES = ("point_id", "status", "error", "traceback", "seed", "started",
                       "duration_s", "worker", "checks")
NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")
#: The most points an axis may have (each is a sampled loop, an analysis or a run) and a band
#: of eq. (7) may have: more is refused before any work (issue 11: nothing unbounded).
MAX_AXIS_POINTS = 1000
MAX_BAND_POINTS = 100_000


@dataclass(frozen=True)
class Axis:
    """The ``over`` of a check: every path takes each value in turn."""

    name: str
    paths: tuple
    values: tuple
    log: bool = False

    def assignments(self, value) -> dict:
        return {path: value for path in self.paths}

    def describe(self, value) -> str:
        return f"{self.name} = {value:.6g}" if isinstance(value, float) else f"{self.name} = {value}"


@dataclass(frozen=True)
class Check:
    """One validated check.

    Attributes
    ----------
    name, kind : str
    options : dict
        The kind's keys, validated, with their defaults filled in.
    assignments : tuple of str
        The check's ``set`` (``DOTTED.PATH=VALUE``).
    axis : Axis or None
        The check's ``over``.
    """

    name: str
    kind: str
    options: dict
    assignments: tuple = ()
    axis: Axis | None = None

    @property
    def key(self) -> str:
        return f"checks.{self.name}"

    @property
    def reads(self) -> tuple:
        """What it reads of its point (:attr:`Kind.reads`)."""
        return KINDS[self.kind].reads(self.options)

    @property
    def cosim(self) -> bool:
        """Whether it reads a co-simulation of its point (``stable`` may need one: a long
        run of its own when the loop is not linear)."""
        return "run" in self.reads

    def limit_text(self) -> str:
        """The limit, as the report prints it."""
        return KINDS[self.kind].limit(self.options)

    def signals(self, system) -> list:
        """The ``(instance, variable)`` signals its co-simulation must record."""
        names = KINDS[self.kind].signals(self.options, system)
        return [tuple(n.split(".", 1)) for n in names if not n.startswith("E:")]


def _nothing(*args) -> tuple:
    return ()


@dataclass(frozen=True)
class Kind:
    """One kind of check, whole: :func:`read_checks`, :class:`Check` and
    :mod:`orchestrator.checks` read everything about a kind from its record in :data:`KINDS`.

    Attributes
    ----------
    name : str
        As ``kind = "..."`` names it.
    keys : tuple of str
        Its keys besides :data:`COMMON_KEYS`.
    options : callable
        ``options(doc, key, body, system) -> dict``: the keys of ``body`` validated, with their
        defaults filled in (``system`` None: the section as written, the module docstring).
    limit : callable
        ``limit(options) -> str``: the limit, as the report prints it.
    measure : str
        ``"module:function"`` of its measurement, ``function(check, point) -> dict``
        (:mod:`orchestrator.checks.measurement`). It is named, not imported: it lives in
        :mod:`orchestrator.checks` (it co-simulates, identifies, reads references), an
        application layer this module may not import (``tests/test_layers.py``).
    reads : callable
        ``reads(options) -> tuple``: what it reads of its point, of ``"run"`` (the point's
        co-simulation, which records its signals), ``"loop"`` (the sampled loop) and ``"case"``
        (the analysis case, which ``check`` validates before any work).
    signals : callable
        ``signals(options, system) -> list of str``: the signals (``instance.variable``; energies
        ``E:...`` are always recorded) the point's co-simulation must record for it.
    """

    name: str
    keys: tuple
    options: Callable
    limit: Callable
    measure: str
    reads: Callable = _nothing
    signals: Callable = _nothing


# ---------------------------------------------------------------- reading the section

def read_checks(doc: Document, tables: dict, system=None, validated=None) -> list:
    """The checks of a config, in the order of the file; with ``system``, each validated at its
    first point.

    Parameters
    ----------
    doc : Document
        The config (with its overrides).
    tables : dict
        Table name -> the keys an ``over`` path may name there (``simulation``, ``grid``, ...).
    system : orchestrator.system.System, optional
        ``doc`` validated; None: the section as written only (the module docstring).
    validated : callable, optional
        With ``system``: ``validated(point_doc) -> System``, a point's document
        (:func:`point_document`) validated as a system config.
    tables : dict

    Raises
    ------
    ConfigError
        For any mistake, located at the check's key.
    """
    table = doc.table("checks")
    checks = []
    for name, body in table.items():
        key = f"checks.{name}"
        if not NAME_RE.match(name):
            raise doc.error(f"check name {name!r} is not a plain name.", key,
                            "use letters, digits, '_' and '-' (it names the JUnit test case).")
        if not isinstance(body, dict):
            raise doc.error("must be a table.", key, f"write [checks.{name}] with kind = \"stable\" "
                            f"(one of {', '.join(KINDS)}).")
        kind = body.get("kind", name if name in KINDS else None)
        if kind is None:
            raise doc.error("has no kind.", key, f"add kind = one of {', '.join(KINDS)} "
                            "(or name the check after its kind).")
        if not isinstance(kind, str) or kind not in KINDS:
            raise doc.error(f"unknown kind {kind!r}.", f"{key}.kind", f"use one of {', '.join(KINDS)}.")
        doc.check_keys(key, body, COMMON_KEYS + KINDS[kind].keys)
        assignments = _assignments(doc, key, body.get("set", []))
        axis = _axis(doc, key, body["over"]) if "over" in body else None
        for path in axis.paths if axis else ():
            _check_path(doc, f"{key}.over", system, path, tables)
        if axis is not None and kind == "golden":
            raise doc.error("a golden check compares one run with its reference: it cannot have "
                            "an over axis.", f"{key}.over", "remove over (add one golden check per "
                            "value, each with its own file and set).")
        first = point_document(doc, assignments, axis.assignments(axis.values[0]) if axis else {})
        try:
            at = validated(first) if system is not None and (assignments or axis) else system
        except ConfigError as exc:
            raise at_check(doc, key, "set" if not axis else "over", exc) from None
        checks.append(Check(name, kind, KINDS[kind].options(doc, key, body, at), assignments, axis))
    return checks


def _check_path(doc: Document, key: str, system, path: str, tables: dict) -> None:
    """An ``over`` path must name what the config can set: a parameter or input (or the fmu)
    of an instance, or a key of ``tables`` (``[simulation]``, the analysis tables)."""
    parts = path.split(".")
    if parts[0] == "components" and system is None:
        if len(parts) != 3:
            raise doc.error(f"{path!r} names no instance variable (components.INSTANCE.NAME).", key,
                            "use components.INSTANCE.PARAMETER.")
        return
    if parts[0] == "components":
        comp = system.components.get(parts[1]) if len(parts) == 3 else None
        if comp is None:
            raise doc.error(f"{path!r} names no instance variable (components.INSTANCE.NAME).", key,
                            f"use an instance of the config: {', '.join(system.components)}.")
        settable = ["fmu"] + [p.name for p in comp.interface.ports.values()
                              if p.causality in ("parameter", "input")]
        if parts[2] not in settable:
            raise doc.error(f"{path!r}: {comp.interface.model} (instance {comp.name!r}) has no "
                            f"parameter or input {parts[2]!r}.", key, f"use one of {', '.join(settable)}.")
        return
    if len(parts) != 2 or parts[0] not in tables or parts[1] not in tables[parts[0]]:
        choices = ", ".join(f"{t}.{k}" for t, keys in tables.items() for k in keys)
        raise doc.error(f"{path!r} is not a key the config can vary.", key,
                        f"use components.INSTANCE.PARAMETER or one of {choices}.")


def point_document(doc: Document, assignments=(), values: dict | None = None) -> Document:
    """``doc`` with a check's ``set`` (strings) and an axis' ``values`` (dotted path ->
    value) applied to a copy, without its ``[checks]`` (a point is a run, not a config to
    check: validating it does not read the checks again); the assigned keys count as
    overridden (no line numbers)."""
    data = {key: copy.deepcopy(value) for key, value in doc.data.items() if key != "checks"}
    overridden = set(doc.overridden) | apply_overrides(data, assignments, doc.path)
    for path, value in (values or {}).items():
        set_path(data, path, value.item() if isinstance(value, np.generic) else value, doc.path)
        overridden.add(path)
    return Document(data=data, path=doc.path, text=doc.text, overridden=overridden)


def at_check(doc, key, part, exc: ConfigError, value=None) -> ConfigError:
    """An error of the config at a check's point, reported at the check."""
    at = f" = {value!r}" if value is not None else ""
    where = f" [{exc.key}]" if exc.key else ""
    return doc.error(f"the config with this {part}{at} is refused:{where} {exc.message}",
                     f"{key}.{part}", exc.fix)


def _assignments(doc, key, value) -> tuple:
    if not isinstance(value, list) or not all(isinstance(v, str) and "=" in v for v in value):
        raise doc.error(f"must be a list of DOTTED.PATH=VALUE strings, got {value!r}.", f"{key}.set",
                        'write set = ["simulation.stop=1.0"].')
    for item in value:
        path = item.split("=", 1)[0].strip()
        if path.split(".")[0] in ("checks", "output"):
            raise doc.error(f"{item!r} sets {path}, which is no part of a run.", f"{key}.set",
                            "set simulation, components or analysis keys.")
    return tuple(value)


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and bool(np.isfinite(value))


def _axis(doc, key, over) -> Axis:
    where = f"{key}.over"
    if not isinstance(over, dict):
        raise doc.error("must be a table.", where, 'write over = {paths = ["components.channel.T1", '
                        '"components.channel.T2"], linspace = [0.0, 0.2, 21]}.')
    doc.check_keys(where, over, OVER_KEYS)
    paths = over.get("paths", [over["path"]] if "path" in over else None)
    if ("path" in over) == ("paths" in over) or not isinstance(paths, list) or not paths or not all(
            isinstance(p, str) and p for p in paths):
        raise doc.error("needs path (one dotted key) or paths (a list of them).", where,
                        'add path = "components.channel.T1".')
    for path in paths:
        if path.split(".")[0] in ("checks", "output"):
            raise doc.error(f"{path!r} is no part of a run.", where,
                            "vary simulation, components or analysis keys.")
    given = [k for k in ("values", "linspace", "logspace") if k in over]
    if len(given) != 1:
        raise doc.error(f"give exactly one of values, linspace, logspace, got {given or 'none'}.",
                        where, "add linspace = [start, stop, n].")
    spec, log = over[given[0]], given[0] == "logspace"
    if given[0] == "values":
        if not isinstance(spec, list) or not spec or len(spec) > MAX_AXIS_POINTS:
            raise doc.error(f"values must be a non-empty list of at most {MAX_AXIS_POINTS}.", where,
                            "write values = [0.0, 0.01].")
        values = tuple(spec)
    else:
        if not (isinstance(spec, list) and len(spec) == 3 and all(_number(v) for v in spec)
                and spec[2] == int(spec[2]) and spec[2] >= 1):
            raise doc.error(f"{given[0]} must be [start, stop, n] with n a positive integer, got "
                            f"{spec!r}.", where, f"write {given[0]} = [0.0, 0.2, 21].")
        if spec[2] > MAX_AXIS_POINTS:
            raise doc.error(f"{given[0]} asks for {int(spec[2])} points, more than the "
                            f"{MAX_AXIS_POINTS} an axis may have (each is a sampled loop or a run).",
                            where, "use fewer points, or split the range over several checks.")
        if log and (spec[0] <= 0 or spec[1] <= 0):
            raise doc.error("logspace needs start, stop > 0.", where, "use linspace to include 0.")
        grid = np.logspace(np.log10(spec[0]), np.log10(spec[1]), int(spec[2])) if log else \
            np.linspace(spec[0], spec[1], int(spec[2]))
        values = tuple(float(v) for v in grid)
    name = over.get("name", paths[0].split(".")[-1])
    if not isinstance(name, str) or not name.isidentifier() or name in RESERVED_AXIS_NAMES:
        if "name" in over:
            raise doc.error(f"name must be an identifier other than {', '.join(RESERVED_AXIS_NAMES)}, "
                            f"got {name!r}.", where, 'write name = "T".')
        name = f"p_{name}" if str(name).isidentifier() else "value"
    return Axis(name, tuple(paths), values, log)


# ---------------------------------------------------------------- the kinds' options

def _choice(doc, key, body, name, choices):
    value = body.get(name, choices[0])
    if value not in choices:
        raise doc.error(f"must be one of {', '.join(map(str, choices))}, got {value!r}.",
                        f"{key}.{name}", f'write {name} = "{choices[0]}".')
    return value


def _signal_names(system, energies: bool = True) -> list:
    names = [f"{c.name}.{p.name}" for c in system.components.values()
             for p in c.interface.ports.values()
             if p.causality in ("input", "output") and p.type == "Real"]
    if energies:
        names += [f"E:{p.name}" for p in power_ports(system)] + (["E:channel"] if _has_channel(system) else [])
    return names


def _has_channel(system) -> bool:
    group = channel_group(system)
    return bool(group) and any((p.receiver in group) != (p.sender in group) for p in power_ports(system))


def _signal(doc, key, system, value, energies=True) -> str:
    if system is None:  # (the section as written: a name)
        if not isinstance(value, str) or not value:
            raise doc.error(f"{value!r} is not a signal of this system.", key,
                            "use instance.variable, a Real input or output"
                            + (", or an energy E:channel, E:<port>." if energies else "."))
        return value
    known = _signal_names(system, energies)
    if not isinstance(value, str) or value not in known:
        shown = [n for n in known if not n.startswith("E:")][:12]
        extra = ", and the energies E:channel, E:<port>" if energies else ""
        raise doc.error(f"{value!r} is not a signal of this system.", key,
                        f"use instance.variable, a Real input or output, e.g. {', '.join(shown)}"
                        f"{extra}.")
    return value


def _stable(doc, key, body, system) -> dict:
    expect = _choice(doc, key, body, "expect", ("stable", "unstable"))
    wrong = ("min_radius", "min_growth") if expect == "stable" else ("max_radius", "max_growth")
    for name in wrong:
        if name in body:
            right = name.replace("min_", "max_") if expect == "stable" else name.replace("max_", "min_")
            raise doc.error(f"{name} is for expect = \"{'unstable' if expect == 'stable' else 'stable'}\".",
                            f"{key}.{name}", f"use {right} (or set expect).")
    out = {"expect": expect, "method": _choice(doc, key, body, "method", STABLE_METHODS),
           "run_for": doc.number(f"{key}.run_for", 60.0, positive=True)}
    if expect == "stable":
        out["max_radius"] = doc.number(f"{key}.max_radius", 1.0, positive=True)
        out["max_growth"] = doc.number(f"{key}.max_growth", 2.0, positive=True)
    else:
        out["min_radius"] = doc.number(f"{key}.min_radius", 1.0, positive=True)
        out["min_growth"] = doc.number(f"{key}.min_growth", 2.0, positive=True)
    if system is not None and out["run_for"] < system.step:
        raise doc.error(f"run_for = {out['run_for']} s is shorter than one step.", f"{key}.run_for",
                        "give a long run (default 60 s).")
    return out


def _passive(doc, key, body, system) -> dict:
    energy = body.get("energy", "channel")
    if system is None:
        energy = _signal(doc, f"{key}.energy", None, energy)
        return {"energy": energy, "tol": doc.number(f"{key}.tol", 1e-9, minimum=0.0)}
    ports = [p.name for p in power_ports(system)]
    if energy == "channel":
        if not _has_channel(system):
            raise doc.error("this system has no channel energy (no DelayChannel or scattering "
                            "instance between two power ports).", f"{key}.energy" if "energy" in body
                            else key, f"give energy = one of its power ports: {', '.join(ports) or 'none'}.")
    elif energy not in ports:
        raise doc.error(f"unknown energy {energy!r}.", f"{key}.energy",
                        f"use \"channel\" or one of the power ports: {', '.join(ports) or 'none'}.")
    return {"energy": energy, "tol": doc.number(f"{key}.tol", 1e-9, minimum=0.0)}


def _frequencies(doc, key, value) -> list:
    if not (isinstance(value, list) and value and all(_number(w) and w > 0 for w in value)):
        raise doc.error(f"must be \"excitation\" or a list of frequencies > 0 (rad/s), got {value!r}.",
                        f"{key}.at", 'write at = [2.0, 10.0] or at = "excitation".')
    return [float(w) for w in value]


def _band(doc, key, value) -> list:
    if not (isinstance(value, list) and len(value) == 2 and all(_number(w) for w in value)
            and 0 < value[0] < value[1]):
        raise doc.error(f"must be [w_min, w_max] with 0 < w_min < w_max (rad/s), got {value!r}.",
                        f"{key}.band", "write band = [1.0, 100.0].")
    return [float(w) for w in value]


def _transparency(doc, key, body, system) -> dict:
    source = _choice(doc, key, body, "source", SOURCES)
    out = {"source": source, "limit": doc.number(f"{key}.limit", positive=True)}
    if "at" in body and "band" in body:
        raise doc.error("give at or band, not both.", f"{key}.band", "remove one of them.")
    at = body.get("at", "excitation" if "band" not in body else None)
    out["at"] = at if at == "excitation" else (_frequencies(doc, key, at) if at is not None else None)
    out["band"] = _band(doc, key, body["band"]) if "band" in body else None
    if "n" in body and (source != "eq7" or out["band"] is None):
        raise doc.error("n (points of the band) is for source = \"eq7\" with a band.", f"{key}.n",
                        "remove n (the co-simulation is read at its excitation lines).")
    out["n"] = doc.number(f"{key}.n", 200, integer=True, minimum=2)
    if out["n"] > MAX_BAND_POINTS:
        raise doc.error(f"n = {out['n']} points is more than {MAX_BAND_POINTS}.", f"{key}.n",
                        "use fewer points (200 resolve a band of a few decades).")
    if source == "eq7":
        for name in ("t_from", "velocity", "force"):
            if name in body:
                raise doc.error(f"{name} is for source = \"cosim\".", f"{key}.{name}",
                                "remove it (eq. 7 reads no co-simulation).")
    if system is None:
        out["t_from"] = doc.number(f"{key}.t_from") if "t_from" in body else None
        for name in ("velocity", "force"):
            if name in body:
                out[name] = _signal(doc, f"{key}.{name}", None, body[name], False)
        return out
    environment = system.components.get("environment")
    from .analysis.environment import MODELS

    if environment is None or environment.builtin not in MODELS:
        raise doc.error("the transparency check compares with Z_e of the instance `environment`, "
                        "which must be a shipped environment component.", key,
                        f"name the environment instance `environment` (fmu one of {', '.join(MODELS)}).")
    human = excitation_source(system)
    if (at == "excitation" or (source == "cosim" and out["band"] is not None)) and human is None:
        raise doc.error("the frequencies come from the Human's excitation, and this system has no "
                        "Human with a sine, multisine or multisine_grid profile.", f"{key}.at" if "at" in body else key,
                        "give at = [w1, w2, ...] rad/s, or drive the loop with such a profile.")
    if source == "cosim":
        out["t_from"] = doc.number(f"{key}.t_from") if "t_from" in body else None  # None: half the run
        if out["t_from"] is not None and not system.start <= out["t_from"] < system.stop:
            raise doc.error(f"t_from = {out['t_from']} s is outside the run "
                            f"({system.start}..{system.stop} s).", f"{key}.t_from",
                            "fit over the second half of the run (the default).")
        hsi = next((c for c in system.components.values() if c.builtin == "HSI"),
                   system.components.get("hsi"))
        velocity = f"{hsi.name}.xdot_m" if hsi is not None else None
        force = system.sources.get((hsi.name, "f_m")) if hsi is not None else None
        out["velocity"] = _signal(doc, f"{key}.velocity", system, body.get("velocity", velocity), False)
        out["force"] = _signal(doc, f"{key}.force", system,
                               body.get("force", ".".join(force) if force else None), False)
        lines = excitation_lines(human) if human is not None else None
        if lines is not None and isinstance(out["at"], list):
            for w in out["at"]:
                if not any(abs(w - line) <= 1e-6 * line for line in lines):
                    raise doc.error(f"{w} rad/s is not a frequency the Human excites.", f"{key}.at",
                                    f"use its excitation lines: {', '.join(f'{x:.6g}' for x in lines)} rad/s.")
    return out


def excitation_source(system):
    """The shipped Human instance whose profile excites known frequencies, or None."""
    for comp in system.components.values():
        if comp.builtin == "Human" and comp.choice("profile") in ("sine", "multisine", "multisine_grid"):
            return comp
    return None


def excitation_lines(human) -> list:
    """The frequencies (rad/s) the Human's profile excites."""
    if human.choice("profile") == "sine":
        return [float(human.value("frequency"))]
    from .transparency import multisine_frequencies

    return [float(w) for w in multisine_frequencies(human)]


def _cost(doc, key, body, system) -> dict:
    return {"limit": doc.number(f"{key}.limit", minimum=0.0)}


def _bounded(doc, key, body, system) -> dict:
    out = {"signal": _signal(doc, f"{key}.signal", system, body.get("signal")),
           "measure": _choice(doc, key, body, "measure", MEASURES)}
    if "min" not in body and "max" not in body:
        raise doc.error("needs a limit.", key, "add max = <number> and/or min = <number>.")
    for name in ("min", "max"):
        out[name] = doc.number(f"{key}.{name}") if name in body else None
    if out["min"] is not None and out["max"] is not None and out["min"] > out["max"]:
        raise doc.error(f"min = {out['min']} is above max = {out['max']}.", f"{key}.min",
                        "make min <= max.")
    out["t_from"] = doc.number(f"{key}.t_from") if "t_from" in body else None  # None: the start
    if out["t_from"] is not None and system is not None and not system.start <= out["t_from"] <= system.stop:
        raise doc.error(f"t_from = {out['t_from']} s is outside the run.", f"{key}.t_from",
                        f"use a time in {system.start}..{system.stop} s.")
    return out


def _golden(doc, key, body, system) -> dict:
    file = body.get("file")
    if not isinstance(file, str) or Path(file).suffix not in GOLDEN_SUFFIXES:
        raise doc.error(f"must be the path of a reference .csv or .parquet file, got {file!r}.",
                        f"{key}.file", f'write file = "golden/{doc.path.stem if doc.path else "run"}.parquet" '
                        "(relative to the config; `telecosim check --update-golden` writes it).")
    signals = body.get("signals")
    if signals is not None:
        if not isinstance(signals, list) or not signals:
            raise doc.error("must be a non-empty list of signals.", f"{key}.signals",
                            'write signals = ["hsi.xdot_m", "environment.f_e"].')
        for name in signals:
            _signal(doc, f"{key}.signals", system, name)
    out = {"file": file, "signals": signals,
           "atol": doc.number(f"{key}.atol", 1e-9, minimum=0.0),
           "rtol": doc.number(f"{key}.rtol", 1e-6, minimum=0.0), "tolerance": {}}
    tolerance = body.get("tolerance", {})
    if not isinstance(tolerance, dict):
        raise doc.error("must be a table of per-signal tolerances.", f"{key}.tolerance",
                        f'write [{key}.tolerance."environment.f_e"] with atol = 1e-6.')
    compared = signals or ([".".join(s) for s in system.record] if system is not None else None)
    for name, limits in tolerance.items():
        where = f"{key}.tolerance.{name}"
        if compared is not None and name not in compared:
            raise doc.error(f"{name!r} is not a compared signal.", where,
                            f"use one of {', '.join(compared)}.")
        if not isinstance(limits, dict):
            raise doc.error("must be a table with atol and/or rtol.", where, "write {atol = 1e-6}.")
        doc.check_keys(where, limits, ("atol", "rtol"))
        for k, value in limits.items():  # (read here: the signal's dot is part of its key)
            if not _number(value) or value < 0:
                raise doc.error(f"must be a finite number >= 0, got {value!r}.", f"{where}.{k}",
                                f"write {k} = 1e-6.")
        out["tolerance"][name] = {k: float(limits.get(k, out[k])) for k in ("atol", "rtol")}
    return out


def _stable_limit(o) -> str:
    return f"rho < {o['max_radius']:g}" if o["expect"] == "stable" else f"rho > {o['min_radius']:g}"


def _bounded_limit(o) -> str:
    low, high = o["min"], o["max"]
    if low is not None and high is not None:
        return f"{low:g} <= {o['measure']} <= {high:g}"
    return f"{o['measure']} <= {high:g}" if high is not None else f"{o['measure']} >= {low:g}"


def _golden_signals(o, system) -> list:
    return list(o["signals"] or [".".join(s) for s in system.record])


def _transparency_signals(o, system) -> list:
    return [o["velocity"], o["force"]] if o["source"] == "cosim" else []


_EVALUATE = "orchestrator.checks.evaluate"

#: The kinds of check, by name (docs/ci.md, "The kinds"; adding a kind is adding its record).
KINDS = {kind.name: kind for kind in (
    Kind("stable", ("expect", "max_radius", "min_radius", "method", "run_for", "max_growth",
                    "min_growth"),
         _stable, _stable_limit, f"{_EVALUATE}:measure_stable", reads=lambda o: ("loop",)),
    Kind("passive", ("energy", "tol"), _passive, lambda o: f"min E >= {-o['tol']:g} J",
         f"{_EVALUATE}:measure_passive", reads=lambda o: ("run",)),
    Kind("transparency", ("limit", "source", "at", "band", "n", "t_from", "velocity", "force"),
         _transparency, lambda o: f"error <= {o['limit']:g}", f"{_EVALUATE}:measure_transparency",
         reads=lambda o: ("run",) if o["source"] == "cosim" else ("case",),
         signals=_transparency_signals),
    Kind("cost", ("limit",), _cost, lambda o: f"J <= {o['limit']:g}", f"{_EVALUATE}:measure_cost",
         reads=lambda o: ("case",)),
    Kind("bounded", ("signal", "measure", "min", "max", "t_from"), _bounded, _bounded_limit,
         f"{_EVALUATE}:measure_bounded", reads=lambda o: ("run",),
         signals=lambda o, system: [o["signal"]]),
    Kind("golden", ("file", "signals", "atol", "rtol", "tolerance"), _golden,
         lambda o: "|x - ref| <= atol + rtol |ref|", "orchestrator.checks.golden:golden",
         reads=lambda o: ("run",), signals=_golden_signals),
)}


def needed_signals(checks, system) -> list:
    """Every signal the co-simulation must record for ``checks`` (besides ``system.record``
    and the energies)."""
    wanted = []
    for check in checks:
        for signal in check.signals(system):
            if signal not in system.record and signal not in energy_signals(system) \
                    and signal not in wanted:
                wanted.append(signal)
    return wanted

