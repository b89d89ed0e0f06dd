"""Validate the component FMUs: fmpy's checks, a standalone simulation and behaviour checks.

Every check is a plain function that returns an :class:`Outcome` (passed, detail, data), so
the tests (``tests/test_fmu_*.py``) call the same functions as ``telecosim validate`` and add
their own independent assertions on ``Outcome.data``. :func:`run_validation` runs the checks
of the named components and turns any exception into a failed row: a broken FMU is reported,
never a traceback.

Examples
--------
>>> from orchestrator.validate import run_validation
>>> rows = run_validation(["SpringDamper"])                        # doctest: +SKIP
>>> all(row.passed for row in rows)                                # doctest: +SKIP
True
"""

from __future__ import annotations

import math
import os
import re
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path

import click
import numpy as np
import scipy.optimize
import scipy.signal

H = 1e-3
"""The communication step of the paper's experiment (1 kHz), used by the checks."""

# --------------------------------------------------------------------------- FMU access


class Fmu:
    """An extracted FMU; opens instances whose log messages are captured.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.
    """

    def __init__(self, path):
        from fmpy import extract, read_model_description

        self.path = str(path)
        self.description = read_model_description(self.path)
        self.unzip_dir = extract(self.path)
        self.variables = {v.name: v for v in self.description.modelVariables}

    @property
    def name(self) -> str:
        return self.description.coSimulation.modelIdentifier

    def names(self, causality: str) -> list[str]:
        """Names of the variables of a causality, in the order of the model description."""
        return [v.name for v in self.description.modelVariables if v.causality == causality]

    def instance(self, name: str = "instance", parameters: dict | None = None,
                 initialize: bool = True) -> "Instance":
        """Instantiate; with ``initialize`` also set ``parameters`` and initialise at t = 0."""
        inst = Instance(self, name)
        if initialize:
            inst.initialize(parameters)
        return inst

    def close(self):
        """Remove the extracted files."""
        shutil.rmtree(self.unzip_dir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class Instance:
    """One FMI 2.0 co-simulation instance with name-based access and a message log.

    ``messages`` collects what the FMU logs, as ``"[STATUS] text"`` strings. The logger is
    the process-wide router of :mod:`orchestrator.plan` (fmpy's native logger proxy keeps one
    target for the whole process, so every instance must go through the same one). An FMI
    call that returns fmi2Error raises ``fmpy.fmi1.FMICallException``.
    """

    def __init__(self, fmu: Fmu, name: str):
        from fmpy.fmi2 import FMU2Slave

        from .plan import _callbacks

        self.fmu = fmu
        self.messages: list[str] = []
        self.time = 0.0
        cwd = os.getcwd()
        try:
            self.slave = FMU2Slave(guid=fmu.description.guid, unzipDirectory=fmu.unzip_dir,
                                   modelIdentifier=fmu.name, instanceName=name)
        finally:  # fmpy leaves the library folder as working directory when loading fails
            os.chdir(cwd)
        self._callbacks = _callbacks(self.messages)  # kept alive with the instance
        self.slave.instantiate(callbacks=self._callbacks, loggingOn=False)

    def errors(self) -> list[str]:
        """Texts of the messages logged with status fmi2Error or fmi2Fatal."""
        return [m.split("] ", 1)[1] for m in self.messages if m.startswith(("[ERROR]", "[FATAL]"))]

    def initialize(self, parameters: dict | None = None, start: float = 0.0):
        """setupExperiment, enter initialisation, set ``parameters``, exit initialisation."""
        self.slave.setupExperiment(startTime=start)
        self.slave.enterInitializationMode()
        self.set(**(parameters or {}))
        self.slave.exitInitializationMode()
        self.time = start

    def _vr(self, name: str):
        try:
            return self.fmu.variables[name]
        except KeyError:
            raise KeyError(f"{self.fmu.name} has no variable {name!r}") from None

    def set(self, **values):
        """Set variables by name (Real, Integer, Boolean or String by their declared type)."""
        for name, value in values.items():
            var = self._vr(name)
            setter = {"Real": self.slave.setReal, "Integer": self.slave.setInteger,
                      "Boolean": self.slave.setBoolean, "String": self.slave.setString}[var.type]
            cast = {"Real": float, "Integer": int, "Boolean": bool, "String": str}[var.type]
            setter([var.valueReference], [cast(value)])

    def get(self, *names) -> list:
        """Values of the named variables (Real ones as floats)."""
        out = []
        for name in names:
            var = self._vr(name)
            getter = {"Real": self.slave.getReal, "Integer": self.slave.getInteger,
                      "Boolean": self.slave.getBoolean, "String": self.slave.getString}[var.type]
            out.append(getter([var.valueReference])[0])
        return out

    def derivative(self, **values):
        """Set first derivatives of Real inputs for the coming step (fmi2SetRealInputDerivatives)."""
        names = list(values)
        self.slave.setRealInputDerivatives([self._vr(n).valueReference for n in names],
                                           [1] * len(names), [float(values[n]) for n in names])

    def step(self, h: float):
        self.slave.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
        self.time += h

    def reset(self):
        self.slave.reset()
        self.time = 0.0

    def close(self):
        self.slave.terminate()
        self.free()

    def free(self):
        """Free the instance (in any state) and stop routing its messages."""
        from .plan import _ROUTES

        self.slave.freeInstance()
        _ROUTES.pop(id(self.messages), None)


@dataclass
class Outcome:
    """Result of one check: ``passed``, a one-line ``detail`` and the measured ``data``."""
    passed: bool
    detail: str
    data: dict = field(default_factory=dict)


# --------------------------------------------------------------------------- generic runs


def input_signals(fmu: Fmu, n: int, h: float, seed: int = 0) -> dict[str, np.ndarray]:
    """A deterministic, smooth but non-trivial signal for every Real input (by name)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * h
    signals = {}
    for name in fmu.names("input"):
        if fmu.variables[name].type != "Real":
            continue
        w = rng.uniform(2.0, 40.0, 3)
        a = rng.uniform(0.2, 1.0, 3)
        signals[name] = 0.01 * (a[0] * np.sin(w[0] * t) + a[1] * np.sin(w[1] * t + 1.0)
                                + a[2] * np.cos(w[2] * t) - a[2])
    return signals


def record(inst: Instance, inputs: dict[str, np.ndarray], h: float, start: int = 0,
           stop: int | None = None) -> np.ndarray:
    """Drive ``inst`` with ``inputs[k]`` at steps start..stop-1; return the outputs there.

    Returns an array (steps, outputs) in the order of ``Fmu.names("output")``, read after the
    inputs of each communication point are set and before the step.
    """
    outputs = [n for n in inst.fmu.names("output") if inst.fmu.variables[n].type == "Real"]
    stop = len(next(iter(inputs.values()))) if (stop is None and inputs) else stop
    rows = []
    for k in range(start, stop):
        if inputs:
            inst.set(**{name: values[k] for name, values in inputs.items()})
        rows.append(inst.get(*outputs))
        inst.step(h)
    return np.array(rows, dtype=float).reshape(len(rows), len(outputs))


def check_fmpy_validation(path) -> Outcome:
    """fmpy's validation of the model description (schema, structure, units, start values)."""
    from fmpy.validation import validate_fmu

    problems = validate_fmu(str(path))
    return Outcome(not problems, "; ".join(problems) or "no problems", {"problems": problems})


def check_standalone(path, stop_time: float = 0.2) -> Outcome:
    """fmpy.simulate_fmu runs the FMU alone (inputs at their start values) with finite outputs."""
    import fmpy

    result = fmpy.simulate_fmu(str(path), stop_time=stop_time, output_interval=H)
    values = np.array([result[n] for n in result.dtype.names if n != "time"], dtype=float)
    finite = bool(np.all(np.isfinite(values)))
    return Outcome(finite and len(result) > 1,
                   f"{len(result)} samples to t = {result['time'][-1]:g} s, "
                   f"outputs {'finite' if finite else 'NOT finite'}", {"result": result})


def check_two_instances(path, n: int = 300) -> Outcome:
    """Two instances stepped interleaved with different inputs equal two separate runs."""
    with Fmu(path) as fmu:
        inputs = [input_signals(fmu, n, H, seed) for seed in (1, 2)]
        alone = []
        for signals in inputs:
            inst = fmu.instance("alone")
            alone.append(record(inst, signals, H))
            inst.close()
        a, b = fmu.instance("a"), fmu.instance("b")
        together = [[], []]
        for k in range(n):
            for inst, signals, rows in zip((a, b), inputs, together):
                rows.append(record(inst, signals, H, k, k + 1)[0])
        a.close()
        b.close()
    same = all(np.array_equal(np.array(t).reshape(s.shape), s) for t, s in zip(together, alone))
    return Outcome(same, "interleaved == separate, bit for bit" if same else
                   "interleaved instances differ from separate runs")


def check_reset(path, n: int = 300) -> Outcome:
    """After fmi2Reset and re-initialisation a run repeats the first one exactly."""
    with Fmu(path) as fmu:
        signals = input_signals(fmu, n, H, 3)
        inst = fmu.instance()
        first = record(inst, signals, H)
        inst.reset()
        inst.initialize()
        second = record(inst, signals, H)
        inst.close()
    same = np.array_equal(first, second)
    return Outcome(same, "reset run == first run, bit for bit" if same else "reset run differs")


def check_zero_step(path, n: int = 300, at: int = 100) -> Outcome:
    """A communication step of size 0 (allowed by FMI 2.0) changes nothing: a run with one
    inserted before point ``at`` repeats the plain run bit for bit."""
    with Fmu(path) as fmu:
        signals = input_signals(fmu, n, H, 5)
        plain = fmu.instance("plain")
        reference = record(plain, signals, H)
        plain.close()
        inst = fmu.instance("zero")
        before = record(inst, signals, H, 0, at)
        inst.step(0.0)
        after = record(inst, signals, H, at, n)
        inst.close()
    same = np.array_equal(reference, np.vstack([before, after]))
    return Outcome(same, "run with a zero step == plain run, bit for bit" if same else
                   "a zero step changed the run")


def check_fmu_state(path, n: int = 400, split: int = 150) -> Outcome:
    """Get/set and serialise/deserialise of the FMU state reproduce a continued run bit for bit.

    The reference continues from step ``split``; it is repeated after fmi2SetFMUstate on the
    same instance and after deserialising the state into a fresh instance.
    """
    with Fmu(path) as fmu:
        signals = input_signals(fmu, n, H, 4)
        inst = fmu.instance("original")
        record(inst, signals, H, 0, split)
        t_split = inst.time  # the accumulated time, as the FMU has it
        state = inst.slave.getFMUstate()
        blob = inst.slave.serializeFMUstate(state)
        reference = record(inst, signals, H, split, n)
        inst.slave.setFMUstate(state)
        inst.time = t_split
        restored = record(inst, signals, H, split, n)
        inst.slave.freeFMUstate(state)
        inst.close()
        fresh = fmu.instance("fresh")
        state = fresh.slave.deSerializeFMUstate(blob)
        fresh.slave.setFMUstate(state)
        fresh.slave.freeFMUstate(state)
        fresh.time = t_split
        deserialised = record(fresh, signals, H, split, n)
        fresh.close()
    ok_set = np.array_equal(reference, restored)
    ok_ser = np.array_equal(reference, deserialised)
    return Outcome(ok_set and ok_ser,
                   f"set state: {'identical' if ok_set else 'DIFFERS'}; "
                   f"deserialised ({len(blob)} bytes): {'identical' if ok_ser else 'DIFFERS'}")


# Bad parameters (issue 2: negative mass or delay, det B = 0, ill-conditioned M; plus each
# component's own rules): label -> (parameters, names the error message must contain).
_SINGULAR_B = {"b11": 1.0, "b12": 2.0, "b21": 2.0, "b22": 4.0}
_ILL_B = {"b11": 1.0, "b12": 0.0, "b21": 0.0, "b22": 1e-9}
_SCATTERING_BAD = {
    "det B = 0": (_SINGULAR_B, ["b11", "b22"]),
    "ill-conditioned M": (_ILL_B, ["cond_max"]),
    "wave impedance b <= 0": ({"mode": "wave", "b": -2.0}, ["b"]),
    "wave impedance giving cond(M) > cond_max": ({"mode": "wave", "b": 1e9}, ["b", "cond_max"]),
    "unknown mode": ({"mode": "sideways"}, ["mode"]),
    "cond_max < 1": ({"cond_max": 0.5}, ["cond_max"]),
    "infinite b11": ({"b11": math.inf}, ["b11"]),
}
BAD_PARAMETERS = {
    "Human": {"negative mass m_h": ({"m_h": -1.0}, ["m_h"])},
    "HSI": {"negative mass m_d": ({"m_d": -0.5}, ["m_d"])},
    "DelayChannel": {"negative delay T1": ({"T1": -0.01}, ["T1"]),
                     "negative delay T2": ({"T2": -0.01}, ["T2"])},
    "ScatteringLeft": {**_SCATTERING_BAD,
                       "mu22 = 0": ({"b11": 1.0, "b12": 0.0, "b21": 0.0, "b22": 1.0,
                                     "theta": math.pi / 2}, ["mu22"])},
    "ScatteringRight": {**_SCATTERING_BAD,
                        "mu11 = 0": ({"b11": 1.0, "b12": 0.0, "b21": 0.0, "b22": 1.0,
                                      "theta": math.pi / 2}, ["mu11"])},
    "Teleoperator": {"negative mass m_s (pd)": ({"mode": "pd", "m_s": -0.5}, ["m_s"]),
                     "zero mass m_s (pd)": ({"mode": "pd", "m_s": 0.0}, ["m_s"]),
                     "negative gain Kp": ({"Kp": -1.0}, ["Kp"]),
                     "negative gain Kd": ({"mode": "pd", "Kd": -1.0}, ["Kd"]),
                     "unknown mode": ({"mode": "telepathic"}, ["mode"])},
    "SpringDamper": {"negative k": ({"k": -500.0}, ["k"]), "negative b": ({"b": -1.0}, ["b"])},
    "MassSpringDamper": {"negative mass m": ({"m": -1.0}, ["m"]),
                         "negative b": ({"b": -1.0}, ["b"]), "negative k": ({"k": -1.0}, ["k"])},
    "EyeTissue": {"negative mass m": ({"m": -1e-4}, ["m"]),
                  "zero eyeball mass M": ({"M": 0.0}, ["M"]),
                  "negative k": ({"k": -1.0}, ["k"]), "negative d": ({"d": -1.0}, ["d"]),
                  "negative K": ({"K": -1.0}, ["K"]), "negative D": ({"D": -1.0}, ["D"]),
                  "NaN parameter d": ({"d": math.nan}, ["d"])},
}


def _names_all(text: str, names: list[str]) -> bool:
    return all(re.search(rf"(?<![A-Za-z0-9_]){re.escape(n)}(?![A-Za-z0-9_])", text) for n in names)


def bad_parameter_result(path, parameters: dict) -> tuple[bool, list[str]]:
    """Initialise with ``parameters``; return (an FMI call gave fmi2Error, error messages)."""
    from fmpy.fmi1 import FMICallException

    with Fmu(path) as fmu:
        inst = fmu.instance(initialize=False)
        failed = False
        try:
            inst.initialize(parameters)
            inst.get(*fmu.names("output"))
            inst.step(H)
        except FMICallException as exc:
            failed = exc.status >= 3
        errors = inst.errors()
        inst.free()
    return failed, errors


def bad_input_result(path, name: str, value: float) -> tuple[bool, list[str]]:
    """Set input ``name`` to a non-finite ``value`` after initialisation; as above."""
    from fmpy.fmi1 import FMICallException

    with Fmu(path) as fmu:
        inst = fmu.instance()
        failed = False
        try:
            inst.set(**{name: value})
        except FMICallException as exc:
            failed = exc.status >= 3
        errors = inst.errors()
        inst.close()
    return failed, errors


def check_bad_parameters(path, name: str | None = None) -> Outcome:
    """Each bad parameter of :data:`BAD_PARAMETERS` and each NaN/inf Real input gives
    fmi2Error and an error message that names it."""
    with Fmu(path) as fmu:
        name = name or fmu.name
        inputs = [n for n in fmu.names("input") if fmu.variables[n].type == "Real"]
    cases = dict(BAD_PARAMETERS.get(name, {}))
    failures, checked = [], 0
    for label, (parameters, names) in cases.items():
        failed, errors = bad_parameter_result(path, parameters)
        checked += 1
        if not (failed and any(_names_all(e, names) for e in errors)):
            failures.append(f"{label}: status {'error' if failed else 'OK'}, messages {errors!r}")
    for input_name in inputs:
        for value in (math.nan, math.inf, -math.inf):
            failed, errors = bad_input_result(path, input_name, value)
            checked += 1
            if not (failed and any(_names_all(e, [input_name]) for e in errors)):
                failures.append(f"input {input_name} = {value}: messages {errors!r}")
    return Outcome(not failures, "; ".join(failures) or f"{checked} bad values rejected by name",
                   {"failures": failures, "checked": checked})


# --------------------------------------------------------------------------- environments


def environment_model(name: str, parameters: dict | None = None):
    """The analytic impedance of an environment component: ``(num, den, mass)``.

    ``Z_e(s) = mass * s + num(s) / den(s)`` with polynomial coefficients, highest power first
    (the proper part ``num/den`` is what the FMU discretises with Tustin). Missing parameters
    take the spec's start values.
    """
    from .spec import load_spec

    p = {**load_spec(name).defaults(), **(parameters or {})}
    if name == "SpringDamper":
        return [p["b"], p["k"]], [1.0, 0.0], 0.0
    if name == "MassSpringDamper":
        return [p["b"], p["k"]], [1.0, 0.0], p["m"]
    if name == "EyeTissue":  # [s/(M s^2 + D s + K) + s/(d s + k)]^-1 = a c / (s (a + c))
        a = np.array([p["M"], p["D"], p["K"]])
        c = np.array([0.0, p["d"], p["k"]])
        return list(np.trim_zeros(np.polymul(a, c), "f")), list(np.polymul([1.0, 0.0], a + c)), p["m"]
    raise KeyError(f"{name} is not an environment component")


ENVIRONMENTS = ("SpringDamper", "MassSpringDamper", "EyeTissue")
FREQUENCIES = (0.1, 1.0, 10.0, 50.0, 100.0, 200.0)
"""Test frequencies (rad/s) of the impedance checks, spanning the issue's 0.1-200 rad/s."""


def analytic_impedance(name: str, w, parameters: dict | None = None) -> np.ndarray:
    """``Z_e(jw)`` of an environment component."""
    num, den, mass = environment_model(name, parameters)
    s = 1j * np.asarray(w, dtype=float)
    return mass * s + np.polyval(num, s) / np.polyval(den, s)


def impedance_response(path, w: float, h: float = H, derivatives: bool = True,
                       amplitude: float = 0.01, parameters: dict | None = None,
                       settle: float = 0.3) -> complex:
    """Drive an environment FMU with ``v = amplitude sin(w t)`` and fit its force.

    The force samples f_k, read at the same instants t_k as the velocity is set, are fitted by
    least squares to ``a sin(w t_k) + b cos(w t_k) + c`` over at least one period (and 1000
    samples) after ``settle`` seconds; the constant absorbs the integrators' offset. Returns
    ``Z = (a + j b) / amplitude``. With ``derivatives`` the exact ``dv/dt`` is given to the FMU
    (fmi2SetRealInputDerivatives) before each output read.
    """
    n_settle = int(math.ceil(settle / h))
    n_fit = max(int(math.ceil(2 * math.pi / w / h)), 1000)
    t = np.arange(n_settle + n_fit) * h
    v = amplitude * np.sin(w * t)
    dv = amplitude * w * np.cos(w * t)
    with Fmu(path) as fmu:
        inst = fmu.instance(parameters=parameters)
        f = np.empty(len(t))
        for k in range(len(t)):
            inst.set(xdot_s=v[k])
            if derivatives:
                inst.derivative(xdot_s=dv[k])
            f[k] = inst.get("f_e")[0]
            inst.step(h)
        inst.close()
    tf = t[n_settle:]
    basis = np.column_stack([np.sin(w * tf), np.cos(w * tf), np.ones_like(tf)])
    (a, b, _), *_ = np.linalg.lstsq(basis, f[n_settle:], rcond=None)
    return complex(a, b) / amplitude


def impedance_error(measured: complex, expected: complex) -> tuple[float, float]:
    """(relative magnitude error, phase error in degrees) of ``measured`` against ``expected``."""
    mag = abs(abs(measured) / abs(expected) - 1.0)
    phase = abs(math.degrees(np.angle(measured / expected)))
    return mag, phase


MAG_TOL, PHASE_TOL = 0.01, 1.0
"""The issue's acceptance: within 1 % in magnitude and 1 degree in phase."""


def check_impedance(path, name: str, derivatives: bool = True, h: float = H,
                    frequencies=FREQUENCIES) -> Outcome:
    """Fitted steady-state force against the analytic Z_e(jw) at each frequency (1 %, 1 deg)."""
    rows, misses = [], []
    for w in frequencies:
        z = impedance_response(path, w, h, derivatives)
        mag, phase = impedance_error(z, complex(analytic_impedance(name, w)))
        rows.append((w, z, mag, phase))
        if mag > MAG_TOL or phase > PHASE_TOL:
            misses.append(w)
    worst_mag = max(r[2] for r in rows)
    worst_phase = max(r[3] for r in rows)
    detail = (f"h = {h:g} s, {'with' if derivatives else 'without'} input derivatives: worst "
              f"{100 * worst_mag:.3f} % / {worst_phase:.3f} deg"
              + (f"; misses at w = {misses} rad/s" if misses else ""))
    return Outcome(not misses, detail, {"rows": rows, "misses": misses})


def mass_convergence(path, name: str, w: float, h: float = H, levels: int = 3) -> Outcome:
    """Without input derivatives, the impedance error at ``w`` for h, h/2, h/4...: its order.

    The backward-difference mass term errs by O(h) (``m (1 - e^{-jwh})/h = jwm + w^2 h m/2 + ...``),
    so the observed order log2(e(h)/e(h/2)) must be close to 1.
    """
    expected = complex(analytic_impedance(name, w))
    errors = [abs(impedance_response(path, w, h / 2 ** i, False) - expected) / abs(expected)
              for i in range(levels)]
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(levels - 1)]
    ok = all(0.9 <= q <= 1.1 for q in orders)
    return Outcome(ok, f"w = {w:g} rad/s: |Z - Z_e|/|Z_e| = "
                   + ", ".join(f"{e:.3g}" for e in errors) + " at h/2^i; orders "
                   + ", ".join(f"{q:.3f}" for q in orders), {"errors": errors, "orders": orders})


def check_no_derivatives(path, name: str, h: float = H) -> Outcome:
    """Without input derivatives: the 1 % / 1 deg acceptance, and at every frequency that
    misses it (the backward-difference mass term) a first-order convergence in h."""
    outcome = check_impedance(path, name, False, h)
    convergence = [mass_convergence(path, name, w, h) for w in outcome.data["misses"]]
    ok = all(c.passed for c in convergence)
    detail = outcome.detail + "".join(f"; {c.detail}" for c in convergence)
    return Outcome(ok, detail, {**outcome.data, "convergence": convergence})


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
    num, den, mass = environment_model(name, parameters)
    numd, dend, _ = scipy.signal.cont2discrete((num, den), h, method="bilinear")
    force = scipy.signal.lfilter(np.ravel(numd), dend, v)
    if dv is not None:
        force += mass * dv
    else:
        force[1:] += mass * np.diff(v) / h
    return force


def fmu_force(path, v: np.ndarray, h: float, dv: np.ndarray | None = None,
              parameters: dict | None = None) -> np.ndarray:
    """The FMU's force samples for the velocity samples ``v`` (and derivatives ``dv``)."""
    with Fmu(path) as fmu:
        inst = fmu.instance(parameters=parameters)
        f = np.empty(len(v))
        for k in range(len(v)):
            inst.set(xdot_s=v[k])
            if dv is not None:
                inst.derivative(xdot_s=dv[k])
            f[k] = inst.get("f_e")[0]
            inst.step(h)
        inst.close()
    return f


def reference_velocity(n: int, h: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A velocity starting at rest (multisine) and its exact derivative."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * h
    w = rng.uniform(1.0, 300.0, 4)
    a = rng.uniform(0.002, 0.01, 4)
    return (np.sum(a[:, None] * np.sin(w[:, None] * t), axis=0),
            np.sum((a * w)[:, None] * np.cos(w[:, None] * t), axis=0))


def check_tustin_reference(path, name: str, h: float = H, n: int = 2000) -> Outcome:
    """FMU samples equal the independently computed scheme (both mass variants) to 1e-10."""
    v, dv = reference_velocity(n, h)
    worst = 0.0
    for derivative in (dv, None):
        f = fmu_force(path, v, h, derivative)
        ref = tustin_reference(name, v, h, derivative)
        worst = max(worst, float(np.max(np.abs(f - ref)) / np.max(np.abs(ref))))
    return Outcome(worst <= 1e-10, f"max |f - f_ref| / max |f_ref| = {worst:.2e} (limit 1e-10)",
                   {"error": worst})


def continuous_delta(name: str, parameters: dict | None = None) -> float:
    """delta_e = inf over w of Re Z_e(jw) (the mass term is imaginary; w -> inf included)."""
    num, den, _ = environment_model(name, parameters)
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
    num, den, mass = environment_model(name, parameters)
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


def input_energy(path, seed: int, n: int = 4000, h: float = H, scale: float = 0.01) -> np.ndarray:
    """Cumulative energy h * sum_{i<=k} f_i v_i put in by a random velocity (from rest)."""
    rng = np.random.default_rng(seed)
    v = scale * rng.standard_normal(n)
    v[0] = 0.0  # the FMU starts at rest
    f = fmu_force(path, v, h)
    return h * np.cumsum(f * v), h * np.cumsum(np.abs(f * v))


def check_passivity(path, name: str, seeds=(0, 1, 2, 3, 4), h: float = H) -> Outcome:
    """Discrete passivity: input energy never negative (random inputs), and the discrete
    model's min Re Z_d >= the continuous delta_e within 1e-9."""
    worst = math.inf  # smallest E_k after the first point (E_0 = 0: the tool starts at rest)
    for seed in seeds:
        energy, scale = input_energy(path, seed, h=h)
        worst = min(worst, float(np.min(energy[1:] + 1e-12 * scale[1:])))
    delta = continuous_delta(name)
    dmin, where = discrete_min_real(name, h)
    ok = worst >= 0.0 and dmin >= delta - 1e-9
    return Outcome(ok, f"min energy {worst:.3g} J over {len(seeds)} seeds; min Re Z_d = {dmin:.6g} "
                   f"(at {where:.4g} rad/s) vs delta_e = {delta:.6g}",
                   {"min_energy": worst, "delta_e": delta, "min_re_zd": dmin})


# --------------------------------------------------------------------------- scattering


def scattering_pair(left_path, right_path, parameters: dict, xdot_m: np.ndarray,
                    f_e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ScatteringLeft and ScatteringRight connected directly (u_r = u_l, v_l = v_r).

    The loop through v_l is algebraic and affine; at each point it is solved exactly from two
    evaluations (v_l = 0 and v_l = 1). Returns (xdot_s, f_m).
    """
    with Fmu(left_path) as lf, Fmu(right_path) as rf:
        left, right = lf.instance("left", parameters), rf.instance("right", parameters)

        def v_r_of(v_l, xm, fe):
            left.set(xdot_m=xm, v_l=v_l)
            right.set(u_r=left.get("u_l")[0], f_e=fe)
            return right.get("v_r")[0]

        xdot_s, f_m = np.empty(len(xdot_m)), np.empty(len(xdot_m))
        for k, (xm, fe) in enumerate(zip(xdot_m, f_e)):
            g0 = v_r_of(0.0, xm, fe)
            slope = v_r_of(1.0, xm, fe) - g0
            v_l = g0 / (1.0 - slope)  # v_l = g0 + slope v_l
            v_r_of(v_l, xm, fe)
            xdot_s[k], f_m[k] = right.get("xdot_s")[0], left.get("f_m")[0]
        left.close()
        right.close()
    return xdot_s, f_m


def random_scattering(rng) -> dict:
    """Random generalized-scattering parameters with a moderately conditioned B."""
    while True:
        b = rng.uniform(-5.0, 5.0, 4)
        if abs(b[0] * b[3] - b[1] * b[2]) > 0.5:
            return {"mode": "generalized", "b11": b[0], "b12": b[1], "b21": b[2], "b22": b[3],
                    "theta": rng.uniform(-math.pi, math.pi)}


def check_scattering_identity(left_path, right_path, cases: int = 20, seed: int = 0) -> Outcome:
    """Right after left with nothing between them is the identity, for random B and theta.

    Tolerance 1e-12 relative: each block is a 2x2 solve with cond(M) below about 1e3 here,
    so rounding stays near cond(M) * 1e-16.
    """
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(cases):
        parameters = random_scattering(rng)
        xm, fe = rng.standard_normal(5), rng.standard_normal(5)
        xs, fm = scattering_pair(left_path, right_path, parameters, xm, fe)
        worst = max(worst, float(np.max(np.abs(xs - xm))), float(np.max(np.abs(fm - fe))))
    return Outcome(worst <= 1e-12, f"{cases} random (B, theta): max |xdot_s - xdot_m|, |f_m - f_e| "
                   f"= {worst:.2e} (limit 1e-12)", {"error": worst})


def wave_variables(xdot: np.ndarray, f: np.ndarray, b: float) -> tuple[np.ndarray, np.ndarray]:
    """Standard wave variables u = (b xdot + f)/sqrt(2b), v = (f - b xdot)/sqrt(2b)."""
    return (b * xdot + f) / math.sqrt(2 * b), (f - b * xdot) / math.sqrt(2 * b)


def check_wave_mode(path, b: float = 7.5, seed: int = 0) -> Outcome:
    """In mode "wave" each block maps its inputs as the closed-form wave variables do."""
    rng = np.random.default_rng(seed)
    xdot, f = rng.standard_normal(10), rng.standard_normal(10)
    u, v = wave_variables(xdot, f, b)
    worst = 0.0
    with Fmu(path) as fmu:
        inst = fmu.instance(parameters={"mode": "wave", "b": b, "b11": 3.0, "theta": 0.1})
        for k in range(len(xdot)):
            if fmu.name == "ScatteringLeft":
                inst.set(xdot_m=xdot[k], v_l=v[k])
                got, want = inst.get("u_l", "f_m"), (u[k], f[k])
            else:
                inst.set(u_r=u[k], f_e=f[k])
                got, want = inst.get("xdot_s", "v_r"), (xdot[k], v[k])
            worst = max(worst, max(abs(g - e) for g, e in zip(got, want)))
        inst.close()
    return Outcome(worst <= 1e-13, f"b = {b}: max deviation from closed-form wave variables "
                   f"{worst:.2e} (limit 1e-13)", {"error": worst})


# --------------------------------------------------------------------------- teleoperator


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


def teleoperator_reference(parameters: dict, xdot_cmd: np.ndarray, f_env: np.ndarray, h: float,
                           hold: str) -> np.ndarray:
    """x_s, xdot_s of the pd teleoperator by scipy: ``hold`` "zoh" or "foh" (signal.lsim) or
    "bilinear" (signal.cont2discrete + dlsim, from rest: the first inputs must be 0)."""
    from .spec import load_spec

    p = {**load_spec("Teleoperator").defaults(), **parameters}
    ms, kp, kd, bs = p["m_s"], p["Kp"], p["Kd"], p["b_s"]
    a = [[0, 1, 0], [-kp / ms, -(kd + bs) / ms, kp / ms], [0, 0, 0]]
    b = [[0, 0], [kd / ms, -1 / ms], [1, 0]]
    c = [[1, 0, 0], [0, 1, 0]]
    inputs = np.column_stack([xdot_cmd, f_env])
    if hold == "bilinear":
        system = scipy.signal.cont2discrete((np.array(a, float), np.array(b, float),
                                             np.array(c, float), np.zeros((2, 2))), h, "bilinear")
        return scipy.signal.dlsim(system, inputs)[1]
    return lsim_samples(a, b, c, inputs, h, hold)


def teleoperator_run(path, parameters: dict, xdot_cmd: np.ndarray, f_env: np.ndarray,
                     h: float, derivatives: bool) -> np.ndarray:
    """FMU samples (x_s, xdot_s, f_e); with ``derivatives`` the slopes to the next samples."""
    with Fmu(path) as fmu:
        inst = fmu.instance(parameters=parameters)
        out = np.empty((len(xdot_cmd), 3))
        for k in range(len(xdot_cmd)):
            inst.set(xdot_cmd=xdot_cmd[k], f_env=f_env[k])
            out[k] = inst.get("x_s", "xdot_s", "f_e")
            if derivatives and k + 1 < len(xdot_cmd):
                inst.derivative(xdot_cmd=(xdot_cmd[k + 1] - xdot_cmd[k]) / h,
                                f_env=(f_env[k + 1] - f_env[k]) / h)
            inst.step(h)
        inst.close()
    return out


def teleoperator_inputs(n: int, h: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A velocity command and an environment force to drive the teleoperator."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * h
    xdot_cmd = 0.02 * np.sin(2 * math.pi * 1.5 * t) + 0.005 * rng.standard_normal(n)
    f_env = 0.5 * np.sin(2 * math.pi * 3.0 * t + 0.3) + 0.05 * rng.standard_normal(n)
    xdot_cmd[0] = f_env[0] = 0.0  # from rest (the bilinear reference starts so)
    return xdot_cmd, f_env


def check_teleoperator(path, h: float = H, n: int = 1500) -> Outcome:
    """pd mode, scheme zoh against scipy lsim (zero- and first-order hold), scheme trapezoid
    against scipy's bilinear discretisation, and the ideal mode's identities.

    Tolerance 1e-9 relative to the signal range: both sides compute the same linear map
    (matrix exponentials, resp. the bilinear transform), so only rounding separates them.
    """
    xdot_cmd, f_env = teleoperator_inputs(n, h)
    pd = {"mode": "pd", "m_s": 0.5, "b_s": 1.5, "Kp": 4000.0, "Kd": 200.0}
    errors = {}
    for hold, derivatives in (("zoh", False), ("foh", True), ("bilinear", False)):
        scheme = "trapezoid" if hold == "bilinear" else "zoh"
        got = teleoperator_run(path, {**pd, "scheme": scheme}, xdot_cmd, f_env, h, derivatives)
        ref = teleoperator_reference(pd, xdot_cmd, f_env, h, hold)
        errors[hold] = float(max(np.max(np.abs(got[:, i] - ref[:, i])) / np.ptp(ref[:, i])
                                 for i in range(2)))
        errors[hold + " f_e"] = float(np.max(np.abs(got[:, 2] - f_env)))
    ideal = teleoperator_run(path, {"mode": "ideal"}, xdot_cmd, f_env, h, False)
    trapezoid = np.concatenate([[0.0], np.cumsum(0.5 * h * (xdot_cmd[1:] + xdot_cmd[:-1]))])
    errors["ideal"] = float(max(np.max(np.abs(ideal[:, 1] - xdot_cmd)),
                                np.max(np.abs(ideal[:, 0] - trapezoid)) / np.ptp(trapezoid),
                                np.max(np.abs(ideal[:, 2] - f_env))))
    ok = all(e <= 1e-9 for e in errors.values())
    return Outcome(ok, ", ".join(f"{k}: {v:.1e}" for k, v in errors.items()) + " (limit 1e-9)",
                   {"errors": errors})


# --------------------------------------------------------------------------- Human, HSI, channel


def check_hsi(path, h: float = H, n: int = 1500) -> Outcome:
    """HSI m_d xddot = f_h - f_m - b_d xdot. scheme = zoh against scipy lsim, inputs held (no
    derivatives) and linear (derivatives to the next samples): both integrate the same linear
    system exactly. scheme = trapezoid (the default) against scipy's bilinear discretisation
    from rest. Tolerance 1e-9 of the signal range."""
    rng = np.random.default_rng(21)
    t = np.arange(n) * h
    f_h = 0.8 * np.sin(2 * math.pi * 2.0 * t) + 0.1 * rng.standard_normal(n)
    f_m = 0.3 * np.cos(2 * math.pi * 5.0 * t) + 0.1 * rng.standard_normal(n)
    f_h[0] = f_m[0] = 0.0  # from rest, so the bilinear realisation and the FMU start alike
    m_d, b_d = 0.4, 3.0
    a, b = [[0, 1], [0, -b_d / m_d]], [[0, 0], [1 / m_d, -1 / m_d]]
    errors = {}
    with Fmu(path) as fmu:
        for hold in ("zoh", "foh", "trapezoid"):
            scheme = "trapezoid" if hold == "trapezoid" else "zoh"
            inst = fmu.instance(parameters={"m_d": m_d, "b_d": b_d, "scheme": scheme})
            got = np.empty((n, 3))
            for k in range(n):
                inst.set(f_h=f_h[k], f_m=f_m[k])
                got[k] = inst.get("x_m", "xdot_m", "f_sensor")
                if hold == "foh" and k + 1 < n:
                    inst.derivative(f_h=(f_h[k + 1] - f_h[k]) / h, f_m=(f_m[k + 1] - f_m[k]) / h)
                inst.step(h)
            inst.close()
            forces = np.column_stack([f_h, f_m])
            if hold == "trapezoid":
                system = scipy.signal.cont2discrete((np.array(a), np.array(b), np.eye(2), np.zeros((2, 2))), h, "bilinear")
                ref = scipy.signal.dlsim(system, forces)[1]
            else:
                ref = lsim_samples(a, b, [[1, 0], [0, 1]], forces, h, hold)
            errors[hold] = float(max(np.max(np.abs(got[:, i] - ref[:, i])) / np.ptp(ref[:, i])
                                     for i in range(2)))
            errors[hold + " f_sensor"] = float(np.max(np.abs(got[:, 2] - f_h)))
    ok = all(e <= 1e-9 for e in errors.values())
    return Outcome(ok, ", ".join(f"{k}: {v:.1e}" for k, v in errors.items()) + " (limit 1e-9)",
                   {"errors": errors})


def check_human(path, h: float = H, n: int = 1000) -> Outcome:
    """Human with a sine profile: x_d = A sin(w t) and f_h = K_h (x_d - x_m) + B_h (xdot_d -
    xdot_m) at each point for arbitrary x_m, xdot_m (1e-12 relative: a closed form evaluated
    twice)."""
    rng = np.random.default_rng(22)
    p = {"profile": "sine", "amplitude": 0.02, "frequency": 5.0, "K_h": 800.0, "B_h": 40.0,
         "m_h": 0.0, "offset": 0.0, "t_start": 0.0}
    x_m, xdot_m = 0.01 * rng.standard_normal(n), 0.1 * rng.standard_normal(n)
    with Fmu(path) as fmu:
        inst = fmu.instance(parameters=p)
        got = np.empty((n, 2))
        times = np.empty(n)
        for k in range(n):
            inst.set(x_m=x_m[k], xdot_m=xdot_m[k])
            times[k] = inst.time
            got[k] = inst.get("f_h", "x_d")
            inst.step(h)
        inst.close()
    x_d = p["amplitude"] * np.sin(p["frequency"] * times)
    xdot_d = p["amplitude"] * p["frequency"] * np.cos(p["frequency"] * times)
    f_h = p["K_h"] * (x_d - x_m) + p["B_h"] * (xdot_d - xdot_m)
    error = float(max(np.max(np.abs(got[:, 1] - x_d)) / p["amplitude"],
                      np.max(np.abs(got[:, 0] - f_h)) / np.max(np.abs(f_h))))
    return Outcome(error <= 1e-12, f"sine profile and impedance law: max relative error "
                   f"{error:.1e} (limit 1e-12)", {"error": error})


def check_delay_channel(path, h: float = H, n: int = 200) -> Outcome:
    """Delays of 5 steps (forward) and 7.5 steps (backward) on ramps, plus the input d.

    Linear interpolation is exact on a ramp, so u_r(t) = u_l(t - T1) + d(t) and
    v_l(t) = v_r(t - T2) once t >= T (0 before); tolerance 1e-12 (rounding of t - T).
    """
    t1, t2 = 5 * h, 7.5 * h
    t = np.arange(n) * h
    u_l, v_r, d = 0.3 + 2.0 * t, -0.1 + 3.0 * t, 0.05 * np.sin(40.0 * t)
    with Fmu(path) as fmu:
        inst = fmu.instance(parameters={"T1": t1, "T2": t2})
        got = np.empty((n, 2))
        for k in range(n):
            inst.set(u_l=u_l[k], v_r=v_r[k], d=d[k])
            got[k] = inst.get("u_r", "v_l")
            inst.step(h)
        inst.close()
    want_u = np.where(t >= t1 - 1e-12, 0.3 + 2.0 * (t - t1), 0.0) + d
    want_v = np.where(t >= t2 - 1e-12, -0.1 + 3.0 * (t - t2), 0.0)
    error = float(max(np.max(np.abs(got[:, 0] - want_u)), np.max(np.abs(got[:, 1] - want_v))))
    return Outcome(error <= 1e-12, f"T1 = 5 h, T2 = 7.5 h on ramps, with d: max error {error:.1e} "
                   "(limit 1e-12)", {"error": error})


# --------------------------------------------------------------------------- the table


def _generic_checks(path):
    return [("fmpy validation", lambda: check_fmpy_validation(path)),
            ("standalone simulation", lambda: check_standalone(path)),
            ("two instances", lambda: check_two_instances(path)),
            ("fmi2Reset", lambda: check_reset(path)),
            ("zero step", lambda: check_zero_step(path)),
            ("FMU state", lambda: check_fmu_state(path)),
            ("bad parameters", lambda: check_bad_parameters(path))]


def behaviour_checks(name: str, fmus: dict) -> list:
    """(label, thunk) of the behaviour checks of component ``name``; ``fmus`` maps names to paths."""
    path = fmus[name]
    if name in ENVIRONMENTS:
        checks = [("impedance, input derivatives", lambda: check_impedance(path, name, True)),
                  ("Tustin reference", lambda: check_tustin_reference(path, name)),
                  ("discrete passivity", lambda: check_passivity(path, name))]
        checks.insert(1, ("impedance, no derivatives", lambda: check_no_derivatives(path, name)))
        return checks
    if name in ("ScatteringLeft", "ScatteringRight"):
        checks = [("wave mode", lambda: check_wave_mode(path))]
        if "ScatteringLeft" in fmus and "ScatteringRight" in fmus:
            checks.append(("right after left = identity", lambda: check_scattering_identity(
                fmus["ScatteringLeft"], fmus["ScatteringRight"])))
        return checks
    if name == "Teleoperator":
        return [("pd vs scipy (zoh, foh, bilinear), ideal", lambda: check_teleoperator(path))]
    if name == "HSI":
        return [("vs scipy (zoh, foh, bilinear)", lambda: check_hsi(path))]
    if name == "Human":
        return [("sine profile, impedance law", lambda: check_human(path))]
    if name == "DelayChannel":
        return [("integer/fractional delays", lambda: check_delay_channel(path))]
    return []


@dataclass
class Row:
    component: str
    check: str
    passed: bool
    detail: str


def _run(component: str, label: str, thunk) -> Row:
    cwd = os.getcwd()
    try:
        outcome = thunk()
    except Exception as exc:  # a broken FMU is a failed row, never a traceback
        return Row(component, label, False, f"{type(exc).__name__}: {exc}")
    finally:
        os.chdir(cwd)
    return Row(component, label, bool(outcome.passed), outcome.detail)


def run_validation(names: list[str] | None = None, build: bool = True, progress=None) -> list[Row]:
    """Build (incrementally) and check the named components (all by default).

    Parameters
    ----------
    names : list of str, optional
        Component names; all components by default.
    build : bool
        Build missing or outdated FMUs first; a build failure is a failed row.
    progress : callable, optional
        Called with each :class:`Row` as soon as it is known.
    """
    from .build import build_component, fmu_path
    from .spec import component_names

    names = list(names) if names else component_names()
    rows, fmus = [], {}
    emit = progress or (lambda row: None)
    for name in names:
        if build:
            row = _run(name, "build", lambda: Outcome(True, str(build_component(name).fmu)))
            if not row.passed:
                rows.append(row)
                emit(row)
                continue
        path = fmu_path(name)
        if not Path(path).is_file():
            row = Row(name, "build", False, f"{path} does not exist: run telecosim build")
            rows.append(row)
            emit(row)
            continue
        fmus[name] = str(path)
    for name in (n for n in names if n in fmus):
        for label, thunk in _generic_checks(fmus[name]) + behaviour_checks(name, fmus):
            row = _run(name, label, thunk)
            rows.append(row)
            emit(row)
    return rows


def format_row(row: Row, width: int = 18) -> str:
    return f"{row.component:{width}s} {row.check:30s} {'PASS' if row.passed else 'FAIL':5s} {row.detail}"


@click.command("validate")
@click.argument("names", nargs=-1)
@click.option("--no-build", is_flag=True, help="Check the FMUs in fmus/ as they are.")
def validate(names, no_build):
    """Check every FMU (or NAMES): fmpy validation, a standalone simulation, instance
    independence, reset, FMU state, bad parameters and each component's behaviour.
    Prints a table; exit status 0 only if all pass."""
    from .spec import component_names

    unknown = sorted(set(names) - set(component_names()))
    if unknown:
        click.echo(f"error: unknown component(s) {', '.join(unknown)}; known: "
                   f"{', '.join(component_names())}", err=True)
        sys.exit(2)
    click.echo(f"{'component':18s} {'check':30s} {'result':5s} detail")
    rows = run_validation(list(names) or None, build=not no_build,
                          progress=lambda row: click.echo(format_row(row)))
    failed = sum(not row.passed for row in rows)
    click.echo(f"{len(rows) - failed} passed, {failed} failed")
    sys.exit(1 if failed else 0)
