"""MPSMC: the error state, the disturbance predictors over the horizon and the lines observer."""

from __future__ import annotations

import math

from .codes import PRED_AR, PRED_HOLD, PRED_LINES
from .common import _four, _inline, _jit
from .layout import (
    A_ISO,
    H_STATUS,
    I_LSYNC,
    I_NAE,
    I_PRED,
    P_PDELTA,
    P_PMU,
    P_UKEEP,
    SY_C,
    SY_COS,
    SY_DPHI,
    SY_HAVE,
    SY_S,
    SY_SIN,
    SY_W,
)

# numba caches by file: this changes with any module of the package (.digest)
KERNELS_DIGEST = "bdd38eed9929f5c6"


@_inline
def _shift_error_state(E, U, L, M, nae):
    """Advance the input-output error state [e_j .. e_{j-nae+1}, u_j .. u_{j-nu+1}] (n,) by one sample: the
    error slots and the input slots shift, the newest input slot takes ``U`` (M,); the caller writes the
    newest error slot E[:L] (the measured error, or the parallel model's output)."""
    nu = (E.shape[0] - L * nae) // M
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


@_inline
def _predict(kind, pc, px, dh, mu, delta):
    """Predict each sensor's lumped disturbance over the horizon from its own past (multispectral lines
    obey a linear recurrence, which a hold does not follow).

    ``px[l]`` (N + p) holds, newest first from index N, the last p estimates d_{j-2}, d_{j-3}, ...;
    ``dh[l]`` is the new one, d_{j-1} (eq. 27).  With ``kind == PRED_AR`` the coefficients ``pc[l]`` (p)
    first take one NLMS step on the error of the one-step prediction they made of d_{j-1}.  Then d_{j-1}
    is pushed and the recurrence d̂_{k+1} = sum_i pc[l, i] d_{k-i} is iterated N times into px[l, N-1]
    (= d̂_j) down to px[l, 0] (= d̂_{j+N-1}).
    """
    L, p = pc.shape
    N = px.shape[1] - p
    for l in range(L):
        v = dh[l]
        if kind == PRED_AR:
            acc = 0.0
            pw = 0.0
            for k in range(p):
                h = px[l, N + k]
                acc += pc[l, k] * h
                pw += h * h
            g = mu * (v - acc) / (delta + pw)
            for k in range(p):
                pc[l, k] += g * px[l, N + k]
        for k in range(N + p - 1, N, -1):
            px[l, k] = px[l, k - 1]
        px[l, N] = v
        for i in range(N - 1, -1, -1):
            acc = 0.0
            for k in range(p):
                acc += pc[l, k] * px[l, i + 1 + k]
            px[l, i] = acc


@_jit
def predict_horizon(kind, pc, px, d, mu, delta):
    """Streaming form of :func:`_predict` for tests and tools: feed one new estimate ``d`` (L,); the
    predictions over the horizon are ``px[:, N-1::-1]`` afterwards."""
    _predict(kind, pc, px, d, mu, delta)


@_inline
def _lines_sync(st, r, t):
    """This tick's rotation of every line and Kalman gain, from the tachometer (``line_sync = "tach"``).

    A modelled line that is a shaft order turns by ``lsy[k, 0]`` times the reference pair's turn per sample (a
    fixed line, ``lsy[k, 0] = 0``, by its own ``lsy[k, 2]`` rad a sample).  The pair's turn is the angle from
    its last sample (sin, cos) to this one, Δφ = atan2(s1 c0 - c1 s0, c1 c0 + s1 s0), exact for any speed law
    as long as |Δφ| < π.  The first sample after a reset takes the nominal turn.  The Kalman gain is
    interpolated linearly in the speed ratio Δφ / Δφ_nominal between the rows of the schedule ``okgs`` (each
    the steady-state gain of the bank frozen at that speed), held at its ends outside them.
    """
    sys, syst, lsy, okgs, ocs, kg = st.sys, st.syst, st.lsy, st.okgs, st.ocs, st.okg
    s1, c1 = r[t, int(sys[SY_SIN])], r[t, int(sys[SY_COS])]
    dphi = sys[SY_W]
    if syst[SY_HAVE] != 0.0:
        s0, c0 = syst[SY_S], syst[SY_C]
        dphi = math.atan2(s1 * c0 - c1 * s0, c1 * c0 + s1 * s0)
    syst[SY_S], syst[SY_C], syst[SY_HAVE], syst[SY_DPHI] = s1, c1, 1.0, dphi
    for k in range(ocs.shape[0]):
        a = lsy[k, 0] * dphi + lsy[k, 2]  # a shaft order turns with the shaft, a fixed line by its own rate
        ocs[k, 0] = math.cos(a)
        ocs[k, 1] = math.sin(a)
    rho = dphi / sys[SY_W]
    G, k2 = okgs.shape[0], kg.shape[0]
    i, f = 0, 0.0
    if G > 1:
        if rho >= okgs[G - 1, 0]:
            i, f = G - 2, 1.0
        elif rho > okgs[0, 0]:
            while okgs[i + 1, 0] <= rho:
                i += 1
            f = (rho - okgs[i, 0]) / (okgs[i + 1, 0] - okgs[i, 0])
    for j in range(k2):
        if f == 0.0:
            kg[j] = okgs[i, 1 + j]
        else:
            kg[j] = okgs[i, 1 + j] + f * (okgs[i + 1, 1 + j] - okgs[i, 1 + j])


@_jit
def _lines_feedback(ib, st, r, t, L, M, n):
    """Output-disturbance MPSMC, feedback part (``predictor = "lines"``), into ``yfb`` (M,).

    δ = e_{t-1} - ŷ_{t-1} (the measured error less the parallel model's output X[:L]) corrects each sensor's
    oscillator prior xo_l by the steady-state Kalman gain, xf_l = xo_l + k_o (δ_l - Ho xo_l); then
    U_t = -Kx X - Σ_l Kdx[:, l] xf_l (the horizon prediction is folded into Kdx) and xo_l <- Φo xf_l.
    Synchronised to the tachometer (:func:`_lines_sync`) the rotations and the gain are this tick's, and the
    prediction d̂_{t+i} = (Ho ⊙ mask) Φo^{i+1} xf_l, i = 0..N, is formed at this tick's speed (held over the
    horizon) and weighed by Kdd: U_t = -Kx X - Σ_{i,l} Kdd[:, i, l] d̂_{t+i, l}.
    """
    eprev, yfb, X = st.eprev, st.yfb, st.E
    Kx, Kdx, ocs, kg, xo, xf = st.Kx, st.Kdx, st.ocs, st.okg, st.xo, st.xfo
    sync = ib[I_LSYNC] != 0
    if sync:
        _lines_sync(st, r, t)
    k2 = kg.shape[0]
    hl = st.hl
    for l in range(L):
        v = eprev[l] - X[l]
        for j in range(0, k2, 2):  # Ho = [1 0 1 0 ...]: the sum of the lines' cosine components
            v -= xo[l, j]
        if hl.shape[0] > 0 and hl[l, H_STATUS] != 0.0:  # an isolated sensor: no measurement, the prior stands
            v = 0.0
        for j in range(k2):
            xf[l, j] = xo[l, j] + kg[j] * v
    if sync:
        _lines_sync_prediction(st, L)
    for m0 in range(0, M, 4):  # four actuators' sums side by side (each in its own order: the same bits)
        k, m1, m2, m3 = _four(m0, M)
        a0 = a1 = a2 = a3 = 0.0
        for c in range(n):
            x = X[c]
            a0 += Kx[m0, c] * x
            a1 += Kx[m1, c] * x
            a2 += Kx[m2, c] * x
            a3 += Kx[m3, c] * x
        if sync:
            Kdd, dz = st.Kdd, st.dz
            for i in range(dz.shape[0]):
                for l in range(L):
                    x = dz[i, l]
                    a0 += Kdd[m0, i, l] * x
                    a1 += Kdd[m1, i, l] * x
                    a2 += Kdd[m2, i, l] * x
                    a3 += Kdd[m3, i, l] * x
        else:
            for l in range(L):
                for j in range(k2):
                    x = xf[l, j]
                    a0 += Kdx[m0, l, j] * x
                    a1 += Kdx[m1, l, j] * x
                    a2 += Kdx[m2, l, j] * x
                    a3 += Kdx[m3, l, j] * x
        yfb[m0] = -a0
        if k > 1:
            yfb[m1] = -a1
        if k > 2:
            yfb[m2] = -a2
        if k > 3:
            yfb[m3] = -a3
    for l in range(L):  # the 2x2 rotation of each line
        for k in range(k2 // 2):
            c, s = ocs[k, 0], ocs[k, 1]
            a, b = xf[l, 2 * k], xf[l, 2 * k + 1]
            xo[l, 2 * k] = c * a - s * b
            xo[l, 2 * k + 1] = s * a + c * b


@_inline
def _lines_sync_prediction(st, L):
    """d̂_{t+i, l} (``dz``, (N + 1, L)): the predicted lines of each sensor's filtered state turned i + 1
    times by this tick's rotations.  The turns cos, sin of (i + 1) ω_k are tabled once for every sensor, and
    each sensor's state is copied beside them as contiguous cosine and sine parts (``ltab``), so the sums
    over the lines are independent, contiguous multiply-adds rather than a chain of rotations."""
    xf, ocs, lsy, dz, tab = st.xfo, st.ocs, st.lsy, st.dz, st.ltab
    N1 = dz.shape[0]
    K = ocs.shape[0]
    for k in range(K):
        c, s = ocs[k, 0], ocs[k, 1]
        if lsy[k, 1] == 0.0:  # modelled, not predicted (the feedforward owns it): no turn, no term
            c = s = 0.0
        a, b = c, s  # the turn by (i + 1) ω_k, i = 0
        for i in range(N1):
            tab[0, i, k] = a
            tab[1, i, k] = b
            a, b = c * a - s * b, s * a + c * b
    tc, ts = tab[0], tab[1]
    for l in range(L):
        for k in range(K):
            tc[N1, k] = xf[l, 2 * k]
            ts[N1, k] = xf[l, 2 * k + 1]
        for i in range(N1):
            acc = 0.0
            for k in range(K):
                acc += tc[i, k] * tc[N1, k] - ts[i, k] * ts[N1, k]
            dz[i, l] = acc


@_jit
def _lines_model_step(st, L, M, n, nae):
    """Parallel model X <- A X + B U with the feedback input really applied (U after anti-windup).

    A, B of :meth:`ARXModel.error_state_space`: only the first L rows are dense, the other error and input slots
    are shifts (U enters input slot 0), so a step costs L (n + M) multiply-adds instead of n (n + M).
    """
    U, A, B, X, yh = st.U, st.A, st.B, st.E, st.dh
    for l0 in range(0, L, 4):  # four sensors' sums side by side (each in its own order: the same bits)
        k, l1, l2, l3 = _four(l0, L)
        a0 = a1 = a2 = a3 = 0.0
        for c in range(n):
            x = X[c]
            a0 += A[l0, c] * x
            a1 += A[l1, c] * x
            a2 += A[l2, c] * x
            a3 += A[l3, c] * x
        for c in range(M):
            u = U[c]
            a0 += B[l0, c] * u
            a1 += B[l1, c] * u
            a2 += B[l2, c] * u
            a3 += B[l3, c] * u
        yh[l0] = a0
        if k > 1:
            yh[l1] = a1
        if k > 2:
            yh[l2] = a2
        if k > 3:
            yh[l3] = a3
    _shift_error_state(X, U, L, M, nae)
    for c in range(L):
        X[c] = yh[c]


@_inline
def _mpsmc_output(ib, st, r, t, L, M, n):
    """The MPSMC feedback drive ``yfb`` (M,): the lines law (:func:`_lines_feedback`), or eq. 24 on the error
    state with the lumped disturbance held (eq. 26) or predicted over the horizon (:func:`_predict`)."""
    if ib[I_PRED] == PRED_LINES:
        _lines_feedback(ib, st, r, t, L, M, n)
        return
    par, yfb = st.par, st.yfb
    E, Eold, U, Kz, Kd, A, B, dh = st.E, st.Eold, st.U, st.Kz, st.Kd, st.A, st.B, st.dh
    ukeep = par[P_UKEEP]
    # eq. 27: lumped disturbance of the last step, d_{j-1} = E_j - A E_{j-1} - B U_{j-1}.  Only the first L
    # rows (the newest errors) can be non-zero: the other rows of the input-output error state are exact
    # shifts, whose estimate is exactly 0.0, so they stay at the 0.0 that reset() wrote
    for i in range(L):
        acc = E[i]
        for c in range(n):
            acc -= A[i, c] * Eold[c]
        for c in range(M):
            acc -= B[i, c] * U[c]
        dh[i] = acc
    if ib[I_PRED] == PRED_HOLD:
        # eq. 24 with the gain rows precomputed: dU = -(Kz Z + Kd d), Z = [E; U_prev]
        for m in range(M):
            acc = 0.0
            for c in range(n):
                acc += Kz[m, c] * E[c] + Kd[m, c] * dh[c]
            for c in range(M):
                acc += Kz[m, n + c] * U[c]
            yfb[m] = ukeep * U[m] - acc
    else:
        Kp, px = st.Kp, st.px
        _predict(ib[I_PRED], st.pc, px, dh, par[P_PMU], par[P_PDELTA])
        # eq. 24 with a predicted disturbance sequence: dU = -(Kz Z + Kp d->), d-> = (d_j .. d_{j+N-1})
        N = Kp.shape[1]
        for m in range(M):
            acc = 0.0
            for c in range(n):
                acc += Kz[m, c] * E[c]
            for c in range(M):
                acc += Kz[m, n + c] * U[c]
            for i in range(N):
                for l in range(L):
                    acc += Kp[m, i, l] * px[l, N - 1 - i]
            yfb[m] = ukeep * U[m] - acc
    for i in range(n):
        Eold[i] = E[i]


@_inline
def _mpsmc_applied_input(ib, st, L, M, n, on, lo, hi):
    """Remember the feedback input really applied (after the limits; none to an isolated actuator) as U (M,),
    and with the lines law step its parallel model on it."""
    U, y, yff, yfb, sat = st.U, st.y, st.yff, st.yfb, st.sat
    for m in range(M):
        u = yfb[m]
        if on and st.ah[m, A_ISO] != 0.0:  # isolated: no feedback input was applied
            u = 0.0
        elif sat[m] != 0.0:  # anti-windup: remember the feedback input that was really applied
            u = min(max(y[m] - yff[m] - (st.vh[m, 0] if on else 0.0), lo), hi)
        U[m] = u
    if ib[I_PRED] == PRED_LINES:
        _lines_model_step(st, L, M, n, ib[I_NAE])


@_inline
def _mpsmc_error_state(st, e, t, L, M, nae):
    """Advance the error state E with error row ``e[t]`` (not with the lines law, whose E is the parallel
    model, stepped at the output)."""
    E, hl = st.E, st.hl
    _shift_error_state(E, st.U, L, M, nae)
    for c in range(L):
        E[c] = e[t, c]
        if hl.shape[0] > 0 and hl[c, H_STATUS] != 0.0:
            # an isolated sensor: its newest error is the model's one-step prediction from the state before
            # the shift (Eold) and the last input, so its lumped disturbance estimate (eq. 27) stays 0
            acc = 0.0
            for j in range(st.Eold.shape[0]):
                acc += st.A[c, j] * st.Eold[j]
            for j in range(M):
                acc += st.B[c, j] * st.U[j]
            E[c] = acc
