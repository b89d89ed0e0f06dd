"""What an experiment config asks for: the ``[experiment]`` section, its designs and the excitation.

An experiment config is a system config (validated as ``telecosim run`` validates it) with an
``[experiment]`` table (its keys: :data:`KEYS`, checked here) and one
``[[experiment.design]]`` entry per design, each a ``name`` and a ``recipe`` with the keys of
that recipe (:data:`RECIPES`, checked here). The excitation is the ``human`` instance's
profile: ``multisine_grid`` (lines on the FFT grid of the record: the FRF is exact) or
``chirp_log`` (an estimate, docs/reproduction.md). Every mistake is a
:class:`~orchestrator.config.ConfigError` naming file, line, key and fix.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from ..config import Document, load_document
from ..identify import grid_multisine, samples_per_period
from ..optimization.structure import BOUNDS, CLASSES
from ..system import System, load_system, show_warnings

#: Per recipe, the keys a design entry must give besides ``name`` and ``recipe``:
#: ``optimum`` the certified optimum of a class and bound variant over ``[grid]``; ``family``
#: the certified family's optimum (eq. 4 with ``delta' = c``, ``0 <= c <= delta_e``) for the
#: bounds; ``eq4`` a ``B`` with theta from eq. (4) for the environment's supply; ``fixed`` a
#: ``B`` and an angle ``theta_deg`` as given; ``wave`` standard wave variables of impedance
#: ``b``; ``wave_optimum`` those with the ``J``-optimal ``b``; ``tdpa`` wave variables of
#: impedance ``b`` with the time-domain passivity approach on their lanes (a TdpaChannel in
#: place of the DelayChannel); ``direct`` direct force reflection (the scattering blocks
#: bypassed: velocity forward, force back).
RECIPES = {"optimum": ("class", "bounds"), "eq4": ("B",), "fixed": ("B", "theta_deg"), "wave": ("b",),
           "direct": (), "family": ("bounds",), "wave_optimum": (), "tdpa": ("b",)}

#: ``force`` -> the recorded signal identified against ``hsi.xdot_m``: the force the left
#: block displays, or the hand's force on the handle (the HSI's ideal sensor, ``f_sensor =
#: f_h``: the whole device behind it, uncompensated).
FORCES = {"f_m": "hsi.f_m", "f_h": "hsi.f_h", "f_sensor": "hsi.f_sensor"}

#: ``[experiment]`` defaults: warm-up discarded, record (whole periods), the long run, how near
#: ``|rho - 1|`` is "near the boundary", the force identified, the nonlinear fit's starts and seed.
DEFAULTS = {"warmup": 2.0, "record": 10.0, "long_run": 60.0, "near": 1e-3, "force": "f_m",
            "n_starts": 8, "seed": 0}
#: The keys of ``[experiment]``: its settings and the ``[[experiment.design]]`` entries (any
#: other is refused, naming file, line and fix).
KEYS = (*DEFAULTS, "design")

#: The instances an experiment (and a comparison) reads, named as in the shipped loops.
INSTANCES = ("human", "hsi", "scattering_l", "channel", "scattering_r", "environment")
#: A design's (and a compared loop's) name: it names files, columns and tables.
NAME_RE = re.compile(r"[A-Za-z0-9_-]+")

EXCITATIONS = ("multisine_grid", "chirp_log")


@dataclass(frozen=True)
class Design:
    """One ``[[experiment.design]]`` entry.

    Attributes
    ----------
    name : str
        Its name (letters, digits, ``_``, ``-``): a column of the tables.
    recipe : str
        A key of :data:`RECIPES`.
    values : dict
        The recipe's keys, checked (``B`` a 2x2 list).
    key : str
        Its dotted key, ``experiment.design[i]``, for errors.
    """

    name: str
    recipe: str
    values: dict
    key: str


@dataclass(frozen=True)
class Excitation:
    """The human's intended motion as the identification reads it.

    Attributes
    ----------
    profile : str
        ``multisine_grid`` or ``chirp_log``.
    lines : ndarray or None
        The multisine's lines (Hz), on the grid ``k df``.
    period : float or None
        ``1/df`` (s).
    band : tuple
        ``(f_lo, f_hi)`` (Hz): the lines' span, or the chirp's sweep.
    """

    profile: str
    lines: np.ndarray | None
    period: float | None
    band: tuple


@dataclass(frozen=True)
class Experiment:
    """A validated experiment config.

    Attributes
    ----------
    doc : Document
        The config (with ``--set`` overrides).
    system : System
        The base loop, validated (the designs change its scattering blocks).
    settings : dict
        ``[experiment]`` values (:data:`DEFAULTS` where absent).
    designs : tuple of Design
        The designs to run, in the config's order (or those selected by name).
    excitation : Excitation
    """

    doc: Document
    system: System
    settings: dict
    designs: tuple
    excitation: Excitation

    @property
    def h(self) -> float:
        """The communication step (s)."""
        return self.system.step

    @property
    def force_signal(self) -> str:
        """The recorded force identified against ``hsi.xdot_m``."""
        return FORCES[self.settings["force"]]


def require_instances(doc: Document, system: System, what: str) -> None:
    """``system`` (``doc`` validated) has every instance of :data:`INSTANCES`; ``what`` reads
    it (``"the experiment"``, ``"the comparison"``)."""
    for name in INSTANCES:
        if name not in system.components:
            raise doc.error(f"{what} needs a component instance `{name}`.", f"components.{name}",
                            f"add a [components.{name}] table.")


def _matrix(doc: Document, key: str) -> list:
    value = doc.get(key)
    ok = (isinstance(value, list) and len(value) == 2
          and all(isinstance(row, list) and len(row) == 2 for row in value)
          and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                  for row in value for x in row))
    if not ok:
        raise doc.error(f"must be a 2x2 matrix of finite numbers, got {value!r}.", key,
                        "write B = [[76.51, -2.8], [-2.8, 4.28]].")
    return [[float(x) for x in row] for row in value]


def _design(doc: Document, index: int, entry) -> Design:
    key = f"experiment.design[{index}]"
    if not isinstance(entry, dict):
        raise doc.error("must be a table.", key, "write [[experiment.design]] with name and recipe.")
    for required in ("name", "recipe"):
        if required not in entry:
            raise doc.error(f"has no {required}.", key, f"add {required} = \"...\" "
                            f"(recipes: {', '.join(RECIPES)}).")
    name = entry["name"]
    if not isinstance(name, str) or not NAME_RE.fullmatch(name):
        raise doc.error(f"name {name!r} must be letters, digits, _ or - (it names files and "
                        "columns).", f"{key}.name", "write e.g. name = \"diagonal_nonneg\".")
    recipe = doc.choice(f"{key}.recipe", tuple(RECIPES), None)
    doc.check_keys(key, entry, ("name", "recipe") + RECIPES[recipe])
    for required in RECIPES[recipe]:
        if required not in entry:
            raise doc.error(f"recipe {recipe!r} needs {required}.", key,
                            f"add {required} (recipe {recipe!r} takes {', '.join(RECIPES[recipe])}).")
    values = {}
    if recipe == "optimum":
        values["class"] = doc.choice(f"{key}.class", CLASSES, None)
    if recipe in ("optimum", "family"):
        values["bounds"] = doc.choice(f"{key}.bounds", BOUNDS, None)
    if recipe in ("eq4", "fixed"):
        values["B"] = _matrix(doc, f"{key}.B")
    if recipe == "fixed":
        values["theta_deg"] = doc.number(f"{key}.theta_deg")
    if recipe in ("wave", "tdpa"):
        values["b"] = doc.number(f"{key}.b", positive=True)
    return Design(name, recipe, values, key)


def _designs(doc: Document, names) -> tuple:
    entries = doc.get("experiment.design")
    if not isinstance(entries, list) or not entries:
        raise doc.error("lists no designs.", "experiment",
                        "add [[experiment.design]] entries, each with name and recipe.")
    designs = [_design(doc, i, entry) for i, entry in enumerate(entries)]
    seen = set()
    for design in designs:
        if design.name in seen:
            raise doc.error(f"name {design.name!r} is used twice.", f"{design.key}.name",
                            "give every design its own name.")
        seen.add(design.name)
    if names:
        unknown = [n for n in names if n not in seen]
        if unknown:
            raise doc.error(f"has no design {unknown[0]!r} (--design).", "experiment",
                            f"choose from {', '.join(d.name for d in designs)}.")
        designs = [d for d in designs if d.name in names]
    return tuple(designs)


def _settings(doc: Document) -> dict:
    doc.table("experiment", KEYS)
    out = dict(DEFAULTS)
    for name in ("warmup", "long_run"):
        out[name] = doc.number(f"experiment.{name}", out[name], minimum=0.0)
    out["record"] = doc.number("experiment.record", out["record"], positive=True)
    out["near"] = doc.number("experiment.near", out["near"], minimum=0.0)
    out["force"] = doc.choice("experiment.force", tuple(FORCES), out["force"])
    out["n_starts"] = doc.number("experiment.n_starts", out["n_starts"], integer=True, minimum=1)
    out["seed"] = doc.number("experiment.seed", out["seed"], integer=True, minimum=0)
    return out


def _whole_steps(doc: Document, key: str, value: float, h: float) -> None:
    n = value / h
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        raise doc.error(f"{value} s is not a whole number of steps of {h} s.", key,
                        f"use a multiple of the step, e.g. {round(n) * h:g}.")


def _excitation(doc: Document, system: System, settings: dict) -> Excitation:
    human = system.components["human"]
    profile = human.choice("profile")
    if profile not in EXCITATIONS:
        raise doc.error(f"the experiment identifies from a multisine_grid or chirp_log profile, "
                        f"got {profile!r}.", "components.human.profile",
                        "write profile = \"multisine_grid\" (exact FRF) or \"chirp_log\".")
    if profile == "chirp_log":
        w0, w1 = float(human.value("w0")), float(human.value("w1"))
        return Excitation(profile, None, None, (w0 / (2 * math.pi), w1 / (2 * math.pi)))
    df = float(human.value("df"))
    try:
        lines = grid_multisine(df, float(human.value("f_min")), float(human.value("f_max")),
                               int(human.value("n_sines")), float(human.value("rms")))[0]
        samples_per_period(1.0 / df, system.step)
    except ValueError as exc:
        raise doc.error(f"{exc}.", "components.human", "choose df, f_min, f_max, n_sines so that "
                        "1/df is a whole number of steps and the lines fit in the band.") from None
    if lines[-1] >= 0.5 / system.step:
        raise doc.error(f"the highest line {lines[-1]} Hz is not below Nyquist "
                        f"{0.5 / system.step} Hz.", "components.human.f_max",
                        "lower f_max or take a smaller step.")
    periods = settings["record"] * df
    if abs(periods - round(periods)) > 1e-9 * max(1.0, periods):
        raise doc.error(f"record = {settings['record']} s is not a whole number of periods of "
                        f"the multisine (1/df = {1 / df:g} s): the FFT would leak.",
                        "experiment.record", f"use a multiple of {1 / df:g} s.")
    return Excitation(profile, lines, 1.0 / df, (float(lines[0]), float(lines[-1])))


def load_experiment(config, overrides=(), names=()) -> Experiment:
    """Read and check an experiment config.

    Parameters
    ----------
    config : str or Path
        The TOML file (a system config with an ``[experiment]`` section).
    overrides : iterable of str
        ``DOTTED.PATH=VALUE`` overrides (``--set``).
    names : iterable of str
        Run only the designs of these names (``--design``); all when empty.

    Returns
    -------
    Experiment

    Raises
    ------
    ConfigError
        For any mistake in the system or in ``[experiment]``, naming file, line, key and fix.
    """
    doc = load_document(config, overrides)
    system = load_system(doc)
    show_warnings(system.warnings)
    if doc.get("experiment") is None:
        raise doc.error("has no [experiment] section.", "experiment",
                        "add [experiment] and [[experiment.design]] entries "
                        "(see configs/eye_experiment.toml).")
    require_instances(doc, system, "the experiment")
    settings = _settings(doc)
    for key in ("warmup", "record", "long_run"):
        _whole_steps(doc, f"experiment.{key}", settings[key], system.step)
    designs = _designs(doc, tuple(names))
    return Experiment(doc, system, settings, designs, _excitation(doc, system, settings))
