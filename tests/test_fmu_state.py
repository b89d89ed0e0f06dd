"""A serialised FMU state is input from outside: fmi2DeSerializeFMUstate refuses, with a
message, a state whose header and lengths are valid but whose counts or indices are not ones
the FMU can have made (a channel's lanes, an LtiEnv's sizes, Human's profile and its table,
an item out of its range, the run state, a flag), and nothing it accepts makes it crash.

Each state is crafted from a real one (20 steps of the FMU) by writing the field where the C
compiler says it is (tests/fmi_harness.py, offsetof in the FMU's own sources), and used in a
subprocess (a crash fails the test instead of killing pytest). Before the checks, every case
below was accepted, and the DelayChannel (lanes = 7) and Human (a csv profile without its
table) ones crashed on the next step.
"""

import struct

import pytest
from fmi_harness import run_job, split_state, state_layout

from orchestrator.fmu import Fmu
from orchestrator.spec import component_names, load_spec
from orchestrator.validate.fmi import NEEDS_A_DEVICE

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

ENV = [{"values": {"m.env.n": 100}}, {"values": {"m.env.ni": 3}}, {"values": {"m.env.n": -1}}]
CASES = {
    "DelayChannel": [{"values": {"m.line.lanes": 7}}, {"values": {"m.line.lanes": 0}},
                     {"values": {"m.line.d_kind": 99}}, {"values": {"m.line.lost[0]": 5}},
                     {"buffers": {"0": [0.0, 1.0, 2.0]}},              # not whole (t, value) packets
                     {"buffers": {"0": [0.002, 1.0, 0.001, 2.0]}}],     # times decreasing
    "TdpaChannel": [{"values": {"m.line.lanes": 5}}, {"values": {"m.lanes": 7}},
                    {"values": {"m.end[1].E_out": -1.0}}, {"values": {"m.h": "nan"}}],
    "SpringDamper": ENV, "MassSpringDamper": ENV, "EyeTissue": ENV,
    "HSI": [{"values": {"m.trap.n": 50}}, {"values": {"m.zoh": 3}}, {"values": {"m.device.velocity": 9}},
            {"values": {"m.device.samples": -1.5}}],
    "Teleoperator": [{"values": {"m.track.n": 9}}, {"values": {"m.track.ni": 7}},
                     {"values": {"m.pd": 1}}],
    "Human": [{"values": {"m.profile": 1000}},
              {"values": {"m.profile": 8, "i[VR_PROFILE]": 9}},        # csv, and no table
              {"values": {"m.has_prev": 2}}],
    "ScatteringLeft": [], "ScatteringRight": [],
}
# every FMU: the runtime's own values
COMMON = [{"values": {"state": 9}}, {"values": {"setup_dirty": 2}}, {"values": {"outputs_dirty": -1}},
          {"values": {"time": "inf"}}, {"values": {"dr_set[0]": 3}}]


STATELESS = [n for n in component_names() if not load_spec(n).can_get_fmu_state]
"""Components whose spec says the runtime cannot copy their state (a NetworkLink holds a
network connection): they have no FMU state to craft."""


def test_every_component_has_crafted_cases():
    assert set(CASES) == set(component_names()) - set(STATELESS)


@pytest.mark.parametrize("name", STATELESS)
def test_a_component_without_fmu_state_refuses_every_state_function(fmus, name):
    """canGetAndSetFMUstate = false in its modelDescription.xml, and each FMU-state function
    fails with a message saying it is not provided (never a state that is not the run's)."""
    from fmpy.fmi1 import FMICallException

    with Fmu(fmus[name]) as fmu:
        assert not fmu.description.coSimulation.canGetAndSetFMUstate
        assert not fmu.description.coSimulation.canSerializeFMUstate
        inst = fmu.instance()
        if name not in NEEDS_A_DEVICE:  # a DevicePort steps with its device: test_device_port.py
            inst.step(1e-3)
        for call in (inst.slave.getFMUstate, lambda: inst.slave.deSerializeFMUstate(b"TCSIMST3" + bytes(64))):
            with pytest.raises(FMICallException):
                call()
        errors = inst.errors()
        inst.close()
    for function in ("fmi2GetFMUstate", "fmi2DeSerializeFMUstate"):
        assert f"{function}: not provided by this FMU" in errors, errors


def _cases(fmu_path, name):
    """The cases of ``name``, with i[VR_PROFILE] made the profile's index and an item out of
    range added for each Enumeration parameter."""
    cases = [*COMMON, *CASES[name]]
    with Fmu(fmu_path) as fmu:
        ints = [v for v in fmu.description.modelVariables if v.type in ("Integer", "Enumeration")]
        for v in ints:
            if v.type == "Enumeration":
                cases.append({"values": {f"i[{v.valueReference}]": len(v.declaredType.items) + 1}})
        profile = next((v.valueReference for v in ints if v.name == "profile"), None)
    for case in cases:
        case["values"] = {k.replace("VR_PROFILE", str(profile)): v for k, v in case.get("values", {}).items()}
    return cases


@pytest.mark.parametrize("name", sorted(CASES))
def test_crafted_states_are_refused_and_nothing_crashes(fmus, tmp_path, name):
    cases = _cases(fmus[name], name)
    results, proc, done = run_job({"kind": "states", "fmu": fmus[name], "cases": cases}, tmp_path,
                                  timeout=300)
    assert done, f"{name} crashed after {len(results)} cases (next: {cases[len(results)]}):\n{proc.stderr[-3000:]}"
    accepted = [r["case"] for r in results if r["accepted"]]
    assert not accepted, f"{name} accepted crafted states: {accepted}"
    for r in results:
        assert any("fmi2DeSerializeFMUstate" in e and ("refused" in e or "corrupt" in e) for e in r["errors"]), r


def test_an_untouched_state_is_still_accepted(fmus, tmp_path):
    """The checks refuse crafted states only: the real state of every FMU round-trips."""
    for name in sorted(CASES):
        results, proc, done = run_job({"kind": "states", "fmu": fmus[name], "cases": [{}]}, tmp_path)
        assert done and results[0]["accepted"], (name, results, proc.stderr[-2000:])


def test_the_serialised_state_holds_no_pointer(fmus):
    """The values part is StateValues, plain numbers: its size is the compiler's, and a
    state serialised twice from two instances at the same point is the same bytes (a heap
    pointer would differ between the instances)."""
    path = fmus["Human"]
    size, _ = state_layout(path, [])
    with Fmu(path) as fmu:
        blobs = []
        for name in ("a", "b"):
            inst = fmu.instance(name)
            inst.set(xdot_m=0.1)
            inst.step(1e-3)
            state = inst.slave.getFMUstate()
            blobs.append(bytes(inst.slave.serializeFMUstate(state)))
            inst.slave.freeFMUstate(state)
            inst.close()
    header, values, _, _ = split_state(blobs[0], 1)
    assert struct.unpack_from("<Q", header, len(header) - 8)[0] == size == len(values)
    assert blobs[0] == blobs[1]
