"""Read the analysis case from a system config (the same file the co-simulation runs).

``Z_e`` from the ``environment`` instance (its ``fmu`` and parameters, spec defaults for missing
ones), an optional ``[environment_family]`` (eq. 14), the round trip ``T = T1 + T2`` from the
``channel`` instance, ``B``/``theta``/``mode`` from ``scattering_l``, the operator side from
``human`` and ``hsi``, the cost grid from ``[grid]`` and the search settings from ``[optimize]``.
Every mistake is a :class:`~orchestrator.config.ConfigError` naming the key and the fix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import Document
from ..spec import load_spec
from .cost import KINDS, Grid, GridError
from .environment import (MODELS, Environment, EnvironmentModelError, make_environment,
                          through_teleoperator)
from .operator import operator_admittance
from .scattering import wave_variables

OPTIMIZE_DEFAULTS = {"class": "diagonal", "bounds": "nonneg", "b_max": 100.0, "seed": 0,
                     "swarm": 40, "iterations": 100, "restarts": 3}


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


def _instance(doc: Document, name: str, fmu: str | None = None) -> dict:
    table = doc.get(f"components.{name}")
    if not isinstance(table, dict):
        raise doc.error(f"the analysis needs a component instance `{name}`.", f"components.{name}",
                        f"add a [components.{name}] table" + (f" with fmu = \"{fmu}\"." if fmu else "."))
    if fmu and table.get("fmu") != fmu:
        raise doc.error(f"must be a {fmu}, got {table.get('fmu')!r}.", f"components.{name}.fmu",
                        f"set fmu = \"{fmu}\".")
    return table


def _params(doc: Document, name: str, fmu: str) -> dict:
    table = _instance(doc, name)
    spec = load_spec(fmu)
    defaults = spec.defaults()
    inputs = {v.name for v in spec.of("input")}  # start values of inputs: the co-simulation's
    out = {}
    for key, value in table.items():
        if key == "fmu" or key in inputs:
            continue
        if key not in defaults:
            raise doc.error(f"{fmu} has no parameter {key!r}.", f"components.{name}.{key}",
                            f"use one of {', '.join(sorted(defaults))}.")
        if isinstance(defaults[key], str):
            out[key] = value
        else:
            out[key] = doc.number(f"components.{name}.{key}")
    return out


def _choice(doc: Document, key: str, choices, default):
    value = doc.get(key, default)
    if value not in choices:
        raise doc.error(f"must be one of {', '.join(map(str, choices))}, got {value!r}.", key,
                        f"write {key.split('.')[-1]} = \"{choices[0]}\".")
    return value


def _known(doc: Document, table: str, allowed) -> None:
    """A table of settings holds only ``allowed`` keys (a misspelt one is an error)."""
    body = doc.get(table, {})
    if not isinstance(body, dict):
        raise doc.error("must be a table.", table, f"write [{table}] with {', '.join(allowed)}.")
    for key in body:
        if key not in allowed:
            raise doc.error(f"unknown key {key!r}.", f"{table}.{key}", f"use {', '.join(allowed)}.")


def load_grid(doc: Document) -> Grid:
    """The ``[grid]`` section (defaults: linear, -100..100 rad/s, 1000 points)."""
    _known(doc, "grid", ("kind", "w_min", "w_max", "n"))
    kind = _choice(doc, "grid.kind", KINDS, "linear")
    w_min = doc.number("grid.w_min", -100.0 if kind == "linear" else 0.1)
    w_max = doc.number("grid.w_max", 100.0)
    n = doc.number("grid.n", 1000, integer=True, minimum=2)
    try:
        return Grid(kind, w_min, w_max, n)
    except GridError as exc:
        raise doc.error(f"{exc}.", "grid", "use w_min < w_max (w_min > 0 for kind = \"log\") and n >= 2.") from None


def load_environment(doc: Document) -> Environment:
    """``Z_e`` (family) of the ``environment`` instance, seen through the ``teleoperator``
    instance when that is a PD slave (``Sigma_t``, :func:`through_teleoperator`)."""
    fmu = _instance(doc, "environment").get("fmu")
    if fmu not in MODELS:
        raise doc.error(f"the analysis has no impedance model for fmu {fmu!r}.", "components.environment.fmu",
                        f"use one of {', '.join(MODELS)}.")
    params = _params(doc, "environment", fmu)
    family = None
    if doc.get("environment_family") is not None:
        _known(doc, "environment_family", ("parameter", "spread", "n"))
        family = {"parameter": doc.get("environment_family.parameter"),
                  "spread": doc.number("environment_family.spread", 0.05, minimum=0.0),
                  "n": doc.number("environment_family.n", 5, integer=True, minimum=1)}
        if family["parameter"] not in params and family["parameter"] not in load_spec(fmu).defaults():
            raise doc.error(f"{fmu} has no parameter {family['parameter']!r}.", "environment_family.parameter",
                            f"use one of {', '.join(MODELS[fmu][0])}.")
    try:
        env = make_environment(fmu, params, family)
    except EnvironmentModelError as exc:
        raise doc.error(f"{exc}.", "environment_family" if family else "components.environment",
                        "use non-negative parameters and 0 <= spread < 1.") from None
    if doc.get("components.teleoperator") is None:
        return env
    slave = {**load_spec("Teleoperator").defaults(), **_params(doc, "teleoperator", "Teleoperator")}
    if slave["mode"] != "pd":
        return env
    return through_teleoperator(env, *(float(slave[k]) for k in ("m_s", "b_s", "Kp", "Kd")))


def load_optimize(doc: Document) -> dict:
    """The ``[optimize]`` section, checked, with defaults."""
    from ..optimize.structure import BOUNDS, CLASSES

    out = dict(OPTIMIZE_DEFAULTS)
    out["class"] = _choice(doc, "optimize.class", CLASSES, out["class"])
    out["bounds"] = _choice(doc, "optimize.bounds", BOUNDS, out["bounds"])
    out["b_max"] = doc.number("optimize.b_max", out["b_max"], positive=True)
    for key in ("seed", "swarm", "iterations", "restarts"):
        out[key] = doc.number(f"optimize.{key}", out[key], integer=True, minimum=0 if key == "seed" else 1)
    unknown = set(doc.get("optimize", {}) or {}) - set(out)
    if unknown:
        raise doc.error(f"unknown setting(s) {sorted(unknown)}.", f"optimize.{sorted(unknown)[0]}",
                        f"use {', '.join(out)}.")
    return out


def load_case(doc: Document) -> Case:
    """The whole analysis case of a system config."""
    env = load_environment(doc)
    channel = _params(doc, "channel", _instance(doc, "channel", "DelayChannel")["fmu"])
    defaults = load_spec("DelayChannel").defaults()
    T1, T2 = (float(channel.get(k, defaults[k])) for k in ("T1", "T2"))
    for key, value in (("T1", T1), ("T2", T2)):
        if value < 0:
            raise doc.error(f"must be >= 0, got {value}.", f"components.channel.{key}", "use a delay >= 0 s.")
    sc = {**load_spec("ScatteringLeft").defaults(),
          **_params(doc, "scattering_l", _instance(doc, "scattering_l", "ScatteringLeft")["fmu"])}
    mode = sc["mode"]
    if mode not in ("generalized", "wave"):
        raise doc.error(f"mode must be generalized or wave, got {mode!r}.", "components.scattering_l.mode",
                        "write mode = \"generalized\".")
    B = np.array([[sc["b11"], sc["b12"]], [sc["b21"], sc["b22"]]], dtype=float)
    theta = float(sc["theta"]) if "theta" in _instance(doc, "scattering_l") else None
    if mode == "wave":
        if not sc["b"] > 0:
            raise doc.error("wave impedance must be > 0.", "components.scattering_l.b", "use b > 0.")
        B, theta = wave_variables(sc["b"])
    human = _params(doc, "human", "Human") if doc.get("components.human") else {}
    hsi = _params(doc, "hsi", "HSI") if doc.get("components.hsi") else {}
    return Case(env=env, T1=T1, T2=T2, B=B, theta=theta, mode=mode,
                left=operator_admittance(human, hsi), grid=load_grid(doc), optimize=load_optimize(doc))
