"""A scene run end to end: settle, identify, control-off baseline, control on.

This is the one place where the plant, the excitation, the references and the controller are put
together (through :class:`mslms.loop.ClosedLoop`); everything it records goes into a
:class:`mslms.results.SimResult`.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, fields

import numpy as np

from .control import CONTROLLERS, Decentralized, make_controller
from .identify import PathIdentification, identify_control_path, linearization_check
from .loop import ClosedLoop
from .plant import MujocoPlant
from .results import SimResult
from .scene import Scene, SceneError
from .signals.gearmesh import GearMeshGenerator, GearMeshSpec, SpeedProfile, Tachometer, mesh_orders

_WEIGHT_RECORDS_PER_S = 200  # weight snapshots per simulated second (weights are small but many)


def build_plant(scene: Scene, nominal: bool = False) -> MujocoPlant:
    """The scene's plant; ``nominal`` ignores its mass/stiffness perturbation."""
    p = scene.plant
    return MujocoPlant(scene.model_path(), p.actuators, p.error_sensors, p.monitor_sensors, p.excitation_channels,
                       p.excitation_gains, mass_scale=1.0 if nominal else p.mass_scale,
                       stiffness_scale=1.0 if nominal else p.stiffness_scale)


def at_ticks(x: np.ndarray, divider: int) -> np.ndarray:
    """The physics-rate record ``x`` at each control-sample instant (the end of every tick)."""
    return x[divider - 1 :: divider]


def tick_reference(scene: Scene, shaft_angle_rad: np.ndarray, divider: int) -> np.ndarray:
    """Tachometer references (n_ticks, R) from a physics-rate shaft angle, sampled at the control instants."""
    return np.ascontiguousarray(build_tachometer(scene).reference(at_ticks(shaft_angle_rad, divider)))


def build_excitation(scene: Scene, fs_hz: float, seed: int) -> GearMeshGenerator:
    x = scene.excitation
    speed = SpeedProfile(kind=x.speed, shaft_hz=x.shaft_hz, end_shaft_hz=x.end_shaft_hz if x.speed == "ramp" else None,
                         ramp_start_s=x.ramp_start_s, ramp_duration_s=x.ramp_duration_s,
                         drift_rel_rms=x.drift_rel_rms, drift_time_s=x.drift_time_s, seed=seed)
    spec = GearMeshSpec(teeth=x.teeth, harmonic_amplitudes_n=tuple(x.harmonic_amplitudes_n),
                        am_depth=tuple(x.am_depth), fm_index_rad=tuple(x.fm_index_rad), noise_rms_n=x.noise_rms_n,
                        impact_n=x.impact_n, impact_width_s=x.impact_width_s, seed=seed)
    return GearMeshGenerator(spec, speed, fs_hz)


def build_tachometer(scene: Scene) -> Tachometer:
    r = scene.reference
    orders = mesh_orders(scene.excitation.teeth, tuple(r.harmonics)) + tuple(r.shaft_orders)
    return Tachometer(orders, quadrature=r.quadrature)


def make_loop(scene: Scene, plant: MujocoPlant) -> ClosedLoop:
    return ClosedLoop(plant, scene.sim.control_divider, delay=scene.sensing.delay_samples,
                      noise_rms=scene.sensing.noise_rms, antialias_hz=scene.sensing.antialias_hz, seed=scene.sim.seed)


def identify_path(scene: Scene, loop: ClosedLoop) -> PathIdentification:
    """The scene's control-path identification, from the plant's current (settled) state."""
    idn = scene.identification
    return identify_control_path(loop, round(idn.duration_s * loop.control_hz), idn.probe_rms_v, idn.fir_taps,
                                 idn.arx_na, idn.arx_nb, idn.holdout, scene.sim.seed)


def identify_and_linearize(scene: Scene):
    """``mslms identify``: the nominal plant (what controllers are designed on), its identified control path
    and its linearisation check.  Returns ``(plant, identification, linearization_check dict)``."""
    plant = build_plant(scene, nominal=True)
    plant.settle(scene.sim.settle_s)
    ident = identify_path(scene, make_loop(scene, plant))
    return plant, ident, linearization_check(plant, seed=scene.sim.seed)


def identify_scene(scene: Scene) -> PathIdentification:
    """Identify the control path on the NOMINAL plant (mass and stiffness scales 1): controllers are designed
    on the nominal plant and run on the scene's (possibly perturbed) one."""
    plant = build_plant(scene, nominal=True)
    plant.settle(scene.sim.settle_s)
    return identify_path(scene, make_loop(scene, plant))


def build_controller(scene: Scene, ident: PathIdentification | None, n_refs: int, limits):
    """The scene's controller on the identified path (None for ``off``)."""
    c = scene.controller
    if c.name == "off":
        return None
    cls = CONTROLLERS[c.name]
    limit = (-c.limit_v, c.limit_v) if c.limit_v > 0 else limits
    mpsmc = c.name in ("mpsmc", "mpsm-lms")

    has_filtered = "filtered" in {f.name for f in fields(cls.Params)}

    def one(idn: PathIdentification):
        kw = dict(c.params, path=idn.path, limit=limit)
        if has_filtered:
            kw.setdefault("filtered", c.filtered_reference)
        if mpsmc:
            kw["model"] = idn.arx
        return make_controller(cls.name, n_refs, idn.path.n_act, idn.path.n_err, **kw)

    if c.structure == "decentralized":
        if ident.path.n_act != ident.path.n_err:
            raise ValueError(f"controller.structure = 'decentralized' pairs actuator m with sensor m and needs as "
                             f"many of each, got {ident.path.n_act} actuators and {ident.path.n_err} sensors")
        return Decentralized([one(ident.diagonal(i)) for i in range(ident.path.n_act)])
    return one(ident)


def _warn_unstable_feedback(ctrl, ident: PathIdentification | None) -> None:
    """One line on stderr when MPSMC feedback is predicted unstable on the identified model (poles only: cheap);
    the run goes on."""
    from .design import unstable_feedback_warning

    msg = unstable_feedback_warning(ctrl, ident)
    if msg:
        print(f"mslms: {msg}", file=sys.stderr)


@dataclass
class _Progress:
    bar: object = None

    def __call__(self, n):
        if self.bar is not None:
            self.bar.update(n)


def simulate(scene: Scene, progress: bool = False, identification: PathIdentification | None = None) -> SimResult:
    """Run ``scene`` (its ``controller`` section says which controller; ``off`` for none)."""
    t_wall = time.perf_counter()
    s = scene.sim
    plant = build_plant(scene)
    physics_hz = 1.0 / plant.dt
    div = s.control_divider
    control_hz = physics_hz / div
    plant.settle(s.settle_s)
    loop = make_loop(scene, plant)
    ident = identification
    if ident is None and scene.controller.name != "off":
        ident = identify_scene(scene)
    gen = build_excitation(scene, physics_hz, s.seed)
    tach = build_tachometer(scene)
    n_off, n_on = round(s.off_s * control_hz), round(s.on_s * control_hz)
    if n_off < 2 or n_on < 2:
        raise SceneError(f"{scene.path or scene.name}: sim.off_s = {s.off_s:g} and sim.on_s = {s.on_s:g} must each "
                         f"span at least 2 control samples (1 / {control_hz:g} Hz each)")
    n = n_off + n_on
    block = gen.next(n * div)
    excitation = np.ascontiguousarray(block.force_n[:, None] * plant.excitation_gains[None, :])
    reference = tick_reference(scene, block.shaft_angle_rad, div)
    ctrl = build_controller(scene, ident, reference.shape[1], plant.drive_limits)
    if ctrl is not None:
        _warn_unstable_feedback(ctrl, ident)
        ctrl.warm_up()  # the kernels compile (or load) now, not inside the timed loop

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n, unit="tick", desc=f"{scene.name}: {scene.controller.name}", leave=False)
    prog = _Progress(bar)
    loop.reset()
    t_loop = time.perf_counter()
    off = loop.run(n_off, excitation=excitation[: n_off * div], record_divider=s.record_divider, on_block=prog)
    if ctrl is not None:  # the watchdog's reference: the control-off error level (second half of the window)
        ctrl.arm_watchdog(max(float(np.mean(off.error[n_off // 2 :] ** 2)), 1e-300))
    segments, weights, w_index = [], [], []
    every = max(1, round(control_hz / _WEIGHT_RECORDS_PER_S))
    done = 0
    while done < n_on:
        m = min(every, n_on - done)
        a = (n_off + done) * div
        seg = loop.run(m, excitation=excitation[a : a + m * div], reference=reference[n_off + done : n_off + done + m],
                       controller=ctrl, record_divider=s.record_divider, on_block=prog)
        segments.append(seg)
        if ctrl is not None:
            weights.append(ctrl.weights)
            w_index.append(n_off + done + m - 1)
        done += m
    loop_wall_s = time.perf_counter() - t_loop
    if bar is not None:
        bar.close()
    cat = lambda name: np.concatenate([getattr(off, name)] + [getattr(g, name) for g in segments])  # noqa: E731
    divergence = None if ctrl is None else ctrl.divergence
    return SimResult(
        scene=scene.to_dict(),
        controller=scene.controller.name,
        controller_info={} if ctrl is None else ctrl.describe(),
        physics_hz=physics_hz,
        control_hz=control_hz,
        n_off=n_off,
        error=cat("error"),
        drive=cat("drive"),
        monitor=cat("monitor"),
        record_divider=s.record_divider,
        reference=reference,
        excitation_n=at_ticks(block.force_n, div).copy(),
        shaft_hz=at_ticks(block.shaft_hz, div).copy(),
        weights=np.array(weights) if weights else np.zeros((0, 0, 0, 0)),
        weight_index=np.array(w_index, dtype=np.int64),
        divergence_index=None if divergence is None else n_off + divergence.index,
        divergence_reason=None if divergence is None else divergence.reason,
        error_names=list(plant.error_names),
        actuator_names=list(plant.actuator_names),
        monitor_names=list(plant.monitor_names),
        reference_labels=list(tach.labels),
        lines=[(ln.label, ln.freq_hz) for ln in gen.lines()],
        drive_limits=plant.drive_limits,
        identification_fit_db=None if ident is None else {"fir": ident.fir_fit_db.tolist(),
                                                         "arx": ident.arx_fit_db.tolist()},
        wall_s=time.perf_counter() - t_wall,
        loop_wall_s=loop_wall_s,
    )
