"""A sensor whose gain changed (a wrong sensitivity, a loose mount), found through its row of the path model.

An accelerometer that reads g times what it feels scales its row of the control path by g: every actuator's
response at that sensor, every tap, the shape unchanged.  Identified online, the model's row l is then
g S_l while the other rows stay.  A change of the plant moves the responses' shapes (the modes move), and
at more than one sensor; a stack's fault moves a column, every sensor's.  So a sensor is judged faulty when
its row, against the row of the last model it was judged on, is scaled by at least ``MIN_DB`` with its shape
kept (correlation at least ``MIN_SHAPE``) while every other row in service stays within ``OTHERS_DB`` of its
own: one sensor changed, not the structure.  With fewer than three sensors in service nothing is judged.
"""

from __future__ import annotations

import numpy as np

MIN_DB = 6.0  # a row scaled by at least this much (2x in amplitude)...
MIN_SHAPE = 0.9  # ...with its shape kept (correlation of the row with its reference)...
OTHERS_DB = 3.0  # ...while every other row in service stays within this of its reference


def row_gains(model_fir, reference_fir) -> tuple[np.ndarray, np.ndarray]:
    """Each sensor's row of ``model_fir`` against ``reference_fir``: its gain, dB, and its shape correlation.

    Parameters
    ----------
    model_fir, reference_fir : array_like, shape (L, M, n)
        Path FIRs (sensor, actuator, tap); no row of the reference may be zero.

    Returns
    -------
    gain_db : ndarray, shape (L,)
        20 log10(|Ŝ_l| / |S0_l|), Frobenius norms over actuators and taps (-inf for a zero row).
    shape : ndarray, shape (L,)
        <Ŝ_l, S0_l> / (|Ŝ_l| |S0_l|) (0 for a zero row).
    """
    s, s0 = np.asarray(model_fir, float), np.asarray(reference_fir, float)
    if s.shape != s0.shape or s.ndim != 3:
        raise ValueError(f"model and reference FIRs must have the same (L, M, n) shape, got {s.shape}, {s0.shape}")
    n0 = np.sqrt(np.sum(s0 * s0, axis=(1, 2)))
    if not np.all(n0 > 0):
        raise ValueError(f"the reference path has a zero row (sensor {int(np.argmin(n0))})")
    n = np.sqrt(np.sum(s * s, axis=(1, 2)))
    with np.errstate(divide="ignore", invalid="ignore"):
        gain_db = 20.0 * np.log10(n / n0)
        shape = np.where(n > 0, np.sum(s * s0, axis=(1, 2)) / (n * n0), 0.0)
    return gain_db, shape


def gain_fault(model_fir, reference_fir, in_service) -> tuple[int, float] | None:
    """(sensor, gain dB) of the one sensor whose gain changed (see the module docstring), or None.

    ``in_service`` (L,) bool: the sensors not isolated; only those are judged and compared."""
    ok = np.asarray(in_service, bool)
    if np.count_nonzero(ok) < 3:
        return None
    gain_db, shape = row_gains(model_fir, reference_fir)
    cand = [l for l in np.flatnonzero(ok) if abs(gain_db[l]) >= MIN_DB and shape[l] >= MIN_SHAPE]
    if len(cand) != 1:
        return None
    l = int(cand[0])
    others = [j for j in np.flatnonzero(ok) if j != l]
    if not all(abs(gain_db[j]) < OTHERS_DB for j in others):
        return None
    return l, float(gain_db[l])
