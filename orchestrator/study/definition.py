"""Study configs: what to vary, what to compute at every point, and a hash of both.

A study config is a TOML file (read with :func:`orchestrator.config.load_document`)::

    [study]
    name = "fig7_fig8"
    base = "../msd.toml"        # the system config every point starts from (relative to this file)
    seed = 1                    # random samples and per-point seeds derive from it

    [[parameter]]               # one axis of the study
    name = "b"                  # column name in the store (a Python identifier)
    path = "components.environment.b"   # or paths = [...]: every path gets the value
    linspace = [100.0, 2000.0, 45]       # or logspace = [start, stop, n] (values, not exponents),
    unit = "N s/m"                       # values = [...], random = {low, high, n, log},
                                         # choices = {name = {dotted.path = value, ...}}
    [sampling]
    combine = "grid"            # "grid": Cartesian product; "zip": axes paired element-wise

    [task]
    kind = "optimize"           # optimize | evaluate_cost | cosim | python (see tasks.py)

    [execution]                 # batch_size, workers, threads_per_worker (do not change results)
    [output]                    # dir
    [[plot]]                    # heat maps and line plots (see plots.py)

Only ``study``, ``parameter``, ``sampling``, ``task`` and the base system config define the
results; :attr:`Study.digest` hashes exactly those, so a store refuses to be resumed by a
study whose results would differ, while execution, output and plot settings may change freely.
"""

from __future__ import annotations

import copy
import hashlib
import json
import keyword
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import ConfigError, Document, load_document, set_path
from ..paths import OutsideFolder, inside
from .plots import check as check_plots

#: Sections of a study config that decide the results (hashed into :attr:`Study.digest`).
DEFINING_SECTIONS = ("study", "parameter", "sampling", "task")

AXIS_KINDS = ("linspace", "logspace", "values", "random", "choices")

#: The keys each part of a study config may hold (a misspelt key is an error, not ignored).
SECTIONS = DEFINING_SECTIONS + ("execution", "output", "plot", "limits")
#: The size of a study, refused before any work (a study file lifts them in ``[limits]``):
#: ``points`` (the points of the study, and the values of one axis), ``swarm_runs``
#: (``[task] swarm_runs`` of an optimize task).
LIMITS = {"points": 1_000_000, "swarm_runs": 1_000}
STUDY_KEYS = ("name", "base", "base_set", "seed")
PARAMETER_KEYS = ("name", "path", "paths", "factor", "unit", "label", "display_scale",
                  "display_unit", "log") + AXIS_KINDS
SAMPLING_KEYS = ("combine",)
EXECUTION_KEYS = ("batch_size", "workers", "threads_per_worker")
#: The largest ``[execution]`` values (as for ``--workers``, ``--threads-per-worker``, ``--batch-size``).
MAX_EXECUTION = {"batch_size": 100_000, "workers": 1024, "threads_per_worker": 1024}
OUTPUT_KEYS = ("dir",)
#: Where a study's outputs go without --out or [output] dir: DEFAULT_OUT/NAME.
DEFAULT_OUT = Path("out") / "studies"


@dataclass
class Parameter:
    """One axis of a study.

    Attributes
    ----------
    name : str
        Column name in the store and in plot expressions.
    paths : list of str
        Dotted config paths that receive ``factor * value`` (empty for ``choices``).
    values : list
        The axis values (numbers, or the choice names for ``choices``).
    choices : dict
        For a ``choices`` axis: choice name -> {dotted path: value}.
    factor : float
        Multiplier applied to the value before it is written to each path.
    unit, label : str
        For plots and docs (SI units, as in the configs).
    display_scale, display_unit : float, str
        Plots show ``value * display_scale`` in ``display_unit`` (e.g. N/m as kN/m).
    log : bool
        The axis is logarithmic (``logspace`` or log-uniform ``random``): plots use a log scale.
    """

    name: str
    paths: list
    values: list
    choices: dict = field(default_factory=dict)
    factor: float = 1.0
    unit: str = ""
    label: str = ""
    display_scale: float = 1.0
    display_unit: str = ""
    log: bool = False
    kind: str = "values"  # linspace, logspace, values, random or choices

    def overrides(self, value) -> dict:
        """The dotted-path assignments that put ``value`` of this axis into a config."""
        if self.choices:
            return dict(self.choices[value])
        scaled = value * self.factor if self.factor != 1.0 else value
        return {path: scaled for path in self.paths}

    def samples(self) -> list:
        """``(key, value)`` pairs whose configs :func:`load_study` validates: every choice,
        every value of a ``values`` list, the first and last of a range (its extremes)."""
        key = "choices" if self.choices else "paths" if len(self.paths) > 1 else "path"
        if self.choices:
            return [(f"choices.{name}", name) for name in self.values]
        values = self.values if self.kind == "values" else [min(self.values), max(self.values)]
        unique = [v for i, v in enumerate(values) if v not in values[:i]]  # (a list is not hashable)
        return [(key, value) for value in unique]


@dataclass
class Study:
    """A parsed, validated study config.

    Attributes
    ----------
    name : str
    path : Path
        The study file.
    base_path : Path
        The base system config.
    base : dict
        The base system config's data (every point starts from a copy).
    seed : int
    parameters : list of Parameter
    combine : str
        ``"grid"`` or ``"zip"``.
    task : dict
        The ``[task]`` table (``kind`` and the kind's options).
    execution, output : dict
        The ``[execution]`` and ``[output]`` tables.
    plots : list of dict
        The ``[[plot]]`` tables.
    document : Document
        The study file, for located error messages.
    """

    name: str
    path: Path
    base_path: Path
    base: dict
    seed: int
    parameters: list
    combine: str
    task: dict
    execution: dict
    output: dict
    plots: list
    document: Document

    @property
    def defining(self) -> dict:
        """Everything that decides the results, as plain JSON-able data."""
        data = {key: self.document.data.get(key) for key in DEFINING_SECTIONS}
        data["study"] = {k: v for k, v in (data["study"] or {}).items() if k != "base"}
        data["base"] = self.base
        return data

    @property
    def digest(self) -> str:
        """SHA-256 of :attr:`defining` in canonical JSON (sorted keys)."""
        return hashlib.sha256(canonical_json(self.defining).encode()).hexdigest()

    def points(self) -> list:
        """All points, in a fixed order: a list of {parameter name: value}.

        ``grid`` takes the Cartesian product with the last parameter varying fastest; ``zip``
        pairs the i-th values of every axis (all axes must have the same length).
        """
        axes = [p.values for p in self.parameters]
        names = [p.name for p in self.parameters]
        if self.combine == "zip":
            return [dict(zip(names, combo)) for combo in zip(*axes)]
        grids = np.meshgrid(*[np.arange(len(a)) for a in axes], indexing="ij")
        indices = np.stack([g.ravel() for g in grids], axis=1)
        return [{n: axes[j][i] for j, (n, i) in enumerate(zip(names, row))} for row in indices]

    def overrides(self, point: dict) -> dict:
        """The dotted-path assignments of one point (later parameters win on a shared path)."""
        result = {}
        for parameter in self.parameters:
            result.update(parameter.overrides(point[parameter.name]))
        return result

    def parameter(self, name: str) -> Parameter:
        """The parameter called ``name`` (KeyError if none)."""
        for parameter in self.parameters:
            if parameter.name == name:
                return parameter
        raise KeyError(name)


def canonical_json(data) -> str:
    """JSON with sorted keys and no whitespace variation (for hashing)."""
    return json.dumps(data, sort_keys=True, separators=(",", ":"), default=_json_default)


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")


def apply_point(base: dict, assignments: dict) -> dict:
    """A deep copy of ``base`` with the dotted-path ``assignments`` applied.

    Values are assigned as Python objects (numbers stay numbers, no TOML re-parsing), by
    :func:`orchestrator.config.set_path` (:func:`~orchestrator.config.apply_overrides` parses text).
    """
    data = copy.deepcopy(base)
    for key, value in assignments.items():
        set_path(data, key, value.item() if isinstance(value, np.generic) else value)
    return data


def load_study(path, overrides=()) -> Study:
    """Read and validate a study config.

    Parameters
    ----------
    path : str or Path
        The study TOML file.
    overrides : iterable of str
        ``DOTTED.PATH=VALUE`` overrides of the study file itself (e.g. ``task.kind=python``).

    Raises
    ------
    ConfigError
        On any mistake in the study file or its base config, naming file, line and key.
    """
    doc = load_document(path, overrides)
    if "components" in doc.data and "study" not in doc.data:
        raise doc.error("is a system config, not a study file.", "components",
                        "run it with `telecosim run`, or name it as `base` in a study file.")
    doc.check_keys("", doc.data, SECTIONS)
    study_table = doc.table("study", STUDY_KEYS)
    name = study_table.get("name", Path(path).stem)
    if not isinstance(name, str) or not name:
        raise doc.error(f"must be a non-empty string, got {name!r}.", "study.name",
                        'write e.g. name = "fig7_fig8".')
    try:  # it names the default output directory, out/studies/NAME
        inside(DEFAULT_OUT, name)
    except OutsideFolder as exc:
        raise doc.error(f"{exc} of the studies' outputs ({DEFAULT_OUT}/NAME).", "study.name",
                        'write a plain name, e.g. name = "fig7_fig8" (--out or [output] dir '
                        "choose another directory).") from None
    base_key = "study.base"
    base_value = doc.get(base_key)
    if not isinstance(base_value, str) or not base_value:
        raise doc.error("is required: the system config every point starts from.", base_key,
                        'add `base = "../msd.toml"` (a path relative to the study file).')
    base_path = (doc.path.parent / base_value).resolve()
    if not base_path.is_file():
        raise doc.error(f"base config {base_value!r} not found (looked at {base_path}).",
                        base_key, "give a path relative to the study file.")
    base_overrides = study_table.get("base_set", [])
    if not isinstance(base_overrides, list) or not all(isinstance(o, str) for o in base_overrides):
        raise doc.error("must be a list of DOTTED.PATH=VALUE strings.", "study.base_set",
                        'write e.g. base_set = ["simulation.stop=1.0"].')
    try:
        base = load_document(base_path, base_overrides).data
    except ConfigError as exc:
        if exc.path != "--set":  # an error of the base file itself names that file
            raise
        raise doc.error(exc.message, "study.base_set", exc.fix) from None
    seed = doc.number("study.seed", 0, minimum=0, integer=True)

    raw = doc.get("parameter")
    if not isinstance(raw, list) or not raw:
        raise doc.error("a study needs at least one [[parameter]] table.", "parameter",
                        'add [[parameter]] with name, path and linspace/logspace/values/random.')
    rng = np.random.default_rng(seed)
    parameters = [_parameter(doc, item, i, rng) for i, item in enumerate(raw)]
    names = [p.name for p in parameters]
    if len(set(names)) != len(names):
        raise doc.error(f"parameter names must be unique, got {names}.", "parameter",
                        "give every [[parameter]] a name of its own.")

    doc.table("sampling", SAMPLING_KEYS)
    combine = doc.get("sampling.combine", "grid")
    if combine not in ("grid", "zip"):
        raise doc.error(f"must be 'grid' or 'zip', got {combine!r}.", "sampling.combine",
                        'write combine = "grid" (every combination) or "zip" (pairs).')
    if combine == "zip" and len({len(p.values) for p in parameters}) > 1:
        lengths = {p.name: len(p.values) for p in parameters}
        raise doc.error(f"zip needs axes of equal length, got {lengths}.", "sampling.combine",
                        "give every parameter the same number of values, or use combine = 'grid'.")
    total = math.prod(len(p.values) for p in parameters) if combine == "grid" else len(parameters[0].values)
    doc.within_limit("points", LIMITS["points"], total, "parameter",
                     "the points of the study (" + " x ".join(str(len(p.values)) for p in parameters)
                     + ")" if combine == "grid" else "the points of the study",
                     "use fewer values per axis")

    task = doc.table("task")
    if "kind" not in task:
        raise doc.error("is required.", "task.kind",
                        'add `kind = "optimize"` (or evaluate_cost, cosim, python).')
    plots = doc.get("plot", [])
    if not isinstance(plots, list) or not all(isinstance(p, dict) for p in plots):
        raise doc.error("must be an array of tables ([[plot]]).", "plot",
                        'write each plot as a [[plot]] table with kind, file, x, ...')
    execution = doc.table("execution", EXECUTION_KEYS)
    for key in execution:
        doc.number(f"execution.{key}", integer=True, minimum=1, maximum=MAX_EXECUTION[key],
                   why=" (local workers are processes of this machine)" if key != "batch_size" else "")
    output = doc.table("output", OUTPUT_KEYS)
    if not isinstance(output.get("dir", ""), str):
        raise doc.error("must be a path string.", "output.dir", 'write dir = "out/studies/NAME".')
    _check_against_base(doc, base_path, base, parameters)  # last: the file's own keys first
    study = Study(name=name, path=doc.path, base_path=base_path, base=base, seed=seed,
                  parameters=parameters, combine=combine, task=task, execution=execution,
                  output=output, plots=plots, document=doc)
    check_plots(study)  # its expressions are data, refused when the study is read
    return study


def _parameter(doc: Document, item, index: int, rng) -> Parameter:
    if not isinstance(item, dict):
        raise doc.error("must be an array of tables.", "parameter",
                        "write each axis as a [[parameter]] table with name, path and its values.")
    name = item.get("name")
    if not isinstance(name, str) or not name.isidentifier() or keyword.iskeyword(name):
        raise doc.error(f"parameter {index + 1}: name must be a Python identifier, got {name!r}.",
                        "parameter", 'use e.g. name = "k" (it names a column of the store).')
    doc.check_keys(f"parameter[{index}]", item, PARAMETER_KEYS)
    kinds = [k for k in AXIS_KINDS if k in item]
    if len(kinds) != 1:
        raise doc.error(f"parameter {name!r}: give exactly one of {', '.join(AXIS_KINDS)}, "
                        f"got {kinds or 'none'}.", f"parameter[{index}]",
                        "keep one of them, e.g. linspace = [1.0, 2.0, 5].")
    kind = kinds[0]
    paths = item.get("paths", [item["path"]] if "path" in item else [])
    if kind != "choices" and (not isinstance(paths, list) or not paths
                              or not all(isinstance(p, str) and p for p in paths)):
        raise doc.error(f"parameter {name!r}: needs `path` (or `paths`), the dotted config key(s) "
                        "it sets.", f"parameter[{index}]", 'add path = "components.environment.k".')
    spec = item[kind]
    choices = {}
    log = False
    if kind in ("linspace", "logspace"):
        if (not isinstance(spec, list) or len(spec) != 3
                or not all(_is_number(v) for v in spec)
                or spec[2] != int(spec[2]) or spec[2] < 1):
            raise doc.error(f"parameter {name!r}: {kind} must be [start, stop, n] with n a "
                            f"positive integer, got {spec!r}.", f"parameter[{index}].{kind}",
                            f"write {kind} = [1.0, 10.0, 5].")
        start, stop, n = float(spec[0]), float(spec[1]), int(spec[2])
        doc.within_limit("points", LIMITS["points"], n, f"parameter[{index}].{kind}",
                         f"{kind} count n", "use fewer values")
        if kind == "logspace":
            if start <= 0 or stop <= 0:
                raise doc.error(f"parameter {name!r}: logspace needs start, stop > 0.",
                                f"parameter[{index}].logspace", "use positive start and stop values.")
            values = np.logspace(np.log10(start), np.log10(stop), n)
            log = True
        else:
            values = np.linspace(start, stop, n)
        values = [float(v) for v in values]
    elif kind == "values":
        if not isinstance(spec, list) or not spec:
            raise doc.error(f"parameter {name!r}: values must be a non-empty list.",
                            f"parameter[{index}].values", "write values = [1.0, 2.0].")
        doc.within_limit("points", LIMITS["points"], len(spec), f"parameter[{index}].values",
                         "the number of values", "use fewer values")
        values = list(spec)
    elif kind == "random":
        values, log = _random_axis(doc, name, spec, rng, f"parameter[{index}].random")
    else:
        if not isinstance(spec, dict) or not spec or not all(isinstance(v, dict) for v in spec.values()):
            raise doc.error(f"parameter {name!r}: choices must be a table of named tables of "
                            "dotted-path assignments.", f"parameter[{index}].choices",
                            'write [parameter.choices.wave] with "components.scattering_l.mode" = "wave".')
        choices = {str(k): dict(v) for k, v in spec.items()}
        values = list(choices)
    for key in ("factor", "display_scale"):
        if not _is_number(item.get(key, 1.0)):
            raise doc.error(f"parameter {name!r}: {key} must be a number (finite), got "
                            f"{item[key]!r}.", f"parameter[{index}].{key}", f"write {key} = 1.0.")
    factor, scale = float(item.get("factor", 1.0)), float(item.get("display_scale", 1.0))
    numbers = [v for v in values if _is_number(v)]
    if "factor" in item and (kind == "choices" or len(numbers) != len(values)):
        raise doc.error(f"parameter {name!r}: factor multiplies numbers, but the axis holds "
                        f"{'choices' if kind == 'choices' else 'non-numbers'}.",
                        f"parameter[{index}].factor", "remove factor, or give numeric values.")
    if not all(math.isfinite(v * factor) for v in numbers):
        raise doc.error(f"parameter {name!r}: factor * value overflows.", f"parameter[{index}].factor",
                        "use a smaller factor.")
    if not scale > 0 or not all(math.isfinite(v * scale) for v in numbers):
        raise doc.error(f"parameter {name!r}: display_scale must be > 0 and keep the values finite, "
                        f"got {scale!r}.", f"parameter[{index}].display_scale",
                        "write e.g. display_scale = 1e-3 (to show N/m as kN/m).")
    return Parameter(name=name, paths=list(paths), values=values, choices=choices,
                     factor=factor, unit=str(item.get("unit", "")),
                     label=str(item.get("label", name)), display_scale=scale,
                     display_unit=str(item.get("display_unit", item.get("unit", ""))),
                     log=bool(item.get("log", log)), kind=kind)


def _check_against_base(doc: Document, base_path: Path, base: dict, parameters: list) -> None:
    """Every axis (each of its :meth:`Parameter.samples`) applied to the base config must give
    a valid system config, checked as ``--set`` is: a misspelt path (an unknown instance or
    parameter, ``components.enviroment.b``) or a value the component refuses is an error naming
    the study file and the parameter, not a study whose points ignore their axis. The base's
    warnings are shown once (not each point's)."""
    from ..system import load_system, show_warnings

    def validate(data):
        return load_system(Document(data=data, path=base_path))

    show_warnings(validate(copy.deepcopy(base)).warnings)  # the base alone: its errors name its file
    for index, parameter in enumerate(parameters):
        for key, value in parameter.samples():
            assignments = parameter.overrides(value)
            try:
                validate(apply_point(base, assignments))
            except ConfigError as exc:
                where = f"parameter[{index}].{key}"
                given = ", ".join(f"{k} = {v!r}" for k, v in assignments.items())
                raise doc.error(f"parameter {parameter.name!r}: {given} does not fit the base "
                                f"config {base_path.name}: [{exc.key}] {exc.message}", where,
                                exc.fix or "use a dotted path of the base config.") from None


def _is_number(value) -> bool:
    """A finite int or float (not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _random_axis(doc, name, spec, rng, key):
    if (not isinstance(spec, dict) or not {"low", "high", "n"} <= set(spec)
            or not all(_is_number(spec[k]) for k in ("low", "high", "n"))
            or spec["n"] != int(spec["n"]) or not set(spec) <= {"low", "high", "n", "log"}):
        raise doc.error(f"parameter {name!r}: random must be {{low, high, n[, log]}}.", key,
                        "write random = {low = 1.0, high = 2.0, n = 10} (log = true for "
                        "log-uniform); the draw uses [study] seed.")
    low, high, n, log = float(spec["low"]), float(spec["high"]), int(spec["n"]), bool(spec.get("log", False))
    if not low < high or n < 1 or (log and low <= 0):
        raise doc.error(f"parameter {name!r}: random needs low < high, n >= 1 (and low > 0 when "
                        "log = true).", key, "write random = {low = 1.0, high = 2.0, n = 10}.")
    doc.within_limit("points", LIMITS["points"], n, key, "random count n", "use fewer values")
    draw = rng.uniform(np.log(low), np.log(high), n) if log else rng.uniform(low, high, n)
    return [float(v) for v in (np.exp(draw) if log else draw)], log


def point_seed(study_seed: int, point_id: int) -> int:
    """A 32-bit seed for one point, independent of batching and execution order."""
    return int(np.random.SeedSequence([study_seed, point_id]).generate_state(1)[0])
