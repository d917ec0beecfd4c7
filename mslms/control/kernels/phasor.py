"""The filtered reference from the path model's complex gain (``reference_filter = "phasor"``)."""

from __future__ import annotations

import numpy as np

from .common import _jit

# numba caches by file: this changes with any module of the package (.digest)
KERNELS_DIGEST = "bdd38eed9929f5c6"


#: the phasor filtered reference refreshes a pair's gains when its frequency has moved by more than this over
#: the model's length (rad/sample times taps): the first-order expansion in between is then off by at most
#: (PHASOR_SPAN)^2 / 2 = 5e-7 of the gains' scale (G'' is at most Ls^2 times the taps' absolute sum)
PHASOR_SPAN = 1e-3


@_jit
def _phasor_gains(sp, phg, phc, p, w, L, M, Ls):
    """G_lm(w) = sum_i sp[l, m, i] e^{-j w i} and its derivative in w, G'_lm(w) = sum_i -j i sp[l, m, i]
    e^{-j w i}, of every path, into ``phg[p]`` as (Re G, Im G, Re G', Im G')."""
    for i in range(Ls):
        phc[i, 0] = np.cos(w * i)
        phc[i, 1] = np.sin(w * i)
    for l in range(L):
        for m in range(M):
            gr = gi = dr = di = 0.0
            for i in range(Ls):
                g = sp[l, m, i]
                c, s = phc[i, 0], phc[i, 1]
                gr += g * c
                gi -= g * s
                dr -= i * g * s
                di -= i * g * c
            phg[p, l, m, 0] = gr
            phg[p, l, m, 1] = gi
            phg[p, l, m, 2] = dr
            phg[p, l, m, 3] = di


@_jit
def _phasor_reference(st, L, M, P, Ls):
    """The newest filtered reference xf[:, :, :, 0] from the path model's complex gain, for references that
    come in sine/cosine pairs (columns 2p, 2p + 1: sin(theta_p), cos(theta_p)).

    A sinusoid through an FIR in steady state is the sinusoid scaled and shifted by the FIR's complex gain G
    at its frequency w: sum_i g_i sin(theta - w i) = Re G sin(theta) + Im G cos(theta), and
    sum_i g_i cos(theta - w i) = Re G cos(theta) - Im G sin(theta), with G = sum_i g_i e^{-j w i}.  Two
    multiply-adds per path and reference instead of the model's Ls taps.  Each pair's frequency is the phase
    step of its newest two samples (the tachometer's instantaneous frequency), and G at it is G(w0) + G'(w0)
    (w - w0) from the gains of the last refresh at w0, refreshed once w has moved PHASOR_SPAN / Ls from w0.
    Exact for a steady tone; for a moving one it differs from the FIR by what the frequency did within the
    model's length (the FIR's output holds the tone's past phases, this the present frequency)."""
    rbuf, xf, sp, phg, phw, phc = st.rbuf, st.xf, st.sp, st.phg, st.phw, st.phc
    span = PHASOR_SPAN / Ls
    for p in range(P):
        s0, c0 = rbuf[2 * p, 0], rbuf[2 * p + 1, 0]
        s1, c1 = rbuf[2 * p, 1], rbuf[2 * p + 1, 1]
        w = np.arctan2(s0 * c1 - c0 * s1, c0 * c1 + s0 * s1)  # theta_k - theta_{k-1}
        if phw[p, 1] == 0.0 or abs(w - phw[p, 0]) > span:
            _phasor_gains(sp, phg, phc, p, w, L, M, Ls)
            phw[p, 0] = w
            phw[p, 1] = 1.0
        dw = w - phw[p, 0]
        for l in range(L):
            for m in range(M):
                gr = phg[p, l, m, 0] + dw * phg[p, l, m, 2]
                gi = phg[p, l, m, 1] + dw * phg[p, l, m, 3]
                xf[l, m, 2 * p, 0] = gr * s0 + gi * c0
                xf[l, m, 2 * p + 1, 0] = gr * c0 - gi * s0
