"""Transmissibility of the struts: H1 estimates under broadband mesh-force excitation, passive and controlled.

Paths: mesh force -> every foot load cell (N/N), and gearbox-end acceleration -> foot acceleration of the same
strut ((m/s²)/(m/s²), with the gearbox end as the H1 input).  The broadband force is band-limited below the
control-rate Nyquist frequency (8th-order Butterworth, zero aliasing into the control-rate records, which
would bias H1).  Controlled: the scene's tonal excitation is added so that the controller has its tones to
cancel; it converges for ``1 s`` first, then the same length as the passive record is measured.
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np
from scipy import signal as sps

from ..metrics import h1_frf
from .scene import Scene
from .testbed import Testbed, at_ticks

_CONVERGE_S = 1.0


def _broadband(scene: Scene, n: int, physics_hz: float, control_hz: float, seed: int) -> np.ndarray:
    t = scene.transmissibility
    rng = np.random.default_rng(np.random.SeedSequence([seed, 23]))
    sos = sps.butter(8, min(t.fmax_hz, 0.45 * control_hz), fs=physics_hz, output="sos")
    x = sps.sosfilt(sos, rng.standard_normal(n))
    return x * (t.noise_rms_n / np.std(x))


def measure(scene: Scene, controlled: bool) -> dict:
    """One H1 measurement; returns {"freq_hz", "h": {path: complex array}, "coherence": {path: array}}."""
    t = scene.transmissibility
    tb = Testbed(scene)
    plant = tb.plant()
    physics_hz = 1.0 / plant.dt
    div = scene.sim.control_divider
    control_hz = physics_hz / div
    loop = tb.loop(plant)
    n_meas = round(t.duration_s * control_hz)
    n_conv = round(_CONVERGE_S * control_hz) if controlled else 0
    n = n_conv + n_meas
    force = _broadband(scene, n * div, physics_hz, control_hz, scene.sim.seed)
    ctrl, reference = None, None
    if controlled:
        block = tb.excitation(physics_hz).next(n * div)
        force = force + block.force_n
        reference = tb.references(block.shaft_angle_rad)
        ctrl = tb.controller(plant.drive_limits)
        ctrl.warm_up()  # control is on from the first sample: the watchdog takes its level from its start
    loop.reset()
    rec = loop.run(n, excitation=tb.excitation_input(plant, force), reference=reference, controller=ctrl)
    x = at_ticks(force, div)[n_conv:]
    sl = slice(n_conv, n)
    out: dict = {"h": {}, "coherence": {}, "unit": {}}
    forces = [i for i, s in enumerate(plant.monitor_names) if "force" in s]
    if forces:
        frf = h1_frf(x, rec.monitor[sl][:, forces], control_hz, nperseg=t.nperseg)
        for j, i in enumerate(forces):
            label = f"mesh->{plant.monitor_names[i]}"
            out["h"][label], out["coherence"][label], out["unit"][label] = frf.h[:, j], frf.coherence[:, j], "N/N"
        freq = frf.freq_hz
    for li, foot in enumerate(plant.error_names):
        top = foot.replace("foot", "top")
        if top not in plant.monitor_names:
            continue
        i = plant.monitor_names.index(top)
        frf = h1_frf(rec.monitor[sl][:, i], rec.error[sl][:, li], control_hz, nperseg=t.nperseg)
        label = f"{top}->{foot}"
        out["h"][label], out["coherence"][label], out["unit"][label] = (
            frf.h[:, 0],
            frf.coherence[:, 0],
            "(m/s^2)/(m/s^2)",
        )
        freq = frf.freq_hz
    if not out["h"]:
        raise ValueError(
            "no transmissibility path: the scene needs load cells (…_force) or gearbox-end "
            "accelerometers (top…) among plant.monitor_sensors"
        )
    out["freq_hz"] = freq
    out["diverged"] = bool(ctrl is not None and ctrl.divergence is not None)
    return out


def transmissibility(scene: Scene, controller: str | None = None) -> dict:
    """Passive and (unless the controller is ``off``) controlled transmissibility, JSON-ready."""
    name = controller or scene.controller.name
    controlled_scene = scene.with_controller(name)  # checks the name before any simulation
    passive = measure(scene.with_controller("off"), controlled=False)
    active = None if name == "off" else measure(controlled_scene, controlled=True)
    keep = passive["freq_hz"] <= scene.transmissibility.fmax_hz
    paths = {}
    for label, h in passive["h"].items():
        paths[label] = {
            "unit": passive["unit"][label],
            "passive": np.abs(h[keep]).tolist(),
            "passive_coherence": passive["coherence"][label][keep].tolist(),
            "controlled": None if active is None else np.abs(active["h"][label][keep]).tolist(),
            "controlled_coherence": None if active is None else active["coherence"][label][keep].tolist(),
        }
    return {
        "scene": scene.name,
        "controller": name,
        "freq_hz": passive["freq_hz"][keep].tolist(),
        "paths": paths,
        "diverged": bool(active and active["diverged"]),
        "settings": asdict(scene.transmissibility),
    }
