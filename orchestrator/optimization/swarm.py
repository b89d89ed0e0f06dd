"""Particle swarm over the entries of ``B`` (the paper's method), vectorised over the swarm.

Our own implementation (about 40 lines) rather than a library: the cost is a batched numpy
function, so one call per iteration evaluates the whole swarm; pyswarms, the usual choice, is
no longer maintained, and scipy has no PSO. Global-best PSO with Clerc's constriction
coefficients (inertia 0.7298, acceleration 1.49618), velocities limited to a fifth of the box,
positions clipped to the box; restarts are independent swarms from ``SeedSequence(seed).spawn``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

INERTIA = 0.7298
ACCEL = 1.49618


@dataclass(frozen=True)
class SwarmResult:
    x: np.ndarray
    J: float
    evaluations: int


def minimise(f, lower, upper, seed: int, swarm: int = 40, iterations: int = 100, restarts: int = 3) -> SwarmResult:
    """Minimise a batched ``f(X) -> J`` (``X`` of shape ``(swarm, dim)``) on the box ``[lower, upper]``."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    span = upper - lower
    vmax = 0.2 * span
    best_x, best_J, evaluations = None, np.inf, 0
    for seq in np.random.SeedSequence(seed).spawn(restarts):
        rng = np.random.default_rng(seq)
        x = lower + rng.random((swarm, lower.size)) * span
        v = (rng.random(x.shape) - 0.5) * vmax
        J = f(x)
        p, pJ = x.copy(), J.copy()
        g = int(np.argmin(pJ))
        evaluations += swarm
        for _ in range(iterations):
            r1, r2 = rng.random(x.shape), rng.random(x.shape)
            v = INERTIA * v + ACCEL * r1 * (p - x) + ACCEL * r2 * (p[g] - x)
            v = np.clip(v, -vmax, vmax)
            x = np.clip(x + v, lower, upper)
            J = f(x)
            evaluations += swarm
            better = J < pJ
            p[better], pJ[better] = x[better], J[better]
            g = int(np.argmin(pJ))
        if pJ[g] < best_J:
            best_x, best_J = p[g].copy(), float(pJ[g])
    return SwarmResult(x=best_x, J=best_J, evaluations=evaluations)
