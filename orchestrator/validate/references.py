"""Independent references for the component FMUs: what each one should compute, by scipy
and closed forms, never by the C code.

The environment impedances come from :mod:`orchestrator.analysis.environment` (the same
models the analysis uses); their discrete schemes are scipy's bilinear discretisation; the
linear blocks (HSI, PD teleoperator) are scipy's ``lsim`` / ``cont2discrete``, their physical
schemes (scheme zoh: the sampled sensors, the DAC) scipy's ZOH step of the mass with the
sampling written out point by point (:func:`sampled_device_reference`); the
TdpaChannel's observers and controllers are its documented equations written out point by point
(:func:`tdpa_reference`), the channel's delivery at a constant delay in Python
(:func:`constant_delay`).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.optimize
import scipy.signal

from ..analysis.environment import MODELS, impedance_parts
from ..spec import load_spec
from .fmi import H

ENVIRONMENTS = tuple(MODELS)
"""The environment components (velocity in, force out)."""


def analytic_impedance(name: str, w, parameters: dict | None = None) -> np.ndarray:
    """``Z_e(jw)`` of an environment component."""
    num, den, mass = impedance_parts(name, parameters)
    s = 1j * np.asarray(w, dtype=float)
    return mass * s + np.polyval(num, s) / np.polyval(den, s)


def tustin_reference(name: str, v: np.ndarray, h: float, dv: np.ndarray | None = None,
                     parameters: dict | None = None) -> np.ndarray:
    """Force samples of the documented scheme, computed independently with scipy.

    The proper part ``num/den`` is discretised by ``scipy.signal.cont2discrete(bilinear)`` and
    filtered from rest (``v[0]`` must be 0, the tool starting at rest); the mass term is
    ``mass * dv`` when ``dv`` is given, else the backward difference ``mass (v_k - v_{k-1})/h``
    (0 at the first point).
    """
    if v[0] != 0.0:
        raise ValueError("the reference starts from rest: v[0] must be 0")
    num, den, mass = impedance_parts(name, parameters)
    numd, dend, _ = scipy.signal.cont2discrete((num, den), h, method="bilinear")
    force = scipy.signal.lfilter(np.ravel(numd), dend, v)
    if dv is not None:
        force += mass * dv
    else:
        force[1:] += mass * np.diff(v) / h
    return force


def continuous_delta(name: str, parameters: dict | None = None) -> float:
    """delta_e = inf over w of Re Z_e(jw) (the mass term is imaginary; w -> inf included)."""
    num, den, _ = impedance_parts(name, parameters)
    w = np.logspace(-4, 8, 24001)
    re = analytic_impedance(name, w, parameters).real
    i = int(np.argmin(re))
    lo, hi = math.log10(w[max(i - 1, 0)]), math.log10(w[min(i + 1, len(w) - 1)])
    best = scipy.optimize.minimize_scalar(
        lambda lw: float(analytic_impedance(name, 10.0 ** lw, parameters).real),
        bounds=(lo, hi), method="bounded", options={"xatol": 1e-12})
    at_infinity = num[0] / den[0] if len(num) == len(den) else 0.0
    return float(min(re[i], best.fun, at_infinity))


def split_integrator(num, den) -> tuple[float, list, list]:
    """Write ``num/den = c/s + r/q`` when ``den`` has a root at s = 0; returns (c, r, q).

    ``c = num(0) / q(0)`` with ``den = s q``; ``r = (num - c q) / s`` (an exact division).
    Without a root at 0, c = 0 and (r, q) = (num, den).
    """
    num, den = np.asarray(num, dtype=float), np.asarray(den, dtype=float)
    if den[-1] != 0.0:
        return 0.0, list(num), list(den)
    q = den[:-1]
    c = num[-1] / q[-1]
    diff = np.polysub(num, c * q)
    return float(c), list(np.trim_zeros(diff[:-1], "f")) or [0.0], list(q)


def discrete_impedance(name: str, w, h: float = H, method: str = "bilinear",
                       parameters: dict | None = None) -> np.ndarray:
    """Z_d(e^{jwh}) of the discrete model with the backward-difference mass term.

    The proper part is discretised by scipy ``cont2discrete`` with ``method`` ("bilinear": the
    FMU's scheme; "zoh": the input held over the step and integrated exactly). An integrator
    ``c/s`` in it is discretised in closed form (bilinear ``c h/2 (z+1)/(z-1)``, zoh
    ``c h/(z-1)``) with ``z - 1`` evaluated without cancellation, so that the rounding of a
    floating-point pole near z = 1 does not pollute Re Z_d at low frequency (both methods are
    linear in the system, so the split is exact).
    """
    num, den, mass = impedance_parts(name, parameters)
    c, r, q = split_integrator(num, den)
    x = np.asarray(w, dtype=float) * h
    z = np.exp(1j * x)
    zm1 = -2.0 * np.sin(x / 2) ** 2 + 1j * np.sin(x)  # z - 1, accurately
    numd, dend, _ = scipy.signal.cont2discrete((r, q), h, method=method)
    zd = np.polyval(np.ravel(numd), z) / np.polyval(dend, z)
    if method == "bilinear":
        zd = zd + c * h / 2 * (zm1 + 2.0) / zm1
    elif method == "zoh":
        zd = zd + c * h / zm1
    else:
        raise ValueError(f"unknown discretisation method {method!r}")
    return zd + mass * zm1 / (z * h)  # m (1 - z^-1) / h


def discrete_min_real(name: str, h: float = H, method: str = "bilinear",
                      parameters: dict | None = None, n: int = 200001) -> tuple[float, float]:
    """(min Re Z_d(e^{jwh}), where) over a uniform grid of n frequencies in (0, pi/h]."""
    w = np.linspace(math.pi / h / n, math.pi / h, n)
    re = discrete_impedance(name, w, h, method, parameters).real
    i = int(np.argmin(re))
    return float(re[i]), float(w[i])


def wave_variables(xdot: np.ndarray, f: np.ndarray, b: float) -> tuple[np.ndarray, np.ndarray]:
    """Standard wave variables u = (b xdot + f)/sqrt(2b), v = (f - b xdot)/sqrt(2b)."""
    return (b * xdot + f) / math.sqrt(2 * b), (f - b * xdot) / math.sqrt(2 * b)


def lsim_samples(a, b, c, u: np.ndarray, h: float, hold: str) -> np.ndarray:
    """Outputs y = C x of x' = A x + B u at t_k = k h from rest, by ``scipy.signal.lsim``.

    ``hold`` "zoh" holds each input sample over its step, "foh" interpolates linearly.
    """
    u = np.asarray(u, dtype=float).reshape(len(u), -1)
    t = np.arange(len(u)) * h
    c = np.atleast_2d(c)
    _, y, _ = scipy.signal.lsim((a, b, c, np.zeros((c.shape[0], u.shape[1]))), u, t,
                                interp=(hold == "foh"))
    return np.asarray(y).reshape(len(u), -1)


def teleoperator_reference(parameters: dict, xdot_cmd: np.ndarray, f_env: np.ndarray,
                           h: float) -> np.ndarray:
    """x_s, xdot_s of the pd teleoperator, scheme trapezoid, by scipy's bilinear discretisation
    (``signal.cont2discrete`` + ``dlsim``, from rest: the first inputs must be 0). The physical
    slave (scheme zoh) is :func:`physical_slave_reference`."""
    p = {**load_spec("Teleoperator").defaults(), **parameters}
    ms, kp, kd, bs = p["m_s"], p["Kp"], p["Kd"], p["b_s"]
    a = [[0, 1, 0], [-kp / ms, -(kd + bs) / ms, kp / ms], [0, 0, 0]]
    b = [[0, 0], [kd / ms, -1 / ms], [1, 0]]
    c = [[1, 0, 0], [0, 1, 0]]
    system = scipy.signal.cont2discrete((np.array(a, float), np.array(b, float),
                                         np.array(c, float), np.zeros((2, 2))), h, "bilinear")
    return scipy.signal.dlsim(system, np.column_stack([xdot_cmd, f_env]))[1]


def hsi_reference(m_d: float, b_d: float, forces: np.ndarray, h: float, hold: str) -> np.ndarray:
    """x_m, xdot_m of ``m_d xddot = f_h - f_m - b_d xdot`` from rest for the force columns
    (f_h, f_m): ``hold`` "zoh" (both held) or "foh" (f_h linear between the samples, f_m held by
    the DAC) by scipy ``lsim``, "trapezoid" by scipy's bilinear discretisation
    (``cont2discrete`` + ``dlsim``)."""
    a, b = np.array([[0, 1], [0, -b_d / m_d]]), np.array([[0, 0], [1 / m_d, -1 / m_d]])
    if hold == "trapezoid":
        system = scipy.signal.cont2discrete((a, b, np.eye(2), np.zeros((2, 2))), h, "bilinear")
        return scipy.signal.dlsim(system, forces)[1]
    if hold == "foh":  # the system is linear: the two forces' responses add
        return (lsim_samples(a, b[:, :1], np.eye(2), forces[:, :1], h, "foh")
                + lsim_samples(a, b[:, 1:], np.eye(2), forces[:, 1:], h, "zoh"))
    return lsim_samples(a, b, np.eye(2), forces, h, hold)


def encoder_reading(x, counts_per_metre: float):
    """The encoder's position: ``x`` rounded to the nearest count, halves away from zero
    (``counts_per_metre`` 0: ``x`` itself)."""
    if counts_per_metre == 0.0:
        return x
    counts = x * counts_per_metre
    return np.sign(counts) * np.floor(np.abs(counts) + 0.5) / counts_per_metre


def sampled_device_reference(m: float, b: float, external: np.ndarray, command, h: float, *,
                             sign: float, T_s: float = 0.0, velocity: str = "sampled",
                             f_c: float = 100.0, counts_per_metre: float = 0.0, f_max: float = 0.0,
                             x0: float = 0.0, v0: float = 0.0) -> dict:
    """The physical device of docs/components.md ("The sampled device") point by point.

    ``m xddot = external + sign f_act - b xdot`` over each step by scipy's ZOH discretisation
    (``cont2discrete``; ``external`` and ``f_act`` held). At the sample points ``k = 0, n, 2n, ..``
    (``n = T_s / h``, 1 for ``T_s = 0``) the encoder reads :func:`encoder_reading`, the velocity
    estimate is updated (period ``T = n h``; ``v_0`` = the true initial velocity) and the DAC
    latches ``clip(command(k, x_meas, v_meas), -f_max, f_max)``.

    Parameters
    ----------
    external : array, shape (N,)
        The external force at each point (the HSI's ``f_h``, the slave's ``-f_env``).
    command : callable
        ``command(k, x_meas, v_meas)``: what the controller sends at sample point ``k``.
    sign : float
        The DAC force's sign on the mass (the HSI's ``-1``: ``f_m`` resists; the slave's ``+1``).

    Returns
    -------
    dict of arrays (N,)
        ``x``, ``v`` (the true motion), ``x_meas``, ``v_meas`` (the measurements at each point)
        and ``f_act`` (the DAC's force over the step from each point).
    """
    n = round(T_s / h) if T_s > 0 else 1
    T = n * h
    alpha = 1.0 - math.exp(-2.0 * math.pi * f_c * T)
    ad, bd, *_ = scipy.signal.cont2discrete((np.array([[0.0, 1.0], [0.0, -b / m]]),
                                             np.array([[0.0], [1.0 / m]]), np.eye(2),
                                             np.zeros((2, 1))), h, method="zoh")
    state = np.array([x0, v0], dtype=float)
    x_meas = v_meas = f_act = 0.0
    out = {key: np.empty(len(external)) for key in ("x", "v", "x_meas", "v_meas", "f_act")}
    for k, force in enumerate(external):
        if k % n == 0:
            reading = float(encoder_reading(state[0], counts_per_metre))
            if velocity == "sampled" or k == 0:
                estimate = state[1]
            else:
                rate = (reading - x_meas) / T
                estimate = rate if velocity == "difference" else v_meas + alpha * (rate - v_meas)
            x_meas, v_meas = reading, estimate
            f_act = command(k, x_meas, v_meas)
            if f_max > 0.0:
                f_act = min(max(f_act, -f_max), f_max)
        for key, value in zip(out, (state[0], state[1], x_meas, v_meas, f_act)):
            out[key][k] = value
        state = ad @ state + bd[:, 0] * (force + sign * f_act)
    return out


def physical_slave_reference(parameters: dict, xdot_cmd: np.ndarray, f_env: np.ndarray,
                             h: float) -> dict:
    """The pd teleoperator, scheme zoh: :func:`sampled_device_reference` of the slave mass with
    the PD law ``F_k = Kd (xdot_cmd_k - v_k) + Kp (x_cmd_k - x_k)`` at the samples and
    ``x_cmd_{k+1} = x_cmd_k + T xdot_cmd_k`` (``T`` the sample period)."""
    p = {**load_spec("Teleoperator").defaults(), **parameters}
    T = p["T_s"] if p["T_s"] > 0 else h
    x_cmd = [0.0]

    def pd(k, x_meas, v_meas):
        force = p["Kd"] * (xdot_cmd[k] - v_meas) + p["Kp"] * (x_cmd[0] - x_meas)
        x_cmd[0] += T * xdot_cmd[k]
        return force

    return sampled_device_reference(p["m_s"], p["b_s"], -np.asarray(f_env, float), pd, h,
                                    sign=1.0, T_s=p["T_s"],
                                    velocity=parameters.get("velocity", "sampled"), f_c=p["f_c"],
                                    counts_per_metre=p["counts_per_metre"], f_max=p["f_max"])


def constant_delay(T: float, h: float):
    """The DelayChannel's delivery at a constant delay ``T`` (docs/components.md), for
    :func:`tdpa_reference`: ``deliver(k, waves, energies)`` of the packets sent at points
    ``0 .. k`` (the last: the one being sent at point ``k``) is their linear interpolation at
    ``t_k - T``, 0 before the first packet has arrived."""
    from ..analysis.blocks import delay_steps

    n, f = delay_steps(T, h)

    def lane(history, k):
        j = k - n
        if T == 0.0:
            return history[k]
        if j < 0 or (f > 0.0 and j < 1):
            return 0.0
        return history[j] if f == 0.0 else (1.0 - f) * history[j] + f * history[j - 1]

    return lambda k, waves, energies: (lane(waves, k), lane(energies, k))


def tdpa_reference(lanes: str, b: float, h: float, s_l, s_r, d, forward, backward) -> dict:
    """What a TdpaChannel computes, point by point from its documented equations.

    Parameters
    ----------
    lanes : {"wave", "velocity_force"}
    b : float
        Impedance of the observer's waves (velocity_force lanes).
    h : float
        The communication step (the first point has no step before it: weight 0).
    s_l, s_r, d : array_like
        The inputs ``u_l``, ``v_r``, ``d`` at the points.
    forward, backward : callable
        ``deliver(k, waves, energies) -> (wave, energy)``: the packet the channel delivers in
        each direction at point ``k``, given what the sender sent at points ``0 .. k``
        (:func:`constant_delay`, or a lookup of what a DelayChannel delivered).

    Returns
    -------
    dict of ndarray
        ``v_l``, ``u_r``, ``E_obs``, ``W_l``, ``W_r``, ``E_pc_l``, ``E_pc_r`` at the points.
    """
    n = len(s_l)
    sent = {0: ([], []), 1: ([], [])}  # per end: the waves and the input energies it sent
    ends = [{"E_in": 0.0, "E_out": 0.0, "R": 0.0, "E_pc": 0.0} for _ in range(2)]
    out = {key: np.zeros(n) for key in ("v_l", "u_r", "E_obs", "W_l", "W_r", "E_pc_l", "E_pc_r")}

    def port(side, s):  # (m, kappa): the incoming value that gives nothing out, energy scale
        if lanes == "wave":
            return 0.0, 0.5
        return (b * s, 0.25 / b) if side == 0 else (-s / b, 0.25 * b)

    def end(side, s, x, received, weight):
        e, (m, kappa) = ends[side], port(side, s)
        raw = weight * kappa * (x - m) * (x - m)
        R = max(e["R"], received)
        if weight == 0.0:
            y = m
        elif e["E_out"] + raw <= R:
            y = x
        else:
            limit = math.sqrt((R - e["E_out"]) / (weight * kappa))
            y = m + min(max(x - m, -limit), limit)
            while e["E_out"] + weight * kappa * (y - m) * (y - m) > R:  # the bound, exactly
                y = float(np.nextafter(y, m))
        given = weight * kappa * (y - m) * (y - m)
        o = s if lanes == "wave" else y + m
        return y, {"E_in": e["E_in"] + weight * kappa * o * o, "E_out": e["E_out"] + given,
                   "R": R, "E_pc": e["E_pc"] + (raw - given)}

    def delivered(deliver, side, k, s, weight):
        # the packet being sent now: with velocity_force lanes its energy depends on the
        # sender's own output, and it goes out with the energy up to the last point
        waves, energies = sent[side]
        now = ends[side]["E_in"] + (weight * 0.5 * s * s if lanes == "wave" else 0.0)
        return deliver(k, waves + [s], energies + [now])

    for k in range(n):
        weight = 0.0 if k == 0 else h
        x_r, E_r = delivered(forward, 0, k, s_l[k], weight)
        x_l, E_l = delivered(backward, 1, k, s_r[k], weight)
        y_l, left = end(0, s_l[k], x_l, E_l, weight)
        y_r, right = end(1, s_r[k], x_r + d[k], E_r, weight)
        out["v_l"][k], out["u_r"][k] = y_l, y_r
        out["E_obs"][k] = (left["E_in"] - left["E_out"]) + (right["E_in"] - right["E_out"])
        out["W_l"][k], out["W_r"][k] = left["R"] - left["E_out"], right["R"] - right["E_out"]
        out["E_pc_l"][k], out["E_pc_r"][k] = left["E_pc"], right["E_pc"]
        ends[0], ends[1] = left, right
        for side, s, state in ((0, s_l[k], left), (1, s_r[k], right)):
            sent[side][0].append(s)
            sent[side][1].append(state["E_in"])
    return out
