"""The analysis case of a system config (the same file the co-simulation runs).

The config is validated exactly as ``telecosim run`` validates it (unknown sections, keys and
values are errors), then read: ``Z_e`` from the ``environment`` instance (an optional
``[environment_family]``, eq. 14), seen through the ``teleoperator`` when that is a PD slave,
the round trip ``T = T1 + T2`` from the ``channel``, ``B``/``theta``/``mode`` from
``scattering_l``, the operator side from ``human`` and ``hsi``, the cost grid from ``[grid]``
and the search settings from ``[optimize]`` (both read by :mod:`orchestrator.system`, which
validates them for every command). Every mistake is a
:class:`~orchestrator.config.ConfigError` naming the key and the fix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .analysis.cost import Grid, GridError, check_delay, prepare
from .analysis.dissipativity import family_indices
from .analysis.environment import (MODELS, Environment, EnvironmentModelError, make_environment,
                                   through_teleoperator)
from .analysis.operator import operator_admittance
from .analysis.scattering import supply_matrix, wave_variables
from .config import Document
from .optimization import certified_optimum, family_optimum, wave_optimum
from .system import System, grid_settings, load_system, optimize_settings

@dataclass(frozen=True)
class Case:
    """Everything the analysis needs from one config."""

    env: Environment
    T1: float
    T2: float
    B: np.ndarray
    theta: float | None      # fixed by the config, else None (eq. 4)
    mode: str
    left: tuple              # (num, den) of the operator admittance Y_m
    grid: Grid
    optimize: dict

    @property
    def T(self) -> float:
        return self.T1 + self.T2

    def optimum(self, cls: str | None = None, bounds: str | None = None):
        """The certified optimum of ``B`` for this case (:func:`orchestrator.optimization.certified_optimum`
        over ``[grid]``; class and bounds default to ``[optimize]``, ``b_max`` is ``[optimize]``'s)."""
        opt = self.optimize
        return certified_optimum(self.env, self.T, cls or opt["class"], bounds or opt["bounds"],
                                 opt["b_max"], self.grid)

    def family_optimum(self, bounds: str | None = None):
        """The certified family's optimum for this case (:func:`orchestrator.optimization.family_optimum`
        over ``[grid]``; bounds default to ``[optimize]``'s, ``b_max`` is ``[optimize]``'s).

        Raises
        ------
        ValueError
            When ``delta_e < 0`` (the family is empty)."""
        opt = self.optimize
        return family_optimum(self.env, self.T, bounds or opt["bounds"], opt["b_max"], self.grid)

    def wave_optimum(self):
        """Standard wave variables with the ``J``-optimal ``b`` over ``[grid]``
        (:func:`orchestrator.optimization.wave_optimum`)."""
        return wave_optimum(self.env, self.T, self.grid)


def _parameters(doc: Document, system: System, name: str, fmu=None) -> dict:
    """The parameters of instance ``name`` (spec start values where the config gives none);
    ``fmu``: the component it must be, or a tuple of those it may be (the first is the fix)."""
    component = system.components.get(name)
    allowed = (fmu,) if isinstance(fmu, str) else tuple(fmu or ())
    if component is None:
        raise doc.error(f"the analysis needs a component instance `{name}`.", f"components.{name}",
                        f"add a [components.{name}] table"
                        + (f" with fmu = \"{allowed[0]}\"." if allowed else "."))
    if allowed and component.builtin not in allowed:
        raise doc.error(f"must be a {' or a '.join(allowed)}, got {component.fmu!r}.",
                        f"{component.key}.fmu", f"set fmu = \"{allowed[0]}\".")
    if component.builtin is None:
        raise doc.error(f"the analysis has no model of the FMU {component.fmu!r}.",
                        f"{component.key}.fmu", "use one of the shipped components for the analysis.")
    return {p.name: component.value(p.name) for p in component.interface.of("parameter")}


def _environment(doc: Document, system: System) -> Environment:
    """``Z_e`` (family) of the ``environment`` instance, seen through the ``teleoperator``
    instance when that is a PD slave (``Sigma_t``, :func:`through_teleoperator`)."""
    params = _parameters(doc, system, "environment")
    fmu = system.components["environment"].builtin
    if fmu not in MODELS:
        raise doc.error(f"the analysis has no impedance model for fmu {fmu!r}.", "components.environment.fmu",
                        f"use one of {', '.join(MODELS)}.")
    family = None
    if doc.get("environment_family") is not None:
        family = {"parameter": doc.get("environment_family.parameter"),
                  "spread": doc.number("environment_family.spread", 0.05, minimum=0.0),
                  "n": doc.number("environment_family.n", 5, integer=True, minimum=1)}
        if not isinstance(family["parameter"], str) or family["parameter"] not in MODELS[fmu][0]:
            raise doc.error(f"must name a parameter of {fmu}, got {family['parameter']!r}.",
                            "environment_family.parameter",
                            f"write parameter = \"{MODELS[fmu][0][0]}\" (one of {', '.join(MODELS[fmu][0])}).")
    try:
        env = make_environment(fmu, {k: params[k] for k in MODELS[fmu][0]}, family)
    except EnvironmentModelError as exc:
        raise doc.error(f"{exc}.", "environment_family" if family else "components.environment",
                        "use non-negative parameters and 0 <= spread < 1.") from None
    if "teleoperator" not in system.components:
        return env
    slave = _parameters(doc, system, "teleoperator", "Teleoperator")
    if system.components["teleoperator"].choice("mode") != "pd":  # its items: spec.toml
        return env
    return through_teleoperator(env, *(float(slave[k]) for k in ("m_s", "b_s", "Kp", "Kd")))


def load_case(config) -> Case:
    """The whole analysis case of a system config: a :class:`~orchestrator.config.Document`
    (validated as ``telecosim run`` does) or a :class:`~orchestrator.system.System` (validated
    already: its document is not validated again)."""
    system = load_system(config)
    doc = system.doc
    grid, optimize = grid_settings(doc), optimize_settings(doc)  # their limits, before any work
    env = _environment(doc, system)
    # a TdpaChannel at a constant delay is the DelayChannel with idle controllers
    channel = _parameters(doc, system, "channel", ("DelayChannel", "TdpaChannel"))
    lanes = (system.components["channel"].choice("lanes")
             if system.components["channel"].builtin == "TdpaChannel" else "wave")
    if lanes != "wave":
        raise doc.error(f"the analysis has no model of a TdpaChannel with lanes = "
                        f"{lanes!r}: its controllers act whenever the position-force "
                        "channel generates energy, which it does at any delay.",
                        "components.channel.lanes", "analyse the loop with a DelayChannel, or "
                        "use lanes = \"wave\" (idle controllers at a constant delay).")
    T1, T2 = float(channel["T1"]), float(channel["T2"])  # >= 0 (spec.toml, checked by the system)
    try:
        check_delay(grid, T1 + T2)
    except GridError as exc:
        raise doc.error(f"{exc}.", "components.channel.T1" if T1 >= T2 else "components.channel.T2",
                        "use a round-trip delay T1 + T2 that fits the grid's band (or narrow [grid]).") from None
    sc = _parameters(doc, system, "scattering_l", "ScatteringLeft")
    mode = system.components["scattering_l"].choice("mode")  # an item (checked by the system)
    B = np.array([[sc["b11"], sc["b12"]], [sc["b21"], sc["b22"]]], dtype=float)
    theta = float(sc["theta"]) if "theta" in system.components["scattering_l"].values else None
    if mode == "wave":
        if not sc["b"] > 0:
            raise doc.error("wave impedance must be > 0.", "components.scattering_l.b", "use b > 0.")
        B, theta = wave_variables(sc["b"])
    # the operator side (stability test only): the shipped Human and HSI, else their defaults
    human, hsi = ({} if system.components.get(name) is None or system.components[name].builtin is None
                  else _parameters(doc, system, name, fmu) for name, fmu in (("human", "Human"), ("hsi", "HSI")))
    return Case(env=env, T1=T1, T2=T2, B=B, theta=theta, mode=mode,
                left=operator_admittance(human, hsi), grid=grid, optimize=optimize)


def analysis_case(config) -> tuple:
    """The analysis case of a config (:func:`load_case`), the environment's supply matrix
    ``P_e`` (IF-OFP indices by sweep) and the cost of ``[grid]`` prepared
    (:func:`orchestrator.analysis.cost.prepare`): what applying and costing designs needs. A grid
    point on a pole of ``Z_e`` is a :class:`~orchestrator.config.ConfigError` at ``[grid]``;
    ``config`` as :func:`load_case` takes it."""
    system = load_system(config)
    case = load_case(system)
    indices = family_indices(case.env.polys)
    try:
        prepared = prepare(case.env, case.grid, case.T)
    except GridError as exc:
        raise system.doc.error(f"{exc}.", "grid", "use kind = \"log\" or an even n on a "
                               "symmetric linear grid (w = 0 is a pole).") from None
    return case, supply_matrix(indices.delta, indices.eps), prepared
