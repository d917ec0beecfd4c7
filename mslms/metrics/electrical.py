"""Electrical effort of piezo stacks: current, reactive power and the time at the amplifier's limits.

A stack is a capacitive load: its current is i = C dv/dt of the voltage across it, and the power the
amplifier has to supply is reactive.  Per stack over a window:

* ``current_rms_a``, ``current_peak_a``: rms and largest |i| at the physics rate, A;
* ``stack_v_rms``: rms of the stack's voltage, V (sampled at the control rate);
* ``reactive_power_va``: V_rms I_rms, VA (the apparent power, which for a capacitor is all reactive: what an
  amplifier is sized by, with the peak current);
* ``limited_fraction``: physics steps the amplifier spent at its current or slew limit (None: no limit).

With a stack model (:mod:`mslms.piezo.stack`) the closed loop records these per tick (:func:`from_record`).
Without one the amplifier is ideal and the drive reaches the stack through the amplifier's first-order pole
only, so the current follows from the commanded drive, held over each tick (:func:`from_drive`; an actuator
fault's change of the drive is not in it).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.signal import lfilter

from ..core.arrays import row_blocks


def _summary(i2_sum, i_peak, v2_sum, n_steps, n_ticks, limited) -> dict[str, Any]:
    i_rms = np.sqrt(i2_sum / n_steps)
    v_rms = np.sqrt(v2_sum / n_ticks)
    q = v_rms * i_rms
    return {
        "current_rms_a": i_rms,
        "current_peak_a": i_peak,
        "stack_v_rms": v_rms,
        "reactive_power_va": q,
        "reactive_power_total_va": float(np.sum(q)),
        "limited_fraction": limited,
    }


def from_record(stack, n_act: int, start: int, limited: bool) -> dict[str, Any]:
    """The electrical effort from the loop's stack record, ticks ``start`` onwards.

    Parameters
    ----------
    stack : ndarray or DiskArray, shape (n, M N_REC)
        The record (:data:`mslms.piezo.stack.REC_NAMES` per stack).
    n_act : int
        Stacks M.
    start : int
        First tick of the window.
    limited : bool
        The amplifier has limits (else ``limited_fraction`` is None).
    """
    from ..piezo.stack import N_REC, R_I2, R_IPEAK, R_LIMITED, R_VSTACK

    i2, peak, v2, lim = np.zeros(n_act), np.zeros(n_act), np.zeros(n_act), np.zeros(n_act)
    n = 0
    for _, block in row_blocks(stack, start):
        b = np.asarray(block).reshape(-1, n_act, N_REC)
        i2 += np.sum(b[:, :, R_I2], axis=0)
        peak = np.maximum(peak, np.max(b[:, :, R_IPEAK], axis=0))
        v2 += np.sum(b[:, :, R_VSTACK] ** 2, axis=0)
        lim += np.sum(b[:, :, R_LIMITED], axis=0)
        n += b.shape[0]
    n = max(n, 1)
    return _summary(i2, peak, v2, n, n, lim / n if limited else None)


def from_drive(drive, divider: int, dt: float, poles_s, ranges_v, capacitance_f: float, start: int) -> dict[str, Any]:
    """The electrical effort of an ideal amplifier from the commanded drive, ticks ``start`` onwards.

    Parameters
    ----------
    drive : ndarray or DiskArray, shape (n, M)
        The drive of each tick, V, held over its ``divider`` physics steps of ``dt`` s.
    poles_s : array_like, shape (M,)
        The amplifiers' first-order time constants, s (0: none, the stack voltage steps with the drive).
    ranges_v : array_like, shape (M, 2)
        The drive's range (the amplifier clips to it).
    capacitance_f : float
        Each stack's capacitance, F.
    start : int
        First tick of the window (the pole's state is run from tick 0).
    """
    from ..piezo.stack import pole_coefficients  # the stack model's own discretisation of the pole

    rng = np.asarray(ranges_v, float)
    a = pole_coefficients(poles_s, dt)
    m = a.size
    zi = np.zeros((1, m))  # the stack voltages before the first physics step (at rest)
    last = np.zeros(m)
    i2, peak, v2 = np.zeros(m), np.zeros(m), np.zeros(m)
    n_ticks = 0
    for k0, block in row_blocks(drive):
        u = np.clip(np.asarray(block, float), rng[:, 0], rng[:, 1])
        up = np.repeat(u, divider, axis=0)  # the physics steps of each tick
        vs = np.empty_like(up)
        for j in range(m):
            vs[:, j], zi[:, j] = lfilter([a[j]], [1.0, a[j] - 1.0], up[:, j], zi=zi[:, j])
        cur = np.diff(np.vstack([last[None, :], vs]), axis=0) * (capacitance_f / dt)
        last = vs[-1].copy()
        keep = max(0, start - k0)
        if keep >= u.shape[0]:
            continue
        cur, ends = cur[keep * divider :], vs[divider - 1 :: divider][keep:]
        i2 += np.sum(cur * cur, axis=0)
        peak = np.maximum(peak, np.max(np.abs(cur), axis=0))
        v2 += np.sum(ends * ends, axis=0)
        n_ticks += ends.shape[0]
    n_ticks = max(n_ticks, 1)
    return _summary(i2, peak, v2, n_ticks * divider, n_ticks, None)
