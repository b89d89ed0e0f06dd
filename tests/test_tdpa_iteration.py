"""TdpaChannel under a master that iterates its algebraic loops (issue 16, item 14).

With lanes = "velocity_force" each end's passivity controller delivers m + clip(x - m, +-y),
where m is a function of the input that end sends (b v on the HSI side, -f/b on the
teleoperator side): when a controller acts, its output depends on its own side's input in the
same step, and the loop closes algebraically through the device or the environment. The
outputs are pure functions of the committed state and the current inputs (model_outputs
changes nothing; fmi2DoStep commits what the last inputs give), so a master may set and get
them any number of times at a point, in any order: the record depends only on the loop's
solution. These tests drive the FMU as an iterating master does, with the loop's partners as
two linear maps (the HSI's trapezoid seen from f_m, and a spring-damper behind an ideal
teleoperator seen from xdot_cmd), and check that

- Newton, and relaxed Jacobi-then-Gauss-Seidel rounds in random orders with trial evaluations
  in between, give the same record (within what the loop tolerance 1e-12 propagates: 1e-9);
- plain fixed-point iteration (Gauss-Seidel without relaxation) does not converge where the
  teleoperator-side controller acts: the loop gain there is c/b = (d + k h/2)/b > 1 for the
  environment of configs/variants/section5_tdpa_direct.toml (d = b = 20, k = 500, h = 0.5 ms),
  so a master must solve the loop by Newton's method, or relax its fixed-point iteration
  (docs/components.md, TdpaChannel, "Masters that iterate").
"""

import random

import numpy as np
import pytest

from orchestrator.fmu import Fmu

H = 5e-4
B = 20.0                       # the observer's wave impedance
ALPHA = H / (2 * 0.5)          # HSI trapezoid, m_d = 0.5: xdot_m = free - ALPHA f_m
K, D = 500.0, 20.0             # SpringDamper: f = K pos + D v, pos by the trapezoid
C = D + K * H / 2              # d f / d xdot_cmd: the right loop's gain is C / B > 1
N = 200
OUTPUTS = ["v_l", "u_r", "E_obs", "W_l", "W_r", "E_pc_l", "E_pc_r"]
TOL = 1e-12


class Partners:
    """The loop around the channel: the hand moves the HSI, the environment pushes back."""

    def __init__(self):
        self.pos, self.u_prev = 0.0, 0.0

    def left(self, k, v_l):   # the HSI velocity given the force fed back
        return 0.05 * np.sin(2 * np.pi * 4 * k * H) + 0.02 - ALPHA * v_l

    def right(self, u_r):     # the environment force given the velocity command
        return K * (self.pos + 0.5 * H * (self.u_prev + u_r)) + D * u_r

    def commit(self, u_r):
        self.pos += 0.5 * H * (self.u_prev + u_r)
        self.u_prev = u_r


def _channel(fmu_path):
    fmu = Fmu(fmu_path)
    inst = fmu.instance("iterated", {"lanes": "velocity_force", "b": B, "T1": H, "T2": H})
    refs = {v.name: v.valueReference for v in fmu.description.modelVariables}
    return fmu, inst, refs


def _evaluate(inst, refs, x):
    """Set the channel's inputs x = (u_l, v_r); its outputs (v_l, u_r)."""
    inst.slave.setReal([refs["u_l"], refs["v_r"]], list(x))
    return inst.slave.getReal([refs["v_l"], refs["u_r"]])


def _residual(inst, refs, partners, k, x):
    v_l, u_r = _evaluate(inst, refs, x)
    return np.array([partners.left(k, v_l), partners.right(u_r)]) - x


def _newton(inst, refs, partners, k, x):
    x = np.array(x, dtype=float)
    for _ in range(100):
        r = _residual(inst, refs, partners, k, x)
        if np.max(np.abs(r) / (1 + np.abs(x))) <= TOL:
            return x
        jac = np.empty((2, 2))
        for j in range(2):
            dx = 1e-7 * (1 + abs(x[j]))
            xp = x.copy()
            xp[j] += dx
            jac[:, j] = (_residual(inst, refs, partners, k, xp) - r) / dx
        x = x - np.linalg.solve(jac, r)
    raise AssertionError(f"Newton did not converge at point {k}")


def _relaxed_rounds(inst, refs, partners, k, x, rng):
    """Jacobi rounds, then Gauss-Seidel rounds in a random order, relaxed (omega = 0.3), with
    a trial evaluation at a far point now and then (a master probing for a Jacobian)."""
    x, omega = np.array(x, dtype=float), 0.3
    for n in range(2000):
        if rng.random() < 0.05:
            _evaluate(inst, refs, x + rng.uniform(-1, 1) * np.array([1.0, 50.0]))
        if n < rng.randint(0, 4):  # Jacobi: both from the same evaluation
            x = x + omega * _residual(inst, refs, partners, k, x)
        else:  # Gauss-Seidel: one unknown after the other
            for j in rng.sample([0, 1], 2):
                x[j] += omega * _residual(inst, refs, partners, k, x)[j]
        if np.max(np.abs(_residual(inst, refs, partners, k, x)) / (1 + np.abs(x))) <= TOL:
            return x
    raise AssertionError(f"the relaxed iteration did not converge at point {k}")


def _run(fmu_path, solve):
    fmu, inst, refs = _channel(fmu_path)
    partners, x, rows = Partners(), np.zeros(2), []
    try:
        for k in range(N):
            x = solve(inst, refs, partners, k, x)
            _evaluate(inst, refs, x)  # the master's last set: the loop's solution
            rows.append(inst.slave.getReal([refs[n] for n in OUTPUTS + ["gamma_r"]]))
            partners.commit(rows[-1][1])
            inst.slave.doStep(k * H, H)
        inst.close()
    finally:
        fmu.close()
    return np.array(rows)


def test_the_record_does_not_depend_on_how_the_master_iterates(fmus):
    newton = _run(fmus["TdpaChannel"], _newton)
    rng = random.Random(14)
    iterated = _run(fmus["TdpaChannel"], lambda *a: _relaxed_rounds(*a, rng))
    assert newton[-1, OUTPUTS.index("E_pc_r")] > 0 and newton[-1, OUTPUTS.index("E_pc_l")] > 0
    assert np.sum(newton[:, -1] < 1.0) > N // 10  # the teleoperator-side controller acts often
    for j, name in enumerate(OUTPUTS):
        scale = 1 + np.max(np.abs(newton[:, j]))
        assert np.max(np.abs(newton[:, j] - iterated[:, j])) <= 1e-9 * scale, name


def test_plain_fixed_point_iteration_cannot_solve_the_loop_where_the_controller_acts(fmus):
    """At the second point no energy has arrived (R = 0): the teleoperator side delivers
    m = -f/b exactly, u_r = -(f0 + C u_r)/b, and unrelaxed iteration multiplies the error by
    -C/b = -1.00625 per round: it grows, whatever the start."""
    assert C / B > 1
    fmu, inst, refs = _channel(fmus["TdpaChannel"])
    partners, x = Partners(), np.zeros(2)
    try:
        x = _newton(inst, refs, partners, 0, x)
        _evaluate(inst, refs, x)
        partners.commit(inst.slave.getReal([refs["u_r"]])[0])
        inst.slave.doStep(0.0, H)
        solution = _newton(inst, refs, partners, 1, x)
        x = solution + np.array([0.0, 1e-3])  # a start near the solution
        errors = []
        for _ in range(200):
            for j in (0, 1):
                x[j] += _residual(inst, refs, partners, 1, x)[j]
            errors.append(abs(x[1] - solution[1]))
        inst.close()
    finally:
        fmu.close()
    assert errors[-1] > errors[0]
    growth = (errors[-1] / errors[0]) ** (1 / 199)
    assert growth == pytest.approx(C / B, rel=1e-3)  # the loop gain, as derived above
