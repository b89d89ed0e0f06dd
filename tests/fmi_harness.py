"""Drive telecosim's FMUs as a careless or hostile importer would, in a process of its own.

Used by tests/test_fmu_state.py (crafted FMU states) and tests/test_sanitizers.py (the same,
random FMI call sequences and mutated system plans, on FMUs built with
``-fsanitize=address,undefined``). A crash must not take pytest with it, so every job runs
here, in a subprocess::

    python tests/fmi_harness.py JOB.json     # prints one JSON line per case, then "done"

A job is ``{"kind": "states" | "calls" | "plans" | "engine", "fmu": PATH, ...}`` (the ``job_*``
functions say what each takes).

A serialised telecosim FMU state is (components/common/fmu_state.c): the magic
``TCSIMST3``, the GUID with its NUL, the size of ``StateValues`` (size_t), the ``StateValues``
bytes, then per String variable (size_t length with the NUL, bytes) and per buffer (size_t
count, doubles). A field of ``StateValues`` is located by the C compiler itself
(:func:`state_layout`: ``offsetof`` in a program built from the FMU's own ``sources/``).
"""

from __future__ import annotations

import json
import math
import random
import struct
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

MAGIC = b"TCSIMST3"
SIZE_T = struct.Struct("<Q")


# ---------------------------------------------------------------- serialised states

def state_layout(fmu_path, fields) -> tuple[int, dict]:
    """``(sizeof(StateValues), {field: (offset, size)})`` for C designators such as
    ``m.line.lanes`` or ``i[2]``, compiled against the FMU's own sources."""
    with tempfile.TemporaryDirectory(prefix="telecosim-layout-") as tmp:
        tmp = Path(tmp)
        with zipfile.ZipFile(fmu_path) as archive:
            for name in archive.namelist():
                if name.startswith("sources/") and name.endswith(".h"):
                    (tmp / Path(name).name).write_bytes(archive.read(name))
        lines = ['#include <stddef.h>', '#include <stdio.h>', '#include "runtime_internal.h"',
                 "int main(void) {", '    printf("%zu\\n", sizeof(StateValues));']
        for field in fields:
            lines.append(f'    printf("%zu %zu\\n", offsetof(StateValues, {field}), '
                         f"sizeof(((StateValues *)0)->{field}));")
        (tmp / "layout.c").write_text("\n".join(lines + ["    return 0;", "}"]) + "\n")
        subprocess.run(["gcc", "-std=c99", f"-I{tmp}", "-o", str(tmp / "layout"), str(tmp / "layout.c")],
                       check=True, capture_output=True)
        out = subprocess.run([str(tmp / "layout")], check=True, capture_output=True, text=True).stdout.split()
    size, rest = int(out[0]), list(map(int, out[1:]))
    return size, {f: (rest[2 * k], rest[2 * k + 1]) for k, f in enumerate(fields)}


def split_state(blob: bytes, n_strings: int) -> tuple[bytes, bytes, list, list]:
    """``(header, values, strings, buffers)`` of a serialised state (buffers as lists of floats)."""
    assert blob[:8] == MAGIC, "not a serialised telecosim state"
    guid_end = blob.index(b"\0", 8) + 1
    (size,) = SIZE_T.unpack_from(blob, guid_end)
    start = guid_end + SIZE_T.size
    header, values, pos = blob[:start], blob[start:start + size], start + size
    strings, buffers = [], []
    for _ in range(n_strings):
        (n,) = SIZE_T.unpack_from(blob, pos)
        strings.append(blob[pos + 8:pos + 8 + n])
        pos += 8 + n
    while pos < len(blob):
        (n,) = SIZE_T.unpack_from(blob, pos)
        buffers.append(list(struct.unpack_from(f"<{n}d", blob, pos + 8)))
        pos += 8 + 8 * n
    return header, values, strings, buffers


def join_state(header: bytes, values: bytes, strings: list, buffers: list) -> bytes:
    """The inverse of :func:`split_state`: every length consistent with what follows it."""
    out = [header, values]
    out += [SIZE_T.pack(len(s)) + s for s in strings]
    out += [SIZE_T.pack(len(b)) + struct.pack(f"<{len(b)}d", *b) for b in buffers]
    return b"".join(out)


def craft(blob: bytes, n_strings: int, layout: dict, values: dict, buffers: dict | None = None) -> bytes:
    """``blob`` with the ``StateValues`` fields of ``values`` (C designator: number; ints are
    written as int32, floats as double) and the buffers of ``buffers`` (index: doubles) replaced."""
    header, flat, strings, bufs = split_state(blob, n_strings)
    flat = bytearray(flat)
    for field, value in values.items():
        offset, size = layout[field]
        if isinstance(value, float):
            assert size == 8, f"{field} is not a double"
            struct.pack_into("<d", flat, offset, value)
        else:
            assert size == 4, f"{field} is not an int"
            struct.pack_into("<i", flat, offset, value)
    for k, data in (buffers or {}).items():
        bufs[int(k)] = list(data)
    return join_state(header, bytes(flat), strings, bufs)


# ---------------------------------------------------------------- the jobs

def _inputs(fmu) -> list[str]:
    return [v.name for v in fmu.description.modelVariables if v.causality == "input" and v.type == "Real"]


def _source_state(fmu, steps: int = 20) -> bytes:
    from orchestrator.validate import fmi

    inst = fmu.instance("source")
    fmi.record(inst, fmi.input_signals(fmu, steps, 1e-3, seed=1), 1e-3)
    state = inst.slave.getFMUstate()
    blob = bytes(inst.slave.serializeFMUstate(state))
    inst.slave.freeFMUstate(state)
    inst.close()
    return blob


def _use_state(fmu, blob: bytes) -> dict:
    """Deserialise ``blob`` into a fresh instance; when accepted, restore it and run on."""
    from fmpy.fmi1 import FMICallException

    from orchestrator.validate import fmi

    inst = fmu.instance("target")
    try:
        state = inst.slave.deSerializeFMUstate(blob)
    except FMICallException:
        result = {"accepted": False, "errors": inst.errors()}
        inst.free()
        return result
    try:  # accepted: restore it and run on (a refusal from here on is no finding, a crash is)
        inst.slave.setFMUstate(state)
        inst.slave.freeFMUstate(state)
        fmi.record(inst, fmi.input_signals(fmu, 5, 1e-3, seed=2), 1e-3)
    except FMICallException:
        pass
    inst.free()
    return {"accepted": True, "errors": []}


def job_states(job: dict):
    """Each case of ``job["cases"]`` (``{"values": {...}, "buffers": {...}}``) crafted into the
    state of ``job["fmu"]`` after 20 steps, then deserialised and, when accepted, used."""
    from orchestrator.fmu import Fmu

    fields = sorted({f for case in job["cases"] for f in case.get("values", {})})
    _, layout = state_layout(job["fmu"], fields)
    with Fmu(job["fmu"]) as fmu:
        n_strings = sum(v.type == "String" for v in fmu.description.modelVariables)
        blob = _source_state(fmu)
        for case in job["cases"]:
            crafted = craft(blob, n_strings, layout, _numbers(case.get("values", {})), case.get("buffers"))
            yield {"case": case, **_use_state(fmu, crafted)}
        if job.get("random", 0):  # byte flips in the values, lengths kept
            rng = random.Random(job.get("seed", 0))
            header, values, strings, buffers = split_state(blob, n_strings)
            for _ in range(job["random"]):
                flat = bytearray(values)
                for _ in range(rng.randint(1, 4)):
                    flat[rng.randrange(len(flat))] = rng.randrange(256)
                yield {"case": "random", **_use_state(fmu, join_state(header, bytes(flat), strings, buffers))}


def _numbers(values: dict) -> dict:
    """JSON cannot carry inf or NaN: "inf", "-inf", "nan" strings are floats."""
    return {k: float(v) if isinstance(v, str) else v for k, v in values.items()}


CALLS = ("set_input", "set_parameter", "get", "step", "zero_step", "bad_step", "state_roundtrip",
         "terminate", "reset", "enter_init", "exit_init", "bad_vr", "nan_input", "setup", "derivative")
CALL_WEIGHTS = (6, 2, 6, 8, 1, 1, 2, 1, 1, 1, 1, 1, 1, 1, 2)  # legal calls more often


def job_calls(job: dict):
    """``job["sequences"]`` random sequences of ``job["length"]`` FMI calls, legal or not, from
    seed ``job["seed"]``; a refused call (FMICallException) is expected, a crash is a finding.
    The parameters of ``job["hold"]`` (name: value) are set after every instantiation and
    reset and never drawn."""
    from fmpy.fmi1 import FMICallException

    from orchestrator.fmu import Fmu

    rng = random.Random(job.get("seed", 0))
    hold = job.get("hold", {})
    with Fmu(job["fmu"]) as fmu:
        variables = fmu.description.modelVariables
        reals = [v for v in variables if v.type == "Real"]
        params = [v for v in variables if v.causality == "parameter" and v.name not in hold]
        stateful = fmu.description.coSimulation.canGetAndSetFMUstate
        for n in range(job["sequences"]):
            inst = fmu.instance(f"fuzz{n}", initialize=False)
            inst.set(**hold)
            s, t, refused = inst.slave, 0.0, 0
            if rng.random() < 0.8:  # mostly from a legal initialisation, so that steps run
                s.setupExperiment(startTime=0.0)
                s.enterInitializationMode()
                try:
                    s.exitInitializationMode()
                except FMICallException:
                    refused += 1
            for _ in range(job["length"]):
                call = rng.choices(CALLS, weights=CALL_WEIGHTS)[0]
                try:
                    if call == "set_input" and reals:
                        v = rng.choice(reals)
                        s.setReal([v.valueReference], [rng.uniform(-1e3, 1e3)])
                    elif call == "set_parameter" and params:
                        v = rng.choice(params)
                        if v.type == "Real":
                            s.setReal([v.valueReference], [rng.choice([0.0, -1.0, 1e-3, 1.0, 1e6])])
                        elif v.type in ("Integer", "Enumeration"):
                            s.setInteger([v.valueReference], [rng.randint(-2, 12)])
                        elif v.type == "Boolean":
                            s.setBoolean([v.valueReference], [rng.random() < 0.5])
                        else:
                            s.setString([v.valueReference], [rng.choice(["", "x", "/nonexistent.csv"])])
                    elif call == "get":
                        s.getReal([v.valueReference for v in reals])
                    elif call == "step":
                        h = rng.choice([1e-3, 5e-4, 2e-3])
                        s.doStep(t, h)
                        t += h
                    elif call == "zero_step":
                        s.doStep(t, 0.0)
                    elif call == "bad_step":
                        s.doStep(t + rng.choice([1.0, -1.0]), rng.choice([-1e-3, math.inf, math.nan, 1e-3]))
                    elif call == "state_roundtrip" and stateful:
                        state = s.getFMUstate()
                        blob = bytes(s.serializeFMUstate(state))
                        s.freeFMUstate(state)
                        state = s.deSerializeFMUstate(blob)
                        s.setFMUstate(state)
                        s.freeFMUstate(state)
                    elif call == "terminate":
                        s.terminate()
                    elif call == "reset":
                        s.reset()
                        inst.set(**hold)
                        t = 0.0
                    elif call == "setup":
                        s.setupExperiment(startTime=0.0)
                        t = 0.0
                    elif call == "enter_init":
                        s.enterInitializationMode()
                    elif call == "exit_init":
                        s.exitInitializationMode()
                    elif call == "bad_vr":
                        s.getReal([len(reals) + rng.randint(0, 2**31)])
                    elif call == "nan_input" and reals:
                        s.setReal([rng.choice(reals).valueReference], [math.nan])
                    elif call == "derivative" and reals:
                        s.setRealInputDerivatives([rng.choice(reals).valueReference], [rng.randint(-1, 3)],
                                                  [rng.uniform(-1, 1)])
                except FMICallException:
                    refused += 1
            inst.free()
            yield {"sequence": n, "refused": refused}


def job_plans(job: dict):
    """The system FMU ``job["fmu"]`` with each plan of ``job["texts"]``, then with
    ``job["mutations"]`` random mutations of its own resources/system.plan (seed
    ``job["seed"]``), each instantiated, initialised and stepped three times."""
    from fmpy.fmi1 import FMICallException

    from orchestrator.fmu import Fmu, LoadError

    rng = random.Random(job.get("seed", 0))
    with Fmu(job["fmu"]) as fmu:
        plan_path = Path(fmu.unzip_dir) / "resources" / "system.plan"
        original = plan_path.read_text()
        step = float(fmu.description.defaultExperiment.stepSize)
        texts = list(job.get("texts", []))
        texts += [mutate_plan(original, rng) for _ in range(job.get("mutations", 0))]
        for n, text in enumerate(texts):
            plan_path.write_text(text)
            try:
                inst = fmu.instance(f"plan{n}", initialize=False)
            except LoadError as exc:  # fmi2Instantiate refused the plan
                yield {"plan": n, "outcome": "refused", "errors": exc.messages}
                continue
            outcome = "ran"
            try:
                inst.slave.setupExperiment(startTime=0.0)
                inst.slave.enterInitializationMode()
                inst.slave.exitInitializationMode()
                for k in range(3):
                    inst.slave.doStep(k * step, step)
            except FMICallException:
                outcome = "failed"
            yield {"plan": n, "outcome": outcome, "errors": inst.errors()}
            inst.free()
        plan_path.write_text(original)


def mutate_plan(text: str, rng: random.Random) -> str:
    """One to three token mutations: an integer replaced by a boundary value, a number by
    NaN/inf/negative, a token deleted or duplicated."""
    tokens = text.split()
    for _ in range(rng.randint(1, 3)):
        k = rng.randrange(len(tokens))
        choice = rng.random()
        if choice < 0.6:
            tokens[k] = rng.choice(["-1", "0", "1", "2", "3", "7", "-9223372036854775808",
                                    "9223372036854775807", "4294967296", "99999999", "nan", "inf",
                                    "-inf", "-0.5", "1e308", "x"])
        elif choice < 0.8:
            del tokens[k]
        else:
            tokens.insert(k, tokens[k])
    return " ".join(tokens) + "\n"


def job_engine(job: dict):
    """Each config of ``job["configs"]`` run by the compiled master (``job["overrides"]``)."""
    from orchestrator.simulation import simulate

    for config in job["configs"]:
        result = simulate(config, job.get("overrides", []), engine="compiled", progress=False)
        yield {"config": config, "rows": len(result.times), "error": str(result.error) if result.error else None}


JOBS = {"states": job_states, "calls": job_calls, "plans": job_plans, "engine": job_engine}


def main(argv: list[str]) -> int:
    job = json.loads(Path(argv[1]).read_text())
    for result in JOBS[job["kind"]](job):
        print(json.dumps(result), flush=True)
    print("done", flush=True)
    return 0


def run_job(job: dict, tmp_path: Path, env: dict | None = None, timeout: float = 600.0):
    """Run ``job`` in a subprocess: ``(results, completed process, done)``; ``results`` stops
    at a crash and ``done`` is False (the process's stderr says why)."""
    spec = tmp_path / f"job-{job['kind']}-{Path(job.get('fmu', 'engine')).stem}.json"
    spec.write_text(json.dumps(job))
    proc = subprocess.run([sys.executable, __file__, str(spec)], capture_output=True, text=True,
                          env=env, timeout=timeout)
    lines = proc.stdout.splitlines()
    results = [json.loads(line) for line in lines if line.startswith("{")]
    return results, proc, "done" in lines


if __name__ == "__main__":
    sys.exit(main(sys.argv))
