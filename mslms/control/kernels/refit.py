"""The least-squares refit of an identification's record, a resumable stage machine beside the loop."""

from __future__ import annotations

import numpy as np

from .codes import RF_CG, RF_CHECK, RF_DIAG, RF_IDLE, RF_JUMP, RF_NOISE, RF_REFS, RF_START, RF_SWAP
from .common import _jit
from .layout import H_STATUS, N_RS, RS_DW, RS_ITEM, RS_ITER, RS_JUMP, RS_K, RS_SOLVED, RS_STAGE
from .refit_products import _dots4, _jump_sample, _jump_solve, _refit_row

# numba caches by file: this changes with any module of the package (.digest)
KERNELS_DIGEST = "bdd38eed9929f5c6"


@_jit
def _refit_slice(ow, og, sp, hl, M, L, R, Ls, w, rs, budget):
    """Advance the least-squares refit of one identification's record by about ``budget`` multiply-adds
    (all of it when ``budget`` <= 0); True once it has swapped a refit model in.

    The refit: per sensor l, over the K recorded samples s: e_l(s) = sum_m sum_i h_lm(i) v_m(s - i) + sum_q c_lq
    r_q(s) + interference.  The reference terms take up the tones at the referenced lines (the controller
    stood still, so they are steady), jointly with the path: no cancelling filter, so no notch in what the
    noise tells about the path at the lines; and no step size, so no model-length-over-step convergence
    time: the model's error is what the interference leaves in K samples (variance ~ M Ls / K over the
    noise's signal-to-interference ratio).  The normal equations (n = M Ls + R unknowns, shared by every
    sensor) are built exactly from the record, the noise-noise blocks by the recursion along their diagonals
    G(i, j) = G(i - 1, j - 1) + v(-i) v'(-j) - v(K - i) v'(K - j), and solved by conjugate gradients with a
    Jacobi preconditioner, warm-started from the model as it was when the refit began; the sensors' run side
    by side (:func:`_refit_row`).  A sensor isolated by health monitoring, or a solution that is not finite,
    keeps its model.  With ``rs[RS_JUMP]`` and every sensor solved, the feedforward weights' step on the same
    record follows (:func:`_jump_sample`, :func:`_jump_solve`).

    A real controller runs such a solve as a background task beside its sample loop, and swaps the model in
    when it is ready.  So does this: called once a tick, it does the work in items (a dot product over the
    record, a row of the matrix product, one sample of the weights' step) until the tick's budget is spent,
    and the new model and the weights' step take effect at the tick the last item ends.  That tick follows
    from the work alone, never from the wall clock: runs stay deterministic, chunked equals one shot, and
    every value is the bits of the refit done at once (``budget`` <= 0, the form the tests hold to numpy)."""
    n = M * Ls + R
    K = int(rs[RS_K])
    G = og
    b0 = Ls - 1  # row of window sample 0
    base = og.shape[0] - 4 * L - 2  # four vectors per sensor (x, r, p, z) from here
    sc = og[og.shape[0] - 2]  # [0, L): r.z; [L, 2L): |b|^2; [2L, 3L): iterating, then solved; [3L, 4L): set up
    tones = og[og.shape[0] - 1]
    nw = M * R
    all_at_once = not budget > 0.0
    spent = 0.0
    st = int(rs[RS_STAGE])
    it = int(rs[RS_ITEM])
    while st != RF_IDLE and (all_at_once or spent < budget):
        if st == RF_NOISE:  # the noise-noise blocks' first row (lags 0 .. Ls - 1) and column (1 .. Ls - 1), four a go
            nr, nc = (Ls + 3) // 4, (Ls + 2) // 4
            per = nr + nc
            cnt = M * M * per
            while it < cnt and (all_at_once or spent < budget):
                pair, g = it // per, it % per
                m, m2 = pair // M, pair % M
                if g < nr:  # row: G[m Ls, m2 Ls + j] = sum_s v_m(s) v_m2(s - j)
                    j0 = 4 * g
                    k = min(4, Ls - j0)
                    d = _dots4(ow, b0, K, m, 0, 0, m2, -j0, -1, k)
                    for t in range(k):
                        G[m * Ls, m2 * Ls + j0 + t] = d[t]
                else:  # column: G[m Ls + i, m2 Ls] = sum_s v_m(s - i) v_m2(s)
                    i0 = 1 + 4 * (g - nr)
                    k = min(4, Ls - i0)
                    d = _dots4(ow, b0, K, m, -i0, -1, m2, 0, 0, k)
                    for t in range(k):
                        G[m * Ls + i0 + t, m2 * Ls] = d[t]
                it += 1
                spent += RECORD_COST * k * K
            if it == cnt:
                st, it = RF_DIAG, 0
        elif st == RF_DIAG:  # the rest of each noise-noise block along its diagonals
            while it < M * M and (all_at_once or spent < budget):
                m, m2 = it // M, it % M
                for i in range(1, Ls):
                    for j in range(1, Ls):
                        G[m * Ls + i, m2 * Ls + j] = (
                            G[m * Ls + i - 1, m2 * Ls + j - 1]
                            + ow[b0 - i, m] * ow[b0 - j, m2]
                            - ow[b0 + K - i, m] * ow[b0 + K - j, m2]
                        )
                it += 1
                spent += Ls * Ls
            if it == M * M:
                st, it = RF_REFS, 0
        elif st == RF_REFS:  # noise-reference blocks (four lags a go), then the reference-reference block
            per = (Ls + 3) // 4
            cnt = R * M * per + R * R
            while it < cnt and (all_at_once or spent < budget):
                if it < R * M * per:
                    q, rest = it // (M * per), it % (M * per)
                    m, i0 = rest // per, 4 * (rest % per)
                    k = min(4, Ls - i0)
                    d = _dots4(ow, b0, K, m, -i0, -1, M + L + q, 0, 0, k)
                    for t in range(k):
                        G[m * Ls + i0 + t, M * Ls + q] = d[t]
                        G[M * Ls + q, m * Ls + i0 + t] = d[t]
                    spent += RECORD_COST * k * K
                else:
                    q, q2 = (it - R * M * per) // R, (it - R * M * per) % R
                    acc = 0.0
                    for s in range(K):
                        acc += ow[b0 + s, M + L + q] * ow[b0 + s, M + L + q2]
                    G[M * Ls + q, M * Ls + q2] = acc
                    spent += RECORD_COST * K
                it += 1
            if it == cnt:
                st, it = RF_START, 0
        elif st == RF_START:  # per sensor: right-hand side (into z, four lags a go) and warm start, |b|^2,
            # r = b - G x, z, p
            nb = (Ls + 3) // 4
            per = M * nb + R + n + 1
            while it < L * per and (all_at_once or spent < budget):
                l, a = it // per, it % per
                x, r, p, z = og[base + 4 * l], og[base + 4 * l + 1], og[base + 4 * l + 2], og[base + 4 * l + 3]
                if a == 0:
                    sc[2 * L + l] = 0.0
                    sc[3 * L + l] = 0.0
                    if hl.shape[0] > 0 and hl[l, H_STATUS] != 0.0:  # isolated: keeps its model
                        it = (l + 1) * per
                        continue
                if a < M * nb:
                    m, i0 = a // nb, 4 * (a % nb)
                    k = min(4, Ls - i0)
                    d = _dots4(ow, b0, K, m, -i0, -1, M + l, 0, 0, k)
                    for t in range(k):
                        z[m * Ls + i0 + t] = d[t]
                        x[m * Ls + i0 + t] = sp[l, m, i0 + t]
                    spent += RECORD_COST * k * K
                elif a < M * nb + R:
                    q = a - M * nb
                    acc = 0.0
                    for s in range(K):
                        acc += ow[b0 + s, M + L + q] * ow[b0 + s, M + l]
                    z[M * Ls + q] = acc
                    x[M * Ls + q] = 0.0
                    spent += RECORD_COST * K
                elif a < M * nb + R + n:
                    row = a - M * nb - R
                    if row == 0:
                        bb = 0.0
                        for c in range(n):
                            bb += z[c] * z[c]
                        sc[L + l] = bb
                    acc = 0.0
                    for c in range(n):
                        acc += G[row, c] * x[c]
                    r[row] = z[row] - acc
                    spent += n
                else:
                    rz = 0.0
                    for c in range(n):
                        z[c] = r[c] / G[c, c] if G[c, c] > 0.0 else r[c]
                        p[c] = z[c]
                        rz += r[c] * z[c]
                    sc[l] = rz
                    sc[2 * L + l] = 1.0
                    sc[3 * L + l] = 1.0
                    spent += n
                it += 1
            if it == L * per:
                st, it = RF_CG, 0
        elif st == RF_CG:  # item 0: who still iterates; items 1 .. n: the product's rows; item n + 1: the step
            while st == RF_CG and (all_at_once or spent < budget):
                if it == 0:
                    if rs[RS_ITER] >= REFIT_MAX_ITER:
                        st = RF_CHECK
                        break
                    going = False
                    for l in range(L):
                        if sc[2 * L + l] == 0.0:
                            continue
                        r = og[base + 4 * l + 1]
                        rr = 0.0
                        for a in range(n):
                            rr += r[a] * r[a]
                        if not rr > REFIT_TOL * REFIT_TOL * sc[L + l]:  # converged (or not finite: checked below)
                            sc[2 * L + l] = 0.0
                        else:
                            going = True
                    spent += L * n
                    if not going:
                        st = RF_CHECK
                        break
                    it = 1
                elif it <= n:
                    spent += _refit_row(G, og, base, L, n, sc, it - 1)
                    it += 1
                else:
                    for l in range(L):
                        if sc[2 * L + l] == 0.0:
                            continue
                        x, r, p, z = og[base + 4 * l], og[base + 4 * l + 1], og[base + 4 * l + 2], og[base + 4 * l + 3]
                        pq = 0.0
                        for a in range(n):
                            pq += p[a] * z[a]
                        if not pq > 0.0:
                            sc[2 * L + l] = 0.0
                            continue
                        rz = sc[l]
                        alpha = rz / pq
                        for a in range(n):
                            x[a] += alpha * p[a]
                            r[a] -= alpha * z[a]
                        rz_new = 0.0
                        for a in range(n):
                            z[a] = r[a] / G[a, a] if G[a, a] > 0.0 else r[a]
                            rz_new += r[a] * z[a]
                        beta = rz_new / rz
                        sc[l] = rz_new
                        for a in range(n):
                            p[a] = z[a] + beta * p[a]
                        spent += 6 * n
                    rs[RS_ITER] += 1.0
                    it = 0
            if st != RF_CG:
                it = 0
        elif st == RF_CHECK:  # which sensors' solutions are finite (sc[2L + l] now: solved); the tones' terms
            solved = 0
            for l in range(L):
                sc[2 * L + l] = 0.0
                if sc[3 * L + l] == 0.0:
                    continue
                x = og[base + 4 * l]
                ok = True
                for a in range(M * Ls):
                    if not np.isfinite(x[a]):
                        ok = False
                if ok:
                    solved += 1
                    sc[2 * L + l] = 1.0
                    for q in range(R):
                        tones[l * R + q] = x[M * Ls + q]
            spent += L * n
            rs[RS_SOLVED] = solved
            rs[RS_DW] = 0.0
            st = RF_JUMP if rs[RS_JUMP] != 0.0 and solved == L else RF_SWAP
            it = 0
        elif st == RF_JUMP:  # item 0: clear; items 1 .. K - Ls + 1: one sample each; the last: the solve
            last = K - Ls + 2
            while it <= last and (all_at_once or spent < budget):
                if it == 0:
                    for a in range(nw + 1):
                        for c in range(nw):
                            G[a, c] = 0.0
                    spent += nw * nw
                elif it < last:
                    spent += _jump_sample(ow, og, base, M, L, R, Ls, Ls - 2 + it)
                else:
                    rs[RS_DW] = 1.0 if _jump_solve(og, nw) else 0.0
                    spent += nw * nw * nw
                it += 1
            if it > last:
                st, it = RF_SWAP, 0
        else:  # RF_SWAP: the refit model and the weights' step take effect
            for l in range(L):
                if sc[2 * L + l] != 0.0:
                    x = og[base + 4 * l]
                    for m in range(M):
                        for i in range(Ls):
                            sp[l, m, i] = x[m * Ls + i]
            if rs[RS_DW] != 0.0:
                dw = og[nw + 1]
                for m in range(M):
                    for q in range(R):
                        w[m, q, 0] += dw[m * R + q]
            rs[RS_STAGE] = RF_IDLE
            rs[RS_ITEM] = 0.0
            return rs[RS_SOLVED] > 0.0
    rs[RS_STAGE] = st
    rs[RS_ITEM] = it
    return False


# the refit: least squares over an identification's record needs at least this many samples per unknown,
# and its conjugate gradients stop at this relative residual (or after so many iterations)
REFIT_MIN_RATIO, REFIT_TOL, REFIT_MAX_ITER = 1.5, 1e-10, 400
# the refit's work per tick is counted in multiply-adds, those of products over the record's columns (strided
# reads) twice: measured 1.4 ns each against 0.5-0.7 for the rows of the normal equations and the weights' step
RECORD_COST = 2


def _refit(ow, og, sp, hl, M, L, R, Ls, K, w, jump):
    """The whole refit of a record of ``K`` samples at once (:func:`_refit_slice` with no budget), for Python
    callers: the model into ``sp`` (L, M, Ls), with ``jump`` the weights' step into ``w``; whether any
    sensor's model was refit."""
    rs = np.zeros(N_RS)
    rs[RS_STAGE] = RF_NOISE
    rs[RS_K] = K
    rs[RS_JUMP] = 1.0 if jump else 0.0
    return _refit_slice(ow, og, sp, hl, M, L, R, Ls, w, rs, 0.0)
