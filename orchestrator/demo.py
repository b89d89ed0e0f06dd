"""The verdict on one loop (``telecosim demo [CONFIG]``): what the hand feels against the environment.

For a system config as written and the designs :func:`orchestrator.showcase.designs` finds for it,
each design's displayed impedance ``Z_h`` against the environment's ``Z_e`` (nominal member):

- **eq. (7)** over the ``[grid]``'s band, and **co-simulated** (least-squares fit of
  ``scattering_l.f_m`` and ``hsi.xdot_m``, :func:`orchestrator.transparency.estimate_impedance`)
  at the human's multisine frequencies when the ``human`` plays one;
- the **static stiffness felt** ``K_h(0)`` (:func:`orchestrator.analysis.impedance.static_stiffness`)
  in % of the environment's ``K_e(0)``;
- ``J`` (eq. 14 on ``[grid]``, in ``(N s/m)^2 rad/s``, summed over the environment family) and
  two scales a person reads: ``sqrt(J / J_e)``, ``J_e`` the same sum of ``|Z_e|^2`` (the RMS
  error relative to the RMS of ``Z_e`` in ``J``'s own weighting: it ranks designs as ``J`` does),
  and the **RMS relative error** ``|Z_h - Z_e| / |Z_e|`` over :data:`BAND_POINTS` log-spaced
  frequencies of the band (every decade counts alike; nominal environment);
- stability: the sampled loop's spectral radius and the sampled certificate (the design's own).

:meth:`Verdict.bode` draws both on one Bode plot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .analysis.impedance import displayed_impedance, static_stiffness
from .analysis.plot import finish_impedances
from .case import load_case
from .showcase import Design, designs
from .simulation import build_shipped, simulate
from .system import show_warnings
from .transparency import estimate_impedance, multisine_frequencies

#: Log-spaced frequencies of the band the RMS relative error is taken over (and the plot drawn).
BAND_POINTS = 200
#: Frequencies of the table when the human plays no multisine (log-spaced over the band).
TABLE_POINTS = 5
#: The human's profiles whose frequencies are known (co-simulated ``Z_h`` is fitted at them).
MULTISINES = ("multisine", "multisine_grid")
#: What each role of :class:`orchestrator.showcase.Design` is called in the verdict.
NAMES = {"config": "the config's", "certified": "certified", "paper": "the paper's",
         "best": "most transparent"}


@dataclass
class Felt:
    """What one design makes the hand feel.

    Attributes
    ----------
    design : Design
    Zh : ndarray
        Eq. (7) at the verdict's table frequencies (nominal environment).
    Zh_cosim : ndarray or None
        Co-simulated at the same frequencies (None: the human plays no multisine, or the run failed).
    stiffness : float
        ``K_h(0)`` (N/m).
    rms : float
        RMS of ``|Z_h - Z_e| / |Z_e|`` over the band (eq. 7).
    run : Result or None
        The co-simulation (None without a multisine).
    """

    design: Design
    Zh: np.ndarray
    Zh_cosim: np.ndarray | None
    stiffness: float
    rms: float
    run: object | None

    @property
    def name(self) -> str:
        return NAMES[self.design.role]


@dataclass
class Verdict:
    """The verdict on a loop (module docstring).

    Attributes
    ----------
    system : System
        The config as written (with the overrides).
    env : Environment
        The nominal environment.
    members : int
        Members of the environment family ``J`` sums over.
    w : ndarray
        The table's frequencies (rad/s): the human's multisine, else log-spaced over the band.
    Ze : ndarray
        ``Z_e`` there.
    stiffness : float
        ``K_e(0)`` (N/m; 0 for an environment without a spring).
    J_e : float
        ``J`` of a hand that feels nothing: ``sum_m int |Z_e|^2 dw`` on ``[grid]``.
    band : tuple
        ``(lo, hi)`` (rad/s) of ``[grid]``.
    T : float
        Round-trip delay (s).
    settle : float or None
        Start of the co-simulated fit window (s), None without a multisine.
    felt : list of Felt
        The demo's designs (certified, the paper's, most transparent; those found), then the config's own.
    """

    system: object
    env: object
    members: int
    w: np.ndarray
    Ze: np.ndarray
    stiffness: float
    J_e: float
    band: tuple
    T: float
    settle: float | None
    felt: list

    @property
    def environment(self) -> str:
        """The nominal environment, in words."""
        params = ", ".join(f"{k} = {v:g}" for k, v in self.env.params.items())
        return f"{self.env.fmu} ({params})" + (" behind the PD slave" if self.env.teleoperator else "")

    def of(self, role: str) -> Felt | None:
        return next((f for f in self.felt if f.design.role == role), None)

    def recommended(self) -> Felt:
        """The design to run: the certified one, else the most transparent, else the config's
        (of those the config can take)."""
        return next(f for role in ("certified", "best", "config")
                    if (f := self.of(role)) is not None and not f.design.refused)

    def relative(self, felt: Felt) -> float:
        """``sqrt(J / J_e)``: 0 transparent, 1 as far off as feeling nothing."""
        return math.sqrt(felt.design.J / self.J_e)

    def share(self, felt: Felt) -> float | None:
        """``K_h(0) / K_e(0)``, None for an environment without a spring."""
        return felt.stiffness / self.stiffness if self.stiffness > 0 else None

    def bode(self, path, points: int = 2000) -> Path:
        """Magnitude and phase of every design's ``Z_h`` (eq. 7, lines; co-simulated, markers)
        and of ``Z_e`` over the band; written to ``path`` (PNG)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        w = np.logspace(np.log10(self.band[0]), np.log10(self.band[1]), points)
        s = 1j * w
        Ze = self.env.response(s)[0]
        fig, (ax_mag, ax_ph) = plt.subplots(2, 1, sharex=True, figsize=(8, 7))
        colors = plt.cm.tab10(np.arange(len(self.felt)) % 10)
        for felt, color in zip(self.felt, colors):
            Zh = displayed_impedance(felt.design.M, Ze, s, self.T)
            label = f"{felt.name}: J = {felt.design.J:.4g}, RMS rel.err {felt.rms:.3g}"
            ax_mag.loglog(w, np.abs(Zh), "-", color=color, lw=1.4, label=label)
            ax_ph.semilogx(w, np.degrees(np.angle(Zh)), "-", color=color, lw=1.4)
            if felt.Zh_cosim is not None:
                ax_mag.loglog(self.w, np.abs(felt.Zh_cosim), "o", color=color, mfc="none")
                ax_ph.semilogx(self.w, np.degrees(np.angle(felt.Zh_cosim)), "o", color=color, mfc="none")
        return finish_impedances(fig, ax_mag, ax_ph, w, Ze, f"Z_e: {self.environment}",
                                 f"Z_h (eq. 7: lines; co-simulated: circles) against Z_e, "
                                 f"T = {self.T * 1e3:g} ms round trip", path)


def _table_frequencies(system, band) -> tuple:
    """The human's multisine frequencies (and True), else log-spaced over the band (and False)."""
    human = system.components.get("human")
    if human is not None and human.builtin == "Human" and human.choice("profile") in MULTISINES:
        return np.array(multisine_frequencies(human), float), True
    return np.logspace(np.log10(band[0]), np.log10(band[1]), TABLE_POINTS), False


def _cosimulate(doc, design: Design, w, settle, engine):
    """The co-simulation of a design of the config ``doc`` and its ``Z_h`` at ``w`` (None when
    the run failed)."""
    run = simulate(doc, design.overrides, engine=engine, build=False, progress=False,
                   raise_errors=False, warn=False)
    if run.error is not None:
        return run, None
    return run, estimate_impedance(run.times, run["hsi.xdot_m"], run["scattering_l.f_m"], w, settle)


def verdict(config, overrides=(), engine: str = "auto", cosimulate: bool = True) -> Verdict:
    """The verdict on a system config (module docstring).

    Parameters
    ----------
    config : str or Path
    overrides : sequence of str
        ``DOTTED.PATH=VALUE`` (``--set``).
    engine : str
        The co-simulation engine.
    cosimulate : bool
        Co-simulate every design (when the human plays a multisine).

    Raises
    ------
    ConfigError
        A config the analysis cannot read (e.g. no scattering blocks).
    """
    found, prepared, system = designs(config, overrides)
    show_warnings(system.warnings)
    case = load_case(system)
    env = case.env.nominal()
    band = case.grid.band()
    w, multisine = _table_frequencies(system, band)
    if multisine and cosimulate:
        build_shipped(system)  # a fresh machine has none yet; the runs below do not build
    s = 1j * w
    Ze = env.response(s)[0]
    w_band = np.logspace(np.log10(band[0]), np.log10(band[1]), BAND_POINTS)
    Ze_band = env.response(1j * w_band)[0]
    settle = system.start + 0.5 * (system.stop - system.start) if multisine else None
    felt = []
    for design in found:
        Zh_band = displayed_impedance(design.M, Ze_band, 1j * w_band, case.T)
        rms = float(np.sqrt(np.mean(np.abs(Zh_band - Ze_band) ** 2 / np.abs(Ze_band) ** 2)))
        stiffness = static_stiffness(lambda s_, M=design.M: displayed_impedance(M, env.response(s_)[0], s_, case.T))
        run, cosim = (_cosimulate(system.doc, design, w, settle, engine)
                      if multisine and cosimulate and not design.refused else (None, None))
        felt.append(Felt(design, displayed_impedance(design.M, Ze, s, case.T), cosim, stiffness, rms, run))
    K_e = static_stiffness(lambda s_: env.response(s_)[0])
    J_e = float(np.sum(np.abs(prepared.Ze) ** 2 @ prepared.weights))
    return Verdict(system, env, case.env.size, w, Ze,
                   K_e if math.isfinite(K_e) and K_e > 1e-9 else 0.0, J_e, band, case.T, settle, felt)
