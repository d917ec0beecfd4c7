"""Online identification of the control path: the auxiliary noise, the model's NLMS step, the schedule."""

from __future__ import annotations

import numpy as np

from .codes import DIV_MODEL, FF_NONE, ONL_CLEANED, RF_IDLE, RF_NOISE
from .common import _dot4, _inline, _jit
from .layout import (
    A_C,
    A_FS,
    A_FSN,
    A_ISO,
    A_SS,
    A_SSN,
    H_STATUS,
    I_FF,
    I_FILT,
    I_K,
    I_NISO,
    I_OJUMP,
    I_ONL,
    I_OSEED,
    I_OTH,
    I_OWIN,
    N_RS,
    O_BETA,
    O_BUD,
    O_CSC,
    O_DEAD,
    O_EPS,
    O_FLE,
    O_FLF,
    O_G2,
    O_G2MIN,
    O_GC,
    O_HMU,
    O_HOLD,
    O_HOLDN,
    O_IDN,
    O_INIT,
    O_KAPPA,
    O_MUMAX,
    O_MUMIN,
    O_MUS,
    O_NREFIT,
    O_NW,
    O_PC,
    O_PE,
    O_PF,
    O_PFS,
    O_PSV,
    O_QUIET,
    O_REFITK,
    O_RHO,
    O_RHOF,
    O_RISE,
    O_RS,
    O_RWORK,
    O_S2,
    O_SETTLE,
    O_SIGMA,
    O_STILL,
    RS_ITEM,
    RS_ITER,
    RS_JUMP,
    RS_K,
    RS_STAGE,
)
from .noise import _gauss
from .refit import REFIT_MIN_RATIO, _refit_slice

# numba caches by file: this changes with any module of the package (.digest)
KERNELS_DIGEST = "bdd38eed9929f5c6"


@_inline
def _probe(ib, st, M, Ls):
    """The auxiliary noise of this sample, pushed into its history ``vh`` (M, Ls): the scheduled level, the
    full level to an isolated actuator (to see its path come back)."""
    vh, osp, ah = st.vh, st.os, st.ah
    g = np.sqrt(osp[O_G2]) * osp[O_SIGMA]
    for m in range(M):
        for i in range(Ls - 1, 0, -1):
            vh[m, i] = vh[m, i - 1]
        gm = osp[O_SIGMA] if ah[m, A_ISO] != 0.0 else g  # an isolated actuator: probed at the full level
        vh[m, 0] = gm * _gauss(ib[I_OSEED], ib[I_K], m)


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
    noise power between its limits.  Returns 0, or ``DivergenceReason.PATH_MODEL_NONFINITE`` when the model
    is no longer finite (the tick stops the controller).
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
        return DIV_MODEL  # the tick stops the controller
    osp[O_S2] = s2 / L
    if nh == 0:
        return 0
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
    return 0


SHARE_MIN = 0.2  # the least share of the modelling error the modelling step takes as the noise's
PROJ_TRIGGER = 0.3  # |E[f ŝv]| / E[ŝv²] above this: the model is wrong along its own direction (> -10 dB)
# the same per actuator, |E[f ŝv_m]| / E[ŝv_m²]: higher, since one column's projection is the noisier, and a
# model only -11 dB good after a plant change reaches 0.3 on a column (measured), while a stack whose path is
# gone gives 1
PROJ_TRIGGER_ACT = 0.6
COLUMN_MIN = 1e-3  # a column carrying less of the model's noise estimate (per actuator) is not judged by it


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
