"""The viewer: a viser server drawing a live simulation (or a replay), with its GUI.

``mslms view SCENE [--controller NAME] [--host 127.0.0.1] [--port 8080] [--replay DIR]``.

* The scene is built once from the compiled model (every geom as a mesh, tendons as unit cylinders
  placed between their end sites); a drawing thread at ``fps`` reads the latest snapshot of the
  source (:class:`~mslms.viz.live.LiveSim` or :class:`~mslms.viz.replay.ReplaySource`) and updates the
  poses, strut colours, labels and accelerometer arrows inside ``server.atomic()``; the plots are
  refreshed at a few Hz.  GUI callbacks only queue commands for the simulation thread: they never block.
* Safety: binds 127.0.0.1 unless told otherwise (another host prints a warning).  viser would silently
  move to the next port when the requested one is busy; here a busy port is a :class:`PortInUseError`
  (checked before starting viser, and ``server.get_port()`` is verified after); ``port=0`` picks any
  free port.
"""

from __future__ import annotations

import errno
import socket
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

from . import convert as cv

LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")


class PortInUseError(RuntimeError):
    """The requested port is taken."""


def check_port(host: str, port: int) -> int:
    """The port to give viser: ``port`` if free on ``host`` (else :class:`PortInUseError`), a free one for 0."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # what the server itself does
        try:
            s.bind((host, int(port)))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise PortInUseError(f"port {port} on {host} is already in use; stop the other server, choose "
                                     "another with --port, or use --port 0 for any free port") from None
            raise PortInUseError(f"cannot bind {host}:{port}: {exc.strerror or exc}") from None
        return int(s.getsockname()[1])


@dataclass
class _Plots:
    trace: object
    spectrum: object
    atten: object


class Viewer:
    """Scene nodes, GUI and drawing loop of one viser server over one source."""

    def __init__(self, server, source, fps: float = 30.0):
        self.server = server
        self.source = source
        self.model = source.model
        self.fps = float(fps)
        self.exaggeration = 1e4
        self.arrow_scale_m = 2.0  # arrow length (m) per m/s^2 of foot-acceleration RMS
        self.frames = 0
        self.frame_ms = 0.0
        self._stop = threading.Event()
        self._last_snap = None
        self._last_exag = None
        self._last_plot = 0.0
        self._param_handles: list = []
        self._colour_max = 1.0
        self._paused = bool(source.paused)
        self._build_scene()
        self._build_gui()
        self._thread = threading.Thread(target=self._draw_loop, name="mslms-draw", daemon=True)

    # ---- scene -------------------------------------------------------------------------------------------
    def _build_scene(self) -> None:
        sc, m = self.server.scene, self.model
        sc.set_up_direction("+z")
        try:
            self.server.initial_camera.position = (2.2, -2.2, 1.6)
            self.server.initial_camera.look_at = (0.0, 0.0, 0.45)
        except AttributeError:  # pragma: no cover - older viser
            pass
        sc.add_grid("/grid", width=4.0, height=4.0, position=(0.0, 0.0, -0.06), cell_size=0.1)
        self.geoms = cv.geom_specs(m)
        # one frame per body carrying geoms; the geoms sit in it at their (fixed) local pose
        self.bodies = sorted({g.body for g in self.geoms})
        self.body_handles = {}
        x0, q0 = self.source.settled_xpos, self.source.settled_xquat
        for b in self.bodies:
            bname = m.body(b).name or f"body{b}"
            self.body_handles[b] = sc.add_frame(f"/bodies/{bname}", show_axes=False, position=x0[b], wxyz=q0[b])
        self.geom_handles = {}
        for g in self.geoms:
            v, f = cv.geom_mesh(g, m)
            alpha = g.rgba[3]
            bname = m.body(g.body).name or f"body{g.body}"
            self.geom_handles[g.name] = sc.add_mesh_simple(
                f"/bodies/{bname}/{g.name}", v, f, color=cv.rgb255(g.rgba), opacity=None if alpha >= 1 else alpha,
                position=g.pos, wxyz=g.quat, flat_shading=g.kind == "box")
        self.tendons = cv.tendon_specs(m)
        strut_ids = set(self.source.struts)
        self.strut_index = {t.id: self.source.struts.index(t.id) for t in self.tendons if t.id in strut_ids}
        uv, uf = cv.unit_cylinder_mesh()
        self.tendon_handles: dict[str, list] = {}
        self._first_seg: dict[str, int] = {}
        k = 0
        for t in self.tendons:
            self._first_seg[t.name] = k
            k += len(t.site_ids) - 1
        self.label_handles: dict[str, object] = {}
        for t in self.tendons:
            pts = cv.tendon_endpoints(m, t, self.source.settled_xpos, self.source.settled_xquat)
            hs = []
            for j in range(len(pts) - 1):
                c, q, length = cv.cylinder_between(pts[j], pts[j + 1])
                hs.append(sc.add_mesh_simple(f"/tendons/{t.name}/{j}", uv, uf, color=cv.rgb255(t.rgba),
                                             position=c, wxyz=q, scale=(t.radius, t.radius, length)))
            self.tendon_handles[t.name] = hs
            if t.id in self.strut_index:
                mid = 0.5 * (pts[0] + pts[-1])
                self.label_handles[t.name] = sc.add_label(f"/labels/{t.name}", t.name,
                                                          position=mid + np.array([0.0, 0.0, 0.04]),
                                                          font_screen_scale=0.8)
        self.foot_sites = []
        for spec in self.source.plant.error_names:
            try:
                self.foot_sites.append(cv.sensor_site(m, spec))
            except ValueError:
                self.foot_sites = []
                break
        self.arrows = None
        if self.foot_sites:
            pts = cv.arrow_points(m, self.foot_sites, np.zeros(len(self.foot_sites)), self.arrow_scale_m,
                                  self.source.settled_xpos, self.source.settled_xquat, min_length_m=1e-3)
            self.arrows = sc.add_arrows("/foot_acc", pts.astype(np.float32), (230, 60, 200), shaft_radius=0.028,
                                        head_radius=0.05, head_length=0.05)  # wider than the strut it runs along

    # ---- GUI ---------------------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui, src = self.server.gui, self.source
        live = src.kind == "live"
        self.status = gui.add_markdown("**mslms viewer** starting")
        self.warning = gui.add_markdown("", visible=False)
        with gui.add_folder("Run"):
            self.play = gui.add_button("Pause" if not src.paused else "Play")
            self.play.on_click(lambda _: self._toggle_play())
            self.reset = gui.add_button("Reset")
            self.reset.on_click(lambda _: src.command("reset"))
            self.speed = gui.add_slider("sim speed (x real time)", 0.05, 2.0, 0.05, 1.0)
            self.speed.on_update(lambda _: src.command("speed", self.speed.value))
            self.time = None
            if not live:
                self.time = gui.add_slider("time (s)", 0.0, max(src.duration_s, 1e-3), 1.0 / src.control_hz * 10, 0.0)
                self.time.on_update(self._on_time)
        with gui.add_folder("View"):
            self.exag = gui.add_slider("exaggeration log10(x)", 0.0, 5.0, 0.1, 4.0)
            self.exag.on_update(lambda _: setattr(self, "exaggeration", 10.0 ** self.exag.value))
            self.arrow_gain = gui.add_slider("arrow m per m/s^2", 0.0, 5.0, 0.05, self.arrow_scale_m)
            self.arrow_gain.on_update(lambda _: setattr(self, "arrow_scale_m", float(self.arrow_gain.value)))
            self.legend = gui.add_html(cv.legend_html(0.0, 1.0, "strut force RMS (N)"))
        with gui.add_folder("Control"):
            options = list(src.controller_names)
            snap = src.snapshot()
            initial = snap.controller if snap is not None and snap.controller in options else options[0]
            self.controller = gui.add_dropdown("controller", options, initial_value=initial, disabled=not live)
            self.controller.on_update(self._on_controller)
            self.enabled = gui.add_checkbox("control on", True, disabled=not live)
            self.enabled.on_update(lambda _: src.command("enabled", self.enabled.value))
            self.params_folder = gui.add_folder("parameters")
        with gui.add_folder("Excitation"):
            x = src.scene.excitation
            self.shaft = gui.add_slider("shaft speed (Hz)", round(0.5 * x.shaft_hz, 1), round(1.5 * x.shaft_hz, 1),
                                        0.1, x.shaft_hz, disabled=not live)
            self.shaft.on_update(lambda _: src.command("shaft_hz", self.shaft.value))
            self.amp = gui.add_slider("mesh amplitude scale", 0.0, 3.0, 0.05, 1.0, disabled=not live)
            self.amp.on_update(lambda _: src.command("amplitude_scale", self.amp.value))
            self.sidebands = gui.add_checkbox("sidebands", True, disabled=not live)
            self.sidebands.on_update(lambda _: src.command("sidebands", self.sidebands.value))
        with gui.add_folder("Plots"):
            self.plots = self._make_plots()
        self._fill_params(initial)

    def _make_plots(self) -> _Plots:
        import viser.uplot as up

        gui, L = self.server.gui, self.source.plant.n_err
        colours = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"]
        t = np.linspace(0, 0.05, 50)
        trace = gui.add_uplot(
            (t, *[np.zeros_like(t) for _ in range(L)]),
            (up.Series(label="t (s)"), *[up.Series(label=self.source.plant.error_names[i],
                                                   stroke=colours[i % len(colours)], width=1) for i in range(L)]),
            title="foot acceleration (m/s^2)", aspect=1.6, scales={"x": up.Scale(time=False)})
        f = np.linspace(0, 5000, 64)
        spectrum = gui.add_uplot(
            (f, np.zeros_like(f), np.zeros_like(f), np.zeros_like(f)),
            (up.Series(label="f (Hz)"), up.Series(label="now (dB)", stroke="#1f77b4", width=1),
             up.Series(label="off (dB)", stroke="#999999", width=1),
             up.Series(label="excitation lines", stroke="#d62728", width=1)),
            title="spectrum, power sum of error sensors", aspect=1.6, scales={"x": up.Scale(time=False)})
        atten = gui.add_html("<i>per-tone attenuation: waiting</i>")
        return _Plots(trace, spectrum, atten)

    def _fill_params(self, name: str) -> None:
        for h in self._param_handles:
            h.remove()
        self._param_handles = []
        live = self.source.kind == "live"
        with self.params_folder:
            for s in self.source.param_specs(name):
                h = self._param_widget(s, live)
                if h is not None:
                    self._param_handles.append(h)

    def _param_widget(self, s: dict, live: bool):
        gui, pname, value = self.server.gui, s["name"], s.get("value", s["default"])
        hint = (s.get("doc") or "") + (f" [{s['unit']}]" if s.get("unit") else "")
        if isinstance(s["default"], bool):
            h = gui.add_checkbox(pname, bool(value), hint=hint or None, disabled=not live)
        elif isinstance(s["default"], str) and s.get("choices"):
            h = gui.add_dropdown(pname, tuple(s["choices"]), initial_value=str(value), hint=hint or None,
                                 disabled=not live)
        elif isinstance(s["default"], int):
            low = s.get("low") if s.get("low") is not None else 1
            high = s.get("high") if s.get("high") is not None else 10**6
            h = gui.add_number(pname, int(value), min=int(low), max=int(high), step=1, hint=hint or None,
                               disabled=not live)
        elif isinstance(s["default"], float):
            low, high = s.get("low"), s.get("high")
            h = gui.add_number(pname, float(value), min=None if low is None else float(low),
                               max=None if high is None else float(high), step=float(_step(value)),
                               hint=hint or None, disabled=not live)
        else:
            return None
        h.on_update(lambda _, h=h, p=pname: self.source.command("param", (p, h.value)))
        return h

    def _on_controller(self, _) -> None:
        name = self.controller.value
        self.source.command("controller", name)
        self._fill_params(name)

    def _on_time(self, _) -> None:
        # callbacks run later in a thread pool: ignore the echo of the value the drawing loop set
        if abs(float(self.time.value) - self._time_echo) < 1e-9:
            return
        self.source.command("time", self.time.value)

    _time_echo = -1.0

    def _toggle_play(self) -> None:
        self._paused = not self._paused
        self.source.command("paused", self._paused)
        self.play.label = "Play" if self._paused else "Pause"

    # ---- drawing -----------------------------------------------------------------------------------------
    def start(self) -> Viewer:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)

    def _draw_loop(self) -> None:
        period = 1.0 / self.fps
        while not self._stop.is_set():
            t0 = time.perf_counter()
            try:
                self.draw()
            except Exception as exc:  # the server stays up; show what went wrong
                try:
                    self.warning.content = f"**drawing error:** {exc!r}"
                    self.warning.visible = True
                except Exception:
                    pass
            dt = time.perf_counter() - t0
            self._stop.wait(max(0.0, period - dt))

    def poses(self, snap, factor: float):
        """Exaggerated body poses (xpos, xquat) and the tendon segments (centres, wxyz, lengths)."""
        src, m = self.source, self.model
        xpos, xquat = cv.exaggerate_poses(snap.xpos, snap.xquat, src.settled_xpos, src.settled_xquat, factor)
        a, b = cv.tendon_segments(m, self.tendons, xpos, xquat)
        return xpos, xquat, cv.cylinders_between(a, b)

    def draw(self) -> None:
        """One frame: poses/colours/arrows when the snapshot or the exaggeration changed; labels, plots and
        status at 5 Hz."""
        snap = self.source.snapshot()
        if snap is None:
            return
        t0 = time.perf_counter()
        factor = self.exaggeration
        panels = t0 - self._last_plot > 0.2
        if snap is not self._last_snap or factor != self._last_exag:
            xpos, xquat, (cen, wxyz, length) = self.poses(snap, factor)
            rms = np.asarray(snap.strut_rms, float)
            ref = np.nanmax(np.concatenate([rms, np.asarray(snap.strut_rms_off, float)])) if rms.size else 1.0
            target = cv.nice_ceiling(ref if np.isfinite(ref) else 1.0)
            if target > self._colour_max or target < 0.3 * self._colour_max:
                self._colour_max = target
            colours = cv.colormap(rms, 0.0, self._colour_max)
            arrows = None
            if self.arrows is not None:
                arrows = cv.arrow_points(self.model, self.foot_sites, snap.foot_rms, self.arrow_scale_m, xpos, xquat,
                                         min_length_m=1e-3).astype(np.float32)
            with self.server.atomic():
                for b, h in self.body_handles.items():
                    h.position, h.wxyz = xpos[b], xquat[b]
                k = 0
                for t in self.tendons:
                    i = self.strut_index.get(t.id)
                    for h in self.tendon_handles[t.name]:
                        h.position, h.wxyz, h.scale = cen[k], wxyz[k], (t.radius, t.radius, float(length[k]))
                        if i is not None and i < len(colours):
                            col = tuple(int(x) for x in colours[i])
                            if col != tuple(h.color):
                                h.color = col
                        if panels and i is not None and t.name in self.label_handles and k == self._first_seg[t.name]:
                            lab = self.label_handles[t.name]
                            lab.position = cen[k] + np.array([0.0, 0.0, 0.04])
                            v = rms[i] if i < rms.size else float("nan")
                            lab.text = f"{t.name}: {v:.0f} N"
                        k += 1
                if arrows is not None:
                    self.arrows.points = arrows
            self._last_snap, self._last_exag = snap, factor
        if panels:
            self._last_plot = t0
            self._update_panels(snap)
        self.frames += 1
        ms = 1e3 * (time.perf_counter() - t0)
        self.frame_ms = ms if self.frames == 1 else 0.9 * self.frame_ms + 0.1 * ms

    def _update_panels(self, snap) -> None:
        src = self.source
        names = {t.name: float(snap.strut_rms[i]) for t in self.tendons
                 if (i := self.strut_index.get(t.id)) is not None and i < len(snap.strut_rms)}
        self.legend.content = cv.legend_html(0.0, self._colour_max, "strut force RMS (N), sliding 50 ms", names)
        # trace
        if snap.trace.shape[0] >= 2:
            step = max(1, snap.trace.shape[0] // 250)
            tt = np.asarray(snap.trace_t[::step], float)
            cols = [np.asarray(snap.trace[::step, i], float) for i in range(snap.trace.shape[1])]
            self.plots.trace.data = (tt, *cols)
        # spectrum (bins up to the top line + 20 %, at most the Nyquist rate)
        f = np.asarray(snap.spec_f, float)
        if f.size and np.isfinite(snap.spec_now_db).any():
            fmax = min(f[-1], 1.2 * max([lf for _, lf in snap.lines], default=f[-1]))
            keep = f <= fmax
            now_db, off_db = np.asarray(snap.spec_now_db)[keep], np.asarray(snap.spec_off_db)[keep]
            fk = f[keep]
            step = max(1, fk.size // 600)
            fk, now_db, off_db = fk[::step], _peak_decimate(now_db, step), _peak_decimate(off_db, step)
            # uPlot gets no NaN (it would blank the plot): missing values sit at the floor; the excitation
            # lines are a comb from the floor to 3 dB above the top
            both = np.concatenate([now_db, off_db])
            both = both[np.isfinite(both)]
            floor, top = (float(both.min()), float(both.max())) if both.size else (0.0, 1.0)
            floor = max(floor, top - 90.0)  # a 90 dB range: window side lobes of a noise-free record go far lower
            now_db, off_db = np.maximum(now_db, floor), np.maximum(off_db, floor)
            now_db = np.where(np.isfinite(now_db), now_db, floor)
            off_db = np.where(np.isfinite(off_db), off_db, floor)
            marks = np.full(fk.shape, floor)
            for _, lf in snap.lines:
                marks[int(np.argmin(np.abs(fk - lf)))] = top + 3.0
            self.plots.spectrum.data = (fk, now_db, off_db, marks)
        self.plots.atten.content = _atten_html(snap.lines, snap.atten_db)
        # status
        mode = "replay" if src.kind == "replay" else "live"
        ctrl = f"{snap.controller} ({'on' if snap.enabled else 'off'})"
        s = (f"**{mode}** t = {snap.t_s:.2f} s | controller {ctrl} | real-time factor {snap.rtf:.2f}"
             + (f" (max {snap.capacity:.2f})" if np.isfinite(snap.capacity) and snap.capacity > 0 else "")
             + f" | frame {self.frame_ms:.1f} ms"
             + f"  \nshaft {snap.shaft_hz:.1f} Hz, amplitude x{snap.amplitude_scale:g}"
             + ("" if snap.sidebands else ", no sidebands") + ("  \n" + snap.message if snap.message else ""))
        if s != self.status.content:
            self.status.content = s
        warn = f"**⚠ divergence:** {snap.divergence}" if snap.divergence else ""
        if warn != self.warning.content:
            self.warning.content = warn
            self.warning.visible = bool(warn)
        if self.time is not None:
            self._time_echo = float(round(snap.t_s, 3))
            self.time.value = self._time_echo


def _step(v) -> float:
    v = abs(float(v))
    if not v > 0:
        return 0.001
    return 10.0 ** (np.floor(np.log10(v)) - 2)


def _peak_decimate(x: np.ndarray, step: int) -> np.ndarray:
    if step <= 1:
        return np.asarray(x, float)
    n = (x.size // step) * step
    out = np.asarray(x[:n], float).reshape(-1, step).max(axis=1)
    return np.concatenate([out, [np.max(x[n:])]]) if n < x.size else out


def _atten_html(lines, atten) -> str:
    if not lines:
        return "<i>no tone lines</i>"
    rows = []
    for (label, f), a in zip(lines, atten, strict=False):
        if not np.isfinite(a):
            bar, txt = "", "…"
        else:
            w = min(100.0, abs(a) * 2.0)  # 50 dB = full width
            col = "#2ca02c" if a >= 0 else "#d62728"
            bar = f'<div style="width:{w:.0f}%;height:9px;background:{col}"></div>'
            txt = f"{a:+.1f} dB"
        rows.append(f'<tr><td style="font-size:0.75em;white-space:nowrap">{label} {f:.0f} Hz</td>'
                    f'<td style="width:55%">{bar}</td><td style="font-size:0.75em">{txt}</td></tr>')
    return ('<div style="font-size:0.85em">per-tone attenuation vs control off (foot sensors)</div>'
            f'<table style="width:100%">{"".join(rows)}</table>')


# ---- starting and stopping -----------------------------------------------------------------------------


class ViewHandle:
    """A running viewer: ``url``, ``port``, ``server``, ``source``, ``viewer``; ``stop()`` frees the port."""

    def __init__(self, server, source, viewer, host: str, port: int):
        self.server, self.source, self.viewer = server, source, viewer
        self.host, self.port = host, port
        shown = f"[{host}]" if ":" in host else host
        self.url = f"http://{shown}:{port}"
        self._stopped = False

    def stop(self) -> None:
        if self._stopped:
            return
        self._stopped = True
        self.viewer.stop()
        self.source.stop()
        self.server.stop()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def start_view(scene_path=None, controller: str | None = None, host: str = "127.0.0.1", port: int = 8080,
               replay=None, overrides=(), *, scene=None, identification=None, fps: float = 30.0,
               verbose: bool = False, chunk_s: float = 0.01) -> ViewHandle:
    """Start the viewer (returns at once; the simulation and drawing run in threads)."""
    import viser

    from .live import LiveSim
    from .replay import ReplaySource

    want = check_port(host, port)  # before the (seconds-long) identification
    if replay is not None:
        source = ReplaySource(replay)
    else:
        if scene is None:
            from ..testbed.scene import load_scene

            scene = load_scene(scene_path, list(overrides))
        source = LiveSim(scene, controller=controller, identification=identification, chunk_s=chunk_s)
    if port != 0:
        check_port(host, want)  # still free after the identification
    try:
        server = viser.ViserServer(host=host, port=want, verbose=verbose)
    except OSError as exc:
        source.stop()
        raise PortInUseError(f"cannot start the server on {host}:{want}: {exc}") from None
    got = server.get_port()
    if got != want:
        server.stop()
        source.stop()
        raise PortInUseError(f"port {want} on {host} was taken while starting (the server moved to {got}); "
                             "choose another with --port, or use --port 0")
    try:
        viewer = Viewer(server, source, fps=fps)
    except Exception:
        server.stop()
        source.stop()
        raise
    source.start()
    viewer.start()
    return ViewHandle(server, source, viewer, host, got)


def run_view(scene_path, controller: str | None = None, host: str = "127.0.0.1", port: int = 8080,
             replay=None, overrides=()) -> int:
    """Serve until Ctrl-C; prints the URL really bound.  Returns 0 (130 when interrupted while starting)."""
    if host not in LOCAL_HOSTS:
        print(f"warning: binding {host}: the viewer (and control of the simulation) is reachable from the "
              "network", file=sys.stderr)
    if replay is None:
        print("identifying the control path (a few seconds) ...", flush=True)
    try:
        handle = start_view(scene_path, controller=controller, host=host, port=port, replay=replay,
                            overrides=overrides)
    except KeyboardInterrupt:
        print("\ninterrupted while starting", file=sys.stderr)
        return 130
    print(f"mslms viewer at {handle.url}  (Ctrl-C to stop)", flush=True)
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        print("\nstopping ...", flush=True)
    finally:
        handle.stop()
    return 0
