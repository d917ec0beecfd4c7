"""Convergence time of an error record after control is switched on.

Definition
----------
1. Running RMS: the RMS over a sliding window of W = round(smooth_s fs) samples, using only samples at or
   after the switch-on (k >= ceil(t_on fs)); each value is stamped at its window's centre,
   t = (a + (W - 1)/2) / fs for the window starting at sample a.
2. Final level F: the RMS over the last round(final_window_s fs) samples of the record, per channel.
3. A channel has converged at the first window from which every later running RMS lies within ``tol_db``
   of F, i.e. in [F 10^(-tol/20), F 10^(tol/20)].  The convergence time is that window's centre time minus
   t_on_s (a duration, s).  Since the first window starts at switch-on, the shortest possible time is about
   smooth_s / 2: the result is resolved to the smoothing window, not to a sample.
4. A channel never settles when windows lying wholly inside the final window still leave the band (the
   "final level" is then no steady level: a diverging or still-decaying record), and the record is too short
   when it holds fewer samples after switch-on than one smoothing window or the final window.  Either gives
   None; otherwise the result is the largest time over the channels.

Choose ``smooth_s`` to hold many periods of the slowest line in the error (the shaft rate when sidebands are
present), so that the running RMS of a steady multi-tone error is flat, and ``final_window_s`` long enough
to be steady but short against the record after switch-on.  The running sums are accumulated from the end
of the record backwards, so that the small final level is not lost to round-off against the large
transient at the start.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..core.arrays import BLOCK_ROWS, DiskArray
from ..core.validation import check_float
from .tones import as_channels


def _window_samples(seconds: float, fs_hz: float) -> int:
    return max(1, math.floor(seconds * fs_hz + 0.5))


def _first_sample(t_on_s: float, fs_hz: float) -> int:
    return math.ceil(t_on_s * fs_hz - 1e-9)


def _running_ms(es: np.ndarray, start: int, w: int) -> np.ndarray:
    """Mean square over windows [a, a + w) for a = start .. n - w; shape (n - w - start + 1, L)."""
    sq = es[start:] ** 2
    tail = np.zeros((sq.shape[0] + 1, sq.shape[1]))
    tail[:-1] = np.cumsum(sq[::-1], axis=0)[::-1]  # tail[i] = sum of sq[i:]
    ms = (tail[: sq.shape[0] - w + 1] - tail[w:]) / w
    return np.maximum(ms, 0.0)


def running_rms(e: Any, fs_hz: float, smooth_s: float, t_start_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Sliding-window RMS of a record from ``t_start_s`` on, stamped at the window centres.

    Parameters
    ----------
    e : array_like, shape (n,) or (n, L)
        Record, one column per sensor; (n,) is one sensor.
    fs_hz : float
        Sampling rate, Hz, > 0.
    smooth_s : float
        Window length, s, > 0 (rounded to whole samples, at least one).
    t_start_s : float
        Only samples at or after this time (s from the first sample, >= 0) enter a window.

    Returns
    -------
    t_s : ndarray, shape (nw,)
        Window centre times, s from the first sample of e (empty when no whole window fits).
    rms : ndarray, shape (nw, L)
        Running RMS, units of e.
    """
    es = as_channels("e", e)
    fs_hz = check_float("fs_hz", fs_hz, 0.0, low_open=True)
    smooth_s = check_float("smooth_s", smooth_s, 0.0, low_open=True)
    t_start_s = check_float("t_start_s", t_start_s, 0.0)
    w = _window_samples(smooth_s, fs_hz)
    start = _first_sample(t_start_s, fs_hz)
    n = es.shape[0]
    if n - start < w:
        return np.zeros(0), np.zeros((0, es.shape[1]))
    ms = _running_ms(es, start, w)
    t = (start + np.arange(ms.shape[0]) + (w - 1) / 2.0) / fs_hz
    return t, np.sqrt(ms)


def convergence_time_s(
    e: Any,
    fs_hz: float,
    t_on_s: float,
    tol_db: float = 1.0,
    smooth_s: float = 0.1,
    final_window_s: float = 1.0,
) -> float | None:
    """Time after switch-on from which the running RMS of the error stays within ``tol_db`` of its final level.

    Parameters
    ----------
    e : array_like, shape (n,) or (n, L)
        Error record, one column per sensor; (n,) is one sensor.
    fs_hz : float
        Sampling rate, Hz, > 0.
    t_on_s : float
        Control switch-on, s from the first sample of e, >= 0.
    tol_db : float
        Band half-width around the final level, dB, > 0.
    smooth_s : float
        Running-RMS window, s, > 0.
    final_window_s : float
        Length at the end of the record that defines the final level, s, > 0.

    Returns
    -------
    float or None
        Seconds after ``t_on_s`` (the largest over channels); None when a channel never settles or the
        record after switch-on is too short (see the module docstring).
    """
    es = e if isinstance(e, DiskArray) else as_channels("e", e)
    if es.ndim != 2:
        raise ValueError(f"e must have shape (n, channels), got shape {es.shape}")
    fs_hz = check_float("fs_hz", fs_hz, 0.0, low_open=True)
    t_on_s = check_float("t_on_s", t_on_s, 0.0)
    tol_db = check_float("tol_db", tol_db, 0.0, low_open=True)
    smooth_s = check_float("smooth_s", smooth_s, 0.0, low_open=True)
    final_window_s = check_float("final_window_s", final_window_s, 0.0, low_open=True)
    n = es.shape[0]
    w = _window_samples(smooth_s, fs_hz)
    nf = _window_samples(final_window_s, fs_hz)
    start = _first_sample(t_on_s, fs_hz)
    if n - start < max(w, nf):
        return None
    final = np.sqrt(np.mean(np.asarray(es[n - nf :]) ** 2, axis=0))
    band = 10.0 ** (tol_db / 20.0)
    last_bad = _last_windows_outside(es, start, w, final / band, final * band)
    n_windows = n - start - w + 1
    worst = 0.0
    for ch in range(es.shape[1]):
        first = int(last_bad[ch]) + 1
        a = start + first  # first sample of the first window from which it stays inside
        if first == n_windows or a > n - nf:  # never inside, or still leaving the band in the final window
            return None
        worst = max(worst, (a + (w - 1) / 2.0) / fs_hz - t_on_s)
    return worst


def _last_windows_outside(es, start: int, w: int, low: np.ndarray, high: np.ndarray, block: int = BLOCK_ROWS):
    """Per channel, the index (windows counted from ``start``) of the last running-RMS window outside
    [low, high], or -1.

    The same numbers as :func:`_running_ms` (the tail sums are accumulated from the end in the same order,
    carried from block to block), scanned backwards block by block: a long record, in memory or on disk, is
    never squared or summed whole.
    """
    n_sq = es.shape[0] - start
    L = es.shape[1]
    block = max(block, w + 1)  # a block's windows reach at most w rows into the next one
    last = np.full(L, -1, dtype=np.int64)
    open_ch = np.ones(L, dtype=bool)
    later = np.zeros((1, L))  # tail sums of the rows after the current block (tail[n_sq] = 0)
    for b1 in range(n_sq, 0, -block):
        b0 = max(0, b1 - block)
        sq = np.asarray(es[start + b0 : start + b1]) ** 2
        tail = np.cumsum(np.concatenate([later[:1], sq[::-1]]), axis=0)[1:][::-1]  # tail[b0 .. b1)
        both = np.concatenate([tail, later])  # tail sums b0 .. b1 + len(later)
        hi = min(b1, n_sq - w + 1)  # windows a in [b0, hi) are whole
        if hi > b0:
            ms = np.maximum((both[: hi - b0] - both[w : w + hi - b0]) / w, 0.0)
            r = np.sqrt(ms)
            outside = ~((r >= low) & (r <= high))
            for ch in np.flatnonzero(open_ch):
                bad = np.flatnonzero(outside[:, ch])
                if bad.size:
                    last[ch] = b0 + int(bad[-1])
                    open_ch[ch] = False
            if not open_ch.any():
                break
        later = both[: w + 1]
    return last
