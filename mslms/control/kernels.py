"""Compiled per-sample kernels shared by every controller of the library.

A controller's whole state lives in two flat buffers: ``ib`` (int64: sizes, mode flags, counters and the
offsets of the float sections) and ``fb`` (float64: parameters, weights, histories, MPSMC design). Passing
two arrays keeps a streaming call from Python near one microsecond, and the block form runs the very same
``output`` / ``adapt`` functions in a compiled loop, so both forms give the same bits.

Sign convention (see :mod:`mslms.control`): e = d + S y, every update descends the gradient of that error.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

# No reference counting inside the kernels: they never allocate, and NRT's atomic incref/decref on every
# array handed to an inlined per-sample function would cost more than the arithmetic (measured 4-40x).
_jit = njit(cache=True, _nrt=False, nogil=True)  # nogil: the viewer draws while the sim thread runs
# Small helpers are inlined in numba's IR; the per-sample bodies (_output, _adapt and what they call) are
# compiled once as functions of their own, which every entry point calls (LLVM still inlines across them
# where it pays): inlined at the IR level, each caller typed and compiled its own copy, _adapt_live twice
# inside _adapt, and a fresh clone spent 4-5 minutes per entry point compiling (measured 538 s for the block
# and streaming forms; 77 s now).  Call them with int64 scalars, never a literal (``np.int64(0)``, not
# ``0``): a literal argument compiles a specialisation of its own (tests/test_compile_once.py).
_inline = njit(cache=True, _nrt=False, nogil=True, inline="always")

# ---- integer slots -------------------------------------------------------------------------------------
I_M, I_R, I_T, I_L, I_LS, I_H = 0, 1, 2, 3, 4, 5  # actuators, references, taps, sensors, model taps, ref hist
I_FF, I_FILT, I_FB = 6, 7, 8  # feedforward rule, filtered-x flag, feedback law
I_N, I_NAE, I_HAS_LIM = 9, 10, 11  # MPSMC error-state size, its error lags, output limits on
I_DIV, I_DIVK, I_DIVWHY = 12, 13, 14  # divergence flag, sample index, reason code
I_K, I_NREF, I_NREFMAX = 15, 16, 17  # samples adapted, samples in the watchdog's reference window
I_PRED, I_PORD, I_HOR = 18, 19, 20  # MPSMC disturbance predictor: kind, order p, horizon N
I_NLINE = 21  # MPSMC "lines" predictor: number of modelled lines K (oscillator state 2 K per sensor)
I_HLTH, I_NISO = 22, 23  # sensor health monitoring on; sensors isolated now
I_ONL, I_OSEED, I_OTH = 24, 25, 26  # online path identification: scheme, noise seed, cancelling-filter taps
I_OACT = 27  # online identification active (1) or paused (0: no noise, the model held)
I_OWIN = 28  # the refit's record: samples of one identification it holds (0: no least-squares refit)
I_OJUMP = 29  # the refit also solves the feedforward weights on its record (1) or leaves them to adapt (0)
I_PHP = 30  # the filtered reference from the path's complex gain: sine/cosine reference pairs P (0: the FIR)
I_OFF = 31  # offsets of the float sections start here

# feedforward rules
FF_NONE, FF_LMS, FF_NLMS, FF_SMLMS1 = 0, 1, 2, 3
# feedback laws
FB_NONE, FB_SMC, FB_MPSMC = 0, 1, 2
# MPSMC disturbance predictors over the horizon: eq. 26's hold, an AR predictor adapted online by NLMS,
# a fixed linear predictor (coefficients set at design time), and the output-disturbance (parallel-model)
# law with an oscillator bank at known lines (a different state: see the FB_MPSMC branch of ``_output``)
PRED_HOLD, PRED_AR, PRED_FIXED, PRED_LINES = 0, 1, 2, 3
# online control-path identification (:mod:`mslms.control.online`): off; Eriksson's (constant auxiliary
# noise, the modelling error is the whole error less the model's noise estimate); "cleaned" (a cancelling
# filter on the reference removes the disturbance and the control signal from the modelling error, the noise
# power and the modelling step are scheduled on the modelling and control errors against their floors)
ONL_OFF, ONL_ERIKSSON, ONL_CLEANED = 0, 1, 2

# ---- float sections ------------------------------------------------------------------------------------
#: The controller's state as typed views of ``fb``, one field per float section, in section order (the
#: section constants S_* below are the field indices).  Shapes: :func:`_shapes`, the one layout definition.
State = namedtuple(
    "State",
    [
        "par",  # parameters and watchdog state (N_PAR,)
        "w",  # adaptive weights (M, R, T)
        "rbuf",  # reference history (R, H)
        "xf",  # filtered-reference history (L, M, R, T), filtered-x only
        "sp",  # path model FIR (L, M, Ls), filtered-x only
        "eprev",  # last error (L,)
        "y",  # drive (M,)
        "yff",  # feedforward part (M,)
        "yfb",  # feedback part (M,)
        "sat",  # saturation flags (M,)
        "gam",  # sliding-mode direction (M, L)
        "s",  # sliding surface (L,)
        "E",  # MPSMC error state (n,); the parallel model's state X with predictor "lines"
        "Eold",  # the previous error state (n,)
        "U",  # MPSMC input of the last tick (M,)
        "Kz",  # eq. 24 gain rows on [E; U] (M, n + M)
        "Kd",  # eq. 24 gain rows on the held disturbance (M, n)
        "A",  # error-state model (n, n)
        "B",  # (n, M)
        "dh",  # lumped disturbance estimate (n,), or the sensor disturbance (L,) with "lines"
        "Kp",  # gains on a predicted disturbance sequence (M, N, L)
        "pc",  # AR predictor coefficients (L, p)
        "px",  # AR predictor history and horizon (L, N + p)
        "Kx",  # "lines": model-state gain (M, n)
        "Kdx",  # "lines": oscillator-state gain (M, L, 2K)
        "ocs",  # "lines": cos, sin of each line's rotation per sample (K, 2)
        "okg",  # "lines": steady-state Kalman gain (2K,)
        "xo",  # "lines": oscillator prior (L, 2K)
        "xfo",  # "lines": its filtered estimate (L, 2K)
        "hl",  # sensor health, one row per sensor (L, N_HL), health monitoring only
        "ec",  # the error as adapted on: isolated sensors read 0 (L,), health monitoring only
        "vh",  # auxiliary noise history (M, Ls), online identification only
        "hw",  # cancelling filter on the reference (L, R, Th), "cleaned" online identification only
        "eo",  # the error less the model's estimate of the noise in it (L,), online identification only
        "os",  # online identification settings and state (N_OS,)
        "ah",  # actuator health, one row per actuator (M, N_AH), online identification only
        "ow",  # the refit's record of one identification: noise, error, reference rows (Ls - 1 + I_OWIN, M + L + R)
        # the refit's normal equations (n = M Ls + R) or the weight step's (M R + 2 rows), then four conjugate-
        # gradient vectors per sensor, a row of per-sensor scalars and the tones' row:
        # (max(n, M R + 2) + 4 L + 2, max(n, L M R, 4 L))
        "og",
        # the filtered reference from the path model's complex gain at each reference pair's frequency
        # (``reference_filter = "phasor"``, :func:`_phasor_reference`): per pair and path G(w0), G'(w0) as
        # (Re G, Im G, Re G', Im G'), (P, L, M, 4); per pair w0 (rad/sample) and whether they are set, (P, 2);
        # scratch cos(w i), sin(w i) of the model's taps, (Ls, 2)
        "phg",
        "phw",
        "phc",
    ],
)
(
    S_PAR,
    S_W,
    S_RBUF,
    S_XF,
    S_SP,
    S_EPREV,
    S_Y,
    S_YFF,
    S_YFB,
    S_SAT,
    S_GAM,
    S_S,
    S_E,
    S_EOLD,
    S_U,
    S_KZ,
    S_KD,
    S_A,
    S_B,
    S_DH,
    S_KP,
    S_PC,
    S_PX,
    S_KX,
    S_KDX,
    S_OCS,
    S_OKG,
    S_XO,
    S_XFO,
    S_HL,
    S_EC,
    S_VH,
    S_HW,
    S_EO,
    S_OS,
    S_AH,
    S_OW,
    S_OG,
    S_PHG,
    S_PHW,
    S_PHC,
) = range(len(State._fields))
N_SECTIONS = len(State._fields)
N_INT = I_OFF + N_SECTIONS + 1

# ---- parameter slots inside S_PAR ----------------------------------------------------------------------
P_MU, P_LEAK, P_ALPHA, P_GAIN, P_EPS, P_DELTA = 0, 1, 2, 3, 4, 5
P_LO, P_HI, P_WLIM, P_GROWTH2, P_FASTC, P_DRVLIM = 6, 7, 8, 9, 10, 11
P_MSF, P_MSREF = 12, 13  # watchdog state: fast mean-square error, reference level
P_PMU, P_PDELTA = 14, 15  # predictor: NLMS step, regularisation of its normalisation
P_UKEEP = 16  # MPSMC: U_j = ukeep U_{j-1} + dU_j (1 - input leak)
P_STUCKN, P_RECOVN, P_ISOLR = 17, 18, 19  # sensor health: repeats = stuck, clean samples to recover, level ratio
N_PAR = 20

# ---- sensor health (section S_HL, one row per sensor) -----------------------------------------------
H_STATUS, H_REASON, H_STUCK, H_CLEAN, H_LAST, H_MS, H_REF, H_NISO, H_FIRST, H_CHANGE = range(10)
N_HL = 10

# ---- online identification (section S_OS): settings, then state ------------------------------------
O_SIGMA, O_MUMAX, O_MUMIN, O_HMU, O_PC, O_RISE, O_BETA, O_G2MIN, O_KAPPA, O_DEAD, O_GC = range(11)
O_HOLDN, O_EPS, O_IDN = 11, 12, 13  # settings: hold-off before the large step; irreducible share; its budget
O_RWORK = 14  # setting: the refit's work per tick, multiply-adds (0: all of it in the tick it starts)
O_G2, O_PF, O_PE, O_PSV, O_FLF, O_FLE, O_RHO, O_MUS, O_S2, O_INIT, O_RHOF, O_CSC, O_HOLD, O_PFS = range(15, 29)
O_STILL, O_SETTLE, O_BUD = 29, 30, 31
O_NW = 32  # samples of the present identification in the refit's record
O_QUIET = 33  # samples the noise stays at its lowest level after a refit
O_NREFIT, O_REFITK = 34, 35  # refits so far; samples in the last one's record
O_RS = 36  # the refit in progress (N_RS slots: stage, item, ..., see RS_*)
# the refit's stages (RS_STAGE): the normal equations' noise-noise first rows and columns, their diagonals, the
# noise-reference and reference-reference blocks, each sensor's right-hand side and start, the conjugate-
# gradient iterations, the solution's check, the weights' step, and the swap
RF_IDLE, RF_NOISE, RF_DIAG, RF_REFS, RF_START, RF_CG, RF_CHECK, RF_JUMP, RF_SWAP = range(9)
# the refit's progress (in ``os`` from O_RS; :func:`_refit` keeps it in an array of its own): stage, item within
# the stage, conjugate-gradient iterations, the record's samples, the weights' step asked (1), the step found
# (1), sensors solved
RS_STAGE, RS_ITEM, RS_ITER, RS_K, RS_JUMP, RS_DW, RS_SOLVED = range(7)
N_RS = 7
N_OS = O_RS + N_RS
# the refit: least squares over an identification's record needs at least this many samples per unknown,
# and its conjugate gradients stop at this relative residual (or after so many iterations)
REFIT_MIN_RATIO, REFIT_TOL, REFIT_MAX_ITER = 1.5, 1e-10, 400
JUMP_RIDGE = 3e-2  # the weights' step: ridge relative to the mean diagonal of its normal equations
# the refit's work per tick is counted in multiply-adds, those of products over the record's columns (strided
# reads) twice: measured 1.4 ns each against 0.5-0.7 for the rows of the normal equations and the weights' step
RECORD_COST = 2
SHARE_MIN = 0.2  # the least share of the modelling error the modelling step takes as the noise's
PROJ_TRIGGER = 0.3  # |E[f ŝv]| / E[ŝv²] above this: the model is wrong along its own direction (> -10 dB)
# the same per actuator, |E[f ŝv_m]| / E[ŝv_m²]: higher, since one column's projection is the noisier, and a
# model only -11 dB good after a plant change reaches 0.3 on a column (measured), while a stack whose path is
# gone gives 1
PROJ_TRIGGER_ACT = 0.6
O_FIRST_STATE = O_G2

# ---- actuator health (section S_AH, one row per actuator; online identification only) ----------------
# isolated (1: the supervisor found its path gone: no control drive, the full noise level to see it come
# back); the mean of f * ŝv_m and of ŝv_m² over the sensors (the model's projection per actuator); scratch
A_ISO, A_FS, A_SS, A_C, A_FSN, A_SSN = range(6)
N_AH = 6
COLUMN_MIN = 1e-3  # a column carrying less of the model's noise estimate (per actuator) is not judged by it
#: why a sensor was isolated (H_REASON)
SENSOR_REASONS = {1: "non-finite reading", 2: "stuck (the same reading repeated)", 3: "implausible level"}

#: the slots filled from a controller's parameters: (slot, parameter name, value when it has no such
#: parameter, map from the parameter's value to the slot's); the other slots are limits, watchdog settings
#: and watchdog state
PARAM_SLOTS = (
    (P_MU, "mu", 0.0, None),
    (P_LEAK, "leakage", 0.0, None),
    (P_ALPHA, "alpha", 1.0, None),
    (P_GAIN, "gain", 0.0, None),
    (P_EPS, "epsilon", 1.0, None),
    (P_DELTA, "delta", 0.0, None),
    (P_PMU, "predictor_mu", 0.0, None),
    (P_UKEEP, "input_leak", 0.0, lambda leak: 1.0 - leak),
)

# ---- divergence reasons --------------------------------------------------------------------------------
DIV_REASONS = {
    1: "non-finite error input",
    2: "non-finite weights or state",
    3: "weights ran away (|w| above weight_limit)",
    4: "error grew above the watchdog's growth limit over its starting level",
    5: "drive non-finite or ran away",
    6: "non-finite reference input",
    7: "every error sensor failed (all isolated)",
    8: "the online control-path model ran away (non-finite)",
    9: "every actuator failed (all isolated by the actuator supervisor)",
}


@_inline
def _sec(ib, fb, s):
    return fb[ib[I_OFF + s] : ib[I_OFF + s + 1]]


@_inline
def _shapes(ib):
    """The shape of every float section (section order) from the sizes and modes in ``ib``: the one layout
    definition, used by :func:`_unpack` here and, through :func:`section_shapes`, to size the buffer."""
    M, R, T, L, Ls, H = ib[I_M], ib[I_R], ib[I_T], ib[I_L], ib[I_LS], ib[I_H]
    n = ib[I_N]
    lf = L if ib[I_FILT] != 0 else 0  # filtered-x histories
    on = ib[I_ONL] != ONL_OFF
    lsp = L if lf or on else 0  # the path model: filtered-x, or identified online
    mo = M if on else 0
    lc = L if ib[I_ONL] == ONL_CLEANED else 0
    smc = ib[I_FB] == FB_SMC
    lines = ib[I_PRED] == PRED_LINES  # output-disturbance law: its own gains, no increment-form state
    mk = M if n > 0 and not lines else 0
    pl = L if ib[I_PRED] != PRED_HOLD and not lines else 0
    N, p = ib[I_HOR], ib[I_PORD]
    ml = M if lines else 0
    ll = L if lines else 0
    k2 = 2 * ib[I_NLINE]
    lh = L if ib[I_HLTH] != 0 else 0
    head = (
        (N_PAR,),
        (M, R, T),
        (R, H),
        (lf, M, R, T),
        (lsp, M, Ls),
        (L,),
        (M,),
        (M,),
        (M,),
        (M,),
        (M if smc else 0, L),
        (L if smc else 0,),
        (n,),
        (0 if lines else n,),
        (M if n else 0,),
        (mk, n + M),
        (mk, n),
        (n, n),
        (n, M),
        (L if lines else n,),
        (M if pl else 0, N if pl else 0, pl),
        (pl, p if pl else 0),
        (pl, N + p if pl else 0),
        (ml, n if ml else 0),
        (ml, ll, k2),
        (k2 // 2, 2),
        (k2,),
        (ll, k2),
        (ll, k2),
    )
    # two displays: CPython builds one this long as a list, which numba cannot type as a tuple
    tail = ((lh, N_HL), (lh,), (mo, Ls if on else 0), (lc, R if lc else 0, ib[I_OTH] if lc else 0))
    cap = ib[I_OWIN] if lc else 0  # the refit ("cleaned" only)
    nv = M * Ls + R if cap else 0
    og = (max(nv, M * R + 2) + 4 * L + 2 if cap else 0, max(nv, L * M * R, 4 * L) if cap else 0)
    refit = ((Ls - 1 + cap if cap else 0, M + L + R if cap else 0), og)
    P = ib[I_PHP]
    phasor = ((P, L if P else 0, M if P else 0, 4 if P else 0), (P, 2 if P else 0), (Ls if P else 0, 2 if P else 0))
    return head + tail + ((L if on else 0,), (N_OS if on else 0,), (mo, N_AH if on else 0)) + refit + phasor


@_jit
def section_shapes(ib):
    """:func:`_shapes` for Python (sizing the float buffer of a controller)."""
    return _shapes(ib)


@_jit
def _unpack(ib, fb):
    """Typed views of every float section (built once per call or once per block, never per sample)."""
    sh = _shapes(ib)
    return State(
        _sec(ib, fb, S_PAR),
        _sec(ib, fb, S_W).reshape(sh[S_W]),
        _sec(ib, fb, S_RBUF).reshape(sh[S_RBUF]),
        _sec(ib, fb, S_XF).reshape(sh[S_XF]),
        _sec(ib, fb, S_SP).reshape(sh[S_SP]),
        _sec(ib, fb, S_EPREV),
        _sec(ib, fb, S_Y),
        _sec(ib, fb, S_YFF),
        _sec(ib, fb, S_YFB),
        _sec(ib, fb, S_SAT),
        _sec(ib, fb, S_GAM).reshape(sh[S_GAM]),
        _sec(ib, fb, S_S),
        _sec(ib, fb, S_E),
        _sec(ib, fb, S_EOLD),
        _sec(ib, fb, S_U),
        _sec(ib, fb, S_KZ).reshape(sh[S_KZ]),
        _sec(ib, fb, S_KD).reshape(sh[S_KD]),
        _sec(ib, fb, S_A).reshape(sh[S_A]),
        _sec(ib, fb, S_B).reshape(sh[S_B]),
        _sec(ib, fb, S_DH),
        _sec(ib, fb, S_KP).reshape(sh[S_KP]),
        _sec(ib, fb, S_PC).reshape(sh[S_PC]),
        _sec(ib, fb, S_PX).reshape(sh[S_PX]),
        _sec(ib, fb, S_KX).reshape(sh[S_KX]),
        _sec(ib, fb, S_KDX).reshape(sh[S_KDX]),
        _sec(ib, fb, S_OCS).reshape(sh[S_OCS]),
        _sec(ib, fb, S_OKG),
        _sec(ib, fb, S_XO).reshape(sh[S_XO]),
        _sec(ib, fb, S_XFO).reshape(sh[S_XFO]),
        _sec(ib, fb, S_HL).reshape(sh[S_HL]),
        _sec(ib, fb, S_EC),
        _sec(ib, fb, S_VH).reshape(sh[S_VH]),
        _sec(ib, fb, S_HW).reshape(sh[S_HW]),
        _sec(ib, fb, S_EO),
        _sec(ib, fb, S_OS),
        _sec(ib, fb, S_AH).reshape(sh[S_AH]),
        _sec(ib, fb, S_OW).reshape(sh[S_OW]),
        _sec(ib, fb, S_OG).reshape(sh[S_OG]),
        _sec(ib, fb, S_PHG).reshape(sh[S_PHG]),
        _sec(ib, fb, S_PHW).reshape(sh[S_PHW]),
        _sec(ib, fb, S_PHC).reshape(sh[S_PHC]),
    )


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
def _dot4(sp, l, m, rbuf, q, n):
    """sum_i sp[l, m, i] rbuf[q, i] with four interleaved partial sums: four independent add chains (a
    fixed order, so every caller gets the same bits) instead of one serial chain, ~3x faster for long paths."""
    a0 = a1 = a2 = a3 = 0.0
    n4 = n - n % 4
    for i in range(0, n4, 4):
        a0 += sp[l, m, i] * rbuf[q, i]
        a1 += sp[l, m, i + 1] * rbuf[q, i + 1]
        a2 += sp[l, m, i + 2] * rbuf[q, i + 2]
        a3 += sp[l, m, i + 3] * rbuf[q, i + 3]
    for i in range(n4, n):
        a0 += sp[l, m, i] * rbuf[q, i]
    return (a0 + a1) + (a2 + a3)


_U30, _U27, _U31, _U11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_GOLD, _MIX1, _MIX2 = np.uint64(0x9E3779B97F4A7C15), np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)


@_inline
def _mix64(x):
    """splitmix64's finaliser: a bijective scramble of a 64-bit counter (uint64 arithmetic wraps)."""
    x = (x ^ (x >> _U30)) * _MIX1
    x = (x ^ (x >> _U27)) * _MIX2
    return x ^ (x >> _U31)


@_inline
def _unit(x):
    """A uniform sample in (0, 1) from the top 53 bits of a scrambled counter."""
    return (float(_mix64(x) >> _U11) + 0.5) * 1.1102230246251565e-16


@_inline
def _gauss(seed, k, m):
    """A standard normal sample for sample ``k``, channel ``m`` of stream ``seed`` (Box-Muller on two counters).

    Counter based: a function of (seed, k, m) alone, so a chunked run, a reset and a replay draw the very
    same noise, and nothing but the seed is state.
    """
    base = np.uint64(seed) * _GOLD + np.uint64(k) * np.uint64(0x100000001B3) + np.uint64(m) * np.uint64(0x51ED27)
    u1 = _unit(base)
    u2 = _unit(base ^ _GOLD)
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(6.283185307179586 * u2)


@_jit
def auxiliary_noise(seed, k, m):
    """:func:`_gauss` for Python: the unit auxiliary noise sample of actuator ``m`` at controller sample ``k``."""
    return _gauss(seed, k, m)


@_inline
def _cfg(ib):
    """Sizes and modes as an integer tuple: loop-invariant locals for the compiler (no reloads)."""
    return (
        ib[I_M],
        ib[I_R],
        ib[I_T],
        ib[I_L],
        ib[I_LS],
        ib[I_H],
        ib[I_FF],
        ib[I_FILT],
        ib[I_FB],
        ib[I_N],
        ib[I_NAE],
        ib[I_HAS_LIM],
    )


@_inline
def _diverge(ib, st, why):
    ib[I_DIV] = 1
    ib[I_DIVK] = ib[I_K]
    ib[I_DIVWHY] = why
    y = st.y
    for m in range(y.shape[0]):
        y[m] = 0.0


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
def _four(i0, count):
    """A group of up to four indices from ``i0`` (of ``count``): its size k and the other three, a missing
    member repeating ``i0`` (computed, not written, by the side-by-side sums that use it)."""
    k = min(4, count - i0)
    return k, i0 + 1 if k > 1 else i0, i0 + 2 if k > 2 else i0, i0 + 3 if k > 3 else i0


@_jit
def _lines_feedback(st, L, M, n):
    """Output-disturbance MPSMC, feedback part (``predictor = "lines"``), into ``yfb`` (M,).

    δ = e_{t-1} - ŷ_{t-1} (the measured error less the parallel model's output X[:L]) corrects each sensor's
    oscillator prior xo_l by the steady-state Kalman gain, xf_l = xo_l + k_o (δ_l - Ho xo_l); then
    U_t = -Kx X - Σ_l Kdx[:, l] xf_l (the horizon prediction is folded into Kdx) and xo_l <- Φo xf_l.
    """
    eprev, yfb, X = st.eprev, st.yfb, st.E
    Kx, Kdx, ocs, kg, xo, xf = st.Kx, st.Kdx, st.ocs, st.okg, st.xo, st.xfo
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
    for m0 in range(0, M, 4):  # four actuators' sums side by side (each in its own order: the same bits)
        k, m1, m2, m3 = _four(m0, M)
        a0 = a1 = a2 = a3 = 0.0
        for c in range(n):
            x = X[c]
            a0 += Kx[m0, c] * x
            a1 += Kx[m1, c] * x
            a2 += Kx[m2, c] * x
            a3 += Kx[m3, c] * x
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


@_jit
def _output(cfg, ib, st, r, t, y_out):
    """Drive for reference row ``r[t]`` (R,) into row ``y_out[t]`` (M,)."""
    M, R, T, L, Ls, H, ff, filt, fbl, n, _, has_lim = cfg
    if ib[I_DIV] != 0:
        for m in range(M):
            y_out[t, m] = 0.0
        return
    for q in range(R):
        if not np.isfinite(r[t, q]):
            _diverge(ib, st, 6)
            for m in range(M):
                y_out[t, m] = 0.0
            return
    par, w, rbuf, xf, sp = st.par, st.w, st.rbuf, st.xf, st.sp
    y, yff, yfb, sat = st.y, st.yff, st.yfb, st.sat

    if H > 0:  # the reference history: the feedforward's, and the cancelling filter's of online identification
        for q in range(R):
            for i in range(H - 1, 0, -1):
                rbuf[q, i] = rbuf[q, i - 1]
            rbuf[q, 0] = r[t, q]
    if ff != FF_NONE:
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
    else:
        for m in range(M):
            yff[m] = 0.0

    if fbl == FB_SMC:
        gam, s = st.gam, st.s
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
    elif fbl == FB_MPSMC and ib[I_PRED] == PRED_LINES:
        _lines_feedback(st, L, M, n)
    elif fbl == FB_MPSMC:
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
    else:
        for m in range(M):
            yfb[m] = 0.0

    on = ib[I_ONL] != ONL_OFF and ib[I_OACT] != 0
    if on:  # the auxiliary noise of online identification: pushed into its history, added to the drive
        vh, osp, ah = st.vh, st.os, st.ah
        g = np.sqrt(osp[O_G2]) * osp[O_SIGMA]
        for m in range(M):
            for i in range(Ls - 1, 0, -1):
                vh[m, i] = vh[m, i - 1]
            gm = osp[O_SIGMA] if ah[m, A_ISO] != 0.0 else g  # an isolated actuator: probed at the full level
            vh[m, 0] = gm * _gauss(ib[I_OSEED], ib[I_K], m)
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
            _diverge(ib, st, 5)
            for k in range(M):
                y_out[t, k] = 0.0
            return
        y[m] = v
    if fbl == FB_MPSMC:
        U = st.U
        for m in range(M):
            u = yfb[m]
            if on and st.ah[m, A_ISO] != 0.0:  # isolated: no feedback input was applied
                u = 0.0
            elif sat[m] != 0.0:  # anti-windup: remember the feedback input that was really applied
                u = min(max(y[m] - yff[m] - (st.vh[m, 0] if on else 0.0), lo), hi)
            U[m] = u
        if ib[I_PRED] == PRED_LINES:
            _lines_model_step(st, L, M, n, ib[I_NAE])
    for m in range(M):
        y_out[t, m] = y[m]


@_jit
def _adapt(cfg, ib, st, e, t):
    """Adapt with error row ``e[t]`` (L,); counts the sample even when diverged (global index).

    With sensor health monitoring the row is screened first (:func:`_screen`) and the controller adapts on
    the screened copy, in which an isolated sensor reads 0."""
    if ib[I_DIV] == 0:
        if ib[I_HLTH] != 0:
            if _screen(ib, st, e, t):
                ec = st.ec
                _adapt_live(cfg, ib, st, ec.reshape((1, ec.shape[0])), np.int64(0))
        else:
            _adapt_live(cfg, ib, st, e, t)
    ib[I_K] += 1


@_inline
def _typical_ratio(hl, skip):
    """The sensors' typical level ratio (fast mean square over the control-off level): their mean without the
    highest and the lowest (the median of three or four), sensor ``skip`` and isolated ones left out; -1 when
    fewer than two ratios are known."""
    tot = 0.0
    n = 0
    lo = np.inf
    hi = 0.0
    for j in range(hl.shape[0]):
        if j != skip and hl[j, H_STATUS] == 0.0 and hl[j, H_REF] > 0.0 and np.isfinite(hl[j, H_MS]):
            rj = hl[j, H_MS] / hl[j, H_REF]
            tot += rj
            n += 1
            lo = min(lo, rj)
            hi = max(hi, rj)
    if n < 2:
        return -1.0
    return (tot - lo - hi) / (n - 2) if n > 2 else 0.5 * (lo + hi)


@_jit
def _screen(ib, st, e, t):
    """Sensor health: isolate a sensor whose reading is non-finite, stuck (exactly the same ``P_STUCKN``
    times running) or implausible (its fast mean square, or one squared reading, over its control-off level
    more than ``P_ISOLR``,
    and more than ``P_ISOLR`` times the other sensors' typical ratio: one sensor, not the plant, went up;
    with three or more sensors); take it back after ``P_RECOVN`` clean samples.  Writes the screened row into ``st.ec``.

    Returns False (and stops the controller, reason 7) when every sensor is isolated.
    """
    hl, ec, par = st.hl, st.ec, st.par
    L = hl.shape[0]
    k = ib[I_K]
    fc = par[P_FASTC]
    for l in range(L):
        v = e[t, l]
        bad = 0
        if not np.isfinite(v):
            bad = 1
        else:
            if v == hl[l, H_LAST]:
                hl[l, H_STUCK] += 1.0
            else:
                hl[l, H_STUCK] = 0.0
            hl[l, H_LAST] = v
            hl[l, H_MS] += fc * (v * v - hl[l, H_MS])
            if hl[l, H_STUCK] >= par[P_STUCKN]:
                bad = 2
        ec[l] = v
        st_l = hl[l, H_STATUS]
        # implausible level: far above its own control-off level while the others are not (the threshold is
        # at least P_ISOLR times the reference: below that nothing else needs looking at)
        lvl = max(hl[l, H_MS], v * v)  # one reading that far out is no vibration either
        if bad == 0 and L >= 3 and hl[l, H_REF] > 0.0 and lvl > par[P_ISOLR] * hl[l, H_REF]:
            r_l = lvl / hl[l, H_REF]
            med = _typical_ratio(hl, l)
            if med >= 0.0 and r_l > par[P_ISOLR] * max(med, 1.0):
                bad = 3
        if bad != 0:
            hl[l, H_CLEAN] = 0.0
            if st_l == 0.0:
                hl[l, H_STATUS] = 1.0
                hl[l, H_REASON] = float(bad)
                hl[l, H_NISO] += 1.0
                if hl[l, H_NISO] == 1.0:
                    hl[l, H_FIRST] = float(k)
                hl[l, H_CHANGE] = float(k)
                ib[I_NISO] += 1
        elif st_l != 0.0:
            hl[l, H_CLEAN] += 1.0
            if hl[l, H_CLEAN] >= par[P_RECOVN]:
                hl[l, H_STATUS] = 0.0
                hl[l, H_CHANGE] = float(k)
                ib[I_NISO] -= 1
        if hl[l, H_STATUS] != 0.0:
            ec[l] = 0.0
    if ib[I_NISO] >= L:
        _diverge(ib, st, 7)
        return False
    return True


@_jit
def _adapt_live(cfg, ib, st, e, t):
    L = cfg[3]
    par = st.par
    ms = 0.0
    for l in range(L):
        v = e[t, l]
        if not np.isfinite(v):
            _diverge(ib, st, 1)
            return
        ms += v * v
    ms /= L - ib[I_NISO]  # isolated sensors read 0: the level of the healthy ones
    # watchdog: fast mean square against the level seen while the controller started
    par[P_MSF] += par[P_FASTC] * (ms - par[P_MSF])
    if ib[I_NREF] < ib[I_NREFMAX]:
        if ms > 0.0:
            ib[I_NREF] += 1
            if par[P_MSF] > par[P_MSREF]:
                par[P_MSREF] = par[P_MSF]
    elif par[P_MSF] > par[P_GROWTH2] * par[P_MSREF]:
        # with the sensor screening on, growth means the plant's: most sensors up, not one loud sensor (the
        # screening isolates that one when it is implausible); else the level over all sensors
        typ = _typical_ratio(st.hl, -1) if ib[I_HLTH] != 0 and L - ib[I_NISO] >= 3 else -1.0
        if typ < 0.0 or typ > par[P_GROWTH2]:
            _diverge(ib, st, 4)
            return
    if (
        ib[I_ONL] != ONL_OFF and ib[I_OACT] != 0
    ):  # the controller adapts on the error less the model's estimate of the noise in it
        if _online_model(cfg, ib, st, e, t):
            eo = st.eo
            _adapt_control(cfg, ib, st, eo.reshape((1, eo.shape[0])), np.int64(0))
    else:
        _adapt_control(cfg, ib, st, e, t)


@_jit
def _online_model(cfg, ib, st, e, t):
    """Online identification of the path model ``sp`` (L, M, Ls) from the auxiliary noise history ``vh``.

    Per sensor: ŝv_l = Σ_m sp_lm * v_m (the model's estimate of the noise at the sensor), eo_l = e_l - ŝv_l
    (what the controller adapts on), and the modelling error f_l = eo_l (Eriksson) or f_l = eo_l - h_l · r
    (``cleaned``: a cancelling filter ``hw`` on the reference history removes the disturbance and the control
    signal, both correlated with the reference, so that the model adapts on the noise's share alone).  Both
    filters take a normalised LMS step on f.  Isolated sensors (health monitoring) take no step.

    ``cleaned`` schedules the noise: fast mean squares of f and eo against their floors (the lowest recent
    level, which rises slowly) give ρ, the worst excess; the noise power is set so that the model's estimate
    of the noise at the sensors is ``beta`` times the modelling-error floor, ``1 + kappa (ρ - dead)`` times
    that once ρ passes the dead band, within [g2min, 1] of the full level; the modelling step follows the
    noise power between its limits.  Returns False (and stops the controller, reason 8) when the model is
    no longer finite.
    """
    M, R, _, L, Ls, _, _, _, _, _, _, _ = cfg
    sp, vh, hw, eo, osp, rbuf, hl = st.sp, st.vh, st.hw, st.eo, st.os, st.rbuf, st.hl
    cleaned = ib[I_ONL] == ONL_CLEANED
    th = ib[I_OTH] if cleaned else 0
    # NLMS normalisations, regularised: the noise history's power is at least what the present noise level
    # gives (a history of a quieter noise, or one not yet full, would turn a normalised step into a huge one)
    pv = 0.0
    for m in range(M):
        for i in range(Ls):
            pv += vh[m, i] * vh[m, i]
    pv = max(pv, M * Ls * osp[O_G2] * osp[O_SIGMA] * osp[O_SIGMA])
    full = ib[I_K] >= Ls  # no step before the histories hold real samples
    step = osp[O_MUS] / pv if pv > 0.0 and full else 0.0
    pr = 0.0
    for q in range(R):
        for j in range(th):
            pr += rbuf[q, j] * rbuf[q, j]
    hstep = osp[O_HMU] / pr if pr > 0.0 and ib[I_K] >= th else 0.0
    ah = st.ah
    mf = me = msv = mfs = s2 = 0.0
    nh = 0
    for m in range(M):
        ah[m, A_FSN] = 0.0
        ah[m, A_SSN] = 0.0
    for l in range(L):
        sv = 0.0
        for m in range(M):
            c = _dot4(sp, l, m, vh, m, Ls)  # actuator m's share of the model's noise estimate at sensor l
            ah[m, A_C] = c
            sv += c
        el = e[t, l] - sv
        eo[l] = el
        f = el
        if cleaned:
            acc = 0.0
            for q in range(R):
                for j in range(th):
                    acc += hw[l, q, j] * rbuf[q, j]
            f = el - acc
        live = not (hl.shape[0] > 0 and hl[l, H_STATUS] != 0.0)
        if live:
            nh += 1
            mf += f * f
            me += el * el
            msv += sv * sv
            mfs += f * sv
            for m in range(M):
                ah[m, A_FSN] += f * ah[m, A_C]
                ah[m, A_SSN] += ah[m, A_C] * ah[m, A_C]
            if cleaned:
                gh = hstep * f
                for q in range(R):
                    for j in range(th):
                        hw[l, q, j] += gh * rbuf[q, j]
        g = step * f if live else 0.0
        for m in range(M):
            for i in range(Ls):
                x = sp[l, m, i] + g * vh[m, i]
                sp[l, m, i] = x
                s2 += x * x
    if not np.isfinite(s2):
        _diverge(ib, st, 8)
        return False
    osp[O_S2] = s2 / L
    if nh == 0:
        return True
    mf /= nh
    me /= nh
    msv /= nh
    mfs /= nh
    pc = osp[O_PC]
    warm = osp[O_INIT] * pc < 2.0  # the fast mean squares settle over two time constants: floors follow them
    if osp[O_INIT] == 0.0:
        osp[O_PF], osp[O_PE], osp[O_PSV], osp[O_PFS] = mf, me, msv, mfs
        for m in range(M):
            ah[m, A_FS], ah[m, A_SS] = ah[m, A_FSN] / nh, ah[m, A_SSN] / nh
    else:
        osp[O_PF] += pc * (mf - osp[O_PF])
        osp[O_PE] += pc * (me - osp[O_PE])
        osp[O_PSV] += pc * (msv - osp[O_PSV])
        osp[O_PFS] += pc * (mfs - osp[O_PFS])
        for m in range(M):
            ah[m, A_FS] += pc * (ah[m, A_FSN] / nh - ah[m, A_FS])
            ah[m, A_SS] += pc * (ah[m, A_SSN] / nh - ah[m, A_SS])
    osp[O_INIT] += 1.0
    # A floor that rose while the model is being re-identified would take the model's error for interference:
    # during an excess the floors rise ten times slower.  The modelling error may exceed its floor by the
    # share of the noise no model of this length and step gets rid of (its tail, its misadjustment):
    # ``O_EPS`` times the model's noise estimate
    rise = osp[O_RISE] if osp[O_RHO] <= osp[O_DEAD] else osp[O_RISE] ** 0.1
    osp[O_FLF] = osp[O_PF] if warm else min(osp[O_PF], osp[O_FLF] * rise)
    osp[O_FLE] = osp[O_PE] if warm else min(osp[O_PE], osp[O_FLE] * rise)
    excess_f = osp[O_PF] - osp[O_EPS] * osp[O_PSV]
    rhof = excess_f / osp[O_FLF] - 1.0 if osp[O_FLF] > 0.0 else 0.0
    # a model wrong along its own direction (a gain error the controller tolerates, which the levels do not
    # show): the modelling error correlates with the model's own noise estimate, E[f ŝv] = <S - Ŝ, Ŝ> σ², and
    # so per actuator (the noises are independent), E[f ŝv_m] = <S_m - Ŝ_m, Ŝ_m> σ_m²: one actuator's path
    # gone moves its own projection to -1 while the levels rise by its share alone.  Isolated actuators are
    # the supervisor's, not the trigger's
    if not warm and osp[O_PSV] > 0.0:
        proj = abs(osp[O_PFS]) / osp[O_PSV]
        rhof = max(rhof, (1.0 + osp[O_DEAD]) * (proj / PROJ_TRIGGER) ** 2 - 1.0)
        proj = 0.0
        for m in range(M):
            if ah[m, A_ISO] == 0.0 and ah[m, A_SS] > COLUMN_MIN * osp[O_PSV]:
                proj = max(proj, abs(ah[m, A_FS]) / ah[m, A_SS])
        rhof = max(rhof, (1.0 + osp[O_DEAD]) * (proj / PROJ_TRIGGER_ACT) ** 2 - 1.0)
    rhoe = osp[O_PE] / osp[O_FLE] - 1.0 if osp[O_FLE] > 0.0 else 0.0
    rho = max(rhof, rhoe)
    osp[O_RHO], osp[O_RHOF] = rho, rhof
    if cleaned:
        dead = osp[O_DEAD]
        g2min = osp[O_G2MIN]
        unit = osp[O_SIGMA] * osp[O_SIGMA] * osp[O_S2]  # the model's noise power per sensor at the full level
        # the noise goes up when either error rises above its floor: the plant (or the model) changed
        target = osp[O_BETA] * osp[O_FLF] * (1.0 + osp[O_KAPPA] * max(rho - dead, 0.0))
        g2t = target / unit if unit > 0.0 else 1.0
        g2t = min(max(g2t, g2min), 1.0)
        if osp[O_QUIET] > 0.0 and rho > dead:  # held low after a refit (see below) until an excess returns
            osp[O_QUIET] = 0.0
        if osp[O_QUIET] > 0.0:
            osp[O_QUIET] -= 1.0
            osp[O_G2] = g2min
        elif osp[O_RS + RS_STAGE] != RF_IDLE:  # a refit's record is complete and its solve running: no probe helps
            osp[O_G2] = g2min
        else:
            osp[O_G2] += osp[O_GC] * (g2t - osp[O_G2])
        # the modelling step and the controller's own step follow the modelling error's excess alone: a large
        # step only while the model is measurably wrong, and the controller slowed while it is (its gradient
        # goes through that model)
        # and in proportion to the noise's share of the modelling error: what is not the noise's is interference
        # (the cancelling filter still converging, a burst), which a large step would write into the model
        # A burst of the returning tones (the cancelling filter still converging after a change) would be
        # written into the model at the lines (the update of a tonal error concentrates at its frequency): the
        # step rises only once the excess has lasted the filter's settling time
        # two clocks: the budget of an identification runs while the excess lasts and stops only once the
        # controller moves again for good (a short dip under the dead band does not end an identification);
        # the hold-off restarts whenever the controller moved at all (its tones changed: the cancelling filter
        # must settle again before the large step)
        if rhof > dead:
            osp[O_BUD] += 1.0
        elif osp[O_CSC] > 0.5:
            osp[O_BUD] = 0.0
        osp[O_HOLD] = osp[O_HOLD] + 1.0 if osp[O_CSC] < 0.05 else 0.0
        if osp[O_BUD] > osp[O_HOLDN] + osp[O_IDN]:
            # the identification's budget is spent: what is left above the floors is the changed plant's new
            # normal (a longer tail, the controller's residual), not model error; the floors restart there
            osp[O_FLF] = max(osp[O_PF] - osp[O_EPS] * osp[O_PSV], 0.5 * osp[O_PF])
            osp[O_FLE] = osp[O_PE]
            osp[O_BUD] = 0.0
            rhof = 0.0
        # Identify and control in turn: while the model is measurably wrong the controller stands still (a
        # controller that moves changes the tones the cancelling filter must follow, and a tone it has not
        # removed is learnt into the model at its frequency), and the large step waits for it to stand still
        # (while the model is held after an identification the controller moves whatever the modelling error
        # says: it is the controller's own movement that the slow cancelling filter does not follow)
        stop = rhof > dead and osp[O_SETTLE] <= 0.0
        osp[O_CSC] += osp[O_GC] * ((0.0 if stop else 1.0) - osp[O_CSC])
        still = osp[O_CSC] < 0.05 and osp[O_HOLD] > osp[O_HOLDN]
        cap = ib[I_OWIN]
        rs = osp[O_RS : O_RS + N_RS]
        solving = rs[RS_STAGE] != RF_IDLE  # the record is the solve's until it has swapped its model in
        if cap > 0 and still and not solving:
            _keep_for_refit(st, e, t, M, L, R, Ls, cap, osp[O_STILL] == 0.0)
        if osp[O_STILL] != 0.0 and not still:
            # an identification ended: the model is held while the controller converges on it again (its
            # changing tones, not yet followed by the cancelling filter, would be learnt at the lines)
            osp[O_SETTLE] = osp[O_IDN]
            if cap > 0 and not solving and osp[O_NW] >= REFIT_MIN_RATIO * (M * Ls + R):
                jump = ib[I_OJUMP] != 0 and ib[I_FF] != FF_NONE and ib[I_FILT] != 0 and ib[I_NISO] == 0
                for m in range(M):
                    if st.ah[m, A_ISO] != 0.0:
                        jump = False  # the weights of an isolated actuator stay zero
                rs[RS_STAGE], rs[RS_ITEM], rs[RS_ITER] = RF_NOISE, 0.0, 0.0
                rs[RS_K], rs[RS_JUMP] = osp[O_NW], 1.0 if jump else 0.0
        if rs[RS_STAGE] != RF_IDLE and _refit_slice(st.ow, st.og, sp, hl, M, L, R, Ls, st.w, rs, osp[O_RWORK]):
            # the refit model is the best this record gives, and it is held while the controller converges
            # (O_SETTLE): the noise, useless meanwhile, drops to its lowest level for that time unless an
            # excess returns; the levels and floors fall meanwhile to what the new model leaves, and the
            # schedule then sets the noise from those
            osp[O_G2] = osp[O_G2MIN]
            osp[O_QUIET] = osp[O_IDN]
            osp[O_NREFIT] += 1.0
            osp[O_REFITK] = rs[RS_K]
            if rs[RS_JUMP] != 0.0:  # the tones the cancelling filter followed are gone: it starts again from none
                for l in range(L):
                    for q in range(R):
                        for j in range(th):
                            hw[l, q, j] = 0.0
        osp[O_STILL] = 1.0 if still else 0.0
        x = max(rhof - dead, 0.0) / (rhof + 1.0) if still else 0.0
        # (at least SHARE_MIN: the share is the model's own estimate, and a model far too small, zero at the
        # extreme, would otherwise never learn).  The share scales the slow refinement only: during an
        # identification the excess x over the floor is already the model's error's part of f (what sat at the
        # floor is interference), so x alone sets the large step (scaled by the share as well, which is small
        # exactly when the model is most wrong, re-identification on gearbox_plant_change took 0.5 s of large
        # steps to get where it now gets in 0.2 s)
        share = max(min(1.0, osp[O_PSV] / osp[O_PF]) if osp[O_PF] > 0.0 else 0.0, SHARE_MIN)
        osp[O_MUS] = osp[O_MUMIN] * share + (osp[O_MUMAX] - osp[O_MUMIN]) * x
        if rs[RS_STAGE] != RF_IDLE:  # the refit's solve in progress: the model is held, the settling waits for it
            osp[O_MUS] = 0.0
        elif osp[O_SETTLE] > 0.0 and not still:
            osp[O_SETTLE] -= 1.0
            osp[O_MUS] = 0.0
    return True


@_inline
def _keep_for_refit(st, e, t, M, L, R, Ls, cap, first):
    """Keep this sample of an identification for the refit: the noise (each actuator's column, with the
    ``Ls - 1`` samples before the identification above its first row), the error, the references."""
    ow, vh, rbuf, osp = st.ow, st.vh, st.rbuf, st.os
    if first:
        osp[O_NW] = 0.0
        for m in range(M):
            for i in range(Ls):
                ow[Ls - 1 - i, m] = vh[m, i]
    k = int(osp[O_NW])
    if k >= cap:
        return
    row = Ls - 1 + k
    for m in range(M):
        ow[row, m] = vh[m, 0]
    for l in range(L):
        ow[row, M + l] = e[t, l]
    for q in range(R):
        ow[row, M + L + q] = rbuf[q, 0]
    osp[O_NW] = k + 1.0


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


def _refit(ow, og, sp, hl, M, L, R, Ls, K, w, jump):
    """The whole refit of a record of ``K`` samples at once (:func:`_refit_slice` with no budget), for Python
    callers: the model into ``sp`` (L, M, Ls), with ``jump`` the weights' step into ``w``; whether any
    sensor's model was refit."""
    rs = np.zeros(N_RS)
    rs[RS_STAGE] = RF_NOISE
    rs[RS_K] = K
    rs[RS_JUMP] = 1.0 if jump else 0.0
    return _refit_slice(ow, og, sp, hl, M, L, R, Ls, w, rs, 0.0)


@_jit
def _adapt_control(cfg, ib, st, e, t):
    """The controller's own adaptation (feedforward weights, sliding surface, MPSMC error state) on row ``e[t]``."""
    M, R, T, L, _, _, ff, filt, fbl, _, nae, _ = cfg
    par, eprev = st.par, st.eprev
    if ff != FF_NONE:
        w, rbuf, xf, sat = st.w, st.rbuf, st.xf, st.sat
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
                    for j in range(T):
                        grad = 0.0
                        for l in range(L):
                            el = e[t, l]
                            if ff == FF_SMLMS1:  # eq. 35: alpha (alpha e_k + e_{k-1})
                                el = alpha * (alpha * el + eprev[l])
                            grad += el * xf[l, m, q, j]
                        v = keep * w[m, q, j] - step * grad
                        w[m, q, j] = v
                        wmax = max(wmax, abs(v))
            else:
                g = e[t, m]
                if ff == FF_SMLMS1:
                    g = alpha * (alpha * g + eprev[m])
                for q in range(R):
                    for j in range(T):
                        v = keep * w[m, q, j] - step * g * rbuf[q, j]
                        w[m, q, j] = v
                        wmax = max(wmax, abs(v))
        if not (wmax <= par[P_WLIM]):  # NaN compares false: caught here too
            _diverge(ib, st, 2 if not (wmax < np.inf) or wmax != wmax else 3)
            return

    if fbl == FB_SMC:
        s = st.s
        alpha = par[P_ALPHA]
        for l in range(L):
            s[l] = alpha * e[t, l] + eprev[l]  # eq. 37 surface
    elif fbl == FB_MPSMC and ib[I_PRED] != PRED_LINES:  # "lines": E is the parallel model, stepped in _output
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


@_inline
def _record(wflat, w_out, nrec):
    for i in range(wflat.shape[0]):
        w_out[nrec, i] = wflat[i]


@_inline
def _run_siso(cfg, ib, st, io, record_every, nxt, ff, filt, lim, leak):
    """The block loop of a SISO pure feedforward (lms, nlms, fxlms, sm-lms1 with M = R = L = 1), specialised:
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


#: which block loop :func:`run_block` runs (:func:`block_loop`)
LOOP_GENERAL, LOOP_SISO_LMS, LOOP_SISO = 0, 1, 2


@_inline
def _block_loop(ib, par):
    if ib[I_ONL] != ONL_OFF:  # online identification runs in the general loop only
        return LOOP_GENERAL
    if ib[I_M] != 1 or ib[I_R] != 1 or ib[I_L] != 1 or ib[I_FF] == FF_NONE or ib[I_FB] != FB_NONE:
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
