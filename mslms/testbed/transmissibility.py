"""Transmissibility of the struts: H1 estimates under broadband mesh-force excitation, passive and controlled
(the passive curves also by an exact method: :mod:`.frequency_response`).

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
from .frequency_response import continuous_frf, linear_frf, stepped_sine, transmissibility_paths, worst_difference_db
from .scene import TRANSMISSIBILITY_METHODS, Scene
from .testbed import Testbed, at_ticks

_CONVERGE_S = 1.0
_COMPARE_RANGE_DB = 40.0  # an exact method is compared with the linearisation where |H| is within this of its peak


def _broadband(scene: Scene, n: int, physics_hz: float, control_hz: float, seed: int) -> np.ndarray:
    t = scene.transmissibility
    rng = np.random.default_rng(np.random.SeedSequence([seed, 23]))
    sos = sps.butter(8, min(t.fmax_hz, 0.45 * control_hz), fs=physics_hz, output="sos")
    x = sps.sosfilt(sos, rng.standard_normal(n))
    return x * (t.noise_rms_n / np.std(x))


def _carrying_band(h: np.ndarray) -> np.ndarray:
    """Where |h| is within ``_COMPARE_RANGE_DB`` of its peak: the band an exact comparison is made over (a deep
    anti-resonance turns a tiny absolute difference into many dB)."""
    mag = np.abs(h)
    return mag >= 10.0 ** (-_COMPARE_RANGE_DB / 20.0) * mag.max()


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
    paths = transmissibility_paths(plant)
    if not paths:
        raise ValueError(
            "no transmissibility path: the scene needs load cells (…_force) or gearbox-end "
            "accelerometers (top…) among plant.monitor_sensors"
        )
    records = {"monitor": rec.monitor[sl], "error": rec.error[sl]}
    out: dict = {"h": {}, "coherence": {}, "unit": {}}
    for source in dict.fromkeys(p[3] for p in paths):  # one H1 estimate per input, its paths' outputs as columns
        group = [p for p in paths if p[3] == source]
        x_in = x if source is None else records[source[0]][:, source[1]]
        y = np.column_stack([records[kind][:, i] for _, _, (kind, i), _ in group])
        frf = h1_frf(x_in, y, control_hz, nperseg=t.nperseg)
        for j, (label, unit, _, _) in enumerate(group):
            out["h"][label], out["coherence"][label], out["unit"][label] = frf.h[:, j], frf.coherence[:, j], unit
    out["freq_hz"] = frf.freq_hz
    out["diverged"] = bool(ctrl is not None and ctrl.divergence is not None)
    return out


def transmissibility(scene: Scene, controller: str | None = None, method: str | None = None) -> dict:
    """Passive and (unless the controller is ``off``) controlled transmissibility, JSON-ready.

    ``method`` (default: the scene's ``transmissibility.method``) measures the passive curves: ``h1`` (the
    broadband estimate), ``linear`` (the linearisation's exact response at the H1 grid), ``continuous`` (the
    continuous-time linearisation at the H1 grid: the model without its time step) or ``sine`` (stepped sine
    through the simulation, ``sine_points`` log-spaced frequencies).  The controlled curves are always H1: an
    adaptive controller is not a linear time-invariant system.  Every method is compared with the
    linearisation: ``paths[label]["linear"]`` on the passive grid and ``passive_vs_linear_worst_db`` (for H1
    over the bins where the coherence is above 0.95); the linearisation with the continuous one:
    ``paths[label]["continuous"]`` and ``linear_vs_continuous_worst_db``, what the time step does to the plant.
    """
    t = scene.transmissibility
    method = method or t.method
    if method not in TRANSMISSIBILITY_METHODS:
        raise ValueError(f"--method must be one of {', '.join(TRANSMISSIBILITY_METHODS)}, got {method!r}")
    name = controller or scene.controller.name
    # switched only to another controller (checking the name before any simulation): switching to the scene's
    # own would lay its tuning table over the parameters the scene's router already set
    controlled_scene = scene if name == scene.controller.name else scene.with_controller(name)
    passive_scene = scene.with_controller("off")
    tb = Testbed(passive_scene)
    active = None if name == "off" else measure(controlled_scene, controlled=True)
    h1 = measure(passive_scene, controlled=False) if method == "h1" or active is None else None
    grid_src = h1 if h1 is not None else active
    h1_freq = grid_src["freq_hz"]
    keep = (h1_freq > 0) & (h1_freq <= t.fmax_hz)
    if method == "sine":
        freq = np.geomspace(t.fmin_hz or t.fmax_hz / 100.0, t.fmax_hz, t.sine_points)
        passive = stepped_sine(tb, freq, t.noise_rms_n)
    else:
        freq = h1_freq[keep]
        exact = {"linear": linear_frf, "continuous": continuous_frf}
        passive = exact[method](tb, freq) if method in exact else {k: v[keep] for k, v in h1["h"].items()}
    linear = passive if method == "linear" else linear_frf(tb, freq)
    continuous = passive if method == "continuous" else continuous_frf(tb, freq)
    paths = {}
    for label, h in passive.items():
        if method == "h1":
            mask = h1["coherence"][label][keep] > 0.95
        else:
            mask = _carrying_band(linear[label])
        worst = worst_difference_db(h, linear[label], mask)
        step = worst_difference_db(linear[label], continuous[label], _carrying_band(continuous[label]))
        coh = None if h1 is None or method != "h1" else h1["coherence"][label][keep].tolist()
        paths[label] = {
            "unit": grid_src["unit"][label],
            "passive": np.abs(h).tolist(),
            "passive_coherence": coh,
            "linear": np.abs(linear[label]).tolist(),
            "passive_vs_linear_worst_db": worst["worst_db"],
            "passive_vs_linear_worst_hz": None if worst["index"] is None else float(freq[worst["index"]]),
            "continuous": np.abs(continuous[label]).tolist(),
            "linear_vs_continuous_worst_db": step["worst_db"],
            "linear_vs_continuous_worst_hz": None if step["index"] is None else float(freq[step["index"]]),
            "controlled": None if active is None else np.abs(active["h"][label][keep]).tolist(),
            "controlled_coherence": None if active is None else active["coherence"][label][keep].tolist(),
        }
    return {
        "scene": scene.name,
        "controller": name,
        "method": method,
        "freq_hz": freq.tolist(),
        "controlled_freq_hz": None if active is None else h1_freq[keep].tolist(),
        "passive_vs_linear_band": "coherence > 0.95"
        if method == "h1"
        else f"within {_COMPARE_RANGE_DB:g} dB of the path's peak",
        "linear_vs_continuous_band": f"within {_COMPARE_RANGE_DB:g} dB of the path's peak",
        "paths": paths,
        "diverged": bool(active and active["diverged"]),
        "settings": asdict(t),
    }
