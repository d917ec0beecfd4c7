"""The closed vocabularies of the controller kernels: one ``IntEnum`` each, the one place their codes are set.

The compiled kernels read these codes from the controller's integer buffer and branch on them explicitly
(no catch-all branch); the Python side (building a controller, reporting its state) uses the same members.
numba freezes plain integers as compile-time constants, so each kernel module takes ``int`` aliases of the
members it branches on (``FF_NLMS = int(FeedforwardRule.NLMS)``): the codes still come from here alone.
"""

from __future__ import annotations

from enum import IntEnum


class FeedforwardRule(IntEnum):
    """How the feedforward weights adapt (``ib[I_FF]``)."""

    NONE = 0  # no feedforward
    LMS = 1  # w <- keep w - mu e x
    NLMS = 2  # the step normalised by the (filtered) reference's power
    SMLMS1 = 3  # eq. 35: the error replaced by alpha (alpha e_k + e_{k-1})


class FeedbackLaw(IntEnum):
    """The feedback part of the drive (``ib[I_FB]``)."""

    NONE = 0
    SMC = 1  # sliding-mode feedback on the surface s = alpha e_k + e_{k-1}
    MPSMC = 2  # model predictive sliding mode on the error state (a predictor below)


class Predictor(IntEnum):
    """MPSMC's disturbance prediction over the horizon (``ib[I_PRED]``)."""

    HOLD = 0  # eq. 26: the last lumped disturbance held
    AR = 1  # an autoregressive predictor adapted online by NLMS
    FIXED = 2  # a fixed linear predictor set at design time
    LINES = 3  # the output-disturbance (parallel-model) law with an oscillator bank at known lines


class OnlineScheme(IntEnum):
    """Online control-path identification (``ib[I_ONL]``); the member names are the scene's scheme names."""

    OFF = 0
    ERIKSSON = 1  # constant auxiliary noise, modelling error = error less the model's noise estimate
    CLEANED = 2  # a cancelling filter on the reference cleans the modelling error; noise power scheduled

    @classmethod
    def from_name(cls, name: str) -> OnlineScheme:
        """The member of a scheme's name (``"off"``, ``"eriksson"``, ``"cleaned"``)."""
        try:
            return cls[name.upper()]
        except KeyError:
            valid = ", ".join(m.name.lower() for m in cls)
            raise ValueError(f"unknown online identification scheme {name!r}; valid: {valid}") from None


class DivergenceReason(IntEnum):
    """Why a controller stopped (``ib[I_DIVWHY]``); :data:`DIVERGENCE_TEXT` says it in words."""

    NONE = 0
    ERROR_NONFINITE = 1
    STATE_NONFINITE = 2
    WEIGHTS_RAN_AWAY = 3
    ERROR_GREW = 4
    DRIVE_RAN_AWAY = 5
    REFERENCE_NONFINITE = 6
    ALL_SENSORS_ISOLATED = 7
    PATH_MODEL_NONFINITE = 8
    ALL_ACTUATORS_ISOLATED = 9


DIVERGENCE_TEXT = {
    DivergenceReason.ERROR_NONFINITE: "non-finite error input",
    DivergenceReason.STATE_NONFINITE: "non-finite weights or state",
    DivergenceReason.WEIGHTS_RAN_AWAY: "weights ran away (|w| above weight_limit)",
    DivergenceReason.ERROR_GREW: "error grew above the watchdog's growth limit over its starting level",
    DivergenceReason.DRIVE_RAN_AWAY: "drive non-finite or ran away",
    DivergenceReason.REFERENCE_NONFINITE: "non-finite reference input",
    DivergenceReason.ALL_SENSORS_ISOLATED: "every error sensor failed (all isolated)",
    DivergenceReason.PATH_MODEL_NONFINITE: "the online control-path model ran away (non-finite)",
    DivergenceReason.ALL_ACTUATORS_ISOLATED: "every actuator failed (all isolated by the actuator supervisor)",
}


class SensorIsolation(IntEnum):
    """Why sensor health screening isolated a sensor (its health row's reason slot)."""

    NONE = 0
    NONFINITE = 1
    STUCK = 2
    IMPLAUSIBLE = 3
    GAIN = 4  # set from Python, by the sensor supervisor (its row of the online model scaled): held


SENSOR_ISOLATION_TEXT = {
    SensorIsolation.NONFINITE: "non-finite reading",
    SensorIsolation.STUCK: "stuck (the same reading repeated)",
    SensorIsolation.IMPLAUSIBLE: "implausible level",
    SensorIsolation.GAIN: "gain changed (its row of the online path model scaled)",
}


class RefitStage(IntEnum):
    """The stage of the least-squares refit running beside the loop (its progress slot ``RS_STAGE``)."""

    IDLE = 0
    NOISE = 1  # the normal equations' noise-noise first rows and columns
    DIAG = 2  # their diagonals, by recursion
    REFS = 3  # the noise-reference and reference-reference blocks
    START = 4  # each sensor's right-hand side and start
    CG = 5  # the conjugate-gradient iterations
    CHECK = 6  # the solution's check
    JUMP = 7  # the feedforward weights' step
    SWAP = 8  # the new model swapped in


class BlockLoop(IntEnum):
    """Which block loop a block of samples runs (:func:`~mslms.control.kernels.blocks.block_loop`)."""

    GENERAL = 0  # the streaming calls' per-sample code
    SISO_LMS = 1  # the paper's plain LMS, SISO, compiled alone
    SISO = 2  # a SISO pure feedforward of a rule in SISO_RULES, specialised


#: every enumeration of this module, for tests that walk them all
VOCABULARIES = (
    FeedforwardRule,
    FeedbackLaw,
    Predictor,
    OnlineScheme,
    DivergenceReason,
    SensorIsolation,
    RefitStage,
    BlockLoop,
)

# the int aliases the compiled kernels branch on (numba freezes a global int; the codes are the members')
FF_NONE, FF_LMS, FF_NLMS, FF_SMLMS1 = map(int, FeedforwardRule)
FB_NONE, FB_SMC, FB_MPSMC = map(int, FeedbackLaw)
PRED_HOLD, PRED_AR, PRED_FIXED, PRED_LINES = map(int, Predictor)
ONL_OFF, ONL_ERIKSSON, ONL_CLEANED = map(int, OnlineScheme)
RF_IDLE, RF_NOISE, RF_DIAG, RF_REFS, RF_START, RF_CG, RF_CHECK, RF_JUMP, RF_SWAP = map(int, RefitStage)
LOOP_GENERAL, LOOP_SISO_LMS, LOOP_SISO = map(int, BlockLoop)
ISO_NONFINITE, ISO_STUCK, ISO_IMPLAUSIBLE, ISO_GAIN = (int(m) for m in SensorIsolation if m)
(
    DIV_ERROR,
    DIV_STATE,
    DIV_WEIGHTS,
    DIV_GROWTH,
    DIV_DRIVE,
    DIV_REFERENCE,
    DIV_SENSORS,
    DIV_MODEL,
    DIV_ACTUATORS,
) = (int(m) for m in DivergenceReason if m)
