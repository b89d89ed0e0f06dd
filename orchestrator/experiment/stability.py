"""Stability of a design's loop, told honestly: eigenvalues first, a long run where they are
not enough.

- The sampled loop (:func:`orchestrator.analysis.sampled.sampled_loop`, the exact linear
  model of what the FMUs compute) gives the spectral radius ``rho`` with the drift
  eigenvalues at 1 set apart; the slowest mode grows or decays as ``e^{g t}``,
  ``g = ln(rho) / h``.
- A **long run** (default 60 s) cross-checks it for every design near the boundary
  (``|rho - 1| <= near``, default ``near = 1e-3``: the slowest mode's time constant is above
  1 s at 1 ms) and every unstable one (``rho > 1``): the free response after a kick (the hand
  holds still, ``hsi.v0 = 1`` m/s), whose growth rate is the slope of ``ln max |xdot_m|`` over
  windows of 0.5 s (:func:`growth_rate`), to compare with ``ln(rho) / h``.
- A loop the sampled model cannot represent (:class:`~orchestrator.analysis.sampled.NotLinear`)
  is judged by the long run alone, and the verdict says so.

A bounded record of the experiment (10 s) is never evidence of stability by itself: a mode with
``rho = 1.0004`` grows by only ``e^4`` in 10 s at 1 ms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..simulation import simulate

#: The kick of the long run: the hand holds still, the handle starts at 1 m/s (linear loop: the
#: size only keeps the response far above the loop solver's absolute tolerance, 1e-10).
KICK = ('components.human.profile="constant"', "components.hsi.v0=1.0",
        'record.signals=["hsi.xdot_m"]')
#: The growth fit's window (s: several periods of the loop's slow modes, 2 pi / 50 rad/s), the
#: share of the windows above the floor skipped (faster modes still present), and the floor below
#: which a window's peak is the loop solver's rounding, not the mode (relative to the first
#: window's, the kick's: the solver's tolerance is absolute for small signals).
WINDOW, SKIP, FLOOR = 0.5, 0.2, 1e-8
#: The long run's ``simulation.divergence_bound`` (at least; a config's own larger one stands):
#: it measures how fast a loop grows, so it runs on far beyond the default 1e12 of a run,
#: which a slowly growing mode reaches long before the 60 s are out (the direct design at
#: rho = 1.004 after 6 s); a run that reaches it stops there and is fitted up to there.
LONG_RUN_BOUND = 1e300
#: A long run alone calls a loop stable or unstable only when it decays or grows faster than this.
DECIDED = 0.01  # 1/s


@dataclass(frozen=True)
class LongRun:
    """The free response of a long run.

    Attributes
    ----------
    duration : float
        Simulated time (s): the whole run, or up to the divergence.
    growth : float or None
        Measured growth rate (1/s) of the envelope (None: too few windows above the floor).
    diverged_at : float or None
        Time the run stopped diverging (a signal beyond :data:`LONG_RUN_BOUND`, or not
        finite: orchestrator.plan, "Faults"), else None.
    starts, peaks : ndarray
        The envelope: start (s) and peak ``|xdot_m|`` (m/s) of every window.
    """

    duration: float
    growth: float | None
    diverged_at: float | None
    starts: np.ndarray
    peaks: np.ndarray

    def to_dict(self) -> dict:
        return {"duration_s": self.duration, "growth_per_s": self.growth,
                "diverged_at_s": self.diverged_at, "envelope": {"t": self.starts.tolist(),
                                                               "peak_xdot_m": self.peaks.tolist()}}


@dataclass(frozen=True, kw_only=True)
class Stability:
    """What is known about a design's stability (built by keyword: nine fields, several None).

    Attributes
    ----------
    stable : bool or None
        From the eigenvalues; without them from the long run (None: it neither grew nor
        decayed by more than :data:`DECIDED`).
    basis : str
        ``"eigenvalues"``, ``"eigenvalues and long run"`` or ``"long run (not modelled)"``.
    spectral_radius : float or None
        ``rho`` with the drift modes set apart.
    growth : float or None
        ``ln(rho) / h`` (1/s).
    drift_modes : list of dict
        The drift modes (positions each shifts), eigenvalue exactly 1.
    transient : float or None
        ``rho^(warmup / h)``: how far the slowest mode has decayed when the record starts.
    not_linear : str or None
        Why the sampled loop could not model the design.
    long_run : LongRun or None
    verdict : str
        One sentence.
    """

    stable: bool | None
    basis: str
    spectral_radius: float | None
    growth: float | None
    drift_modes: list
    transient: float | None
    not_linear: str | None
    long_run: LongRun | None
    verdict: str

    def to_dict(self) -> dict:
        return {"stable": self.stable, "basis": self.basis, "spectral_radius": self.spectral_radius,
                "growth_per_s": self.growth, "drift_modes": self.drift_modes,
                "transient_after_warmup": self.transient, "not_linear": self.not_linear,
                "long_run": self.long_run.to_dict() if self.long_run else None,
                "verdict": self.verdict}


def envelope(times, signal) -> tuple:
    """Start (s) and peak ``|signal|`` of each whole window of :data:`WINDOW` seconds."""
    x, t = np.abs(np.asarray(signal, dtype=float)), np.asarray(times, dtype=float)
    size = max(int(round(WINDOW / (t[1] - t[0]))), 1) if len(t) > 1 else 1
    count = len(x) // size
    return t[:size * count:size], x[:size * count].reshape(count, size).max(axis=1)


def growth_rate(starts, peaks) -> float | None:
    """Slope (1/s) of ``ln peak`` over the windows of an :func:`envelope`, by least squares.

    Only windows with a finite peak above :data:`FLOOR` times the first window's (below it is
    the loop solver's rounding, not the mode) count, and of those the first :data:`SKIP` are
    left out (faster modes still present). None when fewer than 3 windows remain.
    """
    if not len(peaks):
        return None
    valid = np.flatnonzero(np.isfinite(peaks) & (peaks > FLOOR * peaks[0]))
    keep = valid[int(SKIP * len(valid)):]
    if len(keep) < 3:
        return None
    return float(np.polyfit(starts[keep], np.log(peaks[keep]), 1)[0])


def long_run(system, settings: dict, engine: str) -> LongRun:
    """The kicked free response (:data:`KICK`) of the design's loop (a validated
    :class:`~orchestrator.system.System`) over ``settings["long_run"]`` seconds from the
    config's start."""
    stop = float(system.start) + settings["long_run"]
    bound = max(system.divergence_bound, LONG_RUN_BOUND)
    kicked = [*KICK, f"simulation.stop={stop!r}", f"simulation.divergence_bound={bound!r}"]
    result = simulate(system.doc, kicked, engine=engine, build=False, raise_errors=False, warn=False)
    times = result.times - result.times[0] if len(result.times) else result.times
    starts, peaks = envelope(times, result["hsi.xdot_m"])
    duration = float(times[-1]) if len(times) else 0.0
    return LongRun(duration, growth_rate(starts, peaks),
                   duration if result.error is not None else None, starts, peaks)


def _seen(run: LongRun | None) -> str:
    """What a long run showed, in words."""
    if run is None:
        return "no long run (long_run = 0)"
    text = f"a {run.duration:g} s long run's free response "
    if run.growth is None:
        text += "cannot be fitted (fewer than 3 windows above the floor)"
    else:
        text += f"{'grows' if run.growth > 0 else 'decays'} as e^({run.growth:+.4g} t)"
    return text + (f", diverging at t = {run.diverged_at:g} s (stopped)" if run.diverged_at is not None else "")


def assess(system, loop, why: str | None, settings: dict, engine: str = "auto") -> Stability:
    """The stability of a design's loop (module docstring).

    Parameters
    ----------
    system : System
        The design's loop, validated (the long run starts from its config).
    loop : SampledLoop or None
        Its sampled loop (:func:`~orchestrator.analysis.sampled.sampled_loop`), None when not
        linear.
    why : str or None
        Why there is no sampled loop (the :class:`~orchestrator.analysis.sampled.NotLinear` text).
    settings : dict
        ``[experiment]`` settings (``warmup``, ``long_run``, ``near``).
    engine : str
        The co-simulation engine of the long run.

    Returns
    -------
    Stability
    """
    if loop is None:
        run = long_run(system, settings, engine) if settings["long_run"] > 0 else None
        rate = run.growth if run else None
        stable = None if rate is None or abs(rate) < DECIDED else bool(rate < 0)
        word = {None: "no verdict from a long run", True: "stable by a long run alone (not proven)",
                False: "unstable by a long run (it grows)"}[stable]
        verdict = f"{word}; the sampled loop cannot model it ({why}): {_seen(run)}"
        return Stability(stable=stable, basis="long run (not modelled)", spectral_radius=None, growth=None,
                         drift_modes=[], transient=None, not_linear=why, long_run=run, verdict=verdict)
    rho = loop.spectral_radius()
    rate = math.log(rho) / loop.h
    near = abs(rho - 1.0) <= settings["near"]
    run = long_run(system, settings, engine) if (near or rho > 1.0) and settings["long_run"] > 0 else None
    stable = bool(rho < 1.0)
    verdict = (f"{'stable' if stable else 'unstable'}: spectral radius {rho:.6f} (drift modes set "
               f"apart), the slowest mode {'grows' if rate > 0 else 'decays'} as e^({rate:+.4g} t)")
    if near:
        verdict += f"; near the boundary (|rho - 1| <= {settings['near']:g})"
    if run is not None:
        verdict += f"; {_seen(run)}"
    transient = rho ** (settings["warmup"] / loop.h) if stable else None
    return Stability(stable=stable, basis="eigenvalues and long run" if run else "eigenvalues",
                     spectral_radius=rho, growth=rate, drift_modes=loop.drift_modes(), transient=transient,
                     not_linear=None, long_run=run, verdict=verdict)
