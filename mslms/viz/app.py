"""The viewer: a viser server drawing a live simulation (or a replay), with its GUI; starting and stopping it.

``mslms view SCENE [--controller NAME] [--host 127.0.0.1] [--port 8080] [--replay DIR]``.

* :class:`Viewer` composes the scene nodes (:mod:`.scene_nodes`: built once from the compiled model, every
  geom as a mesh, tendons as unit cylinders placed between their end sites) and the GUI panel
  (:mod:`.panel`, with the numbers from :mod:`.panel_data`).  Its drawing thread at ``fps`` reads the latest
  snapshot of the source (:class:`~mslms.viz.live.LiveSim` or :class:`~mslms.viz.replay.ReplaySource`) and
  updates the poses, strut colours, labels and accelerometer arrows inside ``server.atomic()``; the plots are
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

from .panel import Panel, ViewSettings
from .scene_nodes import SceneNodes

LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
PANEL_PERIOD_S = 0.2  # labels, plots and status change every frame, but a browser needs them only a few times a second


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
                raise PortInUseError(
                    f"port {port} on {host} is already in use; stop the other server, choose "
                    "another with --port, or use --port 0 for any free port"
                ) from None
            raise PortInUseError(f"cannot bind {host}:{port}: {exc.strerror or exc}") from None
        return int(s.getsockname()[1])


class Viewer:
    """One viser server drawing one source: the composition of its scene nodes and GUI panel, and the drawing loop.

    Parameters
    ----------
    server : viser.ViserServer
        The running server.
    source : LiveSim or ReplaySource
        What is drawn; its snapshots are read, never waited for.
    fps : float
        Drawing rate of :meth:`start`'s thread (Hz).

    Attributes
    ----------
    nodes : SceneNodes
        The model's scene nodes.
    panel : Panel
        The GUI controls, plots and status.
    settings : ViewSettings
        Exaggeration and arrow scale, shared with the panel's View controls.
    frames : int
        Frames drawn so far.
    frame_ms : float
        Smoothed drawing time per frame (ms).
    """

    def __init__(self, server, source, fps: float = 30.0):
        self.server = server
        self.source = source
        self.model = source.model
        self.fps = float(fps)
        self.settings = ViewSettings()
        self.frames = 0
        self.frame_ms = 0.0
        self._stop = threading.Event()
        self._last_snap = None
        self._last_exag = None
        self._last_panels = 0.0
        self.nodes = SceneNodes(server, source, arrow_scale_m=self.settings.arrow_scale_m)
        self.panel = Panel(server, source, self.settings)
        self._thread = threading.Thread(target=self._draw_loop, name="mslms-draw", daemon=True)

    # ---- view settings and the panel's controls (kept here for callers of the single-class viewer) --------
    @property
    def exaggeration(self) -> float:
        """Factor on the displacement from the settled pose."""
        return self.settings.exaggeration

    @exaggeration.setter
    def exaggeration(self, value: float) -> None:
        self.settings.exaggeration = float(value)

    @property
    def controller(self):
        """The panel's controller dropdown."""
        return self.panel.controller

    @property
    def time(self):
        """The panel's replay time slider (None for a live source)."""
        return self.panel.time

    @property
    def _param_handles(self) -> list:
        return self.panel.param_handles

    def _on_controller(self, event) -> None:
        self.panel.on_controller(event)

    # ---- drawing -----------------------------------------------------------------------------------------
    def start(self) -> Viewer:
        """Start the drawing thread; returns self."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the drawing thread (waits up to 2 s for the frame in progress)."""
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
                    self.panel.show_warning(f"**drawing error:** {exc!r}")
                except Exception:
                    pass
            dt = time.perf_counter() - t0
            self._stop.wait(max(0.0, period - dt))

    def draw(self) -> None:
        """One frame: poses/colours/arrows when the snapshot or the exaggeration changed; labels, plots and
        status at 1 / ``PANEL_PERIOD_S``."""
        snap = self.source.snapshot()
        if snap is None:
            return
        t0 = time.perf_counter()
        factor = self.exaggeration
        panels = t0 - self._last_panels > PANEL_PERIOD_S
        if snap is not self._last_snap or factor != self._last_exag:
            self.nodes.update(snap, factor, self.settings.arrow_scale_m, labels=panels)
            self._last_snap, self._last_exag = snap, factor
        if panels:
            self._last_panels = t0
            self.panel.update(snap, self.frame_ms, self.nodes.colour_max, self.nodes.strut_values(snap))
        self.frames += 1
        ms = 1e3 * (time.perf_counter() - t0)
        self.frame_ms = ms if self.frames == 1 else 0.9 * self.frame_ms + 0.1 * ms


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


def start_view(
    scene_path=None,
    controller: str | None = None,
    host: str = "127.0.0.1",
    port: int = 8080,
    replay=None,
    overrides=(),
    *,
    scene=None,
    identification=None,
    fps: float = 30.0,
    verbose: bool = False,
    chunk_s: float = 0.01,
) -> ViewHandle:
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
        raise PortInUseError(
            f"port {want} on {host} was taken while starting (the server moved to {got}); "
            "choose another with --port, or use --port 0"
        )
    try:
        viewer = Viewer(server, source, fps=fps)
    except Exception:
        server.stop()
        source.stop()
        raise
    source.start()
    viewer.start()
    return ViewHandle(server, source, viewer, host, got)


def run_view(
    scene_path,
    controller: str | None = None,
    host: str = "127.0.0.1",
    port: int = 8080,
    replay=None,
    overrides=(),
    scene=None,
) -> int:
    """Serve until Ctrl-C; prints the URL really bound.  Returns 0 (130 when interrupted while starting)."""
    if host not in LOCAL_HOSTS:
        print(
            f"warning: binding {host}: the viewer (and control of the simulation) is reachable from the network",
            file=sys.stderr,
        )
    if replay is None:
        print("identifying the control path (a few seconds) ...", flush=True)
    try:
        handle = start_view(
            scene_path, controller=controller, host=host, port=port, replay=replay, overrides=overrides, scene=scene
        )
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
