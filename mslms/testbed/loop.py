"""The one closed loop where plant and controller meet.

Timing (one control tick = ``divider`` physics steps):

1. the drive computed ``delay`` ticks ago is applied (zero-order hold for the whole tick);
2. the physics steps run, each with its own excitation sample (the mesh force is a physics-rate input);
3. the error sensors are sampled (dynamic part, optional first-order anti-alias filter run at the physics
   rate, additive seeded noise);
4. the controller adapts with that error and gives the next drive (``Controller.update``).

With ``delay = 1`` (one sample of computation delay, the default) the drive computed from the sample at
t_k reaches the actuators at t_{k+1}.  Everything is seeded: the same inputs give the same bits.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..plant import MujocoPlant


def _lowpass(filt, tmp, x, rest, a) -> None:
    """filt += a (x - rest - filt), in place (runs every physics step: no temporaries)."""
    np.subtract(x, rest, out=tmp)
    tmp -= filt
    tmp *= a
    filt += tmp


@dataclass
class LoopRecord:
    """Control-rate records of one loop segment (monitor channels every ``record_divider`` ticks)."""

    error: np.ndarray  # (n, L) sampled error, as the controller saw it
    drive: np.ndarray  # (n, M) drive applied during each tick, V
    computed: np.ndarray  # (n, M) drive computed at the end of each tick (before the delay), V
    monitor: np.ndarray  # (n // record_divider, P)


class ClosedLoop:
    """Drive a :class:`MujocoPlant` tick by tick with a controller, a probe signal or nothing.

    Parameters
    ----------
    plant : MujocoPlant
        Settled before use.
    divider : int
        Physics steps per control tick.
    delay : int
        Control ticks between computing a drive and applying it.
    noise_rms : float
        Sensor noise added to each sampled error, rms in sensor units.
    antialias_hz : float
        First-order low-pass on the error sensors at the physics rate; 0 = off.
    seed : int
        Seeds the sensor noise.
    """

    def __init__(
        self,
        plant: MujocoPlant,
        divider: int,
        delay: int = 1,
        noise_rms: float = 0.0,
        antialias_hz: float = 0.0,
        seed: int = 0,
    ):
        self.plant = plant
        self.divider = int(divider)
        self.delay = int(delay)
        self.noise_rms = float(noise_rms)
        self.antialias_hz = float(antialias_hz)
        self._aa = 1.0 - np.exp(-2.0 * np.pi * antialias_hz * plant.dt) if antialias_hz > 0 else 0.0
        self._rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
        self.reset()

    @property
    def control_hz(self) -> float:
        return 1.0 / (self.plant.dt * self.divider)

    def _check(self, n, excitation, reference, controller, probe) -> None:
        """Shapes first: the compiled controller tick does no bounds checks."""
        p = self.plant
        if excitation is not None:
            width = 1 if excitation.ndim == 1 else excitation.shape[1]
            if excitation.shape[0] != n * self.divider or width != len(p.excitation_names):
                raise ValueError(
                    f"excitation must have shape ({n * self.divider}, {len(p.excitation_names)}) "
                    f"(physics steps, excitation channels), got {excitation.shape}"
                )
        if controller is not None:
            if (controller.n_act, controller.n_err) != (p.n_act, p.n_err):
                raise ValueError(
                    f"controller has M={controller.n_act}, L={controller.n_err}; the plant has "
                    f"M={p.n_act} actuators and L={p.n_err} error sensors"
                )
            if reference is None or reference.shape != (n, controller.n_refs):
                shape = None if reference is None else reference.shape
                raise ValueError(f"reference must have shape ({n}, {controller.n_refs}), got {shape}")
        if probe is not None and probe.shape != (n, p.n_act):
            raise ValueError(f"probe must have shape ({n}, {p.n_act}), got {probe.shape}")

    def reset(self) -> None:
        """Empty the delay line and the filter (the plant state is the caller's)."""
        self._pending = np.zeros((self.delay + 1, self.plant.n_act))  # computed, not yet applied drives
        self._filtered = np.zeros(self.plant.n_err)
        self._tick = 0

    def run(
        self,
        n: int,
        excitation=None,
        reference=None,
        controller=None,
        probe=None,
        record_divider: int = 1,
        on_block=None,
    ) -> LoopRecord:
        """Run ``n`` control ticks.

        Parameters
        ----------
        n : int
        excitation : ndarray, shape (n * divider, n_channels), optional
            Excitation actuator values at each physics step (None: zero).  With one channel a shape
            (n * divider,) array is accepted too (the cheapest: a scalar write per step).
        reference : ndarray, shape (n, R), optional
            Reference sample at each tick (needed with a controller).
        controller : optional
            Anything with ``update(e, r, out)`` (a :class:`~mslms.control.Controller`).
        probe : ndarray, shape (n, M), optional
            A drive sequence to apply instead of a controller (identification).
        record_divider : int
            Keep the monitor channels every ``record_divider`` ticks.
        on_block : callable, optional
            Called with the number of ticks done every 1024 ticks (progress).
        """
        p = self.plant
        self._check(n, excitation, reference, controller, probe)
        m, d = p.model, p.data
        step = mujoco.mj_step
        ctrl, sd = d.ctrl, d.sensordata
        ch = p.channels
        act, exc, err, mon = ch.actuators, ch.excitation, ch.error, ch.monitor
        rest = ch.error_rest
        div, D = self.divider, self.delay
        L, M = p.n_err, p.n_act
        E = np.empty((n, L))
        # drives: rows 0..D hold the ones computed before this call; tick k applies row k and computes
        # row k + D + 1, so the applied record is drives[:n] and the computed one drives[D + 1:]
        drives = np.empty((n + D + 1, M))
        drives[: D + 1] = self._pending
        t0 = self._tick  # global tick count: the monitor decimation does not depend on how runs are split
        first = (-t0) % record_divider
        P = np.empty((0 if first >= n else (n - 1 - first) // record_divider + 1, len(p.monitor_names)))
        noise = self._rng.standard_normal((n, L)) * self.noise_rms if self.noise_rms > 0 else None
        aa, filt = self._aa, self._filtered
        tmp = np.empty(L)
        if excitation is not None and excitation.ndim == 2 and excitation.shape[1] == 1:
            excitation = excitation[:, 0]
        if excitation is not None and excitation.ndim == 1:
            exc = exc.start  # one channel: a scalar write per physics step
        zeros = np.zeros(M)
        e = np.empty(L)  # reused: the controller uses the sample at once, E keeps the copy
        kernel = getattr(controller, "tick_kernel", None)
        if kernel is not None:  # the compiled tick straight away: this loop's arrays are float64 of the right shape
            fn, ib, fb = kernel()
            if reference.dtype != np.float64 or not reference.flags.c_contiguous:
                reference = np.ascontiguousarray(reference, dtype=np.float64)
        subtract = np.subtract
        j = 0
        for k in range(n):
            ctrl[act] = drives[k]
            if excitation is not None:
                for _ in range(div):
                    ctrl[exc] = excitation[j]
                    step(m, d)
                    j += 1
                    if aa:
                        _lowpass(filt, tmp, sd[err], rest, aa)
            elif aa:
                for _ in range(div):
                    step(m, d)
                    _lowpass(filt, tmp, sd[err], rest, aa)
            else:
                step(m, d, nstep=div)
            if aa:
                e[:] = filt
            else:
                subtract(sd[err], rest, out=e)
            if noise is not None:
                e += noise[k]
            E[k] = e
            if kernel is not None:
                fn(ib, fb, e, reference[k], drives[k + D + 1])
            elif controller is not None:
                controller.update(e, reference[k], out=drives[k + D + 1])
            elif probe is not None:
                drives[k + D + 1] = probe[k]
            else:
                drives[k + D + 1] = zeros
            if (t0 + k) % record_divider == 0:
                P[(k - first) // record_divider] = sd[mon]
            if on_block is not None and k % 1024 == 1023:
                on_block(1024)
        if ch.monitor_rest.size:
            P -= ch.monitor_rest
        self._pending = drives[n:].copy()
        self._tick = t0 + n
        if on_block is not None:
            on_block(n % 1024)
        return LoopRecord(error=E, drive=drives[:n], computed=drives[D + 1 :], monitor=P)
