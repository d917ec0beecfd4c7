"""Amplitudes of discrete tones (mesh harmonics, sidebands) by a single-bin DFT over whole periods.

For a record x[k], k = 0 .. n-1, sampled at fs, the complex amplitude (phasor) of the line f is the lock-in

    X(f) = (2/N) Σ_{k=n-N}^{n-1} x[k] exp(-j 2π f k / fs)

over the LAST N samples of the record (the steady part, after the transient).  Time is counted from the
first sample of x (t = k / fs), so for x = A cos(2π f t + φ) the phasor is X = A e^{jφ}.  The amplitude
|X| is in the peak units of x.  Valid lines are 0 < f < fs/2 (at 0 and fs/2 a real tone has no separate
positive-frequency image and 2|mean| is not its amplitude).

Window
------
The window length N is chosen so that it holds a whole number of periods, which makes the sum orthogonal
to the tone's own negative-frequency image and to other lines:

* ``fundamental_hz`` given (every line an integer multiple of it, e.g. the shaft rate, of which the mesh
  rate and its sidebands mesh ± shaft are all multiples): one shared window, the longest that holds an
  integer number m of fundamental periods, N = round(m fs / f0).  Every pair of lines is then orthogonal:
  a mesh tone does not leak into its sidebands, one fundamental apart, however different their amplitudes.
* otherwise each line gets its own window, the longest holding an integer number of ITS OWN periods.  That
  removes the line's own image but not the other lines: a line f' leaks into f with the Dirichlet kernel
  D(f' - f), up to about fs / (π N |f' - f|) of its amplitude (a large mesh tone swamps a small sideband
  next to it; the tests show it).

With ``fundamental_hz``, when some m with m fs / f0 an integer gives a window at least half as long as the
longest, the longest such exact window is used instead (see :func:`_whole_periods`).

Residual error
--------------
Otherwise N is rounded to the nearest sample, so when m fs / f0 is not an integer the window is off a whole number
of periods by at most half a sample.  With

    D(Δ) = |sin(π N Δ / fs)| / (N |sin(π Δ / fs)|)

the amplitude of line f then errs by at most  A_f D(2f) + Σ_{f' ≠ f} A_f' (D(f' - f) + D(f' + f)),  and half
a sample of mismatch bounds |sin(π N Δ / fs)| by π |Δ| / (2 fs).  For lines with f + f' <= fs/2 every D is at
most π / (4 N), so each amplitude is within (π / (2 N)) Σ_all A_f' of the truth (e.g. 1.6e-4 of the total
for N = 10 000), and exactly right (to round-off) when m fs / f0 is an integer.  Everything not on a line
(noise, unlisted tones) adds its own leakage, of order its amplitude / sqrt(N) for white noise.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..core.validation import check_array, check_float, check_int

#: a line counts as a multiple of ``fundamental_hz`` when f / f0 is this close (relative) to an integer
HARMONIC_RTOL = 1e-6


def as_channels(name: str, value: Any, min_samples: int = 1) -> np.ndarray:
    """Return a record as a float64 array (n, L): (n,) becomes one channel (n, 1).

    Raises ValueError naming ``name`` for another rank, fewer than ``min_samples`` samples, no channel, or
    a non-finite sample.
    """
    arr = check_array(name, value)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"{name} must have shape (n,) or (n, channels), got shape {arr.shape}")
    if arr.shape[0] < min_samples:
        raise ValueError(f"{name} must have at least {min_samples} samples, got shape {arr.shape}")
    if arr.shape[1] < 1:
        raise ValueError(f"{name} must have at least one channel, got shape {arr.shape}")
    return arr


def same_channels(name: str, arr: np.ndarray, ref_name: str, ref: np.ndarray) -> None:
    """Raise ValueError naming ``name`` unless ``arr`` has as many channels (columns) as ``ref``."""
    if arr.shape[1] != ref.shape[1]:
        raise ValueError(f"{name} must have as many channels as {ref_name} ({ref.shape[1]}), got shape {arr.shape}")


def ratio_db(a_off: np.ndarray, a_on: np.ndarray, floor_rel: float) -> np.ndarray:
    """20 log10(a_off / a_on) for non-negative levels, finite everywhere.

    Both levels are floored at ``floor_rel`` times the larger of the two, so the result lies within
    ±20 log10(1 / floor_rel) (±240 dB for 1e-12); two zero levels give 0 dB.
    """
    scale = np.maximum(a_off, a_on)
    t = floor_rel * scale
    with np.errstate(divide="ignore", invalid="ignore"):
        db = 20.0 * np.log10(np.maximum(a_off, t) / np.maximum(a_on, t))
    return np.where(scale > 0.0, db, 0.0)


def _check_freqs(freqs_hz: Any, fs_hz: float) -> np.ndarray:
    freqs = check_array("freqs_hz", freqs_hz)  # a scalar comes back as shape (1,)
    if freqs.ndim != 1 or freqs.size == 0:
        raise ValueError(f"freqs_hz must be a scalar or a non-empty 1-D array, got shape {freqs.shape}")
    bad = np.flatnonzero((freqs <= 0.0) | (freqs >= fs_hz / 2.0))
    if bad.size:
        raise ValueError(
            f"freqs_hz must lie in (0, fs_hz/2) = (0, {fs_hz / 2.0:g}), got {freqs[bad[0]]:g} at index {bad[0]}"
        )
    return freqs


#: a window of m periods counts as exact when m * period is this close to an integer number of samples
EXACT_TOL = 1e-9


def _whole_periods(n: int, period_samples: float, prefer_exact: bool = False) -> int:
    """Longest N <= n with N = round(m * period_samples) for an integer m >= 1 (0 if none).

    With ``prefer_exact``, a window of m periods that is an exact number of samples (m * period an integer,
    e.g. 6 revolutions of a 30 Hz shaft at 10 kHz = 2000 samples) is preferred to a longer one that is not
    (7 revolutions = 2333.3 -> 2333): the rounding leaks a strong mesh tone into weak sidebands by ~1/N of
    its amplitude, while the exact window is orthogonal to every line.  It is preferred when it is at least
    half as long.
    """
    m = math.floor((n + 0.5) / period_samples)
    while m >= 1 and math.floor(m * period_samples + 0.5) > n:
        m -= 1
    if m < 1:
        return 0
    for k in range(m, (m + 1) // 2 - 1, -1) if prefer_exact else ():
        x = k * period_samples
        if k >= 1 and abs(x - round(x)) <= EXACT_TOL * max(1.0, x):
            return round(x)
    return math.floor(m * period_samples + 0.5)


def _check_fundamental(fundamental_hz: Any, freqs: np.ndarray, fs_hz: float) -> float | None:
    if fundamental_hz is None:
        return None
    f0 = check_float("fundamental_hz", fundamental_hz, 0.0, fs_hz / 2.0, low_open=True, high_open=True)
    ratio = freqs / f0
    off = np.abs(ratio - np.round(ratio)) > HARMONIC_RTOL * np.maximum(1.0, ratio)
    if np.any(off):
        i = int(np.flatnonzero(off)[0])
        raise ValueError(
            f"freqs_hz must be integer multiples of fundamental_hz={f0:g}, got {freqs[i]:g} at index {i} "
            f"({ratio[i]:.6g} times it)"
        )
    return f0


def _window(n: int, freqs: np.ndarray, fs_hz: float, f0: float | None, record: str) -> np.ndarray:
    """Window lengths for validated inputs; ``record`` names the record in the too-short error."""
    if f0 is not None:
        w = _whole_periods(n, fs_hz / f0, prefer_exact=True)
        if w == 0:
            raise ValueError(
                f"{record} must hold at least one period of fundamental_hz={f0:g} ({fs_hz / f0:.6g} samples), "
                f"got {n} samples"
            )
        return np.full(freqs.size, w, dtype=np.int64)
    window = np.empty(freqs.size, dtype=np.int64)
    for i, f in enumerate(freqs):
        window[i] = _whole_periods(n, fs_hz / f)
        if window[i] == 0:
            raise ValueError(
                f"{record} must hold at least one period of freqs_hz[{i}]={f:g} ({fs_hz / f:.6g} samples), "
                f"got {n} samples"
            )
    return window


def _phasors(xs: np.ndarray, freqs: np.ndarray, fs_hz: float, f0: float | None, record: str):
    n = xs.shape[0]
    window = _window(n, freqs, fs_hz, f0, record)
    out = np.empty((freqs.size, xs.shape[1]), dtype=np.complex128)
    for i, (f, w) in enumerate(zip(freqs, window, strict=True)):
        k = np.arange(n - w, n, dtype=np.float64)
        carrier = np.exp(-2j * np.pi * (f / fs_hz) * k)
        out[i] = (2.0 / w) * (carrier @ xs[n - w :])
    return out, window


def tone_window(n: int, freqs_hz: Any, fs_hz: float, fundamental_hz: float | None = None) -> np.ndarray:
    """Window lengths the single-bin DFT uses: the last ``window[i]`` samples of the record.

    Parameters
    ----------
    n : int
        Samples in the record, >= 1.
    freqs_hz : float or array_like, shape (n_freq,)
        Lines, in (0, fs_hz/2), Hz.
    fs_hz : float
        Sampling rate, Hz, > 0.
    fundamental_hz : float, optional
        Common fundamental (Hz) of all lines (each must be an integer multiple of it, to a relative 1e-6).

    Returns
    -------
    window : ndarray of int, shape (n_freq,)
        Samples per line; all equal when ``fundamental_hz`` is given.  See the module docstring.
    """
    n = check_int("n", n, 1)
    fs_hz = check_float("fs_hz", fs_hz, 0.0, low_open=True)
    freqs = _check_freqs(freqs_hz, fs_hz)
    return _window(n, freqs, fs_hz, _check_fundamental(fundamental_hz, freqs, fs_hz), "x")


def tone_phasors(
    x: Any, freqs_hz: Any, fs_hz: float, fundamental_hz: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Complex amplitudes A e^{jφ} of the lines (single-bin DFT over whole periods).

    Parameters
    ----------
    x : array_like, shape (n,) or (n, L)
        Record, one column per sensor; (n,) is one sensor.
    freqs_hz : float or array_like, shape (n_freq,)
        Lines, in (0, fs_hz/2), Hz.
    fs_hz : float
        Sampling rate, Hz, > 0.
    fundamental_hz : float, optional
        Common fundamental (Hz) of all lines: one shared window of whole fundamental periods.

    Returns
    -------
    phasor : ndarray of complex, shape (n_freq, L)
        X such that x ≈ Re(X e^{j 2π f t}), t = k / fs from the first sample of x; peak units of x.
    window : ndarray of int, shape (n_freq,)
        Samples used per line (the last ``window[i]`` of the record).
    """
    xs = as_channels("x", x)
    fs_hz = check_float("fs_hz", fs_hz, 0.0, low_open=True)
    freqs = _check_freqs(freqs_hz, fs_hz)
    return _phasors(xs, freqs, fs_hz, _check_fundamental(fundamental_hz, freqs, fs_hz), "x")


def tone_amplitudes(
    x: Any, freqs_hz: Any, fs_hz: float, fundamental_hz: float | None = None, return_window: bool = False
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Peak amplitudes of the lines, 2 |mean(x e^{-jωt})| over a window of whole periods.

    Parameters
    ----------
    x : array_like, shape (n,) or (n, L)
        Record, one column per sensor; (n,) is one sensor.
    freqs_hz : float or array_like, shape (n_freq,)
        Lines, in (0, fs_hz/2), Hz.
    fs_hz : float
        Sampling rate, Hz, > 0.
    fundamental_hz : float, optional
        Common fundamental (Hz) of all lines; see the module docstring for why it matters.
    return_window : bool
        Also return the window lengths.

    Returns
    -------
    amplitude : ndarray, shape (n_freq, L)
        Peak amplitude per line and sensor, units of x.
    window : ndarray of int, shape (n_freq,)
        Only with ``return_window``: samples used per line (the last ones of the record).
    """
    phasor, window = tone_phasors(x, freqs_hz, fs_hz, fundamental_hz)
    amp = np.abs(phasor)
    return (amp, window) if return_window else amp


def tone_attenuation_db(
    x_off: Any,
    x_on: Any,
    freqs_hz: Any,
    fs_hz: float,
    fundamental_hz: float | None = None,
    floor_rel: float = 1e-12,
) -> np.ndarray:
    """Per-line attenuation 20 log10(A_off / A_on) in dB (positive = control reduced the line).

    Parameters
    ----------
    x_off, x_on : array_like, shape (n_off,) or (n_off, L), and (n_on,) or (n_on, L)
        Records with control off and on (lengths may differ; the same sensors in the same order).
    freqs_hz : float or array_like, shape (n_freq,)
        Lines, in (0, fs_hz/2), Hz.
    fs_hz : float
        Sampling rate, Hz, > 0.
    fundamental_hz : float, optional
        Common fundamental (Hz) of all lines.
    floor_rel : float
        Both amplitudes are floored at ``floor_rel`` times the larger one, in (0, 1): a line removed
        exactly gives +20 log10(1/floor_rel) (240 dB by default) instead of inf, a line absent from both
        records 0 dB.

    Returns
    -------
    attenuation_db : ndarray, shape (n_freq, L)
    """
    off = as_channels("x_off", x_off)
    on = as_channels("x_on", x_on)
    same_channels("x_on", on, "x_off", off)
    fs_hz = check_float("fs_hz", fs_hz, 0.0, low_open=True)
    floor_rel = check_float("floor_rel", floor_rel, 0.0, 1.0, low_open=True, high_open=True)
    freqs = _check_freqs(freqs_hz, fs_hz)
    f0 = _check_fundamental(fundamental_hz, freqs, fs_hz)
    a_off = np.abs(_phasors(off, freqs, fs_hz, f0, "x_off")[0])
    a_on = np.abs(_phasors(on, freqs, fs_hz, f0, "x_on")[0])
    return ratio_db(a_off, a_on, floor_rel)
