"""Benchmark of the optimiser (figures in docs/performance.md, section "Optimizer").

    /tmp/venv/bin/python benchmarks/bench_optimize.py

1. One certified optimum of the Section 5 example (configs/section5.toml), every class/bounds
   variant, median of repeated runs (the indices by the sweep included).
2. Cost evaluations per second: the batched ``cost_from`` over a swarm of candidates against a
   plain Python loop calling it once per candidate, in one run (the ratio is what counts).
3. One swarm run with the config's settings, for comparison.
4. The certified family (``family_optimum``, both bounds) and the J-optimal wave impedance
   (``wave_optimum``) on the same case, and on the eye (configs/eye_surgery.toml: 5 members x
   1000 log-spaced frequencies) beside the class optimum there.
5. Under the sampled certificate (``--certify sampled``), on the eye with the physical device
   (force held by the DAC) at 1 kHz: every design set's sampled-certified optimum beside the
   continuous-certified optimum of the same set, in one run (the loop cut at its scattering blocks
   once, as the command does).
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from orchestrator.analysis.cost import cost_from, prepare
from orchestrator.analysis.dissipativity import family_indices
from orchestrator.case import load_case
from orchestrator.analysis.impedance import displayed_impedance
from orchestrator.analysis.scattering import batch_matrices, supply_matrix
from orchestrator.config import load_document
from orchestrator.optimization import box, certified_optimum, family_optimum, swarm_optimum, wave_optimum
from orchestrator.optimization.classes import _unpack
from orchestrator.analysis.certificate import sides
from orchestrator.optimization.sampled import SAMPLED_SETS, sampled_optimum
from orchestrator.paths import CONFIGS_DIR
from orchestrator.system import load_system

CONFIG = CONFIGS_DIR / "section5.toml"
EYE = CONFIGS_DIR / "eye_surgery.toml"
VARIANTS = [("diagonal", "nonneg"), ("symmetric", "nonneg"), ("symmetric", "signed"),
            ("full", "nonneg"), ("full", "signed")]


def timed(f, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main():
    case = load_case(load_document(CONFIG))
    print(f"Section 5: T = {case.T * 1e3:g} ms, grid {case.grid.to_dict()}")
    for cls, bounds in VARIANTS:
        run = lambda: certified_optimum(case.env, case.T, cls, bounds, 100.0, case.grid)  # noqa: E731
        run()
        t = timed(run, 30)
        print(f"certified optimum {cls:9s}/{bounds:6s}: {t * 1e3:6.2f} ms (median of 30), J = {run().J:.6g}")
    prep = prepare(case.env, case.grid, case.T)
    Pe = supply_matrix(20.0, 0.0)
    lower, upper = box("full", "signed", 100.0)
    X = np.random.default_rng(0).uniform(lower, upper, (400, 4))
    M, _ = batch_matrices(_unpack(X, "full"), Pe)
    t_batch = timed(lambda: cost_from(M, prep), 20)
    t_loop = timed(lambda: [cost_from(m, prep) for m in M], 3)
    Ze, s_, w_ = prep.Ze, prep.s, prep.weights

    def direct(m):  # eq. (7) in complex arithmetic, the textbook way
        dZ = displayed_impedance(m, Ze, s_, case.T) - Ze
        return np.sum(np.abs(dZ) ** 2 * w_)

    t_direct = timed(lambda: [direct(m) for m in M], 3)
    print(f"cost evaluations/s: eq. (7) complex per candidate {400 / t_direct:,.0f}")
    print(f"cost evaluations/s: batched {400 / t_batch:,.0f}, plain loop {400 / t_loop:,.0f}, "
          f"ratio {t_loop / t_batch:.1f} (400 candidates x {case.grid.n} frequencies)")
    s = case.optimize
    t0 = time.perf_counter()
    found = swarm_optimum(case.env, case.T, "symmetric", "signed", 100.0, case.grid, seed=s["seed"],
                          swarm=s["swarm"], iterations=s["iterations"], restarts=s["restarts"])
    print(f"swarm symmetric/signed ({s['swarm']} x {s['iterations']} x {s['restarts']}): "
          f"{time.perf_counter() - t0:.2f} s, {found.evaluations} evaluations, J = {found.J:.6g}")
    for name, path, repeat in (("Section 5", CONFIG, 30), ("eye", EYE, 10)):
        case = load_case(load_document(path))
        runs = [("certified optimum symmetric/signed", lambda: certified_optimum(case.env, case.T, "symmetric", "signed",
                                                                                  100.0, case.grid)),
                ("family optimum signed", lambda: family_optimum(case.env, case.T, "signed", 100.0, case.grid)),
                ("family optimum nonneg", lambda: family_optimum(case.env, case.T, "nonneg", 100.0, case.grid)),
                ("wave optimum", lambda: wave_optimum(case.env, case.T, case.grid))]
        for label, run in runs:
            result = run()
            t = timed(run, repeat)
            extra = f", c = {result.c:.4g} ({result.location})" if hasattr(result, "c") else ""
            print(f"{name}: {label:35s} {t * 1e3:6.2f} ms (median of {repeat}), J = {result.J:.6g}, "
                  f"{result.evaluations} evaluations{extra}")

    physical = ['components.hsi.scheme="zoh"']
    case = load_case(load_document(EYE, physical))
    prep = prepare(case.env, case.grid, case.T)
    t0 = time.perf_counter()
    cut = sides(load_system(EYE, physical))
    print(f"eye, physical device: the loop cut at its scattering blocks in {(time.perf_counter() - t0) * 1e3:.1f} ms")
    ind = family_indices(case.env.polys)
    supply = (ind.delta, ind.eps)
    continuous = {"diagonal": lambda: certified_optimum(case.env, case.T, "diagonal", "signed", 100.0, case.grid),
                  "symmetric": lambda: certified_optimum(case.env, case.T, "symmetric", "signed", 100.0, case.grid),
                  "full": lambda: certified_optimum(case.env, case.T, "full", "signed", 100.0, case.grid),
                  "family": lambda: family_optimum(case.env, case.T, "signed", 100.0, case.grid),
                  "wave": lambda: wave_optimum(case.env, case.T, case.grid)}
    for cls in SAMPLED_SETS:
        run = lambda: sampled_optimum(cls, cut, prep, supply, "signed", 100.0)  # noqa: E731
        result = run()
        t = timed(run, 3)
        line = (f"eye sampled optimum {cls:9s}: {t:6.3f} s (median of 3), J = {result.J:.6g}, "
                f"{result.evaluations} certificates, margin {result.certificate.margin:.3g}")
        if cls in continuous:
            t_c = timed(continuous[cls], 3)
            line += f"; continuous-certified: {t_c * 1e3:6.1f} ms, J = {continuous[cls]().J:.6g}"
        print(line)


if __name__ == "__main__":
    main()
