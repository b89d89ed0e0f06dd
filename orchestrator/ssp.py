"""System Structure and Parameterization (SSP 1.0) interchange of a system config.

:func:`export_ssp` writes a system config as an SSP package (``.ssp``, a zip archive):

- ``SystemStructure.ssd``: one ``System`` with a ``Component`` per instance
  (``type="application/x-fmu-sharedlibrary"``, ``source="resources/<Name>.fmu"``), its
  connectors (inputs, outputs and parameters, typed, with units), the connections, and a
  ``ParameterBinding`` per instance that the config gives values for;
- ``resources/<Name>.fmu``: every FMU used (once, however many instances use it);
- ``resources/<instance>.ssv``: the parameter values of an instance (or, with
  ``inline=True``, the same ``ParameterSet`` inline in the SSD).

Where the common SSP tools read them (docs/interop.md): the system carries OMSimulator's
annotation (``ssc:Annotation type="org.openmodelica"``, first in the system's annotations:
``oms:SimulationInformation/oms:FixedStepMaster`` with the communication step), which is where
OMSimulator takes the system's type from; SSP 1.0's ``DefaultExperiment`` has start and stop
but no step, so it carries telecosim's own annotation (``org.telecosim.config``) with the step
and every config key SSP cannot express (``[simulation]`` options, ``[record]``, ``[output]``,
``[export]``, ...) as TOML; other tools ignore it and :func:`import_ssp` restores it, so a config
survives the round trip. Parameter bindings say their type
(``application/x-ssp-parameter-set``); a String variable gets a connector only when the config
sets it (OMSimulator imports no String connectors, and ignores String values: the export warns).
An Enumeration (a choice: ``mode``, ``scheme``, ...) has an Integer connector and an Integer
value, its items listed in ``ssd:Enumerations`` (libcosim's SSP reader refuses Enumeration
connectors).
When the system has algebraic loops, the export warns (and says so in the system's
``description``) that the target master must iterate them. A multi-rate config
(``[simulation.substeps]``) is refused: SSP 1.0 has no way to say it (``telecosim export-fmu``
carries it).

:func:`import_ssp` reads an SSD (an ``.ssp`` package, or a ``.ssd`` file next to its FMUs) with FMI
2.0 co-simulation components into a config dict: components (an FMU built from
``components/<Name>`` whose GUID matches the current spec becomes ``fmu = "<Name>"``, any other
FMU a path), inline or ``.ssv`` parameter values, connections, start and stop, and the step (from
the annotation, else OMSimulator's, else ``step=``, else the FMUs' default experiments). Element names that are not
identifiers (``"Spring Damper"``) become instance names a config accepts (``Spring_Damper``). What a flat telecosim config
cannot express (nested systems, signal dictionaries, parameter mappings, connections with unit or
linear transformations, system-level connectors) is reported as a :class:`ConfigError`.
"""

from __future__ import annotations

import io
import math
import os
import re
import tomllib
import zipfile
from pathlib import Path, PurePosixPath

import tomlkit
from lxml import etree

from .config import ConfigError, load_toml
from .outputs import refuse_replacing_archive
from .paths import OutsideFolder, inside
from .system import load_system, show_warnings

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
TELECOSIM_NS = "urn:telecosim:ssp:1"
ANNOTATION = "org.telecosim.config"
# OMSimulator's vendor annotation: where it reads the system's type (a weakly coupled
# co-simulation, "wc", from its master's element) and the communication step
OMS_ANNOTATION = "org.openmodelica"
OMS_NS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"
FMU_TYPE = "application/x-fmu-sharedlibrary"
SSD_NAME = "SystemStructure.ssd"
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
SSP_TYPES = ("Real", "Integer", "Boolean", "String")
#: The first line of a config :func:`write_config` writes: telecosim replaces such a file again
#: without ``--force`` (it wrote it), and no other.
IMPORTED = "# Imported from an SSP package by telecosim import-ssp."


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _text(value) -> str:
    """A parameter value as XML schema text (doubles with repr: exact round trip)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


# ---------------------------------------------------------------- export

def _parameter_set(name: str, component, root_tag: str) -> etree._Element:
    pset = etree.Element(root_tag, nsmap={"ssv": NS["ssv"]}, version="1.0", name=name)
    params = etree.SubElement(pset, _q("ssv", "Parameters"))
    for pname, value in component.values.items():
        port = component.interface.ports[pname]
        param = etree.SubElement(params, _q("ssv", "Parameter"), name=pname)
        # an Enumeration's item as its value, an Integer: what every SSP tool reads
        etree.SubElement(param, _q("ssv", port.setter_type), value=_text(value))
    return pset


def _connector(parent, port, units: dict) -> None:
    kind = {"input": "input", "output": "output", "parameter": "parameter"}[port.causality]
    connector = etree.SubElement(parent, _q("ssd", "Connector"), name=port.name, kind=kind)
    attrs = {"unit": port.unit} if port.unit and port.type == "Real" and port.unit in units else {}
    # an Enumeration as what it is set with, an Integer: libcosim's SSP reader stops at an
    # Enumeration connector; its items are listed in ssd:Enumerations (docs/interop.md)
    etree.SubElement(connector, _q("ssc", port.setter_type), **attrs)


def _units_of(path: Path) -> dict:
    """``{unit name: BaseUnit attributes}`` declared in an FMU's modelDescription.xml."""
    from fmpy import read_model_description

    units = {}
    for unit in read_model_description(str(path)).unitDefinitions:
        base = unit.baseUnit
        attrs = {}
        if base is not None:
            attrs = {k: str(getattr(base, k)) for k in BASE_UNITS if getattr(base, k)}
            if base.factor != 1.0:
                attrs["factor"] = repr(float(base.factor))
            if base.offset != 0.0:
                attrs["offset"] = repr(float(base.offset))
        units[unit.name] = attrs
    return units


def _extra(data: dict) -> dict:
    """The config keys SSP does not express (kept in the annotation)."""
    extra = {k: v for k, v in data.items() if k not in ("components", "connections", "simulation")}
    simulation = {k: v for k, v in data.get("simulation", {}).items()
                  if k not in ("start", "stop", "step")}
    return {"simulation": simulation, **extra} if simulation else extra


def loop_warning(system) -> str | None:
    """What a master opening the SSP must do about the system's algebraic loops (None when it
    has none): iterate them at every communication point."""
    from .graph import feedthrough_graph, is_loop, strongly_connected

    nodes, edges = feedthrough_graph(system)
    loops = [comp for comp in strongly_connected(nodes, edges) if is_loop(comp, edges)]
    if not loops:
        return None
    size = ", ".join(str(len(comp)) for comp in loops)
    return (f"this system has {len(loops)} algebraic loop{'s' if len(loops) > 1 else ''} ({size} "
            "signals, direct feedthrough all round): the master must solve them at every "
            "communication step (OMSimulator iterates them; libcosim and other masters that do "
            "not iterate diverge). For such a master, export the system as one FMU that solves "
            "them: telecosim export-fmu.")


def _oms_annotation(ssd_system, system) -> None:
    """OMSimulator's annotation of the system: a weakly coupled system (``oms:FixedStepMaster``
    ``oms-ma``) at the config's communication step."""
    annotations = etree.SubElement(ssd_system, _q("ssd", "Annotations"))
    annotation = etree.SubElement(annotations, _q("ssc", "Annotation"), type=OMS_ANNOTATION)
    oms = etree.SubElement(annotation, f"{{{OMS_NS}}}Annotations", nsmap={"oms": OMS_NS})
    info = etree.SubElement(oms, f"{{{OMS_NS}}}SimulationInformation")
    etree.SubElement(info, f"{{{OMS_NS}}}FixedStepMaster", description="oms-ma",
                     stepSize=repr(float(system.step)), relativeTolerance=repr(float(system.loop_tolerance)))


def export_ssp(config, target, overrides=(), *, inline: bool = False, force: bool = False) -> Path:
    """Write a system config as an SSP 1.0 package.

    Parameters
    ----------
    config : str, Path, dict, Document or System
        The system config, validated first (:func:`orchestrator.system.load_system`). Its
        warnings and the export's (algebraic loops, String parameters) are shown once
        (:func:`orchestrator.system.show_warnings`).
    target : str or Path
        The ``.ssp`` file to write; one that exists is replaced when telecosim exported it
        (its SSD carries telecosim's annotation) or with ``force``.
    overrides : iterable of str
        ``DOTTED.PATH=VALUE`` overrides, applied before the export.
    inline : bool
        Put the parameter values inline in the SSD instead of one ``.ssv`` file per instance.
    force : bool
        Replace ``target`` whatever it is.

    Returns
    -------
    Path
        ``target``.

    Raises
    ------
    ConfigError
        For a config mistake (see :mod:`orchestrator.system`), and for a multi-rate config.
    BuildError
        When a component's FMU needs a rebuild that fails.
    """
    system = load_system(config, overrides)
    if system.fast_groups:
        raise system.doc.error(
            "SSP 1.0 has no multi-rate co-simulation: an SSD describes the system's components and "
            "connections, not how a master steps them, so the substeps of [simulation.substeps] "
            "(and the zero-order hold between the rates) would be lost in the package.",
            "simulation.substeps", "export the system as one FMU with `telecosim export-fmu` (it "
            "carries the whole plan, substeps included), or remove [simulation.substeps] to export "
            "the single-rate system.")
    target = Path(target)
    refuse_replacing_archive(target, SSD_NAME, TELECOSIM_NS.encode(), force, system.doc.path)
    resources, sources = _resources(system)
    units = {}
    for path in resources.values():
        units.update(_units_of(path))
    title = system.doc.path.stem if system.doc.path else "system"
    root = etree.Element(_q("ssd", "SystemStructureDescription"), nsmap={k: NS[k] for k in ("ssd", "ssc")},
                         version="1.0", name=title, generationTool="telecosim")
    ssd_system = etree.SubElement(root, _q("ssd", "System"), name=title)
    ssv_files, enumerations, used_units = _elements(ssd_system, system, sources, units, inline)
    if system.connections:
        connections = etree.SubElement(ssd_system, _q("ssd", "Connections"))
        for c in system.connections:
            etree.SubElement(connections, _q("ssd", "Connection"), startElement=c.source[0],
                             startConnector=c.source[1], endElement=c.target[0], endConnector=c.target[1])
    _oms_annotation(ssd_system, system)
    loops = loop_warning(system)
    if loops:
        ssd_system.set("description", loops)
    _enumerations_and_units(root, enumerations, {name: units[name] for name in used_units})
    _default_experiment(root, system)
    _write(target, root, ssv_files, resources)
    show_warnings(system.warnings + _export_warnings(system, loops))
    return target


def _resources(system) -> tuple:
    """The FMU files of the package, ``{archive name: file}`` (an FMU that several instances
    share once), and each instance's archive name, ``{instance: archive name}``; the shipped
    components' FMUs are built first where their sources changed."""
    from .build import build_component

    resources, by_path, sources = {}, {}, {}  # archive name -> file; file -> archive name
    for comp in system.components.values():
        path = build_component(comp.builtin).fmu if comp.builtin else comp.path
        key = Path(path).resolve()
        if key not in by_path:
            name, n = key.name, 1
            while f"resources/{name}" in resources:
                n += 1
                name = f"{key.stem}_{n}.fmu"
            by_path[key] = f"resources/{name}"
            resources[by_path[key]] = key
        sources[comp.name] = by_path[key]
    return resources, sources


def _elements(ssd_system, system, sources: dict, units: dict, inline: bool) -> tuple:
    """The SSD's ``Elements``: one ``Component`` per instance, its connectors and parameter
    bindings (inline, or one ``.ssv`` file each). Returns the ``.ssv`` files ``{archive name:
    ParameterSet}``, the enumerations ``{type name: items}`` and the units the connectors use."""
    elements = etree.SubElement(ssd_system, _q("ssd", "Elements"))
    ssv_files, enumerations, used_units = {}, {}, set()
    for comp in system.components.values():
        element = etree.SubElement(elements, _q("ssd", "Component"), name=comp.name, type=FMU_TYPE,
                                   source=sources[comp.name])
        connectors = etree.SubElement(element, _q("ssd", "Connectors"))
        for causality in ("input", "output", "parameter"):
            for port in comp.interface.of(causality):
                if port.type == "String" and port.name not in comp.values:
                    continue  # OMSimulator cannot import a String connector (docs/interop.md)
                if port.type == "Enumeration" and port.items:
                    enumerations[port.type_name] = port.items
                if port.type in SSP_TYPES or (port.type == "Enumeration" and port.items):
                    _connector(connectors, port, units)
                    if port.unit and port.type == "Real" and port.unit in units:
                        used_units.add(port.unit)
        if comp.values:
            bindings = etree.SubElement(element, _q("ssd", "ParameterBindings"))
            if inline:
                binding = etree.SubElement(bindings, _q("ssd", "ParameterBinding"), type=PARAMETER_SET_TYPE)
                holder = etree.SubElement(binding, _q("ssd", "ParameterValues"))
                holder.append(_parameter_set(comp.name, comp, _q("ssv", "ParameterSet")))
            else:
                name = f"resources/{comp.name}.ssv"
                etree.SubElement(bindings, _q("ssd", "ParameterBinding"), type=PARAMETER_SET_TYPE,
                                 source=name)
                ssv_files[name] = _parameter_set(comp.name, comp, _q("ssv", "ParameterSet"))
    return ssv_files, enumerations, used_units


def _export_warnings(system, loops: str | None) -> list:
    """What an SSP of ``system`` asks of the importing master or loses, beside the system's own
    warnings: its algebraic loops (``loops``, :func:`loop_warning`), the String parameters
    OMSimulator ignores."""
    where = system.doc.path or "<config>"
    warned = [f"{where}: {loops}"] if loops else []
    strings = [f"{c.name}.{p}" for c in system.components.values() for p, v in c.values.items()
               if c.interface.ports[p].type == "String"]
    if strings:
        warned.append(f"{where}: the String parameter(s) {', '.join(strings)} are bound in the SSP, "
                      "but OMSimulator ignores String parameter values (docs/interop.md).")
    return warned


def _enumerations_and_units(root, enumerations: dict, units: dict) -> None:
    """The SSD's ``Enumerations`` (``{type name: items}``) and ``Units`` (``{name: BaseUnit
    attributes}``), each sorted by name, where there are any."""
    if enumerations:
        holder = etree.SubElement(root, _q("ssd", "Enumerations"))
        for name, items in sorted(enumerations.items()):
            enumeration = etree.SubElement(holder, _q("ssc", "Enumeration"), name=name)
            for item, value, _ in items:
                etree.SubElement(enumeration, _q("ssc", "Item"), name=item, value=str(value))
    if units:
        units_element = etree.SubElement(root, _q("ssd", "Units"))
        for name in sorted(units):
            unit = etree.SubElement(units_element, _q("ssc", "Unit"), name=name)
            etree.SubElement(unit, _q("ssc", "BaseUnit"), **units[name])


def _default_experiment(root, system) -> None:
    """The SSD's ``DefaultExperiment``: start, stop, and telecosim's annotation (the step and
    what of the config the SSD does not carry, :func:`_extra`) that import-ssp reads back."""
    experiment = etree.SubElement(root, _q("ssd", "DefaultExperiment"),
                                  startTime=repr(float(system.start)), stopTime=repr(float(system.stop)))
    annotations = etree.SubElement(experiment, _q("ssd", "Annotations"))
    annotation = etree.SubElement(annotations, _q("ssc", "Annotation"), type=ANNOTATION)
    extra = etree.SubElement(annotation, f"{{{TELECOSIM_NS}}}Config", nsmap={"telecosim": TELECOSIM_NS},
                             step=repr(float(system.step)))
    extra.text = etree.CDATA(tomlkit.dumps(_extra(system.doc.data)))


def _write(target: Path, root, ssv_files: dict, resources: dict) -> None:
    """The package: the SSD, the ``.ssv`` files and the FMUs, written to ``target.part`` and
    moved over ``target`` whole."""
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.with_name(target.name + ".part")
    partial.unlink(missing_ok=True)  # (a link planted there: removed, its target untouched)
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(SSD_NAME, _xml(root))
        for name, pset in sorted(ssv_files.items()):
            archive.writestr(name, _xml(pset))
        for name, path in sorted(resources.items()):
            archive.write(path, name)
    partial.replace(target)


def _xml(root) -> bytes:
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


# ---------------------------------------------------------------- import

class _Source:
    """Files of an SSP package (zip) or of the folder holding a ``.ssd`` file."""

    def __init__(self, path: Path):
        self.path = path
        self.zip = zipfile.ZipFile(path) if path.suffix.lower() == ".ssp" else None
        self.base = PurePosixPath("") if self.zip else path.parent

    def ssd_name(self) -> str:
        return SSD_NAME if self.zip else self.path.name

    def exists(self, name: str) -> bool:
        if self.zip:
            return name in self.zip.namelist()
        return (Path(self.base) / name).is_file()

    def read(self, name: str) -> bytes:
        if self.zip:
            return self.zip.read(name)
        return (Path(self.base) / name).read_bytes()

    def close(self):
        if self.zip:
            self.zip.close()


def _error(source: _Source, name: str, element, message: str, fix: str | None = None) -> ConfigError:
    where = source.path if name == source.ssd_name() and not source.zip else f"{source.path}!{name}"
    line = element.sourceline if element is not None else None
    return ConfigError(message, where, None, line, fix)


def _parse(source: _Source, name: str, schema: str):
    from fmpy.ssp.ssd import validate_tree

    if not source.exists(name):
        raise ConfigError(f"{name} is missing.", source.path, fix="give an SSP package with a "
                          f"{SSD_NAME}, or the path of a .ssd file.")
    try:
        root = etree.parse(io.BytesIO(source.read(name))).getroot()
    except etree.XMLSyntaxError as exc:
        raise _error(source, name, None, f"{name} is not valid XML: {exc}.") from None
    try:
        validate_tree(root, schema)
    except Exception as exc:  # fmpy raises a plain Exception listing the schema errors
        raise _error(source, name, None, f"{name} does not follow the SSP 1.0 schema: {exc}",
                     "export it again from the tool that wrote it, as SSP 1.0.") from None
    return root


def _parameters(source: _Source, binding, name: str, element) -> list:
    """The ``(name, value)`` pairs of one ParameterBinding (inline or a ``.ssv`` file)."""
    if binding.find("ssd:ParameterMapping", NS) is not None:
        raise _error(source, name, binding, "parameter mappings (.ssm) are not supported.",
                     "bind the parameters by their FMU names, without a mapping.")
    sets = binding.findall("ssd:ParameterValues/ssv:ParameterSet", NS)
    src = binding.get("source")
    if src is not None:
        if binding.get("sourceBase", "SSD") != "SSD":
            raise _error(source, name, binding, "parameter files relative to the component are not "
                         "supported.", 'use sourceBase="SSD".')
        sets.append((src, _parse(source, str(PurePosixPath(src)), "SystemStructureParameterValues.xsd")))
    pairs = []
    for item in sets:
        where, pset = item if isinstance(item, tuple) else (name, item)
        for param in pset.findall("ssv:Parameters/ssv:Parameter", NS):
            for vtype in (*SSP_TYPES, "Enumeration"):  # an Enumeration by its item's name
                value = param.find(f"ssv:{vtype}", NS)
                if value is not None:
                    pairs.append((param.get("name"), _value(vtype, value.get("value"))))
                    break
            else:
                raise _error(source, where, param, f"parameter {param.get('name')!r} has a type "
                             "telecosim cannot set (Binary).",
                             "give it as Real, Integer, Boolean, String or Enumeration.")
    return pairs


def _value(vtype: str, text: str):
    if vtype == "Real":
        return float(text)
    if vtype == "Integer":
        return int(text)
    if vtype == "Boolean":
        return text.strip() in ("true", "1")
    return text


def _identifier(name: str, taken) -> str:
    """An instance name a config accepts (letters, digits, underscores), unique among ``taken``."""
    ident = re.sub(r"\W", "_", name or "component")
    if not re.match(r"[A-Za-z_]", ident):
        ident = f"_{ident}"
    candidate, n = ident, 1
    while candidate in taken:
        n += 1
        candidate = f"{ident}_{n}"
    return candidate


def _fmu_reference(source: _Source, name: str, element, fmu_dir: Path | None, config_dir: Path,
                   force: bool):
    """The config's ``fmu`` value for a component's FMU (extracting it when needed, to its
    path in the package below ``fmu_dir``; a different file there is replaced only with
    ``force``), and the FMU's default step size (None when it declares none)."""
    from fmpy import read_model_description

    from .spec import component_names, load_spec

    src = element.get("source")
    if element.get("type", FMU_TYPE) != FMU_TYPE or not src:
        raise _error(source, name, element, f"component {element.get('name')!r} is not an FMU "
                     f"(type {element.get('type')!r}).", "use FMI 2.0 co-simulation FMUs only.")
    member = str(PurePosixPath(src))
    if not source.exists(member):
        raise _error(source, name, element, f"the FMU {src!r} of component {element.get('name')!r} "
                     "is missing.", "add it to the package (resources/).")
    data = source.read(member)
    try:
        description = read_model_description(io.BytesIO(data))
    except Exception as exc:  # a corrupt archive or XML
        raise _error(source, name, element, f"cannot read {src!r} as an FMU: {exc}.") from None
    if description.fmiVersion != "2.0" or description.coSimulation is None:
        raise _error(source, name, element, f"{src!r} is not an FMI 2.0 co-simulation FMU "
                     f"(FMI {description.fmiVersion}).", "export it as FMI 2.0 co-simulation.")
    experiment = description.defaultExperiment
    default_step = experiment.stepSize if experiment is not None and experiment.stepSize else None
    model = description.coSimulation.modelIdentifier
    if model in component_names() and load_spec(model).guid == description.guid:
        return model, default_step
    if source.zip is None:
        return os.path.relpath(Path(source.base) / member, config_dir), default_step
    if fmu_dir is None:
        raise _error(source, name, element, f"{src!r} is not a telecosim component: it must be "
                     "extracted next to the config.", "give the config file to write (import-ssp -o).")
    relative = PurePosixPath(member)  # its folders in the package, not only its name
    relative = relative.relative_to("resources") if relative.parts[:1] == ("resources",) else relative
    try:
        path = inside(fmu_dir, str(relative))
    except OutsideFolder as exc:
        raise _error(source, name, element, f"the FMU {src!r} of component "
                     f"{element.get('name')!r} cannot be extracted: {exc}.",
                     "give FMU sources inside the package (resources/NAME.fmu).") from None
    if path.exists() and not force and path.read_bytes() != data:
        raise _error(source, name, element, f"{path} exists and differs from the package's "
                     f"{src!r}: importing would replace it.",
                     "add --force to replace it, or import into another folder (-o).")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return os.path.relpath(path, config_dir), default_step


def _item_names(body: dict) -> dict:
    """A telecosim component's Enumeration values (Integers in the SSP) as their item names,
    as a config writes them."""
    from .spec import ENUMERATION, component_names, load_spec

    if body["fmu"] not in component_names():
        return body
    spec = load_spec(body["fmu"])
    for name, value in body.items():
        if name != "fmu":
            try:
                variable = spec.by_name(name)
            except KeyError:
                continue
            if variable.type == ENUMERATION and isinstance(value, int) and 1 <= value <= len(variable.items):
                body[name] = variable.items[value - 1][0]
    return body


def import_ssp(path, *, step: float | None = None, config_path=None, force: bool = False) -> dict:
    """Read an SSD with FMI 2.0 co-simulation components into a system config.

    Parameters
    ----------
    path : str or Path
        An ``.ssp`` package or a ``.ssd`` file (its FMUs relative to it).
    step : float, optional
        Communication step; by default the one the telecosim annotation holds, else the smallest
        ``DefaultExperiment`` step size of the FMUs.
    config_path : str or Path, optional
        Where the config will be written: FMU paths are made relative to its folder, and FMUs
        that are not telecosim components are extracted to ``<config stem>_fmus/`` beside it
        (with their folders in the package below ``resources/``). Paths the telecosim
        annotation sets (``[output] dir``, golden references) must stay inside that folder.
    force : bool
        Replace extracted FMUs that exist with other content (else a ConfigError).

    Returns
    -------
    dict
        The config (``simulation``, ``connections``, ``components`` and any keys the annotation
        restores), ready for :func:`write_config` or :func:`orchestrator.simulation.simulate`.

    Raises
    ------
    ConfigError
        When the SSD cannot be read or uses what a flat telecosim config cannot express.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError("file not found.", path, fix="give an .ssp package or a .ssd file.")
    config_dir = Path(config_path).parent if config_path else Path.cwd()
    fmu_dir = config_dir / f"{Path(config_path).stem}_fmus" if config_path else None
    try:
        source = _Source(path)
    except zipfile.BadZipFile:
        raise ConfigError("is not an SSP package (not a zip archive).", path,
                          fix="give an .ssp file, or the SystemStructure.ssd itself.") from None
    try:
        return _read(source, step, fmu_dir, config_dir, force)
    finally:
        source.close()


def _read(source: _Source, step, fmu_dir, config_dir, force) -> dict:
    name = source.ssd_name()
    root = _parse(source, name, "SystemStructureDescription.xsd")
    system = root.find("ssd:System", NS)
    for tag, what in (("ssd:Elements/ssd:System", "nested systems"),
                      ("ssd:Elements/ssd:SignalDictionaryReference", "signal dictionaries"),
                      ("ssd:SignalDictionaries", "signal dictionaries")):
        found = system.find(tag, NS)
        if found is not None:
            raise _error(source, name, found, f"{what} are not supported.",
                         "flatten the system into one level of FMU components.")
    components, defaults, names = {}, [], {}
    for element in system.findall("ssd:Elements/ssd:Component", NS):
        instance = _identifier(element.get("name"), names.values())
        names[element.get("name")] = instance
        fmu, default_step = _fmu_reference(source, name, element, fmu_dir, config_dir, force)
        body = {"fmu": fmu}
        for binding in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            prefix = binding.get("prefix", "")
            for pname, value in _parameters(source, binding, name, element):
                body[pname[len(prefix):] if prefix and pname.startswith(prefix) else pname] = value
        components[instance] = _item_names(body)
        defaults.append(default_step)
    for binding in system.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        prefix = binding.get("prefix", "")
        for pname, value in _parameters(source, binding, name, binding):
            full = pname[len(prefix):] if prefix and pname.startswith(prefix) else pname
            element_name, _, variable = full.partition(".")
            instance = names.get(element_name)
            if instance is None or not variable:
                raise _error(source, name, binding, f"system parameter {pname!r} names no component's "
                             "variable.", "name system-level parameters <component>.<variable>.")
            components[instance][variable] = value
    connections = []
    for c in system.findall("ssd:Connections/ssd:Connection", NS):
        if c.get("startElement") is None or c.get("endElement") is None:
            raise _error(source, name, c, "connections to the system's own connectors are not "
                         "supported.", "connect component connectors only.")
        if len(c):
            raise _error(source, name, c, "connections with transformations are not supported.",
                         "connect the signals directly.")
        for connector in (c.get("startConnector"), c.get("endConnector")):
            if not re.fullmatch(r"\w+", connector):
                raise _error(source, name, c, f"connector {connector!r} is not a plain variable name, "
                             "which a telecosim connection needs.",
                             "use FMUs with flat variable names (letters, digits, underscores).")
        start, end = names.get(c.get("startElement")), names.get(c.get("endElement"))
        if start is None or end is None:
            raise _error(source, name, c, "the connection names an element that is not a component.",
                         "connect components of this system only.")
        connections.append(f"{start}.{c.get('startConnector')} -> {end}.{c.get('endConnector')}")
    experiment = root.find("ssd:DefaultExperiment", NS)
    extra = {}
    annotated_step = None
    if experiment is not None:
        for note in experiment.findall(f"ssd:Annotations/ssc:Annotation[@type='{ANNOTATION}']", NS):
            config = note.find(f"{{{TELECOSIM_NS}}}Config")
            if config is not None:
                annotated_step = _step(source, name, config, "step", "telecosim annotation")
                extra = _annotated(source, name, config, config_dir)
    if annotated_step is None:  # OMSimulator's annotation of the system
        master = system.find(f"ssd:Annotations/ssc:Annotation[@type='{OMS_ANNOTATION}']/"
                             "oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster",
                             {**NS, "oms": OMS_NS})
        if master is not None and master.get("stepSize") is not None:
            annotated_step = _step(source, name, master, "stepSize", "OMSimulator annotation")
    simulation = {}
    if experiment is not None and experiment.get("startTime") is not None:
        simulation["start"] = float(experiment.get("startTime"))
    if experiment is not None and experiment.get("stopTime") is not None:
        simulation["stop"] = float(experiment.get("stopTime"))
    simulation.update(extra.pop("simulation", {}))
    chosen = step if step is not None else annotated_step
    if chosen is None:
        known = [s for s in defaults if s]
        if not known:
            raise ConfigError("the SSD gives no communication step (no telecosim annotation, no "
                              "FMU default experiment step size).", source.path,
                              fix="give one: telecosim import-ssp ... --step 0.001.")
        chosen = min(known)
    simulation["step"] = float(chosen)
    return {"simulation": simulation, "connections": connections, "components": components, **extra}


def _step(source: _Source, name: str, element, attribute: str, what: str) -> float:
    """The communication step an annotation's ``attribute`` holds (a finite number > 0)."""
    text = element.get(attribute)
    if text is None:
        raise _error(source, name, element, f"the {what} has no {attribute} (the communication "
                     "step).", "export the package again, or give the step: import-ssp --step 0.001.")
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise _error(source, name, element, f"the {what}'s {attribute} {text!r} is not a step "
                     "(a finite number > 0 of seconds).",
                     "export the package again, or give the step: import-ssp --step 0.001.")
    return value


def _annotated(source: _Source, name: str, element, config_dir: Path) -> dict:
    """The config keys telecosim's annotation restores (TOML), none of which may point outside
    the folder of the imported config (``[output] dir``, golden references) or replace what
    the SSD itself says (``components``, ``connections``)."""
    fix = "export the package again with telecosim export-ssp, or remove the annotation."
    try:
        extra = load_toml(element.text or "")
    except tomllib.TOMLDecodeError as exc:
        raise _error(source, name, element, f"the telecosim annotation is not TOML: {exc}.", fix) from None
    for key in ("components", "connections"):
        if key in extra:
            raise _error(source, name, element, f"the telecosim annotation sets [{key}], which "
                         "the SSD itself describes.", fix)
    paths = [("output.dir", extra.get("output", {}).get("dir") if isinstance(extra.get("output"), dict) else None)]
    checks = extra.get("checks") if isinstance(extra.get("checks"), dict) else {}
    paths += [(f"checks.{check}.file", body.get("file")) for check, body in checks.items()
              if isinstance(body, dict)]
    for key, path in paths:
        if isinstance(path, str):
            try:
                inside(config_dir, path)
            except OutsideFolder as exc:
                raise _error(source, name, element, f"the telecosim annotation's {key}: {exc} "
                             f"of the imported config ({config_dir}).",
                             "imported paths stay beside the config: give a relative path "
                             "inside its folder, or remove the key from the annotation.") from None
    return extra


def written_by_import(path) -> bool:
    """Whether the file at ``path`` is a config :func:`write_config` wrote (its first line)."""
    try:
        with open(path, encoding="utf-8") as stream:
            return stream.readline().rstrip("\n") == IMPORTED
    except (OSError, UnicodeDecodeError):
        return False


def write_config(data: dict, path) -> Path:
    """Write a config dict as TOML: connections first (a top-level array), then the tables."""
    doc = tomlkit.document()
    doc.add(tomlkit.comment(IMPORTED[2:]))
    connections = tomlkit.array()
    connections.extend(data.get("connections", []))
    connections.multiline(True)
    doc.add("connections", connections)
    for key, value in data.items():
        if key == "connections":
            continue
        if key == "components":
            table = tomlkit.table(is_super_table=True)
            for instance, body in value.items():
                table.add(instance, body)
            doc.add(key, table)
        else:
            doc.add(key, value)
    path = Path(path)
    path.write_text(tomlkit.dumps(doc), encoding="utf-8")
    return path
