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

import copy
from dataclasses import dataclass

import mujoco
import numpy as np

from ..piezo.hysteresis import pi_sample
from ..piezo.stack import N_REC, StackModel, finish_tick_py, stack_tick
from ..plant import MujocoPlant
from .faults import LoopFaults, actuator_value_py, sensor_faults_py
from .scene import ENGINES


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
    weights: np.ndarray  # (n_w, n_weights) flattened controller weights after the ticks in weight_index
    weight_index: np.ndarray  # (n_w,) global tick of each weight snapshot
    # (n, M, N_REC) the piezo stacks per tick (mslms.piezo.stack.REC_NAMES), (0, M, N_REC) without a stack model
    stack: np.ndarray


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
    faults : LoopFaults, optional
        Sensor and actuator faults (:mod:`.faults`), at global ticks (counted from :meth:`reset`).
    stacks : StackModel, optional
        The piezo stacks and their amplifier between the drive and the actuators (:mod:`mslms.piezo.stack`),
        applied at every physics step; None: the drive goes to the actuators as it is.
    engine : {"compiled", "python"}
        ``compiled`` (the default) runs the ticks in :mod:`~mslms.testbed.loop_kernel` (``mj_step`` from
        numba, the GIL released); ``python`` is the reference loop it is tested against bit for bit.  A
        controller without a compiled tick (the decentralised structure) always runs in Python.
    """

    def __init__(
        self,
        plant: MujocoPlant,
        divider: int,
        delay: int = 1,
        noise_rms: float = 0.0,
        antialias_hz: float = 0.0,
        seed: int = 0,
        engine: str = "compiled",
        faults: LoopFaults | None = None,
        stacks: StackModel | None = None,
        compensator: tuple[np.ndarray, np.ndarray] | None = None,
    ):
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
        self.engine = engine
        self.plant = plant
        self.divider = int(divider)
        self.delay = int(delay)
        self.noise_rms = float(noise_rms)
        self.antialias_hz = float(antialias_hz)
        self._aa = 1.0 - np.exp(-2.0 * np.pi * antialias_hz * plant.dt) if antialias_hz > 0 else 0.0
        self._rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
        self.faults = faults if faults is not None else LoopFaults()
        if stacks is not None and stacks.n_act != plant.n_act:
            raise ValueError(f"stacks model {stacks.n_act} actuators, the plant has {plant.n_act}")
        self.stacks = stacks
        # the inverse PI operator in the drive path: thresholds, weights, and a play state per actuator
        thr, wgt = compensator if compensator is not None else (np.zeros(0), np.zeros(0))
        self._comp = (np.ascontiguousarray(thr, float), np.ascontiguousarray(wgt, float))
        self._comp_play = np.zeros((plant.n_act, self._comp[0].size))
        self._fault_rng = np.random.default_rng(np.random.SeedSequence([seed, 13]))  # noise-burst faults
        self.reset()

    @property
    def ticks(self) -> int:
        """Ticks run since :meth:`reset` (the clock of the injected faults)."""
        return self._tick

    @property
    def compensated(self) -> bool:
        """Whether a hysteresis compensator sits in the drive path."""
        return self._comp[0].size > 0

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
        self._e = np.empty(self.plant.n_err)
        self._tick = 0
        self.faults.reset()
        if self.stacks is not None:
            self.stacks.reset()
        self._comp_play[:] = 0.0
        ch = self.plant.channels
        self._idx = tuple(_as_index(ix) for ix in (ch.actuators, ch.excitation, ch.error, ch.monitor))
        self.refresh_model()

    def run(
        self,
        n: int,
        excitation=None,
        reference=None,
        controller=None,
        probe=None,
        record_divider: int = 1,
        on_block=None,
        weights_every: int = 0,
        weights_origin: int = 0,
    ) -> LoopRecord:
        """Run ``n`` control ticks.

        Parameters
        ----------
        n : int
        excitation : ndarray, shape (n * divider, n_channels), optional
            Excitation actuator values at each physics step (None: zero).  With one channel a shape
            (n * divider,) array is accepted too.
        reference : ndarray, shape (n, R), optional
            Reference sample at each tick (needed with a controller).
        controller : optional
            Anything with ``update(e, r, out)`` (a :class:`~mslms.control.Controller`).
        probe : ndarray, shape (n, M), optional
            A drive sequence to apply instead of a controller (identification).
        record_divider : int
            Keep the monitor channels every ``record_divider`` ticks (of the global tick count).
        on_block : callable, optional
            Called with the number of ticks done (progress): every 1024 ticks in Python, once per call
            compiled.
        weights_every, weights_origin : int
            With a controller, snapshot its weights (flattened) after every global tick j with
            (j - weights_origin + 1) % weights_every == 0 (0: none); in ``LoopRecord.weights``.
        """
        self._check(n, excitation, reference, controller, probe)
        if excitation is not None and excitation.ndim == 1:
            excitation = excitation[:, None]
        if reference is not None and (reference.dtype != np.float64 or not reference.flags.c_contiguous):
            reference = np.ascontiguousarray(reference, dtype=np.float64)
        if excitation is not None and (excitation.dtype != np.float64 or not excitation.flags.c_contiguous):
            excitation = np.ascontiguousarray(excitation, dtype=np.float64)
        compiled = self.engine == "compiled" and (controller is None or hasattr(controller, "tick_kernel"))
        run = self._run_compiled if compiled else self._run_python
        return run(n, excitation, reference, controller, probe, record_divider, on_block, weights_every, weights_origin)

    def _buffers(self, n, record_divider, weights_every, weights_origin, controller):
        """Records of one call: drives (with the pending rows first), monitor rows, weight rows, noise."""
        p = self.plant
        D, t0 = self.delay, self._tick
        drives = np.empty((n + D + 1, p.n_act))
        drives[: D + 1] = self._pending
        first = (-t0) % record_divider  # global tick count: the decimation does not depend on how runs are split
        n_mon = 0 if first >= n else (n - 1 - first) // record_divider + 1
        P = np.empty((n_mon, len(p.monitor_names)))
        n_w, size = 0, 0
        if weights_every > 0 and controller is not None:
            lead = _first_snapshot(t0, weights_every, weights_origin)
            n_w = 0 if lead >= n else (n - 1 - lead) // weights_every + 1
            size = np.size(controller.weights)
        W = np.empty((n_w, size))
        noise = self._rng.standard_normal((n, p.n_err)) * self.noise_rms if self.noise_rms > 0 else None
        fnoise = self._fault_rng.standard_normal((n, p.n_err)) if self.faults.has_noise else np.zeros((0, p.n_err))
        SR = np.zeros((n if self.stacks is not None else 0, p.n_act, N_REC))
        return drives, first, P, W, noise, fnoise, SR

    def _finish(self, n, drives, E, P, W, SR, t0, weights_every, weights_origin) -> LoopRecord:
        ch = self.plant.channels
        if ch.monitor_rest.size:
            P -= ch.monitor_rest
        D = self.delay
        self._pending = drives[n:].copy()
        self._tick = t0 + n
        w_index = np.zeros(0, dtype=np.int64)
        if W.shape[0]:
            lead = _first_snapshot(t0, weights_every, weights_origin)
            w_index = t0 + lead + weights_every * np.arange(W.shape[0], dtype=np.int64)
        return LoopRecord(
            error=E,
            drive=drives[:n],
            computed=drives[D + 1 :],
            monitor=P,
            weights=W,
            weight_index=w_index,
            stack=SR,
        )

    def _run_compiled(self, n, excitation, reference, controller, probe, record_divider, on_block, w_every, w_origin):
        from .loop_kernel import MODE_CONTROLLER, MODE_PROBE, MODE_ZERO, run_ticks

        p = self.plant
        ch = p.channels
        t0 = self._tick
        drives, first, P, W, noise, fnoise, SR = self._buffers(n, record_divider, w_every, w_origin, controller)
        L, M = p.n_err, p.n_act
        E = np.empty((n, L))
        lf = self.faults
        empty2 = _EMPTY2
        if controller is not None:
            _fn, ib, fb = controller.tick_kernel()
            mode = MODE_CONTROLLER
        else:
            ib, fb = _EMPTY_IB, _EMPTY1
            mode = MODE_PROBE if probe is not None else MODE_ZERO
        if probe is not None:
            probe = np.ascontiguousarray(probe, dtype=np.float64)
        n_exc = len(p.excitation_names)
        nw = run_ticks(
            self._addresses(),
            p.data.ctrl,
            p.data.sensordata,
            self._idx[0],
            self._idx[1],
            self._idx[2],
            self._idx[3],
            ch.error_rest,
            self.divider,
            excitation if excitation is not None else np.zeros((0, n_exc)),
            float(self._aa),
            self._filtered,
            noise if noise is not None else np.zeros((0, L)),
            mode,
            ib,
            fb,
            reference if reference is not None else empty2,
            probe if probe is not None else np.zeros((0, M)),
            drives,
            self.delay,
            self._e,
            E,
            P,
            t0,
            record_divider,
            first,
            W,
            w_every if W.shape[0] else 0,
            w_origin,
            lf.sf,
            lf.sv,
            lf.shold,
            fnoise,
            lf.af,
            lf.av,
            lf.ahold,
            *self._stack_arrays(M),
            SR,
            *self._comp,
            self._comp_play,
        )
        assert nw == W.shape[0]
        if on_block is not None:
            on_block(n)
        return self._finish(n, drives, E, P, W, SR, t0, w_every, w_origin)

    def _stack_arrays(self, M: int) -> tuple[np.ndarray, ...]:
        """The stacks' arrays for the compiled loop (parameters with no rows: none), and a drive scratch."""
        st = self.stacks
        if st is None:
            return _NO_STACK
        return st.par, st.state, st.plays, st.thresholds, st.weights, np.zeros(M)

    def _addresses(self) -> np.ndarray:
        from .loop_kernel import mj_step_address

        p = self.plant
        quiet = 0 if self._quiet_model is None else self._quiet_model._address
        return np.array([mj_step_address(), p.model._address, p.data._address, quiet], dtype=np.uint64)

    def refresh_model(self) -> None:
        """Take over changes made to ``plant.model`` (the compiled loop steps a sensor-less copy of it on the
        sub-steps whose sensors nobody reads: without an anti-alias filter only a tick's last sub-step is
        sampled, and sensors do not change the dynamics).  Called by :meth:`reset`."""
        self._quiet_model = None
        if self._aa == 0.0 and self.divider > 1:
            q = copy.copy(self.plant.model)
            q.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
            self._quiet_model = q

    def _run_python(self, n, excitation, reference, controller, probe, record_divider, on_block, w_every, w_origin):
        """The reference loop (and the path for controllers without a compiled tick)."""
        p = self.plant
        m, d = p.model, p.data
        step = mujoco.mj_step
        ctrl, sd = d.ctrl, d.sensordata
        ch = p.channels
        act, exc, err, mon = ch.actuators, ch.excitation, ch.error, ch.monitor
        rest = ch.error_rest
        div, D = self.divider, self.delay
        L, M = p.n_err, p.n_act
        t0 = self._tick
        drives, first, P, W, noise, fnoise, SR = self._buffers(n, record_divider, w_every, w_origin, controller)
        E = np.empty((n, L))
        lf = self.faults
        sensor_faulty, act_faulty = lf.sf.shape[0] > 0, lf.af.shape[0] > 0
        aa, filt = self._aa, self._filtered
        tmp = np.empty(L)
        if excitation is not None and excitation.shape[1] == 1:
            excitation = excitation[:, 0]
            exc = exc.start if isinstance(exc, slice) else int(exc[0])  # one channel: a scalar write per step
        zeros = np.zeros(M)
        e = np.empty(L)  # reused: the controller uses the sample at once, E keeps the copy
        kernel = getattr(controller, "tick_kernel", None)
        if kernel is not None:  # the compiled tick straight away: this loop's arrays are float64 of the right shape
            fn, ib, fb = kernel()
        subtract = np.subtract
        j = 0
        nw = 0
        st = self.stacks
        vcmd, yv = np.zeros(M), np.zeros(M)
        (cthr, cwgt), cplay = self._comp, self._comp_play
        comp = cthr.size > 0
        for k in range(n):
            tick = t0 + k
            if act_faulty:
                for a in range(M):
                    vcmd[a] = actuator_value_py(lf, tick, a, drives[k, a])
            else:
                vcmd[:] = drives[k]
            if st is not None:  # the stacks at the physics rate (the compiled sub-step, the same bits)
                for sub in range(div):
                    stack_tick(st.par, st.state, st.plays, st.thresholds, st.weights, vcmd, yv, SR[k], sub == 0)
                    ctrl[act] = yv
                    if excitation is not None:
                        ctrl[exc] = excitation[j]
                        j += 1
                    step(m, d)
                    if aa:
                        _lowpass(filt, tmp, sd[err], rest, aa)
                finish_tick_py(SR[k], st.state, div)
            elif excitation is not None:
                ctrl[act] = vcmd
                for _ in range(div):
                    ctrl[exc] = excitation[j]
                    step(m, d)
                    j += 1
                    if aa:
                        _lowpass(filt, tmp, sd[err], rest, aa)
            elif aa:
                ctrl[act] = vcmd
                for _ in range(div):
                    step(m, d)
                    _lowpass(filt, tmp, sd[err], rest, aa)
            else:
                ctrl[act] = vcmd
                step(m, d, nstep=div)
            if aa:
                e[:] = filt
            else:
                subtract(sd[err], rest, out=e)
            if noise is not None:
                e += noise[k]
            E[k] = e
            if sensor_faulty:
                sensor_faults_py(lf, fnoise, k, tick, e)
            if kernel is not None:
                fn(ib, fb, e, reference[k], drives[k + D + 1])
            elif controller is not None:
                controller.update(e, reference[k], out=drives[k + D + 1])
            elif probe is not None:
                drives[k + D + 1] = probe[k]
            else:
                drives[k + D + 1] = zeros
            if comp:  # the compensator between the controller and the amplifier
                row = drives[k + D + 1]
                for a in range(M):
                    row[a] = pi_sample(cthr, cwgt, cplay[a], row[a])
            if (t0 + k) % record_divider == 0:
                P[(k - first) // record_divider] = sd[mon]
            if nw < W.shape[0] and (t0 + k - w_origin + 1) % w_every == 0:
                W[nw] = np.ravel(controller.weights)
                nw += 1
            if on_block is not None and k % 1024 == 1023:
                on_block(1024)
        if on_block is not None:
            on_block(n % 1024)
        return self._finish(n, drives, E, P, W, SR, t0, w_every, w_origin)


def _first_snapshot(t0: int, every: int, origin: int) -> int:
    """Local tick of a call's first weight snapshot (global tick j snapshots when (j - origin + 1) % every == 0)."""
    return (origin - 1 - t0) % every


def _as_index(ix) -> np.ndarray:
    """A slice or index array of a plant channel as int64 indices (what the compiled loop takes)."""
    if isinstance(ix, slice):
        return np.arange(ix.start, ix.stop, ix.step or 1, dtype=np.int64)
    return np.asarray(ix, dtype=np.int64)


_EMPTY1 = np.zeros(0)
_EMPTY2 = np.zeros((0, 1))
_EMPTY_IB = np.zeros(0, dtype=np.int64)
_NO_STACK = (np.zeros((0, 1)), np.zeros((0, 1)), np.zeros((0, 0)), np.zeros(0), np.zeros(0), np.zeros(1))
