"""Search for the scattering matrix ``B`` that makes the displayed impedance most transparent.

Public API (stable; the parameter-study code calls it per point)
------------------------------------------------------------------
``certified_optimum(env, T, cls="diagonal", bounds="nonneg", b_max=100.0, grid=None,
supply=None) -> Optimum``
    Deterministic, certified minimum of the cost ``J`` (eq. 14) over ``B`` in class ``cls``
    (``"diagonal" | "symmetric" | "full"``) with ``bounds`` (``"nonneg"``: every entry in
    ``[0, b_max]``; ``"signed"``: off-diagonal entries in ``[-b_max, b_max]``). ``env`` is an
    :class:`orchestrator.analysis.environment.Environment` (make one with
    ``orchestrator.analysis.environment.make_environment(fmu, params, family=None)``),
    ``T`` the round-trip delay in s, ``grid`` an :class:`orchestrator.analysis.cost.Grid`
    (``Grid(kind="linear"|"log", w_min, w_max, n)``), ``supply`` an optional IF-OFP pair
    ``(delta_e, eps_e)`` (default: computed from ``env`` by a frequency sweep).
    It exploits the structure result of docs/analysis.md: ``Z_h`` depends on ``B`` through one
    angle ``phi`` only, so the optimum is a one-dimensional global search.
``swarm_optimum(env, T, cls, bounds, b_max, grid, seed=0, swarm=40, iterations=100,
restarts=3, supply=None) -> Optimum``
    The paper's particle-swarm search directly over the entries of ``B`` (own vectorised
    implementation, explicit seeds, restarts).
``Optimum`` (dataclass) fields: ``cls``, ``bounds``, ``b_max``, ``B`` (2x2 ndarray),
``theta`` (rad), ``theta_deg``, ``M`` (2x2), ``J``, ``phi`` (rad, direction of M's first row),
``T``, ``grid``, ``evaluations``, ``boundary`` (True when the infimum lies on the open edge of
the reachable set, i.e. is approached by ever more singular ``B``), ``method``;
``Optimum.to_dict()`` gives plain JSON-ready values.

``family_optimum(env, T, bounds="signed", b_max=100.0, grid=None, supply=None) -> FamilyOptimum``
    The best design of the whole certified family (eq. 4 with an assumed index
    ``0 <= c <= delta_e``; docs/analysis.md section 8), with the curve ``J*(c)``;
    ``wave_optimum(env, T, grid=None, supply=None) -> WaveOptimum``: standard wave variables
    with the ``J``-optimal impedance ``b`` (the family at ``c = 0`` when ``eps_e = 0``).

Modules: :mod:`.classes` (the class optima), :mod:`.family` (the family and wave variables),
:mod:`.batch_cost` (``J`` of many ``M`` at once, the family search's kernel),
:mod:`.structure` (reachable set of ``phi`` per class, ``B`` from ``phi``), :mod:`.reference`
(the certified 1-D search), :mod:`.swarm` (particle swarm). Lower-level pieces live in
:mod:`orchestrator.analysis` (``cost``, ``displayed_impedance``, ``scattering_matrix``,
``ifofp_indices``...).
"""

from ..spec import MODE_PARAMETERS
from .classes import (Optimum, box, certified_optimum, design_assignments,
                      design_overrides, design_values, swarm_optimum)
from .family import FamilyOptimum, WaveOptimum, family_curve, family_optimum, wave_optimum
from .structure import BOUNDS, CLASSES, DESIGNS

__all__ = ["MODE_PARAMETERS", "Optimum", "certified_optimum", "swarm_optimum", "design_values", "design_assignments",
           "design_overrides",
           "box", "CLASSES", "BOUNDS", "DESIGNS", "FamilyOptimum", "WaveOptimum", "family_curve",
           "family_optimum", "wave_optimum"]
