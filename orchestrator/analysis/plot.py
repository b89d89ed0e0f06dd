"""Plots of the design: the Bode plot of the displayed impedance ``Z_h`` against ``Z_e`` (every
family member), and the certified family's curve ``J*(c)``."""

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
    return _save(fig, path)


def plot_family_curve(path: Path, curve, delta_e: float, best=None, title: str = "", dense=None) -> Path:
    """PNG of the certified family's ``J*(c)`` over ``c / delta_e``: the search's grid
    (markers), ``dense`` (a finer :func:`~orchestrator.optimization.family.family_curve`, line) when
    given, the optimum marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = np.array([p.c for p in curve])
    J = np.array([p.J for p in curve])
    x = c / delta_e if delta_e > 0 else c
    fig, ax = plt.subplots(figsize=(6, 3.6))
    if dense:
        xd = np.array([p.c for p in dense]) / (delta_e if delta_e > 0 else 1.0)
        ax.plot(xd, [p.J for p in dense], "-", color="tab:blue", lw=1)
    ax.plot(x, J, "o" if dense else "o-", ms=3, color="tab:blue", label="J*(c)")
    ax.plot(x[[0]], J[[0]], "s", color="tab:green", label="c = 0 (wave variables)")
    ax.plot(x[[-1]], J[[-1]], "^", color="tab:red", label="c = delta_e (eq. 4, the paper)")
    if best is not None:
        ax.plot([best.c / delta_e if delta_e > 0 else best.c], [best.J], "*", ms=12, color="k",
                label=f"family optimum, J = {best.J:.6g}")
    ax.set_xlabel("c / delta_e" if delta_e > 0 else "c")
    ax.set_ylabel("J*(c)")
    ax.set_title(title or "certified family: J*(c)", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


def _save(fig, path, rect=None) -> Path:
    """Lay out (within ``rect`` when given), write ``fig`` as a PNG at ``path`` (its folder
    created) and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout(**({"rect": rect} if rect is not None else {}))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def finish_impedances(fig, ax_mag, ax_ph, w, Ze, label: str, title: str, path, bottom: float = 0.1) -> Path:
    """Finish Bode axes of displayed impedances: ``Z_e`` dashed (``label``), the axis labels,
    the grid, the title, the legend below the axes, and save (:func:`_save`)."""
    ax_mag.loglog(w, np.abs(Ze), "k--", lw=1.2, label=label)
    ax_ph.semilogx(w, np.degrees(np.angle(Ze)), "k--", lw=1.2)
    ax_mag.set_ylabel("|Z| (N s/m)")
    ax_ph.set_ylabel("phase (deg)")
    ax_ph.set_xlabel("w (rad/s)")
    ax_mag.set_title(title, fontsize=9)
    for ax in (ax_mag, ax_ph):
        ax.grid(True, which="both", alpha=0.3)
    # below the axes (a legend placed "best" searched every point: about 1 s per figure)
    fig.legend(*ax_mag.get_legend_handles_labels(), loc="lower center", ncol=2, fontsize=7)
    return _save(fig, path, rect=(0, bottom, 1, 1))
