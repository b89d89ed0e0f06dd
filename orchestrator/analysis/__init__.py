"""Frequency-domain analysis of the teleoperation loop (paper Sections 2-5).

Modules: :mod:`.scattering` (``M = R B``, eq. 4, ``P_B``), :mod:`.impedance` (``Z_h``, eqs. 7/8),
:mod:`.environment` (``Z_e`` of the environment components), :mod:`.operator` (human + HSI),
:mod:`.dissipativity` (IF-OFP indices by LMI and sweep, stability test), :mod:`.cost` (``J`` on a
grid), :mod:`.disturbance` (``f_m / d``), :mod:`.blocks` (the linear discrete-time model of each
shipped component), :mod:`.sampled` (the co-simulated loop closed from them, and its
eigenvalues), :mod:`.plot` (Bode plot).
"""

from .cost import Grid, cost, poles_in_band, prepare
from .dissipativity import Indices, family_indices, ifofp_indices, ifofp_lmi, ifofp_sweep, stability_test
from .disturbance import disturbance_rejection, normalise
from .environment import Environment, make_environment
from .impedance import displayed_impedance, displayed_impedance_eq8
from .scattering import ScatteringError, scattering_matrix, supply_matrix, theta_roots, transformed_supply

__all__ = ["Grid", "cost", "poles_in_band", "prepare", "Indices", "family_indices", "ifofp_indices",
           "ifofp_lmi", "ifofp_sweep", "stability_test", "disturbance_rejection", "normalise",
           "Environment", "make_environment", "displayed_impedance", "displayed_impedance_eq8",
           "ScatteringError", "scattering_matrix", "supply_matrix", "theta_roots", "transformed_supply"]
