"""Wall time of the sampled certificate of one design, beside what it replaces.

For the eye loop on the physical device (``configs/eye_surgery.toml`` with
``components.hsi.scheme = "zoh"``, 1 kHz) and its certified family optimum:

1. ``sides``: cutting the loop at its scattering blocks (once per system, shared by every ``M``);
2. ``certify``: the certificate of one ``M`` (every whole-step delay at once; the issue's target
   is < 50 ms);
3. the spectral radius of the sampled loop at one delay (``N = 20``, the config's, and ``N = 200``);
4. a dense-grid check: ``|L(e^{jwh})|`` at 100 000 frequencies from the sides' polynomials.

Each is the median of ``--repeat`` runs after one untimed run, one BLAS thread.

Usage::

    python benchmarks/bench_certificate.py [--repeat N]

The figures and this command are in ``docs/performance.md`` (section "Sampled certificate").
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings

import numpy as np
from threadpoolctl import threadpool_limits

from orchestrator.analysis.certificate import axis, certify, reflections, sides
from orchestrator.analysis.scattering import rotation
from orchestrator.case import analysis_case
from orchestrator.config import load_document
from orchestrator.optimization import design_overrides, design_values
from orchestrator.stability_map import point, variant
from orchestrator.system import load_system


def timed(func, repeat: int) -> float:
    func()
    runs = []
    for _ in range(repeat):
        start = time.perf_counter()
        func()
        runs.append(time.perf_counter() - start)
    return statistics.median(runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20)
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    doc = load_document("configs/eye_surgery.toml", ['components.hsi.scheme="zoh"'])
    case, _, _ = analysis_case(doc)
    best = case.family_optimum()
    system = load_system(doc, design_overrides(design_values(best.B, best.theta)))
    M = rotation(best.theta) @ best.B
    with threadpool_limits(1):
        cut = sides(system)
        w = np.linspace(1e-4, 1.0, 100_000) * np.pi / cut.h

        def dense():
            (nl, dl), (nr, dr) = reflections(M, cut)
            v = axis(w, cut.h)  # the unit circle in the bilinear variable of the side models
            return np.max(np.abs(np.polyval(nl, v) * np.polyval(nr, v) / (np.polyval(dl, v) * np.polyval(dr, v))))

        rows = [("sides (cut the loop, once per system)", timed(lambda: sides(system), args.repeat)),
                ("certify (one M, every delay)", timed(lambda: certify(M, cut), args.repeat)),
                ("spectral radius, N = 20", timed(lambda: point(variant(system, steps=20)), args.repeat)),
                ("spectral radius, N = 200", timed(lambda: point(variant(system, steps=200)), args.repeat)),
                ("dense grid, 100 000 frequencies", timed(dense, args.repeat))]
    print(f"certificate: {certify(M, cut).certified}, margin {certify(M, cut).margin:.6g}")
    for name, seconds in rows:
        print(f"{name:<42} {seconds * 1e3:9.2f} ms")


if __name__ == "__main__":
    main()
