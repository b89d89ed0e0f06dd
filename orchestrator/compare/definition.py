"""What a comparison config asks for: the ``[compare]`` table, its loops (environments) and designs.

A comparison config is a system config (validated as ``telecosim run`` validates it) with an
optional ``[compare]`` table (its keys: :data:`KEYS`, checked here)::

    designs   the designs, in the table's order (default: all of :data:`DESIGNS`)
    bounds    "signed" (default) or "nonneg": the bounds of B of the symmetric optimum and the
              family
    jitter    s (default 3e-3): the jittered energy runs' extra delay, uniform in [0, jitter],
              drawn per point and direction (the channel's jitter1, jitter2)
    seeds     the channel's random streams, one jittered run each (default [1, 2, 3, 4])
    delays    one-way delays (s, T1 = T2) of the sampled-loop sweep, the "any delay" evidence
              (default [0, 0.05, 0.1, 0.2])
    long_run  s (default 60): the kicked free response for a loop near the stability boundary,
              unstable, or not linear (orchestrator.experiment.stability)
    near      |rho - 1| below which a loop counts as near the boundary (default 1e-3)

and one ``[compare.environments.NAME]`` per loop compared (``NAME``: letters, digits, ``_``,
``-``; it names a table and a plot), with ``config`` (a system config, relative to this file;
without it, this file's own loop) and ``set`` (``DOTTED.PATH=VALUE`` overrides of that loop).
Without ``[compare.environments]`` the comparison is of this file's own loop alone, named after
the file. Each loop is read as an analysis case (:func:`orchestrator.case.analysis_case`: ``Z_e``,
the delays, ``[grid]``, ``[optimize]``'s ``b_max``). Every mistake is a
:class:`~orchestrator.config.ConfigError` naming file, line, key and fix, raised before anything
is computed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..case import Case, analysis_case
from ..config import ConfigError, Document, load_document
from ..experiment.definition import NAME_RE, Design, require_instances
from ..optimization.structure import BOUNDS
from ..system import System, load_system, show_warnings

#: The designs compared, in their default order, with what each is: the recipe of
#: :mod:`orchestrator.experiment.designs` it is applied by, and its values (``"<bounds>"``: the
#: ``[compare] bounds``; ``"<b>"``: the loop's own wave impedance ``components.scattering_l.b``).
DESIGNS = {
    "diagonal": ("eq. (4) optimum, diagonal B", "optimum", {"class": "diagonal", "bounds": "nonneg"}),
    "symmetric": ("eq. (4) optimum, symmetric B", "optimum", {"class": "symmetric", "bounds": "<bounds>"}),
    "family": ("certified family optimum", "family", {"bounds": "<bounds>"}),
    "wave_optimal": ("wave variables, J-optimal b", "wave_optimum", {}),
    "wave": ("wave variables, the config's b", "wave", {"b": "<b>"}),
    "tdpa": ("TDPA on wave variables (the config's b)", "tdpa", {"b": "<b>"}),
    "none": ("direct force reflection", "direct", {}),
}
#: ``[compare]`` defaults.
DEFAULTS = {"bounds": "signed", "jitter": 3e-3, "seeds": (1, 2, 3, 4), "delays": (0.0, 0.05, 0.1, 0.2),
            "long_run": 60.0, "near": 1e-3}
#: The keys of ``[compare]``: its loops, its designs and the settings (any other is refused,
#: naming file, line and fix).
KEYS = ("environments", "designs", *DEFAULTS)
#: The keys of a ``[compare.environments.NAME]`` entry.
ENVIRONMENT_KEYS = ("config", "set")
#: At most this many delays, and this many steps per direction at the largest (the sampled loop
#: of the sweep has about twice as many states: 2000 states take ~10 s per eigenvalue problem);
#: at most this many seeds (each a co-simulation per design).
MAX_DELAYS, MAX_DELAY_STEPS, MAX_SEEDS = 50, 1000, 100


@dataclass(frozen=True)
class Loop:
    """One compared loop (an environment with its device, hand, delays and grid).

    Attributes
    ----------
    name : str
        Its name in ``[compare.environments]`` (or the config's stem).
    doc : Document
        Its config, with the entry's ``set``.
    system : System
        ``doc`` validated.
    case : Case
        Its analysis case.
    supply : ndarray
        The environment's supply matrix ``P_e``.
    prepared : object
        The cost of ``[grid]`` prepared (:func:`orchestrator.analysis.cost.prepare`).
    b : float
        Its own wave impedance (``components.scattering_l.b``, the spec's start value when the
        config gives none): the ``wave`` and ``tdpa`` designs use it.
    source : str
        Where it comes from, as the tables print it.
    """

    name: str
    doc: Document
    system: System
    case: Case
    supply: np.ndarray
    prepared: object
    b: float
    source: str

    @property
    def h(self) -> float:
        """The communication step (s)."""
        return self.system.step


@dataclass(frozen=True)
class Comparison:
    """A validated comparison config.

    Attributes
    ----------
    doc : Document
        The comparison config (with ``--set`` overrides).
    loops : tuple of Loop
    designs : tuple of str
        Keys of :data:`DESIGNS`, in the table's order.
    settings : dict
        ``[compare]`` values (:data:`DEFAULTS` where absent; ``delays`` a tuple).
    """

    doc: Document
    loops: tuple
    designs: tuple
    settings: dict

    def recipe(self, name: str, loop: Loop) -> Design:
        """The :class:`~orchestrator.experiment.definition.Design` that applies design ``name``
        to ``loop``."""
        _, recipe, values = DESIGNS[name]
        fill = {"<bounds>": self.settings["bounds"], "<b>": loop.b}
        return Design(name, recipe, {k: fill.get(v, v) for k, v in values.items()}, "compare.designs")


def _settings(doc: Document) -> dict:
    doc.table("compare", KEYS)
    out = dict(DEFAULTS)
    out["bounds"] = doc.choice("compare.bounds", BOUNDS[::-1], out["bounds"])
    out["jitter"] = doc.number("compare.jitter", out["jitter"], minimum=0.0)
    seeds = doc.get("compare.seeds", list(out["seeds"]))
    if (not isinstance(seeds, list) or not seeds or len(seeds) > MAX_SEEDS
            or not all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in seeds)):
        raise doc.error(f"must be a list of 1 to {MAX_SEEDS} integer seeds >= 0, got {seeds!r}.",
                        "compare.seeds", "write seeds = [1, 2, 3, 4].")
    out["seeds"] = tuple(seeds)
    out["long_run"] = doc.number("compare.long_run", out["long_run"], minimum=0.0)
    out["near"] = doc.number("compare.near", out["near"], minimum=0.0)
    delays = doc.get("compare.delays", list(out["delays"]))
    if (not isinstance(delays, list) or not delays or len(delays) > MAX_DELAYS
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and 0 <= x < float("inf")
                       for x in delays)):
        raise doc.error(f"must be a list of 1 to {MAX_DELAYS} one-way delays >= 0 (s), got {delays!r}.",
                        "compare.delays", "write delays = [0.0, 0.05, 0.1, 0.2].")
    out["delays"] = tuple(float(x) for x in delays)
    return out


def _designs(doc: Document) -> tuple:
    names = doc.get("compare.designs", list(DESIGNS))
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise doc.error(f"must be a non-empty list of design names, got {names!r}.", "compare.designs",
                        f"write designs = [{', '.join(repr(n) for n in DESIGNS)}].".replace("'", '"'))
    for name in names:
        if name not in DESIGNS:
            raise doc.error(f"unknown design {name!r}.", "compare.designs", f"use some of {', '.join(DESIGNS)}.")
    if len(set(names)) != len(names):
        raise doc.error("lists a design twice.", "compare.designs", "list every design once.")
    return tuple(names)


def _loop(doc: Document, name: str, entry: dict) -> Loop:
    key = f"compare.environments.{name}"
    if not NAME_RE.fullmatch(name):
        raise doc.error(f"environment name {name!r} must be letters, digits, _ or - (it names a table "
                        "and a plot).", key, "write e.g. [compare.environments.eye].")
    if not isinstance(entry, dict):
        raise doc.error("must be a table.", key, "write [compare.environments.NAME] with config = \"...\".")
    doc.check_keys(key, entry, ENVIRONMENT_KEYS)
    overrides = entry.get("set", [])
    if not isinstance(overrides, list) or not all(isinstance(x, str) for x in overrides):
        raise doc.error(f"must be a list of \"DOTTED.PATH=VALUE\" strings, got {overrides!r}.", f"{key}.set",
                        'write set = ["components.scattering_l.b=100.0"].')
    config = entry.get("config")
    if config is None:
        loop_doc, source = doc.with_overrides(overrides), (doc.path.name if doc.path else "<config>")
    else:
        if not isinstance(config, str):
            raise doc.error(f"must be a path string, got {config!r}.", f"{key}.config",
                            'write config = "eye_surgery.toml".')
        path = (doc.path.parent if doc.path else Path.cwd()) / config
        if not path.is_file():
            raise doc.error(f"file {str(path)!r} not found.", f"{key}.config",
                            "give a system config, relative to this file.")
        loop_doc, source = load_document(path, overrides), config
    system = load_system(loop_doc)
    require_instances(loop_doc, system, "the comparison")
    if system.components["channel"].builtin != "DelayChannel":
        raise loop_doc.error("the comparison needs a DelayChannel here: it puts the TdpaChannel in "
                             "for the tdpa design itself.", "components.channel.fmu",
                             'write fmu = "DelayChannel".')
    case, supply, prepared = analysis_case(system)
    b = float(system.components["scattering_l"].value("b"))
    return Loop(name, loop_doc, system, case, supply, prepared, b, source)


def _check_points(comparison: Comparison) -> None:
    """Every point the comparison will compute is a valid loop: the jittered channel, the
    sweep's delays within :data:`MAX_DELAY_STEPS` of each loop's step, and a certified family
    that is not empty (``delta_e >= 0``)."""
    doc, settings = comparison.doc, comparison.settings
    for loop in comparison.loops:
        delta = -float(loop.supply[0, 0])
        if "family" in comparison.designs and delta < 0:
            raise doc.error(f"loop {loop.name!r} has delta_e = {delta:.6g} < 0: its environment is not "
                            "passive and the certified family is empty.", "compare.designs",
                            "leave out \"family\" for this loop's comparison.")
        steps = max(settings["delays"]) / loop.h
        if steps > MAX_DELAY_STEPS:
            raise doc.error(f"the largest delay {max(settings['delays']):g} s is {steps:.0f} steps of "
                            f"loop {loop.name!r} (step {loop.h:g} s); at most {MAX_DELAY_STEPS} keep the "
                            "sweep's eigenvalue problems tractable.", "compare.delays",
                            f"use delays up to {MAX_DELAY_STEPS * loop.h:g} s.")
        try:
            load_system(loop.doc, jittered(settings, settings["seeds"][0]))
        except ConfigError as exc:
            raise doc.error(f"loop {loop.name!r} refuses the jitter: {exc.message}", "compare.jitter",
                            exc.fix or "use a smaller jitter.") from None


def jittered(settings: dict, seed: int) -> list:
    """The overrides of a jittered energy run: ``jitter`` each way, the channel's ``seed``."""
    jitter = settings["jitter"]
    return [f"components.channel.jitter1={jitter!r}", f"components.channel.jitter2={jitter!r}",
            f"components.channel.seed={seed}"]


def load_comparison(config, overrides=()) -> Comparison:
    """Read and check a comparison config.

    Parameters
    ----------
    config : str or Path
        A system config, with or without a ``[compare]`` table.
    overrides : iterable of str
        ``DOTTED.PATH=VALUE`` overrides (``--set``) of that file.

    Returns
    -------
    Comparison

    Raises
    ------
    ConfigError
        For any mistake, naming file, line, key and fix.
    """
    doc = load_document(config, overrides)
    show_warnings(load_system(doc).warnings)  # the file is a system config ([compare] included)
    settings, designs = _settings(doc), _designs(doc)
    entries = doc.table("compare.environments")
    if entries:
        loops = tuple(_loop(doc, name, entry) for name, entry in entries.items())
    else:
        loops = (_loop(doc, doc.path.stem if doc.path else "config", {}),)
    comparison = Comparison(doc, loops, designs, settings)
    _check_points(comparison)
    return comparison
