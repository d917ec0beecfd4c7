"""The drive at the actuators: the feedforward and feedback parts, the probe, isolation and the limits."""

from __future__ import annotations

from .codes import DIV_DRIVE
from .common import _inline
from .layout import A_ISO, P_DRVLIM, P_HI, P_LO

# numba caches by file: this changes with any module of the package (.digest)
KERNELS_DIGEST = "bdd38eed9929f5c6"


@_inline
def _drive(st, M, has_lim, on):
    """y_m = yff_m + yfb_m (+ the probe of online identification; the probe alone to an isolated actuator),
    clipped to the output limits (``sat`` flags the clipped ones) into ``y`` (M,).

    Returns 0, or ``DivergenceReason.DRIVE_RAN_AWAY`` at the first actuator whose drive is not finite or
    beyond the drive limit (the tick stops the controller)."""
    par, y, yff, yfb, sat = st.par, st.y, st.yff, st.yfb, st.sat
    lo, hi = par[P_LO], par[P_HI]
    for m in range(M):
        v = yff[m] + yfb[m]
        if on:
            if st.ah[m, A_ISO] != 0.0:  # isolated: the probe alone
                v = 0.0
            v += st.vh[m, 0]
        sat[m] = 0.0
        if has_lim != 0:
            if v > hi:
                v = hi
                sat[m] = 1.0
            elif v < lo:
                v = lo
                sat[m] = 1.0
        if not (abs(v) <= par[P_DRVLIM]):  # also NaN
            return DIV_DRIVE
        y[m] = v
    return 0
