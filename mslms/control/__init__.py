"""The controller library: LMS family, sliding-mode LMS, MPSMC and MPSM-LMS.

Sign convention (the one for the whole library)
-----------------------------------------------
Contributions add at a physical sensor: the error is

    e = d + S y

with d the disturbance at the sensor, y the drive and S the control path (actuator -> sensor).  Every
update law descends the gradient of that e.  The paper writes e = d - y* (the path output subtracted);
its laws are recovered with y* = -S y, e.g. its w + mu u e (eq. 11) is w - mu u e here.  A controller
given a path model of the wrong sign diverges (a test checks it).

Contract (every controller): ``y = c.output(r)`` with r (R,) -> y (M,); then ``c.adapt(e)`` with e (L,);
``c.update(e, r)`` fuses the two for closed loops; ``c.reset()``.  ``run_signal`` runs any controller over
arrays (compiled loop, the same numbers as the per-sample calls).  Every controller has leakage (where it
adapts), output limits with anti-windup, and a divergence watchdog: on non-finite or runaway error,
weights or drive it stops adapting, drives zero and reports ``c.divergence`` (sample index, reason).

This package imports numpy, scipy and numba only (no mujoco, matplotlib or viser).
"""

from . import fxlms, lms, mpsmc, nlms, smlms  # noqa: F401  (register the algorithms)
from .base import Controller, Divergence, Params, Watchdog
from .decentralized import Decentralized
from .mpsmc import MPSMCDesign, MPSMCLinesDesign, design_mpsmc, design_mpsmc_lines
from .paths import ARXModel, ControlPath
from .registry import (
    CONTROLLERS,
    controller_names,
    controller_needs,
    get_controller,
    make_controller,
    model_based,
    register,
)
from .simulate import PathSimulator, SignalResult, run_signal

__all__ = [
    "CONTROLLERS",
    "ARXModel",
    "ControlPath",
    "Controller",
    "Decentralized",
    "Divergence",
    "MPSMCDesign",
    "MPSMCLinesDesign",
    "Params",
    "PathSimulator",
    "SignalResult",
    "Watchdog",
    "controller_names",
    "controller_needs",
    "design_mpsmc",
    "design_mpsmc_lines",
    "get_controller",
    "make_controller",
    "model_based",
    "register",
    "run_signal",
]
