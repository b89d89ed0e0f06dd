"""Component variable specs: the one source of truth of every FMU's interface.

Each ``components/<Name>/spec.toml`` lists the model's variables. From it this module makes
both the FMU's ``modelDescription.xml`` and the C header ``vr.h`` (value references and
accessor macros), so the two can never disagree.

A parameter may declare the values its FMU accepts whatever the other parameters are:
``min``/``max`` (Real or Integer, inclusive; written into the ``modelDescription.xml`` as FMI
``min``/``max``) and ``min_exclusive = true`` (``value > min``); a choice from a fixed list is
an ``Enumeration`` with ``items`` (its values 1, 2, ...; a config names the item).
:mod:`orchestrator.system` checks every config value against them before anything runs, so
``run``, ``analyze``, ``optimize`` and studies refuse the same values, with the file and line;
the FMU's own checks (``model_setup``) stay its defence against other importers, and
``tests/test_spec_constraints.py`` checks that each declaration agrees with them.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

from .paths import COMPONENTS_DIR


TYPES = ("Real", "Integer", "Boolean", "String")
"""The FMI 2.0 base types: one value-reference space and one storage array each."""
ENUMERATION = "Enumeration"
"""A choice from a fixed list: its items are numbered 1, 2, ... in the spec's order; stored,
set and read as an Integer (``fmi2SetInteger`` refuses a value that is not an item)."""


def base_type(vtype: str) -> str:
    """The FMI 2.0 base type a variable's type is stored and accessed as."""
    return "Integer" if vtype == ENUMERATION else vtype
CAUSALITIES = ("parameter", "calculatedParameter", "input", "output", "local")
#: The parameters of M a ScatteringLeft or ScatteringRight reads in each ``mode`` (the others
#: it ignores; the items of ``mode`` in their spec.toml). A pair of blocks shares them.
MODE_PARAMETERS = {"generalized": ("b11", "b12", "b21", "b22", "theta"), "wave": ("b",)}

# SI base-unit exponents (FMI 2.0 BaseUnit attributes) of every unit a spec may use.
UNITS = {
    "s": {"s": 1},
    "m": {"m": 1},
    "kg": {"kg": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "J": {"kg": 1, "m": 2, "s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "Hz": {"s": -1},
    "1/m": {"m": -1},
    "1": {},
}


class SpecError(Exception):
    """A malformed component spec (a developer's mistake, reported with the file)."""


@dataclass
class Variable:
    name: str
    type: str
    causality: str
    variability: str
    start: object
    unit: str | None
    description: str
    depends: list = field(default_factory=list)
    vr: int = 0
    min: float | None = None       # Real/Integer: the smallest accepted value
    max: float | None = None       # Real/Integer: the largest accepted value
    min_exclusive: bool = False    # ``value > min`` rather than ``value >= min``
    items: list = field(default_factory=list)
    """Enumeration: ``(name, description)`` of each item, the values 1, 2, ... in order."""
    type_name: str = ""
    """Enumeration: the name of its ``SimpleType`` in the modelDescription.xml."""
    depends_when: list = field(default_factory=list)
    """Output: ``(when, depends)`` pairs, ``when`` a ``{parameter: item value}`` of Enumeration
    parameters: where all of them hold, the output depends on ``depends`` only (a subset of
    :attr:`depends`, which the modelDescription.xml declares for every setting); see
    :func:`depends_for`."""

    def item_value(self, name: str) -> int:
        """The value of the item ``name`` (KeyError when it is not one)."""
        for value, (item, _) in enumerate(self.items, start=1):
            if item == name:
                return value
        raise KeyError(name)


@dataclass
class Spec:
    name: str
    description: str
    variables: list
    can_interpolate_inputs: bool = False
    path: Path | None = None
    common: list = field(default_factory=list)
    """Shared C files the component is built from besides the runtime: names in
    ``components/common`` without suffix (``[model] common`` of the spec)."""
    can_get_fmu_state: bool = True
    """Whether the runtime's FMU-state functions can copy the model's state (``[model]
    can_get_fmu_state``; false for a model that holds other FMUs, e.g. the system FMU)."""
    can_handle_variable_step: bool = True
    """``canHandleVariableCommunicationStepSize`` of the modelDescription.xml."""
    default_experiment: tuple = (0.0, 1.0, 0.001)
    """``(startTime, stopTime, stepSize)`` of the DefaultExperiment."""
    naming: str = "flat"
    """``variableNamingConvention``: ``flat`` or ``structured`` (``instance.variable``)."""
    fixed_guid: str | None = None
    """The GUID when it is not derived from the spec file (a generated spec)."""
    parameters_of: str | None = None
    """``[model] parameters_of``: the shipped component whose parameters this one declares
    too, by reference (before its own variables, in that component's order): the DevicePort
    takes the HSI's, so that an operator config swaps one for the other in one line."""

    def by_name(self, name: str) -> Variable:
        for variable in self.variables:
            if variable.name == name:
                return variable
        raise KeyError(name)

    def of(self, causality: str) -> list:
        return [v for v in self.variables if v.causality == causality]

    def defaults(self) -> dict:
        """Start values of the parameters, by name."""
        return {v.name: v.start for v in self.variables if v.causality == "parameter"}

    @property
    def guid(self) -> str:
        if self.fixed_guid:
            return self.fixed_guid
        text = self.path.read_bytes() if self.path else self.name.encode()
        if self.parameters_of:  # the referenced parameters are part of the interface
            text += load_spec(self.parameters_of).path.read_bytes()
        digest = hashlib.md5(text).hexdigest()
        return f"{{{digest[:8]}-{digest[8:12]}-{digest[12:16]}-{digest[16:20]}-{digest[20:32]}}}"


@functools.cache
def _component_names() -> tuple[str, ...]:
    return tuple(sorted(p.parent.name for p in COMPONENTS_DIR.glob("*/spec.toml")))


def component_names() -> list[str]:
    """Names of all components (folders of ``components/`` holding a ``spec.toml``)."""
    return list(_component_names())


def load_spec(name_or_path: str | Path) -> Spec:
    """Load and check a component spec by component name or path to its ``spec.toml``.

    Each file is parsed once per process (the shipped components do not change while
    telecosim runs); treat the result as read-only."""
    if isinstance(name_or_path, str) and name_or_path in _component_names():
        return _shipped_spec(name_or_path)
    path = Path(name_or_path)
    if not path.suffix:
        path = COMPONENTS_DIR / str(name_or_path) / "spec.toml"
    if not path.is_file():
        raise SpecError(f"no component spec at {path}; known components: {', '.join(component_names())}")
    return _parse_spec(path.resolve())


def assign_value_references(variables: list) -> list:
    """Number ``variables`` in order, one counter per FMI base type (``vr`` set in place)."""
    counters = dict.fromkeys(TYPES, 0)
    for variable in variables:
        variable.vr = counters[base_type(variable.type)]
        counters[base_type(variable.type)] += 1
    return variables


@functools.cache
def _shipped_spec(name: str) -> Spec:
    """A shipped component's spec by name (its path resolved once: a study resolves every
    component of every point)."""
    return _parse_spec((COMPONENTS_DIR / name / "spec.toml").resolve())


@functools.cache
def _parse_spec(path: Path) -> Spec:
    """The spec in ``path``, parsed and checked."""
    raw = tomllib.loads(path.read_text())
    model = raw.get("model", {})
    variables = []
    for entry in raw.get("variable", []):
        vtype = entry.get("type", "Real")
        causality = entry.get("causality")
        if "name" not in entry or vtype not in (*TYPES, ENUMERATION) or causality not in CAUSALITIES:
            raise SpecError(f"{path}: variable {entry.get('name')}: bad type or causality")
        default_variability = {"parameter": "fixed", "calculatedParameter": "fixed"}.get(
            causality, "continuous" if vtype == "Real" else "discrete")
        unit = entry.get("unit")
        if unit is not None and unit not in UNITS:
            raise SpecError(f"{path}: variable {entry['name']}: unknown unit {unit!r}")
        if "choices" in entry:
            raise SpecError(f"{path}: variable {entry['name']}: a choice from a list is "
                            'type = "Enumeration" with items = [{ name = ..., description = ... }, ...]')
        if vtype == ENUMERATION:
            items = entry.get("items")
            if (not isinstance(items, list) or not items
                    or not all(isinstance(i, dict) and isinstance(i.get("name"), str) for i in items)):
                raise SpecError(f"{path}: variable {entry['name']}: an Enumeration needs items = "
                                "[{ name = ..., description = ... }, ...]")
            variable = Variable(name=entry["name"], type=vtype, causality=causality,
                                variability=entry.get("variability", default_variability), start=0,
                                unit=None, description=entry.get("description", ""),
                                items=[(i["name"], i.get("description", "")) for i in items],
                                type_name=f"{model.get('name', path.parent.name)}.{entry['name']}")
            try:
                variable.start = variable.item_value(entry.get("start", items[0]["name"]))
            except KeyError:
                raise SpecError(f"{path}: variable {entry['name']}: start {entry.get('start')!r} is "
                                "not one of its items") from None
            variables.append(variable)
            continue
        variables.append(Variable(
            name=entry["name"], type=vtype, causality=causality,
            variability=entry.get("variability", default_variability),
            start=entry.get("start", {"Real": 0.0, "Integer": 0, "Boolean": False, "String": ""}[vtype]),
            unit=unit, description=entry.get("description", ""),
            depends=list(entry.get("depends", [])), min=entry.get("min"),
            max=entry.get("max"), min_exclusive=bool(entry.get("min_exclusive", False)),
            depends_when=entry.get("depends_when", [])))
        _check_constraints(path, variables[-1])
    variables = _referenced_parameters(path, model) + variables
    assign_value_references(variables)
    names = [v.name for v in variables]
    if len(set(names)) != len(names):
        raise SpecError(f"{path}: duplicate variable names")
    common = model.get("common", [])
    if not isinstance(common, list) or not all(isinstance(name, str) for name in common):
        raise SpecError(f"{path}: [model] common must be a list of names of files in components/common")
    spec = Spec(name=model.get("name", path.parent.name), description=model.get("description", ""),
                variables=variables, can_interpolate_inputs=model.get("can_interpolate_inputs", False),
                path=path, common=common, can_get_fmu_state=model.get("can_get_fmu_state", True),
                parameters_of=model.get("parameters_of"))
    inputs = {v.name for v in spec.of("input")}
    for output in spec.of("output"):
        unknown = set(output.depends) - inputs
        if unknown:
            raise SpecError(f"{path}: output {output.name} depends on unknown inputs {sorted(unknown)}")
        output.depends_when = _depends_rules(path, spec, output)
    return spec


def _referenced_parameters(path: Path, model: dict) -> list:
    """Copies of the parameters of the shipped component ``[model] parameters_of`` names
    (none without it), their Enumerations' types renamed for this model."""
    source = model.get("parameters_of")
    if source is None:
        return []
    if source not in _component_names() or source == path.parent.name:
        raise SpecError(f"{path}: [model] parameters_of must name another shipped component "
                        f"({', '.join(component_names())}), not {source!r}")
    spec = _shipped_spec(source)
    if spec.parameters_of:
        raise SpecError(f"{path}: [model] parameters_of = {source!r} declares its parameters by "
                        "reference itself: name the component that declares them")
    name = model.get("name", path.parent.name)
    return [dataclasses.replace(v, type_name=f"{name}.{v.name}" if v.type_name else "")
            for v in spec.of("parameter")]


def _depends_rules(path: Path, spec: Spec, output: Variable) -> list:
    """An output's ``depends_when = [{ when = { parameter = "item", ... }, depends = [...] }]``,
    checked and as ``[(when, depends)]`` with the items' values."""
    rules = output.depends_when
    if not isinstance(rules, list):
        raise SpecError(f"{path}: output {output.name}: depends_when must be a list of "
                        "{ when = { parameter = \"item\" }, depends = [...] }")
    checked = []
    for rule in rules:
        if (not isinstance(rule, dict) or set(rule) != {"when", "depends"}
                or not isinstance(rule["when"], dict) or not rule["when"]
                or not isinstance(rule["depends"], list)):
            raise SpecError(f"{path}: output {output.name}: each depends_when entry is "
                            "{ when = { parameter = \"item\" }, depends = [...] }")
        when = {}
        for name, item in rule["when"].items():
            try:
                parameter = spec.by_name(name)
                if parameter.causality != "parameter" or parameter.type != ENUMERATION:
                    raise KeyError(name)
                when[name] = parameter.item_value(item)
            except KeyError:
                raise SpecError(f"{path}: output {output.name}: depends_when needs an item of an "
                                f"Enumeration parameter, not {name} = {item!r}") from None
        if not set(rule["depends"]) <= set(output.depends):
            raise SpecError(f"{path}: output {output.name}: depends_when's depends must be a "
                            f"subset of its depends {output.depends}")
        checked.append((when, tuple(rule["depends"])))
    return checked


def depends_for(spec: Spec, output: Variable, values: dict) -> tuple:
    """The inputs ``output`` of ``spec`` depends on directly at the parameter ``values``
    (``{name: value}``, an Enumeration's as its item value; a missing one at its start): the
    ``depends`` of the first rule of its ``depends_when`` that holds, else its ``depends``.

    The ``modelDescription.xml`` can only declare the dependencies of every setting at once (FMI
    2.0's ``ModelStructure`` is static): there an output declares :attr:`Variable.depends`, true
    whatever the parameters. The orchestrator knows the parameters of each instance of a shipped
    component and plans with the tighter set (:mod:`orchestrator.system`)."""
    for when, depends in output.depends_when:
        if all(values.get(name, spec.by_name(name).start) == value for name, value in when.items()):
            return depends
    return tuple(output.depends)


def _check_constraints(path: Path, v: Variable) -> None:
    """A spec's declared constraints are well formed and its start value meets them."""
    if (v.min is not None or v.max is not None or v.min_exclusive) and v.type not in ("Real", "Integer"):
        raise SpecError(f"{path}: variable {v.name}: min/max only apply to Real and Integer "
                        "(a choice from a list is an Enumeration with items)")
    if v.min_exclusive and v.min is None:
        raise SpecError(f"{path}: variable {v.name}: min_exclusive needs min")
    if violation(v, v.start):
        raise SpecError(f"{path}: variable {v.name}: start {v.start!r} {violation(v, v.start)}")


def item_names(v) -> list:
    """The names of an Enumeration's items, in order (``v``: a :class:`Variable`, whose items
    are ``(name, description)``, or an :class:`orchestrator.system.Port`, ``(name, value,
    description)``); empty for any other type."""
    return [item[0] for item in getattr(v, "items", ())]


def violation(v, value) -> str | None:
    """What is wrong with ``value`` for the declared constraints of ``v`` (None: accepted).

    ``v`` is a :class:`Variable` or anything with its ``items``, ``min``, ``max`` and
    ``min_exclusive`` (an :class:`orchestrator.system.Port`): the one place these declarations
    are interpreted, for the spec's own start values and for every config value. An
    Enumeration's value is the name of one of its items (a config writes names)."""
    names = item_names(v)
    if names:
        return None if value in names else f"must be one of {', '.join(names)}"
    if v.min is not None and (value <= v.min if v.min_exclusive else value < v.min):
        return f"must be {'>' if v.min_exclusive else '>='} {v.min:g}"
    if v.max is not None and value > v.max:
        return f"must be <= {v.max:g}"
    return None


def _number_text(variable: Variable, value) -> str:
    return repr(float(value)) if variable.type == "Real" else str(int(value))


def _bool(value: bool) -> str:
    return "true" if value else "false"


def _start_text(variable: Variable) -> str:
    if variable.type == "Boolean":
        return "true" if variable.start else "false"
    if variable.type == "Real":
        return repr(float(variable.start))
    return str(variable.start)


def model_description(spec: Spec, source_files=()) -> str:
    """The FMI 2.0 ``modelDescription.xml`` of a spec; ``source_files`` (names in the FMU's
    ``sources/`` folder) are listed as ``<SourceFiles>`` so other tools can rebuild it."""
    used_units = sorted({v.unit for v in spec.variables if v.unit})
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<fmiModelDescription fmiVersion="2.0"',
        f'  modelName={quoteattr(spec.name)}',
        f'  guid="{spec.guid}"',
        f'  description={quoteattr(spec.description)}',
        '  generationTool="telecosim"',
        f'  variableNamingConvention="{spec.naming}"',
        '  numberOfEventIndicators="0">',
        f'  <CoSimulation modelIdentifier="{spec.name}" '
        f'canHandleVariableCommunicationStepSize="{_bool(spec.can_handle_variable_step)}"',
        f'    canInterpolateInputs="{_bool(spec.can_interpolate_inputs)}"',
        f'    maxOutputDerivativeOrder="0" canGetAndSetFMUstate="{_bool(spec.can_get_fmu_state)}" '
        f'canSerializeFMUstate="{_bool(spec.can_get_fmu_state)}"',
        '    canNotUseMemoryManagementFunctions="true" providesDirectionalDerivative="false"'
        + (">" if source_files else "/>"),
    ]
    if source_files:
        lines.append("    <SourceFiles>")
        lines += [f"      <File name={quoteattr(name)}/>" for name in source_files]
        lines += ["    </SourceFiles>", "  </CoSimulation>"]
    if used_units:
        lines.append("  <UnitDefinitions>")
        for unit in used_units:
            exps = " ".join(f'{k}="{v}"' for k, v in UNITS[unit].items())
            lines.append(f'    <Unit name="{escape(unit)}"><BaseUnit {exps}/></Unit>')
        lines.append("  </UnitDefinitions>")
    enumerations = [v for v in spec.variables if v.type == ENUMERATION]
    if enumerations:
        lines.append("  <TypeDefinitions>")
        for variable in enumerations:
            lines.append(f"    <SimpleType name={quoteattr(variable.type_name)}"
                         + (f" description={quoteattr(variable.description)}>" if variable.description else ">"))
            lines.append("      <Enumeration>")
            for value, (item, text) in enumerate(variable.items, start=1):
                lines.append(f'        <Item name={quoteattr(item)} value="{value}"'
                             + (f" description={quoteattr(text)}/>" if text else "/>"))
            lines += ["      </Enumeration>", "    </SimpleType>"]
        lines.append("  </TypeDefinitions>")
    lines += [
        "  <LogCategories>",
        '    <Category name="logStatusError" description="errors: bad parameters or inputs"/>',
        '    <Category name="logStatusWarning" description="warnings"/>',
        '    <Category name="logEvents" description="initialisation, reset and state events"/>',
        '    <Category name="logAll" description="everything"/>',
        "  </LogCategories>",
        '  <DefaultExperiment startTime="{!r}" stopTime="{!r}" stepSize="{!r}"/>'.format(
            *map(float, spec.default_experiment)),
        "  <ModelVariables>",
    ]
    index = {}
    for i, variable in enumerate(spec.variables, start=1):
        index[variable.name] = i
        attrs = (f'name={quoteattr(variable.name)} valueReference="{variable.vr}" '
                 f'causality="{variable.causality}" variability="{variable.variability}"')
        if variable.description:
            attrs += f" description={quoteattr(variable.description)}"
        has_start = variable.causality in ("parameter", "input")
        if not has_start:  # output, local, calculatedParameter
            attrs += ' initial="calculated"'
        type_attrs = f' unit="{escape(variable.unit)}"' if (variable.unit and variable.type == "Real") else ""
        for bound in ("min", "max"):  # FMI's min/max are inclusive: min_exclusive is stricter
            if getattr(variable, bound) is not None:
                type_attrs += f' {bound}="{_number_text(variable, getattr(variable, bound))}"'
        if variable.type == ENUMERATION:
            type_attrs += f" declaredType={quoteattr(variable.type_name)}"
        if has_start:
            type_attrs += f" start={quoteattr(_start_text(variable))}"
        lines.append(f"    <!-- index {i} -->")
        lines.append(f"    <ScalarVariable {attrs}><{variable.type}{type_attrs}/></ScalarVariable>")
    lines.append("  </ModelVariables>")
    lines.append("  <ModelStructure>")
    outputs = spec.of("output")
    if outputs:
        lines.append("    <Outputs>")
        for output in outputs:
            deps = " ".join(str(index[d]) for d in output.depends)
            kinds = " ".join("dependent" for _ in output.depends)
            extra = f' dependencies="{deps}" dependenciesKind="{kinds}"' if output.depends else ' dependencies=""'
            lines.append(f'      <Unknown index="{index[output.name]}"{extra}/>')
        lines.append("    </Outputs>")
        lines.append("    <InitialUnknowns>")
        # outputs and calculated parameters (FMI 2.0 sec. 2.2.8), in index order
        for unknown in sorted(outputs + spec.of("calculatedParameter"), key=lambda v: index[v.name]):
            deps = [index[d] for d in unknown.depends]
            deps += [index[p.name] for p in spec.of("parameter")]
            lines.append(f'      <Unknown index="{index[unknown.name]}" dependencies="{" ".join(map(str, sorted(deps)))}"/>')
        lines.append("    </InitialUnknowns>")
    lines.append("  </ModelStructure>")
    lines.append("</fmiModelDescription>")
    return "\n".join(lines) + "\n"


def c_header(spec: Spec) -> str:
    """The C header ``vr.h``: counts, value references, start values and accessors; for each
    Enumeration its items' values (``MODE_WAVE``: the variable and item names in capitals)
    and, per Integer variable, the range ``fmi2SetInteger`` accepts and the items' names."""
    of = lambda t: [v for v in spec.variables if base_type(v.type) == t]  # noqa: E731 (vr order)
    out = [f"/* Generated by telecosim from {spec.name}/spec.toml: do not edit. */",
           "#ifndef TELECOSIM_VR_H", "#define TELECOSIM_VR_H",
           f'#define MODEL_IDENTIFIER_STRING "{spec.name}"',
           f'#define MODEL_GUID "{spec.guid}"']
    if not spec.can_get_fmu_state:
        out.append("#define MODEL_NO_FMU_STATE 1  /* [model] can_get_fmu_state = false */")
    for t, prefix in zip(TYPES, ("R", "I", "B", "S")):
        out.append(f"#define N_{prefix} {len(of(t))}")
    for v in spec.variables:  # (a name that is not a C identifier has no macro)
        prefix = {"Real": "R", "Integer": "I", "Boolean": "B", "String": "S"}[base_type(v.type)]
        if re.fullmatch(r"[A-Za-z_]\w*", v.name):
            out.append(f"#define VR_{v.name} {v.vr}  /* {prefix}: {v.causality} {v.unit or ''} */")
        for value, (item, _) in enumerate(v.items, start=1):
            out.append(f"#define {_c_constant(v.name, item)} {value}")
    for t, prefix in (("Real", "R"), ("Integer", "I"), ("Boolean", "B")):
        values = [_c_literal(v) for v in of(t)] or ["0"]
        out.append(f"#define START_{prefix} {{{', '.join(values)}}}")
    strings = [_c_string(v.start) for v in of("String")] or ['""']
    out.append(f"#define START_S {{{', '.join(strings)}}}")
    for t, prefix in zip(TYPES, ("R", "I", "B", "S")):
        names = [_c_string(v.name) for v in of(t)] or ['""']
        out.append(f"#define NAMES_{prefix} {{{', '.join(names)}}}")
        kinds = [str(CAUSALITIES.index(v.causality)) for v in of(t)] or ["0"]
        out.append(f"#define CAUSALITY_{prefix} {{{', '.join(kinds)}}}")
    ranges = [(1, len(v.items)) if v.items else ("INT_MIN", "INT_MAX") for v in of("Integer")]
    out.append(f"#define MIN_I {{{', '.join(str(lo) for lo, _ in ranges) or '0'}}}")
    out.append(f"#define MAX_I {{{', '.join(str(hi) for _, hi in ranges) or '0'}}}")
    items = [_c_string(", ".join(f"{k} {name}" for k, (name, _) in enumerate(v.items, start=1)))
             for v in of("Integer")] or ['""']
    out.append(f"#define ITEMS_I {{{', '.join(items)}}}")
    out.append("#endif")
    return "\n".join(out) + "\n"


def _c_constant(variable: str, item: str) -> str:
    """The C name of an Enumeration item's value: ``MODE_WAVE``."""
    return re.sub(r"\W", "_", f"{variable}_{item}").upper()


def _c_string(text: str) -> str:
    """``text`` as a C string literal."""
    escaped = text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    return f'"{escaped}"'


def _c_literal(variable: Variable) -> str:
    if variable.type == "Real":
        return repr(float(variable.start))
    return str(int(variable.start))
