"""What the supervisors (Python, between blocks) do to a controller's buffers: stop it, start it again after
a divergence, isolate an actuator or a sensor, restart the online schedule's floors after a known change.

A mixin of :class:`~.buffers.KernelBuffers` (``self.ib``, ``self.section``, ``self.view``, ``self.reset``);
no compiled code, so it is not part of the package's digest.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from . import layout as Lo
from .codes import DivergenceReason, RefitStage, SensorIsolation

#: after a divergence the online schedule's floors are taken this far down (30 dB): the identification that
#: follows runs to the end of its budget whatever the errors do meanwhile
RESTART_FLOOR = 1e-3


class Supervision:
    """The supervisors' writes into the buffers (see the module docstring)."""

    def restart(self, design: Mapping[str, np.ndarray]) -> None:
        """After the watchdog stopped the controller: weights, histories and the stop cleared as :meth:`reset`
        clears them, keeping what the run has learnt and decided: the sample count, the online model and its
        schedule (whose floors, from before the stop, make the error of a wrong model an excess: a new
        identification) and the references' step scales it gave, the isolated sensors and actuators and the
        watchdog's control-off level.  A refit
        whose record the reset clears is abandoned."""
        par = self.section("par")
        ms_ref = float(par[Lo.P_MSREF])
        k, n_iso = int(self.ib[Lo.I_K]), int(self.ib[Lo.I_NISO])
        ah = self.view("ah")
        iso = ah[:, Lo.A_ISO].copy()
        hl = self.view("hl").copy()
        qs = self.section("qs").copy()  # the steps as the online model scaled them (the model is kept)
        self.reset(design)
        self.section("qs")[:] = qs
        self.ib[Lo.I_K], self.ib[Lo.I_NISO] = k, n_iso
        ah[:, Lo.A_ISO] = iso
        view = self.view("hl")
        view[:] = hl
        view[:, Lo.H_MS] = hl[:, Lo.H_REF]  # the sensors' fast levels start again from their control-off ones
        par[Lo.P_MSREF] = par[Lo.P_MSF] = ms_ref
        self.ib[Lo.I_NREF] = self.ib[Lo.I_NREFMAX]
        osp = self.section("os")
        if osp.size > Lo.O_RS:
            osp[Lo.O_RS + Lo.RS_STAGE] = float(RefitStage.IDLE)
            osp[Lo.O_NW] = osp[Lo.O_STILL] = 0.0
            # an identification starts at once: the controller stands still (its step scale at 0, no settling
            # hold, no quiet time after the last refit), the hold-off and the budget count from here
            osp[Lo.O_CSC] = osp[Lo.O_SETTLE] = osp[Lo.O_QUIET] = 0.0
            osp[Lo.O_HOLD] = osp[Lo.O_BUD] = 0.0
            # and runs its whole budget (so that the refit has its record): the floors well under any level
            # the errors can fall to meanwhile (they restart from the levels then, at the budget's end)
            osp[Lo.O_FLF] *= RESTART_FLOOR
            osp[Lo.O_FLE] *= RESTART_FLOOR

    def isolate_actuator(self, m: int, isolated: bool) -> None:
        """Mark actuator ``m`` isolated (no control drive, probed at the full level) or back in service."""
        self.view("ah")[m, Lo.A_ISO] = 1.0 if isolated else 0.0

    def actuator_projection(self) -> np.ndarray:
        """Per actuator, the online model's projection on its own column, E[f ŝv_m] / E[ŝv_m²] (M,): 0 for a
        right model, the column's relative gain error otherwise (what the actuator supervisor reads)."""
        ah = self.view("ah")
        return ah[:, Lo.A_FS] / ah[:, Lo.A_SS]

    def reset_online_floors(self) -> None:
        """The online schedule's floors to the levels now: after a known change of the plant."""
        osp = self.section("os")
        osp[Lo.O_FLF], osp[Lo.O_FLE] = osp[Lo.O_PF], osp[Lo.O_PE]

    def isolate_sensor(self, l: int, reason: SensorIsolation) -> None:
        """Isolate sensor ``l`` from Python (the sensor supervisor) for good: the screening's clean-sample count
        that would take it back is held at minus infinity; a reset takes it back."""
        hl = self.view("hl")
        k = float(self.ib[Lo.I_K])
        if hl[l, Lo.H_STATUS] == 0.0:
            hl[l, Lo.H_STATUS] = 1.0
            hl[l, Lo.H_NISO] += 1.0
            if hl[l, Lo.H_NISO] == 1.0:
                hl[l, Lo.H_FIRST] = k
            hl[l, Lo.H_CHANGE] = k
            self.ib[Lo.I_NISO] += 1
        hl[l, Lo.H_REASON] = float(reason)
        hl[l, Lo.H_CLEAN] = -math.inf

    def stop(self, reason: DivergenceReason) -> None:
        """Stop the controller from Python (the actuator supervisor), as the kernels' tick does."""
        self.ib[Lo.I_DIV], self.ib[Lo.I_DIVK], self.ib[Lo.I_DIVWHY] = 1, self.ib[Lo.I_K], int(reason)
        self.section("y")[:] = 0.0
