"""Issue 18's show: the eye loop split over loopback in real time at 1 kHz, for the paper's
eq. (4) optimum, the most transparent sampled-certified design and TDPA on wave variables, with
jitter and loss emulated in both directions (orchestrator.deploy.show). Three runs of
``--seconds`` (30 s each by default: not in the test suite; tests/test_deploy_lockstep.py runs
the same path for 0.3 s in lock-step).

Usage::

    python benchmarks/deploy_show.py [--seconds 30] [--jitter 0.002] [--loss 0.02] [--out out/deploy_show]

The figures and this command are in docs/deploy.md ("The show").
"""

from __future__ import annotations

import argparse
import json

from orchestrator.deploy.show import DESIGNS, show


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--jitter", type=float, default=0.002, help="s, uniform, each way")
    parser.add_argument("--loss", type=float, default=0.02, help="probability, each way")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime")
    parser.add_argument("--design", choices=DESIGNS, action="append")
    parser.add_argument("--out", default="out/deploy_show")
    args = parser.parse_args()
    figures = show(args.out, seconds=args.seconds, mode=args.mode, jitter=args.jitter,
                   loss=args.loss, seed=args.seed, names=args.design or DESIGNS, log=print)
    for name, f in figures.items():
        print(f"\n{name}: {f['design']}")
        print(f"  {f['status']}, {f['points']} points; sampled-loop rho = {f['rho']}")
        print(f"  peak force on the eye {f['peak_force_N']:.4g} N; channel energy min "
              f"{f['channel_min_J']:.4g} J, final {f['channel_final_J']:.4g} J")
        for side, link in f["link"].items():
            print(f"  {side}: delay mean {link['delay_mean'] * 1e3:.3f} ms, max "
                  f"{link['delay_max'] * 1e3:.3f} ms; lost {link['lost']:g}, stale {link['stale']:g}; "
                  f"rtt min {link['rtt'] * 1e6:.1f} us, offset {link['offset'] * 1e6:.2f} us; "
                  f"lateness max {f['lateness_max_s'][side]}, overruns {f['overruns'][side]}")
    with open(f"{args.out}/figures.json", "w") as stream:
        json.dump(figures, stream, indent=2)


if __name__ == "__main__":
    main()
