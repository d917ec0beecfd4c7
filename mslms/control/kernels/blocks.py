"""The block loops: the general one, and which specialised loop a block starts with."""

from __future__ import annotations

from .codes import FB_NONE, FF_LMS, LOOP_GENERAL, LOOP_SISO, LOOP_SISO_LMS, ONL_OFF
from .common import _inline, _jit, _record
from .feedforward import SISO_RULES
from .layout import (
    I_DIV,
    I_FB,
    I_FF,
    I_FILT,
    I_HAS_LIM,
    I_HLTH,
    I_L,
    I_M,
    I_ONL,
    I_R,
    P_LEAK,
    P_MU,
    S_PAR,
    S_W,
    _cfg,
    _sec,
    _unpack,
)
from .siso import _siso_any, _siso_lms
from .tick import _adapt, _output, _path

# numba caches by file: this changes with any module of the package (.digest)
KERNELS_DIGEST = "bdd38eed9929f5c6"


@_jit
def _run_general(cfg, ib, st, io, record_every, nxt, t0, nrec):
    """The general block loop (the streaming calls' per-sample code) from block index ``t0`` on."""
    r, d, fir, yh, y_out, e_out, w_out, wflat = io
    for t in range(t0, r.shape[0]):
        _output(cfg, ib, st, r, t, y_out)
        _path(fir, yh, y_out, d, e_out, t)
        _adapt(cfg, ib, st, e_out, t)
        if t == nxt:
            _record(wflat, w_out, nrec)
            nrec += 1
            nxt += record_every
    return nrec


@_inline
def _siso_rule(ff):
    """Whether feedforward rule ``ff`` has the specialised SISO loop (one of ``SISO_RULES``)."""
    for rule in SISO_RULES:
        if ff == rule:
            return True
    return False


@_inline
def _block_loop(ib, par):
    """Which block loop (a ``BlockLoop`` code) a block of this controller starts with."""
    if ib[I_ONL] != ONL_OFF:  # online identification runs in the general loop only
        return LOOP_GENERAL
    if ib[I_M] != 1 or ib[I_R] != 1 or ib[I_L] != 1 or not _siso_rule(ib[I_FF]) or ib[I_FB] != FB_NONE:
        return LOOP_GENERAL
    if ib[I_HLTH] != 0:  # sensor health screening runs in the general loop only
        return LOOP_GENERAL
    if ib[I_FF] == FF_LMS and ib[I_FILT] == 0 and ib[I_HAS_LIM] == 0 and 1.0 - par[P_MU] * par[P_LEAK] == 1.0:
        return LOOP_SISO_LMS
    return LOOP_SISO


@_jit
def block_loop(ib, fb):
    """The loop :func:`run_block` starts a block of this controller with (``LOOP_*``; a diverged one runs
    the general loop, whose per-sample cost after a divergence is small)."""
    return _block_loop(ib, _sec(ib, fb, S_PAR))


@_jit
def run_block(ib, fb, r, d, fir, yh, y_out, e_out, w_out, record_every, k0):
    """Run output / plant / adapt over a block; record flattened weights every ``record_every``.

    The same inlined per-sample code as the streaming calls, on views built once; a SISO pure feedforward
    (lms, nlms, fxlms, sm-lms1) runs its specialised loop :func:`_run_siso` until the block ends or its
    watchdog trips, the same bits.  ``k0`` is the global index of the block's first sample so that chunked
    runs record the same rows.  Returns the number of weight rows written.
    """
    cfg, st = _cfg(ib), _unpack(ib, fb)
    io = (r, d, fir, yh, y_out, e_out, w_out, _sec(ib, fb, S_W))
    nxt = (-k0) % record_every  # the next block index whose weights are recorded
    nrec = 0
    t0 = 0
    kind = _block_loop(ib, st.par) if ib[I_DIV] == 0 else LOOP_GENERAL
    if kind == LOOP_SISO_LMS:  # the LMS of the paper, compiled alone
        t0, nxt, nrec = _siso_lms(cfg, ib, st, io, record_every, nxt)
    elif kind == LOOP_SISO:
        filt, lim = ib[I_FILT] != 0, ib[I_HAS_LIM] != 0
        leak = 1.0 - st.par[P_MU] * st.par[P_LEAK] != 1.0
        t0, nxt, nrec = _siso_any(cfg, ib, st, io, record_every, nxt, ib[I_FF], filt, lim, leak)
    return _run_general(cfg, ib, st, io, record_every, nxt, t0, nrec)


@_jit
def run_block_general(ib, fb, r, d, fir, yh, y_out, e_out, w_out, record_every, k0):
    """:func:`run_block` without the specialised loops: the reference the tests hold them to, bit for bit."""
    io = (r, d, fir, yh, y_out, e_out, w_out, _sec(ib, fb, S_W))
    return _run_general(_cfg(ib), ib, _unpack(ib, fb), io, record_every, (-k0) % record_every, 0, 0)
