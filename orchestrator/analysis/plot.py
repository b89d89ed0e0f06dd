"""Bode plot of the displayed impedance ``Z_h`` against ``Z_e`` (every family member)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .impedance import displayed_impedance


def bode(path: str | Path, M, env, T: float, w_lo: float, w_hi: float, title: str = "") -> Path:
    """Write a magnitude/phase PNG of ``Z_h`` (solid) and ``Z_e`` (dashed) on ``[w_lo, w_hi]`` rad/s."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w = np.logspace(np.log10(w_lo), np.log10(w_hi), 2000)
    s = 1j * w
    Ze = env.response(s)
    Zh = displayed_impedance(M, Ze, s, T)
    fig, (ax_mag, ax_ph) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    labels = [f"{env.family} = {v:.4g}" for v in env.values] if env.family else [""]
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(labels)))
    for i, (label, color) in enumerate(zip(labels, colors)):
        ax_mag.loglog(w, np.abs(Zh[i]), color=color, label=f"Z_h {label}".strip())
        ax_mag.loglog(w, np.abs(Ze[i]), "--", color=color, label=f"Z_e {label}".strip())
        ax_ph.semilogx(w, np.degrees(np.angle(Zh[i])), color=color)
        ax_ph.semilogx(w, np.degrees(np.angle(Ze[i])), "--", color=color)
    ax_mag.set_ylabel("|Z| (N s/m)")
    ax_ph.set_ylabel("phase (deg)")
    ax_ph.set_xlabel("w (rad/s)")
    ax_mag.set_title(title or f"displayed vs environment impedance, T = {T * 1e3:.3g} ms")
    ax_mag.legend(fontsize=7, ncol=2)
    for ax in (ax_mag, ax_ph):
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
