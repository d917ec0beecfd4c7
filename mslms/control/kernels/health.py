"""Sensor health screening and the watchdog."""

from __future__ import annotations

import numpy as np

from .codes import DIV_GROWTH, DIV_SENSORS, ISO_IMPLAUSIBLE, ISO_NONFINITE, ISO_STUCK
from .common import _inline, _jit
from .layout import (
    BIAS_RATIO,
    BIAS_SLOW,
    H_BIAS,
    H_BIASN,
    H_CHANGE,
    H_CLEAN,
    H_DC,
    H_FIRST,
    H_LAST,
    H_MS,
    H_NISO,
    H_REASON,
    H_REF,
    H_STATUS,
    H_STUCK,
    I_HLTH,
    I_K,
    I_NISO,
    I_NREF,
    I_NREFMAX,
    P_FASTC,
    P_GROWTH2,
    P_ISOLR,
    P_MSF,
    P_MSREF,
    P_RECOVN,
    P_STUCKN,
)

# numba caches by file: this changes with any module of the package (.digest)
KERNELS_DIGEST = "bdd38eed9929f5c6"


@_inline
def _typical_ratio(hl, skip):
    """The sensors' typical level ratio (fast mean square over the control-off level): their mean without the
    highest and the lowest (the median of three or four), sensor ``skip`` and isolated ones left out; -1 when
    fewer than two ratios are known."""
    tot = 0.0
    n = 0
    lo = np.inf
    hi = 0.0
    for j in range(hl.shape[0]):
        if j != skip and hl[j, H_STATUS] == 0.0 and hl[j, H_REF] > 0.0 and np.isfinite(hl[j, H_MS]):
            rj = hl[j, H_MS] / hl[j, H_REF]
            tot += rj
            n += 1
            lo = min(lo, rj)
            hi = max(hi, rj)
    if n < 2:
        return -1.0
    return (tot - lo - hi) / (n - 2) if n > 2 else 0.5 * (lo + hi)


@_jit
def _screen(ib, st, e, t):
    """Sensor health: isolate a sensor whose reading is non-finite, stuck (exactly the same ``P_STUCKN``
    times running) or implausible (its fast mean square, or one squared reading, over its control-off level
    more than ``P_ISOLR``,
    and more than ``P_ISOLR`` times the other sensors' typical ratio: one sensor, not the plant, went up;
    with three or more sensors); take it back after ``P_RECOVN`` clean samples.  Writes the screened row into ``st.ec``.

    Returns 0, or ``DivergenceReason.ALL_SENSORS_ISOLATED`` when every sensor is isolated (the tick stops the
    controller).
    """
    hl, ec, par = st.hl, st.ec, st.par
    L = hl.shape[0]
    k = ib[I_K]
    fc = par[P_FASTC]
    for l in range(L):
        v = e[t, l]
        bad = 0
        if not np.isfinite(v):
            bad = ISO_NONFINITE
        else:
            if v == hl[l, H_LAST]:
                hl[l, H_STUCK] += 1.0
            else:
                hl[l, H_STUCK] = 0.0
            hl[l, H_LAST] = v
            hl[l, H_MS] += fc * (v * v - hl[l, H_MS])
            hl[l, H_DC] += (fc / BIAS_SLOW) * (v - hl[l, H_DC])
            if hl[l, H_STUCK] >= par[P_STUCKN]:
                bad = ISO_STUCK
        ec[l] = v
        if bad == 0:  # a bias: the reading's mean far above its fluctuation; removed from then on, not isolated
            dc = hl[l, H_DC]
            if hl[l, H_BIAS] == 0.0:
                held = dc * dc > BIAS_RATIO * hl[l, H_MS]
                hl[l, H_BIASN] = hl[l, H_BIASN] + 1.0 if held else 0.0
                if hl[l, H_BIASN] * fc >= 1.0:
                    hl[l, H_BIAS] = float(k) + 1.0
            if hl[l, H_BIAS] > 0.0:  # (-1: a sensor not screened for a bias)
                ec[l] = v - dc
        st_l = hl[l, H_STATUS]
        # implausible level: far above its own control-off level while the others are not (the threshold is
        # at least P_ISOLR times the reference: below that nothing else needs looking at)
        lvl = max(hl[l, H_MS], v * v)  # one reading that far out is no vibration either
        if bad == 0 and L >= 3 and hl[l, H_REF] > 0.0 and lvl > par[P_ISOLR] * hl[l, H_REF]:
            r_l = lvl / hl[l, H_REF]
            med = _typical_ratio(hl, l)
            if med >= 0.0 and r_l > par[P_ISOLR] * max(med, 1.0):
                bad = ISO_IMPLAUSIBLE
        if bad != 0:
            hl[l, H_CLEAN] = 0.0
            if st_l == 0.0:
                hl[l, H_STATUS] = 1.0
                hl[l, H_REASON] = float(bad)
                hl[l, H_NISO] += 1.0
                if hl[l, H_NISO] == 1.0:
                    hl[l, H_FIRST] = float(k)
                hl[l, H_CHANGE] = float(k)
                ib[I_NISO] += 1
        elif st_l != 0.0:
            hl[l, H_CLEAN] += 1.0
            if hl[l, H_CLEAN] >= par[P_RECOVN]:
                hl[l, H_STATUS] = 0.0
                hl[l, H_CHANGE] = float(k)
                ib[I_NISO] -= 1
        if hl[l, H_STATUS] != 0.0:
            ec[l] = 0.0
    if ib[I_NISO] >= L:
        return DIV_SENSORS  # the tick stops the controller
    return 0


@_inline
def _watchdog(ib, st, ms, L):
    """The watchdog on this sample's mean-square error ``ms`` over the healthy sensors: its fast mean square
    against the level seen while the controller started (the largest over the first ``I_NREFMAX`` samples).

    Returns 0, or ``DivergenceReason.ERROR_GREW`` when the error grew past the growth limit (the tick stops
    the controller): with the sensor screening on, only when most sensors went up (one loud sensor is the
    screening's, which isolates it when it is implausible); else on the level over all sensors."""
    par = st.par
    par[P_MSF] += par[P_FASTC] * (ms - par[P_MSF])
    if ib[I_NREF] < ib[I_NREFMAX]:
        if ms > 0.0:
            ib[I_NREF] += 1
            if par[P_MSF] > par[P_MSREF]:
                par[P_MSREF] = par[P_MSF]
    elif par[P_MSF] > par[P_GROWTH2] * par[P_MSREF]:
        typ = _typical_ratio(st.hl, -1) if ib[I_HLTH] != 0 and L - ib[I_NISO] >= 3 else -1.0
        if typ < 0.0 or typ > par[P_GROWTH2]:
            return DIV_GROWTH
    return 0
