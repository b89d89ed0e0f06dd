"""The C code under AddressSanitizer and UndefinedBehaviorSanitizer (docs/ci.md, "Sanitizers").

Every component FMU, the compiled master and a system FMU are built with
``-fsanitize=address,undefined`` (``TELECOSIM_SANITIZE=1``, into a temporary
``TELECOSIM_CACHE_DIR``) and driven in subprocesses (tests/fmi_harness.py) with libasan
preloaded, the host Python not being instrumented: random legal and illegal FMI call
sequences, the crafted states of tests/test_fmu_state.py and random byte flips of a real
state, the corrupted plans of tests/test_system_plan.py and random plan mutations, and three
shipped configs run by the compiled master. The bar is zero findings: a sanitizer report or
any other crash fails the test with the report. Every draw is seeded (the same cases on every
run) and the amounts are fixed, so the module takes about a minute and a half here.

Select it with ``-m sanitizers`` (.ci/run runs it as a job of its own).
"""

import os
import subprocess
import sys
import warnings

import pytest
from fmi_harness import run_job
from test_fmu_state import CASES, _cases
from test_system_plan import CORRUPTIONS, _after, corrupted, plan_lines

from orchestrator.paths import CONFIGS_DIR
from orchestrator.spec import component_names, load_spec

pytestmark = pytest.mark.sanitizers

ENGINE_CONFIGS = ["section5.toml", "eye_surgery.toml", "variants/section5_tdpa_direct.toml"]
# parameters the random calls leave alone: a NetworkLink looped back to itself answers at once,
# where random ports and long time-outs would only measure waits for a peer that is not there
HOLD = {"NetworkLink": {"peer_host": "127.0.0.1", "peer_port": 0, "local_port": 0,
                        "connect_timeout": 0.2, "peer_timeout": 0.2},
        "DevicePort": {"peer_host": "127.0.0.1", "local_port": 0, "connect_timeout": 2.0,
                       "peer_timeout": 2.0}}


def _libasan() -> str:
    path = subprocess.run(["gcc", "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    if not os.path.isabs(path) or not os.path.exists(path):
        pytest.skip("gcc has no libasan.so here (install libasan for gcc)")
    return path


@pytest.fixture(scope="module")
def asan(tmp_path_factory):
    """``(env, folder)``: the environment of a sanitised run and the folder of its builds."""
    folder = tmp_path_factory.mktemp("asan")
    build_env = {**os.environ, "TELECOSIM_SANITIZE": "1", "TELECOSIM_CACHE_DIR": str(folder)}
    build_env.pop("TELECOSIM_FMU_DIR", None)
    cli = [sys.executable, "-m", "orchestrator"]
    subprocess.run([*cli, "build"], env=build_env, check=True, capture_output=True)
    with warnings.catch_warnings():
        subprocess.run([*cli, "export-fmu", str(CONFIGS_DIR / "eye_surgery.toml"), "-o",
                        str(folder / "eye_surgery.fmu"), "--set", "simulation.stop=0.2"],
                       env=build_env, check=True, capture_output=True)
    env = {**build_env, "LD_PRELOAD": _libasan(),
           # Python's own allocations are not leaks of ours; a finding stops the process
           "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=0:exitcode=86",
           "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1:exitcode=87"}
    return env, folder


def _no_findings(proc, done, what):
    report = proc.stderr[-6000:]
    assert "Sanitizer" not in proc.stderr and "runtime error" not in proc.stderr, f"{what}:\n{report}"
    assert proc.returncode == 0 and done, f"{what} exited {proc.returncode}:\n{report}"


@pytest.mark.parametrize("name", component_names())
def test_component_under_sanitizers(asan, tmp_path, request, name):
    env, folder = asan
    fmu = str(folder / "fmus" / f"{name}.fmu")
    hold = HOLD.get(name, {})
    if name == "DevicePort":  # its device: a device-sim (an ordinary process) on a free port
        hold = {**hold, "peer_port": request.getfixturevalue("device_sim")}
    results, proc, done = run_job({"kind": "calls", "fmu": fmu, "sequences": 40, "length": 60,
                                   "seed": 16, "hold": hold}, tmp_path, env)
    _no_findings(proc, done, f"{name}: random FMI calls")
    assert sum(r["refused"] for r in results) > 0  # the illegal calls were made, and refused
    if not load_spec(name).can_get_fmu_state:  # no state to craft (tests/test_fmu_state.py)
        return
    results, proc, done = run_job({"kind": "states", "fmu": fmu, "cases": _cases(fmu, name),
                                   "random": 300, "seed": 16}, tmp_path, env)
    _no_findings(proc, done, f"{name}: crafted and flipped states")
    assert not [r["case"] for r in results if r["accepted"] and r["case"] != "random"]


def test_every_component_is_fuzzed():
    assert set(CASES) == {n for n in component_names() if load_spec(n).can_get_fmu_state}


def test_system_fmu_under_sanitizers(asan, tmp_path):
    env, folder = asan
    fmu = folder / "eye_surgery.fmu"
    lines = plan_lines(fmu)
    input_vr = lines[_after(lines, "inputs")].split()[0]
    texts = [corrupted(lines, *spec, input_vr) for spec in CORRUPTIONS.values()]
    results, proc, done = run_job({"kind": "plans", "fmu": str(fmu), "texts": texts, "mutations": 150,
                                   "seed": 16}, tmp_path, env)
    _no_findings(proc, done, "system FMU: corrupted and mutated plans")
    assert all(r["outcome"] == "refused" for r in results[:len(texts)])
    assert len(results) == len(texts) + 150
    results, proc, done = run_job({"kind": "calls", "fmu": str(fmu), "sequences": 10, "length": 40,
                                   "seed": 16}, tmp_path, env)
    _no_findings(proc, done, "system FMU: random FMI calls")


def test_compiled_master_under_sanitizers(asan, tmp_path):
    env, _ = asan
    configs = [str(CONFIGS_DIR / c) for c in ENGINE_CONFIGS]
    results, proc, done = run_job({"kind": "engine", "configs": configs, "overrides": ["simulation.stop=0.5"]},
                                  tmp_path, env)
    _no_findings(proc, done, "the compiled master")
    assert [r["error"] for r in results] == [None] * len(configs)
    assert all(r["rows"] > 100 for r in results)
