"""Rate-independent hysteresis of a voltage-driven piezo stack: Prandtl–Ishlinskii and Bouc–Wen.

Both map the stack's voltage V (V, within +-Vmax) to an "effective voltage" y (V): the voltage a linear stack
would need for the same stroke.  The testbed's force is the actuator gain (N/V) times y, so y / Vmax is the
stroke as a fraction of the stroke at full voltage.  Both are normalised so that the major loop (V swept
between -Vmax and +Vmax) ends at y = +-Vmax: the hysteresis bends the loop without changing the stroke at
full voltage.

Width
-----
The loop's *width* is the largest vertical distance between the major loop's rising and falling branches as a
fraction of its stroke range (2 Vmax): h = max_V (y_down(V) - y_up(V)) / (2 Vmax).  Both loops here are
symmetric, so the widest point is at V = 0.  Multilayer stacks driven by voltage show h = 0.10-0.15.

Prandtl–Ishlinskii (PI)
-----------------------
y = sum_i w_i F_i[V], N play operators with thresholds r_i = Vmax i / N (i = 0 .. N-1; r_0 = 0 is the linear
part) and weights w_i >= 0:

    F_i:  p_i <- max(V - r_i, min(V + r_i, p_i)),  starting at p_i = 0 (the virgin state, V = 0).

On the major loop an operator's branches are 2 min(r_i, Vmax - r_i) apart at V = 0 and its stroke range is
2 (Vmax - r_i), so with the normalisation sum_i w_i (Vmax - r_i) = Vmax the width is
h = sum_i w_i min(r_i, Vmax - r_i) / Vmax.  The weights follow w_i = a exp(-s i / N) for i >= 1 (``shape``
s: 0 spreads the hysteresis over every threshold, a larger s puts it at the small ones, a rounder loop) and
w_0 = b, with a and b solved from the width and the normalisation.  b > 0 is needed (a stack always moves
at once when the voltage turns), so h is below h_max(s, N) = sum_{i>=1} e^{-si/N} min(r_i, Vmax - r_i) /
sum_{i>=1} e^{-si/N} (Vmax - r_i) (about 0.49 for s = 0).  The inverse of a PI operator is a PI operator
(:func:`pi_inverse`), which is what a compensator puts in the drive path.

Bouc–Wen
--------
y = g (V - z) with the hysteretic state z obeying, for n = 1 (the piezo form of Low and Guo),

    dz = alpha dV - beta |dV| z - gamma dV |z|,   gamma = beta,

``shape`` is beta Vmax (how soon z saturates over the stroke: a larger value, a more rectangular loop),
alpha is solved from the width (bisection on the loop this module computes) and g from the normalisation.
Between two samples V moves linearly, and on each piece dz/dV = alpha - kappa z with kappa fixed by the
signs of dV and z, whose solution is exact (:func:`bouc_wen_step`): no step-size error at any rate.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# numba caches by file: this changes with the kernel package and these modules (mslms.control.kernels.digest)
KERNELS_DIGEST = "bdd38eed9929f5c6"

_inline = njit(cache=True, nogil=True, _nrt=False, inline="always")

#: the kinds of hysteresis a stack can have (scene key ``actuators.hysteresis``)
HYSTERESIS = ("none", "bouc-wen", "prandtl-ishlinskii")


# ---- Prandtl–Ishlinskii ----------------------------------------------------------------------------------
def pi_thresholds(v_max: float, n_ops: int) -> np.ndarray:
    """Thresholds r_i = v_max i / n_ops, i = 0 .. n_ops - 1 (V), shape (n_ops,)."""
    return v_max * np.arange(n_ops) / n_ops


def pi_max_width(shape: float, n_ops: int) -> float:
    """The widest loop a PI operator of this shape and size can have (all weight in the play operators)."""
    r = pi_thresholds(1.0, n_ops)[1:]
    p = np.exp(-shape * np.arange(1, n_ops) / n_ops)
    return float(np.sum(p * np.minimum(r, 1.0 - r)) / np.sum(p * (1.0 - r)))


def pi_weights(width: float, shape: float, v_max: float, n_ops: int) -> tuple[np.ndarray, np.ndarray]:
    """Thresholds and weights (each (n_ops,)) of the PI operator whose major loop over +-v_max has ``width``.

    Raises
    ------
    ValueError
        ``width`` outside [0, :func:`pi_max_width`).
    """
    h_max = pi_max_width(shape, n_ops)
    if not 0.0 <= width < h_max:
        raise ValueError(f"width must be in [0, {h_max:.4g}) for shape {shape:g} and {n_ops} operators, got {width!r}")
    r = pi_thresholds(v_max, n_ops)
    p = np.exp(-shape * np.arange(n_ops) / n_ops)
    p[0] = 0.0
    a = width * v_max / float(np.sum(p * np.minimum(r, v_max - r)))
    b = 1.0 - a * float(np.sum(p * (v_max - r))) / v_max
    w = a * p
    w[0] = b
    return r, w


def pi_inverse(r: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Thresholds and weights of the inverse PI operator (each (n,)).

    For thresholds 0 = r_0 < r_1 < ... and weights w_0 > 0, w_i >= 0, the inverse of y = sum w_i F_{r_i}[V]
    is V = sum w'_j F_{r'_j}[y], with r'_j = sum_{i<=j} w_i (r_j - r_i), w'_0 = 1 / w_0 and
    w'_j = -w_j / (W_j W_{j-1}), W_j = w_0 + ... + w_j (both from the virgin state).
    """
    r = np.asarray(r, float)
    w = np.asarray(w, float)
    if not w[0] > 0:
        raise ValueError(f"a PI operator with no linear part (w_0 = {w[0]!r}) has no inverse")
    cw = np.cumsum(w)
    rp = np.array([float(np.sum(w[: j + 1] * (r[j] - r[: j + 1]))) for j in range(r.size)])
    wp = np.empty_like(w)
    wp[0] = 1.0 / w[0]
    wp[1:] = -w[1:] / (cw[1:] * cw[:-1])
    return rp, wp


@_inline
def pi_step(r, w, p, v):
    """One sample of the PI operator: the play states ``p`` (n,) moved by input ``v``; returns the output."""
    y = 0.0
    for i in range(r.shape[0]):
        lo, hi = v - r[i], v + r[i]
        q = p[i]
        if q < lo:
            q = lo
        elif q > hi:
            q = hi
        p[i] = q
        y += w[i] * q
    return y


def pi_apply(r: np.ndarray, w: np.ndarray, v: np.ndarray, p: np.ndarray | None = None) -> np.ndarray:
    """The PI operator over a sequence ``v`` (n,) from play states ``p`` (virgin when None): the output (n,)."""
    p = np.zeros(len(r)) if p is None else p
    return np.array([pi_sample(r, w, p, float(x)) for x in np.asarray(v, float)])


@njit(cache=True, nogil=True, _nrt=False)
def pi_sample(r, w, p, v):
    return pi_step(r, w, p, v)


# ---- Bouc–Wen --------------------------------------------------------------------------------------------
_BW_ALPHA_MAX = 1.0 - 1e-9  # alpha < 1: the stroke V - z keeps rising with V on every branch


@_inline
def _bw_piece(alpha, k, z, x):
    """z after a move ``x`` along dz/dV = alpha - k z (a decaying exponential for every piece here)."""
    if k == 0.0:
        return z + alpha * x
    return z + (alpha / k - z) * -math.expm1(-k * x)


@_inline
def _bw_to_zero(alpha, k, z):
    """The move that brings z to 0 along dz/dV = alpha - k z (z moving towards 0)."""
    if k == 0.0:
        return -z / alpha
    return math.log((alpha - k * z) / alpha) / k


@_inline
def bouc_wen_step(alpha, beta, gamma, z, dv):
    """The state z after the input moves by ``dv`` (linearly), exactly.

    On a piece where the signs of dV and z are fixed, dz/dV = alpha - k z with k = beta + gamma (rising, z >= 0),
    beta - gamma (rising, z < 0), gamma - beta (falling, z > 0), -(beta + gamma) (falling, z <= 0); a move
    that takes z through 0 is split there (z only turns towards the sign of the move)."""
    if dv > 0.0:
        if z < 0.0:
            k = beta - gamma
            x0 = _bw_to_zero(alpha, k, z)
            if x0 >= dv:
                return _bw_piece(alpha, k, z, dv)
            dv -= x0
            z = 0.0
        return _bw_piece(alpha, beta + gamma, z, dv)
    if dv < 0.0:
        if z > 0.0:
            k = gamma - beta
            x0 = _bw_to_zero(alpha, k, z)
            if x0 <= dv:
                return _bw_piece(alpha, k, z, dv)
            dv -= x0
            z = 0.0
        return _bw_piece(alpha, -(beta + gamma), z, dv)
    return z


@njit(cache=True, nogil=True, _nrt=False)
def _bouc_wen_run(alpha, beta, gamma, v, z0, out):
    z = z0
    prev = 0.0
    for i in range(v.shape[0]):
        z = bouc_wen_step(alpha, beta, gamma, z, v[i] - prev)
        prev = v[i]
        out[i] = z


def bouc_wen_states(alpha: float, beta: float, gamma: float, v: np.ndarray, z0: float = 0.0) -> np.ndarray:
    """The state z (n,) along the input sequence ``v`` (n,), V, starting at V = 0 with z = ``z0``."""
    v = np.ascontiguousarray(v, dtype=float)
    out = np.empty(v.shape[0])
    _bouc_wen_run(float(alpha), float(beta), float(gamma), v, float(z0), out)
    return out


def _bw_loop(alpha: float, beta: float, v_max: float, points: int = 2001) -> tuple[float, float]:
    """(width, g) of the Bouc–Wen major loop over +-v_max (gamma = beta): the third cycle of a triangle from
    the virgin state (closed by then), read at V = 0 on each branch and at the loop's two ends."""
    up = np.linspace(-v_max, v_max, points)  # points odd: up[points // 2] is V = 0 exactly
    path = np.concatenate([np.linspace(0.0, v_max, points), *([up[::-1], up] * 3)])
    z = bouc_wen_states(alpha, beta, beta, path)
    n, mid = points, points // 2
    z_up, z_down = z[-n:], z[-2 * n : -n]  # the last rising branch and the falling one before it
    span = (v_max - z_up[-1]) - (-v_max - z_up[0])  # V - z at the loop's two ends
    g = 2.0 * v_max / span
    return g * (z_up[mid] - z_down[mid]) / (2.0 * v_max), g


def bouc_wen_parameters(width: float, shape: float, v_max: float) -> tuple[float, float, float, float]:
    """(alpha, beta, gamma, g) of the Bouc–Wen stack whose major loop over +-v_max has ``width``.

    ``shape`` = beta v_max > 0; gamma = beta.  Raises ValueError when no alpha in (0, 1) gives the width.
    """
    beta = shape / v_max
    lo, hi = 0.0, _BW_ALPHA_MAX
    w_hi = bouc_wen_max_width(shape)
    if not 0.0 <= width < w_hi:
        raise ValueError(f"width must be in [0, {w_hi:.4g}) for a Bouc-Wen stack of shape {shape:g}, got {width!r}")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _bw_loop(mid, beta, v_max)[0] < width:
            lo = mid
        else:
            hi = mid
    alpha = 0.5 * (lo + hi)
    return alpha, beta, beta, _bw_loop(alpha, beta, v_max)[1]


def bouc_wen_max_width(shape: float) -> float:
    """The widest Bouc–Wen major loop of this shape (alpha just under 1: at 1 the stroke stops on a reversal);
    scale-free, as ``shape`` is beta Vmax."""
    return _bw_loop(_BW_ALPHA_MAX, shape, 1.0)[0]


def max_width(kind: str, shape: float, n_ops: int) -> float:
    """The widest major loop a stack of this kind and shape can have (``width`` must stay below it)."""
    if kind == "prandtl-ishlinskii":
        return pi_max_width(shape, n_ops)
    if kind == "bouc-wen":
        return bouc_wen_max_width(shape)
    return 1.0


def major_loop_width(v: np.ndarray, y: np.ndarray, v_max: float) -> float:
    """The measured width of a loop: the largest distance between the falling and rising branches of a
    record (``v`` sweeping up and down over +-v_max, ``y`` its output) over the loop's range (2 v_max),
    reading each branch at the same voltages by interpolation."""
    dv = np.diff(v)
    rising, falling = dv > 0, dv < 0
    grid = np.linspace(-0.95 * v_max, 0.95 * v_max, 381)
    vu, yu = v[1:][rising], y[1:][rising]
    vd, yd = v[1:][falling], y[1:][falling]
    o_u, o_d = np.argsort(vu), np.argsort(vd)
    up = np.interp(grid, vu[o_u], yu[o_u])
    down = np.interp(grid, vd[o_d], yd[o_d])
    return float(np.max(down - up) / (2.0 * v_max))
