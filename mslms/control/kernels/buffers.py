"""The Python side of a controller's kernel buffers: built from sizes and modes, read and written by name.

Everything outside the kernel package goes through :class:`KernelBuffers` (a controller holds one as
``kernel``); nothing else indexes the integer buffer or slices the float one, so the layout of
:mod:`.layout` can change without its users noticing.  Sections are named by the fields of
:class:`~.layout.State` (``"w"``, ``"sp"``, ``"A"``, ...).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from . import layout as Lo
from .blocks import run_block
from .codes import (
    DIVERGENCE_TEXT,
    SENSOR_ISOLATION_TEXT,
    DivergenceReason,
    FeedbackLaw,
    FeedforwardRule,
    OnlineScheme,
    Predictor,
    RefitStage,
)
from .supervision import Supervision
from .tick import update

#: the sections a reset zeroes (weights, histories, the state of every concern); parameters, the path model
#: of a fixed-path controller and the design stay
STATE_SECTIONS = (
    "ow",
    "w",
    "rbuf",
    "xf",
    "eprev",
    "y",
    "yff",
    "yfb",
    "sat",
    "s",
    "E",
    "Eold",
    "U",
    "dh",
    "px",
    "xo",
    "xfo",
    "vh",
    "hw",
    "eo",
    "ah",
    "phw",  # the phasor gains are computed again from the model at the first sample
    "syst",  # the tachometer-synchronous lines start again from the nominal speed
    "dz",
)
#: the parameter slots by the name a caller sets them with (:meth:`KernelBuffers.set_parameters`)
PARAMETERS = dict(
    mu=Lo.P_MU,
    leakage=Lo.P_LEAK,
    alpha=Lo.P_ALPHA,
    gain=Lo.P_GAIN,
    epsilon=Lo.P_EPS,
    delta=Lo.P_DELTA,
    low=Lo.P_LO,
    high=Lo.P_HI,
    weight_limit=Lo.P_WLIM,
    growth=Lo.P_GROWTH2,
    fast_coef=Lo.P_FASTC,
    drive_limit=Lo.P_DRVLIM,
    predictor_mu=Lo.P_PMU,
    predictor_delta=Lo.P_PDELTA,
    input_keep=Lo.P_UKEEP,
    stuck_samples=Lo.P_STUCKN,
    recover_samples=Lo.P_RECOVN,
    isolate_ratio=Lo.P_ISOLR,
)
_INDEX = {name: i for i, name in enumerate(Lo.State._fields)}


def _member(enum, value, what):
    try:
        return enum(value)
    except ValueError:
        valid = ", ".join(f"{m.name} ({int(m)})" for m in enum)
        raise ValueError(f"{what} must be one of {valid}, got {value!r}") from None


class KernelBuffers(Supervision):
    """A controller's integer and float buffers, and the named ways to read and write them.

    Parameters
    ----------
    n_act, n_refs, n_err : int
        Actuators M, references R, error sensors L.
    taps : int
        Feedforward FIR taps T (0 without feedforward).
    model_taps : int
        Taps of the path model Ls (1 when none is used).
    ref_history : int
        Reference history kept, H.
    ff_rule, fb_law : FeedforwardRule, FeedbackLaw
    filtered : bool
        The feedforward adapts on the filtered reference.
    error_state, error_lags : int
        MPSMC's error-state size n and its error lags (0 without MPSMC).
    limits : bool
        Output limits are on.
    predictor : Predictor
    predictor_order, horizon, n_lines : int
        The AR/fixed predictor's order p and horizon N; the lines law's number of lines K.
    watchdog_window : int
        Samples over which the watchdog takes its reference level when not armed.
    isolate_sensors : bool
        Sensor health screening.
    online : OnlineScheme
    online_seed, cancel_taps, refit_window : int
        The probe's seed; the cancelling filter's taps; the refit's record (0: no refit).
    refit_weights : bool
        The refit also takes the feedforward weights' step.
    phasor_pairs : int
        Reference sine/cosine pairs filtered by the path's complex gain (0: the FIR).
    line_sync : int
        The lines law synchronised to the tachometer: the speed points of its Kalman gain's schedule (0: the
        lines turn at fixed frequencies).
    """

    def __init__(
        self,
        *,
        n_act: int,
        n_refs: int,
        n_err: int,
        taps: int,
        model_taps: int,
        ref_history: int,
        ff_rule: int,
        fb_law: int,
        filtered: bool,
        error_state: int = 0,
        error_lags: int = 0,
        limits: bool = False,
        predictor: int = Predictor.HOLD,
        predictor_order: int = 0,
        horizon: int = 0,
        n_lines: int = 0,
        watchdog_window: int = 0,
        isolate_sensors: bool = False,
        online: int = OnlineScheme.OFF,
        online_seed: int = 0,
        cancel_taps: int = 0,
        refit_window: int = 0,
        refit_weights: bool = False,
        phasor_pairs: int = 0,
        line_sync: int = 0,
    ):
        ib = np.zeros(Lo.N_INT, dtype=np.int64)
        ib[Lo.I_M], ib[Lo.I_R], ib[Lo.I_T], ib[Lo.I_L] = n_act, n_refs, taps, n_err
        ib[Lo.I_LS], ib[Lo.I_H] = model_taps, ref_history
        ib[Lo.I_FF] = _member(FeedforwardRule, ff_rule, "ff_rule")
        ib[Lo.I_FB] = _member(FeedbackLaw, fb_law, "fb_law")
        ib[Lo.I_FILT] = int(bool(filtered))
        ib[Lo.I_N], ib[Lo.I_NAE] = error_state, error_lags
        ib[Lo.I_HAS_LIM] = int(bool(limits))
        ib[Lo.I_PRED] = _member(Predictor, predictor, "predictor")
        ib[Lo.I_PORD], ib[Lo.I_HOR], ib[Lo.I_NLINE] = predictor_order, horizon, n_lines
        ib[Lo.I_NREFMAX] = watchdog_window
        ib[Lo.I_HLTH] = int(bool(isolate_sensors))
        ib[Lo.I_ONL] = _member(OnlineScheme, online, "online")
        ib[Lo.I_OSEED], ib[Lo.I_OTH], ib[Lo.I_OACT] = online_seed, cancel_taps, 1
        ib[Lo.I_OWIN], ib[Lo.I_OJUMP] = refit_window, int(bool(refit_weights))
        ib[Lo.I_PHP] = phasor_pairs
        ib[Lo.I_LSYNC] = line_sync
        # sizes and modes first: the float layout follows from them (layout._shapes, its one definition)
        self.shapes = dict(zip(Lo.State._fields, Lo.section_shapes(ib), strict=True))
        offsets = np.zeros(Lo.N_SECTIONS + 1, dtype=np.int64)
        offsets[1:] = np.cumsum([math.prod(shape) for shape in self.shapes.values()])
        ib[Lo.I_OFF : Lo.I_OFF + Lo.N_SECTIONS + 1] = offsets
        self.ib = ib
        self.fb = np.zeros(int(offsets[-1]), dtype=np.float64)
        self.section("qs")[:] = 1.0  # every reference at the controller's own step
        self.bias_mask: np.ndarray | None = None  # the sensors screened for a bias (None: all)

    # ---- sections ---------------------------------------------------------------------------------------
    def section(self, name: str) -> np.ndarray:
        """The float section ``name`` (a field of :class:`~.layout.State`) as a flat view."""
        try:
            s = _INDEX[name]
        except KeyError:
            raise KeyError(f"no kernel section {name!r}; valid: {', '.join(_INDEX)}") from None
        return self.fb[self.ib[Lo.I_OFF + s] : self.ib[Lo.I_OFF + s + 1]]

    def view(self, name: str) -> np.ndarray:
        """The float section ``name`` as a view of its shape (:func:`~.layout._shapes`)."""
        return self.section(name).reshape(self.shapes[name])

    def write(self, arrays: Mapping[str, np.ndarray]) -> None:
        """Write each array (any shape with the section's size) into the section of its name."""
        for name, a in arrays.items():
            sec = self.section(name)
            if np.size(a) != sec.size:
                raise ValueError(f"kernel section {name!r} holds {sec.size} values, got {np.shape(a)}")
            sec[:] = np.ravel(a)

    def set_parameters(self, **values: float) -> None:
        """Set parameter slots by name (:data:`PARAMETERS`)."""
        par = self.section("par")
        for name, v in values.items():
            if name not in PARAMETERS:
                raise KeyError(f"no kernel parameter {name!r}; valid: {', '.join(PARAMETERS)}")
            par[PARAMETERS[name]] = v

    def parameter(self, name: str) -> float:
        return float(self.section("par")[PARAMETERS[name]])

    def set_online_settings(self, settings: Mapping[str, float]) -> None:
        """Online identification's settings by name (:data:`~.layout.ONLINE_SETTINGS`), every one of them."""
        if set(settings) != set(Lo.ONLINE_SETTINGS):
            raise KeyError(f"online settings must be exactly {sorted(Lo.ONLINE_SETTINGS)}, got {sorted(settings)}")
        osp = self.section("os")
        for name, v in settings.items():
            osp[Lo.ONLINE_SETTINGS[name]] = v

    # ---- the entry points -------------------------------------------------------------------------------
    def tick_kernel(self):
        """``(fn, ib, fb)``: the compiled fused tick and the buffers, for a compiled simulation loop."""
        return update, self.ib, self.fb

    def run_block(self, r, d, fir, yh, y_out, e_out, w_out, record_every: int, k0: int) -> int:
        """:func:`~.blocks.run_block` on these buffers; weight rows written."""
        return run_block(self.ib, self.fb, r, d, fir, yh, y_out, e_out, w_out, record_every, k0)

    # ---- state ------------------------------------------------------------------------------------------
    def reset(self, design: Mapping[str, np.ndarray]) -> None:
        """Zero weights, histories and counters (:data:`STATE_SECTIONS`), re-arm the watchdog and the sensor
        screening (keeping their control-off levels); an adaptive predictor restarts from ``design["pc"]``;
        every reference's step scale back to 1."""
        for name in STATE_SECTIONS:
            self.section(name)[:] = 0.0
        if "pc" in design:
            self.section("pc")[:] = np.ravel(design["pc"])
        self.section("qs")[:] = 1.0
        par = self.section("par")
        par[Lo.P_MSF] = par[Lo.P_MSREF] = 0.0
        for i in (Lo.I_DIV, Lo.I_DIVK, Lo.I_DIVWHY, Lo.I_K, Lo.I_NREF, Lo.I_NISO):
            self.ib[i] = 0
        hl = self.view("hl")
        ref = hl[:, Lo.H_REF].copy()  # the control-off levels the loop gave stay
        hl[:] = 0.0
        hl[:, Lo.H_LAST] = np.nan  # no reading yet: the first one cannot repeat it
        hl[:, Lo.H_REF] = ref
        if self.bias_mask is not None and hl.shape[0]:
            hl[~self.bias_mask, Lo.H_BIAS] = -1.0  # not screened for a bias

    def set_bias_sensors(self, mask: np.ndarray) -> None:
        """Screen only the sensors ``mask`` (L,) marks for a bias (the others' bias slot held at -1, through
        every reset)."""
        self.bias_mask = np.asarray(mask, dtype=bool)
        hl = self.view("hl")
        if hl.shape[0]:
            hl[~self.bias_mask, Lo.H_BIAS] = -1.0

    def reset_online(self, fir: np.ndarray, noise_gain2: float, step: float) -> None:
        """Online identification back to its start: the model ``fir`` (L, M, Ls), the noise at power gain
        ``noise_gain2`` of its full level, the modelling step ``step``; every counter zero."""
        self.section("sp")[:] = np.ravel(fir)
        osp = self.section("os")
        osp[Lo.O_FIRST_STATE :] = 0.0
        osp[Lo.O_G2] = noise_gain2
        osp[Lo.O_MUS] = step
        osp[Lo.O_CSC] = 1.0
        osp[Lo.O_S2] = float(np.sum(np.square(fir))) / fir.shape[0]

    def arm_watchdog(self, mean_square: float, per_sensor: np.ndarray | None = None) -> None:
        """The watchdog's reference level (the control-off mean square) and, with sensor screening, each
        sensor's own (L,), at which its fast mean square also starts."""
        par = self.section("par")
        par[Lo.P_MSREF] = par[Lo.P_MSF] = mean_square
        self.ib[Lo.I_NREF] = self.ib[Lo.I_NREFMAX]
        hl = self.view("hl")
        if per_sensor is not None and hl.shape[0]:
            hl[:, Lo.H_REF] = per_sensor
            hl[:, Lo.H_MS] = per_sensor

    def fix_predictor(self, coefficients: np.ndarray) -> None:
        """Freeze MPSMC's disturbance predictor at ``coefficients`` (L, p) of a fixed linear predictor (an AR
        or fixed predictor's order p): what loop analysis assumes when it analyses an adapting one."""
        pc = self.view("pc")
        if np.shape(coefficients) != pc.shape or self.predictor not in (Predictor.AR, Predictor.FIXED):
            raise ValueError(f"fix_predictor needs an AR or fixed predictor and {pc.shape} coefficients")
        self.ib[Lo.I_PRED] = Predictor.FIXED
        pc[:] = coefficients

    @property
    def online_active(self) -> bool:
        return bool(self.ib[Lo.I_OACT])

    def set_online_active(self, active: bool) -> None:
        self.ib[Lo.I_OACT] = int(bool(active))

    # ---- reading ----------------------------------------------------------------------------------------
    @property
    def taps(self) -> int:
        return int(self.ib[Lo.I_T])

    @property
    def n_samples(self) -> int:
        """Samples adapted so far."""
        return int(self.ib[Lo.I_K])

    @property
    def predictor(self) -> Predictor:
        return Predictor(int(self.ib[Lo.I_PRED]))

    @property
    def predictor_order(self) -> int:
        return int(self.ib[Lo.I_PORD])

    @property
    def diverged(self) -> bool:
        return bool(self.ib[Lo.I_DIV])

    def divergence(self) -> tuple[int, DivergenceReason, str] | None:
        """(sample index, reason, the reason in words), None while running."""
        if not self.ib[Lo.I_DIV]:
            return None
        why = DivergenceReason(int(self.ib[Lo.I_DIVWHY]))
        return int(self.ib[Lo.I_DIVK]), why, DIVERGENCE_TEXT[why]

    def sensor_rows(self) -> list[dict]:
        """Per sensor of the health screening: isolated now, the last isolation's reason (words), isolations,
        the first isolation's and the last change's sample (None when never), the sample a bias was found at
        and the reading's mean at the end (None when none)."""
        out = []
        for row in self.view("hl"):
            n = int(row[Lo.H_NISO])
            out.append(
                {
                    "isolated": bool(row[Lo.H_STATUS]),
                    "reason": SENSOR_ISOLATION_TEXT.get(int(row[Lo.H_REASON])) if n else None,
                    "isolations": n,
                    "first_isolated": int(row[Lo.H_FIRST]) if n else None,
                    "last_change": int(row[Lo.H_CHANGE]) if n else None,
                    # a bias found (the sample) and removed: the reading's mean at the end
                    "bias_found": int(row[Lo.H_BIAS]) - 1 if row[Lo.H_BIAS] > 0 else None,
                    "bias": float(row[Lo.H_DC]) if row[Lo.H_BIAS] > 0 else None,
                }
            )
        return out

    def online_state(self) -> dict[str, float]:
        """Online identification's state by name: the noise's power gain, the levels, floors and excesses,
        the steps, the refits; ``refit_running`` while a refit's solve runs beside the loop."""
        o = self.section("os")
        return dict(
            noise_gain2=float(o[Lo.O_G2]),
            model_noise=float(o[Lo.O_PSV]),
            modelling_error=float(o[Lo.O_PF]),
            control_error=float(o[Lo.O_PE]),
            modelling_floor=float(o[Lo.O_FLF]),
            control_floor=float(o[Lo.O_FLE]),
            excess=float(o[Lo.O_RHO]),
            modelling_excess=float(o[Lo.O_RHOF]),
            control_step_scale=float(o[Lo.O_CSC]),
            step=float(o[Lo.O_MUS]),
            refits=int(o[Lo.O_NREFIT]),
            refit_samples=int(o[Lo.O_REFITK]),
            refit_running=bool(o[Lo.O_RS + Lo.RS_STAGE] != RefitStage.IDLE),
        )
