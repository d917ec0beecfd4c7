"""Injected sensor and actuator faults, as the closed loop applies them.

A scene's ``[faults.NAME]`` tables (:class:`~mslms.testbed.scene.Fault`) become, for one loop, integer rows
``[channel, kind, start tick, end tick or -1]`` and a value per fault (:class:`LoopFaults`); the ticks count
from the loop's reset, which a run does at the start of its control-off window.

Sensor faults change the sample the *controller* sees (the recorded error stays the measured one, so the
metrics say what the struts really transmit): ``dropout`` reads 0, ``nan`` reads NaN, ``stuck`` repeats the
last sample before the fault, ``noise`` adds a seeded burst of ``value`` rms, ``gain`` multiplies by
``value``, ``bias`` adds ``value``.  Actuator faults change the drive the stack *receives* (the recorded
drive stays the commanded one): ``dead`` gives 0, ``stuck`` holds the last drive before the fault, ``gain``
multiplies by ``value``, ``sign`` flips it.  The compiled loop applies them in :mod:`.loop_kernel`;
:func:`sensor_faults_py` and :func:`actuator_value_py` are the reference the Python loop uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .fault_kinds import ACTUATOR_FAULTS, SENSOR_FAULTS, ActuatorFault, SensorFault
from .scene import Fault


@dataclass
class LoopFaults:
    """The faults of one loop in the compiled loop's layout (see the module docstring).

    ``sf``/``af`` (n, 4) int64, ``sv``/``av`` (n,) float, ``shold``/``ahold`` (n,) the held values (state),
    ``names`` the scene's fault names, sensor faults first.
    """

    sf: np.ndarray = field(default_factory=lambda: np.zeros((0, 4), dtype=np.int64))
    sv: np.ndarray = field(default_factory=lambda: np.zeros(0))
    af: np.ndarray = field(default_factory=lambda: np.zeros((0, 4), dtype=np.int64))
    av: np.ndarray = field(default_factory=lambda: np.zeros(0))
    names: tuple[str, ...] = ()

    def __post_init__(self):
        self.shold = np.zeros(self.sf.shape[0])
        self.ahold = np.zeros(self.af.shape[0])

    @property
    def any(self) -> bool:
        return bool(self.sf.shape[0] or self.af.shape[0])

    @property
    def has_noise(self) -> bool:
        return bool(np.any(self.sf[:, 1] == SensorFault.NOISE))

    def reset(self) -> None:
        self.shold[:] = 0.0
        self.ahold[:] = 0.0

    @classmethod
    def from_faults(cls, faults: tuple[Fault, ...], error_names, actuator_names, control_hz: float) -> LoopFaults:
        """From a scene's active faults, for a plant with these error sensors and actuators."""

        def tick(t_s: float) -> int:
            return math.floor(t_s * control_hz + 0.5)

        rows: dict[str, list] = {"sensor": [], "actuator": []}
        vals: dict[str, list] = {"sensor": [], "actuator": []}
        names: dict[str, list] = {"sensor": [], "actuator": []}
        for f in faults:
            if f.kind == "none":
                continue
            kinds = SENSOR_FAULTS if f.target == "sensor" else ACTUATOR_FAULTS
            chans = list(error_names) if f.target == "sensor" else list(actuator_names)
            rows[f.target].append(
                [chans.index(f.channel), kinds.index(f.kind), tick(f.start_s), tick(f.end_s) if f.end_s else -1]
            )
            vals[f.target].append(float(f.value))
            names[f.target].append(f.name)

        def arr(r):
            return np.array(r, dtype=np.int64).reshape(-1, 4)

        return cls(
            sf=arr(rows["sensor"]),
            sv=np.array(vals["sensor"], float),
            af=arr(rows["actuator"]),
            av=np.array(vals["actuator"], float),
            names=tuple(names["sensor"] + names["actuator"]),
        )


def _active(f: np.ndarray, i: int, tick: int) -> bool:
    return f[i, 2] <= tick and (f[i, 3] < 0 or tick < f[i, 3])


def sensor_faults_py(lf: LoopFaults, fnoise, k: int, tick: int, e: np.ndarray) -> None:
    """The sensor faults active at ``tick`` applied to ``e`` in place (the Python loop's reference)."""
    for i in range(lf.sf.shape[0]):
        l, kind = int(lf.sf[i, 0]), SensorFault(int(lf.sf[i, 1]))
        if not _active(lf.sf, i, tick):
            if tick < lf.sf[i, 2]:
                lf.shold[i] = e[l]
            continue
        if kind == SensorFault.DROPOUT:
            e[l] = 0.0
        elif kind == SensorFault.NAN:
            e[l] = np.nan
        elif kind == SensorFault.STUCK:
            e[l] = lf.shold[i]
        elif kind == SensorFault.NOISE:
            e[l] += lf.sv[i] * fnoise[k, l]
        elif kind == SensorFault.GAIN:
            e[l] *= lf.sv[i]
        elif kind == SensorFault.BIAS:
            e[l] += lf.sv[i]


def actuator_value_py(lf: LoopFaults, tick: int, m: int, v: float) -> float:
    """What stack ``m`` receives at ``tick`` when commanded ``v`` (the Python loop's reference)."""
    for i in range(lf.af.shape[0]):
        if lf.af[i, 0] != m:
            continue
        if not _active(lf.af, i, tick):
            if tick < lf.af[i, 2]:
                lf.ahold[i] = v
            continue
        kind = ActuatorFault(int(lf.af[i, 1]))
        if kind == ActuatorFault.DEAD:
            v = 0.0
        elif kind == ActuatorFault.STUCK:
            v = lf.ahold[i]
        elif kind == ActuatorFault.GAIN:
            v *= lf.av[i]
        elif kind == ActuatorFault.SIGN:
            v = -v
    return v


#: what each actuator fault does to the stack's small-signal path (the drive's dynamic part to the sensors)
PATH_FACTOR = {
    ActuatorFault.DEAD: lambda v: 0.0,
    ActuatorFault.STUCK: lambda v: 0.0,  # a held drive has no dynamic part
    ActuatorFault.GAIN: lambda v: v,
    ActuatorFault.SIGN: lambda v: -1.0,
}


def faulted_paths(
    segments: list[tuple[int, str, np.ndarray]], faults: LoopFaults, n_ticks: int
) -> list[tuple[int, str, np.ndarray]]:
    """The true control path over a run with the actuator faults in it.

    Parameters
    ----------
    segments : list of (first tick, what, fir (L, M, n))
        The plant's path from each tick on (the scene's plant, then after each plant change).
    faults : LoopFaults
        The run's faults (ticks from the loop's reset, as the segments').
    n_ticks : int
        Length of the run: faults starting later are left out.

    Returns
    -------
    list of (first tick, what, fir)
        The segments split wherever an actuator fault starts or ends, each column scaled by what the
        faults active there do to its stack: 0 for a dead or stuck one (no response to a change of drive),
        its factor for a gain fault, -1 for a flipped sign.
    """
    af = faults.af
    edges = {int(t) for t in af[:, 2:4].ravel() if 0 <= t < n_ticks}
    ticks = sorted({t for t, _, _ in segments} | edges)
    names = faults.names[faults.sf.shape[0] :]
    out = []
    for t in ticks:
        _, what, fir = [s for s in segments if s[0] <= t][-1]
        fir = fir.copy()
        active = [i for i in range(af.shape[0]) if _active(af, i, t)]
        for i in active:
            fir[:, int(af[i, 0]), :] *= PATH_FACTOR[ActuatorFault(int(af[i, 1]))](float(faults.av[i]))
        if active:
            what = f"{what}, with {', '.join(names[i] for i in active)}"
        out.append((t, what, fir))
    return out
