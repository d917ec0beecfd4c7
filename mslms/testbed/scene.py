"""Scene files: TOML -> validated, frozen dataclasses.

A scene says which model to load, how to excite it, how the loop samples and delays, which controller
runs, and for how long.  Loading is strict: an unknown section or key, a wrong type or an out-of-range value
is a :class:`SceneError` naming the file, the key, the value and what is valid.  Command-line overrides
(``section.key=value``) and a controller choice (``--controller``) go through one router,
:func:`scene_from_mapping` (:func:`load_scene` reads the file first), which every command calls: the
overrides are applied to the raw mapping and go through the same validation.
"""

from __future__ import annotations

import copy
import json
import tomllib
import types
import typing
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from ..control.lms import REFERENCE_FILTERS
from ..control.online import SCHEMES, OnlinePath
from ..piezo.hysteresis import HYSTERESIS, max_width
from ..piezo.stack import AMPLIFIERS, COMPENSATIONS, StackSettings
from ..signals.gearmesh import GearMeshGenerator, GearMeshSpec, SpeedProfile, mesh_orders
from .fault_kinds import ACTUATOR_FAULTS, SENSOR_FAULTS
from .resources import find_model, find_scene, shipped_scenes

ENGINES = ("compiled", "python")  # the closed loop's two implementations (mslms.testbed.loop), bit-identical
TRANSMISSIBILITY_METHODS = ("h1", "linear", "continuous", "sine")  # see mslms.testbed.frequency_response
STRUCTURES = ("multichannel", "decentralized")  # controller.structure: one M x L controller, or one per strut


class SceneError(ValueError):
    """An invalid scene file or override; the message names the file, key, value and what is valid."""


@dataclass(frozen=True, kw_only=True)
class SimSection:
    """Timing of a run (s) and the loop rates."""

    control_divider: int = 2  # control rate = physics rate / control_divider (integer: the ADC/DAC clock)
    settle_s: float = 0.2  # gravity and preload settle, no excitation, nothing recorded
    off_s: float = 0.5  # excitation on, control off: the baseline window
    on_s: float = 1.5  # control on
    seed: int = 0
    record_divider: int = 1  # monitor channels kept every record_divider control samples (errors/drives: all)
    engine: str = "compiled"  # "compiled": the ticks in numba with mj_step; "python": the reference loop

    def check(self, err):
        if self.engine not in ENGINES:
            err("engine", self.engine, " or ".join(repr(e) for e in ENGINES))
        if self.control_divider < 1:
            err("control_divider", self.control_divider, "an integer >= 1")
        if self.record_divider < 1:
            err("record_divider", self.record_divider, "an integer >= 1")
        for k in ("settle_s", "off_s", "on_s"):
            if getattr(self, k) < 0:
                err(k, getattr(self, k), ">= 0")
        if self.off_s <= 0:
            err("off_s", self.off_s, "> 0 (the control-off baseline is needed for attenuation)")
        if self.settle_s > MAX_SETTLE_S:
            # one mj_step call settles the plant, and MuJoCo counts its steps in a 32-bit int
            err("settle_s", self.settle_s, f"<= {MAX_SETTLE_S:g} s (the slowest modes settle in well under 1 s)")


MAX_SETTLE_S = 600.0


@dataclass(frozen=True, kw_only=True)
class PlantSection:
    """The MuJoCo model and its named inputs and outputs."""

    model: str = "models/gearbox_struts.xml"  # relative to the repository root or to the scene file
    mass_scale: float = 1.0  # every body mass and inertia times this (plant mismatch studies)
    stiffness_scale: float = 1.0  # every tendon and joint stiffness times this
    actuators: list[str] = field(default_factory=lambda: [f"piezo{i}" for i in range(4)])
    error_sensors: list[str] = field(default_factory=lambda: [f"foot{i}_acc:z" for i in range(4)])
    monitor_sensors: list[str] = field(
        default_factory=lambda: [f"top{i}_acc:z" for i in range(4)] + [f"foot{i}_force:z" for i in range(4)]
    )
    excitation_channels: list[str] = field(default_factory=lambda: ["mesh_force"])
    # gain of each channel per newton of mesh force (the model's gear vector carries the line of action)
    excitation_gains: list[float] = field(default_factory=lambda: [1.0])

    def check(self, err):
        if not self.mass_scale > 0:
            err("mass_scale", self.mass_scale, "> 0")
        if not self.stiffness_scale > 0:
            err("stiffness_scale", self.stiffness_scale, "> 0")
        if not self.actuators:
            err("actuators", self.actuators, "a non-empty list of actuator names")
        if not self.error_sensors:
            err("error_sensors", self.error_sensors, "a non-empty list of sensor names")
        if len(self.excitation_gains) != len(self.excitation_channels):
            err(
                "excitation_gains",
                self.excitation_gains,
                f"one gain per excitation channel ({len(self.excitation_channels)})",
            )


@dataclass(frozen=True, kw_only=True)
class ExcitationSection:
    """Gear-mesh excitation (see :mod:`mslms.signals.gearmesh`)."""

    teeth: int = 31
    speed: str = "constant"  # constant | ramp | drift
    shaft_hz: float = 30.0
    end_shaft_hz: float = 0.0  # ramp end speed (ramp only)
    ramp_start_s: float = 0.0  # from the start of the excited part of the run
    ramp_duration_s: float = 1.0
    drift_rel_rms: float = 0.0
    drift_time_s: float = 0.5
    harmonic_amplitudes_n: list[float] = field(default_factory=lambda: [2000.0, 800.0, 300.0])
    am_depth: list[float] = field(default_factory=lambda: [0.2])
    fm_index_rad: list[float] = field(default_factory=lambda: [0.1])
    noise_rms_n: float = 0.0
    impact_n: float = 0.0
    impact_width_s: float = 2e-4
    # tonal forces at fixed frequencies, not shaft orders (an accessory drive at its own regulated speed): no
    # tachometer reference carries them
    accessory_hz: list[float] = field(default_factory=list)
    accessory_n: list[float] = field(default_factory=list)

    def check(self, err):
        if self.speed not in ("constant", "ramp", "drift"):
            err("speed", self.speed, "one of constant, ramp, drift")
        if self.speed == "ramp" and not self.end_shaft_hz > 0:
            err("end_shaft_hz", self.end_shaft_hz, "> 0 for a ramp")
        if any(not f > 0 for f in self.accessory_hz):
            err("accessory_hz", self.accessory_hz, "frequencies > 0 Hz")
        if any(a < 0 for a in self.accessory_n):
            err("accessory_n", self.accessory_n, "amplitudes >= 0 N")
        if len(self.accessory_n) != len(self.accessory_hz):
            err("accessory_n", self.accessory_n, f"one amplitude per accessory_hz frequency ({len(self.accessory_hz)})")


@dataclass(frozen=True, kw_only=True)
class SensingSection:
    """Error-sensor chain: noise, anti-alias filter, computation delay."""

    noise_rms: float = 0.0  # sensor noise, rms in sensor units (m/s^2 for accelerometers)
    antialias_hz: float = 0.0  # first-order anti-alias low-pass at the physics rate; 0 = none
    delay_samples: int = 1  # control samples between reading the sensors and applying the drive

    def check(self, err):
        if self.noise_rms < 0:
            err("noise_rms", self.noise_rms, ">= 0")
        if self.antialias_hz < 0:
            err("antialias_hz", self.antialias_hz, ">= 0 (0 = off)")
        if self.delay_samples < 0:
            err("delay_samples", self.delay_samples, "an integer >= 0")


@dataclass(frozen=True, kw_only=True)
class ReferenceSection:
    """Tachometer references: sine (and cosine) locked to the shaft at mesh harmonics and shaft orders."""

    harmonics: list[int] = field(default_factory=lambda: [1, 2, 3])
    shaft_orders: list[float] = field(default_factory=list)
    quadrature: bool = True
    # also reference every line of the excitation (each mesh harmonic and sideband, a shaft order): the fully
    # referenced feedforward, the honest baseline of a multispectral feedback
    all_lines: bool = False

    def check(self, err):
        if not self.harmonics and not self.shaft_orders:
            err("harmonics", self.harmonics, "at least one mesh harmonic or shaft order")
        if any(h < 1 for h in self.harmonics):
            err("harmonics", self.harmonics, "integers >= 1")
        if any(not o > 0 for o in self.shaft_orders):
            err("shaft_orders", self.shaft_orders, "orders > 0")


@dataclass(frozen=True, kw_only=True)
class ControllerSection:
    """Which controller runs and its parameters (any other key is a parameter of that controller)."""

    name: str = "fxlms"
    structure: str = "multichannel"  # multichannel (M x L) | decentralized (one SISO controller per strut)
    limit_v: float = 0.0  # drive limit, V; 0 = the actuators' ctrlrange
    # feedforward of every algorithm that has the option (nlms, sm-lms1/2, mpsm-lms) filtered through the
    # identified path: the strut paths have well over 90 degrees of phase at the mesh tones
    filtered_reference: bool = True
    # how a filtered reference is formed: "fir" (the path model over the reference history) or "phasor" (the
    # model's complex gain at each tachometer pair's frequency, mslms.control.kernels.phasor._phasor_reference:
    # needs reference.quadrature and a fixed model); applies to every controller that filters its reference
    reference_filter: str = "fir"
    # fault tolerance: a failed error sensor (non-finite, stuck, implausible) is isolated and the controller
    # goes on with the others (mslms.control.base.Watchdog.isolate_sensors)
    isolate_sensors: bool = True
    # online identification of the control path with auxiliary noise (mslms.control.online.OnlinePath): "off",
    # "eriksson" or "cleaned"; the online_* keys are its settings (online_refresh_s: how often a model-based
    # feedback, MPSMC's or the sliding-mode direction, is redesigned from the online model)
    online_path: str = "off"
    online_noise_v: float = 1.0
    online_mu: float = 0.05
    online_mu_min: float = 0.005
    online_taps: int = 0
    online_noise_floor_db: float = -3.0
    online_trigger_db: float = 3.0
    online_min_noise_db: float = -60.0
    online_cancel_mu: float = 0.003
    online_holdoff_samples: int = 6000
    online_identify_samples: int = 10000
    online_model_floor_db: float = -13.0
    online_refit: bool = False
    online_refit_weights: bool = False
    # at each refit, each reference's feedforward step follows the refit model's gain at its frequency
    # (mslms.control.step_scaling): the step keeps its margin to the bound as the plant moves
    online_normalise_step: bool = False
    # the refit's work per control tick (multiply-adds): the solve runs beside the loop, as on a real controller,
    # and its model takes effect at the tick the work ends (0: at once, the loop stalls for the solve)
    online_refit_work: int = 500_000
    online_refresh_s: float = 0.25
    # with online identification, a controller the watchdog stopped starts again (re-identifying the path as
    # it goes) at most this many times in a run (0: the stop is final, as it is without online identification)
    restarts: int = 2
    # hysteresis compensation in the drive path (mslms.piezo.compensation): "none", or "inverse": the inverse of
    # a Prandtl-Ishlinskii model fitted to a quasi-static sweep of the scene's stacks, between the controller
    # and the amplifier
    compensation: str = "none"
    params: dict = field(default_factory=dict)
    # per-controller parameters for `compare` and `--controller`: [controller.tuning.mpsm-lms] lam = 1000.0
    tuning: dict = field(default_factory=dict)

    #: the values of the string keys (``name`` aside: the registry checks it, with the parameters)
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {
        "structure": STRUCTURES,
        "online_path": SCHEMES,
        "reference_filter": REFERENCE_FILTERS,
        "compensation": COMPENSATIONS,
    }

    def check(self, err):
        if self.structure not in STRUCTURES:
            err("structure", self.structure, " or ".join(STRUCTURES))
        if self.limit_v < 0:
            err("limit_v", self.limit_v, ">= 0 (0 = the model's ctrlrange)")
        if self.compensation not in COMPENSATIONS:
            err("compensation", self.compensation, " or ".join(map(repr, COMPENSATIONS)))
        if self.restarts < 0:
            err("restarts", self.restarts, "an integer >= 0 (0: a divergence stops the controller for good)")
        if self.online_path not in SCHEMES:
            err("online_path", self.online_path, " or ".join(SCHEMES))
        if self.reference_filter not in REFERENCE_FILTERS:
            err("reference_filter", self.reference_filter, " or ".join(map(repr, REFERENCE_FILTERS)))
        if self.reference_filter == "phasor" and self.online_path != "off":
            err(
                "reference_filter",
                self.reference_filter,
                "'fir' with online identification (the model moves every sample)",
            )
        if self.online_path != "off" and self.structure != "multichannel":
            err("online_path", self.online_path, "'off' with structure = 'decentralized'")
        if not self.online_refresh_s > 0:
            err("online_refresh_s", self.online_refresh_s, "> 0")
        try:
            self.online_settings(0)
        except ValueError as exc:  # "online.KEY must be VALID, got VALUE"
            key, _, rest = str(exc).partition(" must be ")
            key = "online_" + key.removeprefix("online.")
            err(key, getattr(self, key, None), rest.rpartition(", got")[0] or rest)

    def online_settings(self, seed: int) -> OnlinePath:
        """The online identification settings of this section (the noise seeded by ``seed``): ``online_path``
        is the scheme, every other ``online_KEY`` but the refresh rate is ``OnlinePath.KEY``."""
        keys = [f.name for f in fields(self) if f.name.startswith("online_")]
        kw = {k.removeprefix("online_"): getattr(self, k) for k in keys if k not in ("online_path", "online_refresh_s")}
        return OnlinePath(scheme=self.online_path, seed=seed, **kw)


#: the keys of [controller] that belong to the section, whichever controller runs (the one definition the
#: router and the error messages use): every other ``controller.KEY`` is a parameter of the controller, and
#: ``controller.tuning.NAME.KEY`` one of a tuning table
CONTROLLER_KEYS: tuple[str, ...] = tuple(
    f.name for f in fields(ControllerSection) if f.name not in ("params", "tuning")
)


def is_controller_parameter(key: str) -> bool:
    """Whether the override ``key`` sets a parameter of the running controller (``controller.KEY`` with KEY
    none of :data:`CONTROLLER_KEYS`, not a ``tuning`` entry) rather than a value of the scene's mapping."""
    section, _, name = key.partition(".")
    return section == "controller" and bool(name) and "." not in name and name not in (*CONTROLLER_KEYS, "tuning")


@dataclass(frozen=True, kw_only=True)
class IdentificationSection:
    """White-noise identification of the control path (actuators -> error sensors)."""

    probe_rms_v: float = 5.0
    duration_s: float = 1.0
    fir_taps: int = 64
    arx_na: int = 6
    arx_nb: int = 6
    holdout: float = 0.3  # fraction of the record kept for the fit score

    def check(self, err):
        if not self.probe_rms_v > 0:
            err("probe_rms_v", self.probe_rms_v, "> 0")
        if not self.duration_s > 0:
            err("duration_s", self.duration_s, "> 0")
        if self.fir_taps < 1:
            err("fir_taps", self.fir_taps, "an integer >= 1")
        if not 0 < self.holdout < 1:
            err("holdout", self.holdout, "in (0, 1)")


@dataclass(frozen=True, kw_only=True)
class TransmissibilitySection:
    """Transmissibility measurement: H1 under broadband force, or an exact method (mslms.testbed.frequency_response)."""

    method: str = "h1"  # passive curves: "h1" (broadband), "linear", "continuous" (linearisations), "sine"
    noise_rms_n: float = 500.0  # broadband mesh force for the measurement, N rms (the stepped sine's amplitude)
    duration_s: float = 2.0
    nperseg: int = 2048
    fmax_hz: float = 3000.0
    sine_points: int = 40  # stepped sine: log-spaced frequencies from fmin_hz to fmax_hz
    fmin_hz: float = 0.0  # stepped sine's lowest frequency; 0: fmax_hz / 100

    def check(self, err):
        if self.method not in TRANSMISSIBILITY_METHODS:
            err("method", self.method, " or ".join(repr(m) for m in TRANSMISSIBILITY_METHODS))
        if self.sine_points < 2:
            err("sine_points", self.sine_points, "an integer >= 2")
        if not 0 <= self.fmin_hz < self.fmax_hz:
            err("fmin_hz", self.fmin_hz, f">= 0 and < fmax_hz = {self.fmax_hz:g}")
        if not self.noise_rms_n > 0:
            err("noise_rms_n", self.noise_rms_n, "> 0")
        if not self.duration_s > 0:
            err("duration_s", self.duration_s, "> 0")
        if self.nperseg < 16:
            err("nperseg", self.nperseg, "an integer >= 16")


@dataclass(frozen=True, kw_only=True)
class ActuatorsSection:
    """The piezo stacks between the drive and the force (:mod:`mslms.piezo.stack`); the defaults leave the
    drive as it is (a linear stack on an ideal amplifier: every result as without the section)."""

    hysteresis: str = "none"  # none | bouc-wen | prandtl-ishlinskii
    width: float = 0.12  # the major loop's widest gap between its branches, a fraction of the full stroke
    shape: float = 1.0  # PI: the weights' decay over the thresholds (0 even); Bouc-Wen: beta x Vmax (> 0)
    operators: int = 16  # Prandtl-Ishlinskii play operators
    creep: float = 0.0  # stroke added per decade of time after a step (four lags, 0.01-10 s), a fraction
    capacitance_uf: float = 3.0  # each stack's capacitance, uF (its current: C dV/dt)
    amplifier: str = "ideal"  # ideal | limited (the current and slew limits below act)
    current_limit_a: float = 2.0  # the amplifier's peak current per stack, A (|dV/dt| <= I / C)
    slew_limit_v_per_us: float = 10.0  # the amplifier's slew limit, V/us

    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {"hysteresis": HYSTERESIS, "amplifier": AMPLIFIERS}

    def check(self, err):
        if self.hysteresis not in HYSTERESIS:
            err("hysteresis", self.hysteresis, " or ".join(map(repr, HYSTERESIS)))
        if self.amplifier not in AMPLIFIERS:
            err("amplifier", self.amplifier, " or ".join(map(repr, AMPLIFIERS)))
        if not 2 <= self.operators <= 256:
            err("operators", self.operators, "an integer in [2, 256]")
        if self.hysteresis == "bouc-wen" and not 0 < self.shape <= 20:
            err("shape", self.shape, "in (0, 20] for a Bouc-Wen stack (beta x Vmax)")
        if self.hysteresis != "bouc-wen" and not 0 <= self.shape <= 20:
            err("shape", self.shape, "in [0, 20]")
        if not 0 <= self.width < 1:
            err("width", self.width, "a fraction of the stroke in [0, 1)")
        if self.hysteresis != "none":
            top = max_width(self.hysteresis, self.shape, self.operators)
            if not self.width < top:
                err("width", self.width, f"< {top:.4g} for a {self.hysteresis} stack of shape {self.shape:g}")
        if not 0 <= self.creep < 0.1:
            err("creep", self.creep, "a fraction per decade in [0, 0.1)")
        if not self.capacitance_uf > 0:
            err("capacitance_uf", self.capacitance_uf, "> 0 (uF)")
        if not self.current_limit_a > 0:
            err("current_limit_a", self.current_limit_a, "> 0 (A)")
        if not self.slew_limit_v_per_us > 0:
            err("slew_limit_v_per_us", self.slew_limit_v_per_us, "> 0 (V/us)")

    def settings(self) -> StackSettings:
        """The stack model's settings (the amplifier's limits only when it is ``limited``)."""
        limited = self.amplifier == "limited"
        return StackSettings(
            hysteresis=self.hysteresis,
            width=self.width,
            shape=self.shape,
            operators=self.operators,
            creep=self.creep,
            capacitance_uf=self.capacitance_uf,
            current_limit_a=self.current_limit_a if limited else 0.0,
            slew_limit_v_per_us=self.slew_limit_v_per_us if limited else 0.0,
        )


@dataclass(frozen=True, kw_only=True)
class Fault:
    """One injected fault: ``[faults.NAME]`` (see docs/testbed.md).

    ``start_s`` and ``end_s`` count from the start of the excited run (the control-off window's first
    sample); ``end_s`` 0 lasts to the end.  ``value``: the factor of a ``gain`` fault (sensor or actuator),
    the rms of a sensor ``noise`` burst (sensor units); unused otherwise.  ``kind = "none"`` disables it.
    """

    name: str = ""
    target: str = "sensor"  # "sensor" (one of plant.error_sensors) or "actuator" (one of plant.actuators)
    channel: str = ""
    kind: str = "none"
    start_s: float = 0.0
    end_s: float = 0.0
    value: float = 0.0

    def check(self, err):
        if self.target not in ("sensor", "actuator"):
            err("target", self.target, "'sensor' or 'actuator'")
        kinds = SENSOR_FAULTS if self.target == "sensor" else ACTUATOR_FAULTS
        if self.kind not in ("none", *kinds):
            err("kind", self.kind, f"one of none, {', '.join(kinds)} (for a {self.target})")
        if self.start_s < 0:
            err("start_s", self.start_s, ">= 0")
        if self.end_s != 0 and self.end_s <= self.start_s:
            err("end_s", self.end_s, f"0 (to the end) or > start_s = {self.start_s:g}")
        if self.kind == "noise" and not self.value > 0:
            err("value", self.value, "> 0 (the noise burst's rms, sensor units)")


_NAMED_TABLES = ("faults", "changes")  # sections of [SECTION.NAME] tables
#: the sections a [variants.NAME] table may override: a variant shares the scene's plant, excitation and
#: identified path, and changes only what the controller sees and does
VARIANT_SECTIONS = ("reference", "controller")
PLANT_CHANGES = ("mass", "stiffness", "damping", "actuator_gain")  # what a [changes.NAME] table scales


@dataclass(frozen=True, kw_only=True)
class Change:
    """One change of the running plant: ``[changes.NAME]`` (see docs/testbed.md).

    At ``at_s`` (from the start of the excited run) the ``what`` of ``target`` is multiplied by ``scale``:
    ``mass`` a body's mass and inertia, ``stiffness`` / ``damping`` a tendon's or a joint's, ``actuator_gain``
    an actuator's gain; ``target = ""`` means every body, every tendon and joint, or every control actuator.
    """

    name: str = ""
    at_s: float = 0.0
    what: str = "mass"
    target: str = ""
    scale: float = 1.0

    def check(self, err):
        if self.what not in PLANT_CHANGES:
            err("what", self.what, "one of " + ", ".join(PLANT_CHANGES))
        if not self.at_s > 0:
            err("at_s", self.at_s, "> 0 (s from the start of the excited run)")
        if not self.scale > 0:
            err("scale", self.scale, "> 0 (a factor)")


SECTIONS: dict[str, type] = {
    "sim": SimSection,
    "plant": PlantSection,
    "excitation": ExcitationSection,
    "sensing": SensingSection,
    "reference": ReferenceSection,
    "controller": ControllerSection,
    "identification": IdentificationSection,
    "transmissibility": TransmissibilitySection,
    "actuators": ActuatorsSection,
}


@dataclass(frozen=True, kw_only=True)
class Variant:
    """A named controller setting of the scene (``[variants.NAME]``): a registered controller and overrides
    of the reference and controller sections, run by that name wherever a controller is named (``--controller
    NAME``, ``mslms compare --controllers ...,NAME``); e.g. ``fxlms-all``, FxLMS with every line referenced."""

    name: str
    controller: str
    overrides: tuple[tuple[str, Any], ...] = ()


@dataclass(frozen=True, kw_only=True)
class Scene:
    name: str
    description: str
    path: str  # the file it came from ("" when built in code)
    sim: SimSection
    plant: PlantSection
    excitation: ExcitationSection
    sensing: SensingSection
    reference: ReferenceSection
    controller: ControllerSection
    identification: IdentificationSection
    transmissibility: TransmissibilitySection
    actuators: ActuatorsSection = field(default_factory=ActuatorsSection)
    faults: tuple[Fault, ...] = ()
    changes: tuple[Change, ...] = ()
    variants: tuple[Variant, ...] = ()

    @property
    def reference_orders(self) -> tuple[float, ...]:
        """The shaft orders the tachometer references: the mesh harmonics' (teeth x k), then the shaft orders,
        then with ``reference.all_lines`` every other line of the excitation (:func:`excitation_orders`)."""
        r = self.reference
        listed = tuple(float(o) for o in mesh_orders(self.excitation.teeth, tuple(r.harmonics))) + tuple(r.shaft_orders)
        if not r.all_lines:
            return listed
        return listed + tuple(o for o in excitation_orders(self.excitation) if o not in listed)

    def with_variant(self, name: str, **params) -> Scene:
        """The scene as its variant ``name`` runs it: the variant's overrides through the router, its controller,
        then ``params`` (see :meth:`with_controller`)."""
        v = next((v for v in self.variants if v.name == name), None)
        if v is None:
            raise SceneError(f"{self.path or '<scene>'}: no variant {name!r}; the scene's: {self.variant_names}")
        data = {k: val for k, val in self.to_dict().items() if k != "variants"}  # the variant's own parse
        overrides = [*v.overrides, *((f"controller.{k}", val) for k, val in params.items())]
        scene = scene_from_mapping(data, self.path or "<scene>", overrides, v.controller)  # the one router
        return replace(scene, variants=self.variants)

    @property
    def variant_names(self) -> str:
        return ", ".join(v.name for v in self.variants) or "none"

    @property
    def active_faults(self) -> tuple[Fault, ...]:
        """The faults with a kind other than ``none``."""
        return tuple(f for f in self.faults if f.kind != "none")

    def model_path(self) -> Path:
        """The model file (:func:`mslms.testbed.resources.find_model`): relative to the scene file's folder,
        the folder above it, the working folder, else the shipped model of that file name."""
        return find_model(self.plant.model, self.path or None)

    def to_dict(self) -> dict[str, Any]:
        """The resolved scene (every default filled in), JSON-ready."""
        out: dict[str, Any] = {"scene": {"name": self.name, "description": self.description}}
        if self.path:  # provenance: a saved scene.json resolves its model against the scene it came from
            out["scene"]["path"] = str(Path(self.path).resolve())
        for s in SECTIONS:
            d = asdict(getattr(self, s))
            if s == "controller":
                d = {k: v for k, v in d.items() if k != "params"} | d["params"]
                if not d["tuning"]:
                    del d["tuning"]
            out[s] = d
        if self.faults:
            out["faults"] = {f.name: {k: v for k, v in asdict(f).items() if k != "name"} for f in self.faults}
        if self.changes:
            out["changes"] = {c.name: {k: v for k, v in asdict(c).items() if k != "name"} for c in self.changes}
        if self.variants:
            out["variants"] = {v.name: {"controller": v.controller, **dict(v.overrides)} for v in self.variants}
        return out

    def with_controller(self, name: str, **params) -> Scene:
        """The same scene with another controller: the scene's parameters that it has, then ``params``; a
        variant's name runs the variant (:meth:`with_variant`)."""
        from ..control import CONTROLLERS

        if any(v.name == name for v in self.variants):
            return self.with_variant(name, **params)
        if name != "off" and name not in CONTROLLERS:
            extra = f"; the scene's variants: {self.variant_names}" if self.variants else ""
            raise SceneError(
                f"{self.path or '<scene>'}: controller {name!r} is invalid; must be one of off, "
                f"{', '.join(CONTROLLERS)}{extra}"
            )
        valid = {f.name for f in fields(CONTROLLERS[name].Params)} if name != "off" else set()
        tuned = self.controller.tuning.get(name, {})
        params = {k: v for k, v in self.controller.params.items() if k in valid} | tuned | params
        ctrl = replace(self.controller, name=name, params=params)
        _check_controller(ctrl, self.path or "<scene>")
        return Scene(**{**{f.name: getattr(self, f.name) for f in fields(self)}, "controller": ctrl})


def load_scene(
    path: str | Path, overrides: list[tuple[str, Any]] | None = None, controller: str | None = None
) -> Scene:
    """Read and validate a scene file (TOML, or the ``scene.json`` a run saved), then route ``overrides``
    ((``section.key``, value) pairs) and ``controller`` as :func:`scene_from_mapping` does.

    ``path`` is a file or a shipped scene's name (:func:`mslms.testbed.resources.find_scene`).
    """
    found = find_scene(path)
    if found is None:
        names = ", ".join(p.stem for p in shipped_scenes())
        raise SceneError(f"{path}: no such scene file or shipped scene (shipped: {names})")
    path = found
    try:
        text = path.read_text()
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        raise SceneError(f"{path}: cannot read the scene file ({exc.strerror})") from None
    try:
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise SceneError(f"{path}: not valid {'JSON' if path.suffix == '.json' else 'TOML'}: {exc}") from None
    if not isinstance(data, dict):
        raise SceneError(f"{path}: a scene must be a table of sections")
    return scene_from_mapping(data, str(path), overrides, controller)


def scene_from_mapping(
    data: dict,
    where: str = "<scene>",
    overrides: list[tuple[str, Any]] | None = None,
    controller: str | None = None,
) -> Scene:
    """The scene of a raw mapping with the command line's overrides and controller choice, validated: the one
    router every command (``run``, ``compare``, ``transmissibility``, ``identify``, ``design``, ``view``,
    ``sweep``) goes through.

    Parameters
    ----------
    data : dict
        The scene's sections as read (TOML or a saved ``scene.json``); not modified.
    where : str
        The file it came from, for the messages (and the model's lookup).
    overrides : list of (str, value), optional
        ``section.key`` (``faults.NAME.key``, ``changes.NAME.key``, ``controller.tuning.NAME.key``) and value.
    controller : str, optional
        The controller to run instead of the scene's (``off`` or a registered name).

    Returns
    -------
    Scene

    Raises
    ------
    SceneError
        One line naming the file, the key, the value and what is valid.

    Notes
    -----
    The order: without ``controller`` every override is set in the mapping, and a ``controller.KEY`` that is
    none of :data:`CONTROLLER_KEYS` is a parameter of the scene's controller (the one ``controller.name``
    names, overridden or not), checked against its parameters.  With ``controller``, the overrides of the
    controller's parameters (:func:`is_controller_parameter`) are held back, the others set in the mapping
    and the scene validated as above; then the controller is switched as :meth:`Scene.with_controller`
    does: the scene's parameters that ``controller`` has, then its ``[controller.tuning.NAME]`` table, then
    the held-back overrides, checked against ``controller``'s parameters (an unknown key's message lists
    :data:`CONTROLLER_KEYS` and those parameters).  So ``controller`` wins over a ``controller.name``
    override, and the section's own keys (``controller.online_path``, ...) apply whichever controller runs.
    """
    if controller is not None:
        own = {k.partition(".")[2]: v for k, v in overrides or [] if is_controller_parameter(k)}
        rest = [(k, v) for k, v in overrides or [] if not is_controller_parameter(k)]
        return scene_from_mapping(data, where, rest).with_controller(controller, **own)
    data = copy.deepcopy(data)
    for key, value in overrides or []:
        section, _, name = key.partition(".")
        if not name or section not in (*SECTIONS, "scene", *_NAMED_TABLES):
            raise SceneError(
                f"{where}: override {key!r} must be section.key with section one of "
                f"{', '.join(('scene', *SECTIONS, *_NAMED_TABLES))}"
            )
        if section in _NAMED_TABLES:  # faults.NAME.KEY, changes.NAME.KEY
            entry, _, field_ = name.rpartition(".")
            if not entry or not field_:
                raise SceneError(f"{where}: override {key!r} must be {section}.NAME.KEY")
            tables = data.setdefault(section, {})
            if not isinstance(tables, dict):
                raise SceneError(f"{where}: [{section}] must be a table of [{section}.NAME] tables")
            tables.setdefault(entry, {})[field_] = value
            continue
        if section == "controller" and name.startswith("tuning."):  # controller.tuning.NAME.KEY
            _, _, rest = name.partition(".")
            algo, _, param = rest.rpartition(".")
            if not algo or not param:
                raise SceneError(f"{where}: override {key!r} must be controller.tuning.NAME.KEY")
            tuning = data.setdefault("controller", {}).setdefault("tuning", {})
            if not isinstance(tuning, dict):
                raise SceneError(f"{where}: controller.tuning must be a table of controller tables")
            tuning.setdefault(algo, {})[param] = value
            continue
        data.setdefault(section, {})[name] = value
    unknown = sorted(set(data) - {"scene", "variants", *_NAMED_TABLES, *SECTIONS})
    if unknown:
        valid = ", ".join(("scene", *SECTIONS, *_NAMED_TABLES, "variants"))
        raise SceneError(f"{where}: unknown section [{unknown[0]}]; valid: {valid}")
    head = data.get("scene", {})
    if not isinstance(head, dict):
        raise SceneError(f"{where}: [scene] must be a table (name, description), got {head!r}")
    bad = sorted(set(head) - {"name", "description", "path"})
    if bad:
        raise SceneError(f"{where}: unknown key scene.{bad[0]}; valid: name, description, path")
    origin = head.get("path")  # the scene file a saved scene.json was run from (model paths resolve there)
    if origin is not None and not isinstance(origin, str):
        raise SceneError(f"{where}: scene.path = {origin!r} must be a string (the scene file's path)")
    sections = {}
    for name, cls in SECTIONS.items():
        sections[name] = _section(cls, name, data.get(name, {}), where)
    _check_controller(sections["controller"], where)
    if sections["controller"].reference_filter == "phasor" and not sections["reference"].quadrature:
        raise SceneError(
            f"{where}: controller.reference_filter = 'phasor' needs reference.quadrature = true (a sine and a "
            "cosine per line, whose complex gain it applies)"
        )
    faults = _faults(data.get("faults", {}), sections["plant"], where)
    changes = _changes(data.get("changes", {}), where)
    scene = Scene(
        name=str(head.get("name", Path(where).stem)),
        description=str(head.get("description", "")),
        path=origin or (where if where != "<scene>" else ""),
        faults=faults,
        changes=changes,
        **sections,
    )
    if "variants" in data:
        scene = replace(scene, variants=_variants(data["variants"], scene, where))
    return scene


def _variants(raw, scene: Scene, where: str) -> tuple[Variant, ...]:
    """``[variants.NAME]`` tables: ``controller`` (a registered name) and ``"section.key" = value`` overrides of
    the reference and controller sections; each variant is built once here, so a bad key fails at load."""
    from ..control import CONTROLLERS

    if not isinstance(raw, dict):
        raise SceneError(f"{where}: [variants] must be a table of [variants.NAME] tables, got {raw!r}")
    out = []
    for name, table in raw.items():
        label = f"{where}: variants.{name}"
        if name == "off" or name in CONTROLLERS:
            raise SceneError(f"{label}: a variant's name must not be a controller's (off, {', '.join(CONTROLLERS)})")
        if not isinstance(table, dict) or table.get("controller") not in CONTROLLERS:
            raise SceneError(
                f"{label}.controller = {table.get('controller') if isinstance(table, dict) else table!r} is "
                f"invalid; must be one of {', '.join(CONTROLLERS)}"
            )
        overrides = []
        for key, value in table.items():
            if key == "controller":
                continue
            section, _, rest = key.partition(".")
            if section not in VARIANT_SECTIONS or not rest:
                raise SceneError(
                    f'{label}: key {key!r} is invalid; a variant sets "section.key" = value with section one '
                    f"of {', '.join(VARIANT_SECTIONS)} (it shares the scene's plant and identified path)"
                )
            overrides.append((key, value))
        v = Variant(name=name, controller=table["controller"], overrides=tuple(overrides))
        replace(scene, variants=(v,)).with_variant(name)  # checked now, before any run
        out.append(v)
    return tuple(out)


def excitation_orders(x: ExcitationSection) -> tuple[float, ...]:
    """The shaft orders of every line of the excitation (each mesh harmonic with a non-zero amplitude and its
    significant sidebands, :meth:`~mslms.signals.gearmesh.GearMeshGenerator.lines`), ascending."""
    spec = GearMeshSpec(
        teeth=x.teeth,
        harmonic_amplitudes_n=tuple(x.harmonic_amplitudes_n),
        am_depth=tuple(x.am_depth),
        fm_index_rad=tuple(x.fm_index_rad),
    )
    gen = GearMeshGenerator(spec, SpeedProfile(kind="constant", shaft_hz=1.0), 1000.0)
    return tuple(float(ln.freq_hz) for ln in gen.lines())  # at 1 rev/s a line's frequency is its order


def _named_tables(raw, cls, section: str, keys: str, where: str) -> list:
    """``[SECTION.NAME]`` tables as ``cls`` entries named NAME, each checked (``keys`` lists the valid keys
    for the error messages)."""
    if not isinstance(raw, dict):
        raise SceneError(f"{where}: [{section}] must be a table of [{section}.NAME] tables, got {raw!r}")
    out = []
    for name, table in raw.items():
        if not isinstance(table, dict):
            raise SceneError(f"{where}: {section}.{name} must be a table ({keys})")
        if "name" in table:
            raise SceneError(f"{where}: unknown key {section}.{name}.name; the table's own name is its name")
        entry = _section(cls, f"{section}.{name}", table, where)
        out.append(cls(**{**asdict(entry), "name": name}))
    return out


def _changes(raw, where: str) -> tuple[Change, ...]:
    """``[changes.NAME]`` tables in time order (the targets are checked against the model by the testbed)."""
    changes = _named_tables(raw, Change, "changes", "at_s, what, target, scale", where)
    return tuple(sorted(changes, key=lambda c: c.at_s))


def _faults(raw, plant: PlantSection, where: str) -> tuple[Fault, ...]:
    """``[faults.NAME]`` tables, each channel one of the plant's error sensors or actuators."""
    faults = _named_tables(raw, Fault, "faults", "target, channel, kind, start_s, ...", where)
    for f in faults:
        valid = plant.error_sensors if f.target == "sensor" else plant.actuators
        if f.channel not in valid:
            raise SceneError(
                f"{where}: faults.{f.name}.channel = {f.channel!r} is invalid; must be one of the plant's "
                f"{'error_sensors' if f.target == 'sensor' else 'actuators'}: {', '.join(valid)}"
            )
    return tuple(faults)


def _section(cls, name: str, raw: dict, where: str):
    if not isinstance(raw, dict):
        raise SceneError(f"{where}: [{name}] must be a table, got {raw!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in fields(cls) if f.name not in ("params", "tuning")]
    kwargs: dict[str, Any] = {}
    extra: dict[str, Any] = {}
    for key, value in raw.items():
        if key not in names:
            if cls is ControllerSection:
                extra[key] = value  # checked against the controller's own parameters
                continue
            raise SceneError(f"{where}: unknown key {name}.{key}; valid: {', '.join(names)}")
        kwargs[key] = _coerce(hints[key], value, f"{where}: {name}.{key}")
    if cls is ControllerSection:
        kwargs["tuning"] = extra.pop("tuning", {})
        kwargs["params"] = extra
    obj = cls(**kwargs)

    def err(key, value, valid):
        raise SceneError(f"{where}: {name}.{key} = {value!r} is invalid; must be {valid}")

    obj.check(err)
    return obj


def _coerce(tp, value, label: str):
    """Check ``value`` against the field type ``tp`` (int accepted for float; no other conversions)."""
    origin = typing.get_origin(tp)
    if origin in (list, tuple):
        (inner,) = typing.get_args(tp)[:1]
        if not isinstance(value, list):
            raise SceneError(f"{label} = {value!r} must be a list of {inner.__name__}")
        return [_coerce(inner, v, label) for v in value]
    if origin in (typing.Union, types.UnionType):
        raise TypeError("union types are not used in scenes")
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            raise SceneError(f"{label} = {value!r} must be a finite number")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SceneError(f"{label} = {value!r} must be an integer")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise SceneError(f"{label} = {value!r} must be true or false")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise SceneError(f"{label} = {value!r} must be a string")
        return value
    raise TypeError(f"unsupported scene field type {tp}")


def _check_controller(c: ControllerSection, where: str) -> None:
    from ..control import CONTROLLERS

    if not isinstance(c.tuning, dict):
        raise SceneError(f"{where}: controller.tuning must be a table of tables, got {c.tuning!r}")
    for name, params in c.tuning.items():
        if name not in CONTROLLERS or not isinstance(params, dict):
            raise SceneError(
                f"{where}: controller.tuning.{name} is invalid; must be a table named after one of "
                f"{', '.join(CONTROLLERS)}"
            )
        valid = [f.name for f in fields(CONTROLLERS[name].Params)]
        for k in params:
            if k not in valid:
                raise SceneError(f"{where}: unknown key controller.tuning.{name}.{k}; valid: {', '.join(valid)}")
        try:
            CONTROLLERS[name].Params(**params)
        except (ValueError, TypeError) as exc:
            raise SceneError(f"{where}: controller.tuning.{name}.{exc}") from None

    if c.name == "off":
        if c.params:
            raise SceneError(f"{where}: controller 'off' takes no parameters, got {sorted(c.params)}")
        return
    if c.name not in CONTROLLERS:
        raise SceneError(
            f"{where}: controller.name = {c.name!r} is invalid; must be one of off, {', '.join(CONTROLLERS)}"
        )
    cls = CONTROLLERS[c.name]
    valid = [f.name for f in fields(cls.Params)]
    for k, v in c.params.items():
        if k not in valid:
            # the section's keys first, then the parameters it does not already name (reference_filter is both)
            keys = [*CONTROLLER_KEYS, "tuning.NAME.KEY", *(p for p in valid if p not in CONTROLLER_KEYS)]
            raise SceneError(
                f"{where}: unknown key controller.{k} = {v!r} for controller {c.name!r}; valid: {', '.join(keys)}"
            )
    try:
        cls.Params(**c.params)
    except (ValueError, TypeError) as exc:
        raise SceneError(f"{where}: controller.{exc}") from None
