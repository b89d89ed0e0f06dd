"""Issue 18's show: the eye loop split over loopback, one design after another.

:func:`show` runs ``configs/eye_surgery.toml`` split at its channel (:mod:`.split`) and both
halves against each other (:mod:`.pair`) for three designs: the paper's eq. (4) optimum and the
most transparent sampled-certified design (both from :func:`orchestrator.showcase.designs`,
the designs of ``telecosim demo``), and TDPA on wave variables
(``configs/variants/eye_tdpa_wave.toml``). In real time the channel's delay, jitter and loss are
the links' emulation; in lock-step (no jitter, no loss) it is the short path the test suite
runs. For each design it reports what docs/deploy.md ("The show") records: whether both halves
ran to the end, the peak force on the eye, the channel energy (its minimum: never negative
where TDPA is on), each end's measured delay and losses, and the real-time lateness.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..paths import CONFIGS_DIR
from ..system import load_system
from .pair import run_pair
from .split import Network, split, write_halves

EYE = CONFIGS_DIR / "eye_surgery.toml"
TDPA = CONFIGS_DIR / "variants" / "eye_tdpa_wave.toml"
DESIGNS = ("eq4", "certified", "tdpa")


def design_runs() -> dict:
    """``{name: (config, overrides, label, rho)}`` of the three designs (``rho``: the sampled
    loop's spectral radius at the config's delay, None for TDPA: not a linear loop)."""
    from ..showcase import designs

    found = {d.role: d for d in designs(EYE)[0]}
    certified = found.get("best") or found["certified"]
    paper = found["paper"]
    return {"eq4": (EYE, paper.overrides, paper.label, paper.rho),
            "certified": (EYE, certified.overrides, certified.label,
                          certified.rho),
            "tdpa": (TDPA, [], "TDPA on standard wave variables, b = 10 N s/m", None)}


def show(out, *, seconds: float = 30.0, mode: str = "realtime", jitter: float = 0.002,
         loss: float = 0.02, seed: int = 1, names=DESIGNS, network: Network = Network(),
         log=None) -> dict:
    """Run the designs ``names`` split over loopback; return ``{name: figures}``.

    Parameters
    ----------
    out : str or Path
        ``OUT/<design>/`` gets the halves (``split/``) and the joined record.
    seconds : float
        The simulated (and in real time, wall-clock) length of each run.
    mode : {"realtime", "lockstep"}
        The links' mode; real time paces both halves (``--realtime``).
    jitter, loss : float
        Real time: the jitter (s) and loss probability emulated in each direction.
    seed : int
        The emulation's seed.
    names : iterable of str
        Which of :data:`DESIGNS` to run.
    network : Network
        The loopback ports of the two ends.
    """
    log = log or (lambda line: None)
    runs = design_runs()
    figures = {}
    for name in names:
        config, overrides, label, rho = runs[name]
        overrides = list(overrides) + [f"simulation.stop={seconds!r}",
                                       f"components.channel.seed={seed}"]
        if mode == "realtime":
            overrides += [f"components.channel.{k}={v!r}" for k, v in
                          (("jitter1", jitter), ("jitter2", jitter), ("loss1", loss), ("loss2", loss))]
        system = load_system(config, overrides)
        directory = Path(out) / name
        write_halves(split(system, mode=mode, network=network), directory / "split", force=True)
        log(f"{name}: {label}")
        summary = run_pair(directory / "split", directory, realtime=mode == "realtime",
                           force=True, log=log)
        figures[name] = _figures(directory, summary, label, rho)
    return figures


def _figures(directory: Path, summary: dict, label: str, rho) -> dict:
    from ..results import read

    frame = read(directory)
    force = frame["environment.f_e"].to_numpy()
    channel = summary["energy_J"].get("channel") or {}
    halves = summary["halves"]
    late = {side: (h["realtime"] or {}) for side, h in halves.items()}
    return {"design": label, "rho": rho, "status": summary["status"], "failed": summary["failed"],
            "points": summary["rows"],
            "peak_force_N": float(np.nanmax(np.abs(force))) if len(force) else math.nan,
            "channel_min_J": channel.get("min"), "channel_final_J": channel.get("final"),
            "channel_passive": summary["channel_passive"],
            "link": {side: h["link"] for side, h in halves.items()},
            "lateness_max_s": {side: r.get("lateness_max") for side, r in late.items()},
            "overruns": {side: r.get("overruns") for side, r in late.items()}}
