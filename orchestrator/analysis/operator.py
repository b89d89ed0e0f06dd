"""The operator side seen by the left scattering block: human arm + HSI as one admittance.

With the intended motion as an external input (``x_d = 0`` for the loop analysis), the Human
component gives ``f_h = -(m_h s + B_h + K_h/s) xdot_m`` and the HSI ``m_d s xdot_m = f_h - f_m -
b_d xdot_m``, so ``xdot_m = -Y_m f_m`` with

    Y_m(s) = 1 / ((m_d + m_h) s + (b_d + B_h) + K_h / s) = s / ((m_d + m_h) s^2 + (b_d + B_h) s + K_h).

``Sigma_l : f_m -> xdot_m`` is ``-Y_m`` in the negative-feedback loop with ``Sigma_t``.
"""

from __future__ import annotations

import numpy as np

from ..spec import load_spec


def operator_admittance(human: dict | None = None, hsi: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(num, den)`` of ``Y_m`` from Human and HSI parameters (spec start values for missing ones)."""
    h = {**load_spec("Human").defaults(), **(human or {})}
    d = {**load_spec("HSI").defaults(), **(hsi or {})}
    mass = float(d["m_d"]) + float(h["m_h"])
    damping = float(d["b_d"]) + float(h["B_h"])
    stiffness = float(h["K_h"])
    den = np.trim_zeros(np.array([mass, damping, stiffness]), "f")
    return np.array([1.0, 0.0]), den
