"""Communication steps per second of the compiled master and the Python master, side by side.

Runs a system config (default ``configs/eye_surgery.toml``: 7 FMUs, 10 s at 1 ms, one algebraic
loop solved at every point) with every connected signal recorded, through

- the compiled master (:func:`orchestrator.engine.run_plan`), with recording and, for
  reference, without (an empty record list);
- the one-pass floor: the same plan with every algebraic loop evaluated once per point and
  accepted as it is (no Newton step, no Jacobian: the FMI calls of one Gauss-Seidel pass; the
  run is not the co-simulation), with the FMI calls per step of both;
- the Python reference master (:func:`orchestrator.master.run`): a plain Python loop over the
  same FMUs through fmpy's ctypes bindings,

checks that both give bit-identical records, and prints steps/s and the ratio; then the same
for the multi-rate plan with the hand and the device stepped at ``step / N``
(``[simulation.substeps] human = N, hsi = N``, ``--substeps N``, default 10; 0 skips it). Each
repetition instantiates the FMUs afresh; the time is ``Trace.wall_time`` (the stepping loop,
not the instantiation); the figure reported is the median over the repetitions.

Usage::

    python benchmarks/bench_master.py [CONFIG] [--repeat N] [--python-repeat N] [--substeps N]
                                      [--set KEY=VALUE ...] [--single-rate] [--json FILE]

The figures and this command are in ``docs/performance.md`` (section "Master speed").
"""

from __future__ import annotations

import os

# no BLAS worker threads spinning next to the stepping loop (2-core machines)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestrator.build import build_all  # noqa: E402
from orchestrator.config import load_document  # noqa: E402
from orchestrator.engine import build_engine, run_plan  # noqa: E402
from orchestrator.master import run as python_run  # noqa: E402
from orchestrator.plan import make_plan  # noqa: E402
from orchestrator.system import load_system  # noqa: E402
from orchestrator.paths import CONFIGS_DIR  # noqa: E402


def plan_of(config: Path, overrides=(), single_rate: bool = False):
    """The config's plan with every connected signal recorded (``[record]`` dropped; with
    ``single_rate`` also ``[simulation.substeps]``: every instance at the step)."""
    doc = load_document(config, overrides)
    doc.data.pop("record", None)
    if single_rate:
        doc.data.get("simulation", {}).pop("substeps", None)
    return make_plan(load_system(doc))


def one_pass(plan):
    """The floor of FMI calls per step: ``plan`` with every algebraic loop evaluated once per
    point at its last accepted tears and accepted as it is (tolerance infinite: no Newton
    step, no Jacobian; the tears keep their start values, so the run is not the co-simulation,
    only its calls: one Gauss-Seidel pass over the same operations and FMUs)."""
    from dataclasses import replace

    from orchestrator.plan import SolveLoop

    plan.point = [replace(op, tolerance=float("inf")) if isinstance(op, SolveLoop) else op
                  for op in plan.point]
    return plan


def calls_per_step(plan, trace) -> float:
    """FMI calls per communication step of a run of ``plan``: the Get/Set and fmi2DoStep calls
    of the point and of the fast groups' sub-points and substeps, each loop's calls once per
    evaluation (once per run of the loop, once per Newton iteration, ``m`` per Jacobian; from
    the trace's loop statistics)."""
    from orchestrator.plan import SolveLoop

    stats = {tuple(loop["signals"]): loop for loop in trace.stats["loops"]}
    points, steps = plan.n_steps + 1, plan.n_steps

    def ops(sequence, runs):
        calls = 0
        for op in sequence:
            if isinstance(op, SolveLoop):
                loop = stats[tuple(op.signals)]
                evaluations = runs + loop["newton_iterations"] + loop["jacobians"] * len(op.unknowns)
                calls += len(op.ops) * evaluations
            else:
                calls += runs
        return calls

    calls = ops(plan.point, points) + steps * len(plan.do_step)
    for group in plan.groups:
        calls += ops(group.point, steps * (group.n - 1)) + steps * group.n * len(group.do_step)
    return calls / steps


def timed(plan, runner, repeat: int) -> tuple[list, object]:
    """Steps/s of ``repeat`` fresh runs, and the last run's trace."""
    rates, trace = [], None
    for _ in range(repeat):
        plan.instantiate()
        try:
            trace = runner(plan, progress=False)
        finally:
            plan.free()
        if trace.error is not None:
            raise SystemExit(f"the run failed: {trace.error}")
        rates.append(plan.n_steps / trace.wall_time)
    return rates, trace


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("config", nargs="?", default=str(CONFIGS_DIR / "eye_surgery.toml"))
    parser.add_argument("--repeat", type=int, default=21, help="compiled runs (default 21)")
    parser.add_argument("--python-repeat", type=int, default=3, help="Python runs (default 3)")
    parser.add_argument("--substeps", type=int, default=10,
                        help="n of the multi-rate case, human and hsi at step/n (default 10; 0: skip)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value (as telecosim run --set)")
    parser.add_argument("--single-rate", action="store_true",
                        help="drop the config's [simulation.substeps] (every instance at the step)")
    parser.add_argument("--json", type=Path, help="also write the figures to this file")
    args = parser.parse_args(argv)

    build_all()
    build_engine()
    plan = plan_of(Path(args.config), args.set, args.single_rate)
    bare_plan = plan_of(Path(args.config), args.set, args.single_rate)
    bare_plan.record = np.empty(0, dtype=np.int64)
    bare_plan.record_names, bare_plan.record_units = [], []
    floor_plan = one_pass(plan_of(Path(args.config), args.set, args.single_rate))
    timed(plan, run_plan, 3)  # warm-up, untimed: the first runs pay lazy binding, cold caches
    timed(floor_plan, run_plan, 1)
    compiled, bare, floor, trace_c, trace_f = [], [], [], None, None
    for _ in range(args.repeat):  # interleaved, so all see the same machine
        rate, trace_c = timed(plan, run_plan, 1)
        compiled += rate
        bare += timed(bare_plan, run_plan, 1)[0]
        rate, trace_f = timed(floor_plan, run_plan, 1)
        floor += rate
    python, trace_p = timed(plan, python_run, args.python_repeat)
    identical = trace_c.data.tobytes() == trace_p.data.tobytes()

    result = {
        "config": str(args.config), "steps": plan.n_steps, "instances": len(plan.instances),
        "recorded_signals": trace_c.data.shape[1],
        "loops": trace_c.stats["loops"],
        "compiled_steps_per_s": statistics.median(compiled),
        "compiled_best_steps_per_s": max(compiled),
        "compiled_no_record_steps_per_s": statistics.median(bare),
        "one_pass_steps_per_s": statistics.median(floor),
        "floor_ratio": statistics.median(floor) / statistics.median(compiled),
        "calls_per_step": calls_per_step(plan, trace_c),
        "one_pass_calls_per_step": calls_per_step(floor_plan, trace_f),
        "single_rate": args.single_rate, "overrides": args.set,
        "python_steps_per_s": statistics.median(python),
        "ratio": statistics.median(compiled) / statistics.median(python),
        "bit_identical": identical,
        "repeat": args.repeat, "python_repeat": args.python_repeat,
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
                   f"Python {platform.python_version()}",
    }
    print(f"config          {result['config']} ({result['steps']} steps, {result['instances']} FMUs, "
          f"{result['recorded_signals']} signals recorded)")
    for loop in result["loops"]:
        print(f"algebraic loop  {len(loop['signals'])} signals, {loop['tears']} tears, "
              f"{loop['newton_iterations'] / result['steps']:.3f} Newton iterations per step, "
              f"{loop['jacobians']} Jacobian(s)")
    print(f"compiled        {result['compiled_steps_per_s']:>12,.0f} steps/s (median of {args.repeat}; "
          f"best {result['compiled_best_steps_per_s']:,.0f})")
    print(f"compiled, no record {result['compiled_no_record_steps_per_s']:>8,.0f} steps/s")
    print(f"one-pass floor  {result['one_pass_steps_per_s']:>12,.0f} steps/s (each loop evaluated once, "
          f"no solving): {result['floor_ratio']:.2f} x the compiled master; FMI calls per step "
          f"{result['calls_per_step']:.2f} against {result['one_pass_calls_per_step']:.2f}")
    print(f"python master   {result['python_steps_per_s']:>12,.0f} steps/s (median of {args.python_repeat})")
    print(f"ratio           {result['ratio']:>12,.1f} x")
    print(f"bit-identical   {identical}")
    if args.substeps:
        n = args.substeps
        multi = plan_of(Path(args.config), [*args.set, f"simulation.substeps.human={n}",
                                            f"simulation.substeps.hsi={n}"])
        timed(multi, run_plan, 3)  # warm-up
        rates, trace_m = timed(multi, run_plan, args.repeat)
        slow, trace_mp = timed(multi, python_run, args.python_repeat)
        result["multirate"] = {
            "substeps": n, "compiled_steps_per_s": statistics.median(rates),
            "python_steps_per_s": statistics.median(slow),
            "ratio": statistics.median(rates) / statistics.median(slow),
            "bit_identical": trace_m.data.tobytes() == trace_mp.data.tobytes(),
            "loops": trace_m.stats["loops"]}
        m = result["multirate"]
        print(f"multi-rate      human and hsi at step/{n}: compiled {m['compiled_steps_per_s']:,.0f} steps/s "
              f"({m['compiled_steps_per_s'] / result['compiled_steps_per_s']:.2f} of single-rate), python "
              f"{m['python_steps_per_s']:,.0f} steps/s ({m['python_steps_per_s'] / result['python_steps_per_s']:.2f}), "
              f"ratio {m['ratio']:.1f} x, bit-identical {m['bit_identical']}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    main()
