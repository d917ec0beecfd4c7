"""The shaft angle of a run and its lines measured in the shaft-angle domain (:mod:`mslms.metrics.orders`).

Every tone figure of the testbed (run summary, compare, plant-change tracks, sweeps, the 3D view) is taken
here: the record is fitted at the listed shaft orders over whole revolutions of the shaft angle, so a line
stays one line under speed drift and run-up.  The angle is the simulation's own, read back from the
tachometer references the controller sees (the lowest-order sine/cosine pair, exact to round-off), or the
recorded speed integrated when the record carries other references.  A line that is not a shaft order (an
accessory line at a fixed frequency) is measured in its own angle, 2π f t, at order 1.
"""

from __future__ import annotations

import numpy as np

from ..core.arrays import max_value
from ..metrics.orders import angle_from_pair, order_amplitudes
from ..metrics.tones import ratio_db
from ..signals.gearmesh import Tachometer
from .results import SimResult


def shaft_angle(r: SimResult) -> np.ndarray:
    """The simulation's shaft angle at each control sample (n,), rad: from the lowest-order sine/cosine pair
    of the tachometer references (exact: they are computed from it) when the record's reference columns are
    the scene's tachometer's, else the recorded speed integrated."""
    tach = Tachometer(r.scene.reference_orders, quadrature=r.scene.reference.quadrature)
    pairs = tach.pairs() if tuple(r.reference_labels) == tach.labels else []
    for order, i_sin, i_cos in sorted(pairs):
        if order * 2 * np.pi * max_value(r.shaft_hz) / r.control_hz < np.pi:  # unwrapped without ambiguity
            return angle_from_pair(r.reference[:, i_sin], r.reference[:, i_cos], order)
    return angle_from_speed(r.shaft_hz, r.control_hz)


def angle_from_speed(shaft_hz, fs_hz: float) -> np.ndarray:
    """The shaft angle (n,), rad, 0 at the first sample, from the speed at each sample (trapezoidal)."""
    f = np.asarray(shaft_hz, float)
    return np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]))]) * (2 * np.pi / fs_hz)


def line_angle(freq_hz: float, start: int, stop: int, fs_hz: float) -> np.ndarray:
    """The phase 2π f k / fs (rad) of a fixed-frequency line at the samples ``start .. stop - 1``."""
    return 2.0 * np.pi * freq_hz * (np.arange(start, stop) / fs_hz)


def order_domain(r: SimResult, orders: np.ndarray, off: slice, on: slice, theta=None):
    """Order-domain attenuation (K, L), dB, of the lines at shaft ``orders`` between the two windows, and the
    most each can show (K, L), dB: the control-off amplitude over the controlled window's floor.

    ``theta`` (n,), rad: the shaft angle, :func:`shaft_angle` of ``r`` when not given."""
    th = shaft_angle(r) if theta is None else theta
    a_off = order_amplitudes(r.error[off], th[off], orders, r.control_hz, with_floor=False)
    a_on, floor_on = order_amplitudes(r.error[on], th[on], orders, r.control_hz)
    return ratio_db(a_off, a_on, 1e-12), ratio_db(a_off, floor_on, 1e-12)


def fixed_line_domain(r: SimResult, freq_hz: float, off: slice, on: slice):
    """As :func:`order_domain` for one line at a fixed frequency (its own angle, order 1): (L,), (L,) dB."""
    n = r.error.shape[0]
    ph_off, ph_on = (line_angle(freq_hz, *w.indices(n)[:2], r.control_hz) for w in (off, on))
    one = np.ones(1)
    a_off = order_amplitudes(r.error[off], ph_off, one, r.control_hz, with_floor=False)
    a_on, floor_on = order_amplitudes(r.error[on], ph_on, one, r.control_hz)
    return ratio_db(a_off, a_on, 1e-12)[0], ratio_db(a_off, floor_on, 1e-12)[0]


def window_line_amplitudes(x, theta, orders, freqs_hz, fs_hz: float) -> np.ndarray:
    """Amplitudes (K, L) of K lines in one window of a record, for the views' attenuation plots.

    Parameters
    ----------
    x : ndarray, shape (n, L)
        The window of the record.
    theta : ndarray, shape (n,)
        The shaft angle over it, rad.
    orders : sequence of float or None, length K
        Each line's shaft order, or None for a line at a fixed frequency (measured in its own angle).
    freqs_hz : sequence of float, length K
        Each line's frequency, Hz (used for the fixed lines).
    fs_hz : float
        Sample rate.

    Raises ValueError when the window holds less than one revolution of the shaft (or of a fixed line)."""
    x = np.asarray(x, float)
    out = np.full((len(orders), x.shape[1]), np.nan)
    shaft = [i for i, o in enumerate(orders) if o is not None]
    if shaft:
        out[shaft] = order_amplitudes(x, theta, np.array([orders[i] for i in shaft]), fs_hz, with_floor=False)
    for i, o in enumerate(orders):
        if o is None:
            ph = line_angle(float(freqs_hz[i]), 0, x.shape[0], fs_hz)
            out[i] = order_amplitudes(x, ph, np.ones(1), fs_hz, with_floor=False)[0]
    return out
