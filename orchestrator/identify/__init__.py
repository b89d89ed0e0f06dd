"""Identification of a displayed impedance from recorded signals (the paper's Section 6).

The pieces an experiment calls, in order (docs/reproduction.md, "Section 6: identification"):

- :func:`grid_multisine`: the Human FMU's ``multisine_grid`` excitation (its lines, amplitudes
  and phases), periodic over ``1/df``;
- :func:`frf`: ``Z = F_m / Xdot_m`` at the excited lines, by an FFT over exactly one period
  (:func:`etfe`: the same ratio over a whole record that is not periodic, an estimate);
- :func:`fit_ls3`: the low-frequency least squares ``f_m = K x + D xdot + M xddot + c``;
- :func:`fit_double_circuit`: the six parameters of the eye's double circuit (eq. 13, read as
  an impedance) by a nonlinear fit to the FRF, several seeded starts;
- :func:`fit_equation_error`: the same six parameters from the linear equation-error
  ("polynomial regression") fit ``N(jw) - Z D(jw) = 0``, mapped back by
  :func:`circuit_from_polynomials`;
- :func:`rendering_error`: per parameter, in %, against reference values (Table 3).

Modules: :mod:`.records` (the excitation, and the FRF and LS3 fit of its records),
:mod:`.circuit` (the double circuit and its fits to an FRF). Pure numpy/scipy: every input is
an array of samples at the step ``h`` or an FRF.
"""

from .circuit import (EYE, PARAMETERS, DoubleCircuitFit, circuit_from_polynomials, circuit_polynomials,
                      double_circuit, fit_double_circuit, fit_equation_error, fit_polynomials,
                      rendering_error)
from .records import LowFrequencyFit, etfe, fit_ls3, frf, grid_multisine, samples_per_period

__all__ = ["EYE", "PARAMETERS", "DoubleCircuitFit", "circuit_from_polynomials", "circuit_polynomials",
           "double_circuit", "fit_double_circuit", "fit_equation_error", "fit_polynomials",
           "rendering_error", "LowFrequencyFit", "etfe", "fit_ls3", "frf", "grid_multisine",
           "samples_per_period"]
