"""A system config, validated: instances, their FMU interfaces, parameter values, connections.

:func:`load_system` reads a system config (TOML, see ``docs/orchestrator.md``; or a dict or a
:class:`~orchestrator.config.Document`) and checks it completely before anything runs; every
mistake is a :class:`~orchestrator.config.ConfigError` naming the file, the key (and line) and
the fix. What runs but probably not as meant is a warning, kept as data in
``System.warnings`` (a top call shows them once, :func:`show_warnings`).
:func:`orchestrator.plan.make_plan` turns the resulting :class:`System` into what the masters
execute.
"""

from __future__ import annotations

import functools
import json
import math
import re
import warnings
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from .checks_section import read_checks
from .export_section import Export, left_out_warning, read_export
from .config import ConfigError, Document, apply_overrides, load_document
from .graph import scattering_pairs
from .paths import fmus_dir
from .spec import MODE_PARAMETERS, component_names, depends_for, load_spec, violation

SIMULATION_KEYS = ("start", "stop", "step", "method", "loop_tolerance", "loop_max_iterations",
                   "divergence_bound", "substeps", "realtime")
#: ``[simulation.realtime]``: the pace of ``telecosim run --realtime`` (:class:`Realtime`).
REALTIME_KEYS = ("speed", "max_lateness")
#: Slowest ``simulation.realtime.speed``: at 1 kHz a point then waits 1 s, and a Ctrl-C is
#: noticed within that.
MIN_SPEED = 1e-3
#: The top-level keys of a system config and the keys of its small tables (grid, optimize and
#: environment_family are read by orchestrator.case; checks, named tables of assertions, as
#: written by orchestrator.checks_section here, against the system by orchestrator.checks;
#: limits by Document.within_limit): a misspelt key is an error, never ignored, checked in
#: :func:`_known_keys`. ``[experiment]`` and ``[compare]`` are read by the commands of those
#: names, which declare and check their keys where they read them
#: (orchestrator.experiment.definition, orchestrator.compare.definition: no part of a run).
TOP_LEVEL_KEYS = ("simulation", "components", "connections", "record", "output", "export", "grid",
                  "optimize", "environment_family", "experiment", "compare", "checks", "limits")
#: The size of the work a config may ask for, refused before any of it is done; a config lifts
#: a limit in its ``[limits]`` table (docs/orchestrator.md, "Limits"). ``steps``: communication
#: steps of a run; ``record_mb``: the recorded rows in memory (MB); ``cost_points``: grid
#: frequencies x environment family members the cost ``J`` is evaluated at; ``swarm_evaluations``:
#: ``optimize.swarm x iterations x restarts``; ``substeps``: the substeps of a multi-rate run's
#: fastest instance, ``steps x n`` (``[simulation.substeps]``).
LIMITS = {"steps": 10_000_000, "record_mb": 4_000, "cost_points": 1_000_000,
          "swarm_evaluations": 1_000_000, "substeps": 10_000_000}
TABLE_KEYS = {"record": ("signals",), "output": ("dir",), "export": ("inputs", "outputs", "parameters"),
              "grid": ("kind", "w_min", "w_max", "n"),
              "optimize": ("class", "bounds", "b_max", "seed", "swarm", "iterations", "restarts"),
              "environment_family": ("parameter", "spread", "n"),
              "limits": tuple(LIMITS)}
#: The keys of the small tables a check's ``over`` may vary (not ``[output]``: no part of a run).
VARIABLE_TABLES = {"simulation": SIMULATION_KEYS, **{k: v for k, v in TABLE_KEYS.items() if k != "output"}}
#: ``[optimize]`` settings left out of a config
OPTIMIZE_DEFAULTS = {"class": "diagonal", "bounds": "nonneg", "b_max": 100.0, "seed": 0,
                     "swarm": 40, "iterations": 100, "restarts": 3}
#: Largest ``optimize.b_max``: ``J`` does not depend on the scale of ``B`` (only on the
#: direction of the first row of ``M``), and from about 1e100 on the scattering algebra
#: (``B^T P B``, the condition number) over- and underflows.
B_MAX_MAX = 1e30
METHODS = ("gauss-seidel", "jacobi")
#: Default of ``simulation.divergence_bound``: the largest magnitude a signal may take (see
#: "Faults" in orchestrator.plan). Far above any force (N), velocity (m/s) or wave variable of
#: a haptic loop, and far below overflow, so a diverging loop stops at its onset, with finite
#: energies.
DIVERGENCE_BOUND = 1e12
#: Largest ``simulation.loop_max_iterations`` (the masters count iterations in 64-bit integers).
MAX_LOOP_ITERATIONS = 10_000
#: An FMI 2.0 Integer is a C int (fmi2Integer): a config value outside this range cannot be set.
INTEGER_RANGE = (-2**31, 2**31 - 1)
CONNECTION_RE = re.compile(r"^\s*([A-Za-z_]\w*)\.(\w+)\s*->\s*([A-Za-z_]\w*)\.(\w+)\s*$")


class ConfigWarning(UserWarning):
    """A config that runs but probably not as meant (e.g. an unconnected input)."""


def show_warnings(messages) -> None:
    """Show a config's warnings (``System.warnings``, ``Plan.warnings``, an export's), each
    message once, as :class:`ConfigWarning` s: the one place that issues them. Only a top call
    shows them (:func:`orchestrator.simulation.simulate`, the exports, a command); whatever it
    calls keeps them as data. The CLI prints each as one ``warning:`` line
    (:func:`orchestrator.cli.common.user_errors`)."""
    for message in dict.fromkeys(messages):
        warnings.warn(message, ConfigWarning, stacklevel=3)


@dataclass(frozen=True)
class Port:
    """One variable of an FMU's interface."""

    name: str
    type: str
    causality: str
    unit: str | None
    vr: int
    start: object
    depends: tuple | None = None  # outputs: the inputs it depends on directly (None: all)
    items: tuple = ()  # an Enumeration's (name, value, description), in order
    type_name: str = ""  # an Enumeration's type (SimpleType) name
    # the values the FMU accepts (orchestrator.spec.violation; an Enumeration's: its items):
    # from spec.toml, or a user FMU's modelDescription.xml min/max
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False

    @property
    def setter_type(self) -> str:
        """The FMI setter/getter the variable takes (an Enumeration's: Integer)."""
        return "Integer" if self.type == "Enumeration" else self.type

    def item_name(self, value) -> str:
        """The name of an Enumeration's item of value ``value`` (``value`` itself if none)."""
        return next((name for name, v, _ in self.items if v == value), value)


@dataclass
class Interface:
    """An FMU's variables, by name."""

    model: str
    ports: dict

    def of(self, causality: str) -> list:
        return [p for p in self.ports.values() if p.causality == causality]

    def depends(self, output: str) -> tuple:
        port = self.ports[output]
        if port.depends is None:
            return tuple(p.name for p in self.of("input"))
        return port.depends


@dataclass
class Component:
    """One instance of the config: its FMU, interface and the values the config gives."""

    name: str
    fmu: str
    path: Path
    interface: Interface
    values: dict
    builtin: str | None  # the component name when it is one of components/

    @property
    def key(self) -> str:
        return f"components.{self.name}"

    def value(self, name: str):
        """The value the config gives, else the FMU's start value (an Enumeration's: the
        item's value, an int)."""
        return self.values.get(name, self.interface.ports[name].start)

    def choice(self, name: str) -> str:
        """The name of the item an Enumeration parameter is set to (e.g. ``"wave"``)."""
        return self.interface.ports[name].item_name(self.value(name))

    def setting(self, name: str):
        """The value as a config writes it: an Enumeration's item name, else :meth:`value`."""
        return self.choice(name) if self.interface.ports[name].type == "Enumeration" else self.value(name)


@dataclass(frozen=True)
class Connection:
    index: int
    text: str
    source: tuple  # (instance, output)
    target: tuple  # (instance, input)

    @property
    def key(self) -> str:
        return f"connections[{self.index}]"


@dataclass(frozen=True)
class Realtime:
    """``[simulation.realtime]``: how a real-time run (``telecosim run --realtime``) paces the
    compiled master to the wall clock (docs/orchestrator.md, "Real-time pacing").

    Attributes
    ----------
    speed : float
        Simulated seconds per wall-clock second (1: real time).
    max_lateness : float or None
        A point that starts more than this many seconds after its deadline stops the run
        (None: no bound; the lateness is measured and reported).
    """

    speed: float = 1.0
    max_lateness: float | None = None
@dataclass
class System:
    """A validated system config."""

    doc: Document
    components: dict
    connections: list
    start: float
    stop: float
    step: float
    n_steps: int
    method: str
    loop_tolerance: float
    loop_max_iterations: int
    record: list  # of (instance, variable)
    output_dir: Path | None
    warnings: list = field(default_factory=list)
    divergence_bound: float = DIVERGENCE_BOUND
    export: Export | None = None
    #: ``[simulation.substeps]``: the fast groups, each ``(n, instance names in config order)``,
    #: stepped at ``step / n`` between the communication points (docs/orchestrator.md,
    #: "Multi-rate plans"); empty: every instance at ``step``.
    fast_groups: list = field(default_factory=list)
    realtime: Realtime = Realtime()

    @property
    def sources(self) -> dict:
        """``{(instance, input): (instance, output)}``."""
        return {c.target: c.source for c in self.connections}

    def port(self, signal: tuple) -> Port:
        return self.components[signal[0]].interface.ports[signal[1]]


# ---------------------------------------------------------------- interfaces

@functools.cache
def _interface_from_spec(name: str) -> Interface:
    """A shipped component's interface (built once per process; read-only: instances that
    narrow it, :func:`_instance_interface`, copy its ports)."""
    spec = load_spec(name)
    ports = {v.name: Port(v.name, v.type, v.causality, v.unit, v.vr, v.start,
                          tuple(v.depends) if v.causality == "output" else None,
                          tuple((n, k, d) for k, (n, d) in enumerate(v.items, start=1)), v.type_name,
                          v.min, v.max, v.min_exclusive)
             for v in spec.variables}
    return Interface(spec.name, ports)


def _instance_interface(interface: Interface, builtin: str, values: dict) -> Interface:
    """A shipped component's interface with each output's direct dependencies at the instance's
    parameter values (``depends_when`` of its spec, :func:`orchestrator.spec.depends_for`): e.g.
    the HSI's motion outputs depend on no input in scheme zoh, which takes the operator side out
    of the algebraic loop."""
    spec = load_spec(builtin)
    ports = dict(interface.ports)
    for v in spec.of("output"):
        if v.depends_when:
            ports[v.name] = replace(ports[v.name], depends=depends_for(spec, v, values))
    return Interface(interface.model, ports)


def _interface_from_fmu(path: Path) -> Interface:
    from fmpy import read_model_description

    description = read_model_description(str(path))
    if description.fmiVersion != "2.0" or description.coSimulation is None:
        kind = "co-simulation" if description.coSimulation is not None else "model-exchange only"
        raise ValueError(f"it is an FMI {description.fmiVersion} {kind} FMU")
    depends = {}
    for unknown in description.outputs:
        if unknown.dependencies is not None:
            depends[unknown.variable.name] = tuple(v.name for v in unknown.dependencies)
    ports = {}
    for v in description.modelVariables:
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        items, start = (), v.start
        if v.type == "Enumeration" and v.declaredType is not None:
            items = tuple((i.name, int(i.value), i.description or "") for i in v.declaredType.items)
            start = int(start) if start is not None else (items[0][1] if items else 0)
        bounds = [float(b) if b is not None and v.type in ("Real", "Integer") else None
                  for b in (v.min, v.max)]
        ports[v.name] = Port(v.name, v.type, v.causality, unit, v.valueReference, start,
                             depends.get(v.name) if v.causality == "output" else None, items,
                             v.declaredType.name if v.declaredType is not None else "", *bounds)
    return Interface(description.modelName, ports)


def _resolve_fmu(doc: Document, instance: str, fmu) -> tuple:
    key = f"components.{instance}.fmu"
    if not isinstance(fmu, str) or not fmu:
        raise doc.error("must name a component or a path to an .fmu file.", key,
                        f"write e.g. fmu = \"SpringDamper\"; components: {', '.join(component_names())}.")
    if fmu in component_names():
        return _interface_from_spec(fmu), fmus_dir() / f"{fmu}.fmu", fmu
    if fmu.endswith(".fmu"):
        base = doc.path.parent if doc.path else Path.cwd()
        path = Path(fmu) if Path(fmu).is_absolute() else (base / fmu)
        if not path.is_file():
            path = Path(fmu).resolve()
        if not path.is_file():
            raise doc.error(f"FMU file {fmu!r} not found (looked next to the config and in the "
                            "working directory).", key, "give an existing .fmu path or a component name.")
        try:
            interface = _interface_from_fmu(path)
        except Exception as exc:  # a corrupt archive or XML: say so, no traceback
            raise doc.error(f"cannot read {fmu!r} as an FMI 2.0 FMU: {exc}.", key,
                            "point to a valid FMI 2.0 co-simulation FMU.") from None
        return interface, path, None
    raise doc.error(f"unknown FMU {fmu!r}.", key,
                    f"use one of {', '.join(component_names())} or a path ending in .fmu.")


# ---------------------------------------------------------------- validation

def _check_value(doc: Document, key: str, port: Port, value, model: str):
    """Check a parameter/start value against the variable's type, range and declared
    constraints (those of :func:`orchestrator.spec.violation`); return it converted (an
    Enumeration's item, given by name or value, as its value)."""
    if port.type == "Enumeration":
        for name, number, _ in port.items:
            if value == name or (isinstance(value, int) and not isinstance(value, bool) and value == number):
                return number
        names = ", ".join(f'"{name}"' for name, _, _ in port.items) or "(none declared)"
        wrong = violation(port, value) or "has no items in its modelDescription.xml"
        raise doc.error(f"{port.name} of {model} {wrong}, got {value!r}.", key,
                        f"use one of {names} (its default is {_example(port)}).")
    expected = {"Real": "a number", "Integer": "an integer", "Boolean": "true or false",
                "String": "a string"}[port.type]
    ok = {"Real": isinstance(value, (int, float)) and not isinstance(value, bool),
          "Integer": isinstance(value, int) and not isinstance(value, bool),
          "Boolean": isinstance(value, bool),
          "String": isinstance(value, str)}[port.type]
    if not ok:
        raise doc.error(f"must be {expected} ({port.name} is {port.type}), got {value!r}.", key,
                        f"write {expected}, e.g. {port.name} = {_example(port)}.")
    if port.type == "Real":
        value = float(value)
        if not math.isfinite(value):
            raise doc.error(f"must be finite, got {value!r}.", key, "write a finite number.")
    if port.type == "Integer" and not INTEGER_RANGE[0] <= value <= INTEGER_RANGE[1]:
        raise doc.error(f"{value} does not fit an FMI Integer ({port.name} is a 32-bit Integer: "
                        f"{INTEGER_RANGE[0]} .. {INTEGER_RANGE[1]}).", key,
                        f"use a value in {INTEGER_RANGE[0]} .. {INTEGER_RANGE[1]}.")
    wrong = violation(port, value)
    if wrong:
        raise doc.error(f"{port.name} of {model} {wrong}, got {value!r}.", key,
                        f"use a value that {wrong.replace('must be', 'is')} (its default is {_example(port)}).")
    return value


def _example(port: Port) -> str:
    if port.type == "Enumeration":
        return f'"{port.item_name(port.start)}"'
    if port.type == "String":
        return f'"{port.start}"'
    if port.type == "Boolean":
        return "true" if port.start else "false"
    return repr(port.start)


def _components(doc: Document) -> dict:
    table = doc.get("components")
    if not isinstance(table, dict) or not table:
        raise doc.error("the config defines no components.", "components",
                        "add tables like [components.environment] with fmu = \"SpringDamper\".")
    components = {}
    for name, body in table.items():
        key = f"components.{name}"
        if not re.fullmatch(r"[A-Za-z_]\w*", name):
            raise doc.error(f"instance name {name!r} is not an identifier.", key,
                            "use letters, digits and underscores (e.g. scattering_l).")
        if not isinstance(body, dict):
            raise doc.error("must be a table.", key, f"write [components.{name}] with fmu = ...")
        if "fmu" not in body:
            raise doc.error("has no fmu.", key, "add fmu = \"<component name or path.fmu>\".")
        interface, path, builtin = _resolve_fmu(doc, name, body["fmu"])
        values = {}
        settable = {p.name: p for p in interface.ports.values()
                    if p.causality in ("parameter", "input")}
        for pname, value in body.items():
            if pname == "fmu":
                continue
            pkey = f"{key}.{pname}"
            if pname not in settable:
                kind = interface.ports[pname].causality if pname in interface.ports else None
                what = f"is an {kind}, which cannot be set" if kind else "is not a variable"
                raise doc.error(f"{pname!r} {what} of {interface.model}.", pkey,
                                f"use one of its parameters: "
                                f"{', '.join(p.name for p in interface.of('parameter'))}.")
            values[pname] = _check_value(doc, pkey, settable[pname], value, interface.model)
        if builtin:
            interface = _instance_interface(interface, builtin, values)
        components[name] = Component(name, body["fmu"], path, interface, values, builtin)
    return components


def _line_of_string(doc: Document, text: str, after: int | None) -> int | None:
    needle = f'"{text}"'
    for number, line in enumerate(doc.text.splitlines(), start=1):
        if (after is None or number >= after) and needle in line:
            return number
    return after


def _connections(doc: Document, components: dict) -> list:
    raw = doc.get("connections", [])
    if not isinstance(raw, list):
        raise doc.error("must be an array of strings.", "connections",
                        'write connections = ["human.f_h -> hsi.f_h", ...] at the top level.')
    first = doc.line_of("connections")
    connections, targets = [], {}

    def error(i, text, message, fix):
        line = None if "connections" in doc.overridden else _line_of_string(doc, text, first)
        return ConfigError(message, doc.path, f"connections[{i}]", line, fix)

    for i, text in enumerate(raw):
        if not isinstance(text, str) or not CONNECTION_RE.match(text):
            raise error(i, str(text), f"{text!r} is not a connection.",
                        'write "instance.output -> instance.input".')
        a_inst, a_var, b_inst, b_var = CONNECTION_RE.match(text).groups()
        ends = []
        for inst, var in ((a_inst, a_var), (b_inst, b_var)):
            if inst not in components:
                raise error(i, text, f"unknown instance {inst!r} in {text!r}.",
                            f"define [components.{inst}] or use one of {', '.join(components)}.")
            ports = components[inst].interface
            if var not in ports.ports or ports.ports[var].causality not in ("input", "output"):
                names = ", ".join(p.name for p in ports.of("input") + ports.of("output"))
                raise error(i, text, f"{ports.model} (instance {inst!r}) has no port {var!r}.",
                            f"use one of its ports: {names}.")
            ends.append(ports.ports[var])
        src, dst = ends
        if src.causality == "output" and dst.causality == "output":
            raise error(i, text, f"{text!r} connects an output to an output.",
                        f"connect {a_inst}.{a_var} to an input.")
        if src.causality == "input" and dst.causality == "input":
            raise error(i, text, f"{text!r} connects an input to an input.",
                        f"connect an output to {b_inst}.{b_var}.")
        if src.causality == "input":
            raise error(i, text, f"{text!r} goes from an input to an output.",
                        f'write "{b_inst}.{b_var} -> {a_inst}.{a_var}".')
        if src.type != dst.type:
            raise error(i, text, f"type mismatch: {a_inst}.{a_var} is {src.type}, "
                        f"{b_inst}.{b_var} is {dst.type}.", "connect variables of the same type.")
        if src.type != "Real":
            raise error(i, text, f"only Real signals can be connected ({src.type} here).",
                        "set the value as a parameter instead.")
        if src.unit and dst.unit and src.unit != dst.unit:
            raise error(i, text, f"unit mismatch: {a_inst}.{a_var} is in {src.unit}, "
                        f"{b_inst}.{b_var} in {dst.unit}.", "connect signals of the same unit.")
        if (b_inst, b_var) in targets:
            other = targets[(b_inst, b_var)]
            raise error(i, text, f"input {b_inst}.{b_var} has two sources: {other.text!r} "
                        f"({other.key}) and {text!r}.", "keep one connection to that input.")
        connection = Connection(i, text, (a_inst, a_var), (b_inst, b_var))
        targets[(b_inst, b_var)] = connection
        connections.append(connection)
    return connections


@dataclass(frozen=True)
class Simulation:
    """``[simulation]``, validated: the run's span and step, the master's method and its
    loop solver's settings (the :class:`System` fields of the same names)."""

    start: float
    stop: float
    step: float
    n_steps: int
    method: str
    loop_tolerance: float
    loop_max_iterations: int
    divergence_bound: float


def _simulation(doc: Document) -> Simulation:
    doc.table("simulation", SIMULATION_KEYS)
    start = doc.number("simulation.start", 0.0)
    stop = doc.number("simulation.stop")
    step = doc.number("simulation.step", positive=True)
    if stop <= start:
        raise doc.error(f"stop = {stop!r} must be later than start = {start!r}.", "simulation.stop",
                        "make stop > start.")
    ratio = (stop - start) / step  # may be inf (stop = 1e308): refused by the limit
    doc.within_limit("steps", LIMITS["steps"], ratio, "simulation.stop", "(stop - start) / step",
                     "shorten the run (simulation.stop) or lengthen simulation.step")
    n_steps = round(ratio)
    if n_steps == 0:
        raise doc.error(f"step = {step!r} s is longer than the run (stop - start = "
                        f"{stop - start!r} s): not one step would be made.", "simulation.step",
                        f"use a step of at most {stop - start!r} s, or a later stop.")
    if abs(ratio - n_steps) > 1e-9 * max(1.0, ratio):
        raise doc.error(f"stop - start = {stop - start!r} is not a whole number of steps of "
                        f"{step!r} s.", "simulation.stop",
                        f"use stop = {start + n_steps * step!r} or a step that divides the span.")
    method = doc.get("simulation.method", "gauss-seidel")
    if method not in METHODS:
        raise doc.error(f"unknown method {method!r}.", "simulation.method",
                        f"use one of {', '.join(METHODS)}.")
    tolerance = doc.number("simulation.loop_tolerance", 1e-10, positive=True)
    max_iterations = doc.number("simulation.loop_max_iterations", 20, integer=True, minimum=1,
                                maximum=MAX_LOOP_ITERATIONS,
                                why=" (Newton converges in a few iterations or not at all)")
    bound = doc.number("simulation.divergence_bound", DIVERGENCE_BOUND, positive=True)
    return Simulation(start, stop, step, n_steps, method, tolerance, max_iterations, bound)


def _realtime(doc: Document) -> Realtime:
    """``[simulation.realtime]``: ``speed`` (> 0, default 1) and ``max_lateness`` (s, >= 0;
    absent: no bound)."""
    doc.table("simulation.realtime", REALTIME_KEYS)
    speed = doc.number("simulation.realtime.speed", 1.0, minimum=MIN_SPEED)
    bound = None
    if doc.get("simulation.realtime.max_lateness") is not None:
        bound = doc.number("simulation.realtime.max_lateness", minimum=0)
    return Realtime(speed, bound)


def _fast_groups(doc: Document, components: dict, connections: list, n_steps: int,
                 method: str) -> list:
    """``[simulation.substeps]`` (``instance = n``) as fast groups ``(n, names)``: the instances
    of one ``n > 1`` that are connected to each other (directly or through each other), in
    config order. Connected instances with two different ``n > 1`` are refused: each group
    runs its substeps on its own, so they would have no common substep to exchange at."""
    table = doc.table("simulation.substeps")
    if not table:
        return []
    if method == "jacobi":
        raise doc.error("simulation.method = \"jacobi\" has no multi-rate plan (its point reads every "
                        "output before setting any input; a substep would not be consistent).",
                        "simulation.substeps", "use method = \"gauss-seidel\" (the default), or "
                        "remove [simulation.substeps].")
    rate = {}
    for name in table:
        key = f"simulation.substeps.{name}"
        if name not in components:
            raise doc.error(f"unknown instance {name!r}.", key,
                            f"name an instance of the config: {', '.join(components)}.")
        rate[name] = doc.number(key, integer=True, minimum=1)
        doc.within_limit("substeps", LIMITS["substeps"], n_steps * rate[name], key,
                         f"the substeps of {name}, (stop - start) / step x {rate[name]}",
                         "use a smaller n, a shorter run or a longer simulation.step")
    fast = {name: n for name, n in rate.items() if n > 1}
    neighbours = {name: set() for name in fast}
    for c in connections:
        a, b = c.source[0], c.target[0]
        if a in fast and b in fast and a != b:
            if fast[a] != fast[b]:
                raise doc.error(f"{b} (n = {fast[b]}) and {a} (n = {fast[a]}) are connected "
                                f"({c.text!r}) but substepped at different rates.",
                                f"simulation.substeps.{b}",
                                f"give connected instances the same n (e.g. {b} = {fast[a]}): a "
                                "fast group is stepped together, at one substep.")
            neighbours[a].add(b)
            neighbours[b].add(a)
    groups, seen = [], set()
    for name in components:
        if name not in fast or name in seen:
            continue
        members, stack = {name}, [name]
        while stack:
            for other in neighbours[stack.pop()] - members:
                members.add(other)
                stack.append(other)
        seen |= members
        groups.append((fast[name], tuple(n for n in components if n in members)))
    return groups


def _record(doc: Document, components: dict, connections: list) -> list:
    signals = doc.get("record.signals")
    if signals is None:
        seen = []
        for c in connections:
            if c.source not in seen:
                seen.append(c.source)
        return seen
    if not isinstance(signals, list) or not all(isinstance(s, str) for s in signals):
        raise doc.error("must be an array of \"instance.variable\" strings.", "record.signals",
                        'write signals = ["hsi.xdot_m", "scattering_l.f_m"].')
    record = []
    for text in signals:
        inst, _, var = text.partition(".")
        if inst not in components:
            raise doc.error(f"unknown instance {inst!r} in {text!r}.", "record.signals",
                            f"use one of {', '.join(components)}.")
        interface = components[inst].interface
        port = interface.ports.get(var)
        if port is None or port.causality not in ("input", "output") or port.type != "Real":
            names = ", ".join(p.name for p in interface.of("input") + interface.of("output")
                              if p.type == "Real")
            raise doc.error(f"{interface.model} (instance {inst!r}) has no Real input or output "
                            f"{var!r}.", "record.signals", f"use one of {names}.")
        if (inst, var) not in record:
            record.append((inst, var))
    return record


def _check_scattering_pairs(doc: Document, components: dict, connections: list):
    """A ScatteringLeft and the ScatteringRight it talks to (through a channel) share M."""
    for left, right in scattering_pairs(components, connections):
        if left.choice("mode") != right.choice("mode"):
            raise doc.error(f"mode {right.choice('mode')!r} differs from {left.name}'s "
                            f"{left.choice('mode')!r}: the pair must share M.",
                            f"{right.key}.mode", "set the same mode in both blocks.")
        for name in MODE_PARAMETERS.get(left.choice("mode"), ()):
            a, b = left.value(name), right.value(name)
            if a != b:
                raise doc.error(f"{name} = {b!r} differs from {left.name}.{name} = {a!r}: "
                                "the pair must share M.", f"{right.key}.{name}",
                                f"set {name} = {a!r} in both (or the same value in both).")


def _lanes_carried(component, output: str, unit: str | None) -> tuple:
    """What a signal sent into a TdpaChannel is: ``("wave" | "velocity_force" | None, why)``."""
    if component.builtin in ("ScatteringLeft", "ScatteringRight"):
        if component.choice("mode") == "wave":
            return "wave", f"{component.name} sends standard wave variables (mode = \"wave\")"
        identity = {"b11": 1.0, "b12": 0.0, "b21": 0.0, "b22": 1.0, "theta": 0.0}
        if all(float(component.value(k)) == v for k, v in identity.items()):
            return "velocity_force", f"{component.name} has M = I (velocity and force pass through)"
        return None, (f"{component.name} sends the waves of a generalized M, whose energies are "
                      "not the port powers")
    if unit in ("m/s", "N"):
        return "velocity_force", f"{component.name}.{output} is a {'velocity' if unit == 'm/s' else 'force'}"
    return "unknown", ""


def _check_tdpa_lanes(doc: Document, components: dict, connections: list):
    """A TdpaChannel's ``lanes`` say what its neighbours send into it: standard wave variables
    (ScatteringLeft/Right in mode wave) or velocity and force (the HSI and teleoperator directly,
    or blocks with M = I). Its observer's energies are the port powers only then."""
    sources = {c.target: c.source for c in connections}
    for channel in (c for c in components.values() if c.builtin == "TdpaChannel"):
        lanes = channel.choice("lanes")
        for port in ("u_l", "v_r"):
            source = sources.get((channel.name, port))
            if source is None:
                continue
            sender = components[source[0]]
            carried, why = _lanes_carried(sender, source[1], sender.interface.ports[source[1]].unit)
            if carried is None:
                raise doc.error(f"a TdpaChannel observes standard wave variables or velocity and "
                                f"force, but {why}.", f"{channel.key}.fmu",
                                "use mode = \"wave\" in both scattering blocks, or a DelayChannel "
                                "for a generalized M.")
            if carried != "unknown" and lanes in ("wave", "velocity_force") and lanes != carried:
                raise doc.error(f"lanes = {lanes!r}, but {why}.", f"{channel.key}.lanes",
                                f"write lanes = \"{carried}\".")


def _check_record_size(doc: Document, system: System) -> None:
    """The rows a run keeps in memory: time, the recorded signals, those the energies need and
    the energies (float64 each), at every one of the ``n_steps + 1`` points."""
    from .results import energy_signals, power_ports

    signals = set(system.record) | set(energy_signals(system))
    columns = 1 + len(signals) + len(power_ports(system)) + 1
    megabytes = (system.n_steps + 1) * columns * 8 / 1e6
    doc.within_limit("record_mb", LIMITS["record_mb"], megabytes, "simulation.stop",
                     f"the record of {system.n_steps + 1} rows x {columns} columns (MB)",
                     "shorten the run, lengthen the step or record fewer signals ([record] signals)")


def load_system(config, overrides=()) -> System:
    """Load and validate a system config: the one way to get a :class:`System`.

    Parameters
    ----------
    config : str, Path, dict, Document or System
        A TOML file; the config already read as a dict (e.g. by a study; it is copied); a
        :class:`~orchestrator.config.Document`; or a :class:`System`, returned as it is when
        there are no ``overrides`` (with them, its document is validated again with them).
    overrides : iterable of str
        ``DOTTED.PATH=VALUE`` overrides (``--set``). A given Document (or dict) is not changed:
        the overrides apply to a copy (:meth:`~orchestrator.config.Document.with_overrides`).

    Returns
    -------
    System
        Its warnings (a config that runs, probably not as meant) are in ``System.warnings``:
        nothing is printed (the command, or the Python API's top call, shows them).

    Raises
    ------
    ConfigError
        For any mistake, naming the file, key, line and fix.
    """
    overrides = list(overrides)
    if isinstance(config, System):
        if not overrides:
            return config
        config = config.doc
    if isinstance(config, Document):
        doc = config.with_overrides(overrides) if overrides else config
    elif isinstance(config, dict):
        data = json.loads(json.dumps(config))
        doc = Document(data=data, overridden=apply_overrides(data, overrides))
    else:
        doc = load_document(config, overrides)
    return _validate(doc)


def grid_settings(doc: Document):
    """The ``[grid]`` section, checked, as an :class:`orchestrator.analysis.cost.Grid`
    (defaults: linear, -100..100 rad/s, 1000 points)."""
    from .analysis.cost import KINDS, Grid, GridError  # (scipy: only for a config that asks)

    kind = doc.choice("grid.kind", KINDS, "linear")
    w_min = doc.number("grid.w_min", -100.0 if kind == "linear" else 0.1)
    w_max = doc.number("grid.w_max", 100.0)
    n = doc.number("grid.n", 1000, integer=True, minimum=2)
    family = doc.number("environment_family.n", 5, integer=True, minimum=1) \
        if doc.get("environment_family") is not None else 1
    doc.within_limit("cost_points", LIMITS["cost_points"], n * family, "grid.n",
                     "grid.n x environment_family.n (the points the cost J is evaluated at)",
                     "use fewer grid points or family members")
    try:
        return Grid(kind, w_min, w_max, n)
    except GridError as exc:
        raise doc.error(f"{exc}.", "grid", "use w_min < w_max (w_min > 0 for kind = \"log\") and n >= 2.") from None


def optimize_settings(doc: Document) -> dict:
    """The ``[optimize]`` section's values, checked, with defaults."""
    from .optimization.structure import BOUNDS, CLASSES

    out = dict(OPTIMIZE_DEFAULTS)
    out["class"] = doc.choice("optimize.class", CLASSES, out["class"])
    out["bounds"] = doc.choice("optimize.bounds", BOUNDS, out["bounds"])
    out["b_max"] = doc.number("optimize.b_max", out["b_max"], positive=True, maximum=B_MAX_MAX,
                              why=" (J does not depend on the scale of B; the algebra overflows)")
    for key in ("seed", "swarm", "iterations", "restarts"):
        out[key] = doc.number(f"optimize.{key}", out[key], integer=True, minimum=0 if key == "seed" else 1)
    evaluations = out["swarm"] * (out["iterations"] + 1) * out["restarts"]
    key = "optimize." + max(("swarm", "iterations", "restarts"),  # the one furthest above its default
                            key=lambda k: out[k] / OPTIMIZE_DEFAULTS[k])
    doc.within_limit("swarm_evaluations", LIMITS["swarm_evaluations"], evaluations, key,
                     "optimize.swarm x (iterations + 1) x restarts (cost evaluations of the swarm)",
                     "use a smaller swarm, fewer iterations or fewer restarts")
    return out


def _known_keys(doc: Document) -> None:
    if "study" in doc.data and "components" not in doc.data:
        raise doc.error("is a study file, not a system config.", "study",
                        "run it with `telecosim study`.")
    doc.check_keys("", doc.data, TOP_LEVEL_KEYS)
    for table, allowed in TABLE_KEYS.items():
        doc.table(table, allowed)
    for table in ("checks", "experiment", "compare"):  # tables: their readers check the rest
        doc.table(table)


def _validate(doc: Document) -> System:
    """Validate a loaded :class:`~orchestrator.config.Document` into a :class:`System`."""
    _known_keys(doc)
    simulation = _simulation(doc)
    components = _components(doc)
    connections = _connections(doc, components)
    _check_scattering_pairs(doc, components, connections)
    _check_tdpa_lanes(doc, components, connections)
    record = _record(doc, components, connections)
    out = doc.get("output.dir")
    if out is not None and not isinstance(out, str):
        raise doc.error("must be a path string.", "output.dir", 'write dir = "out/section5".')
    system = System(doc=doc, components=components, connections=connections, record=record,
                    output_dir=Path(out) if out else None, **asdict(simulation),
                    export=read_export(doc, components, connections, record),
                    fast_groups=_fast_groups(doc, components, connections, simulation.n_steps,
                                             simulation.method),
                    realtime=_realtime(doc))
    _check_record_size(doc, system)
    # the tables this run does not use are checked too, with the errors of the commands that
    # use them (`analyze`, `check`): a config is valid for every command or for none
    if doc.get("grid") is not None or doc.get("environment_family") is not None:
        grid_settings(doc)
    if doc.get("optimize") is not None:
        optimize_settings(doc)
    read_checks(doc, VARIABLE_TABLES)  # as written: `check` validates them against the system
    if system.export.left_out:
        system.warnings.append(left_out_warning(doc, components, system.export.left_out))
    connected = {c.target for c in connections}
    for comp in components.values():
        for port in comp.interface.of("input"):
            if (comp.name, port.name) not in connected and port.name not in comp.values:
                message = (f"{doc.path or '<config>'}: input {comp.name}.{port.name} is not connected; "
                           f"its start value {comp.value(port.name)!r} is used (set "
                           f"{comp.key}.{port.name} to silence this).")
                system.warnings.append(message)
    return system
