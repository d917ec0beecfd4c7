"""The streaming contract every controller follows, and the machinery they share.

Per sample: ``y = ctrl.output(r)`` takes the reference sample(s) r (R,) and gives the drive y (M,); then
``ctrl.adapt(e)`` adapts with the error e (L,) measured after that drive. ``ctrl.update(e, r)`` is the
fused closed-loop tick (adapt with the last error, then give the next drive). ``ctrl.reset()`` returns
the controller to its initial state (zero weights, empty histories, watchdog re-armed).

A concrete algorithm declares its parameters (a frozen dataclass of :class:`Params`), its feedforward
update rule and its feedback law; the state, the compiled loop, output limits with anti-windup and the
divergence watchdog live here.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, asdict, dataclass, field, fields
from typing import Any, ClassVar

import numpy as np

from ..core.validation import check_array, check_float, check_int
from .actuator_health import ActuatorHealth, decide, path_gains
from .kernels import tick as _tick
from .kernels.buffers import KernelBuffers
from .kernels.codes import DivergenceReason, FeedbackLaw, FeedforwardRule, OnlineScheme, Predictor, SensorIsolation
from .online import OnlinePath, resized_fir
from .paths import ARXModel, ControlPath
from .sensor_health import gain_fault
from .step_scaling import step_scales


def pfield(
    default, *, low=None, high=None, low_open=False, high_open=False, choices=None, doc: str = "", unit: str = ""
):
    """A controller parameter with its valid range (numbers) or its valid ``choices`` (strings), for
    validation and for GUIs/CLI overrides."""
    meta = dict(low=low, high=high, low_open=low_open, high_open=high_open, doc=doc, unit=unit)
    if choices is not None:
        meta["choices"] = tuple(choices)
    return field(default=default, metadata=meta)


@dataclass(frozen=True, kw_only=True)
class Params:
    """Base of every controller's parameters; fields declared with :func:`pfield` are range-checked."""

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            md = f.metadata
            if isinstance(f.default, bool):
                if not isinstance(v, (bool, np.bool_)):
                    raise ValueError(f"{f.name} must be true or false, got {v!r}")
                v = bool(v)
            elif isinstance(f.default, int):
                low = md.get("low")
                v = check_int(f.name, v, low=1 if low is None else low, high=md.get("high"))
            elif isinstance(f.default, float):
                v = check_float(f.name, v, md.get("low"), md.get("high"), md.get("low_open"), md.get("high_open"))
            elif isinstance(f.default, str):
                choices = md.get("choices", ())
                if not isinstance(v, str) or (choices and v not in choices):
                    raise ValueError(f"{f.name} must be one of {', '.join(map(repr, choices))}, got {v!r}")
            object.__setattr__(self, f.name, v)
        self.check()

    def check(self) -> None:
        """Cross-parameter checks; override where an algorithm has them."""

    @classmethod
    def specs(cls) -> list[dict[str, Any]]:
        """Name, default, range, unit and description of each parameter (for GUIs and ``mslms list``)."""
        out = []
        for f in fields(cls):
            d = None if f.default is MISSING else f.default
            out.append(dict(name=f.name, default=d, **f.metadata))
        return out


@dataclass(frozen=True, kw_only=True)
class Watchdog:
    """Divergence detection settings shared by every controller.

    Parameters
    ----------
    weight_limit : float
        Any |weight| above this is a runaway.
    growth_db : float
        The error's fast mean square (time constant ``1/fast_coef`` samples) above its level during the
        first ``window`` samples by more than this many dB is a divergence.  Scale-free: no units needed.
    window : int
        Samples (with non-zero error) over which the reference level is taken.
    fast_coef : float
        Smoothing coefficient of the fast mean square, in (0, 1].
    drive_limit : float
        Any |drive| above this (before output limits are hit, i.e. without limits) is a runaway.
    isolate_sensors : bool
        Sensor health monitoring (fault tolerance): a sensor whose reading is non-finite, stuck (exactly
        the same ``stuck_samples`` times running: no real accelerometer repeats itself) or implausible (its
        level, or one reading, ``isolate_ratio_db`` above its own control-off level and that much above the
        other sensors' typical ratio: one sensor went up, not the plant; three or more sensors) is isolated: the
        controller adapts and feeds back as if it read 0 (MPSMC: as if it read the model's prediction), and
        the others go on; it is taken back after ``recover_samples`` clean readings.  The whole controller
        stops only when every sensor is isolated.  Off: any non-finite reading stops the controller.
    bias_sensors : tuple of bool, optional
        With ``isolate_sensors``: the sensors screened for a bias (a reading's slow mean far above its
        fluctuation, removed from then on, :mod:`.kernels.health`); None: every sensor.  The testbed
        screens its accelerometers only (a load cell's steady force is real).
    """

    weight_limit: float = 1e8
    growth_db: float = 20.0
    window: int = 1024
    fast_coef: float = 1.0 / 64.0
    drive_limit: float = 1e12
    isolate_sensors: bool = False
    stuck_samples: int = 64
    recover_samples: int = 1024
    isolate_ratio_db: float = 60.0
    bias_sensors: tuple | None = None

    def __post_init__(self):
        check_float("watchdog.weight_limit", self.weight_limit, 0.0, low_open=True)
        check_float("watchdog.growth_db", self.growth_db, 0.0, low_open=True)
        check_int("watchdog.window", self.window, low=1)
        check_float("watchdog.fast_coef", self.fast_coef, 0.0, 1.0, low_open=True)
        check_float("watchdog.drive_limit", self.drive_limit, 0.0, low_open=True)
        if not isinstance(self.isolate_sensors, (bool, np.bool_)):
            raise ValueError(f"watchdog.isolate_sensors must be true or false, got {self.isolate_sensors!r}")
        check_int("watchdog.stuck_samples", self.stuck_samples, low=2)
        check_int("watchdog.recover_samples", self.recover_samples, low=1)
        check_float("watchdog.isolate_ratio_db", self.isolate_ratio_db, 0.0, low_open=True)


#: each restart after a divergence (online identification) scales the feedforward step by this
RESTART_STEP = 0.5


@dataclass(frozen=True)
class Divergence:
    """Where and why a controller stopped adapting (its drive is zero from then on)."""

    index: int
    reason: str


class Controller:
    """Base class: a concrete controller sets the class attributes and, where needed, :meth:`_design`.

    Parameters
    ----------
    n_refs, n_act, n_err : int
        R reference channels, M actuators, L error sensors.
    path : ControlPath, optional
        Model of the control path (L, M, n): filters the reference of filtered-x variants, gives the sign
        and direction of sliding-mode feedback and, when ``model`` is not given, the ARX model of MPSMC.
    model : ARXModel, optional
        ARX model of the control path for MPSMC (overrides ``path.to_arx()``).
    limit : float or (float, float), optional
        Drive limits (symmetric magnitude, or (low, high)); saturation freezes adaptation of that
        actuator and back-calculates MPSMC's input (anti-windup).
    watchdog : Watchdog, optional
    online : OnlinePath, optional
        Online identification of the path model with auxiliary noise (off by default); ``path`` is then
        the initial model, which the controller goes on identifying while it runs.
    **params
        The algorithm's parameters (see ``cls.Params``).
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    Params: ClassVar[type[Params]] = Params
    ff_rule: ClassVar[FeedforwardRule] = FeedforwardRule.NONE
    fb_law: ClassVar[FeedbackLaw] = FeedbackLaw.NONE
    needs_path: ClassVar[bool] = False
    _mu_start: float | None = None  # the feedforward step as built, once a restart has halved it

    def __init__(
        self,
        n_refs: int = 1,
        n_act: int = 1,
        n_err: int = 1,
        *,
        path: ControlPath | None = None,
        model: ARXModel | None = None,
        limit=None,
        watchdog: Watchdog | None = None,
        online: OnlinePath | None = None,
        **params,
    ):
        self.n_refs = check_int("n_refs", n_refs)
        self.n_act = check_int("n_act", n_act)
        self.n_err = check_int("n_err", n_err)
        valid = [f.name for f in fields(self.Params)]
        unknown = sorted(set(params) - set(valid))
        if unknown:
            raise ValueError(f"unknown parameter {unknown[0]!r} for controller {self.name!r}; valid: {valid}")
        self.params = self.Params(**params)
        self.watchdog = watchdog if watchdog is not None else Watchdog()
        self.limits = _limits(limit)
        if path is not None:
            if not isinstance(path, ControlPath):
                raise ValueError(f"path must be a ControlPath, got {type(path).__name__}")
            if (path.n_err, path.n_act) != (self.n_err, self.n_act):
                raise ValueError(
                    f"path has shape (L={path.n_err}, M={path.n_act}), controller has (L={self.n_err}, M={self.n_act})"
                )
        if self.needs_path and path is None:
            raise ValueError(f"controller {self.name!r} needs a control-path model: pass path=ControlPath(...)")
        self.path = path
        self.model = model
        self.filtered = bool(getattr(self.params, "filtered", False)) or (
            self.needs_path and self.ff_rule != FeedforwardRule.NONE
        )
        if self.filtered and path is None:
            raise ValueError(f"filtered=True for {self.name!r} needs a control-path model (path=...)")
        self.online = online if online is not None else OnlinePath()
        if not isinstance(self.online, OnlinePath):
            raise ValueError(f"online must be an OnlinePath, got {type(self.online).__name__}")
        if self.online.on:
            if not self.uses_path_model:
                raise ValueError(
                    f"online path identification: {self.name!r} without a filtered reference uses no path model; "
                    "set online_path = 'off' (or filtered=True)"
                )
            if path is None:
                raise ValueError(f"online path identification for {self.name!r} needs an initial path model (path=...)")
            self.path = ControlPath(fir=resized_fir(path.fir, self.online.taps))  # the exact ARX form no longer holds
        if self.online.normalise_step and not (self.filtered and self.ff_rule != FeedforwardRule.NONE):
            raise ValueError(
                f"online.normalise_step for {self.name!r} needs a filtered-x feedforward rule (its step is what "
                "it scales); set online_normalise_step = false"
            )
        self._check_reference_filter()
        self._actuators: list[ActuatorHealth] = []  # one per actuator with online identification (_reset_online)
        if self.ff_rule != FeedforwardRule.NONE and not self.filtered and self.n_act != self.n_err:
            raise ValueError(
                f"{self.name!r} without a filtered reference pairs actuator m with sensor m and "
                f"needs n_act == n_err, got n_act={self.n_act}, n_err={self.n_err}; "
                "use filtered=True with a path model"
            )
        self._build()

    # ---- construction ---------------------------------------------------------------------------------
    @property
    def phasor_pairs(self) -> int:
        """Sine/cosine reference pairs whose filtered reference comes from the path's complex gain
        (``reference_filter = "phasor"``); 0 when it is the path model's FIR."""
        return self.n_refs // 2 if getattr(self.params, "reference_filter", "fir") == "phasor" else 0

    def _check_reference_filter(self) -> None:
        if getattr(self.params, "reference_filter", "fir") != "phasor":
            return
        why = None
        if not self.filtered:
            why = "a filtered reference (fxlms, or filtered=True)"
        elif self.n_refs % 2:
            why = f"references in sine/cosine pairs (an even number), got {self.n_refs}"
        elif self.online.on:
            why = "a fixed path model (online identification changes the model every sample: use 'fir')"
        if why is not None:
            raise ValueError(f"reference_filter = 'phasor' for {self.name!r} needs {why}")

    def _design(self) -> dict[str, np.ndarray]:
        """Design arrays of the feedback law by kernel section name (SMC direction ``gam``, MPSMC's ``A``,
        ``B``, gains ...)."""
        return {}

    def _build(self) -> None:
        M, R, L = self.n_act, self.n_refs, self.n_err
        p = self.params
        T = getattr(p, "taps", 1) if self.ff_rule != FeedforwardRule.NONE else 0
        on = self.online.on
        Ls = self.path.n_taps if self.filtered or on else 1
        th = self.online.cancel_taps if self.online.scheme == "cleaned" else 0
        H = max(T + Ls - 1 if T else 0, th)  # the cancelling filter reads the reference history too
        if self.phasor_pairs:  # no model over the history: the weights' taps, and two samples for the frequency
            H = max(T, 2)
        design = self._design()
        self._design_arrays = design
        n = design["A"].shape[0] if "A" in design else 0
        kp = design.get("Kp")  # (M, N, L) gains of a predicted disturbance sequence, when predicting
        n_hor, order = (kp.shape[1], design["pc"].shape[1]) if kp is not None else (0, 0)
        if "Kdd" in design:  # the lines synchronised to the tachometer predict over the horizon each tick
            n_hor = design["Kdd"].shape[1] // self.n_err - 1
        kind = getattr(self, "_predictor_kind", Predictor.HOLD)
        lines = kind == Predictor.LINES  # output-disturbance law: its own gains, no ΔU state (Eold, Kz, Kd)
        self.kernel = k = KernelBuffers(
            n_act=M,
            n_refs=R,
            n_err=L,
            taps=T,
            model_taps=Ls,
            ref_history=H,
            ff_rule=self.ff_rule,
            fb_law=self.fb_law,
            filtered=self.filtered,
            error_state=n,
            error_lags=getattr(self, "_n_error_lags", 0),
            limits=self.limits is not None,
            predictor=kind if kp is not None or lines else Predictor.HOLD,
            predictor_order=order,
            horizon=n_hor,
            n_lines=design["okg"].shape[0] // 2 if lines else 0,
            watchdog_window=self.watchdog.window,
            isolate_sensors=self.watchdog.isolate_sensors,
            online=OnlineScheme.from_name(self.online.scheme),
            online_seed=self.online.seed,
            cancel_taps=th,
            refit_window=self.online.identify_samples if self.online.refit and th else 0,
            refit_weights=self.online.refit_weights,
            phasor_pairs=self.phasor_pairs,
            line_sync=design["okgs"].shape[0] if "okgs" in design else 0,
        )
        have = {f.name: getattr(p, f.name) for f in fields(p)}
        wd = self.watchdog
        if wd.bias_sensors is not None:
            if len(wd.bias_sensors) != L:
                raise ValueError(f"watchdog.bias_sensors must have one flag per sensor ({L}), got {wd.bias_sensors!r}")
            k.set_bias_sensors(np.array(wd.bias_sensors, dtype=bool))
        lo, hi = self.limits if self.limits is not None else (-math.inf, math.inf)
        k.set_parameters(
            mu=have.get("mu", 0.0),
            leakage=have.get("leakage", 0.0),
            alpha=have.get("alpha", 1.0),
            gain=have.get("gain", 0.0),
            epsilon=have.get("epsilon", 1.0),
            delta=have.get("delta", 0.0),
            predictor_mu=have.get("predictor_mu", 0.0),
            input_keep=1.0 - have.get("input_leak", 0.0),
            predictor_delta=getattr(self, "_predictor_delta", 0.0),
            low=lo,
            high=hi,
            weight_limit=wd.weight_limit,
            growth=10.0 ** (wd.growth_db / 10.0),
            fast_coef=wd.fast_coef,
            drive_limit=wd.drive_limit,
            stuck_samples=wd.stuck_samples,
            recover_samples=wd.recover_samples,
            isolate_ratio=10.0 ** (wd.isolate_ratio_db / 10.0),
        )
        if self.filtered or on:
            k.write({"sp": self.path.fir})
        if on:
            k.set_online_settings(self.online.settings())
            self._reset_online()
        k.write(design)
        # the streaming calls pass the buffers straight to the compiled entry points: no Python layer between
        self._ibuf, self._fbuf = k.ib, k.fb
        self._y = np.zeros(M)
        self._rshape = (R,)
        self._eshape = (L,)

    # ---- streaming contract ---------------------------------------------------------------------------
    def output(self, r) -> np.ndarray:
        """Drive (M,) for reference sample ``r`` (R,)."""
        if r.__class__ is not np.ndarray or r.dtype is not _F64 or r.shape != self._rshape:
            r = _coerce("r", r, self._rshape)
        _tick.output(self._ibuf, self._fbuf, r, self._y)
        return self._y.copy()

    def adapt(self, e) -> None:
        """Adapt with the error (L,) measured after the last drive."""
        if e.__class__ is not np.ndarray or e.dtype is not _F64 or e.shape != self._eshape:
            e = _coerce("e", e, self._eshape)
        _tick.adapt(self._ibuf, self._fbuf, e)

    def update(self, e, r, out: np.ndarray | None = None) -> np.ndarray:
        """Fused closed-loop tick: ``adapt(e)`` then ``output(r)``.

        Returns the drive (M,); written into ``out`` (float64, shape (M,)) when given, which saves a copy
        in a simulation loop, else a new array.
        """
        if e.__class__ is not np.ndarray or e.dtype is not _F64 or e.shape != self._eshape:
            e = _coerce("e", e, self._eshape)
        if r.__class__ is not np.ndarray or r.dtype is not _F64 or r.shape != self._rshape:
            r = _coerce("r", r, self._rshape)
        if out is None:
            _tick.update(self._ibuf, self._fbuf, e, r, self._y)
            return self._y.copy()
        if out.__class__ is not np.ndarray or out.dtype is not _F64 or out.shape != self._y.shape:
            raise ValueError(f"out must be a float64 array of shape {self._y.shape}")
        _tick.update(self._ibuf, self._fbuf, e, r, out)
        return out

    def tick_kernel(self):
        """``(fn, ib, fb)`` with ``fn(ib, fb, e, r, out)`` the compiled :meth:`update` without the argument
        checks: for a simulation loop that already passes float64 arrays of the right shapes."""
        return self.kernel.tick_kernel()

    def warm_up(self) -> None:
        """Compile (or load from the cache) the kernels with one zero tick, then :meth:`reset`: keeps the
        first-call cost out of a timed loop."""
        self.update(np.zeros(self.n_err), np.zeros(self.n_refs), out=np.zeros(self.n_act))
        self.reset()

    def reset(self) -> None:
        """Zero weights and histories, re-arm the watchdog; parameters (the step a restart halved: as built)
        and design are kept."""
        if self._mu_start is not None:
            self.kernel.set_parameters(mu=self._mu_start)
        self.kernel.reset(self._design_arrays)
        self._reset_online()

    def restart_after_divergence(self) -> Divergence | None:
        """Start again after the watchdog stopped the controller: weights and histories from zero, the online
        model, its schedule and the isolations kept (:meth:`KernelBuffers.restart
        <mslms.control.kernels.buffers.KernelBuffers.restart>`), so a wrong model shows as an excess and is
        identified again while the controller stands still.  Returns the stop it cleared; None (nothing done)
        while running or without online identification (a fixed model would diverge again the same way)."""
        d = self.divergence
        if d is None or not self.online.on:
            return None
        k = self.kernel
        if self._mu_start is None:
            self._mu_start = k.parameter("mu")
        # a step that was stable on the plant as designed can be past the bound of the plant as it is now (a
        # heavier deck nearer its mode: more gain at the lines): each restart halves the feedforward's step
        k.set_parameters(mu=k.parameter("mu") * RESTART_STEP)
        k.restart(self._design_arrays)
        return d

    @property
    def step_scale(self) -> float:
        """The feedforward step now over the one the controller was built with (halved at each restart)."""
        return 1.0 if not self._mu_start else self.kernel.parameter("mu") / self._mu_start

    def _reset_online(self) -> None:
        """Online identification back to its start: the initial model, the lowest noise level, no history."""
        if not self.online.on:
            return
        # the initial model is trusted until the errors say otherwise: the lowest noise level
        step = self.online.mu_min if self.online.scheme == "cleaned" else self.online.mu
        self.kernel.reset_online(self.path.fir, self.online.min_gain2, step)
        self._actuators = [ActuatorHealth() for _ in range(self.n_act)]
        self._refits_judged = self._refits_scaled = 0
        self._row_reference = self.kernel.view("sp").copy()

    @property
    def uses_path_model(self) -> bool:
        """Whether the path model acts on the control: a filtered reference or model-based feedback."""
        return self.filtered or self.fb_law != FeedbackLaw.NONE

    @property
    def online_active(self) -> bool:
        """Online identification is on and not paused."""
        return self.online.on and self.kernel.online_active

    def set_online_active(self, active: bool) -> None:
        """Pause (no noise, the model held as it is) or resume online identification (3D view's switch)."""
        if not self.online.on:
            raise ValueError(f"{self.name!r} was built without online path identification (online_path = 'off')")
        self.kernel.set_online_active(active)

    def refresh_from_online(self) -> str | None:
        """Redesign what the path model shapes beyond the filtered reference (which uses the online model at
        once) from the model identified online: None when there is nothing to redesign, else "accepted" or
        "rejected: WHY" (the old design stays).  Called by the simulation loop at a bounded rate."""
        return None

    def supervise_actuators(self) -> list[tuple[int, str]]:
        """Actuator fault detection and isolation (:mod:`.actuator_health`) from the online model as it is
        now: isolate an actuator whose path is gone, take back one that moves the structure again.  Called by
        the simulation loop between blocks.  Returns the (actuator, "isolate" | "restore") decisions taken;
        none without online identification, while it is paused, or once diverged."""
        if not self.online.on or not self.online_active or self.diverged:
            return []
        k = self.kernel
        sp, w = k.view("sp"), k.view("w").reshape(self.n_act, -1)
        events = []
        for m, (lvl, g) in enumerate(zip(*path_gains(sp, self.path.fir), strict=True)):
            what = decide(self._actuators[m], lvl, g, self.n_samples)
            if what == "isolate":
                k.isolate_actuator(m, True)
                sp[:, m, :] = 0.0  # the model says what the plant does: nothing (the probe relearns it)
                w[m] = 0.0  # frozen there while isolated: a restored actuator starts from rest
            elif what == "restore":
                k.isolate_actuator(m, False)
            if what is not None:
                events.append((m, what))
        if events:  # a known change of the plant: its levels now are the new normal the noise is scheduled on
            k.reset_online_floors()
        if all(h.isolated for h in self._actuators):  # nothing sane is left to control with: stop, as the kernels do
            k.stop(DivergenceReason.ALL_ACTUATORS_ISOLATED)
        return events

    def supervise_sensors(self) -> list[tuple[int, float]]:
        """Sensor gain faults through the online model (:mod:`.sensor_health`), judged once per least-squares
        refit (the model it gives is the one good enough to compare rows on) against the model of the last
        judgement (the offline one at first): a sensor whose row alone was scaled is isolated for good.
        Returns the (sensor, gain dB) isolated now; none without online identification and sensor screening,
        once diverged, or between refits."""
        if not self.online.on or not self.watchdog.isolate_sensors or self.diverged:
            return []
        refits = int(self.kernel.online_state()["refits"])
        if refits <= self._refits_judged:
            return []
        self._refits_judged = refits
        sp = self.kernel.view("sp")
        in_service = [not h["isolated"] for h in self.sensor_health()]
        found = gain_fault(sp, self._row_reference, in_service)
        if found is None:
            self._row_reference = sp.copy()  # the plant as it is now is the reference of the next judgement
            return []
        self.kernel.isolate_sensor(found[0], SensorIsolation.GAIN)
        return [found]

    def normalise_steps(self) -> np.ndarray | None:
        """The feedforward step of each reference tied to the online model's gain at its frequency
        (:mod:`.step_scaling`, ``online.normalise_step``), once per least-squares refit: the scale of each
        reference (R,) set now, None when off, once diverged, or between refits.  Only the sensors and
        actuators in service count in both models' gains (an isolated actuator's zeroed column is not a fall
        of the path's gain)."""
        if not self.online.normalise_step or self.diverged:
            return None
        k = self.kernel
        refits = int(k.online_state()["refits"])
        if refits <= self._refits_scaled:
            return None
        self._refits_scaled = refits
        rows = np.array([not h["isolated"] for h in self.sensor_health()] or [True] * self.n_err)
        cols = np.array([not h.isolated for h in self._actuators])
        model, initial = k.view("sp")[rows][:, cols], self.path.fir[rows][:, cols]
        scales, _ = step_scales(model, initial, k.view("rbuf"))
        k.write({"qs": scales})
        return scales

    @property
    def reference_step_scales(self) -> np.ndarray:
        """Each reference's feedforward step over the controller's own (R,): 1 unless :meth:`normalise_steps`
        rescaled it; empty without a feedforward rule."""
        return self.kernel.view("qs").copy()

    def actuator_health(self) -> list[dict[str, Any]]:
        """Per actuator: ``isolated`` (now), ``level_db`` and ``gain`` (the latest column level and gain
        against the offline-identified path), ``isolations``, ``first_isolated`` and ``last_change`` (sample
        indices from switch-on, None when never), ``reason``; empty without online identification."""
        return [h.as_dict() for h in self._actuators]

    def online_model(self) -> ControlPath | None:
        """A copy of the path model as identified online so far, None without online identification."""
        if not self.online.on:
            return None
        return ControlPath(fir=self.kernel.view("sp").copy())

    def online_status(self) -> dict[str, float] | None:
        """Online identification now: ``noise_v`` (rms per actuator, V), ``noise_db`` (power relative to the
        full level), ``model_noise`` (the model's estimate of the noise's mean square at the sensors),
        ``modelling_error`` and ``control_error`` (fast mean squares of f and e - Ŝ v, per sensor) with their
        ``floors``, ``excess`` (ρ), ``step`` (normalised modelling step), ``refits`` (least-squares refits so far),
        ``refit_samples`` (the last one's record) and ``refit_running`` (a refit's solve in progress beside the
        loop); None without online identification."""
        if not self.online.on:
            return None
        o = self.kernel.online_state()
        g2 = o.pop("noise_gain2")
        if not self.online_active:  # paused: no noise
            g2 = 0.0
        return dict(
            active=self.online_active,
            noise_v=math.sqrt(g2) * self.online.noise_v,
            noise_db=10.0 * math.log10(g2) if g2 > 0 else -math.inf,
            **o,
        )

    def arm_watchdog(self, mean_square: float, per_sensor=None) -> None:
        """Give the watchdog the error level with control off (mean square per sensor, > 0).

        Without it the level is taken from the first ``watchdog.window`` samples after the start, which a
        controller that goes unstable at once has already inflated; a closed loop knows the level from its
        control-off window and should say so.  ``per_sensor`` (L,), each sensor's own control-off mean
        square, is the reference of the sensor health screening (``watchdog.isolate_sensors``).
        """
        ms = check_float("mean_square", mean_square, 0.0, low_open=True)
        per = None
        if per_sensor is not None and self.watchdog.isolate_sensors:
            per = check_array("per_sensor", per_sensor, shape=(self.n_err,))
            if not np.all(per > 0):
                raise ValueError(f"per_sensor must hold {self.n_err} mean squares > 0, got {per.tolist()}")
        self.kernel.arm_watchdog(ms, per)

    # ---- inspection -----------------------------------------------------------------------------------
    @property
    def taps(self) -> int:
        return self.kernel.taps

    @property
    def weights(self) -> np.ndarray:
        """Copy of the adaptive FIR weights, shape (M, R, taps) (empty taps for pure feedback)."""
        return self.kernel.section("w").reshape(self.n_act, self.n_refs, self.taps).copy()

    def sensor_health(self) -> list[dict[str, Any]]:
        """Per error sensor: ``isolated`` (now), ``reason`` (of the last isolation), ``isolations`` (count),
        ``first_isolated`` and ``last_change`` (sample indices, None when never); empty without health
        monitoring (``watchdog.isolate_sensors``)."""
        return self.kernel.sensor_rows()

    @property
    def n_samples(self) -> int:
        """Samples adapted so far."""
        return self.kernel.n_samples

    @property
    def diverged(self) -> bool:
        return self.kernel.diverged

    @property
    def divergence(self) -> Divergence | None:
        d = self.kernel.divergence()
        return None if d is None else Divergence(index=d[0], reason=d[2])

    def filtered_reference(self) -> np.ndarray:
        """Copy of the newest filtered reference x'_{l,m,r} (L, M, R) of the last drive (empty when the
        controller filters none): the path model applied to the reference, by its FIR or its complex gain."""
        return self.kernel.section("xf").reshape(-1, self.n_act, self.n_refs, max(self.taps, 1))[..., 0].copy()

    @property
    def feedforward_output(self) -> np.ndarray:
        """Feedforward part y_F (M,) of the last drive."""
        return self.kernel.section("yff").copy()

    @property
    def feedback_output(self) -> np.ndarray:
        """Feedback part (M,) of the last drive (sliding-mode or MPSMC), before limits."""
        return self.kernel.section("yfb").copy()

    def describe(self) -> dict[str, Any]:
        """JSON-ready description: name, sizes, parameters, limits."""
        return dict(
            name=self.name,
            n_refs=self.n_refs,
            n_act=self.n_act,
            n_err=self.n_err,
            filtered=self.filtered,
            params=asdict(self.params),
            limits=None if self.limits is None else list(self.limits),
            online=asdict(self.online) if self.online.on else None,
        )

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in asdict(self.params).items())
        return f"{type(self).__name__}(R={self.n_refs}, M={self.n_act}, L={self.n_err}, {args})"


_F64 = np.dtype(np.float64)


def _coerce(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.size != shape[0]:
        raise ValueError(f"{name} must have {shape[0]} element(s), got shape {arr.shape}")
    return np.ascontiguousarray(arr.reshape(shape))


def _limits(limit) -> tuple[float, float] | None:
    if limit is None:
        return None
    if np.ndim(limit) == 0:
        v = check_float("limit", limit.item() if isinstance(limit, np.ndarray) else limit, 0.0, low_open=True)
        return (-v, v)
    lo_hi = check_array("limit", limit, shape=(2,))
    if not lo_hi[0] < lo_hi[1]:
        raise ValueError(f"limit must be (low, high) with low < high, got ({lo_hi[0]:g}, {lo_hi[1]:g})")
    return float(lo_hi[0]), float(lo_hi[1])
