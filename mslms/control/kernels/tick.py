"""One controller tick composed of its concerns, and the one writer of the divergence flag.

A tick is two halves.  ``_output`` takes the reference sample and gives the drive: the reference history,
the feedforward part (:mod:`.feedforward`, with the filtered reference of :mod:`.phasor` or the path model's
FIR), the feedback part (:mod:`.smc` or :mod:`.mpsmc`), the probe of online identification
(:mod:`.online_id`) and the drive at the actuators (:mod:`.actuators`).  ``_adapt`` takes the error the
drive left: sensor screening (:mod:`.health`), the watchdog, online identification and its refit
(:mod:`.online_id`, :mod:`.refit`), then the controller's own adaptation.  A concern that finds the
controller diverged returns a reason (:class:`~.codes.DivergenceReason`); only this module sets the flag
(:func:`_diverge`), and the specialised SISO loop (:mod:`.siso`) hands over through it too.

Sign convention (see :mod:`mslms.control`): e = d + S y, every update descends the gradient of that error.
"""

from __future__ import annotations

import numpy as np

from .actuators import _drive
from .codes import DIV_ERROR, DIV_REFERENCE, FB_MPSMC, FB_SMC, FF_NONE, ONL_OFF, PRED_LINES
from .common import _inline, _jit
from .feedforward import _feedforward_adapt, _feedforward_output
from .health import _screen, _watchdog
from .layout import I_DIV, I_DIVK, I_DIVWHY, I_HLTH, I_K, I_NISO, I_OACT, I_ONL, I_PRED, P_HI, P_LO, _cfg, _unpack
from .mpsmc import _mpsmc_applied_input, _mpsmc_error_state, _mpsmc_output
from .online_id import _online_model, _probe
from .smc import _smc_output, _smc_surface

# numba caches by file: this changes with any module of the package (.digest)
KERNELS_DIGEST = "bdd38eed9929f5c6"


@_inline
def _diverge(ib, st, why):
    """Stop the controller at this sample for reason ``why`` (a DivergenceReason): the flag, the sample, the
    reason; the drive to zero."""
    ib[I_DIV] = 1
    ib[I_DIVK] = ib[I_K]
    ib[I_DIVWHY] = why
    y = st.y
    for m in range(y.shape[0]):
        y[m] = 0.0


@_inline
def _zero_row(y_out, t, M):
    for m in range(M):
        y_out[t, m] = 0.0


@_jit
def _output(cfg, ib, st, r, t, y_out):
    """Drive for reference row ``r[t]`` (R,) into row ``y_out[t]`` (M,)."""
    M, R, T, L, Ls, H, ff, filt, fbl, n, _, has_lim = cfg
    if ib[I_DIV] != 0:
        _zero_row(y_out, t, M)
        return
    for q in range(R):
        if not np.isfinite(r[t, q]):
            _diverge(ib, st, DIV_REFERENCE)
            _zero_row(y_out, t, M)
            return
    if H > 0:  # the reference history: the feedforward's, and the cancelling filter's of online identification
        rbuf = st.rbuf
        for q in range(R):
            for i in range(H - 1, 0, -1):
                rbuf[q, i] = rbuf[q, i - 1]
            rbuf[q, 0] = r[t, q]
    if ff != FF_NONE:
        _feedforward_output(ib, st, L, M, R, T, Ls, filt)
    else:
        for m in range(M):
            st.yff[m] = 0.0
    if fbl == FB_SMC:
        _smc_output(st, M, L)
    elif fbl == FB_MPSMC:
        _mpsmc_output(ib, st, r, t, L, M, n)
    else:
        for m in range(M):
            st.yfb[m] = 0.0
    on = ib[I_ONL] != ONL_OFF and ib[I_OACT] != 0
    if on:  # the auxiliary noise of online identification: pushed into its history, added to the drive
        _probe(ib, st, M, Ls)
    why = _drive(st, M, has_lim, on)
    if why != 0:
        _diverge(ib, st, why)
        _zero_row(y_out, t, M)
        return
    if fbl == FB_MPSMC:
        _mpsmc_applied_input(ib, st, L, M, n, on, st.par[P_LO], st.par[P_HI])
    y = st.y
    for m in range(M):
        y_out[t, m] = y[m]


@_jit
def _adapt(cfg, ib, st, e, t):
    """Adapt with error row ``e[t]`` (L,); counts the sample even when diverged (global index).

    With sensor health monitoring the row is screened first (:func:`~.health._screen`) and the controller
    adapts on the screened copy, in which an isolated sensor reads 0."""
    if ib[I_DIV] == 0:
        if ib[I_HLTH] != 0:
            why = _screen(ib, st, e, t)
            if why != 0:
                _diverge(ib, st, why)
            else:
                ec = st.ec
                _adapt_live(cfg, ib, st, ec.reshape((1, ec.shape[0])), np.int64(0))
        else:
            _adapt_live(cfg, ib, st, e, t)
    ib[I_K] += 1


@_jit
def _adapt_live(cfg, ib, st, e, t):
    """The watchdog, online identification (the controller then adapts on the error less the model's estimate
    of the noise in it) and the controller's own adaptation, on a screened row."""
    L = cfg[3]
    ms = 0.0
    for l in range(L):
        v = e[t, l]
        if not np.isfinite(v):
            _diverge(ib, st, DIV_ERROR)
            return
        ms += v * v
    ms /= L - ib[I_NISO]  # isolated sensors read 0: the level of the healthy ones
    why = _watchdog(ib, st, ms, L)
    if why != 0:
        _diverge(ib, st, why)
        return
    if ib[I_ONL] != ONL_OFF and ib[I_OACT] != 0:
        why = _online_model(cfg, ib, st, e, t)
        if why != 0:
            _diverge(ib, st, why)
        else:
            eo = st.eo
            _adapt_control(cfg, ib, st, eo.reshape((1, eo.shape[0])), np.int64(0))
    else:
        _adapt_control(cfg, ib, st, e, t)


@_jit
def _adapt_control(cfg, ib, st, e, t):
    """The controller's own adaptation (feedforward weights, sliding surface, MPSMC error state) on row ``e[t]``."""
    M, _, _, L, _, _, ff, _, fbl, _, nae, _ = cfg
    if ff != FF_NONE:
        why = _feedforward_adapt(cfg, ib, st, e, t)
        if why != 0:
            _diverge(ib, st, why)
            return
    if fbl == FB_SMC:
        _smc_surface(st, e, t, L)
    elif fbl == FB_MPSMC and ib[I_PRED] != PRED_LINES:  # "lines": E is the parallel model, stepped in _output
        _mpsmc_error_state(st, e, t, L, M, nae)
    eprev = st.eprev
    for l in range(L):
        eprev[l] = e[t, l]


@_jit
def output(ib, fb, r, y_out):
    """Streaming: take reference sample ``r`` (R,) and write the drive (M,) into ``y_out``."""
    _output(_cfg(ib), ib, _unpack(ib, fb), r.reshape((1, r.shape[0])), np.int64(0), y_out.reshape((1, y_out.shape[0])))


@_jit
def adapt(ib, fb, e):
    """Streaming: adapt with the error ``e`` (L,) measured after the last drive."""
    _adapt(_cfg(ib), ib, _unpack(ib, fb), e.reshape((1, e.shape[0])), np.int64(0))


@_jit
def update(ib, fb, e, r, y_out):
    """Fused closed-loop tick: adapt with the error of the last drive, then give the next drive."""
    cfg, st = _cfg(ib), _unpack(ib, fb)
    _adapt(cfg, ib, st, e.reshape((1, e.shape[0])), np.int64(0))
    _output(cfg, ib, st, r.reshape((1, r.shape[0])), np.int64(0), y_out.reshape((1, y_out.shape[0])))


@_inline
def _path(fir, yh, y, d, e, t):
    L, M, n = fir.shape
    for m in range(M):
        for i in range(n - 1, 0, -1):
            yh[m, i] = yh[m, i - 1]
        yh[m, 0] = y[t, m]
    for l in range(L):
        acc = d[t, l]
        for m in range(M):
            for i in range(n):
                acc += fir[l, m, i] * yh[m, i]
        e[t, l] = acc


@_jit
def path_step(fir, yh, y, d, e_out):
    """True-plant FIR at signal level: push drive ``y`` (M,) into history ``yh`` (M, n), e = d + h * y."""
    _path(fir, yh, y.reshape((1, y.shape[0])), d.reshape((1, d.shape[0])), e_out.reshape((1, e_out.shape[0])), 0)
