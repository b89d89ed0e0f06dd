"""The link round trip on loopback and what the network costs a step, each beside its in-process
baseline, in one run.

1. **The link.** Two NetworkLink ends (fmpy instances, ``mode = "lockstep"``,
   ``delay_steps = 1``: each step waits for the peer's packet of the step before) over
   loopback, each end in a process of its own (two programs and two interpreters, as deployed;
   no GIL shared), once where the system puts them and once each on a core of its own
   (``sched_setaffinity``, as a lab gives each side a core), and, for comparison, in two
   threads of this process (fmpy's calls release the GIL while an end waits); the wall time of each step (set the input, read the outputs,
   ``fmi2DoStep``) and the link's own ``rtt`` output. Beside it the same loop with one
   DelayChannel (``T1 = T2 = h``: the same one-step delay) in this process, through the same
   calls; the links' delivered values must equal the channel's bit for bit.
2. **The device port.** The DevicePort against ``telecosim device-sim`` (its own process, waited
   for by its readiness line) in lock-step at the loop rate (``h`` = 1 ms, one exchange per
   step, random forces): the time per exchange and the port's ``rtt`` output, beside the HSI FMU
   stepped in this process with the same forces (the measurements bit for bit the same).
3. **The split eye loop.** ``telecosim split-run configs/deployed --set simulation.stop=S``
   (lock-step, both halves ``telecosim run`` processes over loopback) against ``telecosim run
   configs/eye_surgery.toml`` for the same span: steps per second of the stepping loop (each
   run's ``summary.json``) and of the whole command (wall time: start-up, build check,
   connection and writing included); the halves as shipped (``delay_steps`` N = 10: a half
   may run up to 10 points ahead of its peer) and with N = 1
   (``--set components.channel.delay_steps=1 --set components.channel.peer_delay_steps=1``:
   every step waits for the peer; both, as the two ends compare both directions' N).

``rtt`` is the link's (and the port's) estimate of the smallest round trip seen so far (the
NTP minimum filter, docs/deploy.md), a running minimum: its median, p99 and max over the steps
are those of that estimate, its last value the smallest round trip of the run. The step times
are the distribution of what each exchange cost (point 0 left out: a link's first step waits
for its peer to start stepping); the ratio and the extra time per step are the medians'
(on a shared machine the mean carries the preemptions by other processes).

Usage::

    python benchmarks/bench_link.py [--steps N] [--stop S] [--skip link,device,split] [--json FILE]

The figures and this command are in ``docs/performance.md`` (section "Deployment: the link and
the device port").
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # no BLAS threads next to the loop

import argparse  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import platform  # noqa: E402
import socket  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestrator.build import build_component  # noqa: E402
from orchestrator.device_sim import MEASUREMENT  # noqa: E402
from orchestrator.fmu import Fmu  # noqa: E402
from orchestrator.paths import CONFIGS_DIR  # noqa: E402

H = 1e-3
PARTS = ("link", "device", "split")
#: The split-run commands: as shipped (N = 10 steps each way: a half may run up to 10 points
#: ahead of its peer) and with N = 1 (each step waits for the peer's packet of the step before)
SPLITS = {"N = 10": [], "N = 1": ["--set=components.channel.delay_steps=1",
                                   "--set=components.channel.peer_delay_steps=1"]}


def machine() -> str:
    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"Python {platform.python_version()}, load average {os.getloadavg()[0]:.2f}")


def free_ports(count: int) -> list:
    """UDP ports free now (the system's choice; another session may hold any fixed one)."""
    sockets = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(count)]
    for s in sockets:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in sockets]
    for s in sockets:
        s.close()
    return ports


def timed_loop(inst, inputs: dict, outputs: list) -> tuple:
    """Drive ``inst`` point by point as :meth:`orchestrator.fmu.Instance.run` does (set the
    inputs of point k, read the outputs, step by H), timing each point: (rows, seconds)."""
    n = len(next(iter(inputs.values())))
    rows, seconds = np.empty((n, len(outputs))), np.empty(n)
    clock = time.perf_counter
    for k in range(n):
        began = clock()
        inst.set(**{name: values[k] for name, values in inputs.items()})
        rows[k] = inst.get(*outputs)
        inst.step(H)
        seconds[k] = clock() - began
    return rows, seconds


def link_end(fmu_path: str, end: str, ports: dict, inputs: dict, cpu: int | None = None) -> dict:
    """One NetworkLink end in lock-step, N = 1, against its peer on loopback (a process's or a
    thread's work; on the core ``cpu`` alone when given): its delivered value, its rtt output
    and the time of each point."""
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    other = "right" if end == "left" else "left"
    delivered = "v_l" if end == "left" else "u_r"
    with Fmu(fmu_path) as archive:
        inst = archive.instance(end, {"end": end, "mode": "lockstep", "delay_steps": 1, "step": H,
                                      "local_port": ports[end], "peer_port": ports[other]})
        rows, seconds = timed_loop(inst, inputs, [delivered, "rtt", "offset"])
        inst.close()
    return {"delivered": rows[:, 0], "rtt": rows[:, 1], "offset": float(rows[-1, 2]),
            "seconds": seconds}


def link_pair(fmu_path: str, inputs: dict, executor, cpus=(None, None)) -> dict:
    """Both ends at once on ``executor`` (two workers), the left end on the core ``cpus[0]``,
    the right on ``cpus[1]`` (None: where the system puts it): {end: link_end's figures}."""
    ports = dict(zip(("left", "right"), free_ports(2)))
    with executor as pool:
        futures = {end: pool.submit(link_end, fmu_path, end, ports, inputs[end], cpu)
                   for end, cpu in zip(ports, cpus)}
        return {end: future.result() for end, future in futures.items()}


def step_figures(seconds) -> dict:
    """Per point: mean (points 1.. : point 0 of a link includes its peer's start), median, p99,
    max, in seconds."""
    rest = seconds[1:]
    return {"mean": float(rest.mean()), "median": float(np.median(rest)),
            "p99": float(np.percentile(rest, 99)), "max": float(rest.max())}


def rtt_figures(rtt) -> dict:
    """The rtt output over the points where it has a value (0 before the first sample)."""
    have = rtt[rtt > 0]
    return {"median": float(np.median(have)), "p99": float(np.percentile(have, 99)),
            "max": float(have.max()), "last": float(have[-1])}


def variants() -> list:
    """How the two link ends run: (name, executor, the cores of the left and the right end):
    two processes where the system puts them, two processes on a core each (the first two this
    process may use; left out on one core), two threads of this process."""
    spawn = multiprocessing.get_context("spawn")
    cores = sorted(os.sched_getaffinity(0))
    out = [("processes", ProcessPoolExecutor(2, mp_context=spawn), (None, None))]
    if len(cores) >= 2:
        out.append(("processes, a core each", ProcessPoolExecutor(2, mp_context=spawn), tuple(cores[:2])))
    return out + [("threads", ThreadPoolExecutor(2), (None, None))]


def bench_link(steps: int) -> dict:
    rng = np.random.default_rng(1)
    u_l, v_r, d = rng.standard_normal(steps), rng.standard_normal(steps), rng.standard_normal(steps)
    inputs = {"left": {"u_l": u_l}, "right": {"v_r": v_r, "d": d}}
    link_path = str(build_component("NetworkLink").fmu)
    with Fmu(build_component("DelayChannel").fmu) as archive:
        channel = archive.instance("channel", {"T1": H, "T2": H})
        rows, seconds = timed_loop(channel, {"u_l": u_l, "v_r": v_r, "d": d}, ["v_l", "u_r"])
        channel.close()
    out = {"steps": steps, "in_process": {"step": step_figures(seconds)}, "variants": []}
    for how, executor, cpus in variants():
        ends = link_pair(link_path, inputs, executor, cpus)
        out["variants"].append(how)
        same = (np.array_equal(ends["left"]["delivered"], rows[:, 0])
                and np.array_equal(ends["right"]["delivered"], rows[:, 1]))
        out[how] = {"cores": cpus, "bit_identical": bool(same),
                    **{end: {"step": step_figures(f["seconds"]), "rtt": rtt_figures(f["rtt"]),
                             "offset": f["offset"]} for end, f in ends.items()}}
    return out


def start_device_sim() -> tuple:
    """``telecosim device-sim --port 0`` in its own process: (process, port), once it says it
    listens (its readiness line, never a fixed wait)."""
    process = subprocess.Popen([sys.executable, "-m", "orchestrator", "device-sim", "--port", "0"],
                               stderr=subprocess.PIPE, text=True)
    line = process.stderr.readline()
    if "listening on" not in line:
        process.kill()
        raise SystemExit(f"device-sim did not start: {line}{process.communicate()[1]}")
    return process, int(line.split("listening on ")[1].split()[0].rsplit(":", 1)[1])


def bench_device(steps: int) -> dict:
    rng = np.random.default_rng(2)
    forces = {"f_m": rng.normal(0, 1, steps), "f_h": rng.normal(0, 1, steps)}
    with Fmu(build_component("HSI").fmu) as archive:
        hsi = archive.instance("hsi")
        expected, hsi_seconds = timed_loop(hsi, forces, list(MEASUREMENT))
        hsi.close()
    process, port = start_device_sim()
    try:
        with Fmu(build_component("DevicePort").fmu) as archive:
            inst = archive.instance("port", {"peer_port": port, "mode": "lockstep"})
            rows, seconds = timed_loop(inst, forces, list(MEASUREMENT) + ["rtt"])
            inst.close()
    finally:
        process.terminate()
        process.communicate(timeout=30)
    return {"steps": steps, "in_process": {"step": step_figures(hsi_seconds)},
            "port": {"step": step_figures(seconds), "rtt": rtt_figures(rows[:, 4])},
            "bit_identical": bool(np.array_equal(rows[:, :4], expected))}


def command(args: list, out: Path) -> dict:
    """Run ``telecosim ARGS --out OUT`` in a fresh process: its wall time (SystemExit with its
    output when it fails)."""
    began = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "orchestrator", *args, "--out", str(out)],
                          capture_output=True, text=True)
    wall = time.perf_counter() - began
    if done.returncode != 0:
        raise SystemExit(f"telecosim {' '.join(args)} failed:\n{done.stdout}{done.stderr}")
    return {"wall_s": wall}


def summary(path: Path) -> dict:
    s = json.loads(path.read_text())
    return {"steps": s["steps"], "stepping_s": s["stepping_time_s"], "steps_per_s": s["steps_per_second"]}


def bench_split(stop: float) -> dict:
    span = [f"--set=simulation.stop={stop:g}"]
    with tempfile.TemporaryDirectory(prefix="bench_link-") as tmp:
        tmp = Path(tmp)
        whole = command(["run", str(CONFIGS_DIR / "eye_surgery.toml"), "--no-plots", *span], tmp / "whole")
        whole.update(summary(tmp / "whole" / "summary.json"))
        splits = {}
        for name, extra in SPLITS.items():
            split = command(["split-run", str(CONFIGS_DIR / "deployed"), *span, *extra], tmp / name)
            split.update({side: summary(tmp / name / side / "summary.json") for side in ("operator", "patient")})
            splits[name] = split
    return {"stop": stop, "whole": whole, "split": splits}


def us(seconds: float) -> str:
    return f"{seconds * 1e6:,.1f}"


def print_steps(label: str, f: dict, base: dict | None) -> None:
    s, b = f["step"], (base or f)["step"]
    rtt = f.get("rtt")
    print(f"  {label:<40} {us(s['mean']):>8} {us(s['median']):>8} {us(s['p99']):>8} {us(s['max']):>9} "
          f"{s['median'] / b['median']:>7,.2f} {us(s['median'] - b['median']):>8}"
          + (f"   rtt median {us(rtt['median'])}, p99 {us(rtt['p99'])}, max {us(rtt['max'])}, "
             f"last {us(rtt['last'])}" if rtt else ""))


def report(result: dict) -> None:
    print(f"machine: {result['machine_start']}")
    header = (f"  {'us per step':<40} {'mean':>8} {'median':>8} {'p99':>8} {'max':>9} {'ratio':>7} "
              f"{'extra':>8}   (ratio, extra: the median's to the in-process baseline's; rtt in us)")
    if "link" in result:
        link = result["link"]
        print(f"\nlink: two NetworkLink ends in lock-step over loopback, N = 1, {link['steps']:,} steps")
        print(header)
        base = link["in_process"]
        print_steps("DelayChannel, in process", base, None)
        for how in link["variants"]:
            for end in ("left", "right"):
                print_steps(f"link, two {how}: {end}", link[how][end], base)
            print(f"  {'':<40} delivered = the DelayChannel's, bit for bit: {link[how]['bit_identical']}; "
                  f"offset left {us(link[how]['left']['offset'])}, right {us(link[how]['right']['offset'])} us")
    if "device" in result:
        device = result["device"]
        print(f"\ndevice port: DevicePort against telecosim device-sim in lock-step, one exchange per "
              f"step of {H * 1e3:g} ms, {device['steps']:,} steps")
        print(header)
        print_steps("HSI FMU, in process", device["in_process"], None)
        print_steps("DevicePort <-> device-sim", device["port"], device["in_process"])
        print(f"  {'':<40} measurements = the HSI's, bit for bit: {device['bit_identical']}")
    if "split" in result:
        split = result["split"]
        whole = split["whole"]
        print(f"\nsplit eye loop: {whole['steps']:,} points (simulation.stop = {split['stop']:g} s); ratio: "
              "the whole loop's steps/s to this, this command's wall time to the whole loop's")
        print(f"  {'':<58} {'steps/s':>10} {'us/step':>8} {'ratio':>7} {'command s':>10} {'ratio':>7}")
        rows = [("telecosim run configs/eye_surgery.toml", whole["steps_per_s"], whole["wall_s"])]
        rows += [(f"telecosim split-run configs/deployed, {name}: {side}", halves[side]["steps_per_s"],
                  halves["wall_s"]) for name, halves in split["split"].items() for side in ("operator", "patient")]
        for label, rate, wall in rows:
            print(f"  {label:<58} {rate:>10,.0f} {1e6 / rate:>8.1f} {whole['steps_per_s'] / rate:>7,.1f} "
                  f"{wall:>10.2f} {wall / whole['wall_s']:>7.1f}")
    print(f"\nmachine at the end: {result['machine_end']}")


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=5000,
                        help="points of the link and the device port loops (default 5000: 5 s at 1 kHz)")
    parser.add_argument("--stop", type=float, default=5.0,
                        help="simulation.stop of the split and the whole eye loop (default 5 s)")
    parser.add_argument("--skip", default="", help=f"comma-separated parts to leave out: {', '.join(PARTS)}")
    parser.add_argument("--json", type=Path, help="also write the figures to this file")
    args = parser.parse_args(argv)
    skip = {part for part in args.skip.split(",") if part}
    if skip - set(PARTS):
        parser.error(f"--skip: {', '.join(sorted(skip - set(PARTS)))} is not one of {', '.join(PARTS)}")
    if args.steps < 2:
        parser.error("--steps: at least 2")

    result = {"machine_start": machine()}
    if "link" not in skip:
        result["link"] = bench_link(args.steps)
    if "device" not in skip:
        result["device"] = bench_device(args.steps)
    if "split" not in skip:
        result["split"] = bench_split(args.stop)
    result["machine_end"] = machine()
    report(result)
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    main()
