"""Play back a saved ``mslms run`` result in the viewer (no simulation).

A :class:`mslms.testbed.results.SimResult` holds the error, drive and monitor channels at the control rate but no
body poses.  Choice made here: the bodies stay at the settled pose of the result's model (settled with the
scene's ``settle_s``); what moves is everything recorded: strut colours and numbers from the load-cell
monitor channels (sliding RMS), foot-accelerometer arrows from the error channels, the error trace, its
spectrum against the control-off window of the same run (the first ``n_off`` samples), per-tone
attenuation, and the drive.  :class:`ReplaySource` offers the same ``snapshot()`` / ``command()``
interface as :class:`mslms.viz.live.LiveSim`; commands: ``time`` (seek, s), ``paused``, ``speed``,
``reset`` (back to t = 0).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np

from ..testbed.order_track import shaft_angle, window_line_amplitudes
from ..testbed.results import SimResult
from .live import (
    RMS_WINDOW_S,
    SPECTRUM_N,
    TRACE_S,
    Snapshot,
    load_cell_channels,
    spectrum_db,
    stack_limit_a,
    stack_view,
    strut_tendons,
)


class ReplaySource:
    """A saved run as a time-indexed sequence of snapshots."""

    kind = "replay"

    def __init__(self, path: str | Path):
        from ..testbed.testbed import Testbed
        from .convert import tendon_specs

        self.path = Path(path)
        self.result = r = SimResult.load(path)
        self.scene = r.scene
        self.plant = Testbed(self.scene).plant()
        self.model = self.plant.model
        self.settled_xpos = self.plant.data.xpos.copy()
        self.settled_xquat = self.plant.data.xquat.copy()
        self._points = [self.plant.data.site_xpos[list(t.site_ids)].copy() for t in tendon_specs(self.model)]
        self.control_hz = float(r.control_hz)
        self.struts = strut_tendons(self.model, r.actuator_names)
        self.load_cells = load_cell_channels(r.monitor_names, len(self.struts))
        self.controller_names = [r.controller]
        self.duration_s = r.duration_s
        self.paused = False
        self.speed = 1.0
        self._lock = threading.Lock()
        self._anchor_wall = time.perf_counter()
        self._anchor_t = 0.0
        self._cache: tuple[int, Snapshot] | None = None
        fs = self.control_hz
        lines = [(str(lab), float(f)) for lab, f in r.lines if 0 < float(f) < fs / 2]
        f0 = self.scene.excitation.shaft_hz
        acc = [(f"acc{j + 1}", float(f)) for j, f in enumerate(self.scene.excitation.accessory_hz) if f < fs / 2]
        keep = sorted(lines[: max(0, 12 - len(acc))] + acc, key=lambda lf: lf[1])
        self.lines = keep
        self._orders = [None if lab.startswith("acc") else f / f0 for lab, f in keep]
        self._theta = shaft_angle(r)  # the attenuation plot's order domain
        n_off = r.n_off
        self._off = r.error[max(0, n_off - SPECTRUM_N) : n_off]
        rd = max(1, r.record_divider)
        nrms = max(1, round(RMS_WINDOW_S * fs))
        mo = r.monitor[max(0, (n_off - nrms) // rd) : max(1, n_off // rd)]
        self._strut_off = (
            np.sqrt(np.mean(mo[:, self.load_cells] ** 2, axis=0))
            if self.load_cells and mo.size
            else np.full(len(self.struts), np.nan)
        )
        eo = r.error[max(0, n_off - nrms) : max(1, n_off)]
        self._foot_off = np.sqrt(np.mean(eo**2, axis=0))
        self._spec_off = spectrum_db(self._off, fs)[1] if self._off.shape[0] >= 16 else None
        self._amp_off = self._amps(self._off, max(0, n_off))

    # ---- the source interface ------------------------------------------------------------------------
    def command(self, name: str, value=None) -> None:
        with self._lock:
            t = self._time()
            if name == "time":
                self._anchor_t = float(np.clip(float(value), 0.0, self.duration_s))
            elif name == "paused":
                self.paused = bool(value)
                self._anchor_t = t
            elif name == "speed":
                if not float(value) > 0:
                    return
                self.speed = float(value)
                self._anchor_t = t
            elif name == "reset":
                self._anchor_t = 0.0
            else:  # controller/excitation commands do not apply to a recording
                return
            self._anchor_wall = time.perf_counter()

    def param_specs(self, name: str) -> list[dict]:
        return []

    def start(self) -> ReplaySource:
        return self

    def stop(self, timeout: float = 0.0) -> None:
        pass

    def _time(self) -> float:
        if self.paused:
            return self._anchor_t
        t = self._anchor_t + self.speed * (time.perf_counter() - self._anchor_wall)
        if t >= self.duration_s:  # loop
            t = t % self.duration_s if self.duration_s > 0 else 0.0
            self._anchor_t, self._anchor_wall = t, time.perf_counter()
        return t

    def current_time(self) -> float:
        with self._lock:
            return self._time()

    def snapshot(self) -> Snapshot:
        with self._lock:
            t = self._time()
        k = int(np.clip(round(t * self.control_hz), 1, self.result.n_samples))
        if self._cache is not None and self._cache[0] == k:
            return self._cache[1]
        snap = self.snapshot_at(k)
        self._cache = (k, snap)
        return snap

    # ---- one instant ---------------------------------------------------------------------------------
    def _amps(self, x: np.ndarray, stop: int) -> np.ndarray | None:
        """Per line, the power over the feet of its amplitude in the window ``x`` ending at sample ``stop``,
        in the shaft-angle domain; None before a window holds one revolution."""
        if not self.lines or x.shape[0] < 16:
            return None
        freqs = [f for _, f in self.lines]
        try:
            a = window_line_amplitudes(x, self._theta[stop - x.shape[0] : stop], self._orders, freqs, self.control_hz)
        except ValueError:
            return None
        return np.sqrt(np.sum(a**2, axis=1))

    def snapshot_at(self, k: int) -> Snapshot:
        """The snapshot after control sample ``k`` (1..n)."""
        r, fs = self.result, self.control_hz
        nrms = max(1, round(RMS_WINDOW_S * fs))
        e = r.error[max(0, k - nrms) : k]
        foot = np.sqrt(np.mean(e**2, axis=0))
        rd = max(1, r.record_divider)
        m = r.monitor[max(0, (k - nrms) // rd) : max(1, k // rd)]
        strut = (
            np.sqrt(np.mean(m[:, self.load_cells] ** 2, axis=0))
            if self.load_cells and m.size
            else np.full(len(self.struts), np.nan)
        )
        dr = r.drive[max(0, k - nrms) : k]
        ntr = max(2, round(TRACE_S * fs))
        tr = r.error[max(0, k - ntr) : k]
        trace_t = (k - tr.shape[0] + np.arange(tr.shape[0])) / fs
        x = r.error[max(0, k - SPECTRUM_N) : k]
        if x.shape[0] >= SPECTRUM_N and self._spec_off is not None and self._off.shape[0] == SPECTRUM_N:
            f, now_db = spectrum_db(x, fs)
            off_db = self._spec_off
        else:
            f = np.fft.rfftfreq(SPECTRUM_N, 1.0 / fs)
            now_db = spectrum_db(x, fs)[1] if x.shape[0] == SPECTRUM_N else np.full(f.shape, np.nan)
            off_db = np.full(f.shape, np.nan)
        a = self._amps(x, k)
        atten = (
            20 * np.log10(np.maximum(self._amp_off, 1e-30) / np.maximum(a, 1e-30))
            if a is not None and self._amp_off is not None
            else np.full(len(self.lines), np.nan)
        )
        on = k > r.n_off
        div = None
        if r.divergence_index is not None and k >= r.divergence_index:
            div = f"{r.controller} diverged at t = {r.divergence_index / fs:.3f} s: {r.divergence_reason}"
        return Snapshot(
            t_s=k / fs,
            xpos=self.settled_xpos,
            xquat=self.settled_xquat,
            tendon_points=self._points,
            strut_rms=strut,
            strut_rms_off=self._strut_off,
            foot_rms=foot,
            foot_rms_off=self._foot_off,
            drive_rms=np.sqrt(np.mean(dr**2, axis=0)),
            trace_t=trace_t,
            trace=tr,
            spec_f=f,
            spec_now_db=now_db,
            spec_off_db=off_db,
            lines=self.lines,
            atten_db=atten,
            rtf=self.speed if not self.paused else 0.0,
            capacity=float("inf"),
            controller=r.controller,
            enabled=on,
            paused=self.paused,
            speed=self.speed,
            shaft_hz=float(r.shaft_hz[min(k, len(r.shaft_hz)) - 1]) if len(r.shaft_hz) else float("nan"),
            amplitude_scale=1.0,
            sidebands=True,
            divergence=div,
            message=f"replay of {self.path} ({'control on' if on else 'control-off baseline window'})",
            stack=self._stack_at(k, nrms),
        )

    @property
    def has_stacks(self) -> bool:
        """Whether the run recorded its piezo stacks (the view then shows a stack's loop and current)."""
        return self.result.stack.shape[0] > 0

    def _stack_at(self, k: int, nrms: int):
        """The piezo stacks' view after control sample ``k`` (None without a stack record)."""
        r = self.result
        if r.stack.shape[0] == 0 or k < 1:
            return None
        shaft = float(r.shaft_hz[min(k, len(r.shaft_hz)) - 1]) if len(r.shaft_hz) else 30.0
        rows = np.asarray(r.stack[max(0, k - nrms) : k])
        return stack_view(
            rows, len(r.actuator_names), max(2, round(self.control_hz / max(shaft, 1.0))), stack_limit_a(r.scene)
        )
