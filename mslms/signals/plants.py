"""Linear plants used at signal level."""

from __future__ import annotations

import numpy as np

from ..core.validation import check_float


def second_order_plant(wn_hz: float, zeta: float, fs_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete unit-DC-gain second-order low-pass wn²/(s² + 2 zeta wn s + wn²).

    Tustin (bilinear) with the frequency prewarped at wn, so the resonance stays at ``wn_hz``.

    Returns
    -------
    b, a : ndarray
        Numerator and denominator in powers of z^-1 (``scipy.signal.lfilter`` convention).
    """
    wn_hz = check_float("wn_hz", wn_hz, 0.0, low_open=True)
    zeta = check_float("zeta", zeta, 0.0, low_open=True)
    fs_hz = check_float("fs_hz", fs_hz, 2.0 * wn_hz, low_open=True)
    wn = 2.0 * np.pi * wn_hz
    c = wn / np.tan(wn / (2.0 * fs_hz))  # prewarped Tustin: s = c (1 - z^-1) / (1 + z^-1)
    den = np.array([c * c + 2 * zeta * wn * c + wn * wn, 2 * (wn * wn - c * c), c * c - 2 * zeta * wn * c + wn * wn])
    num = wn * wn * np.array([1.0, 2.0, 1.0])
    return num / den[0], den / den[0]


def first_order_lag_delay(bandwidth_hz: float, delay_samples: int, fs_hz: float, gain: float = 1.0):
    """Discrete path z^-delay * gain (1 - p) / (1 - p z^-1), p = exp(-2 pi f_c / fs): an amplifier with
    bandwidth ``bandwidth_hz`` after ``delay_samples`` of computation/conversion delay.

    ``bandwidth_hz = inf`` means no amplifier (p = 0): the path is ``gain z^-delay``, and with
    ``delay_samples = 0`` a drive acts on the error of the same sample.

    Returns ``(b, a)`` in powers of z^-1; ``a = [1]`` when there is no amplifier.
    """
    if not bandwidth_hz > 0.0:  # also NaN; 0 Hz would be a path that passes nothing
        raise ValueError(f"bandwidth_hz must be > 0 (inf = no amplifier), got {bandwidth_hz!r}")
    if isinstance(delay_samples, bool) or not isinstance(delay_samples, (int, np.integer)) or delay_samples < 0:
        raise ValueError(f"delay_samples must be an integer >= 0, got {delay_samples!r}")
    p = float(np.exp(-2.0 * np.pi * bandwidth_hz / fs_hz))
    b = np.zeros(delay_samples + 1)
    b[delay_samples] = gain * (1.0 - p)
    return b, (np.array([1.0]) if p == 0.0 else np.array([1.0, -p]))
