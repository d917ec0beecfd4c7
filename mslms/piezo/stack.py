"""A piezo stack and its amplifier between the controller's drive and the force, at the physics rate.

Per stack and physics step (``dt``), from the drive v (V) the controller (after any actuator fault) asks for:

1. **amplifier**: v clipped to the stack's range, then followed at a bounded rate: the amplifier's output
   voltage moves by at most ``R dt`` a step, R = min(slew limit, I_max / C) (the current limit of a
   capacitive load is a slew limit);
2. **stack voltage and current**: the stack's voltage follows the amplifier's output through the amplifier's
   bandwidth (the model's first-order pole, the same exact discretisation MuJoCo applies to ``act``), and the
   current is i = C dv_stack / dt over the step;
3. **hysteresis** (:mod:`.hysteresis`, none / Bouc–Wen / Prandtl–Ishlinskii) maps the amplifier's output to
   the effective voltage y: the stroke in volts of a linear stack;
4. **creep**: y + c sum_k LP_k(y), four first-order lags at 0.01, 0.1, 1 and 10 s: a stroke that grows by
   about ``c`` per decade of time after a step (the logarithmic creep of a stack as a sum of
   time constants), invisible at the mesh frequencies.

y is what the model's actuator receives (force = gain x y after its pole).  Hysteresis is applied before the
amplifier's pole, not after: at 5 kHz the pole moves a 930 Hz line by 10 degrees and 0.15 dB, which the
hysteresis, being rate-independent, hardly feels.

Everything per step is +, -, x, /, min, max, and ``exp`` / ``log`` inside Bouc–Wen's exact pieces; the
compiled loop and the Python loop call the same compiled :func:`stack_substep`, so they agree bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .hysteresis import bouc_wen_parameters, bouc_wen_step, pi_step, pi_weights

# numba caches by file: this changes with the kernel package and these modules (mslms.control.kernels.digest)
KERNELS_DIGEST = "bdd38eed9929f5c6"

_inline = njit(cache=True, nogil=True, _nrt=False, inline="always")

# ---- parameter columns of ``par`` (M, N_PAR) ---------------------------------------------------------------
K_KIND, K_LO, K_HI, K_RATE, K_POLE, K_CDT = 0, 1, 2, 3, 4, 5
K_ALPHA, K_BETA, K_GAMMA, K_G, K_CREEP = 6, 7, 8, 9, 10
K_LAG = 11  # four creep lag coefficients from here
N_LAGS = 4
N_PAR = K_LAG + N_LAGS
KIND_NONE, KIND_BOUC_WEN, KIND_PI = 0, 1, 2
#: the amplifiers a scene can give its stacks (``actuators.amplifier``): no limits, or current and slew limits
AMPLIFIERS = ("ideal", "limited")
#: hysteresis compensation in the drive path (``controller.compensation``): none, or the inverse of a fitted PI
COMPENSATIONS = ("none", "inverse")
#: the creep's time constants, s (a decade apart: a sum of lags that grows by about ``c`` per decade)
CREEP_TAUS_S = (0.01, 0.1, 1.0, 10.0)

# ---- state columns of ``state`` (M, N_STATE) --------------------------------------------------------------
S_VAMP, S_VSTACK, S_Z, S_VPREV, S_YEFF = 0, 1, 2, 3, 4
S_LAG = 5  # four creep lag states from here
N_STATE = S_LAG + N_LAGS

# ---- the record of each tick (n, M, N_REC) ------------------------------------------------------------------
R_VSTACK, R_YEFF, R_I2, R_IPEAK, R_LIMITED = 0, 1, 2, 3, 4
N_REC = 5
REC_NAMES = ("stack_v", "effective_v", "current_ms_a2", "current_peak_a", "limited_fraction")


@_inline
def stack_substep(par, state, plays, thresholds, weights, m, v):
    """One physics step of stack ``m`` asked for drive ``v`` (V): the effective voltage y (V), the stack's
    current over the step (A) and whether the amplifier's rate limit held it (1.0) or not (0.0)."""
    lo, hi = par[m, K_LO], par[m, K_HI]
    if v < lo:
        v = lo
    elif v > hi:
        v = hi
    va = state[m, S_VAMP]
    d = v - va
    rate = par[m, K_RATE]
    limited = 0.0
    if d > rate:
        va = va + rate
        limited = 1.0
    elif d < -rate:
        va = va - rate
        limited = 1.0
    else:  # reached: exactly the drive (va + (v - va) need not round to v)
        va = v
    state[m, S_VAMP] = va
    vs = state[m, S_VSTACK]
    vs_new = vs + (va - vs) * par[m, K_POLE]
    state[m, S_VSTACK] = vs_new
    current = (vs_new - vs) * par[m, K_CDT]
    kind = par[m, K_KIND]
    if kind == KIND_BOUC_WEN:
        z = bouc_wen_step(par[m, K_ALPHA], par[m, K_BETA], par[m, K_GAMMA], state[m, S_Z], va - state[m, S_VPREV])
        state[m, S_Z] = z
        state[m, S_VPREV] = va
        y = par[m, K_G] * (va - z)
    elif kind == KIND_PI:
        y = pi_step(thresholds, weights, plays[m], va)
    else:
        y = va
    c = par[m, K_CREEP]
    if c != 0.0:
        acc = 0.0
        for k in range(N_LAGS):
            s = state[m, S_LAG + k]
            s = s + (y - s) * par[m, K_LAG + k]
            state[m, S_LAG + k] = s
            acc += s
        y = y + c * acc
    state[m, S_YEFF] = y
    return y, current, limited


@njit(cache=True, nogil=True, _nrt=False)
def stack_tick(par, state, plays, thresholds, weights, drive, ctrl_out, rec, first):
    """Every stack's sub-step for one physics step: ``ctrl_out[m]`` (M,) the effective voltages from the
    drives (M,); the tick's record row ``rec`` (M, N_REC) accumulated (``first``: the tick's first sub-step
    starts it).  The Python loop's way in (the compiled loop inlines :func:`stack_substep`)."""
    for m in range(drive.shape[0]):
        y, i, lim = stack_substep(par, state, plays, thresholds, weights, m, drive[m])
        ctrl_out[m] = y
        accumulate(rec, m, i, lim, first)


@_inline
def accumulate(rec, m, current, limited, first):
    """Add one sub-step to the tick's record row of stack ``m`` (sums; :func:`finish_tick` averages)."""
    if first:
        rec[m, R_I2] = 0.0
        rec[m, R_IPEAK] = 0.0
        rec[m, R_LIMITED] = 0.0
    rec[m, R_I2] += current * current
    a = abs(current)
    if a > rec[m, R_IPEAK]:
        rec[m, R_IPEAK] = a
    rec[m, R_LIMITED] += limited


@_inline
def finish_tick(rec, state, n_sub):
    """The tick's sums over its ``n_sub`` sub-steps as means (mean-square current, limited fraction), and the
    stacks' voltage and effective voltage at its end."""
    for m in range(rec.shape[0]):
        rec[m, R_I2] /= n_sub
        rec[m, R_LIMITED] /= n_sub
        rec[m, R_VSTACK] = state[m, S_VSTACK]
        rec[m, R_YEFF] = state[m, S_YEFF]


@njit(cache=True, nogil=True, _nrt=False)
def finish_tick_py(rec, state, n_sub):
    finish_tick(rec, state, n_sub)


def pole_coefficients(poles_s, dt: float) -> np.ndarray:
    """Per amplifier, a of the exact first-order step v += a (u - v) over ``dt`` s (MuJoCo's ``filterexact``):
    1 - exp(-dt / tau), 1 for no pole (tau = 0: the voltage steps with the drive)."""
    tau = np.asarray(poles_s, float)
    return np.where(tau > 0, -np.expm1(-dt / np.where(tau > 0, tau, 1.0)), 1.0)


@dataclass(frozen=True)
class StackSettings:
    """A scene's ``[actuators]`` in physical terms (see :class:`mslms.testbed.scene.ActuatorsSection`)."""

    hysteresis: str = "none"
    width: float = 0.12
    shape: float = 1.0
    operators: int = 16
    creep: float = 0.0
    capacitance_uf: float = 3.0
    current_limit_a: float = 0.0  # 0: no current limit
    slew_limit_v_per_us: float = 0.0  # 0: no slew limit

    @property
    def active(self) -> bool:
        """Whether anything lies between the drive and the force (else the loop applies the drive as it is)."""
        return (
            self.hysteresis != "none" or self.creep != 0.0 or self.current_limit_a > 0 or self.slew_limit_v_per_us > 0
        )


class StackModel:
    """The stacks of one loop: parameters, state and the sub-step kernel's arrays.

    Parameters
    ----------
    settings : StackSettings
    n_act : int
        Stacks (M).
    limits_v : ndarray, shape (M, 2)
        Each stack's drive range (the model's ctrlrange), V.
    pole_s : ndarray, shape (M,)
        Each stack's amplifier time constant (the model's first-order filter), s; 0: none.
    dt : float
        Physics step, s.
    """

    def __init__(self, settings: StackSettings, n_act: int, limits_v: np.ndarray, pole_s: np.ndarray, dt: float):
        self.settings = s = settings
        self.n_act, self.dt = int(n_act), float(dt)
        limits_v = np.asarray(limits_v, float).reshape(n_act, 2)
        v_max = float(np.min(np.abs(limits_v)))
        self.v_max = v_max
        par = np.zeros((n_act, N_PAR))
        par[:, K_LO], par[:, K_HI] = limits_v[:, 0], limits_v[:, 1]
        c = s.capacitance_uf * 1e-6
        rates = [math.inf]
        if s.current_limit_a > 0:
            rates.append(s.current_limit_a / c)
        if s.slew_limit_v_per_us > 0:
            rates.append(s.slew_limit_v_per_us * 1e6)
        self.rate_v_per_s = min(rates)
        par[:, K_RATE] = min(self.rate_v_per_s * dt, 1e300)
        pole = np.asarray(pole_s, float).reshape(n_act)
        par[:, K_POLE] = pole_coefficients(pole, dt)
        par[:, K_CDT] = c / dt
        self.thresholds = np.zeros(0)
        self.weights = np.zeros(0)
        if s.hysteresis == "bouc-wen":
            alpha, beta, gamma, g = bouc_wen_parameters(s.width, s.shape, v_max)
            par[:, K_KIND] = KIND_BOUC_WEN
            par[:, K_ALPHA], par[:, K_BETA], par[:, K_GAMMA], par[:, K_G] = alpha, beta, gamma, g
        elif s.hysteresis == "prandtl-ishlinskii":
            self.thresholds, self.weights = pi_weights(s.width, s.shape, v_max, s.operators)
            par[:, K_KIND] = KIND_PI
        par[:, K_CREEP] = s.creep
        for k, tau in enumerate(CREEP_TAUS_S):
            par[:, K_LAG + k] = -math.expm1(-dt / tau)
        self.par = par
        self.state = np.zeros((n_act, N_STATE))
        self.plays = np.zeros((n_act, self.thresholds.size))
        self.reset()

    def reset(self) -> None:
        """Every stack at rest: 0 V, the virgin hysteresis state, no creep."""
        self.state[:] = 0.0
        self.plays[:] = 0.0
