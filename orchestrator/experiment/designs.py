"""A design's recipe applied to a loop: the scattering blocks' parameters, TDPA on the channel,
or direct force reflection (the blocks bypassed).

Every recipe gives a copy of the loop's config document (:class:`Applied`), so the design's
loop is validated exactly as ``telecosim run`` would validate it, with its ``M`` and the
continuous model of what the hand feels (eq. 7, times the master-side scale ``s_v s_f``). The
experiment (:mod:`.run`) and ``telecosim compare`` (:mod:`orchestrator.compare`) apply their
designs here.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from ..analysis.cost import cost_from
from ..analysis.impedance import displayed_impedance
from ..analysis.scattering import ScatteringError, rotation, scattering_matrix, wave_variables
from ..config import Document
from ..optimization import design_overrides, design_values
from ..system import CONNECTION_RE

#: Direct force reflection joins, per scattering block, the source of each input to where the
#: paired output went: velocity forward (``xdot_m -> u_l``, ``u_r -> xdot_s``), force back
#: (``v_l -> f_m``, ``f_e -> v_r``).
BYPASS = {"scattering_l": (("xdot_m", "u_l"), ("v_l", "f_m")),
          "scattering_r": (("u_r", "xdot_s"), ("f_e", "v_r"))}


@dataclass(frozen=True)
class Applied:
    """A design applied to the loop.

    Attributes
    ----------
    doc : Document
        The experiment's config with the design.
    label : str
        What the design is, in words and numbers.
    B, M : ndarray or None
        ``B`` and ``M = R(theta) B`` (None for direct force reflection).
    theta : float or None
        ``theta`` (rad).
    scale : float
        ``s_v s_f`` of the left block (1 for direct force reflection, which has none).
    J : float or None
        The cost (eq. 14) of ``M`` on ``[grid]``.
    """

    doc: Document
    label: str
    B: np.ndarray | None
    M: np.ndarray | None
    theta: float | None
    scale: float
    J: float | None

    def displayed(self, Ze, s, T: float) -> np.ndarray:
        """The continuous impedance the hand feels: ``s_v s_f Z_h`` (eq. 7), or ``Z_e e^{-sT}``
        for direct force reflection (``T`` the round trip)."""
        if self.M is None:
            return np.asarray(Ze) * np.exp(-np.asarray(s) * T)
        return self.scale * displayed_impedance(self.M, Ze, s, T)


def _kept(text) -> bool:
    """Whether an ``"instance.variable"`` string names no scattering block."""
    return not (isinstance(text, str) and text.split(".", 1)[0] in BYPASS)


def _without_blocks(data: dict) -> None:
    """Drop what names a scattering block from ``record.signals`` and ``[export]`` (in place)."""
    record = data.get("record")
    if isinstance(record, dict) and isinstance(record.get("signals"), list):
        record["signals"] = [s for s in record["signals"] if _kept(s)]
    export = data.get("export")
    if not isinstance(export, dict):
        return
    for key in ("inputs", "outputs"):
        if isinstance(export.get(key), list):
            export[key] = [s for s in export[key] if _kept(s)]
    parameters = export.get("parameters")
    if isinstance(parameters, list):
        export["parameters"] = [s for s in parameters if _kept(s)]
    elif isinstance(parameters, dict):
        kept = {}
        for name, targets in parameters.items():
            targets = [s for s in targets if _kept(s)] if isinstance(targets, list) else targets
            if targets and (isinstance(targets, list) or _kept(targets)):
                kept[name] = targets
        export["parameters"] = kept


def bypass(data: dict) -> dict:
    """Config data with the scattering blocks removed and their ports joined (:data:`BYPASS`;
    each block's inputs must come from outside the pair, as through a channel); what named them
    in ``record.signals`` and ``[export]`` goes with them."""
    data = copy.deepcopy(data)
    _without_blocks(data)
    parsed = [CONNECTION_RE.match(text).groups() for text in data.get("connections", [])]
    source = {(b, port): (a, out) for a, out, b, port in parsed}
    joined = []
    for a, out, b, port in parsed:
        if b in BYPASS:
            continue
        if a in BYPASS:
            inlet = next(i for i, o in BYPASS[a] if o == out)
            a, out = source[(a, inlet)]
        joined.append(f"{a}.{out} -> {b}.{port}")
    data["connections"] = joined
    for name in BYPASS:
        data["components"].pop(name, None)
    return data


#: The channel overrides of the ``tdpa`` recipe: the time-domain passivity approach on the
#: wave lanes (docs/components.md, TdpaChannel) in place of the loop's DelayChannel.
TDPA = ('components.channel.fmu="TdpaChannel"', 'components.channel.lanes="wave"')


def _scattering(doc, design, case, supply):
    """``B``, ``theta``, the blocks' parameters (None: ``mode = "generalized"`` with ``B``,
    ``theta``) and the label of a scattering recipe."""
    values = design.values
    try:
        if design.recipe == "optimum":
            best = case.optimum(values["class"], values["bounds"])
            return best.B, best.theta, None, (f"certified optimum, {values['class']}/{values['bounds']} B"
                                              f" on [grid]")
        if design.recipe == "family":
            best = case.family_optimum(values["bounds"])
            return best.B, best.theta, None, (f"certified family optimum, {values['bounds']} B on [grid], "
                                              f"c = {best.c:.4g} ({best.location})")
        if design.recipe in ("wave", "wave_optimum", "tdpa"):
            b = case.wave_optimum().b if design.recipe == "wave_optimum" else values["b"]
            B, theta = wave_variables(b)
            label = {"wave": "standard wave variables", "wave_optimum": "standard wave variables, J-optimal",
                     "tdpa": "TDPA (TdpaChannel, lanes = wave) on standard wave variables"}[design.recipe]
            return B, theta, {"mode": "wave", "b": float(b)}, f"{label}, b = {b:.6g} N s/m"
        B = np.array(values["B"])
        if design.recipe == "eq4":
            return B, scattering_matrix(B, supply).theta, None, "given B, theta from eq. (4)"
        theta = math.radians(values["theta_deg"])
        scattering_matrix(B, supply, theta=theta)  # refuses a singular or ill-conditioned B
        return B, theta, None, "given B and theta"
    except ScatteringError as exc:
        raise doc.error(f"{exc}.", design.key, "give an invertible, well-conditioned B.") from None
    except ValueError as exc:  # the certified family is empty (delta_e < 0)
        raise doc.error(f"{exc}.", design.key, "use a recipe of eq. (4) or wave variables.") from None


def apply(doc, system, design, case, supply, prepared) -> Applied:
    """Apply ``design`` to a loop.

    Parameters
    ----------
    doc : Document
        The loop's config (the design is applied to a copy).
    system : System
        ``doc`` validated.
    design : Design
        The recipe (:data:`orchestrator.experiment.definition.RECIPES`) and its values.
    case : orchestrator.case.Case
        The analysis case of the loop (environment, delay, ``[grid]``).
    supply : ndarray
        The environment's supply matrix ``P_e`` (eq. 4 for ``eq4``).
    prepared : object
        ``orchestrator.analysis.cost.prepare(case.env, case.grid, case.T)``, for ``J``.

    Returns
    -------
    Applied
        ``J`` of ``tdpa`` is that of its wave variables: at a constant delay of whole steps its
        controllers never act (docs/analysis.md section 7).

    Raises
    ------
    ConfigError
        When the recipe cannot be applied (a singular ``B``, an empty family, a ``tdpa`` loop
        whose ``channel`` is not a DelayChannel).
    """
    left = system.components["scattering_l"]
    scale = float(left.value("s_v")) * float(left.value("s_f"))
    if design.recipe == "direct":
        data = bypass(doc.data)
        label = "direct force reflection (velocity forward, force back, no scattering)"
        if scale != 1.0:
            label += "; the left block's scale factors s_v, s_f go with it"
        applied = Document(data=data, path=doc.path, text=doc.text,
                           overridden=set(doc.overridden) | {"connections"})
        return Applied(applied, label, None, None, None, 1.0, None)
    extra = ()
    if design.recipe == "tdpa":
        channel = system.components.get("channel")
        if channel is None or channel.builtin != "DelayChannel":
            raise doc.error("recipe 'tdpa' puts a TdpaChannel in place of the loop's DelayChannel "
                            "`channel`, which this loop does not have.", "components.channel"
                            if channel is not None else design.key,
                            "give the loop a DelayChannel instance named channel.")
        extra = TDPA
    B, theta, values, label = _scattering(doc, design, case, supply)
    values = values or design_values(B, theta)
    M = rotation(theta) @ B
    J = float(cost_from(M, prepared))
    label += (f": B = [[{B[0, 0]:.4g}, {B[0, 1]:.4g}], [{B[1, 0]:.4g}, {B[1, 1]:.4g}]], "
              f"theta = {math.degrees(theta):.2f} deg, J = {J:.4g}")
    if scale != 1.0:
        label += f", scale s_v s_f = {scale:g}"
    return Applied(doc.with_overrides([*design_overrides(values), *extra]), label, B, M, float(theta),
                   scale, J)


def continuous_model(experiment, applied: Applied, case, s) -> np.ndarray:
    """What the identified FRF should approach in continuous time: ``s_v s_f Z_h`` of eq. (7)
    for the nominal environment (:meth:`Applied.displayed`), plus the HSI's ``m_d s + b_d`` when
    the handle's force is identified (its sensor sees the whole device)."""
    Z = applied.displayed(case.env.nominal().response(s)[0], s, case.T)
    if experiment.settings["force"] != "f_m":
        hsi = experiment.system.components["hsi"]
        Z = Z + float(hsi.value("m_d")) * s + float(hsi.value("b_d"))
    return Z
