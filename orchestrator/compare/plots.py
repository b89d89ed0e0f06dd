"""The comparison's figures: per loop, a Bode plot of what every design displays, ``Z_h`` of the
continuous model (eq. 7; ``Z_e e^{-sT}`` for direct force reflection), against the environment's
``Z_e`` (nominal), from the grid's low end to the step's Nyquist frequency."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..analysis.plot import finish_impedances
from .measures import peak_band

#: Frequencies per curve.
POINTS = 2000


def bode(path: Path, result) -> Path:
    """``bode_<loop>.png``: magnitude and phase of every design's ``Z_h`` and of ``Z_e``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    loop = result.loop
    lo, hi = peak_band(loop)
    w = np.logspace(np.log10(lo), np.log10(hi), POINTS)
    s = 1j * w
    Ze = loop.case.env.nominal().response(s)[0]
    fig, (ax_mag, ax_ph) = plt.subplots(2, 1, sharex=True, figsize=(8, 7.5))
    colors = plt.cm.tab10(np.arange(len(result.designs)) % 10)
    # designs that display the same Z_h (diagonal and symmetric, the family at c = 0 and the optimal
    # wave variables, TDPA idle and its wave variables) would hide each other: each later one thinner
    widths = np.linspace(3.2, 0.9, len(result.designs)) if len(result.designs) > 1 else [1.5]
    for design, color, width in zip(result.designs, colors, widths):
        Zh = design.applied.displayed(Ze, s, loop.case.T)
        style = ":" if design.switching else "-"
        label = f"{design.name}: {design.description}, J = {design.frequency['J']:.4g}"
        ax_mag.loglog(w, np.abs(Zh), style, color=color, lw=width, label=label)
        ax_ph.semilogx(w, np.degrees(np.angle(Zh)), style, color=color, lw=width)
    return finish_impedances(fig, ax_mag, ax_ph, w, Ze, "Z_e, the environment",
                             f"{result.name}: Z_h of every design against Z_e, T = {loop.case.T * 1e3:g} ms "
                             f"round trip (Nyquist of h = {loop.h * 1e3:g} ms at the right)", path, bottom=0.12)


def write(directory: Path, report) -> list:
    """One Bode plot per loop."""
    return [bode(Path(directory) / f"bode_{result.name}.png", result) for result in report.loops]
