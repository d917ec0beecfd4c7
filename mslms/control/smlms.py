"""Sliding-mode LMS methods ``sm-lms1`` (paper eq. 28-35) and ``sm-lms2`` (eq. 37-41, fig. 4).

Both use the sliding variable of the error plane s_k = alpha e_k + e_{k-1} (per sensor).

``sm-lms1`` descends E[s_k²] instead of E[e_k²]; with e = d + y (library convention) eq. 35 reads

    w_{k+1} = (1 - mu*gamma) w_k - mu u_k (alpha² e_k + alpha e_{k-1}) = ... - mu alpha s_k u_k

For a slowly varying error (e_{k-1} ~ e_k) it is LMS with step mu alpha (alpha + 1); alpha > 0 keeps the
step positive at low frequency, which is why alpha must be positive.

``sm-lms2`` keeps the LMS feedforward y_F and adds sliding-mode feedback with a boundary layer:

    y_C = M sat(s / epsilon)       (sat(x) = x for |x| <= 1, sign(x) beyond: eq. 40-41, continuous)
    y   = y_F - sign(S) y_C        (paper: y = y_F - y_C with e = d - S y)

The feedback opposes the error through the control path, so its sign (and, multichannel, its direction)
comes from the path model: the dominant impulse-response tap G0 (L x M) gives y_C,m = M sat((Γ s)_m/ε)
with Γ = G0ᵀ / max|G0|.  Without a path model the path is taken as +identity (M == L).
The feedback acts on s of the previous sample (one-sample computation delay).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Controller, pfield
from .kernels.codes import FeedbackLaw, FeedforwardRule
from .lms import LMSParams
from .registry import register


@dataclass(frozen=True, kw_only=True)
class SMLMS1Params(LMSParams):
    alpha: float = pfield(2.0, low=0.0, low_open=True, doc="sliding surface s = alpha e_k + e_{k-1}")
    filtered: bool = pfield(False, doc="filter the reference through the path model")


@dataclass(frozen=True, kw_only=True)
class SMLMS2Params(SMLMS1Params):
    gain: float = pfield(0.1, low=0.0, doc="sliding-mode feedback magnitude M (drive units)")
    epsilon: float = pfield(0.1, low=0.0, low_open=True, doc="boundary-layer thickness (error units)")


@register
class SMLMS1(Controller):
    name = "sm-lms1"
    summary = "sliding-mode LMS 1 (eq. 35): w <- w - mu alpha s u"
    Params = SMLMS1Params
    ff_rule = FeedforwardRule.SMLMS1


@register
class SMLMS2(Controller):
    name = "sm-lms2"
    summary = "sliding-mode LMS 2 (eq. 37-41): LMS + boundary-layer sliding-mode feedback"
    Params = SMLMS2Params
    ff_rule = FeedforwardRule.LMS
    fb_law = FeedbackLaw.SMC

    def _design(self):
        return {"gam": feedback_direction(self.path, self.n_act, self.n_err)}

    def refresh_from_online(self):
        """The feedback direction Γ from the online model's dominant tap block."""
        if not self.online_active:
            return None
        try:
            gam = feedback_direction(self.online_model(), self.n_act, self.n_err)
        except ValueError as exc:
            return f"rejected: {exc}"
        self.kernel.write({"gam": gam})
        return "accepted"


def boundary_layer(s, gain: float, epsilon: float):
    """Eq. 40-41: -M sign(s) outside the layer |s| > epsilon, -(M/epsilon) s inside (continuous)."""
    return -gain * np.clip(np.asarray(s, dtype=float) / epsilon, -1.0, 1.0)


def feedback_direction(path, n_act: int, n_err: int) -> np.ndarray:
    """Γ (M, L): maps the sensors' sliding variables to actuator feedback along the path's gain sign."""
    if path is None:
        if n_act != n_err:
            raise ValueError(
                f"sliding-mode feedback without a path model needs n_act == n_err, got n_act={n_act}, n_err={n_err}"
            )
        return np.eye(n_act)
    g0 = path.dominant_gain()
    scale = np.max(np.abs(g0))
    if scale == 0.0:
        raise ValueError("path model has zero gain: the sign of the sliding-mode feedback is undefined")
    return g0.T / scale
