"""Normalised LMS, ``nlms``.

    w_{k+1} = (1 - mu*gamma) w_k - mu / (delta + |x_k|²) x_k e_k

with x_k the regressor of one actuator (the reference history, or with ``filtered=True`` the reference
filtered through the control-path model, summed over sensors).  Stable in the mean for 0 < mu < 2
whatever the reference level; ``delta`` is the power floor that keeps the step finite at zero input.
"""

from __future__ import annotations

from dataclasses import dataclass

from .base import Controller, pfield
from .kernels.codes import FeedforwardRule
from .lms import LMSParams
from .registry import register


@dataclass(frozen=True, kw_only=True)
class NLMSParams(LMSParams):
    mu: float = pfield(0.5, low=0.0, high=2.0, low_open=True, high_open=True, doc="normalised step size")
    delta: float = pfield(1e-6, low=0.0, low_open=True, doc="regressor power floor")
    filtered: bool = pfield(False, doc="filter the reference through the path model (filtered-x NLMS)")


@register
class NLMS(Controller):
    name = "nlms"
    summary = "normalised LMS: w <- w - mu/(delta + |x|²) x e"
    Params = NLMSParams
    ff_rule = FeedforwardRule.NLMS
