"""A corrupted resources/system.plan is refused by the system FMU's fmi2Instantiate with a
message naming the file, never a crash or a hang (system_model.c, validate_plan); and a
master's rounding sliver of a step is no step (OMSimulator's last fmi2DoStep).

Every plan below is the eye_surgery export with one field changed; each runs in a subprocess
(tests/fmi_harness.py), so a crash or a hang (the subprocess's timeout) fails the test rather
than pytest. Before validate_plan, each was accepted: the value references wrote and read out
of the system's arrays, the op offset's bound check overflowed, the loop sub-op of the loop
kind ran as a Set on instance 99999, and max_iterations = -1 never returned.
"""

import warnings

import numpy as np
import pytest
from fmi_harness import run_job

from orchestrator.paths import CONFIGS_DIR
from orchestrator.simulation import simulate
from orchestrator.system import ConfigWarning
from orchestrator.system_fmu import export_fmu

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

EYE = CONFIGS_DIR / "eye_surgery.toml"
STOP = "simulation.stop=0.2"
INT64_MAX = str(2**63 - 1)


@pytest.fixture(scope="module")
def eye_fmu(tmp_path_factory, fmus):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConfigWarning)
        return export_fmu(EYE, tmp_path_factory.mktemp("system") / "eye_surgery.fmu", [STOP])


def plan_lines(fmu) -> list[str]:
    import zipfile

    with zipfile.ZipFile(fmu) as archive:
        return archive.read("resources/system.plan").decode().splitlines()


def _after(lines, heading, offset=1):
    """Index of the line ``offset`` lines after the one that starts with ``heading``."""
    return next(k for k, line in enumerate(lines) if line.split()[:1] == [heading]) + offset


def _set(lines, heading, offset, field, value):
    out = list(lines)
    k = _after(out, heading, offset)
    tokens = out[k].split()
    tokens[field] = value
    out[k] = " ".join(tokens)
    return out


def _loop_sub_op(lines):
    point = int(lines[_after(lines, "ops", 0)].split()[3])  # "ops N point P": sub-ops follow P
    return point + 1  # lines after the "ops" line


CORRUPTIONS = {
    "an output's value reference beyond the system's": ("outputs", 1, 0, "100000"),
    "an output's value reference of an input": ("outputs", 1, 0, None),  # filled in below
    "an input's value reference beyond the system's": ("inputs", 1, 0, "100000"),
    "a String parameter's value reference beyond the system's": ("parameters", 1, [(0, "S"), (1, "100000")], None),
    "an op offset whose bound check overflows": ("ops", 2, [(2, "1"), (3, INT64_MAX)], None),
    "a negative op count": ("ops", 2, 2, "-3"),
    "an op of an unknown kind": ("ops", 3, 0, "7"),
    "a loop sub-op of the loop kind": ("ops", "sub", [(0, "2"), (1, "99999"), (2, "99999")], None),
    "a negative max_iterations and tolerance": ("loops", 1, [(5, "-1"), (6, "-1.0")], None),
    "a NaN tolerance": ("loops", 1, 6, "nan"),
    "a loop with negative n_ops": ("loops", 1, 1, "-5"),
    "a loop whose tear slots overflow": ("loops", 1, [(3, INT64_MAX)], None),
    "a count beyond the file": ("slots", 0, 1, "99999999"),
    "a negative count": ("vrs", 0, 1, "-1"),
    "an infinite step": ("step", 0, 1, "inf"),
    "a zero perturbation": ("perturbation", 0, 1, "0.0"),
    "a value reference beyond 32 bits": ("inputs", 1, 2, "4294967296"),
    "a stepped instance out of range": ("do_step", 0, 2, "7"),
}


def corrupted(lines, heading, offset, field, value, input_vr):
    if offset == "sub":
        offset = _loop_sub_op(lines)
    changes = field if isinstance(field, list) else [(field, value if value is not None else input_vr)]
    for f, v in changes:
        lines = _set(lines, heading, offset, f, v)
    return "\n".join(lines) + "\n"


def test_every_corrupted_plan_is_refused_with_a_message(eye_fmu, tmp_path):
    lines = plan_lines(eye_fmu)
    input_vr = lines[_after(lines, "inputs")].split()[0]
    texts = [corrupted(lines, *spec, input_vr) for spec in CORRUPTIONS.values()]
    results, proc, done = run_job({"kind": "plans", "fmu": str(eye_fmu), "texts": texts}, tmp_path,
                                  timeout=120)
    names = list(CORRUPTIONS)
    assert done, f"crashed at '{names[len(results)]}':\n{proc.stderr[-3000:]}"
    for name, result in zip(names, results):
        assert result["outcome"] == "refused", (name, result)
        assert any("resources/system.plan" in m for m in result["errors"]), (name, result)


def test_the_untouched_plan_still_runs(eye_fmu, tmp_path):
    results, proc, done = run_job({"kind": "plans", "fmu": str(eye_fmu),
                                   "texts": ["\n".join(plan_lines(eye_fmu)) + "\n"]}, tmp_path)
    assert done and results[0]["outcome"] == "ran", (results, proc.stderr[-2000:])


def test_a_rounding_sliver_is_no_step_and_a_step_within_rounding_is_one(eye_fmu):
    """OMSimulator ends with fmi2DoStep(10 - 1e-13, 1e-13): the sliver (and any step within
    1e-9 of the system's step relative to the step, here 1e-12 s) is accepted, a sliver changes
    nothing, and the record is telecosim run's bit for bit. Before: "not a whole multiple"."""
    from orchestrator.fmu import Fmu

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConfigWarning)
        expected = simulate(EYE, [STOP], progress=False)
    names = list(expected.names)
    with Fmu(str(eye_fmu)) as fmu:
        inst = fmu.instance("sliver")
        by_name = {v.name: v.valueReference for v in fmu.description.modelVariables}
        s, refs = inst.slave, [by_name[n] for n in names]
        rows, t, h = [s.getReal(refs)], 0.0, 1e-3
        for k in range(200):
            step = h * (1 + 4e-13 * (-1) ** k)  # within rounding of the step, both ways
            s.doStep(t, step)
            t += step
            if k % 50 == 0:
                before = s.getReal(refs)
                s.doStep(t, 1e-13)  # a sliver: no step
                t += 1e-13
                assert s.getReal(refs) == before
            rows.append(s.getReal(refs))
        inst.close()
    got = np.array(rows)
    for j, name in enumerate(names):
        assert np.array_equal(got[:, j], expected[name]), name
