"""Broadband level: RMS within a frequency band, from the FFT of the whole record (Parseval).

With X_k the DFT of the n samples (rectangular window, no detrending), the one-sided power of bin k is

    p_k = c_k |X_k|² / n²,   c_k = 1 at DC and (n even) at fs/2, else 2,

so that Σ_k p_k = mean(x²) exactly.  The band RMS is sqrt(Σ p_k) over the bins with low <= k fs / n <= high
(edges inclusive, to 1e-9 of a bin against round-off).  Without a band the whole record counts, DC included,
i.e. the plain RMS of x; a band always starts above 0 Hz and so excludes DC.  A tone that does not complete
a whole number of periods in the record leaks into neighbouring bins (the rectangular window's sidelobes):
keep band edges away from strong tones, or use :mod:`mslms.metrics.tones` for the tones themselves.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.validation import check_array, check_float
from .tones import as_channels, ratio_db, same_channels


def _check_band(band_hz: Any, fs_hz: float) -> tuple[float, float] | None:
    if band_hz is None:
        return None
    band = check_array("band_hz", band_hz)
    if band.shape != (2,) or not (0.0 < band[0] < band[1] <= fs_hz / 2.0):
        shown = tuple(float(b) for b in band.ravel()) if band.size <= 4 else f"shape {band.shape}"
        raise ValueError(f"band_hz must be (low, high) with 0 < low < high <= fs_hz/2 = {fs_hz / 2.0:g}, got {shown}")
    return float(band[0]), float(band[1])


def _band_mean_square(xs: np.ndarray, fs_hz: float, band: tuple[float, float] | None) -> np.ndarray:
    n = xs.shape[0]
    if band is None:
        return np.mean(xs * xs, axis=0)
    spec = np.fft.rfft(xs, axis=0)
    p = (spec.real**2 + spec.imag**2) / float(n) ** 2
    p[1 : (n + 1) // 2] *= 2.0  # every bin but DC and (n even) Nyquist has a negative-frequency twin
    f = np.arange(p.shape[0]) * (fs_hz / n)
    eps = 1e-9 * fs_hz / n
    mask = (f >= band[0] - eps) & (f <= band[1] + eps)
    return p[mask].sum(axis=0)


def band_rms(x: Any, fs_hz: float, band_hz: Any = None) -> np.ndarray:
    """RMS of a record within a frequency band.

    Parameters
    ----------
    x : array_like, shape (n,) or (n, L)
        Record, one column per sensor; (n,) is one sensor.
    fs_hz : float
        Sampling rate, Hz, > 0.
    band_hz : (float, float), optional
        Band (low, high) in Hz, 0 < low < high <= fs_hz/2, edges inclusive.  None: the whole record
        (DC included).

    Returns
    -------
    rms : ndarray, shape (L,)
        Units of x.  Squares add over disjoint bands (Parseval).
    """
    xs = as_channels("x", x, min_samples=2)
    fs_hz = check_float("fs_hz", fs_hz, 0.0, low_open=True)
    return np.sqrt(_band_mean_square(xs, fs_hz, _check_band(band_hz, fs_hz)))


def broadband_attenuation_db(
    x_off: Any, x_on: Any, fs_hz: float, band_hz: Any = None, floor_rel: float = 1e-12
) -> np.ndarray:
    """Band-RMS attenuation 20 log10(rms_off / rms_on) in dB (positive = control reduced the level).

    Parameters
    ----------
    x_off, x_on : array_like, shape (n_off,) or (n_off, L), and (n_on,) or (n_on, L)
        Records with control off and on (lengths may differ; the same sensors in the same order).
    fs_hz : float
        Sampling rate, Hz, > 0.
    band_hz : (float, float), optional
        Band as in :func:`band_rms`.
    floor_rel : float
        Both levels are floored at ``floor_rel`` times the larger one, in (0, 1), so the result is finite
        (at most 20 log10(1/floor_rel) = 240 dB by default; 0 dB when both are zero).

    Returns
    -------
    attenuation_db : ndarray, shape (L,)
    """
    off = as_channels("x_off", x_off, min_samples=2)
    on = as_channels("x_on", x_on, min_samples=2)
    same_channels("x_on", on, "x_off", off)
    fs_hz = check_float("fs_hz", fs_hz, 0.0, low_open=True)
    floor_rel = check_float("floor_rel", floor_rel, 0.0, 1.0, low_open=True, high_open=True)
    band = _check_band(band_hz, fs_hz)
    rms_off = np.sqrt(_band_mean_square(off, fs_hz, band))
    rms_on = np.sqrt(_band_mean_square(on, fs_hz, band))
    return ratio_db(rms_off, rms_on, floor_rel)
