"""``mslms design``: the MPSMC feedback loop of a scene, analysed before anything runs.

The control path is identified on the nominal plant exactly as a run does
(:attr:`mslms.testbed.testbed.Testbed.identification`), the scene's controller is built as a run builds it
(:meth:`mslms.testbed.testbed.Testbed.controller`), and its unconstrained
feedback law (:mod:`mslms.control.loop_analysis`) is closed around the identified models: closed-loop
poles, sensitivity over 0 .. Nyquist and modulus margin, and the predicted change of every excitation line
at every error sensor for the scene's own control-off disturbance (a short control-off run of the scene's
plant, the very window a run's attenuation is measured against).

Only the feedback is predicted: the feedforward of ``mpsm-lms`` acts on the referenced lines as well,
which the table marks.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..control import CONTROLLERS, model_based
from ..control import kernels as K
from ..control import loop_analysis as la
from ..control.mpsmc import line_set
from ..metrics import tone_phasors
from .evaluate import finite_or_none, lines_under_nyquist
from .feedback_stability import PREDICTION_MODEL, identified_models
from .scene import Scene
from .testbed import Testbed, at_ticks


def mpsmc_controllers() -> list[str]:
    """Registered controllers whose feedback law is MPSMC."""
    return [name for name in CONTROLLERS if model_based(name)]


def check_mpsmc(name: str) -> None:
    """Raise ValueError (one line) unless ``name`` is a registered controller with MPSMC feedback."""
    have = mpsmc_controllers()
    if name not in have:
        raise ValueError(
            f"controller {name!r} has no MPSMC feedback to analyse; controllers with MPSMC feedback: {', '.join(have)}"
            " (choose one with --controller)"
        )


@dataclass(frozen=True, eq=False)
class LineDisturbance:
    """Control-off phasors of the excitation lines at the error sensors.

    Attributes
    ----------
    labels : list of str
    orders : ndarray, shape (n_lines,)
        Shaft orders of the lines (NaN for an accessory line, which is no shaft order).
    freqs_hz : ndarray, shape (n_lines,)
        At the mean shaft speed of the window.
    phasor : ndarray of complex, shape (n_lines, L)
        Sensor units, peak.
    """

    labels: list[str]
    orders: np.ndarray
    freqs_hz: np.ndarray
    phasor: np.ndarray


def control_off_lines(scene: Scene) -> LineDisturbance:
    """The control-off line phasors of the scene's plant over the window a run's attenuation uses.

    A run's baseline is the second half of its control-off window, which starts right after settling;
    this repeats that window (same plant, excitation and seed) without the control-on part.
    """
    s = scene.sim
    tb = Testbed(scene)
    plant = tb.plant()
    physics_hz = 1.0 / plant.dt
    div = s.control_divider
    control_hz = physics_hz / div
    loop = tb.loop(plant)
    gen = tb.excitation(physics_hz)
    n_off = round(s.off_s * control_hz)
    block = gen.next(n_off * div)
    loop.reset()
    rec = loop.run(n_off, excitation=tb.excitation_input(plant, block.force_n))
    half = slice(n_off - n_off // 2, n_off)
    shaft = float(np.mean(at_ticks(block.shaft_hz, div)[half]))
    lines = lines_under_nyquist(
        [(ln.label, ln.freq_hz) for ln in gen.lines()], scene.excitation.shaft_hz, shaft, control_hz
    )
    orders = np.array([o for _, o in lines])
    freqs = orders * shaft
    # the run's own rule: the metric picks the longest exact window of whole revolutions in the same half
    phasor, _ = tone_phasors(rec.error[half], freqs, control_hz, fundamental_hz=shaft)
    labels = [lb for lb, _ in lines]
    # the accessory lines (no shaft order, order NaN): each over whole periods of its own, as the run has them
    for ln in gen.accessory_lines():
        if ln.freq_hz < 0.5 * control_hz:
            p_acc, _ = tone_phasors(rec.error[half], np.array([ln.freq_hz]), control_hz, fundamental_hz=ln.freq_hz)
            labels.append(ln.label)
            orders = np.append(orders, np.nan)
            freqs = np.append(freqs, ln.freq_hz)
            phasor = np.vstack([phasor, p_acc])
    return LineDisturbance(labels=labels, orders=orders, freqs_hz=freqs, phasor=phasor)


@dataclass(frozen=True, eq=False)
class DesignReport:
    """What :func:`design_scene` finds (``to_dict`` is ``design.json``)."""

    scene: str
    controller: str
    lam: float
    auto_lam: bool
    params: dict
    control_hz: float
    error_names: list[str]
    model: str  # the model the prediction (table, figure) is made on
    analyses: dict[str, la.LoopAnalysis]  # "arx", "fir"
    lines: LineDisturbance
    change_db: dict[str, np.ndarray]  # per model: (n_lines, L)
    referenced: np.ndarray  # (n_lines,) bool: the feedforward of mpsm-lms acts there too
    auto_tried: list | None = None
    # lines synchronised to the tachometer: per frozen speed of the gain schedule (ratio to nominal), the loop
    # on the prediction model, (ratio, spectral radius, modulus margin)
    over_speed: list | None = None

    @property
    def analysis(self) -> la.LoopAnalysis:
        return self.analyses[self.model]

    def to_dict(self) -> dict:
        def loop(a: la.LoopAnalysis) -> dict:
            if not np.isfinite(a.spectral_radius):  # poles not computed
                return {
                    "modulus_margin": round(a.modulus_margin, 6),
                    "max_sensitivity_db": round(float(np.max(a.sigma_max_db)), 3),
                }
            return {
                "stable": bool(a.stable),
                "spectral_radius": round(a.spectral_radius, 8),
                "dc_poles": [round(float(abs(z)), 9) for z in a.dc_poles],
                "modulus_margin": round(a.modulus_margin, 6),
                "max_sensitivity_db": round(float(np.max(a.sigma_max_db)), 3),
            }

        a = self.analysis
        return {
            "scene": self.scene,
            "controller": self.controller,
            "lam": self.lam,
            "auto_lam": self.auto_lam,
            "params": self.params,
            "control_hz": self.control_hz,
            "prediction_model": self.model,
            "loop": {name: loop(x) for name, x in self.analyses.items()},
            "lines": [
                {
                    "label": lb,
                    "order": round(float(o), 6) if np.isfinite(o) else None,
                    "freq_hz": round(float(f), 4),
                    "referenced": bool(r),
                    "control_off_amplitude": {
                        s: finite_or_none(abs(self.lines.phasor[i, j]), 8) for j, s in enumerate(self.error_names)
                    },
                    "predicted_change_db": {
                        m: {s: finite_or_none(self.change_db[m][i, j]) for j, s in enumerate(self.error_names)}
                        for m in self.change_db
                    },
                }
                for i, (lb, o, f, r) in enumerate(
                    zip(self.lines.labels, self.lines.orders, self.lines.freqs_hz, self.referenced, strict=True)
                )
            ],
            "sensitivity": {
                "freq_hz": np.round(a.freqs_hz, 4).tolist(),
                "per_sensor_db": {
                    s: np.round(a.sensitivity_db[:, j], 3).tolist() for j, s in enumerate(self.error_names)
                },
                "sigma_max_db": np.round(a.sigma_max_db, 3).tolist(),
            },
            "over_speed": None
            if self.over_speed is None
            else [
                {"speed_ratio": round(r, 9), "spectral_radius": round(rho, 8), "modulus_margin": round(mm, 6)}
                for r, rho, mm in self.over_speed
            ],
            "lambda_search": None
            if self.auto_tried is None
            else [
                {"lam": t[0], "spectral_radius": round(t[1], 6), "modulus_margin": round(t[2], 6)}
                for t in self.auto_tried
            ],
        }

    def table(self) -> str:
        a = self.analysis
        head = f"{'line':<12}{'f, Hz':>9}" + "".join(f"{s:>13}" for s in self.error_names)
        state = "stable" if a.stable else "UNSTABLE"
        other = [
            f"on the {m.upper()} model: modulus margin {x.modulus_margin:.4f}"
            + (f", spectral radius {x.spectral_radius:.6f}" if np.isfinite(x.spectral_radius) else "")
            for m, x in self.analyses.items()
            if m != self.model
        ]
        dc = (
            f" (+ {a.dc_poles.size} marginal pole(s) at z = 1, which the error does not see: the path has no DC gain)"
            if a.dc_poles.size
            else ""
        )
        out = [
            f"{self.scene}: {self.controller} feedback, lam = {self.lam:g}{' (auto)' if self.auto_lam else ''}",
            f"predicted on the identified {self.model.upper()} model: {state}, spectral radius "
            f"{a.spectral_radius:.6f}{dc}, modulus margin {a.modulus_margin:.4f} "
            f"(max |S| {np.max(a.sigma_max_db):.1f} dB)",
            *([f"  [{'; '.join(other)}]"] if other else []),
            *([self._over_speed_line()] if self.over_speed else []),
            "predicted change of each line, dB (negative = lower; * = referenced, the feedforward acts too)",
            head,
        ]
        ch = self.change_db[self.model]
        for i, lb in enumerate(self.lines.labels):
            mark = "*" if self.referenced[i] else ""
            cells = "".join(f"{_fmt(v):>13}" for v in ch[i])
            out.append(f"{lb + mark:<12}{self.lines.freqs_hz[i]:>9.1f}{cells}")
        return "\n".join(out)

    def _over_speed_line(self) -> str:
        """One line: the loop frozen at each speed of the synchronised lines' gain schedule, the worst case."""
        sp = self.over_speed
        r_rho, rho, _ = max(sp, key=lambda t: t[1])
        r_mm, _, mm = min(sp, key=lambda t: t[2])
        state = "stable at every one" if rho < 1.0 else "UNSTABLE at some"
        return (
            f"over the speed range {sp[0][0]:.4g}-{sp[-1][0]:.4g} x nominal ({len(sp)} frozen speeds of the gain "
            f"schedule): {state}; worst spectral radius {rho:.6f} (at {r_rho:.4g} x), worst modulus margin "
            f"{mm:.4f} (at {r_mm:.4g} x)"
        )


def _fmt(v) -> str:
    return "n/a" if not np.isfinite(v) else f"{v:+.1f}"


def design_scene(
    scene: Scene, controller: str | None = None, auto_lam: bool = False, n_freq: int = 2049
) -> DesignReport:
    """Analyse the MPSMC feedback loop of ``scene`` (its controller, or ``controller``).

    Parameters
    ----------
    scene : Scene
    controller : str, optional
        ``mpsmc`` or ``mpsm-lms`` (any registered controller with MPSMC feedback).
    auto_lam : bool
        Replace the scene's ``lam`` by :func:`mslms.control.loop_analysis.auto_lambda` on the prediction model.
    n_freq : int
        Sensitivity grid points over 0 .. Nyquist.
    """
    name = controller or scene.controller.name
    check_mpsmc(name)
    if name != scene.controller.name:
        scene = scene.with_controller(name)
    tb = Testbed(scene)
    ident = tb.identification
    models = identified_models(ident)
    fs = ident.control_hz
    tried = None
    if auto_lam:
        scene, tried = _auto_lam_scene(scene, name, ident, models[PREDICTION_MODEL], fs)
        tb = Testbed(scene, ident)
    tach = tb.tachometer()
    ctrl = tb.controller(None)  # no drive limits: the unconstrained law (unless the scene sets limit_v)
    fb = la.controller_feedback(ctrl)
    # the FIR's poles would cost an eigenvalue problem of its length (seconds for 512 taps): its
    # sensitivity, margin and line predictions are kept for comparison, its stability is not computed
    analyses = {m: la.analyse_loop(models[m], fb, fs, n_freq, poles=m == PREDICTION_MODEL) for m in ("arx", "fir")}
    lines = control_off_lines(scene)
    change = {m: a.predicted_change_db(lines.freqs_hz, lines.phasor) for m, a in analyses.items()}
    ref_orders = np.array(tach.orders)
    referenced = np.array(
        [CONTROLLERS[name].ff_rule != K.FF_NONE and bool(np.any(np.isclose(o, ref_orders))) for o in lines.orders],
        dtype=bool,
    )
    params = ctrl.controllers[0].params if hasattr(ctrl, "controllers") else ctrl.params
    over_speed = None
    sync = getattr(ctrl, "design", None)
    if getattr(sync, "schedule", None) is not None and sync.schedule.shape[0] > 1:
        over_speed = []
        for ratio in sync.schedule[:, 0]:  # the loop frozen at each speed the schedule was designed for
            a = la.analyse_loop(models[PREDICTION_MODEL], la.mpsmc_lines_feedback(sync.at_speed(ratio)), fs, n_freq)
            over_speed.append((float(ratio), float(a.spectral_radius), float(a.modulus_margin)))
    return DesignReport(
        scene=scene.name,
        controller=name,
        lam=float(params.lam),
        auto_lam=auto_lam,
        params=asdict(params),
        control_hz=fs,
        error_names=list(scene.plant.error_sensors),
        model=PREDICTION_MODEL,
        analyses=analyses,
        lines=lines,
        change_db=change,
        referenced=referenced,
        auto_tried=tried,
        over_speed=over_speed,
    )


def _auto_lam_scene(scene: Scene, name: str, ident, plant_model, fs: float):
    """The scene with ``lam`` set by :func:`auto_lambda` (multichannel design on the identified ARX model)."""
    if scene.controller.structure != "multichannel":
        raise ValueError("--auto-lam supports controller.structure = 'multichannel' only")
    p = CONTROLLERS[name].Params(
        **{
            k: v
            for k, v in scene.controller.params.items()
            if k in {s["name"] for s in CONTROLLERS[name].Params.specs()}
        }
    )
    coefficients, lines = None, None
    if p.predictor == "lines":  # the line set exactly as the controller builds it (no design at the scene's lam)
        lf = Testbed(scene, ident).line_frequencies(fs)
        f, predicted = line_set(lf["lines_hz"], lf["feedforward_hz"], CONTROLLERS[name].ff_rule != K.FF_NONE)
        lines = dict(lines_hz=f, predicted=predicted, q=p.predictor_q)
    elif p.predictor != "hold":
        coefficients = np.zeros((ident.path.n_err, p.predictor_order))
        coefficients[:, 0] = 1.0  # the adaptive predictor's start
    pick = la.auto_lambda(
        ident.arx,
        p.alpha,
        p.horizon,
        fs,
        plant=plant_model,
        coefficients=coefficients,
        lines=lines,
        input_leak=p.input_leak,
    )
    return scene.with_controller(name, lam=pick.lam), pick.tried
