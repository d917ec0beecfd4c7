"""The layout of a controller's two buffers: integer slots, float sections, parameter and state slots.

A controller's whole state lives in two flat buffers: ``ib`` (int64: sizes, mode flags, counters and the
offsets of the float sections) and ``fb`` (float64: parameters, weights, histories, MPSMC design).  Passing
two arrays keeps a streaming call from Python near one microsecond.  This module is the one definition of
both layouts; each section's comment says which concern owns it (the module of that name in this package).
"""

from __future__ import annotations

from collections import namedtuple

from .codes import FB_SMC, FF_NONE, ONL_CLEANED, ONL_OFF, PRED_HOLD, PRED_LINES
from .common import _inline, _jit

# numba caches by file: this changes with any module of the package (.digest)
KERNELS_DIGEST = "bdd38eed9929f5c6"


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
I_LSYNC = 31  # "lines" synchronised to the tachometer: speed points G of the Kalman gain's schedule (0: fixed)
I_OFF = 32  # offsets of the float sections start here

# ---- float sections ------------------------------------------------------------------------------------
#: The controller's state as typed views of ``fb``, one field per float section, in section order (the
#: section constants S_* below are the field indices); [module]: the concern that writes it.  Shapes:
#: :func:`_shapes`, the one layout definition.
State = namedtuple(
    "State",
    [
        "par",  # [tick, health] parameters and watchdog state (N_PAR,)
        "w",  # [feedforward] adaptive weights (M, R, T)
        "rbuf",  # [tick] reference history (R, H)
        "xf",  # [feedforward, phasor] filtered-reference history (L, M, R, T), filtered-x only
        "sp",  # [online_id (fixed otherwise)] path model FIR (L, M, Ls), filtered-x only
        "eprev",  # [tick] last error (L,)
        "y",  # [actuators] drive (M,)
        "yff",  # [feedforward] feedforward part (M,)
        "yfb",  # [smc, mpsmc] feedback part (M,)
        "sat",  # [actuators] saturation flags (M,)
        "gam",  # [smc] sliding-mode direction (M, L)
        "s",  # [smc] sliding surface (L,)
        "E",  # [mpsmc] MPSMC error state (n,); the parallel model's state X with predictor "lines"
        "Eold",  # [mpsmc] the previous error state (n,)
        "U",  # [mpsmc] MPSMC input of the last tick (M,)
        "Kz",  # [mpsmc] eq. 24 gain rows on [E; U] (M, n + M)
        "Kd",  # [mpsmc] eq. 24 gain rows on the held disturbance (M, n)
        "A",  # [mpsmc] error-state model (n, n)
        "B",  # [mpsmc] (n, M)
        "dh",  # [mpsmc] lumped disturbance estimate (n,), or the sensor disturbance (L,) with "lines"
        "Kp",  # [mpsmc] gains on a predicted disturbance sequence (M, N, L)
        "pc",  # [mpsmc] AR predictor coefficients (L, p)
        "px",  # [mpsmc] AR predictor history and horizon (L, N + p)
        "Kx",  # [mpsmc] "lines": model-state gain (M, n)
        "Kdx",  # [mpsmc] "lines": oscillator-state gain (M, L, 2K)
        "ocs",  # [mpsmc] "lines": cos, sin of each line's rotation per sample (K, 2); this tick's when synchronised
        "okg",  # [mpsmc] "lines": steady-state Kalman gain (2K,); this tick's, from the schedule, when synchronised
        "xo",  # [mpsmc] "lines": oscillator prior (L, 2K)
        "xfo",  # [mpsmc] "lines": its filtered estimate (L, 2K)
        "hl",  # [health] sensor health, one row per sensor (L, N_HL), health monitoring only
        "ec",  # [health] the error as adapted on: isolated sensors read 0 (L,), health monitoring only
        "vh",  # [online_id] auxiliary noise history (M, Ls), online identification only
        "hw",  # [online_id] cancelling filter on the reference (L, R, Th), "cleaned" online identification only
        # the error less the model's estimate of the noise in it (L,), online identification only
        "eo",  # [online_id]
        "os",  # [online_id, refit] online identification settings and state (N_OS,)
        "ah",  # [online_id, actuators] actuator health, one row per actuator (M, N_AH), online identification only
        # the refit's record of one identification: noise, error, reference rows (Ls - 1 + I_OWIN, M + L + R)
        "ow",  # [online_id, refit]
        # the refit's normal equations (n = M Ls + R) or the weight step's (M R + 2 rows), then four conjugate-
        # gradient vectors per sensor, a row of per-sensor scalars and the tones' row:
        # (max(n, M R + 2) + 4 L + 2, max(n, L M R, 4 L))
        "og",  # [refit]
        # the filtered reference from the path model's complex gain at each reference pair's frequency
        # (``reference_filter = "phasor"``, :func:`_phasor_reference`): per pair and path G(w0), G'(w0) as
        # (Re G, Im G, Re G', Im G'), (P, L, M, 4); per pair w0 (rad/sample) and whether they are set, (P, 2);
        # scratch cos(w i), sin(w i) of the model's taps, (Ls, 2)
        "phg",  # [phasor]
        "phw",  # [phasor]
        "phc",  # [phasor]
        # the lines synchronised to the tachometer (``line_sync = "tach"``, :func:`~.mpsmc._lines_sync`): per
        # line its frequency over the reference pair's (0 for a fixed line), whether it is predicted and a fixed
        # line's turn per sample, (K, 3); the pair's sine and
        # cosine columns and its nominal rotation per sample, (N_SYS,); the last pair sample, whether there is
        # one and the last rotation (N_SYST,); the Kalman gain's schedule, a speed ratio and the gain per row,
        # (G, 1 + 2K); the first-move gain of the stacked disturbance prediction (M, N + 1, L); that prediction
        # (N + 1, L); the turns of this tick's predicted lines over the horizon, cos and sin of (i + 1) ω_k,
        # and below them one sensor's filtered state, cosine and sine parts: (2, N + 2, K)
        "lsy",  # [mpsmc]
        "sys",  # [mpsmc]
        "syst",  # [mpsmc]
        "okgs",  # [mpsmc]
        "Kdd",  # [mpsmc]
        "dz",  # [mpsmc]
        "ltab",  # [mpsmc]
        "qs",  # [feedforward] each reference's step scale, 1 unless the online model rescaled it (R,)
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
    S_LSY,
    S_SYS,
    S_SYST,
    S_OKGS,
    S_KDD,
    S_DZ,
    S_LTAB,
    S_QS,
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

# ---- the lines synchronised to the tachometer: settings (section S_SYS) and state (S_SYST) ----------
SY_SIN, SY_COS, SY_W = 0, 1, 2  # the reference pair's columns; its rotation per sample at the nominal speed
N_SYS = 3
SY_S, SY_C, SY_HAVE, SY_DPHI = 0, 1, 2, 3  # the last pair sample (sine, cosine), whether it is set, the rotation
N_SYST = 4

# ---- sensor health (section S_HL, one row per sensor) -----------------------------------------------
H_STATUS, H_REASON, H_STUCK, H_CLEAN, H_LAST, H_MS, H_REF, H_NISO, H_FIRST, H_CHANGE = range(10)
# a reading's slow mean (BIAS_SLOW times the fast mean square's time constant), the sample a bias was found
# at, plus one (0: none), and the samples the bias condition has held running (found when they reach the fast
# time constant); from then on the controller adapts on the reading less its mean
H_DC, H_BIAS, H_BIASN = 10, 11, 12
N_HL = 13
#: a sensor's slow mean whose power is this share of its fast mean square is a bias: a healthy accelerometer's
#: mean over a thousand samples is 30 dB or more under its mean square (noise averaged, tones filtered out),
#: a transient's too (a structure's velocity returns), so the threshold has 20 dB of margin; the auxiliary
#: noise of an online identification that the bias itself sets off does not mask it (it is 10 dB under)
BIAS_RATIO = 0.1
BIAS_SLOW = 16.0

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
#: the settings slots by name (written when the controller is built, never by the kernels): the names of
#: :meth:`mslms.control.online.OnlinePath.settings`; every slot below O_FIRST_STATE is one of them
ONLINE_SETTINGS = dict(
    SIGMA=O_SIGMA,
    MUMAX=O_MUMAX,
    MUMIN=O_MUMIN,
    HMU=O_HMU,
    PC=O_PC,
    RISE=O_RISE,
    BETA=O_BETA,
    G2MIN=O_G2MIN,
    KAPPA=O_KAPPA,
    DEAD=O_DEAD,
    GC=O_GC,
    HOLDN=O_HOLDN,
    EPS=O_EPS,
    IDN=O_IDN,
    RWORK=O_RWORK,
)
# the refit's stages (RS_STAGE) are the members of codes.RefitStage
# the refit's progress (in ``os`` from O_RS; :func:`_refit` keeps it in an array of its own): stage, item within
# the stage, conjugate-gradient iterations, the record's samples, the weights' step asked (1), the step found
# (1), sensors solved
RS_STAGE, RS_ITEM, RS_ITER, RS_K, RS_JUMP, RS_DW, RS_SOLVED = range(7)
N_RS = 7
N_OS = O_RS + N_RS
O_FIRST_STATE = O_G2

# ---- actuator health (section S_AH, one row per actuator; online identification only) ----------------
# isolated (1: the supervisor found its path gone: no control drive, the full noise level to see it come
# back); the mean of f * ŝv_m and of ŝv_m² over the sensors (the model's projection per actuator); scratch
A_ISO, A_FS, A_SS, A_C, A_FSN, A_SSN = range(6)
N_AH = 6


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
    G = ib[I_LSYNC]
    ks, N1 = (ib[I_NLINE], ib[I_HOR] + 1) if G else (0, 0)
    sync = ((ks, 3 if G else 0), (N_SYS if G else 0,), (N_SYST if G else 0,), (G, 1 + 2 * ks if G else 0))
    horizon = ((M if G else 0, N1, L if G else 0), (N1, L if G else 0), (2 if G else 0, N1 + 1 if G else 0, ks))
    online = ((L if on else 0,), (N_OS if on else 0,), (mo, N_AH if on else 0))
    step = ((R if ib[I_FF] != FF_NONE else 0,),)
    return head + tail + online + refit + phasor + sync + horizon + step


@_inline
def weights_view(ib, fb):
    """The feedforward weights (M R T,) as a flat view of ``fb``: for compiled loops that record them."""
    return _sec(ib, fb, S_W)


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
        _sec(ib, fb, S_LSY).reshape(sh[S_LSY]),
        _sec(ib, fb, S_SYS),
        _sec(ib, fb, S_SYST),
        _sec(ib, fb, S_OKGS).reshape(sh[S_OKGS]),
        _sec(ib, fb, S_KDD).reshape(sh[S_KDD]),
        _sec(ib, fb, S_DZ).reshape(sh[S_DZ]),
        _sec(ib, fb, S_LTAB).reshape(sh[S_LTAB]),
        _sec(ib, fb, S_QS),
    )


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
