"""Compiled per-sample kernels shared by every controller of the library.

A controller's whole state lives in two flat buffers: ``ib`` (int64: sizes, mode flags, counters and the
offsets of the float sections) and ``fb`` (float64: parameters, weights, histories, MPSMC design). Passing
two arrays keeps a streaming call from Python near one microsecond, and the block form runs the very same
``output`` / ``adapt`` functions in a compiled loop, so both forms give the same bits.

Sign convention (see :mod:`mslms.control`): e = d + S y, every update descends the gradient of that error.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# ---- integer slots -------------------------------------------------------------------------------------
I_M, I_R, I_T, I_L, I_LS, I_H = 0, 1, 2, 3, 4, 5  # actuators, references, taps, sensors, model taps, ref hist
I_FF, I_FILT, I_FB = 6, 7, 8  # feedforward rule, filtered-x flag, feedback law
I_N, I_NAE, I_HAS_LIM = 9, 10, 11  # MPSMC error-state size, its error lags, output limits on
I_DIV, I_DIVK, I_DIVWHY = 12, 13, 14  # divergence flag, sample index, reason code
I_K, I_NREF, I_NREFMAX = 15, 16, 17  # samples adapted, samples in the watchdog's reference window
I_OFF = 20  # offsets of the float sections start here
N_INT = I_OFF + 24

# feedforward rules
FF_NONE, FF_LMS, FF_NLMS, FF_SMLMS1 = 0, 1, 2, 3
# feedback laws
FB_NONE, FB_SMC, FB_MPSMC = 0, 1, 2

# ---- float sections ------------------------------------------------------------------------------------
(S_PAR, S_W, S_RBUF, S_XF, S_SP, S_EPREV, S_Y, S_YFF, S_YFB, S_SAT, S_GAM, S_S,
 S_E, S_EOLD, S_U, S_KZ, S_KD, S_A, S_B, S_DH) = range(20)
N_SECTIONS = 20

# ---- parameter slots inside S_PAR ----------------------------------------------------------------------
P_MU, P_LEAK, P_ALPHA, P_GAIN, P_EPS, P_DELTA = 0, 1, 2, 3, 4, 5
P_LO, P_HI, P_WLIM, P_GROWTH2, P_FASTC, P_DRVLIM = 6, 7, 8, 9, 10, 11
P_MSF, P_MSREF = 12, 13  # watchdog state: fast mean-square error, reference level
N_PAR = 16

# ---- divergence reasons --------------------------------------------------------------------------------
DIV_REASONS = {
    1: "non-finite error input",
    2: "non-finite weights or state",
    3: "weights ran away (|w| above weight_limit)",
    4: "error grew above the watchdog's growth limit over its starting level",
    5: "drive non-finite or ran away",
    6: "non-finite reference input",
}


@njit(cache=True, inline="always")
def _sec(ib, fb, s):
    return fb[ib[I_OFF + s] : ib[I_OFF + s + 1]]


@njit(cache=True)
def _diverge(ib, fb, why):
    ib[I_DIV] = 1
    ib[I_DIVK] = ib[I_K]
    ib[I_DIVWHY] = why
    _sec(ib, fb, S_Y)[:] = 0.0


@njit(cache=True)
def output(ib, fb, r, y_out):
    """Take reference sample ``r`` (R,) and write the drive (M,) into ``y_out``."""
    M, R, T, L, Ls, H = ib[I_M], ib[I_R], ib[I_T], ib[I_L], ib[I_LS], ib[I_H]
    if ib[I_DIV] != 0:
        y_out[:] = 0.0
        return
    for i in range(R):
        if not np.isfinite(r[i]):
            _diverge(ib, fb, 6)
            y_out[:] = 0.0
            return
    par = _sec(ib, fb, S_PAR)
    y = _sec(ib, fb, S_Y)
    yff = _sec(ib, fb, S_YFF)
    yfb = _sec(ib, fb, S_YFB)
    sat = _sec(ib, fb, S_SAT)

    if ib[I_FF] != FF_NONE:
        rbuf = _sec(ib, fb, S_RBUF).reshape((R, H))
        for q in range(R):
            for i in range(H - 1, 0, -1):
                rbuf[q, i] = rbuf[q, i - 1]
            rbuf[q, 0] = r[q]
        if ib[I_FILT] != 0:
            sp = _sec(ib, fb, S_SP).reshape((L, M, Ls))
            xf = _sec(ib, fb, S_XF).reshape((L, M, R, T))
            for l in range(L):
                for m in range(M):
                    for q in range(R):
                        for j in range(T - 1, 0, -1):
                            xf[l, m, q, j] = xf[l, m, q, j - 1]
                        acc = 0.0
                        for i in range(Ls):
                            acc += sp[l, m, i] * rbuf[q, i]
                        xf[l, m, q, 0] = acc
        w = _sec(ib, fb, S_W).reshape((M, R, T))
        for m in range(M):
            acc = 0.0
            for q in range(R):
                for j in range(T):
                    acc += w[m, q, j] * rbuf[q, j]
            yff[m] = acc
    else:
        yff[:] = 0.0

    fbl = ib[I_FB]
    if fbl == FB_SMC:
        gam = _sec(ib, fb, S_GAM).reshape((M, L))
        s = _sec(ib, fb, S_S)
        gain, eps = par[P_GAIN], par[P_EPS]
        for m in range(M):
            acc = 0.0
            for l in range(L):
                acc += gam[m, l] * s[l]
            x = acc / eps
            if x > 1.0:
                x = 1.0
            elif x < -1.0:
                x = -1.0
            yfb[m] = -gain * x
    elif fbl == FB_MPSMC:
        n = ib[I_N]
        nz = n + M
        E = _sec(ib, fb, S_E)
        Eold = _sec(ib, fb, S_EOLD)
        U = _sec(ib, fb, S_U)
        A = _sec(ib, fb, S_A).reshape((n, n))
        B = _sec(ib, fb, S_B).reshape((n, M))
        Kz = _sec(ib, fb, S_KZ).reshape((M, nz))
        Kd = _sec(ib, fb, S_KD).reshape((M, n))
        dh = _sec(ib, fb, S_DH)
        # eq. 27: lumped disturbance of the last step, d_{j-1} = E_j - A E_{j-1} - B U_{j-1}
        for i in range(n):
            acc = E[i]
            for c in range(n):
                acc -= A[i, c] * Eold[c]
            for c in range(M):
                acc -= B[i, c] * U[c]
            dh[i] = acc
        # eq. 24 with the gain rows precomputed: dU = -(Kz Z + Kd d), Z = [E; U_prev]
        for m in range(M):
            acc = 0.0
            for c in range(n):
                acc += Kz[m, c] * E[c] + Kd[m, c] * dh[c]
            for c in range(M):
                acc += Kz[m, n + c] * U[c]
            yfb[m] = U[m] - acc
        Eold[:] = E
    else:
        yfb[:] = 0.0

    lo, hi = par[P_LO], par[P_HI]
    has_lim = ib[I_HAS_LIM] != 0
    for m in range(M):
        v = yff[m] + yfb[m]
        sat[m] = 0.0
        if has_lim:
            if v > hi:
                v = hi
                sat[m] = 1.0
            elif v < lo:
                v = lo
                sat[m] = 1.0
        if not np.isfinite(v) or abs(v) > par[P_DRVLIM]:
            _diverge(ib, fb, 5)
            y_out[:] = 0.0
            return
        y[m] = v
    if fbl == FB_MPSMC:
        U = _sec(ib, fb, S_U)
        for m in range(M):
            u = yfb[m]
            if sat[m] != 0.0:  # anti-windup: remember the feedback input that was really applied
                u = y[m] - yff[m]
                u = min(max(u, lo), hi)
            U[m] = u
    y_out[:] = y


@njit(cache=True)
def adapt(ib, fb, e):
    """Adapt with the error ``e`` (L,) measured after the last drive; counts the sample even when
    diverged, so the sample index stays the global one."""
    _adapt(ib, fb, e)
    ib[I_K] += 1


@njit(cache=True)
def _adapt(ib, fb, e):
    if ib[I_DIV] != 0:
        return
    M, R, T, L, H = ib[I_M], ib[I_R], ib[I_T], ib[I_L], ib[I_H]
    par = _sec(ib, fb, S_PAR)
    ms = 0.0
    for l in range(L):
        if not np.isfinite(e[l]):
            _diverge(ib, fb, 1)
            return
        ms += e[l] * e[l]
    ms /= L
    # watchdog: fast mean square against the level seen while the controller started
    par[P_MSF] += par[P_FASTC] * (ms - par[P_MSF])
    if ib[I_NREF] < ib[I_NREFMAX]:
        if ms > 0.0:
            ib[I_NREF] += 1
            if par[P_MSF] > par[P_MSREF]:
                par[P_MSREF] = par[P_MSF]
    elif par[P_MSF] > par[P_GROWTH2] * par[P_MSREF]:
        _diverge(ib, fb, 4)
        return

    eprev = _sec(ib, fb, S_EPREV)
    ff = ib[I_FF]
    if ff != FF_NONE:
        w = _sec(ib, fb, S_W).reshape((M, R, T))
        rbuf = _sec(ib, fb, S_RBUF).reshape((R, H))
        sat = _sec(ib, fb, S_SAT)
        mu, alpha = par[P_MU], par[P_ALPHA]
        keep = 1.0 - mu * par[P_LEAK]
        g = np.empty(L)
        for l in range(L):
            g[l] = alpha * (alpha * e[l] + eprev[l]) if ff == FF_SMLMS1 else e[l]  # eq. 35 or eq. 11-12
        filt = ib[I_FILT] != 0
        xf = _sec(ib, fb, S_XF).reshape((L if filt else 0, M, R, T))
        wmax = 0.0
        bad = False
        for m in range(M):
            if sat[m] != 0.0:  # anti-windup: no adaptation while this actuator is saturated
                continue
            step = mu
            if ff == FF_NLMS:
                pw = 0.0
                for q in range(R):
                    for j in range(T):
                        if filt:
                            for l in range(L):
                                pw += xf[l, m, q, j] * xf[l, m, q, j]
                        else:
                            pw += rbuf[q, j] * rbuf[q, j]
                step = mu / (par[P_DELTA] + pw)
            for q in range(R):
                for j in range(T):
                    if filt:
                        grad = 0.0
                        for l in range(L):
                            grad += g[l] * xf[l, m, q, j]
                    else:
                        grad = g[m] * rbuf[q, j]
                    v = keep * w[m, q, j] - step * grad
                    w[m, q, j] = v
                    a = abs(v)
                    if a > wmax:
                        wmax = a
                    elif not (a < np.inf):  # NaN or inf
                        bad = True
        if bad or not (wmax < np.inf):
            _diverge(ib, fb, 2)
            return
        if wmax > par[P_WLIM]:
            _diverge(ib, fb, 3)
            return

    fbl = ib[I_FB]
    if fbl == FB_SMC:
        s = _sec(ib, fb, S_S)
        alpha = par[P_ALPHA]
        for l in range(L):
            s[l] = alpha * e[l] + eprev[l]  # eq. 37 surface
    elif fbl == FB_MPSMC:
        n, nae = ib[I_N], ib[I_NAE]
        E = _sec(ib, fb, S_E)
        U = _sec(ib, fb, S_U)
        nu = (n - L * nae) // M
        base = L * nae
        for i in range(nu - 1, 0, -1):
            for c in range(M):
                E[base + i * M + c] = E[base + (i - 1) * M + c]
        if nu > 0:
            for c in range(M):
                E[base + c] = U[c]
        for i in range(nae - 1, 0, -1):
            for c in range(L):
                E[i * L + c] = E[(i - 1) * L + c]
        for c in range(L):
            E[c] = e[c]
    for l in range(L):
        eprev[l] = e[l]


@njit(cache=True)
def update(ib, fb, e, r, y_out):
    """Fused closed-loop tick: adapt with the error of the last drive, then give the next drive."""
    adapt(ib, fb, e)
    output(ib, fb, r, y_out)


@njit(cache=True)
def path_step(fir, yh, y, d, e_out):
    """True-plant FIR at signal level: push drive ``y`` (M,) into history ``yh`` (M, n), e = d + h * y."""
    L, M, n = fir.shape
    for m in range(M):
        for i in range(n - 1, 0, -1):
            yh[m, i] = yh[m, i - 1]
        yh[m, 0] = y[m]
    for l in range(L):
        acc = d[l]
        for m in range(M):
            for i in range(n):
                acc += fir[l, m, i] * yh[m, i]
        e_out[l] = acc


@njit(cache=True)
def run_block(ib, fb, r, d, fir, yh, y_out, e_out, w_out, record_every, k0):
    """Run ``output`` / plant / ``adapt`` over a block; record flattened weights every ``record_every``.

    ``k0`` is the global index of the block's first sample so that chunked runs record the same rows.
    Returns the number of weight rows written.
    """
    n = r.shape[0]
    M = ib[I_M]
    y = np.zeros(M)
    wsec = _sec(ib, fb, S_W)
    nrec = 0
    for t in range(n):
        output(ib, fb, r[t], y)
        path_step(fir, yh, y, d[t], e_out[t])
        adapt(ib, fb, e_out[t])
        y_out[t] = y
        if (k0 + t) % record_every == 0:
            w_out[nrec] = wsec
            nrec += 1
    return nrec
