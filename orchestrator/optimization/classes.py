"""The optimum of ``B`` in a class (diagonal, symmetric, full) and bound variant: the certified
one-dimensional search (docs/analysis.md section 3) and the paper's particle swarm."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..analysis.cost import Grid, Prepared, cost_from, prepare
from ..analysis.dissipativity import family_indices
from ..analysis.scattering import batch_matrices, check_supply, scattering_matrix, supply_matrix
from . import reference, structure, swarm as pso
from .structure import check_class

@dataclass(frozen=True)
class Optimum:
    """An optimised scattering design (see the module docstring)."""

    cls: str
    bounds: str
    b_max: float
    B: np.ndarray
    theta: float
    M: np.ndarray
    J: float
    phi: float
    T: float
    grid: Grid
    evaluations: int
    boundary: bool
    method: str
    supply: tuple = field(default=(0.0, 0.0))

    @property
    def theta_deg(self) -> float:
        return float(np.degrees(self.theta))

    def to_dict(self) -> dict:
        """JSON-ready values (lists and floats)."""
        return {"class": self.cls, "bounds": self.bounds, "b_max": float(self.b_max),
                "B": self.B.tolist(), "theta": self.theta, "theta_deg": self.theta_deg,
                "M": self.M.tolist(), "J": float(self.J), "phi_deg": float(np.degrees(self.phi)),
                "T": float(self.T), "grid": self.grid.to_dict(), "evaluations": int(self.evaluations),
                "boundary": bool(self.boundary), "method": self.method,
                "delta_e": float(self.supply[0]), "eps_e": float(self.supply[1])}


def design_values(B, theta: float) -> dict:
    """The parameters that apply ``B`` and ``theta`` (rad) to a ScatteringLeft or
    ScatteringRight block: ``mode = "generalized"``, ``b11`` .. ``b22``, ``theta``."""
    return {"mode": "generalized", "b11": float(B[0][0]), "b12": float(B[0][1]),
            "b21": float(B[1][0]), "b22": float(B[1][1]), "theta": float(theta)}


def design_assignments(values: dict, sides=("scattering_l", "scattering_r")) -> dict:
    """``{dotted path: value}`` that gives both scattering blocks ``values`` (e.g.
    :func:`design_values`)."""
    return {f"components.{side}.{name}": value for side in sides for name, value in values.items()}


def design_overrides(values: dict, sides=("scattering_l", "scattering_r")) -> list:
    """The same as ``DOTTED.PATH=VALUE`` overrides (``--set``); ``repr`` writes a TOML float or
    literal string."""
    return [f"{key}={value!r}" for key, value in design_assignments(values, sides).items()]


def _setup(env, T, cls, bounds, b_max, grid, supply, prepared):
    check_class(cls, bounds)
    if not (np.isfinite(b_max) and b_max > 0):
        raise ValueError(f"b_max must be > 0, got {b_max!r}")
    grid = grid or Grid()
    if supply is None:
        ind = family_indices(env.polys)
        supply = (ind.delta, ind.eps)
    Pe = supply_matrix(*supply)
    check_supply(Pe)
    prep = prepared if prepared is not None else prepare(env, grid, T)
    return grid, prep, Pe, (float(supply[0]), float(supply[1]))


def _design(B, Pe, prep, **fields) -> Optimum:
    s = scattering_matrix(B, Pe)
    J = float(cost_from(s.M, prep))
    return Optimum(B=s.B, theta=s.theta, M=s.M, J=J, phi=structure.phi_of(s.M), **fields)


def certified_optimum(env, T: float, cls: str = "diagonal", bounds: str = "nonneg", b_max: float = 100.0,
                      grid: Grid | None = None, supply=None, prepared: Prepared | None = None) -> Optimum:
    """Certified minimum of ``J`` over the class (one-dimensional global search over ``phi``).

    ``prepared``: ``prepare(env, grid, T)`` when the caller has it already (e.g. for several
    classes of the same case), else it is computed here.

    Examples
    --------
    >>> from orchestrator.analysis.environment import make_environment
    >>> env = make_environment("SpringDamper", {"k": 500.0, "b": 20.0})
    >>> opt = certified_optimum(env, 0.001, "diagonal", "nonneg", 100.0, Grid("linear", -100, 100, 1000))
    >>> round(opt.J)
    734
    """
    grid, prep, Pe, supply = _setup(env, T, cls, bounds, b_max, grid, supply, prepared)
    arcs = structure.reachable_arcs(Pe, cls, bounds)
    found = reference.search(prep, Pe, arcs)
    B = structure.b_from_phi(found.phi, Pe, cls, bounds, b_max)
    return _design(B, Pe, prep, cls=cls, bounds=bounds, b_max=float(b_max), T=float(T), grid=grid,
                   evaluations=found.evaluations, boundary=found.boundary, method="reference", supply=supply)


def _unpack(x: np.ndarray, cls: str) -> np.ndarray:
    """Swarm coordinates -> stack of ``B``: diagonal (b11, b22), symmetric (b11, b12, b22), full (b11, b12, b21, b22)."""
    K = x.shape[0]
    B = np.zeros((K, 2, 2))
    if cls == "diagonal":
        B[:, 0, 0], B[:, 1, 1] = x[:, 0], x[:, 1]
    elif cls == "symmetric":
        B[:, 0, 0], B[:, 0, 1], B[:, 1, 0], B[:, 1, 1] = x[:, 0], x[:, 1], x[:, 1], x[:, 2]
    else:
        B[:, 0, 0], B[:, 0, 1], B[:, 1, 0], B[:, 1, 1] = x[:, 0], x[:, 1], x[:, 2], x[:, 3]
    return B


def box(cls: str, bounds: str, b_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the swarm coordinates (eq. 15; ``signed``: off-diagonals in ``[-b_max, b_max]``)."""
    diag_idx = {"diagonal": [0, 1], "symmetric": [0, 2], "full": [0, 3]}[cls]
    dim = {"diagonal": 2, "symmetric": 3, "full": 4}[cls]
    lower = np.array([0.0 if (i in diag_idx or bounds == "nonneg") else -b_max for i in range(dim)])
    return lower, np.full(dim, float(b_max))


def swarm_optimum(env, T: float, cls: str = "diagonal", bounds: str = "nonneg", b_max: float = 100.0,
                  grid: Grid | None = None, seed: int = 0, swarm: int = 40, iterations: int = 100,
                  restarts: int = 3, supply=None, prepared: Prepared | None = None) -> Optimum:
    """The paper's particle-swarm search over the entries of ``B`` (singular candidates cost ``inf``;
    ``prepared`` as for :func:`certified_optimum`)."""
    grid, prep, Pe, supply = _setup(env, T, cls, bounds, b_max, grid, supply, prepared)

    def f(x):
        M, valid = batch_matrices(_unpack(x, cls), Pe)
        J = np.full(x.shape[0], np.inf)
        if np.any(valid):
            with np.errstate(all="ignore"):
                J[valid] = cost_from(M[valid], prep)
        return np.where(np.isfinite(J), J, np.inf)

    lower, upper = box(cls, bounds, b_max)
    res = pso.minimise(f, lower, upper, seed=seed, swarm=swarm, iterations=iterations, restarts=restarts)
    return _design(_unpack(res.x[None, :], cls)[0], Pe, prep, cls=cls, bounds=bounds, b_max=float(b_max),
                   T=float(T), grid=grid, evaluations=res.evaluations, boundary=False, method="swarm",
                   supply=supply)
