"""The feedforward step tied to the path model's gain at each reference's frequency.

A filtered-x LMS line converges at a rate and is stable up to a step that both scale with the squared gain
of the control path at the line's frequency: the largest singular value sigma(w) of the complex path matrix
S(e^{jw}) (L sensors x M actuators) sets the fastest mode, so the step bound is proportional to
1 / sigma(w)^2.  A step set on the plant as designed keeps its margin when the plant changes only if it is
rescaled by the change in sigma^2.  With online identification, each least-squares refit gives a model good
enough to read that change from: each reference's step scale becomes

    q_r = (sigma_0(w_r) / sigma(w_r))^2, clipped to 10^(+-limit_db / 10),

with sigma_0 the gain of the model the controller was built with and sigma the refit model's, both at the
reference's frequency w_r now.  The frequency is read from the reference's own history (a sinusoid
satisfies r[n - 1] + r[n + 1] = 2 cos(w) r[n] exactly), so a reference that follows the shaft speed is
rescaled at the speed of the moment.  A reference that is not a sinusoid (broadband, or silent) keeps
q_r = 1.

Pure numpy: no plant or controller state here (:meth:`mslms.control.base.Controller.normalise_steps`
applies it).
"""

from __future__ import annotations

import math

import numpy as np

#: the step scale's range either way, dB (a model whose gain at a line fell by more than this is taken as not
#: believable there: a zero of the path near the line would otherwise ask for an unbounded step)
STEP_LIMIT_DB = 12.0
#: a reference is a sinusoid when its history satisfies the three-term recurrence to this share of its power
SINUSOID_RESIDUAL = 1e-6


def reference_frequency(history: np.ndarray) -> float | None:
    """The angular frequency (rad/sample) of a sinusoidal reference from its history, None when the history
    is not one sinusoid (or is silent).

    Parameters
    ----------
    history : ndarray, shape (H,)
        The reference's last H samples (any order: the recurrence is symmetric in time), H >= 3.

    Returns
    -------
    float or None
        w in [0, pi], the least-squares solution of r[n - 1] + r[n + 1] = 2 cos(w) r[n] over the history.
    """
    x = np.asarray(history, dtype=float)
    if x.size < 3:
        return None
    mid, sides = x[1:-1], x[:-2] + x[2:]
    power = float(np.dot(mid, mid))
    if not power > 0.0:
        return None
    c = float(np.dot(mid, sides)) / (2.0 * power)
    residual = sides - 2.0 * c * mid
    if float(np.dot(residual, residual)) > SINUSOID_RESIDUAL * 4.0 * power or abs(c) > 1.0 + 1e-9:
        return None
    return math.acos(min(1.0, max(-1.0, c)))


def path_gain(fir: np.ndarray, omega: float) -> float:
    """The largest singular value of the FIR path's frequency response at ``omega``.

    Parameters
    ----------
    fir : ndarray, shape (L, M, Ls)
        The path model (sensor units per V).
    omega : float
        rad/sample.

    Returns
    -------
    float
        sigma_max(sum_i fir[:, :, i] e^{-j omega i}), sensor units per V.
    """
    z = np.exp(-1j * omega * np.arange(fir.shape[2]))
    return float(np.linalg.norm(fir @ z, 2))


def step_scales(model: np.ndarray, initial: np.ndarray, histories: np.ndarray, limit_db: float = STEP_LIMIT_DB):
    """Each reference's step scale (R,) and its frequency (R,), rad/sample (NaN where it is not a sinusoid).

    Parameters
    ----------
    model : ndarray, shape (L, M, Ls)
        The path model now (the online model after a refit).
    initial : ndarray, shape (L, M, Ls)
        The model the step was designed on.
    histories : ndarray, shape (R, H)
        Each reference's recent history.
    limit_db : float
        The scale's range either way, dB (power).

    Returns
    -------
    scales : ndarray, shape (R,)
        (sigma_initial / sigma_model)^2 at each reference's frequency, clipped to 10^(+-limit_db / 10); 1 for
        a reference that is not a sinusoid, or where either model has no gain.
    omegas : ndarray, shape (R,)
    """
    lo, hi = 10.0 ** (-limit_db / 10.0), 10.0 ** (limit_db / 10.0)
    n_refs = histories.shape[0]
    scales, omegas = np.ones(n_refs), np.full(n_refs, np.nan)
    for r in range(n_refs):
        w = reference_frequency(histories[r])
        if w is None:
            continue
        omegas[r] = w
        g, g0 = path_gain(model, w), path_gain(initial, w)
        if g > 0.0 and g0 > 0.0:
            scales[r] = min(hi, max(lo, (g0 / g) ** 2))
    return scales, omegas
