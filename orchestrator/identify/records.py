"""The excitation of an identification and what its records give (the paper's Section 6).

:func:`grid_multisine` is the Human FMU's ``multisine_grid`` excitation (its lines, amplitudes
and phases, periodic over ``1/df``); :func:`frf` measures ``Z = F_m / Xdot_m`` at its lines by
an FFT over exactly one period (:func:`samples_per_period`), :func:`etfe` the same ratio over a
whole record that is not periodic (an estimate), and :func:`fit_ls3` the low-frequency least
squares ``f_m = K x + D xdot + M xddot + c``. Every input is an array of samples at the step
``h``; bad records are refused with what to change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Tolerance on "an integer": samples per period and line frequency times period.
_INTEGER_TOL = 1e-9

#: :func:`etfe` reports the bins whose velocity DFT exceeds this share of the largest.
_EXCITED = 1e-9


# ---------------------------------------------------------------------------- excitation

def grid_multisine(df: float, f_min: float, f_max: float, n_lines: int, rms: float):
    """Lines, amplitudes and phases of the Human FMU's ``multisine_grid`` profile.

    ``x_d(tau) - offset = sum_i a_i sin(2 pi f_i tau + phi_i)`` (``tau = t - t_start >= 0``),
    exactly what the FMU computes (docs/components.md, Human). The band's ends are rounded to
    the grid lines ``lo = round(f_min/df)``, ``hi = round(f_max/df)``; line ``i = 1..n`` is the
    log-spaced target ``lo (hi/lo)^((i-1)/(n-1))`` rounded to the nearest grid line, moved up
    to the line above its predecessor when it would repeat it, and down so that the ``n - i``
    lines above it still fit below ``hi``. Every line is a multiple of ``df``, so the signal
    is periodic with period ``1/df``. Equal amplitudes ``a = rms sqrt(2/n)`` give the RMS
    ``rms`` over a period; Schroeder phases ``phi_i = -pi i (i-1) / n``.

    Parameters
    ----------
    df : float
        Grid spacing (Hz), > 0.
    f_min, f_max : float
        Band (Hz), ``df/2 <= f_min <= f_max``.
    n_lines : int
        Number of lines, at most the number of grid lines in the band.
    rms : float
        RMS of the signal over a period (m), >= 0.

    Returns
    -------
    frequencies, amplitudes, phases : ndarray
        Line frequencies (Hz, increasing, distinct multiples of ``df``), amplitudes (m) and
        phases (rad).

    Raises
    ------
    ValueError
        For parameters the FMU refuses too (same conditions).

    Examples
    --------
    >>> f, a, phi = grid_multisine(0.1, 0.5, 20.0, 29, 0.002)
    >>> f[:4].round(12).tolist(), float(f[-1])
    ([0.5, 0.6, 0.7, 0.8], 20.0)
    """
    if not (df > 0 and f_min > 0 and f_max >= f_min and rms >= 0 and n_lines >= 1):
        raise ValueError(f"grid_multisine needs df > 0, 0 < f_min <= f_max, rms >= 0, n_lines >= 1; "
                         f"got df={df}, f_min={f_min}, f_max={f_max}, rms={rms}, n_lines={n_lines}")
    # math, not numpy: floor/exp/log as the FMU's libm computes them, so the lines are the same
    lo, hi = math.floor(f_min / df + 0.5), math.floor(f_max / df + 0.5)
    if lo < 1:
        raise ValueError(f"f_min = {f_min} Hz rounds to the grid line 0 Hz (df = {df} Hz): "
                         f"make f_min >= df/2")
    if hi - lo + 1 < n_lines:
        raise ValueError(f"the band {f_min}..{f_max} Hz holds only {hi - lo + 1} lines of the grid "
                         f"df = {df} Hz, fewer than n_lines = {n_lines}: widen the band, refine df "
                         f"or take fewer lines")
    lines, k = [], 0
    for i in range(1, n_lines + 1):
        s = (i - 1) / (n_lines - 1) if n_lines > 1 else 0.0
        target = math.floor(lo * math.exp(s * math.log(hi / lo)) + 0.5)
        k = min(max(target, k + 1 if i > 1 else lo), hi - (n_lines - i))
        lines.append(k * df)
    i = np.arange(1, n_lines + 1)
    phases = -np.pi * i * (i - 1) / n_lines
    amplitudes = np.full(n_lines, rms * math.sqrt(2.0 / n_lines))
    return np.array(lines), amplitudes, phases


# ---------------------------------------------------------------------------- record checks

def _check_step(h: float) -> None:
    if not (np.isfinite(h) and h > 0):
        raise ValueError(f"step h = {h} must be finite and > 0 (s)")


def _check_signals(h: float, **signals) -> int:
    """Common length of finite 1-D ``signals`` sampled at a step ``h > 0`` (else ValueError)."""
    _check_step(h)
    lengths = set()
    for name, values in signals.items():
        values = np.asarray(values)
        if values.ndim != 1:
            raise ValueError(f"{name} must be a 1-D array of samples, got shape {values.shape}")
        if not np.all(np.isfinite(values)):
            bad = int(np.flatnonzero(~np.isfinite(values))[0])
            raise ValueError(f"{name} holds NaN or inf (first at sample {bad}): the run diverged or "
                             f"the record is corrupt; identify only a finite record")
        lengths.add(values.size)
    if len(lengths) != 1:
        raise ValueError(f"the signals differ in length {sorted(lengths)}: pass samples of the same "
                         f"communication points")
    return lengths.pop()


def samples_per_period(period: float, h: float) -> int:
    """The number ``N = period / h`` of samples in one period, which must be an integer.

    With a non-integer ``N`` the sampled excitation does not repeat after any whole number of
    samples: a DFT over ``round(N)`` samples then cuts the lines between bins, their energy
    leaks into the neighbouring bins, and ``F / Xdot`` at a bin is biased (it mixes
    neighbouring lines). That is refused rather than corrected.

    Raises
    ------
    ValueError
        When ``period / h`` is not an integer (relative tolerance 1e-9), naming a step that fits.
    """
    if not (np.isfinite(period) and period > 0):
        raise ValueError(f"period = {period} must be finite and > 0 (s): pass 1/df of the excitation")
    _check_step(h)
    n = period / h
    if abs(n - round(n)) > _INTEGER_TOL * n or round(n) < 1:
        fit = period / max(round(n), 1)
        raise ValueError(f"period / h = {period} / {h} = {n:.12g} samples is not an integer: the FFT "
                         f"would leak between bins; choose a step that divides the period, e.g. "
                         f"h = {fit:.12g} s")
    return int(round(n))


def _excited_bins(frequencies, period: float, n: int) -> np.ndarray:
    """DFT bins ``f period`` of the lines (integers in ``1..n/2 - 1``, else ValueError)."""
    f = np.atleast_1d(np.asarray(frequencies, dtype=float))
    bins = f * period
    k = np.round(bins).astype(int)
    off = np.abs(bins - k) > _INTEGER_TOL * np.maximum(bins, 1.0)
    if np.any(off):
        bad = f[off][0]
        raise ValueError(f"line {bad} Hz lies between DFT bins (f * period = {bad * period:.9g}): it "
                         f"is not periodic over the record; put the lines on the grid k/period "
                         f"(profile multisine_grid)")
    if np.any((k < 1) | (2 * k >= n)):
        raise ValueError(f"lines must lie in (0, 1/(2h)) = (0, {n / (2 * period)}) Hz, below Nyquist; "
                         f"got {f.min()}..{f.max()} Hz: take a smaller step or lower lines")
    return k


# ---------------------------------------------------------------------------- FRF

def frf(velocity, force, h: float, frequencies, period: float) -> np.ndarray:
    """``Z(j 2 pi f) = F_m / Xdot_m`` at the excited lines, by an FFT over exactly one period.

    The record must hold a whole number ``p >= 1`` of periods (``N = period/h`` samples each,
    :func:`samples_per_period`). The ``p`` periods are averaged sample by sample (the same as
    the DFT of the whole record at the bins ``p k``), then one DFT of ``N`` samples gives
    the phasors at the bins ``k = f period``. For a linear loop in periodic steady state this
    is the loop's exact discrete-time FRF at those bins: no window, no leakage. A remaining
    transient is not detected here: discard a warm-up first.

    Parameters
    ----------
    velocity, force : array_like
        ``xdot_m`` and ``f_m`` at the communication points of the record (after the warm-up).
    h : float
        Communication step (s).
    frequencies : array_like
        Excited lines (Hz), each on the grid ``k / period`` and below Nyquist.
    period : float
        Period of the excitation (s), ``1/df``.

    Returns
    -------
    ndarray of complex
        ``Z`` at each line (N s/m).

    Raises
    ------
    ValueError
        For NaN/inf, unequal lengths, a non-integer number of samples per period, a record that
        is shorter than or not a whole number of periods, lines off the grid or above Nyquist;
        the message says what to change.
    """
    total = _check_signals(h, velocity=velocity, force=force)
    n = samples_per_period(period, h)
    if total < n:
        raise ValueError(f"the record of {total} samples is shorter than one period ({n} samples = "
                         f"{period} s): record at least one whole period")
    if total % n:
        raise ValueError(f"the record of {total} samples is not a whole number of periods of {n} "
                         f"samples: drop its first {total % n} samples (part of the warm-up)")
    k = _excited_bins(frequencies, period, n)

    def phasors(signal):
        one_period = np.asarray(signal, dtype=float).reshape(-1, n).mean(axis=0)
        return np.fft.rfft(one_period)[k]

    return phasors(force) / phasors(velocity)


def etfe(velocity, force, h: float, f_lo: float, f_hi: float):
    """``Z = F_m / Xdot_m`` at every DFT bin of the whole record in ``[f_lo, f_hi]`` (Hz): the
    empirical transfer function estimate, for a record that is not periodic (a chirp).

    One DFT of the whole record, no window. It equals the loop's FRF only when the response
    is contained in the record (at rest at both ends) or the record is periodic (then take
    :func:`frf`, exact at its lines). Otherwise the response to what came before the record,
    and what the record cuts off at its end, leak into every bin and bias the ratio:
    docs/reproduction.md ("Section 6: the experiment") gives the error for a log chirp.

    Parameters
    ----------
    velocity, force : array_like
        ``xdot_m`` and ``f_m`` at the communication points of the record.
    h : float
        Communication step (s).
    f_lo, f_hi : float
        Band (Hz), e.g. the chirp's sweep.

    Returns
    -------
    frequencies : ndarray
        The bins ``k / (N h)`` in the band (Hz) where the velocity is excited: its DFT above
        1e-9 of its largest (elsewhere the ratio would be one of rounding errors).
    Z : ndarray of complex
        ``F / Xdot`` there (N s/m).

    Raises
    ------
    ValueError
        For NaN/inf, unequal lengths, or a band holding no bin below Nyquist.
    """
    n = _check_signals(h, velocity=velocity, force=force)
    frequencies = np.fft.rfftfreq(n, h)
    V = np.fft.rfft(np.asarray(velocity, dtype=float))
    F = np.fft.rfft(np.asarray(force, dtype=float))
    band = (frequencies >= f_lo) & (frequencies <= f_hi) & (frequencies > 0)
    band &= np.abs(V) > _EXCITED * np.max(np.abs(V), initial=0.0)
    band &= np.arange(frequencies.size) < (n + 1) // 2  # below Nyquist
    if not np.any(band):
        raise ValueError(f"no DFT bin of the {n}-sample record (spacing {1 / (n * h):g} Hz) lies in "
                         f"{f_lo}..{f_hi} Hz below Nyquist: record longer or widen the band")
    return frequencies[band], F[band] / V[band]


# ---------------------------------------------------------------------------- LS3

@dataclass(frozen=True)
class LowFrequencyFit:
    """``f = K x + D xdot + M xddot + c`` fitted by least squares (:func:`fit_ls3`).

    Attributes
    ----------
    K, D, M, c : float
        Stiffness (N/m), damping (N s/m), mass (kg), offset (N).
    residual : float
        Relative RMS residual ``||f - f_fit|| / ||f - mean f||`` (0: the model explains the
        record; it measures how far the displayed impedance is from a mass-spring-damper).
    """

    K: float
    D: float
    M: float
    c: float
    residual: float


def fit_ls3(position, force, h: float) -> LowFrequencyFit:
    """The low-frequency least squares ``f_m = K x_m + D xdot + M xddot + c``.

    ``xdot`` and ``xddot`` are the central differences of ``x_m``,
    ``(x[n+1] - x[n-1]) / 2h`` and ``(x[n+1] - 2 x[n] + x[n-1]) / h^2``, on the interior
    samples (the first and last are dropped). They have no phase error; their gains are
    ``sin(wh)/(wh)`` and ``sinc^2(wh/2)``: low by ``(wh)^2/6`` and ``(wh)^2/12`` (0.26 % and
    0.13 % at 20 Hz, ``h = 1 ms``), which bounds the bias of ``D`` and ``M``. No low-pass is
    applied: the band is the excitation's. A linear loop under a periodic excitation responds
    at the excited lines only (0.5..20 Hz for the default ``multisine_grid``), so there is
    nothing out of band to remove in a noise-free co-simulation; a filter would only add its
    own gain and phase. To fit a sub-band, excite that sub-band.

    Parameters
    ----------
    position, force : array_like
        ``x_m`` (m) and ``f_m`` (N) at the communication points.
    h : float
        Communication step (s).

    Returns
    -------
    LowFrequencyFit

    Raises
    ------
    ValueError
        For NaN/inf, unequal lengths, or fewer than 6 samples (4 unknowns on the interior).
    """
    total = _check_signals(h, position=position, force=force)
    if total < 6:
        raise ValueError(f"the record of {total} samples is too short for 4 unknowns (K, D, M, c): "
                         f"pass at least 6 samples (a whole period in practice)")
    x = np.asarray(position, dtype=float)
    f = np.asarray(force, dtype=float)[1:-1]
    velocity = (x[2:] - x[:-2]) / (2.0 * h)
    acceleration = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / (h * h)
    basis = np.column_stack([x[1:-1], velocity, acceleration, np.ones_like(f)])
    (K, D, M, c), *_ = np.linalg.lstsq(basis, f, rcond=None)
    variation = np.linalg.norm(f - f.mean())
    residual = np.linalg.norm(f - basis @ [K, D, M, c]) / variation if variation > 0 else 0.0
    return LowFrequencyFit(float(K), float(D), float(M), float(c), float(residual))
