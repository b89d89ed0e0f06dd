"""Real-time pacing of the compiled master: steps per second paced against as fast as possible.

Runs a system config (default ``configs/eye_surgery.toml`` as shipped: 7 FMUs, 10 s at 1 ms,
the hand and the device at step/10) through the compiled master

- as fast as possible (:func:`orchestrator.engine.run_plan`; median of ``--repeat`` runs),
- paced to the wall clock at each ``--speed`` (``run_plan(..., pacing=Realtime(speed))``, one
  run each: what ``telecosim run --realtime`` does), with its overruns and lateness (max, 99th
  percentile, median; ``orchestrator.results.summary_realtime``),
- and, once, the Python reference master (steps/s: the slack it would leave at this rate),

checks that every paced record equals the unpaced one bit for bit, and prints the figures
side by side with the ratios. Each run instantiates the FMUs afresh; the time is
``Trace.wall_time`` (the stepping loop).

Usage::

    python benchmarks/bench_realtime.py [CONFIG] [--speed S ...] [--repeat N] [--set KEY=VALUE ...]
                                        [--json FILE]

The figures and this command are in ``docs/performance.md`` (section "Real-time pacing").
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # no BLAS threads next to the loop

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestrator.build import build_all  # noqa: E402
from orchestrator.engine import build_engine, run_plan  # noqa: E402
from orchestrator.master import run as python_run  # noqa: E402
from orchestrator.paths import CONFIGS_DIR  # noqa: E402
from orchestrator.plan import make_plan  # noqa: E402
from orchestrator.results import summary_realtime  # noqa: E402
from orchestrator.system import ConfigWarning, Realtime, load_system  # noqa: E402


def run_once(plan, runner, **kwargs):
    plan.instantiate()
    try:
        trace = runner(plan, progress=False, **kwargs)
    finally:
        plan.free()
    if trace.error is not None:
        raise SystemExit(f"the run failed: {trace.error}")
    return trace


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("config", nargs="?", default=str(CONFIGS_DIR / "eye_surgery.toml"))
    parser.add_argument("--speed", type=float, action="append",
                        help="a paced run at this speed (repeatable; default 1: real time)")
    parser.add_argument("--repeat", type=int, default=5, help="unpaced runs (default 5)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value (as telecosim run --set)")
    parser.add_argument("--json", type=Path, help="also write the figures to this file")
    args = parser.parse_args(argv)

    build_all()
    build_engine()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConfigWarning)
        plan = make_plan(load_system(args.config, args.set))
    run_once(plan, run_plan)  # warm-up, untimed
    fast = [run_once(plan, run_plan) for _ in range(args.repeat)]
    fast_rate = statistics.median(plan.n_steps / t.wall_time for t in fast)
    python = run_once(plan, python_run)
    rate = 1.0 / plan.step  # steps per simulated second
    result = {
        "config": str(args.config), "steps": plan.n_steps, "step": plan.step,
        "fast_steps_per_s": fast_rate, "python_steps_per_s": plan.n_steps / python.wall_time,
        "python_bit_identical": python.data.tobytes() == fast[-1].data.tobytes(),
        "paced": [], "repeat": args.repeat, "overrides": args.set,
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
                   f"Python {platform.python_version()}, load average {os.getloadavg()[0]:.2f}",
    }
    print(f"config          {result['config']} ({plan.n_steps} steps of {plan.step:g} s, "
          f"{len(plan.instances)} FMUs)")
    print(f"as fast as possible {fast_rate:>10,.0f} steps/s (median of {args.repeat}): "
          f"{fast_rate / rate:,.0f} x real time, {1e6 / fast_rate:.1f} us per step")
    print(f"python master   {result['python_steps_per_s']:>12,.0f} steps/s: "
          f"{result['python_steps_per_s'] / rate:.2f} x real time (bit-identical "
          f"{result['python_bit_identical']})")
    for speed in args.speed or [1.0]:
        trace = run_once(plan, run_plan, pacing=Realtime(speed))
        s = summary_realtime(trace.stats["realtime"])
        lateness = trace.stats["realtime"]["lateness"]
        paced = {**s, "steps_per_s": plan.n_steps / trace.wall_time,
                 "lateness_median": float(np.median(lateness)),
                 "bit_identical": trace.data.tobytes() == fast[-1].data.tobytes()}
        result["paced"].append(paced)
        print(f"paced, speed {speed:g}  {paced['steps_per_s']:>10,.1f} steps/s ({speed * rate:,.0f} asked); "
              f"as fast as possible / paced {fast_rate / paced['steps_per_s']:,.1f}; "
              f"{s['points']} points, {s['overruns']} overruns, lateness max "
              f"{s['lateness_max'] * 1e3:.3f} ms, p99 {s['lateness_p99'] * 1e3:.3f} ms, median "
              f"{paced['lateness_median'] * 1e3:.3f} ms; bit-identical {paced['bit_identical']}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    main()
