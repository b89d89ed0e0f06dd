"""Generic FMI checks of a component FMU: fmpy's validation, a standalone simulation,
independent instances, reset, a zero-size step, the FMU state, bad parameters and inputs.

Every check is a function of the FMU's path returning an :class:`Outcome`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from ..fmu import Fmu, Instance, replay_from_state

H = 1e-3
"""The communication step of the paper's experiment (1 kHz), used by the checks."""
NEEDS_A_DEVICE = frozenset({"DevicePort"})
"""Components whose points need a process at the other end of a socket (the DevicePort's
device): the generic checks that step an FMU alone leave them out; their behaviour check runs
them against device-sim (tests/test_device_port.py does the rest)."""


@dataclass
class Outcome:
    """Result of one check: ``passed``, a one-line ``detail`` and the measured ``data``."""
    passed: bool
    detail: str
    data: dict = field(default_factory=dict)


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


WALL_CLOCK_OUTPUTS = {"NetworkLink": ("delay", "offset", "rtt")}
"""Outputs that measure the wall clock (a packet's delay, the clock estimate), which no two runs
share: left out of the records the checks compare bit for bit."""


def record(inst: Instance, inputs: dict[str, np.ndarray], h: float, start: int = 0,
           stop: int | None = None) -> np.ndarray:
    """:meth:`Instance.run <orchestrator.fmu.Instance.run>` recording every Real output but
    the :data:`WALL_CLOCK_OUTPUTS`, in the order of ``Fmu.names("output")``."""
    measured = WALL_CLOCK_OUTPUTS.get(inst.fmu.name, ())
    names = [n for n in inst.fmu.names("output", "Real") if n not in measured]
    return inst.run(h, names, inputs, start=start, stop=stop)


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
    """Get/set and serialise/deserialise of the FMU state reproduce a continued run bit for bit
    (:func:`orchestrator.fmu.replay_from_state` from point ``split``); an FMU that declares
    ``canGetAndSetFMUstate="false"`` (a NetworkLink) must refuse fmi2GetFMUstate, saying so."""
    with Fmu(path) as fmu:
        if not fmu.description.coSimulation.canGetAndSetFMUstate:
            return _check_no_fmu_state(fmu)
        signals = input_signals(fmu, n, H, 4)
        first, second = fmu.instance("original"), fmu.instance("fresh")
        reference, restored, deserialised = replay_from_state(
            first, second, lambda inst, k: record(inst, signals, H, k, k + 1)[0], split, n)
        first.close()
        second.close()
    ok_set = np.array_equal(reference, restored)
    ok_ser = np.array_equal(reference, deserialised)
    return Outcome(ok_set and ok_ser,
                   f"set state: {'identical' if ok_set else 'DIFFERS'}; "
                   f"deserialised: {'identical' if ok_ser else 'DIFFERS'}")


def _check_no_fmu_state(fmu: Fmu) -> Outcome:
    from fmpy.fmi1 import FMICallException

    inst = fmu.instance("stateless")
    try:
        inst.slave.getFMUstate()
        refused = False
    except FMICallException:
        refused = True
    said = any("fmi2GetFMUstate: not provided by this FMU" in e for e in inst.errors())
    inst.close()
    return Outcome(refused and said, "fmi2GetFMUstate refused: not provided (canGetAndSetFMUstate "
                   "= false)" if refused and said else "fmi2GetFMUstate was not refused with a message")


# Bad parameters (negative mass or delay, det B = 0, ill-conditioned M, and each component's
# own rules): label -> (parameters, names the error message must contain).
_SINGULAR_B = {"b11": 1.0, "b12": 2.0, "b21": 2.0, "b22": 4.0}
_ILL_B = {"b11": 1.0, "b12": 0.0, "b21": 0.0, "b22": 1e-9}
_SCATTERING_BAD = {
    "det B = 0": (_SINGULAR_B, ["b11", "b22"]),
    "ill-conditioned M": (_ILL_B, ["cond_max"]),
    "wave impedance b <= 0": ({"mode": "wave", "b": -2.0}, ["b"]),
    "wave impedance giving cond(M) > cond_max": ({"mode": "wave", "b": 1e9}, ["b", "cond_max"]),
    "mode not an item": ({"mode": 3}, ["mode"]),
    "cond_max < 1": ({"cond_max": 0.5}, ["cond_max"]),
    "infinite b11": ({"b11": math.inf}, ["b11"]),
}
BAD_PARAMETERS = {
    "Human": {"negative mass m_h": ({"m_h": -1.0}, ["m_h"]),
              "profile not an item": ({"profile": 10}, ["profile"])},
    "DevicePort": {"negative mass m_d": ({"m_d": -0.5}, ["m_d"]),
                   "scheme trapezoid (no device has it)": ({"scheme": 1}, ["scheme"]),
                   "peer_port 0": ({"peer_port": 0}, ["peer_port"]),
                   "connect_timeout 0": ({"connect_timeout": 0.0}, ["connect_timeout"])},
    "HSI": {"negative mass m_d": ({"m_d": -0.5}, ["m_d"]),
            "scheme not an item": ({"scheme": -1}, ["scheme"])},
    "DelayChannel": {"negative delay T1": ({"T1": -0.01}, ["T1"]),
                     "negative delay T2": ({"T2": -0.01}, ["T2"]),
                     "d_kind not an item": ({"d_kind": 5}, ["d_kind"])},
    "TdpaChannel": {"negative delay T1": ({"T1": -0.01}, ["T1"]),
                    "loss2 > 1": ({"loss2": 1.5}, ["loss2"]),
                    "d_kind not an item": ({"d_kind": 5}, ["d_kind"]),
                    "lanes not an item": ({"lanes": 3}, ["lanes"]),
                    "b <= 0": ({"lanes": 2, "b": 0.0}, ["b"])},
    "ScatteringLeft": {**_SCATTERING_BAD,
                       "mu22 = 0": ({"b11": 1.0, "b12": 0.0, "b21": 0.0, "b22": 1.0,
                                     "theta": math.pi / 2}, ["mu22"]),
                       "velocity scale s_v <= 0": ({"s_v": 0.0}, ["s_v"]),
                       "force scale s_f <= 0": ({"s_f": -2.0}, ["s_f"])},
    "ScatteringRight": {**_SCATTERING_BAD,
                        "mu11 = 0": ({"b11": 1.0, "b12": 0.0, "b21": 0.0, "b22": 1.0,
                                      "theta": math.pi / 2}, ["mu11"])},
    "Teleoperator": {"negative mass m_s (pd)": ({"mode": "pd", "m_s": -0.5}, ["m_s"]),
                     "zero mass m_s (pd)": ({"mode": "pd", "m_s": 0.0}, ["m_s"]),
                     "negative gain Kp": ({"Kp": -1.0}, ["Kp"]),
                     "negative gain Kd": ({"mode": "pd", "Kd": -1.0}, ["Kd"]),
                     "mode not an item": ({"mode": 0}, ["mode"]),
                     "scheme not an item": ({"scheme": 3}, ["scheme"])},
    "NetworkLink": {"delay_steps < 1": ({"delay_steps": 0}, ["delay_steps"]),
                    "peer_delay_steps < 0": ({"peer_delay_steps": -1}, ["peer_delay_steps"]),
                    "step <= 0": ({"step": 0.0}, ["step"]),
                    "tdpa not an item": ({"tdpa": 4}, ["tdpa"]),
                    "b <= 0": ({"tdpa": 3, "b": -1.0}, ["b"]),
                    "local_port > 65535": ({"local_port": 70000}, ["local_port"]),
                    "emulation in lockstep": ({"emulate_loss": 0.1}, ["emulate_loss", "realtime"]),
                    "emulation beyond the release queue": ({"mode": 2, "emulate_delay": 1.5},
                                                           ["emulate_delay", "emulate_jitter"]),
                    "peer_host that does not resolve": ({"peer_host": "no.such.host.invalid"},
                                                        ["peer_host"])},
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
            inst.initialize(**parameters)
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
