"""The stability of a controller's MPSMC feedback on the identified control path, predicted before it runs.

What both ``mslms design`` (:mod:`mslms.testbed.design`, the full loop analysis) and every run
(:meth:`mslms.testbed.testbed.Testbed.run`, one warning line) need: the identified model the prediction is made
on, and the cheap check of the closed loop's poles on it.
"""

from __future__ import annotations

from ..control import ControlPath
from ..control import loop_analysis as la

#: the identified model the prediction is made on: the ARX model MPSMC is designed on.  Measured on
#: gearbox_mesh and bench_strut it predicts every line within 0.5 dB where the loop is stable, while the FIR
#: (64 / 512 taps, truncated before the lightly damped modes die out) misses by up to 15 dB and calls
#: stable loops unstable (docs/loop-design.md)
PREDICTION_MODEL = "arx"


def identified_models(ident) -> dict:
    """The identified models of a :class:`~mslms.testbed.identify.PathIdentification` by name: ``arx`` (the
    ARX model) and ``fir`` (the FIR path as a :class:`~mslms.control.ControlPath`)."""
    return {"arx": ident.arx, "fir": ControlPath(fir=ident.path.fir)}


def unstable_feedback_warning(ctrl, ident) -> str | None:
    """One line when ``ctrl`` has MPSMC feedback whose loop on the identified model is unstable, else None
    (also for no controller, no identification or no MPSMC feedback)."""
    if ctrl is None or ident is None or not la.has_mpsmc_feedback(ctrl):
        return None
    rho = la.spectral_radius(identified_models(ident)[PREDICTION_MODEL], la.controller_feedback(ctrl))
    if rho < 1.0:
        return None
    first = ctrl.controllers[0] if hasattr(ctrl, "controllers") else ctrl
    return (
        f"warning: {first.name} feedback with lam={first.params.lam:g} is predicted UNSTABLE on the identified "
        f"control path (closed-loop spectral radius {rho:.4f} >= 1); try `mslms design SCENE --auto-lam`"
    )
