"""The refit's arithmetic: the matrix rows of its conjugate gradients and the feedforward weights' step."""

from __future__ import annotations

import numpy as np

from .common import _four, _inline, _jit

# numba caches by file: this changes with any module of the package (.digest)
KERNELS_DIGEST = "bdd38eed9929f5c6"


@_inline
def _refit_row(G, og, base, L, n, sc, a):
    """Row ``a`` of z_l = G p_l for every sensor l still iterating (``sc[2L + l]``), four sensors to a pass.

    Each entry sums G[a, c] p_l[c] over c in order from 0.0, as a product of its own would, so every sensor's
    iterates are the bits it gets alone; four independent sums per pass over a row keep the adder busy (a
    single sum waits on each addition) and read G once for four sensors.  Returns the multiply-adds done."""
    l = 0
    done = 0
    while l < L:
        i0 = i1 = i2 = i3 = -1
        k = 0
        while l < L and k < 4:
            if sc[2 * L + l] != 0.0:
                if k == 0:
                    i0 = l
                elif k == 1:
                    i1 = l
                elif k == 2:
                    i2 = l
                else:
                    i3 = l
                k += 1
            l += 1
        if k == 0:
            break
        # a missing member repeats the first: computed, not written
        i1 = i1 if k > 1 else i0
        i2 = i2 if k > 2 else i0
        i3 = i3 if k > 3 else i0
        p0, p1, p2, p3 = og[base + 4 * i0 + 2], og[base + 4 * i1 + 2], og[base + 4 * i2 + 2], og[base + 4 * i3 + 2]
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        s3 = 0.0
        for c in range(n):
            g = G[a, c]
            s0 += g * p0[c]
            s1 += g * p1[c]
            s2 += g * p2[c]
            s3 += g * p3[c]
        og[base + 4 * i0 + 3, a] = s0
        if k > 1:
            og[base + 4 * i1 + 3, a] = s1
        if k > 2:
            og[base + 4 * i2 + 3, a] = s2
        if k > 3:
            og[base + 4 * i3 + 3, a] = s3
        done += k * n
    return done


JUMP_RIDGE = 3e-2  # the weights' step: ridge relative to the mean diagonal of its normal equations


@_inline
def _dots4(ow, r0, K, ca, sa, da, cb, sb, db, k):
    """Up to four dot products over a record's K samples, side by side: the t-th (t < k) is
    sum_s ow[r0 + s + sa + t da, ca] ow[r0 + s + sb + t db, cb], each summed over s in order from 0.0 (the bits
    of a product of its own); four independent sums keep the adder busy where one waits on each addition.  A
    missing member (t >= k) repeats the first: computed, not returned."""
    a1 = sa + da if k > 1 else sa
    a2 = sa + 2 * da if k > 2 else sa
    a3 = sa + 3 * da if k > 3 else sa
    b1 = sb + db if k > 1 else sb
    b2 = sb + 2 * db if k > 2 else sb
    b3 = sb + 3 * db if k > 3 else sb
    s0 = s1 = s2 = s3 = 0.0
    for s in range(K):
        r = r0 + s
        s0 += ow[r + sa, ca] * ow[r + sb, cb]
        s1 += ow[r + a1, ca] * ow[r + b1, cb]
        s2 += ow[r + a2, ca] * ow[r + b2, cb]
        s3 += ow[r + a3, ca] * ow[r + b3, cb]
    return s0, s1, s2, s3


@_inline
def _jump_sample(ow, og, base, M, L, R, Ls, s):
    """Sample ``s`` of the weights' step (:func:`_jump_solve`): the filtered reference x_lmq(s) through the
    refit model (the solution rows of ``og``; four references a go, each summed over the taps in order),
    added to the step's normal equations; returns the work."""
    G = og
    nw = M * R
    tones = og[og.shape[0] - 1]
    xs = og[nw + 1]  # x_lmq(s) of one sample, (L, M, R) flat
    r0 = Ls - 1 + s  # the record's row of sample s
    c0 = M + L  # the references' first column
    for l in range(L):
        x = og[base + 4 * l]
        for m in range(M):
            for q0 in range(0, R, 4):
                k, q1, q2, q3 = _four(q0, R)
                a0 = a1 = a2 = a3 = 0.0
                for i in range(Ls):
                    h = x[m * Ls + i]
                    a0 += h * ow[r0 - i, c0 + q0]
                    a1 += h * ow[r0 - i, c0 + q1]
                    a2 += h * ow[r0 - i, c0 + q2]
                    a3 += h * ow[r0 - i, c0 + q3]
                j = (l * M + m) * R + q0
                xs[j] = a0
                if k > 1:
                    xs[j + 1] = a1
                if k > 2:
                    xs[j + 2] = a2
                if k > 3:
                    xs[j + 3] = a3
    for l in range(L):
        tl = 0.0
        for q in range(R):
            tl += tones[l * R + q] * ow[r0, c0 + q]
        for a in range(nw):
            xa = xs[l * nw + a]
            G[nw, a] += xa * tl
            for c in range(a + 1):
                G[a, c] += xa * xs[l * nw + c]
    return L * nw * Ls + L * nw * (nw + 1) // 2


@_jit
def _jump_solve(og, nw):
    """The feedforward weights' least-squares step on an identification's record, through the refit model,
    into row ``nw + 1`` of ``og``; False when it is not to be taken.

    While the controller stood still the error held the tones sum_q c_lq r_q(s) (the refit's reference
    terms, the last row of ``og``: the disturbance and the still controller's output through the path).  A
    change dw of the weights' newest taps adds sum_mq dw_mq x_lmq(s) at sensor l, x_lmq = ŝ_lm * r_q the
    filtered reference through the refit model.  The dw that minimises the recorded tones plus that change
    over the record (ridge ``JUMP_RIDGE`` times the mean diagonal, which keeps the path's weak directions at
    the lines from taking large weights) is added to the weights at the swap: one Gauss-Newton step, the
    controller then adapts from there.  Not taken when its normal equations (summed by
    :func:`_jump_sample`) are not positive definite or the step is not finite."""
    G = og
    tr = 0.0
    for a in range(nw):
        tr += G[a, a]
    if not tr > 0.0:
        return False
    ridge = JUMP_RIDGE * tr / nw
    # Cholesky of the lower triangle in place (A = C C'), then C C' dw = -g
    for a in range(nw):
        G[a, a] += ridge
    for j in range(nw):
        d = G[j, j]
        for k in range(j):
            d -= G[j, k] * G[j, k]
        if not d > 0.0:
            return False
        d = np.sqrt(d)
        G[j, j] = d
        for i in range(j + 1, nw):
            acc = G[i, j]
            for k in range(j):
                acc -= G[i, k] * G[j, k]
            G[i, j] = acc / d
    dw = og[nw + 1]  # reuses the per-sample row
    for i in range(nw):
        acc = -G[nw, i]
        for k in range(i):
            acc -= G[i, k] * dw[k]
        dw[i] = acc / G[i, i]
    for i in range(nw - 1, -1, -1):
        acc = dw[i]
        for k in range(i + 1, nw):
            acc -= G[k, i] * dw[k]
        dw[i] = acc / G[i, i]
    for i in range(nw):
        if not np.isfinite(dw[i]):
            return False
    return True
