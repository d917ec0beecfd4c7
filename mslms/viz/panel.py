"""The viewer's GUI panel: the controls (run, view, controller and its parameters, excitation), the live plots
and the status lines.

Control callbacks only queue commands for the source's thread (``source.command``) or change the shared
:class:`ViewSettings`: viser runs them in its thread pool, and they must never block.  :meth:`Panel.update`
refreshes the plots and status from a snapshot (the numbers come from :mod:`.panel_data`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import convert as cv
from .panel_data import (
    atten_html,
    divergence_markdown,
    number_step,
    spectrum_data,
    stack_html,
    status_markdown,
    trace_data,
)

COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"]


@dataclass
class ViewSettings:
    """How the scene is drawn, set by the panel's View controls and read by the drawing loop.

    Attributes
    ----------
    exaggeration : float
        Factor on the displacement from the settled pose (vibration is micrometres).
    arrow_scale_m : float
        Arrow length (m) per m/s^2 of foot acceleration RMS.
    """

    exaggeration: float = 1e4
    arrow_scale_m: float = 2.0


@dataclass
class Plots:
    """The panel's live plots: foot acceleration trace, spectrum, per-tone attenuation table."""

    trace: object
    spectrum: object
    atten: object
    stack: object = None  # the selected piezo stack's loop and current (a scene with a stack model)
    stack_choice: object = None  # which stack


def param_widget(gui, spec: dict, live: bool, on_change):
    """One GUI input for a controller parameter, or None for a type without one.

    Parameters
    ----------
    gui : viser GUI API
        Where the input is added (inside the current folder).
    spec : dict
        A ``source.param_specs`` entry: ``name``, ``default``, optional ``value``, ``doc``, ``unit``, ``low``,
        ``high``, ``choices``.  The default's type picks the input: bool -> checkbox, str with choices ->
        dropdown, int / float -> number box.
    live : bool
        Editable (a replay only shows the values).
    on_change : callable
        Called as ``on_change(name, value)`` on every edit.
    """
    pname, default, value = spec["name"], spec["default"], spec.get("value", spec["default"])
    hint = ((spec.get("doc") or "") + (f" [{spec['unit']}]" if spec.get("unit") else "")) or None
    if isinstance(default, bool):  # before int: bool is an int
        h = gui.add_checkbox(pname, bool(value), hint=hint, disabled=not live)
    elif isinstance(default, str) and spec.get("choices"):
        h = gui.add_dropdown(pname, tuple(spec["choices"]), initial_value=str(value), hint=hint, disabled=not live)
    elif isinstance(default, int):
        low = spec.get("low") if spec.get("low") is not None else 1
        high = spec.get("high") if spec.get("high") is not None else 10**6
        h = gui.add_number(pname, int(value), min=int(low), max=int(high), step=1, hint=hint, disabled=not live)
    elif isinstance(default, float):
        low, high = spec.get("low"), spec.get("high")
        h = gui.add_number(
            pname,
            float(value),
            min=None if low is None else float(low),
            max=None if high is None else float(high),
            step=float(number_step(value)),
            hint=hint,
            disabled=not live,
        )
    else:
        return None
    h.on_update(lambda _, h=h, p=pname: on_change(p, h.value))
    return h


class Panel:
    """The GUI of one viewer.

    Parameters
    ----------
    server : viser.ViserServer
        Server whose GUI receives the panel.
    source : LiveSim or ReplaySource
        Receives the commands; gives the controller names, parameter specs, excitation and sensor names.  A
        replay's controls are read-only, and it gets a time slider instead.
    settings : ViewSettings
        Changed in place by the View controls.

    Attributes
    ----------
    controller : viser dropdown
        The controller selection.
    time : viser slider or None
        Replay position (s); None for a live source.
    param_handles : list
        The inputs of the selected controller's parameters.
    plots : Plots
        The live plots.
    """

    def __init__(self, server, source, settings: ViewSettings):
        self.server, self.source, self.settings = server, source, settings
        self.param_handles: list = []
        self._paused = bool(source.paused)
        # value the drawing loop last wrote to the time slider (see on_time)
        self._time_echo = -1.0
        gui, src = server.gui, source
        live = src.kind == "live"
        self.status = gui.add_markdown("**mslms viewer** starting")
        self.warning = gui.add_markdown("", visible=False)
        with gui.add_folder("Run"):
            self.play = gui.add_button("Pause" if not src.paused else "Play")
            self.play.on_click(lambda _: self.toggle_play())
            self.reset = gui.add_button("Reset")
            self.reset.on_click(lambda _: src.command("reset"))
            self.speed = gui.add_slider("sim speed (x real time)", 0.05, 2.0, 0.05, 1.0)
            self.speed.on_update(lambda _: src.command("speed", self.speed.value))
            self.time = None
            if not live:
                self.time = gui.add_slider("time (s)", 0.0, max(src.duration_s, 1e-3), 1.0 / src.control_hz * 10, 0.0)
                self.time.on_update(self.on_time)
        with gui.add_folder("View"):
            self.exag = gui.add_slider("exaggeration log10(x)", 0.0, 5.0, 0.1, math.log10(settings.exaggeration))
            self.exag.on_update(lambda _: setattr(settings, "exaggeration", 10.0**self.exag.value))
            self.arrow_gain = gui.add_slider("arrow m per m/s^2", 0.0, 5.0, 0.05, settings.arrow_scale_m)
            self.arrow_gain.on_update(lambda _: setattr(settings, "arrow_scale_m", float(self.arrow_gain.value)))
            self.legend = gui.add_html(cv.legend_html(0.0, 1.0, "strut force RMS (N)"))
        with gui.add_folder("Control"):
            options = list(src.controller_names)
            snap = src.snapshot()
            initial = snap.controller if snap is not None and snap.controller in options else options[0]
            self.controller = gui.add_dropdown("controller", options, initial_value=initial, disabled=not live)
            self.controller.on_update(self.on_controller)
            self.enabled = gui.add_checkbox("control on", True, disabled=not live)
            self.enabled.on_update(lambda _: src.command("enabled", self.enabled.value))
            online = src.scene.controller.online_path != "off" if hasattr(src, "scene") else False
            self.online = gui.add_checkbox(
                "online path identification",
                online,
                disabled=not live,
                hint="auxiliary noise identifies the control path while the controller runs",
            )
            self.online.on_update(lambda _: src.command("online", self.online.value))
            self.params_folder = gui.add_folder("parameters")
        with gui.add_folder("Excitation"):
            x = src.scene.excitation
            self.shaft = gui.add_slider(
                "shaft speed (Hz)",
                round(0.5 * x.shaft_hz, 1),
                round(1.5 * x.shaft_hz, 1),
                0.1,
                x.shaft_hz,
                disabled=not live,
            )
            self.shaft.on_update(lambda _: src.command("shaft_hz", self.shaft.value))
            self.amp = gui.add_slider("mesh amplitude scale", 0.0, 3.0, 0.05, 1.0, disabled=not live)
            self.amp.on_update(lambda _: src.command("amplitude_scale", self.amp.value))
            self.sidebands = gui.add_checkbox("sidebands", True, disabled=not live)
            self.sidebands.on_update(lambda _: src.command("sidebands", self.sidebands.value))
        with gui.add_folder("Plots"):
            self.plots = self._add_plots()
        self.fill_params(initial)

    def _add_plots(self) -> Plots:
        import viser.uplot as up

        gui, plant = self.server.gui, self.source.plant
        t = np.linspace(0, 0.05, 50)
        trace = gui.add_uplot(
            (t, *[np.zeros_like(t) for _ in range(plant.n_err)]),
            (
                up.Series(label="t (s)"),
                *[
                    up.Series(label=plant.error_names[i], stroke=COLOURS[i % len(COLOURS)], width=1)
                    for i in range(plant.n_err)
                ],
            ),
            title="foot acceleration (m/s^2)",
            aspect=1.6,
            scales={"x": up.Scale(time=False)},
        )
        f = np.linspace(0, 5000, 64)
        spectrum = gui.add_uplot(
            (f, np.zeros_like(f), np.zeros_like(f), np.zeros_like(f)),
            (
                up.Series(label="f (Hz)"),
                up.Series(label="now (dB)", stroke="#1f77b4", width=1),
                up.Series(label="off (dB)", stroke="#999999", width=1),
                up.Series(label="excitation lines", stroke="#d62728", width=1),
            ),
            title="spectrum, power sum of error sensors",
            aspect=1.6,
            scales={"x": up.Scale(time=False)},
        )
        atten = gui.add_html("<i>per-tone attenuation: waiting</i>")
        stack = choice = None
        if getattr(self.source, "has_stacks", False):
            names = tuple(plant.actuator_names)
            choice = gui.add_dropdown("stack loop of", names, initial_value=names[0])
            stack = gui.add_html("<i>stack loop: waiting</i>")
        return Plots(trace, spectrum, atten, stack, choice)

    # ---- callbacks ---------------------------------------------------------------------------------------
    def fill_params(self, name: str) -> None:
        """Replace the parameter inputs by those of controller ``name`` (showing the source's current values)."""
        for h in self.param_handles:
            h.remove()
        self.param_handles = []
        live = self.source.kind == "live"
        with self.params_folder:
            for s in self.source.param_specs(name):
                h = param_widget(self.server.gui, s, live, lambda p, v: self.source.command("param", (p, v)))
                if h is not None:
                    self.param_handles.append(h)

    def on_controller(self, _) -> None:
        """Switch the source to the dropdown's controller and show its parameters."""
        name = self.controller.value
        self.source.command("controller", name)
        self.fill_params(name)

    def on_time(self, _) -> None:
        """Seek the replay to the time slider's value."""
        # callbacks run later in a thread pool: ignore the echo of the value the drawing loop set
        if abs(float(self.time.value) - self._time_echo) < 1e-9:
            return
        self.source.command("time", self.time.value)

    def toggle_play(self) -> None:
        """Pause or resume the source, and relabel the button."""
        self._paused = not self._paused
        self.source.command("paused", self._paused)
        self.play.label = "Play" if self._paused else "Pause"

    # ---- refreshing --------------------------------------------------------------------------------------
    def show_warning(self, markdown: str) -> None:
        """Show ``markdown`` in the warning line (hidden when empty)."""
        self.warning.content = markdown
        self.warning.visible = bool(markdown)

    def update(self, snap, frame_ms: float, colour_max: float, strut_values: dict[str, float]) -> None:
        """Refresh the legend, plots, status, warning and replay time from one snapshot.

        Parameters
        ----------
        snap : Snapshot
            The source's latest state.
        frame_ms : float
            Smoothed drawing time per frame (ms), for the status line.
        colour_max : float
            Top of the strut colour scale (N).
        strut_values : dict
            Strut name -> force RMS (N), listed under the legend.
        """
        self.legend.content = cv.legend_html(0.0, colour_max, "strut force RMS (N), sliding 50 ms", strut_values)
        if (trace := trace_data(snap)) is not None:
            self.plots.trace.data = trace
        if (spectrum := spectrum_data(snap)) is not None:
            self.plots.spectrum.data = spectrum
        self.plots.atten.content = atten_html(snap.lines, snap.atten_db)
        if self.plots.stack is not None:
            names = list(self.source.plant.actuator_names)
            m = names.index(self.plots.stack_choice.value)
            self.plots.stack.content = stack_html(snap.stack, m, names[m]) or "<i>stack loop: waiting</i>"
        # assigning sends a message to every client: only on change
        s = status_markdown(snap, self.source.kind, frame_ms)
        if s != self.status.content:
            self.status.content = s
        warn = divergence_markdown(snap)
        if warn != self.warning.content:
            self.show_warning(warn)
        if self.time is not None:
            self._time_echo = float(round(snap.t_s, 3))
            self.time.value = self._time_echo
