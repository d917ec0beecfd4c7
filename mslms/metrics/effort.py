"""Control effort: RMS and peak drive voltage, and the fraction of samples at a drive limit.

Choices
-------
* ``rms_v`` is the largest per-actuator RMS (the strut whose amplifier works hardest), not a pooled RMS;
  the per-actuator values are returned too.  ``peak_v`` is the largest |v| over actuators and samples.
* Limits follow the controllers' convention: a scalar L means [-L, L] for every actuator, a pair
  (low, high) the same range for every actuator, and an (M, 2) array one (low, high) row per actuator.
* A sample is at a limit when v >= high - tol or v <= low + tol, tol = rel_tol (high - low); a drive
  clipped by the controller sits exactly on the limit, so any small tolerance catches it.
  ``saturated_fraction`` counts the samples where ANY actuator is at a limit (0 without limits).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.arrays import DiskArray, row_blocks
from ..core.validation import check_array, check_float
from .tones import as_channels


def _check_limits(limits_v: Any, m: int) -> np.ndarray | None:
    """Limits as an (M, 2) array of (low, high) rows, or None."""
    if limits_v is None:
        return None
    if np.ndim(limits_v) == 0:
        v = check_float(
            "limits_v", limits_v.item() if isinstance(limits_v, np.ndarray) else limits_v, 0.0, low_open=True
        )
        return np.tile([-v, v], (m, 1))
    lim = check_array("limits_v", limits_v)
    if lim.shape == (2,):
        lim = np.tile(lim, (m, 1))
    elif lim.shape != (m, 2):
        raise ValueError(f"limits_v must be a scalar, (low, high) or shape ({m}, 2), got shape {lim.shape}")
    bad = np.flatnonzero(lim[:, 0] >= lim[:, 1])
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"limits_v must have low < high, got ({lim[i, 0]:g}, {lim[i, 1]:g}) for actuator {i}")
    return lim


def effort(drive_v: Any, limits_v: Any = None, rel_tol: float = 1e-6) -> dict[str, Any]:
    """Control-effort summary of a drive record.

    Parameters
    ----------
    drive_v : array_like, shape (n,) or (n, M)
        Drive voltages, V, one column per actuator; (n,) is one actuator.
    limits_v : float, (float, float) or array_like (M, 2), optional
        Drive limits, V (see the module docstring); None: no saturation is counted.
    rel_tol : float
        Tolerance for "at a limit", as a fraction of the limit range, in [0, 1).

    Returns
    -------
    dict
        ``rms_v`` (float, V: max over actuators of the per-actuator RMS), ``peak_v`` (float, V: max |v|),
        ``saturated_fraction`` (float in [0, 1]: samples with any actuator at a limit),
        ``rms_v_per_actuator``, ``peak_v_per_actuator``, ``saturated_fraction_per_actuator`` (each (M,)).
    """
    if isinstance(drive_v, DiskArray):
        return _effort_blocks(drive_v, limits_v, rel_tol)
    v = as_channels("drive_v", drive_v)
    rel_tol = check_float("rel_tol", rel_tol, 0.0, 1.0, high_open=True)
    lim = _check_limits(limits_v, v.shape[1])
    rms = np.sqrt(np.mean(v * v, axis=0))
    peak = np.max(np.abs(v), axis=0)
    if lim is None:
        at = np.zeros(v.shape, dtype=bool)
    else:
        tol = rel_tol * (lim[:, 1] - lim[:, 0])
        at = (v >= lim[:, 1] - tol) | (v <= lim[:, 0] + tol)
    return {
        "rms_v": float(np.max(rms)),
        "peak_v": float(np.max(peak)),
        "saturated_fraction": float(np.mean(np.any(at, axis=1))),
        "rms_v_per_actuator": rms,
        "peak_v_per_actuator": peak,
        "saturated_fraction_per_actuator": np.mean(at, axis=0),
    }


def _effort_blocks(drive_v: DiskArray, limits_v: Any, rel_tol: float) -> dict[str, Any]:
    """:func:`effort` of a record on disk, accumulated block by block (sums in another order: equal to the
    in-memory result to rounding)."""
    if drive_v.ndim != 2 or drive_v.shape[0] < 1:
        raise ValueError(f"drive_v must have shape (n, actuators) with n >= 1, got shape {drive_v.shape}")
    rel_tol = check_float("rel_tol", rel_tol, 0.0, 1.0, high_open=True)
    n, m = drive_v.shape
    lim = _check_limits(limits_v, m)
    sumsq, peak = np.zeros(m), np.zeros(m)
    at_count, any_count = np.zeros(m), 0.0
    for _, v in row_blocks(drive_v):
        sumsq += np.sum(v * v, axis=0)
        peak = np.maximum(peak, np.max(np.abs(v), axis=0))
        if lim is not None:
            tol = rel_tol * (lim[:, 1] - lim[:, 0])
            at = (v >= lim[:, 1] - tol) | (v <= lim[:, 0] + tol)
            at_count += np.sum(at, axis=0)
            any_count += float(np.sum(np.any(at, axis=1)))
    rms = np.sqrt(sumsq / n)
    return {
        "rms_v": float(np.max(rms)),
        "peak_v": float(np.max(peak)),
        "saturated_fraction": any_count / n,
        "rms_v_per_actuator": rms,
        "peak_v_per_actuator": peak,
        "saturated_fraction_per_actuator": at_count / n,
    }
