"""The feedforward rules (LMS, NLMS, SM-LMS 1; plain or filtered-x): the drive's feedforward part and its
adaptation."""

from __future__ import annotations

import numpy as np

from .codes import DIV_STATE, DIV_WEIGHTS, FF_LMS, FF_NLMS, FF_SMLMS1, ONL_CLEANED, RF_IDLE
from .common import _dot4, _inline
from .layout import A_ISO, I_OACT, I_ONL, I_PHP, O_CSC, O_RS, P_ALPHA, P_DELTA, P_LEAK, P_MU, P_WLIM, RS_STAGE
from .phasor import _phasor_reference

# numba caches by file: this changes with any module of the package (.digest)
KERNELS_DIGEST = "bdd38eed9929f5c6"


#: the rules the SISO block loop is specialised for (every rule but NONE; a new rule runs the general loop
#: until it is added here and to :func:`~mslms.control.kernels.siso._run_siso`)
SISO_RULES = (FF_LMS, FF_NLMS, FF_SMLMS1)


@_inline
def _feedforward_output(ib, st, L, M, R, T, Ls, filt):
    """The newest filtered reference (filtered-x: through the path model's FIR ``sp``, or its complex gain)
    into ``xf[:, :, :, 0]``, and the feedforward drive yff_m = sum_qj w[m, q, j] rbuf[q, j] (M,)."""
    w, rbuf, xf, sp, yff = st.w, st.rbuf, st.xf, st.sp, st.yff
    if filt != 0:
        for l in range(L):
            for m in range(M):
                for q in range(R):
                    for j in range(T - 1, 0, -1):
                        xf[l, m, q, j] = xf[l, m, q, j - 1]
        if ib[I_PHP] > 0:
            _phasor_reference(st, L, M, ib[I_PHP], Ls)
        else:
            for l in range(L):
                for m in range(M):
                    for q in range(R):
                        xf[l, m, q, 0] = _dot4(sp, l, m, rbuf, q, Ls)
    for m in range(M):
        acc = 0.0
        for q in range(R):
            for j in range(T):
                acc += w[m, q, j] * rbuf[q, j]
        yff[m] = acc


@_inline
def _feedforward_adapt(cfg, ib, st, e, t):
    """One step of the feedforward weights on error row ``e[t]`` (L,), descending the gradient of e = d + S y.

    The step is ``mu`` (LMS, SM-LMS 1) or ``mu`` over the (filtered) reference's power (NLMS), times each
    reference's scale ``qs`` (1 unless the online model's gain at its frequency rescaled it); SM-LMS 1
    steps on alpha (alpha e_k + e_{k-1}) (eq. 35) instead of e_k.  Slowed while online identification says
    its model is wrong, still while a refit solves.  Returns 0, or the divergence reason when the weights are
    not finite or ran away (the tick stops the controller)."""
    M, R, T, L, _, _, ff, filt, _, _, _, _ = cfg
    par, eprev = st.par, st.eprev
    w, rbuf, xf, sat, qs = st.w, st.rbuf, st.xf, st.sat, st.qs
    mu, alpha = par[P_MU], par[P_ALPHA]
    if ib[I_ONL] == ONL_CLEANED and ib[I_OACT] != 0:  # slowed while the online model is measurably wrong
        mu *= st.os[O_CSC]
        if st.os[O_RS + RS_STAGE] != RF_IDLE:  # a refit's solve in progress: no steps through the old model
            mu = 0.0
    keep = 1.0 - mu * par[P_LEAK]
    wmax = 0.0
    iso = st.ah  # (0, 0) without online identification
    for m in range(M):
        if sat[m] != 0.0:  # anti-windup: no adaptation while this actuator is saturated
            continue
        if iso.shape[0] > 0 and iso[m, A_ISO] != 0.0:  # isolated (its weights were zeroed, and stay so)
            continue
        step = mu
        if ff == FF_NLMS:
            pw = 0.0
            for q in range(R):
                for j in range(T):
                    if filt != 0:
                        for l in range(L):
                            pw += xf[l, m, q, j] * xf[l, m, q, j]
                    else:
                        pw += rbuf[q, j] * rbuf[q, j]
            step = mu / (par[P_DELTA] + pw)
        if filt != 0:
            for q in range(R):
                sq = step * qs[q]
                for j in range(T):
                    grad = 0.0
                    for l in range(L):
                        el = e[t, l]
                        if ff == FF_SMLMS1:  # eq. 35: alpha (alpha e_k + e_{k-1})
                            el = alpha * (alpha * el + eprev[l])
                        grad += el * xf[l, m, q, j]
                    v = keep * w[m, q, j] - sq * grad
                    w[m, q, j] = v
                    wmax = max(wmax, abs(v))
        else:
            g = e[t, m]
            if ff == FF_SMLMS1:
                g = alpha * (alpha * g + eprev[m])
            for q in range(R):
                sq = step * qs[q]
                for j in range(T):
                    v = keep * w[m, q, j] - sq * g * rbuf[q, j]
                    w[m, q, j] = v
                    wmax = max(wmax, abs(v))
    if not (wmax <= par[P_WLIM]):  # NaN compares false: caught here too
        return DIV_STATE if not (wmax < np.inf) or wmax != wmax else DIV_WEIGHTS
    return 0
