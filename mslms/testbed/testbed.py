"""The testbed: one scene assembled once, and the one place where a run is put together.

:class:`Testbed` builds, from a :class:`~mslms.testbed.scene.Scene`, everything a run needs: the plant
(the scene's, or the nominal one the controllers are designed on), the closed loop, the gear-mesh
excitation, the tachometer references, the control path identified on the nominal plant (once, cached)
and the controllers (through the registry, which says what each needs).  ``mslms run``, ``compare``,
``transmissibility``, ``identify``, ``design`` and the 3D view all go through it; plant and controller
meet only in :class:`~mslms.testbed.loop.ClosedLoop`.
"""

from __future__ import annotations

import math
import os
import shutil
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from ..control import Decentralized, Watchdog, controller_needs, get_controller, make_controller
from ..control.registry import filters_reference, uses_path_model
from ..core.validation import thread_count
from ..piezo.stack import StackModel
from ..plant import MujocoPlant
from ..signals.gearmesh import GearMeshGenerator, GearMeshSpec, SpeedProfile, Tachometer
from . import records
from .change_metrics import line_labels
from .faults import LoopFaults, faulted_paths
from .feedback_stability import unstable_feedback_warning
from .identify import PathIdentification, identify_control_path, linearization_check, reference_path
from .loop import ClosedLoop
from .records import RunRecords
from .results import SimResult
from .scene import Scene, SceneError
from .session import Block, RunSession

_WEIGHT_RECORDS_PER_S = 200  # weight snapshots per simulated second (weights are small but many)


def at_ticks(x: np.ndarray, divider: int) -> np.ndarray:
    """The physics-rate record ``x`` at each control-sample instant (the end of every tick)."""
    return x[divider - 1 :: divider]


class Testbed:
    """A scene assembled once.

    Parameters
    ----------
    scene : Scene
    identification : PathIdentification, optional
        The control path identified on the nominal plant; identified on first use when not given (and
        then shared by every :meth:`with_controller` copy).
    """

    __test__ = False  # not a pytest test class despite its name

    def __init__(self, scene: Scene, identification: PathIdentification | None = None):
        self.scene = scene
        self._tach = Tachometer(
            scene.reference_orders, quadrature=scene.reference.quadrature
        )  # stateless: built once, used every chunk
        self._ident = [identification]  # a shared cell: copies made by with_controller see one identification

    # ---- the parts -------------------------------------------------------------------------------------
    def plant(self, nominal: bool = False, settle: bool = True) -> MujocoPlant:
        """A new plant of the scene, settled; ``nominal`` ignores its mass/stiffness perturbation."""
        p = self.scene.plant
        plant = MujocoPlant(
            self.scene.model_path(),
            p.actuators,
            p.error_sensors,
            p.monitor_sensors,
            p.excitation_channels,
            p.excitation_gains,
            mass_scale=1.0 if nominal else p.mass_scale,
            stiffness_scale=1.0 if nominal else p.stiffness_scale,
        )
        if settle:
            plant.settle(self.scene.sim.settle_s)
        return plant

    def loop(self, plant: MujocoPlant, faults: bool = False) -> ClosedLoop:
        """The scene's closed loop (divider, delay, sensor noise, anti-alias filter) around ``plant``; with
        ``faults`` the scene's injected faults too (a run has them; identification, design and the
        transmissibility measure the healthy plant)."""
        s = self.scene
        return ClosedLoop(
            plant,
            s.sim.control_divider,
            delay=s.sensing.delay_samples,
            noise_rms=s.sensing.noise_rms,
            antialias_hz=s.sensing.antialias_hz,
            seed=s.sim.seed,
            engine=s.sim.engine,
            faults=LoopFaults.from_faults(
                s.active_faults, plant.error_names, plant.actuator_names, 1.0 / (plant.dt * s.sim.control_divider)
            )
            if faults
            else None,
            stacks=self.stacks(plant),
            compensator=self.compensator(plant),
        )

    def compensator(self, plant: MujocoPlant) -> tuple[np.ndarray, np.ndarray] | None:
        """The inverse PI operator in the drive path (``controller.compensation = "inverse"``), identified once
        from a quasi-static sweep of the scene's stacks (:func:`mslms.piezo.compensation.identify`)."""
        if self.scene.controller.compensation != "inverse":
            return None
        c = self.compensation(plant)
        return c.inverse_thresholds, c.inverse_weights

    def compensation(self, plant: MujocoPlant):
        """The identified compensator (:class:`~mslms.piezo.compensation.Compensator`), cached."""
        from ..piezo.compensation import identify

        if getattr(self, "_compensation", None) is None:
            a = self.scene.actuators
            v_max = float(np.min(np.abs(np.clip(plant.actuator_ranges, -1e300, 1e300))))
            self._compensation = identify(a.settings(), v_max, operators=a.operators, dt=plant.dt)
        return self._compensation

    def _bias_sensors(self) -> tuple[bool, ...]:
        """Which error sensors the screening checks for a bias: the accelerometers (a load cell's steady force
        is a real change of the strut's preload, not a fault)."""
        if getattr(self, "_accelerometers", None) is None:
            m = mujoco.MjModel.from_xml_path(str(self.scene.model_path()))
            acc = int(mujoco.mjtSensor.mjSENS_ACCELEROMETER)
            names = [n.partition(":")[0] for n in self.scene.plant.error_sensors]
            self._accelerometers = tuple(
                int(m.sensor_type[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, n)]) == acc for n in names
            )
        return self._accelerometers

    def stacks(self, plant: MujocoPlant) -> StackModel | None:
        """The scene's piezo stack model for ``plant`` (``[actuators]``), None when it leaves the drive as it is."""
        settings = self.scene.actuators.settings()
        if not settings.active:
            return None
        return StackModel(settings, plant.n_act, plant.actuator_ranges, plant.actuator_poles_s, plant.dt)

    def excitation(self, physics_hz: float, seed: int | None = None) -> GearMeshGenerator:
        """The scene's gear-mesh generator at the physics rate (seeded by the scene unless ``seed``)."""
        x = self.scene.excitation
        seed = self.scene.sim.seed if seed is None else seed
        speed = SpeedProfile(
            kind=x.speed,
            shaft_hz=x.shaft_hz,
            end_shaft_hz=x.end_shaft_hz if x.speed == "ramp" else None,
            ramp_start_s=x.ramp_start_s,
            ramp_duration_s=x.ramp_duration_s,
            drift_rel_rms=x.drift_rel_rms,
            drift_time_s=x.drift_time_s,
            seed=seed,
        )
        spec = GearMeshSpec(
            teeth=x.teeth,
            harmonic_amplitudes_n=tuple(x.harmonic_amplitudes_n),
            am_depth=tuple(x.am_depth),
            fm_index_rad=tuple(x.fm_index_rad),
            noise_rms_n=x.noise_rms_n,
            impact_n=x.impact_n,
            impact_width_s=x.impact_width_s,
            accessory_hz=tuple(x.accessory_hz),
            accessory_n=tuple(x.accessory_n),
            seed=seed,
        )
        return GearMeshGenerator(spec, speed, physics_hz)

    @staticmethod
    def excitation_input(plant: MujocoPlant, force_n: np.ndarray) -> np.ndarray:
        """Physics-rate values of the plant's excitation channels for a mesh force record ``force_n`` (n,), N:
        (n,) for one channel (a scalar write per step in the loop), else (n, channels)."""
        g = plant.excitation_gains
        if g.size == 1:
            return np.ascontiguousarray(force_n * g[0])
        return np.ascontiguousarray(force_n[:, None] * g[None, :])

    def tachometer(self) -> Tachometer:
        """The tachometer references of the scene (its mesh harmonics and shaft orders)."""
        return self._tach

    def references(self, shaft_angle_rad: np.ndarray) -> np.ndarray:
        """Tachometer references (n_ticks, R) from a physics-rate shaft angle, at the control instants."""
        div = self.scene.sim.control_divider
        return np.ascontiguousarray(self.tachometer().reference(at_ticks(shaft_angle_rad, div)))

    @property
    def n_refs(self) -> int:
        return self._tach.n_ref

    # ---- identification --------------------------------------------------------------------------------
    def identify_on(self, loop: ClosedLoop) -> PathIdentification:
        """The scene's identification through ``loop`` from its plant's current (settled) state."""
        idn = self.scene.identification
        return identify_control_path(
            loop,
            round(idn.duration_s * loop.control_hz),
            idn.probe_rms_v,
            idn.fir_taps,
            idn.arx_na,
            idn.arx_nb,
            idn.holdout,
            self.scene.sim.seed,
        )

    @property
    def identification(self) -> PathIdentification:
        """The control path identified on the NOMINAL plant (mass and stiffness scales 1): controllers are
        designed on the nominal plant and run on the scene's (possibly perturbed) one.  Cached."""
        if self._ident[0] is None:
            self._ident[0] = self.identify_on(self.loop(self.plant(nominal=True)))
        return self._ident[0]

    def identify_and_linearize(self) -> tuple[MujocoPlant, PathIdentification, dict]:
        """``mslms identify``: the nominal plant, its identified control path and its linearisation check."""
        plant = self.plant(nominal=True)
        ident = self.identify_on(self.loop(plant))
        self._ident[0] = ident
        return plant, ident, linearization_check(plant, seed=self.scene.sim.seed)

    # ---- controllers -----------------------------------------------------------------------------------
    def with_controller(self, name: str, **params) -> Testbed:
        """The same testbed (and identification) with another controller (see :meth:`Scene.with_controller`)."""
        tb = Testbed(self.scene.with_controller(name, **params))
        tb._ident = self._ident
        return tb

    def controller(self, limits=None, online_scheme: str | None = None):
        """The scene's controller on the identified path, or None for ``off``.

        ``online_scheme`` overrides ``controller.online_path`` (the 3D view builds its controllers with online
        identification and pauses it when the scene has it off, so that it can be switched on live).

        What a controller is given (the identified FIR path, the ARX model, the filtered-reference option) is
        what the registry says it needs; ``limits`` are the plant's drive limits unless the scene sets
        ``controller.limit_v``.
        """
        c = self.scene.controller
        if c.name == "off":
            return None
        ident = self.identification
        cls = get_controller(c.name)
        needs = controller_needs(cls)
        limit = (-c.limit_v, c.limit_v) if c.limit_v > 0 else limits

        watchdog = Watchdog(isolate_sensors=c.isolate_sensors, bias_sensors=self._bias_sensors())

        def one(idn: PathIdentification, sensor: int | None = None):
            wd = (
                watchdog
                if sensor is None
                else replace(watchdog, bias_sensors=watchdog.bias_sensors[sensor : sensor + 1])
            )
            kw = dict(c.params, limit=limit, watchdog=wd)
            if "path" in needs:
                kw["path"] = idn.path
            if "filtered" in needs:
                kw.setdefault("filtered", c.filtered_reference)
            if filters_reference(cls, kw.get("filtered", False)):
                kw.setdefault("reference_filter", c.reference_filter)
            if "model" in needs:
                kw["model"] = idn.arx
            if "lines" in needs:
                kw |= self.line_frequencies(idn.control_hz)
            scheme = c.online_path if online_scheme is None else online_scheme
            if kw.get("reference_filter") == "phasor" and c.online_path == "off":
                scheme = "off"  # a fixed model: the 3D view's switchable identification is not built for it
            if scheme != "off" and uses_path_model(cls, kw.get("filtered", False)):
                kw["online"] = replace(c.online_settings(self.scene.sim.seed), scheme=scheme)
            return make_controller(cls.name, self.n_refs, idn.path.n_act, idn.path.n_err, **kw)

        if c.structure == "decentralized":
            if ident.path.n_act != ident.path.n_err:
                raise ValueError(
                    f"controller.structure = 'decentralized' pairs actuator m with sensor m and needs "
                    f"as many of each, got {ident.path.n_act} actuators and {ident.path.n_err} sensors"
                )
            return Decentralized([one(ident.diagonal(i), i) for i in range(ident.path.n_act)])
        return one(ident)

    def line_frequencies(self, control_hz: float) -> dict:
        """The excitation's lines at the nominal shaft speed under the control-rate Nyquist frequency over the
        scene's whole speed range, Hz, and those the tachometer references (which a feedforward cancels):
        ``lines_hz``, ``feedforward_hz``, ``fs_hz`` for a controller that models known lines; for one that
        synchronises them to the tachometer (``line_sync = "tach"``) also ``sync_reference`` (the sine and
        cosine columns of the tachometer's lowest-order pair and its frequency at the nominal speed; None
        without quadrature references), ``speed_range`` (:meth:`speed_range`) and ``fixed_hz``: the accessory
        lines (``excitation.accessory_hz``, among ``lines_hz``), which keep their frequency.  A fixed-frequency line
        predictor keeps the nominal lines: a run-up or a drifting speed moves them away."""
        x = self.scene.excitation
        lo, hi = self.speed_range()
        gen = self.excitation(control_hz * self.scene.sim.control_divider)
        lines = [ln.freq_hz for ln in gen.lines() if 0.0 < ln.freq_hz * hi < 0.5 * control_hz]
        fixed = [ln.freq_hz for ln in gen.accessory_lines() if ln.freq_hz < 0.5 * control_hz]
        lines += fixed
        tach = self.tachometer()
        referenced = [o * x.shaft_hz for o in tach.orders]
        ff = [f for f in lines if any(abs(f - r) <= 1e-9 * f for r in referenced)]
        pairs = sorted(tach.pairs())
        sync = (pairs[0][1], pairs[0][2], pairs[0][0] * x.shaft_hz) if pairs else None
        return {
            "lines_hz": tuple(lines),
            "feedforward_hz": tuple(ff),
            "fs_hz": float(control_hz),
            "sync_reference": sync,
            "speed_range": (lo, hi),
            "fixed_hz": tuple(fixed),
        }

    def speed_range(self) -> tuple[float, float]:
        """The lowest and highest shaft speed of a run over the nominal one (the excitation's ``shaft_hz``):
        a ramp's end speed, a drift's e^(±4σ) (σ the rms of ln f / f0: outside it with probability 6e-5), (1, 1)
        at constant speed."""
        x = self.scene.excitation
        if x.speed == "ramp":
            r = x.end_shaft_hz / x.shaft_hz
            return (min(1.0, r), max(1.0, r))
        if x.speed == "drift":
            return (math.exp(-4.0 * x.drift_rel_rms), math.exp(4.0 * x.drift_rel_rms))
        return (1.0, 1.0)

    # ---- runs ------------------------------------------------------------------------------------------
    def session(self, shadow: bool = False, record_online: bool = False, notify=None) -> RunSession:
        """A run session (:class:`~mslms.testbed.session.RunSession`) on a new plant of the scene, settled, in
        its loop with the scene's faults, with the scene's excitation and every plant change of the scene (its
        target checked now, before any work; :meth:`RunSession.end_at` drops those past a run's end).

        Parameters
        ----------
        shadow : bool
            Follow the loop with an uncontrolled copy of the plant on the same excitation, without the faults
            (the 3D view's live control-off baseline); the plant changes are made to it too.
        record_online : bool
            Keep the online model's snapshots (a run's ``online`` record).
        notify : callable, optional
            Called with one line per plant change made and actuator isolated or taken back.
        """
        plant = self.plant()
        loop = self.loop(plant, faults=True)
        control_hz = (1.0 / plant.dt) / self.scene.sim.control_divider
        changes = self._change_ticks(plant, control_hz, sys.maxsize)
        followers = [self.loop(self.plant())] if shadow else []
        gen = self.excitation(1.0 / plant.dt)
        return RunSession(self, loop, gen, changes, followers, record_online=record_online, notify=notify)

    def run(self, progress: bool = False, stop=None) -> SimResult:
        """Settle, identify (nominal plant), control-off baseline, control on; the scene's controller.

        The excitation, references and sensor noise are generated block by block
        (:attr:`RunSession.BLOCK_TICKS`): what a run holds in memory is its control-rate records, not the
        physics-rate inputs.  ``stop`` (a ``threading.Event``), once set, ends the run at its next block with
        :class:`RunStopped` (what a Ctrl-C does to a run on another thread, which cannot receive the signal
        itself).
        """
        t_wall = time.perf_counter()
        s = self.scene.sim
        sess = self.session(record_online=True)  # the plant changes' targets are checked here, before any work
        plant, loop = sess.plant, sess.loop
        physics_hz = 1.0 / plant.dt
        div = s.control_divider
        control_hz = physics_hz / div
        n_off, n_on = round(s.off_s * control_hz), round(s.on_s * control_hz)
        if n_off < 2 or n_on < 2:
            raise SceneError(
                f"{self.scene.path or self.scene.name}: sim.off_s = {s.off_s:g} and sim.on_s = "
                f"{s.on_s:g} must each span at least 2 control samples (1 / {control_hz:g} Hz each)"
            )
        self._check_windows(n_off, n_on, control_hz)
        _check_memory(self.scene, plant, self.n_refs, n_off + n_on)
        n = n_off + n_on
        sess.end_at(n)
        changes = sess.changes
        ident = self.identification if self.scene.controller.name != "off" else self._ident[0]
        gen = sess.gen
        ctrl = self.controller(plant.drive_limits)
        every = max(1, round(control_hz / _WEIGHT_RECORDS_PER_S))
        rec = RunRecords(n, plant, self.n_refs, s.record_divider, ctrl, n_on, every, stacks=loop.stacks is not None)
        rec.keep_error_rows(n_off // 2, n_off)  # the watchdog's reference level, read during the run
        if ctrl is not None:
            _warn_unstable_feedback(ctrl, ident)
            self._warn_fixed_lines()
            ctrl.warm_up()  # the kernels compile (or load) now, not inside the timed loop
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=n, unit="tick", desc=f"{self.scene.name}: {self.scene.controller.name}", leave=False)
        sess.on_block = _Progress(bar, total=n, label=f"{self.scene.name}: {self.scene.controller.name}", stop=stop)
        sess.record_divider, sess.weights_every = s.record_divider, every
        loop.reset()
        t_loop = time.perf_counter()
        try:
            for block in sess.advance(n_off):
                self._chunk(sess, rec, block)
            # the watchdog's reference: the control-off error level (second half of the window)
            sess.switch_on(ctrl, rec.error_rows(n_off // 2, n_off) if ctrl is not None else None)
            for block in sess.advance(n_on):
                self._chunk(sess, rec, block)
            sess.between_blocks()  # the last snapshot, at the end of the run
            if ctrl is not None and n_on % every:  # the last snapshot: the weights at the end of the run
                rec.add_weights(np.ravel(ctrl.weights)[None, :], np.array([n - 1], dtype=np.int64))
            rec.finish()
        except BaseException:
            rec.discard()  # Ctrl-C or an error: nothing half-written is left behind
            raise
        finally:
            if bar is not None:
                bar.close()
        loop_wall_s = time.perf_counter() - t_loop
        online = None
        if sess.track is not None:
            online = sess.track.finish(
                faulted_paths(self.true_paths(changes), loop.faults, n),
                self.tachometer().orders,
                self._order_labels(gen),
                plant.error_names,
                plant.actuator_names,
            )
        passive = self._passive_after(changes, n_off) if changes else None
        divergence = None if ctrl is None else ctrl.divergence
        weights = rec.weights_as(ctrl.weights.shape) if ctrl is not None else np.zeros((0, 0, 0, 0))
        return SimResult(
            scene=self.scene,
            controller=self.scene.controller.name,
            controller_info={} if ctrl is None else ctrl.describe(),
            physics_hz=physics_hz,
            control_hz=control_hz,
            n_off=n_off,
            error=rec.error,
            drive=rec.drive,
            monitor=rec.monitor,
            record_divider=s.record_divider,
            reference=rec.reference,
            excitation_n=rec.excitation_n,
            shaft_hz=rec.shaft_hz,
            weights=weights,
            weight_index=rec.weight_index,
            stack=rec.stack,
            compensation=self.compensation(plant).report() if loop.compensated else None,
            actuator_poles_s=plant.actuator_poles_s.tolist(),
            actuator_ranges_v=np.clip(plant.actuator_ranges, -1e300, 1e300).tolist(),
            divergence_index=None if divergence is None else n_off + divergence.index,
            divergence_reason=None if divergence is None else divergence.reason,
            error_names=list(plant.error_names),
            actuator_names=list(plant.actuator_names),
            monitor_names=list(plant.monitor_names),
            reference_labels=list(self.tachometer().labels),
            lines=[(ln.label, ln.freq_hz) for ln in gen.lines()],
            drive_limits=plant.drive_limits,
            identification_fit_db=None
            if ident is None
            else {"fir": ident.fir_fit_db.tolist(), "arx": ident.arx_fit_db.tolist()},
            wall_s=time.perf_counter() - t_wall,
            loop_wall_s=loop_wall_s,
            sensor_health=_health(ctrl, plant.error_names, n_off),
            actuator_health=_actuator_health(ctrl, plant.actuator_names, n_off),
            online=online,
            passive_after=passive,
            restarts=[
                {
                    "diverged_s": round(x["diverged_tick"] / control_hz, 6),
                    "reason": x["reason"],
                    "restarted_s": round(x["restarted_tick"] / control_hz, 6),
                    "step_scale": x["step_scale"],
                }
                for x in sess.restarts
            ],
        )

    def _order_labels(self, gen: GearMeshGenerator) -> list[str]:
        """The excitation line's label of each referenced shaft order (``NxShaft`` for a line it does not have)."""
        orders = self.tachometer().orders
        lines = [(ln.label, ln.freq_hz) for ln in gen.lines()]
        labels = line_labels(lines, orders, self.scene.excitation.shaft_hz)
        return [lab or f"{o:g}xShaft" for lab, o in zip(labels, orders, strict=True)]

    def _changed_plant(self, changes: list, upto: int) -> MujocoPlant:
        """A new plant of the scene with every change due at or before tick ``upto`` applied, settled."""
        plant = self.plant(settle=False)
        for k, c in changes:
            if k <= upto:
                plant.apply_change(c.what, c.target, c.scale)
        plant.settle(self.scene.sim.settle_s)
        return plant

    def true_paths(self, changes: list) -> list:
        """(first tick, what, FIR) of the run's true control path, measured offline (:func:`reference_path`:
        the 4096-tap impulse response, not the model's length) on the scene's plant, then on the plant after
        each change (the online model is measured against these)."""
        amp = self.scene.identification.probe_rms_v

        def path(plant):
            return reference_path(self.loop(plant), amp)

        out = [(0, "the scene's plant", path(self.plant()))]
        for k in sorted({k for k, _ in changes}):
            names = ", ".join(c.name for kk, c in changes if kk == k)
            out.append((k, f"the plant after {names}", path(self._changed_plant(changes, k))))
        return out

    def _passive_after(self, changes: list, n_off: int) -> dict:
        """Per change (its name), the control-off amplitudes (n_lines, L) of the excitation's lines on the plant
        as changed then, measured as the run's own baseline is (the second half of a control-off window of
        ``n_off`` ticks, in the shaft-angle domain): the passive level an attenuation after the change is taken
        against."""
        from ..metrics.orders import order_amplitudes
        from .evaluate import lines_under_nyquist

        out = {}
        for k in sorted({k for k, _ in changes}):
            plant = self._changed_plant(changes, k)
            loop = self.loop(plant)
            gen = self.excitation(1.0 / plant.dt)
            div = self.scene.sim.control_divider
            block = gen.next(n_off * div)
            seg = loop.run(n_off, excitation=self.excitation_input(plant, block.force_n))
            err = seg.error[n_off - n_off // 2 :]
            shaft = at_ticks(block.shaft_hz, div)[n_off - n_off // 2 :]
            theta = at_ticks(block.shaft_angle_rad, div)[n_off - n_off // 2 :]
            lines = [(ln.label, ln.freq_hz) for ln in gen.lines()]
            orders = lines_under_nyquist(lines, self.scene.excitation.shaft_hz, float(np.max(shaft)), loop.control_hz)
            amps = order_amplitudes(err, theta, np.array([o for _, o in orders]), loop.control_hz, with_floor=False)
            for kk, c in changes:
                if kk == k:
                    out[c.name] = {label: amps[i].tolist() for i, (label, _) in enumerate(orders)}
        return out

    def _change_ticks(self, plant: MujocoPlant, control_hz: float, n: int) -> list:
        """(tick, change) of the scene's plant changes inside the run, every target checked first."""
        out = []
        for c in self.scene.changes:
            plant.change_targets(c.what, c.target)  # a PlantError naming the valid targets, before anything runs
            k = math.floor(c.at_s * control_hz + 0.5)
            if 0 < k < n:
                out.append((k, c))
        return out

    def _check_windows(self, n_off: int, n_on: int, control_hz: float) -> None:
        """Before anything runs: the attenuation windows (half the shorter of the two windows, see
        :func:`~mslms.testbed.evaluate.steady_windows`) must hold a whole shaft revolution."""
        x, s = self.scene.excitation, self.scene.sim
        slowest = min(x.shaft_hz, x.end_shaft_hz) if x.speed == "ramp" else x.shaft_hz
        need = math.ceil(control_hz / slowest)  # samples per revolution at the slowest nominal speed
        if min(n_off // 2, n_on // 2) < need:
            which = "sim.off_s" if n_off <= n_on else "sim.on_s"
            raise SceneError(
                f"{self.scene.path or self.scene.name}: {which} = {getattr(s, which[4:]):g} s is too short: "
                f"attenuation is measured over whole shaft revolutions in the last half of each window, so "
                f"sim.off_s and sim.on_s must each be at least 2 revolutions ({2 * need / control_hz:.3g} s at "
                f"{slowest:g} Hz shaft speed)"
            )

    def _chunk(self, sess: RunSession, rec: RunRecords, block: Block) -> None:
        """One block of a run: its physics checked, recorded."""
        div = self.scene.sim.control_divider
        _check_physics(sess.plant, block.k0, block.m, sess.loop.control_hz)
        shaft = at_ticks(block.mesh.shaft_hz, div)
        rec.add(block.k0, block.record, block.reference, at_ticks(block.mesh.force_n, div), shaft)

    def _warn_fixed_lines(self) -> None:
        """One line on stderr when a controller predicts fixed lines in a scene whose shaft speed changes."""
        c, x = self.scene.controller, self.scene.excitation
        fixed = c.params.get("line_sync", "fixed") == "fixed"
        if c.params.get("predictor") == "lines" and fixed and x.speed != "constant":
            print(
                f"mslms: warning: {c.name} predicts the mesh lines at the nominal {x.shaft_hz:g} Hz shaft speed, "
                f"but excitation.speed = {x.speed!r} moves them; line_sync = 'tach' turns them with the shaft",
                file=sys.stderr,
            )

    def compare(self, names: list[str], progress: bool = False, workers: int | None = None) -> dict[str, SimResult]:
        """One run per controller (``off`` included if named) on one path identified first (on the nominal
        plant) when any of them needs it; every name is checked before anything runs.

        The runs go side by side on ``workers`` threads (default: one per core, at most one per controller; 1:
        one after the other): the closed loop is compiled code that releases the GIL, and each run has its
        own plant, loop and controller, so every run gives the bits it gives alone.
        """
        testbeds = {name: self.with_controller(name) for name in names}
        if any(n != "off" for n in names):
            self.identification  # noqa: B018  (one path model for all)
        n = thread_count(workers, len(names))
        if n == 1 or len(names) == 1:
            return {name: tb.run(progress=progress) for name, tb in testbeds.items()}
        from concurrent.futures import ThreadPoolExecutor, as_completed

        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(names), unit="run", desc=f"{self.scene.name}: compare", leave=False)
        stop = threading.Event()
        with ThreadPoolExecutor(max_workers=n, thread_name_prefix="mslms-compare") as pool:
            futures = {pool.submit(tb.run, stop=stop): name for name, tb in testbeds.items()}
            try:
                for f in as_completed(futures):
                    f.result()  # the first failure stops the comparison
                    if bar is not None:
                        bar.update(1)
            except BaseException:  # an error or Ctrl-C: the other runs stop at their next chunk
                stop.set()
                for f in futures:
                    f.cancel()
                raise
            finally:
                if bar is not None:
                    bar.close()
        done = {name: f.result() for f, name in futures.items()}
        return {name: done[name] for name in names}


def _channel_report(reports: list[dict], names, key: str, n_off: int) -> list[dict]:
    """A controller's per-channel report (sensor health, actuator supervision) with the channel's name under
    ``key`` and global sample indices (the controller counts from switch-on)."""
    out = []
    for name, h in zip(names, reports, strict=False):
        h = dict(h, **{key: name})
        for k in ("first_isolated", "last_change", "bias_found"):
            if h.get(k) is not None:
                h[k] += n_off
        out.append(h)
    return out


def _health(ctrl, names, n_off: int) -> list[dict]:
    """The controller's sensor health report (``[]``: none kept)."""
    if ctrl is None or not hasattr(ctrl, "sensor_health"):
        return []
    return _channel_report(ctrl.sensor_health(), names, "sensor", n_off)


def _actuator_health(ctrl, names, n_off: int) -> list[dict]:
    """The supervisor's actuator report (``[]``: not supervised)."""
    return [] if ctrl is None else _channel_report(ctrl.actuator_health(), names, "actuator", n_off)


class SimulationError(ValueError):
    """The physics itself failed (MuJoCo found a non-finite acceleration and reset the state)."""


_BAD_STATE = {
    mujoco.mjtWarning.mjWARN_BADQACC: "a non-finite or huge acceleration at DOF",
    mujoco.mjtWarning.mjWARN_BADQVEL: "a non-finite or huge velocity at DOF",
    mujoco.mjtWarning.mjWARN_BADQPOS: "a non-finite or huge position at DOF",
    mujoco.mjtWarning.mjWARN_BADCTRL: "a non-finite or huge input at actuator",
}


def _check_physics(plant: MujocoPlant, k0: int, m: int, control_hz: float) -> None:
    """After ticks k0 .. k0 + m: MuJoCo zeroes a non-finite or huge input, and resets the state on a
    non-finite or huge position, velocity or acceleration, and only warns; a run that went on from there would
    record nonsense, so it stops with one line."""
    for kind, what in _BAD_STATE.items():
        w = plant.data.warning[kind]
        if w.number > 0:
            raise SimulationError(
                f"the MuJoCo simulation became unstable between t = {k0 / control_hz:.4g} s and "
                f"{(k0 + m) / control_hz:.4g} s ({what} {w.lastinfo}): the scene drives the model out of its "
                "range (excitation amplitudes, drive limits, mass or stiffness scales)"
            )


def _physical_memory_bytes() -> int:
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # not POSIX: no limit known
        return 1 << 62


def _check_memory(scene: Scene, plant: MujocoPlant, n_refs: int, n_ticks: int) -> None:
    """Refuse, before anything is generated, a run whose control-rate records would not fit: in memory (half
    of it) when they are short, on the scratch disk (90 % of its free space) when they are streamed there."""
    need = n_ticks * RunRecords.bytes_per_tick(plant, n_refs, scene.sim.record_divider)
    s = scene.sim
    what = (
        f"{scene.path or scene.name}: sim.off_s + sim.on_s = {s.off_s + s.on_s:g} s needs about {need / 2**30:.3g} GiB"
    )
    if need <= records.IN_MEMORY_BYTES:
        have = _physical_memory_bytes()
        if need > 0.5 * have:
            raise SceneError(f"{what} of memory (this machine has {have / 2**30:.3g} GiB): shorten sim.on_s")
        return
    where = tempfile.gettempdir()
    free = shutil.disk_usage(where).free
    if need > 0.9 * free:
        raise SceneError(
            f"{what} of records, streamed to {where} ({free / 2**30:.3g} GiB free; TMPDIR chooses the folder): "
            "shorten sim.on_s or free disk space"
        )


def simulate(scene: Scene, progress: bool = False, identification: PathIdentification | None = None) -> SimResult:
    """Run ``scene`` (its ``controller`` section says which controller; ``off`` for none)."""
    return Testbed(scene, identification).run(progress)


def identify_scene(scene: Scene) -> PathIdentification:
    """The scene's control path identified on its nominal plant (see :attr:`Testbed.identification`)."""
    return Testbed(scene).identification


def _warn_unstable_feedback(ctrl, ident: PathIdentification | None) -> None:
    """One line on stderr when MPSMC feedback is predicted unstable on the identified model (poles only: cheap);
    the run goes on."""
    msg = unstable_feedback_warning(ctrl, ident)
    if msg:
        print(f"mslms: {msg}", file=sys.stderr)


class RunStopped(Exception):
    """A run stopped from outside (:meth:`Testbed.run`'s ``stop``) before it ended; it wrote nothing."""


@dataclass
class _Progress:
    """The progress bar, and one line on stderr with the wall time a long run will take (measured over its
    first ``ESTIMATE_AFTER_S`` of loop time)."""

    bar: object = None
    total: int = 0
    label: str = ""
    done: int = 0
    t0: float = 0.0
    announced: bool = False

    stop: object = None  # a threading.Event: when set, the run stops at its next block (RunStopped)

    ESTIMATE_AFTER_S = 2.0
    LONG_S = 60.0

    def __call__(self, n):
        if self.stop is not None and self.stop.is_set():
            raise RunStopped(f"{self.label}: stopped")
        if self.bar is not None:
            self.bar.update(n)
        if self.t0 == 0.0:
            self.t0 = time.perf_counter()
        self.done += n
        spent = time.perf_counter() - self.t0
        if not self.announced and spent >= self.ESTIMATE_AFTER_S and self.done < self.total:
            self.announced = True
            left = spent * (self.total - self.done) / self.done
            if left > self.LONG_S:
                print(
                    f"mslms: {self.label}: about {_duration(left)} of wall time left at the rate so far; "
                    "Ctrl-C stops the run (nothing is written)",
                    file=sys.stderr,
                )


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"
