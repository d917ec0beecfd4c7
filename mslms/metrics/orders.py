"""Amplitudes of shaft orders in the shaft-angle domain (computed order tracking), and each line's floor.

A gearbox's lines are orders of a shaft: the mesh tone is the tooth count times the shaft angle θ, a
sideband one order beside it.  When the speed drifts or runs up, a line is not at one frequency over a
window, and a single-bin DFT at the window's mean frequency smears it.  In the angle domain it stays put:
x(θ) = Σ_o Re(X_o e^{j o θ}) + rest.

Phase
-----
θ is the shaft angle at each sample, rad, cumulative.  Two sources:

* the simulation's own shaft angle, which the testbed's tachometer references carry: a sine/cosine pair of
  order o is sin(o θ), cos(o θ), so θ = unwrap(atan2(sin, cos)) / o (:func:`angle_from_pair`, exact to
  round-off while o times the angle step per sample stays below π);
* what a real rig has, a once-per-revolution tachometer pulse: the times of its rising crossings, each one
  revolution after the last (:func:`pulse_times`, linear interpolation between the two samples around the
  crossing), and θ between them from a not-a-knot cubic spline through (t_i, 2π i)
  (:func:`angle_from_pulses`: exact for an angle quadratic in time, a linear run-up).  Before the first
  and after the last pulse the spline extrapolates; :func:`order_amplitudes` only uses the samples
  inside the pulses' span when given ``valid``.

Window and estimate
-------------------
The window is a whole number R of revolutions ending at the record's last sample: R is what the tone
metric's window (:func:`~mslms.metrics.tones.tone_window` at the mean speed, the shaft rate the fundamental)
holds, and the first sample is the one whose angle is nearest 2πR before the last one.  Over it every
listed order is fitted at once by least squares, x_k ≈ c + Σ_o (a_o cos(o θ_k) + b_o sin(o θ_k)), and
X_o = a_o - j b_o.  At constant speed over a window of whole periods the regressors are orthogonal, and the
fit is the single-bin DFT of :mod:`mslms.metrics.tones` (to round-off).  Under a drift or a run-up the
joint fit keeps the listed orders from leaking into one another however the angle is sampled; an order
whose amplitude changes across the window (a run-up through a resonance) gets its mean over the window.

Floor
-----
What is left after the fit (noise, unlisted lines, the listed lines' change over the window) sets the
smallest amplitude the window can show.  Its order spectrum is taken at the bins between the orders,
o ± j / R for j = 1 .. R/2 (not on any listed order), as the angle-domain sum
(1 / (π R)) Σ_k r_k e^{-j β θ_k} Δθ_k, and a line's floor is the rms of those bins' amplitudes around it.
"""

from __future__ import annotations

import numpy as np

from ..core.validation import check_array, check_float
from .tones import as_channels, tone_window


def angle_from_pair(sin_o, cos_o, order: float) -> np.ndarray:
    """The shaft angle (n,), rad, from a tachometer reference pair sin(o θ), cos(o θ) of order ``order``."""
    s = check_array("sin_o", sin_o)
    c = check_array("cos_o", cos_o, shape=s.shape)
    o = check_float("order", order, 0.0, low_open=True)
    return np.unwrap(np.arctan2(s, c)) / o


def pulse_times(signal, fs_hz: float, level: float = 0.0) -> np.ndarray:
    """Times (s, from the first sample) of the rising crossings of ``level`` by a tachometer signal (n,),
    each by linear interpolation between the two samples around it."""
    x = check_array("signal", signal)
    fs = check_float("fs_hz", fs_hz, 0.0, low_open=True)
    if x.ndim != 1:
        raise ValueError(f"signal must have shape (n,), got {x.shape}")
    below, above = x[:-1] < level, x[1:] >= level
    k = np.flatnonzero(below & above)
    frac = (level - x[k]) / (x[k + 1] - x[k])
    return (k + frac) / fs


def angle_from_pulses(times_s, n: int, fs_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """The shaft angle (n,), rad, at the samples k / fs from once-per-revolution pulse times (s), and a mask
    (n,) of the samples inside the pulses' span (where it interpolates)."""
    from scipy.interpolate import CubicSpline

    t = check_array("times_s", times_s)
    if t.ndim != 1 or t.size < 4 or not np.all(np.diff(t) > 0):
        raise ValueError(f"times_s must be at least 4 increasing pulse times, got {t.size}")
    ts = np.arange(n) / check_float("fs_hz", fs_hz, 0.0, low_open=True)
    theta = CubicSpline(t, 2.0 * np.pi * np.arange(t.size), bc_type="not-a-knot")(ts)
    return theta, (ts >= t[0]) & (ts <= t[-1])


def order_window(theta: np.ndarray, orders: np.ndarray, fs_hz: float) -> slice:
    """The samples of whole revolutions ending at the last one (see the module docstring)."""
    n = theta.shape[0]
    span = theta[-1] - theta[0]
    if not span > 0:
        raise ValueError("the shaft angle must increase over the record")
    f_mean = span / (2.0 * np.pi) * fs_hz / (n - 1)
    try:  # shaft orders share the shaft rate as their fundamental: one window of whole revolutions
        n_win = int(tone_window(n, orders * f_mean, fs_hz, fundamental_hz=f_mean)[0])
    except ValueError:  # an order that is not an integer: whole revolutions of the longest window
        n_win = int(np.max(tone_window(n, orders * f_mean, fs_hz)))
    revs = max(1, round(n_win * f_mean / fs_hz))
    start = int(np.argmin(np.abs(theta - (theta[-1] - 2.0 * np.pi * revs))))
    if theta[-1] - theta[start] < np.pi:
        raise ValueError("the record holds less than one shaft revolution")
    # the window ends one sample after the last: its first sample is one angle step past 2πR before it
    return slice(start + 1 if start + 1 < n else start, n)


def order_amplitudes(x, theta, orders, fs_hz: float, valid=None, with_floor: bool = True):
    """Amplitudes of shaft orders in the angle domain, and their floors.

    Parameters
    ----------
    x : array_like, shape (n,) or (n, L)
        The record (any units; amplitudes are peak, in those units).
    theta : array_like, shape (n,)
        Shaft angle at each sample, rad, increasing.
    orders : array_like, shape (K,)
        Shaft orders to measure (> 0).
    fs_hz : float
        Sample rate.
    valid : array_like of bool, shape (n,), optional
        Samples whose angle is known (:func:`angle_from_pulses`); the record is cut to their span first.
    with_floor : bool
        Also return each line's floor.

    Returns
    -------
    amplitudes : ndarray, shape (K, L)
    floors : ndarray, shape (K, L)
        Only with ``with_floor``: the rms amplitude of the residual's order bins around each line.
    """
    xs = as_channels("x", x, min_samples=8)
    th = check_array("theta", theta, shape=(xs.shape[0],))
    o = check_array("orders", orders)
    if o.ndim != 1 or o.size == 0 or not np.all(o > 0):
        raise ValueError(f"orders must be a non-empty list of positive shaft orders, got {o.tolist()}")
    fs = check_float("fs_hz", fs_hz, 0.0, low_open=True)
    if valid is not None:
        idx = np.flatnonzero(np.asarray(valid, bool))
        if idx.size < 8:
            raise ValueError("fewer than 8 samples have a known shaft angle")
        xs, th = xs[idx[0] : idx[-1] + 1], th[idx[0] : idx[-1] + 1]
    win = order_window(th, o, fs)
    xw, tw = xs[win], th[win]
    ph = np.outer(tw, o)
    basis = np.column_stack([np.ones(tw.size), np.cos(ph), np.sin(ph)])
    coef, *_ = np.linalg.lstsq(basis, xw, rcond=None)
    k = o.size
    amp = np.hypot(coef[1 : 1 + k], coef[1 + k :])
    if not with_floor:
        return amp
    resid = xw - basis @ coef
    revs = (tw[-1] - tw[0] + (tw[-1] - tw[-2])) / (2.0 * np.pi)
    step = 1.0 / max(1.0, round(revs))
    dth = np.gradient(tw)
    floors = np.empty_like(amp)
    js = np.arange(1, max(2, int(0.5 / step) + 1))  # the bins up to half an order either side of a line
    for i, oi in enumerate(o):
        beta = np.concatenate([oi - js * step, oi + js * step])
        beta = beta[(beta > 0) & np.all(np.abs(beta[:, None] - o[None, :]) > 0.5 * step, axis=1)]
        if beta.size == 0:
            floors[i] = np.nan
            continue
        e = np.exp(-1j * np.outer(beta, tw)) * dth[None, :]
        bins = np.abs(e @ resid) / (np.pi * revs)
        floors[i] = np.sqrt(np.mean(bins**2, axis=0))
    return amp, floors
