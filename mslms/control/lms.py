"""Least mean squares, ``lms`` (paper eq. 11).

With the library's convention e = d + y (the drive adds at the sensor; no control path, actuator m
paired with sensor m) the stochastic-gradient step on E[e²] is

    w_{k+1} = (1 - mu*gamma) w_k - mu u_k e_k

(the paper writes e = d - y and w + mu u e: the same law).  ``gamma`` is the leakage.  The mean converges
for 0 < mu < 2 / lambda_max(E[u uᵀ]); for a sinusoidal reference of amplitude a and ``taps`` taps that is
about mu < 4 / (taps a²).  With a control path whose phase exceeds 90 degrees at the reference frequency
plain LMS diverges: use ``fxlms``.
"""

from __future__ import annotations

from dataclasses import dataclass

from .base import Controller, Params, pfield
from .kernels.codes import FeedforwardRule
from .registry import register

#: the forms of a filtered reference (``reference_filter``): the path model's FIR, or its complex gain
REFERENCE_FILTERS = ("fir", "phasor")


@dataclass(frozen=True, kw_only=True)
class LMSParams(Params):
    """Parameters every LMS-family feedforward shares."""

    taps: int = pfield(2, low=1, doc="adaptive FIR taps per reference and actuator")
    mu: float = pfield(0.01, low=0.0, low_open=True, doc="step size")
    leakage: float = pfield(0.0, low=0.0, doc="leakage gamma: w <- (1 - mu gamma) w - ...")
    reference_filter: str = pfield(
        "fir",
        choices=REFERENCE_FILTERS,
        doc="how a filtered reference is formed: 'fir' (the path model's FIR over the reference history, any "
        "reference) or 'phasor' (the model's complex gain at each sine/cosine pair's frequency: exact for a "
        "steady tone, needs reference pairs and a fixed model)",
    )

    def check(self) -> None:
        if self.mu * self.leakage >= 1.0:
            raise ValueError(
                f"mu * leakage must be < 1 (else weights flip sign each step), got "
                f"mu={self.mu:g}, leakage={self.leakage:g}"
            )


@register
class LMS(Controller):
    name = "lms"
    summary = "LMS (eq. 11): w <- w - mu u e"
    Params = LMSParams
    ff_rule = FeedforwardRule.LMS
