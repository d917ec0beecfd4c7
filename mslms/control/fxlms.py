"""Filtered-x LMS, ``fxlms`` (paper eq. 12).

The reference is filtered through the control-path model S* (L x M FIR) before it enters the gradient;
for L sensors and M actuators the multichannel gradient sums over the sensors:

    x'_{l,m,r}(k) = (S*_{l,m} * u_r)(k)
    w_{m,r,j} <- (1 - mu*gamma) w_{m,r,j} - mu sum_l e_l(k) x'_{l,m,r}(k - j)

It converges where the model's phase error is under 90 degrees at the reference frequencies; plain LMS
on the same path with phase over 90 degrees diverges.
"""

from __future__ import annotations

from .base import Controller
from .kernels.codes import FeedforwardRule
from .lms import LMSParams
from .registry import register


@register
class FxLMS(Controller):
    name = "fxlms"
    summary = "filtered-x LMS (eq. 12): w <- w - mu x' e, x' = S* u"
    Params = LMSParams
    ff_rule = FeedforwardRule.LMS
    needs_path = True
