"""The live simulation behind the viewer: its own thread, commands in, snapshots out.

:class:`LiveSim` drives a run session (:class:`mslms.testbed.session.RunSession`, from one
:class:`mslms.testbed.testbed.Testbed`; control path identified once at start) as a run does: the plant, the
closed loop, the gear-mesh generator and the controller are the session's.  It runs chunks of ``chunk_s``
simulated seconds (10 ms by default), and a second, uncontrolled copy of the plant (the *shadow*, the
session's follower) on exactly the same excitation: the control-off baseline is therefore always the one for
the current shaft speed, amplitude and sidebands.

Between chunks it applies the queued commands (:meth:`LiveSim.command`):

``controller`` (name or ``"off"``), ``param`` ((name, value): rebuilds that controller), ``enabled``
(bool), ``shaft_hz``, ``amplitude_scale``, ``sidebands`` (bool), ``reset``, ``speed`` (target real-time
factor), ``paused`` (bool).

A command that fails (an out-of-range parameter, a shaft speed past Nyquist) leaves the old setting and
puts the reason in ``Snapshot.message``; an exception in a chunk turns control off and is reported the
same way; the thread keeps running.  After each chunk a :class:`Snapshot` (immutable numpy copies) is
published for the drawing thread (:meth:`LiveSim.snapshot`).

What a run does between its blocks the session does here, at the same ticks (counted from the start of the
live run, or its reset, and from switch-on): with online path identification the actuator supervisor every
``SNAPSHOT_S`` (an actuator whose path is gone is isolated, one that comes back taken back) and the model-based
redesign every ``online_refresh_s``; the scene's plant changes (``[changes.NAME]``) at their ``at_s``, to the
plant and its shadow alike.  A controller switched on is armed as a run arms it, from the control-off error
(the shadow's last ``SPECTRUM_N`` samples; the controlled plant's without a shadow), per sensor included: the
sensor health screening isolates one implausibly loud sensor instead of the watchdog stopping the controller.
Until that many samples exist (the start, a reset) the watchdog takes its own level and the screening waits.
"""

from __future__ import annotations

import queue
import threading
import time
import traceback
from dataclasses import dataclass, field

import mujoco
import numpy as np

from ..metrics import tone_amplitudes
from ..piezo.stack import N_REC
from ..testbed.order_track import window_line_amplitudes
from ..testbed.scene import Scene, SceneError
from ..testbed.testbed import at_ticks

SPECTRUM_N = 2048  # control samples per spectrum / tone estimate (0.2 s at 10 kHz)
RMS_WINDOW_S = 0.05  # sliding RMS window of strut loads and foot accelerations
TRACE_S = 0.05  # error trace shown
PUBLISH_PERIOD_S = 1.0 / 60.0  # the sim thread publishes poses at most this often (the view draws at 30 fps)
SPECTRUM_PERIOD_S = 0.2  # spectra and tone attenuation recomputed at most this often (the panel's rate)


@dataclass(frozen=True)
class Snapshot:
    """What the viewer draws; arrays are private copies."""

    t_s: float  # simulated time since the start of the excitation
    xpos: np.ndarray  # (nbody, 3)
    xquat: np.ndarray  # (nbody, 4)
    tendon_points: list  # per strut/membrane tendon: (k, 3) path points (true, not exaggerated)
    strut_rms: np.ndarray  # (n_struts,) N, sliding RMS of the dynamic load-cell force
    strut_rms_off: np.ndarray  # the same on the uncontrolled plant (NaN when unknown)
    foot_rms: np.ndarray  # (L,) sliding RMS of the error sensors (foot accelerations)
    foot_rms_off: np.ndarray
    drive_rms: np.ndarray  # (M,) V
    trace_t: np.ndarray  # (n,) s
    trace: np.ndarray  # (n, L) recent error
    spec_f: np.ndarray  # (nf,) Hz
    spec_now_db: np.ndarray  # (nf,) dB re 1 unit, the error sensors' power sum
    spec_off_db: np.ndarray  # the same on the uncontrolled plant
    lines: list  # [(label, freq_hz)] excitation lines
    atten_db: np.ndarray  # (n_lines,) per-tone attenuation vs the uncontrolled plant (power over sensors)
    rtf: float  # real-time factor achieved (simulated s per wall s)
    capacity: float  # real-time factor the machine could reach (simulated s per compute s)
    controller: str
    enabled: bool
    paused: bool
    speed: float
    shaft_hz: float
    amplitude_scale: float
    sidebands: bool
    divergence: str | None
    message: str
    params: dict = field(default_factory=dict)
    chunks: int = 0
    health: str = ""  # the controller's isolated sensors and the faults active now, one line (empty: none)
    # the piezo stacks (a scene with [actuators]; None without a stack model): their voltage and effective
    # voltage over the last shaft revolution (n, M) V, and over the RMS window each stack's current rms and
    # peak (M,) A and the share of physics steps at the amplifier's limit (M,); the current limit (A, None: none)
    stack: StackView | None = None


@dataclass
class StackView:
    """What the view shows of the piezo stacks (see :attr:`Snapshot.stack`)."""

    voltage: np.ndarray  # (n, M) V, the stacks' voltage over the last shaft revolution
    stroke: np.ndarray  # (n, M) V, the effective voltage (stroke of a linear stack) over it
    current_rms: np.ndarray  # (M,) A
    current_peak: np.ndarray  # (M,) A
    limited: np.ndarray  # (M,) share of physics steps at the amplifier's limit
    current_limit_a: float | None


def stack_view(rows: np.ndarray, n_act: int, loop_ticks: int, limit_a: float | None) -> StackView | None:
    """A :class:`StackView` from the last rows of the loop's stack record ((n, M N_REC), the RMS window; the
    loop from its last ``loop_ticks``); None for no rows."""
    from ..piezo.stack import N_REC, R_I2, R_IPEAK, R_LIMITED, R_VSTACK, R_YEFF

    if rows.shape[0] == 0:
        return None
    r = rows.reshape(rows.shape[0], n_act, N_REC)
    last = r[-loop_ticks:]
    return StackView(
        voltage=last[:, :, R_VSTACK].copy(),
        stroke=last[:, :, R_YEFF].copy(),
        current_rms=np.sqrt(np.mean(r[:, :, R_I2], axis=0)),
        current_peak=np.max(r[:, :, R_IPEAK], axis=0),
        limited=np.mean(r[:, :, R_LIMITED], axis=0),
        current_limit_a=limit_a,
    )


def stack_limit_a(scene) -> float | None:
    """The amplifier's current limit of a scene's stacks, A (None: an ideal amplifier)."""
    a = scene.actuators
    return a.current_limit_a if a.amplifier == "limited" else None


class _Ring:
    """Last ``n`` rows of a (.., k) stream."""

    def __init__(self, n: int, k: int):
        self.buf = np.zeros((n, k))
        self.n = n
        self.filled = 0
        self.pos = 0

    def push(self, x: np.ndarray) -> None:
        x = np.asarray(x)
        if x.shape[0] >= self.n:
            self.buf[:] = x[-self.n :]
            self.pos, self.filled = 0, self.n
            return
        m = x.shape[0]
        end = self.pos + m
        if end <= self.n:
            self.buf[self.pos : end] = x
        else:
            k = self.n - self.pos
            self.buf[self.pos :] = x[:k]
            self.buf[: m - k] = x[k:]
        self.pos = end % self.n
        self.filled = min(self.n, self.filled + m)

    def last(self, m: int) -> np.ndarray:
        m = min(m, self.filled)
        idx = (self.pos - m + np.arange(m)) % self.n
        return self.buf[idx]

    def clear(self) -> None:
        self.buf[:] = 0
        self.filled = self.pos = 0


def strut_tendons(model: mujoco.MjModel, actuator_names) -> list[int]:
    """Tendon ids driven by the control actuators (the struts), in actuator order."""
    out = []
    for name in actuator_names:
        a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        if a >= 0 and int(model.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_TENDON):
            out.append(int(model.actuator_trnid[a, 0]))
    return out


def load_cell_channels(monitor_names, n_struts: int) -> list[int]:
    """Monitor channels that are load cells (a ``force`` sensor), one per strut in order; [] if they do
    not match the strut count."""
    idx = [i for i, n in enumerate(monitor_names) if "force" in n.split(":")[0]]
    return idx if len(idx) == n_struts else []


def spectrum_db(x: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """Hann-windowed amplitude spectrum (peak units, power-summed over the columns of x), dB."""
    n = x.shape[0]
    w = np.hanning(n)
    X = np.fft.rfft((x - x.mean(axis=0)) * w[:, None], axis=0)
    amp = 2.0 * np.abs(X) / w.sum()
    p = np.sqrt(np.sum(amp**2, axis=1))
    return np.fft.rfftfreq(n, 1.0 / fs), 20.0 * np.log10(np.maximum(p, 1e-12))


class LiveSim:
    """The simulation thread of the viewer.

    Parameters
    ----------
    scene : Scene
    controller : str, optional
        Initial controller (default: the scene's); ``"off"`` for none.
    identification : PathIdentification, optional
        The control path; identified on the nominal plant (:attr:`Testbed.identification`) when not given.
    chunk_s : float
        Simulated seconds per chunk.
    shadow : bool
        Run the uncontrolled copy for the live baseline.
    """

    kind = "live"

    def __init__(
        self,
        scene: Scene,
        controller: str | None = None,
        identification=None,
        chunk_s: float = 0.01,
        shadow: bool = True,
    ):
        from ..testbed.testbed import Testbed

        self.scene = scene
        self.testbed = Testbed(scene, identification)
        self.message = ""
        self.session = self.testbed.session(shadow=shadow, notify=self._note)
        self.plant = self.session.plant
        self.model = self.plant.model
        self.loop = self.session.loop
        self.shadow = None
        if shadow:
            self.shadow = self.session.followers[0]
            self.shadow_plant = self.shadow.plant
        self.ident = self.testbed.identification
        self.physics_hz = 1.0 / self.plant.dt
        self.div = scene.sim.control_divider
        self.control_hz = self.physics_hz / self.div
        self.gen = self.session.gen
        self.tach = self.testbed.tachometer()
        self.n_refs = self.testbed.n_refs
        self.chunk_ticks = max(1, round(chunk_s * self.control_hz))
        self.settled_xpos = self.plant.data.xpos.copy()
        self.settled_xquat = self.plant.data.xquat.copy()
        self.struts = strut_tendons(self.model, self.plant.actuator_names)
        self.load_cells = load_cell_channels(self.plant.monitor_names, len(self.struts))
        self.tendon_sites = self._tendon_sites()

        L, M, P = self.plant.n_err, self.plant.n_act, len(self.plant.monitor_names)
        nbuf = max(SPECTRUM_N, round(RMS_WINDOW_S * self.control_hz))
        self._err = _Ring(nbuf, L)
        self._err_off = _Ring(nbuf, L)
        self._theta = _Ring(nbuf, 1)  # the shaft angle at each tick, rad: the attenuation plot's order domain
        self._mon = _Ring(nbuf, P)
        self._mon_off = _Ring(nbuf, P)
        self._drv = _Ring(nbuf, M)
        # the piezo stacks' record, when the scene has a stack model (the view's loop and current)
        self._stack = _Ring(nbuf, M * N_REC) if self.loop.stacks is not None else None

        self.controller_names = ["off", *self._registry()]
        self.params: dict[str, dict] = {}  # per controller: the values set in the GUI
        self._name = scene.controller.name if controller is None else controller
        if self._name not in self.controller_names:
            raise SceneError(f"unknown controller {self._name!r}; valid: {', '.join(self.controller_names)}")
        self.ctrl = None
        self.enabled = True
        self.online: bool | None = None  # online identification switched by the user (None: as the scene says)
        self.paused = False
        self.speed = 1.0
        self._chunks = 0
        self._arm_pending = False  # a controller switched on waits for the control-off samples to arm it
        self._rtf = 0.0
        self._capacity = 0.0
        self._published = 0.0
        self._spectra = None  # (freq, now dB, off dB, lines, attenuation) last computed, at _spectra_at
        self._spectra_at = 0.0
        self._queue: queue.Queue = queue.Queue()
        self._lock = threading.Lock()
        self._snap: Snapshot | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._build(self._name, {})
        self._publish()

    # ---- public --------------------------------------------------------------------------------------
    @property
    def has_stacks(self) -> bool:
        """Whether the scene has a piezo stack model (the view then shows a stack's loop and current)."""
        return self._stack is not None

    def command(self, name: str, value=None) -> None:
        """Queue a command (applied by the simulation thread before its next chunk; never blocks)."""
        self._queue.put((name, value))

    def snapshot(self) -> Snapshot | None:
        with self._lock:
            return self._snap

    def param_specs(self, name: str) -> list[dict]:
        """The GUI's parameter list for a controller: specs with the scene's values as defaults."""
        if name == "off":
            return []
        from ..control import CONTROLLERS

        current = self._scene_params(name)
        out = []
        for s in CONTROLLERS[name].Params.specs():
            s = dict(s)
            if s["name"] in current:
                s["value"] = current[s["name"]]
            else:
                s["value"] = s["default"]
            out.append(s)
        return out

    def start(self) -> LiveSim:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="mslms-sim", daemon=True)
            self._thread.start()
        return self

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    def step(self, publish: bool = True) -> Snapshot | None:
        """Apply the queued commands, run one chunk (unless paused) and publish (for tests and the thread).

        ``publish=False`` publishes only when a command was applied, the run is paused or
        ``PUBLISH_PERIOD_S`` has passed since the last snapshot: the thread runs 10 ms chunks, which a
        30 fps view does not need one snapshot each of.
        """
        commanded = self._apply_commands()
        if not self.paused:
            t0 = time.perf_counter()
            self._chunk()
            dt = time.perf_counter() - t0
            cap = self.chunk_ticks / self.control_hz / max(dt, 1e-9)
            self._capacity = cap if self._capacity == 0 else 0.9 * self._capacity + 0.1 * cap
        if publish or commanded or self.paused or time.perf_counter() - self._published >= PUBLISH_PERIOD_S:
            self._publish(spectra=publish or commanded)
        return self.snapshot()

    # ---- thread --------------------------------------------------------------------------------------
    @property
    def _ticks(self) -> int:
        return self.session.tick

    def _run(self) -> None:
        anchor_wall, anchor_sim, last_speed = time.perf_counter(), self._ticks, self.speed
        rtf_wall, rtf_ticks = anchor_wall, self._ticks
        while not self._stop.is_set():
            was_paused = self.paused
            try:
                self.step(publish=False)
            except Exception as exc:  # never let the thread die: report, control off, carry on
                self.ctrl, self.enabled = None, False
                self._switch()
                self.message = f"simulation error, control off: {exc!r}"
                traceback.print_exc()
                self._publish()
            now = time.perf_counter()
            if self.paused or was_paused or self.speed != last_speed or self._ticks < anchor_sim:
                anchor_wall, anchor_sim, last_speed = now, self._ticks, self.speed
                if self.paused:
                    self._stop.wait(0.02)
                    rtf_wall, rtf_ticks = time.perf_counter(), self._ticks
                    self._rtf = 0.0
                    continue
            # pace: simulated time since the anchor / speed = wall time since the anchor
            ahead = (self._ticks - anchor_sim) / self.control_hz / self.speed - (now - anchor_wall)
            if ahead > 0:
                self._stop.wait(min(ahead, 0.1))
            elif ahead < -0.5:  # cannot keep up: do not try to catch up later
                anchor_wall, anchor_sim = now, self._ticks
            now = time.perf_counter()
            if now - rtf_wall > 0.5:
                self._rtf = (self._ticks - rtf_ticks) / self.control_hz / (now - rtf_wall)
                rtf_wall, rtf_ticks = now, self._ticks

    # ---- commands ------------------------------------------------------------------------------------
    def _apply_commands(self) -> bool:
        """Apply every queued command; True when there was one."""
        applied = False
        while True:
            try:
                name, value = self._queue.get_nowait()
            except queue.Empty:
                return applied
            applied = True
            try:
                self._apply(name, value)
            except (ValueError, TypeError, SceneError) as exc:
                self.message = f"{name} = {value!r} rejected: {exc}"

    def _apply(self, name: str, value) -> None:
        if name == "controller":
            self._build(str(value), self.params.get(str(value), {}))
        elif name == "param":
            pname, pvalue = value
            trial = dict(self.params.get(self._name, {}), **{pname: pvalue})
            self._build(self._name, trial)
        elif name == "enabled":
            self.enabled = bool(value)
            if self.ctrl is not None and self.enabled:
                self.ctrl.reset()
            self._switch()
            self.message = f"control {'on' if self.enabled else 'off'}"
        elif name == "online":
            self.online = bool(value)
            if self.ctrl is not None and self.ctrl.online.on:
                self.ctrl.set_online_active(self.online)
                self.message = f"online path identification {'on' if self.online else 'paused'}"
            else:
                self.message = f"{self._name} uses no path model: nothing to identify online"
        elif name == "shaft_hz":
            self.gen.set_shaft_hz(float(value))
            self.message = f"shaft speed {float(value):g} Hz"
        elif name == "amplitude_scale":
            self.gen.set_amplitude_scale(float(value))
            self.message = f"mesh amplitude x{float(value):g}"
        elif name == "sidebands":
            self.gen.set_sidebands(bool(value))
            self.message = f"sidebands {'on' if value else 'off'}"
        elif name == "speed":
            v = float(value)
            if not v > 0:
                raise ValueError("speed must be > 0")
            self.speed = v
        elif name == "paused":
            self.paused = bool(value)
        elif name == "reset":
            self._reset()
        else:
            raise ValueError(f"unknown command {name!r}")

    def _scene_params(self, name: str) -> dict:
        sc = self.scene.with_controller(name) if name != self.scene.controller.name else self.scene
        return dict(sc.controller.params)

    def _build(self, name: str, params: dict) -> None:
        """Build controller ``name`` with ``params`` over the scene's; on failure keep the old one."""
        if name not in self.controller_names:
            raise ValueError(f"unknown controller {name!r}")
        if name == "off":
            self.ctrl, self._name = None, "off"
            self._switch()
            self.message = "controller off"
            return
        keep = name == self.scene.controller.name and not params
        tb = self.testbed if keep else self.testbed.with_controller(name, **params)
        # online identification is always built in the view (cleaned when the scene has it off) and paused
        # unless the scene or the user switched it on: the Control panel's switch then acts at once
        scene_on = self.scene.controller.online_path != "off"
        ctrl = tb.controller(self.plant.drive_limits, online_scheme=None if scene_on else "cleaned")
        if ctrl is not None and ctrl.online.on:
            ctrl.set_online_active(self.online if self.online is not None else scene_on)
        self.ctrl, self._name = ctrl, name
        self.params[name] = dict(params)
        self._switch()
        self.message = f"controller {name}" + (f" {params}" if params else "")

    def _switch(self) -> None:
        """The session drives the built controller from this tick while control is enabled (armed as a run
        arms it, see :meth:`_arm`), none otherwise."""
        if self.ctrl is not None and self.enabled:
            self.session.switch_on(self.ctrl)
            self._arm()
        else:
            self.session.switch_off()
            self._arm_pending = False

    def _arm(self) -> None:
        """Arm the controller switched on with the control-off error level, overall and per sensor, from the
        last ``SPECTRUM_N`` samples of the shadow (of the controlled plant without one); until there are that
        many, again after each chunk."""
        ref = self._err_off if self.shadow is not None else self._err
        self._arm_pending = self.session.ctrl is not None and ref.filled < SPECTRUM_N
        if self.session.ctrl is not None and not self._arm_pending:
            self.session.arm(ref.last(SPECTRUM_N))

    def _reset(self) -> None:
        self.session.reset()
        if self.ctrl is not None:
            self.ctrl.reset()
        for r in (self._err, self._err_off, self._theta, self._mon, self._mon_off, self._drv):
            r.clear()
        self._switch()
        self.message = "reset" + (" (the plant changes made stay made)" if self.session.made else "")

    # ---- simulation ----------------------------------------------------------------------------------
    def _note(self, line: str) -> None:
        """What the session did between two blocks (a plant change, an actuator isolated), for the status."""
        self.message = line

    @property
    def t_s(self) -> float:
        """Simulated seconds since the live run started (or was reset)."""
        return self._ticks / self.control_hz

    def _chunk(self) -> None:
        for block in self.session.advance(self.chunk_ticks):
            rec = block.record
            self._err.push(np.nan_to_num(rec.error))
            self._theta.push(at_ticks(block.mesh.shaft_angle_rad, self.session.divider)[:, None])
            self._mon.push(np.nan_to_num(rec.monitor))
            self._drv.push(rec.drive)
            if self._stack is not None:
                self._stack.push(rec.stack.reshape(rec.stack.shape[0], -1))
            if block.followers:
                off = block.followers[0]
                self._err_off.push(off.error)
                self._mon_off.push(off.monitor)
        d = self.plant.data
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            self.plant.set_state(self.plant.settled_state)
            self.loop.reset()
            self.enabled = False
            self._switch()
            self.message = "plant state became non-finite: state reset, control off"
        self._chunks += 1
        if self._arm_pending:
            self._arm()

    def _tendon_sites(self) -> list[tuple[int, ...]]:
        from .convert import tendon_specs

        return [t.site_ids for t in tendon_specs(self.model)]

    def _publish(self, spectra: bool = True) -> None:
        """A new snapshot; the spectra and attenuation recomputed when ``spectra`` or ``SPECTRUM_PERIOD_S``
        has passed since they were (else the last ones are reused)."""
        now = time.perf_counter()
        self._published = now
        d = self.plant.data
        fs = self.control_hz
        nrms = max(1, round(RMS_WINDOW_S * fs))

        def rms(ring, cols=None):
            cols = slice(None) if cols is None else cols
            k = ring.buf.shape[1] if cols == slice(None) else len(cols)
            return np.sqrt(np.mean(ring.last(nrms)[:, cols] ** 2, axis=0)) if ring.filled else np.zeros(k)

        lc = self.load_cells
        strut = rms(self._mon, lc) if lc else np.full(len(self.struts), np.nan)
        strut_off = rms(self._mon_off, lc) if lc and self.shadow is not None else np.full(len(self.struts), np.nan)
        foot = rms(self._err)
        foot_off = rms(self._err_off) if self.shadow is not None else np.full_like(foot, np.nan)
        ntr = max(2, round(TRACE_S * fs))
        tr = self._err.last(ntr)
        trace_t = (self._ticks - tr.shape[0] + np.arange(tr.shape[0])) / fs
        lines = [
            (ln.label, ln.freq_hz)
            for ln in self.gen.lines()
            if 0 < ln.freq_hz < fs / 2
            and (ln.kind == "harmonic" or not np.isfinite(ln.amplitude_n) or ln.amplitude_n > 0)
        ]
        acc = [(ln.label, ln.freq_hz) for ln in self.gen.accessory_lines() if 0 < ln.freq_hz < fs / 2]
        if len(lines) + len(acc) > 12:  # keep the mesh harmonics and the accessory lines, then the strongest
            strength = {ln.freq_hz: (ln.kind != "harmonic", -np.nan_to_num(ln.amplitude_n)) for ln in self.gen.lines()}
            lines = sorted(lines, key=lambda lf: strength[lf[1]])[: max(0, 12 - len(acc))]
        lines = sorted(lines + acc, key=lambda lf: lf[1])
        if spectra or self._spectra is None or now - self._spectra_at >= SPECTRUM_PERIOD_S or self._spectra[3] != lines:
            self._spectra_at = now
            if self._err.filled >= SPECTRUM_N:
                x, xo = self._err.last(SPECTRUM_N), self._err_off.last(SPECTRUM_N)
                f, now_db = spectrum_db(x, fs)
                off_db = spectrum_db(xo, fs)[1] if self.shadow is not None else np.full_like(now_db, np.nan)
                atten = self._attenuation(x, xo, self._theta.last(SPECTRUM_N)[:, 0], lines, fs)
            else:
                f = np.fft.rfftfreq(SPECTRUM_N, 1.0 / fs)
                now_db = off_db = np.full(f.shape, np.nan)
                atten = np.full(len(lines), np.nan)
            self._spectra = (f, now_db, off_db, lines, atten)
        f, now_db, off_db, _, atten = self._spectra
        div = None if self.ctrl is None else self.ctrl.divergence
        snap = Snapshot(
            t_s=self.t_s,
            xpos=d.xpos.copy(),
            xquat=d.xquat.copy(),
            tendon_points=[d.site_xpos[list(s)].copy() for s in self.tendon_sites],
            strut_rms=strut,
            strut_rms_off=strut_off,
            foot_rms=foot,
            foot_rms_off=foot_off,
            drive_rms=rms(self._drv),
            trace_t=trace_t,
            trace=tr.copy(),
            spec_f=f,
            spec_now_db=now_db,
            spec_off_db=off_db,
            lines=lines,
            atten_db=atten,
            rtf=self._rtf,
            capacity=self._capacity,
            controller=self._name,
            enabled=self.enabled,
            paused=self.paused,
            speed=self.speed,
            shaft_hz=self.gen.shaft_hz,
            amplitude_scale=self.gen.amplitude_scale,
            sidebands=self.gen.sidebands_enabled,
            divergence=None
            if div is None
            else f"{self._name} diverged at t = "
            f"{div.index / fs:.3f} s after (re)start: {div.reason}; drive zeroed (reset or change a parameter)",
            message=self.message,
            params=dict(self.params.get(self._name, {})),
            chunks=self._chunks,
            health=self._health_line(),
            stack=None
            if self._stack is None or not self._stack.filled
            else stack_view(
                self._stack.last(nrms),
                self.plant.n_act,
                max(2, round(fs / max(self.gen.shaft_hz, 1.0))),
                stack_limit_a(self.scene),
            ),
        )
        with self._lock:
            self._snap = snap

    def _health_line(self) -> str:
        """The faults active now (scene [faults]) and the sensors the controller has isolated, one line."""
        parts = []
        t = self.loop.ticks / self.control_hz  # the loop's tick count is the fault clock
        for f in self.scene.active_faults:
            if f.start_s <= t and (not f.end_s or t < f.end_s):
                parts.append(f"fault {f.name}: {f.channel} {f.kind}")
        health = self.ctrl.sensor_health() if self.ctrl is not None and hasattr(self.ctrl, "sensor_health") else []
        for name, h in zip(self.plant.error_names, health, strict=False):
            if h["isolated"]:
                parts.append(f"{name} isolated ({h['reason']})")
        stacks = self.ctrl.actuator_health() if self.ctrl is not None else []
        for name, h in zip(self.plant.actuator_names, stacks, strict=False):
            if h["isolated"]:
                parts.append(f"{name} isolated ({h['reason']})")
        st = self.ctrl.online_status() if self.ctrl is not None and self.ctrl.online.on else None
        if st is not None and st["active"]:
            parts.append(
                f"online path identification: noise {st['noise_v']:.3g} V, excess {st['excess']:.2g}"
                + (", least-squares refit running beside the loop" if st["refit_running"] else "")
                + (f", {st['refits']} refit{'s' if st['refits'] != 1 else ''}" if st["refits"] else "")
            )
        return "; ".join(parts)

    def _attenuation(self, x, xo, theta, lines, fs) -> np.ndarray:
        """Per line, the shadow's level over the controlled one (dB, power over the feet), both measured in
        the shaft-angle domain over the same window (a fixed-frequency line in its own angle)."""
        if not lines or self.shadow is None:
            return np.full(len(lines), np.nan)
        fixed = {ln.freq_hz for ln in self.gen.accessory_lines()}
        orders = [None if f in fixed else f / self.gen.shaft_hz for _, f in lines]
        freqs = [f for _, f in lines]
        try:
            a = window_line_amplitudes(x, theta, orders, freqs, fs)
            ao = window_line_amplitudes(xo, theta, orders, freqs, fs)
        except ValueError:  # under one revolution in the window (a very slow shaft): the single-bin DFT
            a, ao = tone_amplitudes(x, freqs, fs), tone_amplitudes(xo, freqs, fs)
        pa, po = np.sqrt(np.sum(a**2, axis=1)), np.sqrt(np.sum(ao**2, axis=1))
        return 20.0 * np.log10(np.maximum(po, 1e-30) / np.maximum(pa, 1e-30))

    @staticmethod
    def _registry() -> list[str]:
        from ..control import CONTROLLERS

        return list(CONTROLLERS)
