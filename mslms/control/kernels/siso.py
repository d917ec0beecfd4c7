"""The specialised block loop of a SISO pure feedforward."""

from __future__ import annotations

import numpy as np

from .codes import FF_LMS, FF_NLMS, FF_SMLMS1
from .common import _dot4, _inline, _jit, _record
from .layout import (
    I_K,
    I_NREF,
    I_NREFMAX,
    P_ALPHA,
    P_DELTA,
    P_DRVLIM,
    P_FASTC,
    P_GROWTH2,
    P_HI,
    P_LEAK,
    P_LO,
    P_MSF,
    P_MSREF,
    P_MU,
    P_WLIM,
)
from .tick import _diverge

# numba caches by file: this changes with any module of the package (.digest)
KERNELS_DIGEST = "bdd38eed9929f5c6"


@_inline
def _run_siso(cfg, ib, st, io, record_every, nxt, ff, filt, lim, leak):
    """The block loop of a SISO pure feedforward (a rule of ``SISO_RULES``: lms, nlms, fxlms, sm-lms1 with
    M = R = L = 1), specialised:
    the arithmetic of ``_output`` / ``_path`` / ``_adapt`` in the same order, so the same bits.

    ``ff`` (rule), ``filt`` (filtered-x), ``lim`` (output limits) and ``leak`` (keep != 1) are constants
    where the caller passes literals, so the compiler drops the code of the modes that are off.  The
    drive and the error of a sample stay in registers (the chain weights -> drive -> error -> weights passes
    through memory only at the weights), and so do the parameters and the watchdog's state (fast mean
    square, reference level, window count, sample count) for the whole block.  Identities used, bit for
    bit: ``yff + yfb`` is ``yff`` (``yfb`` is always 0.0 without a feedback law, and a sum started at 0.0 is
    never -0.0, so adding 0.0 returns it unchanged, NaN included); ``keep * w`` is ``w`` and ``fir * y``
    is ``y`` where ``keep``, ``fir`` are 1.0; ``sat`` is always 0.0 without limits.

    Every watchdog check is the general one on the same value at the same point of the sample.  A check
    that fails ends this loop after that sample, with the state the general code leaves there (the
    divergence's index and reason included); a non-finite reference ends it before its sample.  The
    caller's general loop runs the rest of the block.

    Returns (first sample not run, next sample to record, weight rows written).
    """
    r, d, fir, yh, y_out, e_out, w_out, wflat = io
    _, _, T, _, Ls, H, _, _, _, _, _, _ = cfg
    par, w, rbuf, xf, sp = st.par, st.w, st.rbuf, st.xf, st.sp
    y, yff, sat, eprev = st.y, st.yff, st.sat, st.eprev
    mu, alpha, delta = par[P_MU], par[P_ALPHA], par[P_DELTA]
    keep = 1.0 - mu * par[P_LEAK]
    lo, hi, drvlim, wlim = par[P_LO], par[P_HI], par[P_DRVLIM], par[P_WLIM]
    fastc, growth2 = par[P_FASTC], par[P_GROWTH2]
    msf, msref = par[P_MSF], par[P_MSREF]
    k, nref, nrefmax = ib[I_K], ib[I_NREF], ib[I_NREFMAX]
    nh = yh.shape[1]
    ident = nh == 1 and fir[0, 0, 0] == 1.0  # the identity path, e = d + y
    nrec = 0
    n = r.shape[0]
    t = 0
    while t < n:
        if not np.isfinite(r[t, 0]):
            break  # nothing of this sample done yet: the general loop runs it (divergence 6)
        why = 0
        # ---- output (``_output``) ----
        for i in range(H - 1, 0, -1):
            rbuf[0, i] = rbuf[0, i - 1]
        rbuf[0, 0] = r[t, 0]
        if filt:
            for j in range(T - 1, 0, -1):
                xf[0, 0, 0, j] = xf[0, 0, 0, j - 1]
            xf[0, 0, 0, 0] = _dot4(sp, 0, 0, rbuf, 0, Ls)
        acc = 0.0
        for j in range(T):
            acc += w[0, 0, j] * rbuf[0, j]
        yff[0] = acc
        v = acc  # + yfb = + 0.0: the same bits (see above)
        if lim:
            sat[0] = 0.0
            if v > hi:
                v = hi
                sat[0] = 1.0
            elif v < lo:
                v = lo
                sat[0] = 1.0
        if abs(v) <= drvlim:  # not NaN
            y[0] = v
        else:
            why = 5
            v = 0.0
        y_out[t, 0] = v
        # ---- the path (``_path``): e = ((d + h0 y_t) + h1 y_{t-1}) + ... ----
        for i in range(nh - 1, 0, -1):
            yh[0, i] = yh[0, i - 1]
        yh[0, 0] = v
        if ident:
            e = d[t, 0] + v
        else:
            e = d[t, 0] + fir[0, 0, 0] * v
            for i in range(1, nh):
                e += fir[0, 0, i] * yh[0, i]
        e_out[t, 0] = e
        # ---- adaptation (``_adapt_live``) ----
        if why == 0 and not np.isfinite(e):
            why = 1
        if why == 0:
            ms = 0.0
            ms += e * e
            ms /= 1
            msf += fastc * (ms - msf)
            if nref < nrefmax:
                if ms > 0.0:
                    nref += 1
                    if msf > msref:
                        msref = msf
            elif msf > growth2 * msref:
                why = 4
        if why == 0 and not (lim and sat[0] != 0.0):  # anti-windup: no adaptation while saturated
            step = mu
            if ff == FF_NLMS:
                pw = 0.0
                for j in range(T):
                    if filt:
                        pw += xf[0, 0, 0, j] * xf[0, 0, 0, j]
                    else:
                        pw += rbuf[0, j] * rbuf[0, j]
                step = mu / (delta + pw)
            g = e
            if ff == FF_SMLMS1:  # eq. 35: alpha (alpha e_k + e_{k-1})
                g = alpha * (alpha * g + eprev[0])
            wmax = 0.0
            for j in range(T):
                if filt:
                    grad = 0.0
                    grad += g * xf[0, 0, 0, j]
                    u = (keep * w[0, 0, j] if leak else w[0, 0, j]) - step * grad
                else:
                    u = (keep * w[0, 0, j] if leak else w[0, 0, j]) - step * g * rbuf[0, j]
                w[0, 0, j] = u
                wmax = max(wmax, abs(u))
            if not (wmax <= wlim):  # NaN compares false: caught here too
                why = 2 if not (wmax < np.inf) or wmax != wmax else 3
        if why == 0:
            eprev[0] = e
        else:  # hand the state over as the general code leaves it at this point
            par[P_MSF], par[P_MSREF] = msf, msref
            ib[I_NREF], ib[I_K] = nref, k
            _diverge(ib, st, why)
        k += 1
        if t == nxt:
            _record(wflat, w_out, nrec)
            nrec += 1
            nxt += record_every
        t += 1
        if why != 0:
            break
    par[P_MSF], par[P_MSREF] = msf, msref
    ib[I_NREF], ib[I_K] = nref, k
    return t, nxt, nrec


@_jit
def _siso_lms(cfg, ib, st, io, record_every, nxt):
    return _run_siso(cfg, ib, st, io, record_every, nxt, FF_LMS, False, False, False)


@_jit
def _siso_any(cfg, ib, st, io, record_every, nxt, ff, filt, lim, leak):
    return _run_siso(cfg, ib, st, io, record_every, nxt, ff, filt, lim, leak)
