"""What designing a config's ``M`` starts from: the IF-OFP indices of both sides, the cost
prepared on ``[grid]``, and the check that the grid resolves ``J``."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..analysis.cost import GridError, cost_from, prepare
from ..analysis.dissipativity import Indices, family_indices, ifofp_sweep
from ..case import Case, load_case
from ..config import Document
from ..system import System, load_system, show_warnings
from .apply import apply_design

#: ``J`` may move by this much (relative) on the grid of twice the points before the grid is
#: said not to resolve the integrand.
GRID_CHANGE = 0.01
#: The sweep's and the LMI's index may differ by this much (relative, at least absolute) before
#: they are said to disagree: the KYP LMI's solver is accurate to about 1e-8.
LMI_AGREEMENT = 1e-5


@dataclass(frozen=True)
class ConfigIndices:
    """The IF-OFP indices of a config's loop (docs/analysis.md).

    Attributes
    ----------
    env : Indices
        The environment's, by the frequency sweep (exact to rounding).
    left : Indices
        The operator side's (human and HSI), by the sweep.
    lmi : Indices
        The environment's by the KYP LMI (cvxpy), the cross-check of ``env``.
    disagreements : list of (str, float, float)
        ``(name, sweep, lmi)`` of each environment index on which the two differ by more than
        :data:`LMI_AGREEMENT`.
    """

    env: Indices
    left: Indices
    lmi: Indices
    disagreements: list

    @property
    def supply(self) -> tuple:
        """``(delta_e, eps_e)``."""
        return self.env.delta, self.env.eps


def config_indices(case, doc) -> ConfigIndices:
    """The IF-OFP indices of ``case`` (from :func:`orchestrator.case.load_case` of ``doc``).

    Raises
    ------
    ConfigError
        For a free-space environment, an impedance without finite indices, a supply matrix
        that is not indefinite, or an operator side whose indices overflow.
    """
    if any(not np.any(num) for num, _ in case.env.polys):
        raise doc.error("the environment's impedance is zero (free space): it has no finite "
                        "output-feedback index to design M for.", "components.environment",
                        "give the environment a stiffness or damping > 0.")
    try:
        env = family_indices(case.env.polys, "sweep")
        lmi = family_indices(case.env.polys, "lmi")
    except ValueError as exc:  # e.g. Z_e = 0 (k = b = 0): no finite output-feedback index
        raise doc.error(f"the environment's impedance has no finite IF-OFP indices ({exc}).",
                        "components.environment", "check the environment parameters (a zero "
                        "impedance, e.g. k = b = 0, cannot be analysed).") from None
    disagreements = [(name, getattr(env, name), getattr(lmi, name)) for name in ("delta", "eps")
                     if abs(getattr(env, name) - getattr(lmi, name))
                     > LMI_AGREEMENT * max(1.0, abs(getattr(env, name)))]
    if env.delta * env.eps >= 0.25:
        raise doc.error("the environment's supply matrix is not indefinite.", "components.environment",
                        "check the environment parameters.")
    try:
        left = ifofp_sweep(*case.left)
    except ValueError as exc:  # e.g. K_h = 1e308: Y_m's coefficients overflow
        raise doc.error(f"the operator side (human and HSI) has no IF-OFP indices ({exc}).",
                        "components.human", "use arm and device parameters of a physical size "
                        "(K_h, B_h, m_h of the human, m_d, b_d of the HSI).") from None
    return ConfigIndices(env, left, lmi, disagreements)


def prepared_cost(case, doc):
    """The cost ``J`` of ``case`` prepared on its ``[grid]``
    (:func:`orchestrator.analysis.cost.prepare`); a grid it cannot use is a ConfigError."""
    try:
        return prepare(case.env, case.grid, case.T)
    except GridError as exc:
        raise doc.error(f"{exc}.", "grid.n", "use an even n on a symmetric linear grid (so w = 0 is not a "
                        "grid point) or kind = \"log\".") from None


@dataclass(frozen=True)
class GridCheck:
    """``J`` of a design on the grid of twice the points (:func:`grid_check`).

    Attributes
    ----------
    J_2n : float
        ``J`` on the finer grid.
    change : float
        Its relative change against the config's grid.
    n : int
        Points of the finer grid.
    """

    J_2n: float
    change: float
    n: int

    @property
    def resolved(self) -> bool:
        """Whether ``J`` moved by at most :data:`GRID_CHANGE`."""
        return abs(self.change) <= GRID_CHANGE

    def to_dict(self) -> dict:
        return {"J_2n": self.J_2n, "change": self.change}


def grid_check(M, case) -> GridCheck:
    """``J`` of ``M`` on ``case``'s grid with twice the points, against the grid's own."""
    fine = replace(case.grid, n=2 * case.grid.n)
    J = float(cost_from(M, prepare(case.env, case.grid, case.T)))
    J2 = float(cost_from(M, prepare(case.env, fine, case.T)))
    return GridCheck(J2, J2 / J - 1.0 if J > 0 else 0.0, fine.n)


@dataclass(frozen=True)
class Options:
    """What ``telecosim optimize`` is asked beside the config; None: the config's ``[optimize]``
    (``certify``: :func:`orchestrator.design.optimum.default_certificate`, ``margin``:
    :data:`orchestrator.optimization.sampled.MARGIN`).

    Attributes
    ----------
    cls : str, optional
        The design set: an eq. (4) class, ``family``, ``wave`` or (sampled only) ``free``.
    certify : str, optional
        ``"sampled"`` or ``"continuous"``.
    margin : float, optional
        The smallest sampled certificate margin accepted.
    bounds : str, optional
        Bounds of ``B``.
    seed : int, optional
        The swarm's seed.
    apply : bool
        Also write a copy of the config with the optimum (:func:`~.apply.apply_design`).
    """

    cls: str | None = None
    certify: str | None = None
    margin: float | None = None
    bounds: str | None = None
    seed: int | None = None
    apply: bool = False


@dataclass(frozen=True)
class Problem:
    """A config set up for the search of its design (:func:`load_problem`).

    Attributes
    ----------
    config : path
        The config file.
    overrides : sequence of str
        Its ``--set`` overrides.
    case : Case
    system : System
        The validated config (its document: :attr:`doc`).
    settings : dict
        ``[optimize]`` with the class, bounds and seed of the :class:`Options`.
    indices : ConfigIndices
    prepared : Prepared
        The cost on ``[grid]`` (:func:`prepared_cost`).
    out : path or None
        The ``--out`` directory asked for (see :meth:`output_dir`).
    """

    config: object
    overrides: tuple
    case: Case
    system: System
    settings: dict
    indices: ConfigIndices
    prepared: object
    out: object

    @property
    def doc(self) -> Document:
        """The config's document (the system's)."""
        return self.system.doc

    @property
    def supply(self) -> tuple:
        """The environment's ``(delta_e, eps_e)``."""
        return self.indices.supply

    def output_dir(self) -> Path:
        """The output directory, created (:meth:`orchestrator.config.Document.output_dir`)."""
        return self.doc.output_dir(self.out)

    def apply(self, values: dict) -> Path:
        """Write ``OUT/<config stem>_optimized.toml``: the config with the block parameters
        ``values`` in both scattering blocks (:func:`~.apply.apply_design`)."""
        target = self.output_dir() / f"{Path(self.config).stem}_optimized.toml"
        return apply_design(Path(self.config), self.overrides, values, target)


def load_problem(config, overrides=(), out=None, options: Options = Options()) -> Problem:
    """Load, validate and analyse ``config`` for :func:`orchestrator.design.optimum.optimize`."""
    system = load_system(config, overrides)
    show_warnings(system.warnings)
    doc = system.doc
    case = load_case(system)
    settings = dict(case.optimize)
    settings.update({k: v for k, v in (("class", options.cls), ("bounds", options.bounds),
                                       ("seed", options.seed)) if v is not None})
    indices = config_indices(case, doc)
    prepared = prepared_cost(case, doc)
    return Problem(config, tuple(overrides), case, system, settings, indices, prepared, out)
