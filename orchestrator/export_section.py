"""The ``[export]`` table of a system config: the interface of the system as one FMU.

:func:`read_export` reads it with the system (:func:`orchestrator.system.load_system`, which
keeps the result in ``System.export``), so that every command refuses a mistake in it; the
system FMU (:mod:`orchestrator.system_fmu`) is built from it. ``inputs`` are free inputs of the
instances (default: all), ``outputs`` recorded signals or connected inputs (default: the
recorded outputs), ``parameters`` named parameters of the instances, each setting one or more
of one type and value. A parameter its scattering block's ``mode`` ignores is left out
(:attr:`Export.left_out`, a warning of the system, :func:`left_out_warning`). Every mistake is a
:class:`~orchestrator.config.ConfigError` naming the file, key and fix.

This module is of the co-simulation layer and imports no :mod:`orchestrator.system` (which
imports it): the instances are passed in.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from .config import Document
from .graph import scattering_pairs
from .spec import MODE_PARAMETERS, load_spec

#: A name of the system FMU's variables: "T1", "channel.T1".
EXPORT_NAME_RE = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")


@dataclass(frozen=True)
class ExportPort:
    """One variable of the system FMU (``[export]``): its name, type and causality there, and
    the variables of the instances it stands for (an input: one free input; an output: one
    signal; a parameter: every parameter it sets, all to its value)."""

    name: str
    type: str
    causality: str
    targets: tuple  # of (instance, variable)
    start: object
    unit: str | None
    description: str
    items: tuple = ()  # an Enumeration's, as orchestrator.system.Port.items
    type_name: str = ""


@dataclass
class Export:
    """The interface of the system as one FMU (``[export]``, :mod:`orchestrator.system_fmu`)."""

    inputs: list
    outputs: list
    parameters: list
    #: the exported parameters its blocks' ``mode`` ignores, left out of ``parameters``
    #: (:func:`_ignored_by_mode`; a warning of the system)
    left_out: list = field(default_factory=list)

    @property
    def ports(self) -> list:
        return self.parameters + self.inputs + self.outputs


def _signal(doc: Document, components: dict, key: str, text) -> tuple:
    """``"instance.variable"`` of an ``[export]`` list, checked to name a variable."""
    if not isinstance(text, str) or "." not in text:
        raise doc.error(f"{text!r} is not an \"instance.variable\" string.", key,
                        'write e.g. "channel.T1".')
    inst, _, var = text.partition(".")
    if inst not in components:
        raise doc.error(f"unknown instance {inst!r} in {text!r}.", key,
                        f"use one of {', '.join(components)}.")
    if var not in components[inst].interface.ports:
        raise doc.error(f"{components[inst].interface.model} (instance {inst!r}) has no variable "
                        f"{var!r}.", key, f"use one of {', '.join(components[inst].interface.ports)}.")
    return inst, var


def _string_list(doc: Document, key: str, example: str) -> list | None:
    value = doc.get(key)
    if value is None:
        return None
    if not isinstance(value, list):
        raise doc.error("must be an array of \"instance.variable\" strings.", key,
                        f"write {key.split('.')[-1]} = [{example}].")
    return value


def read_export(doc: Document, components: dict, connections: list, record: list) -> Export:
    """The ``[export]`` table: the system FMU's inputs, outputs and parameters (all checked)
    of the instances ``components`` (:class:`orchestrator.system.Component`), their
    ``connections`` and the ``record``ed signals (the default outputs)."""
    connected = {c.target for c in connections}
    sources = {c.target: c.source for c in connections}
    free = [(c.name, p.name) for c in components.values() for p in c.interface.of("input")
            if (c.name, p.name) not in connected]

    def port(signal, name, causality, targets, start=None):
        p = components[signal[0]].interface.ports[signal[1]]
        value = components[signal[0]].value(signal[1]) if start is None else start
        return ExportPort(name, p.type, causality, tuple(targets), value, p.unit,
                          f"{signal[0]}.{signal[1]}", p.items, p.type_name)

    inputs = []
    listed = _string_list(doc, "export.inputs", '"channel.d"')
    for text in (listed if listed is not None else [f"{i}.{v}" for i, v in free]):
        signal = _signal(doc, components, "export.inputs", text)
        kind = components[signal[0]].interface.ports[signal[1]]
        if signal not in free:
            why = "a connected input" if signal in connected else f"an {kind.causality}"
            raise doc.error(f"{text!r} is {why}, not a free input of the system.", "export.inputs",
                            f"list unconnected inputs only: {', '.join(f'{i}.{v}' for i, v in free) or '(none)'}.")
        if kind.type != "Real":
            raise doc.error(f"{text!r} is {kind.type}: only Real inputs can be inputs of the system FMU.",
                            "export.inputs", "set it as a value in its [components] table instead.")
        inputs.append(port(signal, text, "input", [signal]))
    outputs = []
    listed = _string_list(doc, "export.outputs", '"hsi.xdot_m"')
    default = [f"{i}.{v}" for i, v in record if components[i].interface.ports[v].causality == "output"
               or (i, v) in connected]
    for text in (listed if listed is not None else default):
        signal = _signal(doc, components, "export.outputs", text)
        kind = components[signal[0]].interface.ports[signal[1]]
        if kind.type != "Real" or not (kind.causality == "output" or signal in connected):
            raise doc.error(f"{text!r} is not a Real output or connected input.", "export.outputs",
                            "list outputs of the instances (or inputs fed by a connection).")
        outputs.append(port(signal, text, "output", [sources.get(signal, signal)]))
    parameters = []
    raw = doc.get("export.parameters", {})
    if isinstance(raw, list):
        for text in raw:
            if not isinstance(text, str):
                raise doc.error(f"{text!r} is not an \"instance.parameter\" string.",
                                "export.parameters", 'write e.g. parameters = ["channel.T1"].')
        raw = {text: text for text in raw}
    if not isinstance(raw, dict):
        raise doc.error("must be a table (name = \"instance.parameter\" or a list of them) or an "
                        "array of \"instance.parameter\" strings.", "export.parameters",
                        '[export.parameters] with e.g. T1 = "channel.T1", b = ["scattering_l.b", '
                        '"scattering_r.b"].')
    for name, targets in raw.items():
        key = f"export.parameters.{name}" if isinstance(doc.get("export.parameters"), dict) else "export.parameters"
        if not isinstance(name, str) or not EXPORT_NAME_RE.match(name):
            raise doc.error(f"{name!r} is not a variable name.", key,
                            "use letters, digits and underscores, parts joined by dots.")
        targets = [targets] if isinstance(targets, str) else targets
        if not isinstance(targets, list) or not targets:
            raise doc.error("must name one \"instance.parameter\" or a list of them.", key,
                            f'write {name} = "channel.T1" or {name} = ["scattering_l.b", "scattering_r.b"].')
        signals = [_signal(doc, components, key, t) for t in targets]
        kinds = [components[i].interface.ports[v] for i, v in signals]
        for (i, v), kind in zip(signals, kinds):
            if kind.causality != "parameter":
                raise doc.error(f"{i}.{v} is an {kind.causality}, not a parameter.", key,
                                "expose parameters only (free inputs are the system's inputs).")
            if v in _structural_parameters(components[i]):
                raise doc.error(f"{i}.{v} decides which outputs of {i} depend directly on its "
                                "inputs, so the algebraic loops the system FMU's plan solves: an "
                                "importer cannot change it.", key,
                                f"leave it out of [export] parameters and set it in [components.{i}].")
        if len({k.type for k in kinds}) > 1:
            raise doc.error(f"{', '.join(targets)} have different types.", key,
                            "group parameters of one type.")
        values = [components[i].value(v) for i, v in signals]
        if any(value != values[0] for value in values):
            raise doc.error(f"{', '.join(targets)} have different values in the config "
                            f"({', '.join(map(repr, values))}).", key,
                            "give them the same value: one parameter sets them all.")
        parameters.append(port(signals[0], name, "parameter", signals, values[0]))
    ignored = _ignored_by_mode(components, parameters)
    parameters = [p for p in parameters if p not in ignored]
    shared = {n for names in MODE_PARAMETERS.values() for n in names} | {"mode"}
    for left, right in scattering_pairs(components, connections):
        for p in parameters:
            for a, b in ((left, right), (right, left)):
                for inst, var in p.targets:
                    if inst == a.name and var in shared and (b.name, var) not in p.targets:
                        raise doc.error(f"{p.name} sets {a.name}.{var} but not {b.name}.{var}: "
                                        "the pair must share M.", "export.parameters",
                                        f'set both with one parameter: {var} = ["{left.name}.{var}", '
                                        f'"{right.name}.{var}"].')
    names = [p.name for p in parameters + inputs + outputs]
    for name in names:
        if names.count(name) > 1:
            raise doc.error(f"{name!r} names two variables of the system FMU.", "export",
                            "give each exposed parameter a name of its own.")
    return Export(inputs, outputs, parameters, ignored)


def left_out_warning(doc: Document, components: dict, ignored: list) -> str:
    """The warning for the exported parameters left out of the system FMU
    (:func:`_ignored_by_mode`)."""
    return (f"{doc.path or '<config>'}: export.parameters: "
            + "; ".join(f"{p.name} sets {', '.join(f'{i}.{v}' for i, v in p.targets)}, which "
                        f"mode = {components[p.targets[0][0]].choice('mode')!r} ignores" for p in ignored)
            + ": left out of the system FMU (drop it from [export.parameters], or export the "
            "blocks' mode too).")


def _ignored_by_mode(components: dict, parameters: list) -> list:
    """The exported parameters that set only parameters of ``M`` their scattering blocks' ``mode``
    ignores (``MODE_PARAMETERS``: ``b`` in generalized mode, ``b11`` .. ``theta`` in wave mode),
    unless that mode is exported too (an importer may then switch to the mode that reads them)."""
    exported = {target for p in parameters for target in p.targets}

    def ignored(instance, name):
        component = components[instance]
        if (component.builtin not in ("ScatteringLeft", "ScatteringRight")
                or (instance, "mode") in exported):
            return False
        mode = component.choice("mode")
        return any(name in names for other, names in MODE_PARAMETERS.items() if other != mode)

    return [p for p in parameters if all(ignored(*target) for target in p.targets)]


def _structural_parameters(component) -> set:
    """The parameters of a shipped component's ``depends_when`` rules (none for an FMU file)."""
    if not component.builtin:
        return set()
    return {name for v in load_spec(component.builtin).of("output") for when, _ in v.depends_when
            for name in when}
