"""Model predictive sliding mode control, ``mpsmc`` (paper eq. 13-27, fig. 3), and ``mpsm-lms`` (fig. 5).

Error state.  Eq. 16 needs a state E the controller can form.  The realisation here is input-output: E_j
stacks the last errors and the last feedback inputs, and A, B come from an ARX model of the control path
(:meth:`ARXModel.error_state_space`), so E_{j+1} = A E_j + B U_j + d_j with every unmodelled effect
(the disturbance, the feedforward drive, model error) lumped into d_j.

Design, done once (eq. 17-22, 24):

    Z_j = [E_j; U_{j-1}],  Z_{j+1} = Â Z_j + B̂ ΔU_j + D̂ d_j,  Â = [[A, B], [0, I]], B̂ = [[B], [I]], D̂ = [[I], [0]]
    S_j = G Z_j,  G: s_l = alpha e_l,j + e_l,j-1   (alpha > 1 makes s = 0 a decaying error, e_j = -e_{j-1}/alpha)
    S→ = P Z_j + H ΔU→ + L D̂ d→      (P, H, L of eq. 22, horizon N)
    ΔU_j = -e₁ᵀ (HᵀH + λI)⁻¹ Hᵀ (P Z_j + L D̂ d→)  =  -(K_z Z_j + K_d d̂_{j-1})

with the disturbance estimate of eq. 27, d̂_{j-1} = E_j - A E_{j-1} - B U_{j-1}, held over the horizon
(eq. 26), so that K_d = e₁ᵀ(HᵀH + λI)⁻¹Hᵀ L (1_N ⊗ D̂).  Multichannel, e₁ᵀ selects the first M rows.

λ is scale-free: ``lam`` is relative to the mean diagonal of HᵀH, λ = lam trace(HᵀH) / (N M), so the same
``lam`` means the same trade-off on a plant whose gains are 1e-6 and on one whose gains are 1.

Sign convention e = d + S y: the model's B carries the path's sign, nothing is hard-coded.  The input
U is the feedback drive; with ``mpsm-lms`` the drive is y = y_F + U (the paper's y_F - y_C).

``predictor = "lines"`` (beyond the paper) is an output-disturbance (parallel-model, IMC) form instead: a
model X_t = A X_{t-1} + B U_t driven by the feedback U alone predicts the feedback's effect ŷ = C X, the
rest of the error, δ = e - ŷ (disturbance and feedforward), is tracked by a bank of oscillators at known
line frequencies (steady-state Kalman filter) and predicted over the horizon in closed form, and the cost
weighs U itself (no integrator).  See :func:`design_mpsmc_lines`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import loop_analysis
from .base import Controller, Params, pfield
from .kernels.codes import FeedbackLaw, FeedforwardRule, Predictor
from .lms import LMSParams
from .mpsmc_design import (  # noqa: F401  (the designs, importable from here as before)
    MPSMCDesign,
    MPSMCLinesDesign,
    design_mpsmc,
    design_mpsmc_lines,
    line_set,
    oscillator_bank,
)
from .paths import ARXModel
from .registry import register


@dataclass(frozen=True, kw_only=True)
class MPSMCParams(Params):
    alpha: float = pfield(2.0, low=0.0, low_open=True, doc="sliding surface s = alpha e_j + e_{j-1}")
    horizon: int = pfield(10, low=1, doc="receding horizon N (samples)")
    lam: float = pfield(0.1, low=0.0, doc="input-change weight λ relative to trace(HᵀH)/(N M)")
    na: int = pfield(4, low=0, doc="ARX error lags when the model is fitted from the path")
    nb: int = pfield(4, low=1, doc="ARX input lags when the model is fitted from the path")
    input_leak: float = pfield(
        0.0,
        low=0.0,
        high=1.0,
        high_open=True,
        doc="leak of the feedback input, U_j = (1 - leak) U_{j-1} + dU_j (unused by 'lines': no ΔU integrator)",
    )
    predictor: str = pfield(
        "hold",
        choices=("hold", "ar", "lines"),
        doc="disturbance over the horizon: 'hold' = eq. 26 (the paper), 'ar' = online AR linear predictor, "
        "'lines' = output-disturbance law with an oscillator bank at the known lines (lines_hz, fs_hz)",
    )
    predictor_order: int = pfield(12, low=1, doc="AR predictor order p per error sensor (2 per spectral line)")
    predictor_mu: float = pfield(
        0.1, low=0.0, high=2.0, low_open=True, high_open=True, doc="NLMS step of the AR predictor"
    )
    predictor_q: float = pfield(
        1e-6, low=0.0, low_open=True, doc="'lines': oscillator process noise relative to the measurement noise"
    )
    line_sync: str = pfield(
        "fixed",
        choices=("fixed", "tach"),
        doc="'lines': 'fixed' = the lines turn at their nominal frequencies; 'tach' = at the shaft's measured "
        "turn per sample (every line a shaft order, read from a tachometer reference pair), the Kalman gain "
        "scheduled over the scene's speed range",
    )


class _MPSMCBase(Controller):
    """MPSMC feedback (and MPSM-LMS).  Beside :class:`Controller`'s arguments, ``predictor = "lines"`` takes:

    Parameters
    ----------
    lines_hz : sequence of float, optional
        Line frequencies (Hz) of the disturbance the oscillator bank models (mesh harmonics, sidebands).
    feedforward_hz : sequence of float, optional
        The lines the feedforward cancels (the referenced harmonics): modelled, not predicted, so that the
        feedback leaves them to the LMS.  Ignored without a feedforward (``mpsmc``).
    fs_hz : float, optional
        Control rate, Hz.
    sync_reference : (int, int, float), optional
        With ``line_sync = "tach"``: the reference columns of a sine/cosine pair of the tachometer (its sine's,
        its cosine's) and the pair's frequency at the nominal speed, Hz (``lines_hz`` are at that speed).
    speed_range : (float, float), optional
        With ``line_sync = "tach"``: the lowest and highest shaft speed over the nominal one the run can
        reach (default (1, 1)); the Kalman gain is scheduled over it.
    fixed_hz : sequence of float, optional
        With ``line_sync = "tach"``: lines of ``lines_hz`` that keep their frequency whatever the shaft does
        (no shaft order, e.g. an accessory drive's): they turn at their own rate.  Ignored with fixed lines
        (every line is fixed then).

    Other predictors ignore them.
    """

    fb_law = FeedbackLaw.MPSMC
    _predictor_delta = 1e-12  # NLMS regularisation: negligible against any disturbance above ~1e-5 units

    def __init__(
        self,
        *args,
        lines_hz=None,
        feedforward_hz=None,
        fs_hz=None,
        sync_reference=None,
        speed_range=(1.0, 1.0),
        fixed_hz=None,
        **kwargs,
    ):
        self.lines_hz = None if lines_hz is None else tuple(float(f) for f in np.ravel(lines_hz))
        self.feedforward_hz = None if feedforward_hz is None else tuple(float(f) for f in np.ravel(feedforward_hz))
        self.fs_hz = None if fs_hz is None else float(fs_hz)
        self.sync_reference = sync_reference
        self.speed_range = speed_range
        self.fixed_hz = () if fixed_hz is None else tuple(float(f) for f in np.ravel(fixed_hz))
        super().__init__(*args, **kwargs)

    def _design(self):
        p = self.params
        model = self.model
        if model is None:
            if self.path is None:
                raise ValueError(
                    f"controller {self.name!r} needs a control-path model: pass model=ARXModel(...) "
                    "or path=ControlPath(...)"
                )
            model = self.path.to_arx(p.na, p.nb)
        if not isinstance(model, ARXModel):
            raise ValueError(f"model must be an ARXModel, got {type(model).__name__}")
        if (model.n_err, model.n_act) != (self.n_err, self.n_act):
            raise ValueError(
                f"model has shape (L={model.n_err}, M={model.n_act}), controller has (L={self.n_err}, M={self.n_act})"
            )
        self.model = model
        if p.predictor == "lines":
            return self._design_lines(model)
        return self._design_hold_ar(model)

    def _design_hold_ar(self, model: ARXModel) -> dict[int, np.ndarray]:
        p = self.params
        self.design = design_mpsmc(model, p.alpha, p.horizon, p.lam, p.input_leak)
        self._n_error_lags = self.design.n_error_lags
        d = self.design
        arrays = {"A": d.A, "B": d.B, "Kz": d.Kz, "Kd": d.Kd}
        if p.predictor == "ar":
            self._predictor_kind = Predictor.AR
            pc = np.zeros((self.n_err, p.predictor_order))
            pc[:, 0] = 1.0  # start from the hold: a constant disturbance is never adapted away from it
            arrays |= {"Kp": d.Kp, "pc": pc}
        return arrays

    def refresh_from_online(self):
        """MPSMC's ARX model and gains redesigned from the online FIR model, installed only when the feedback
        they give is predicted stable on that model (closed-loop spectral radius < 1) and the error state
        keeps its size; the controller's state is kept."""
        if not self.online_active:
            return None
        p = self.params
        online = self.online_model()
        old = (self.design, self.model, self._n_error_lags, getattr(self, "_predictor_kind", Predictor.HOLD))
        try:
            model = online.to_arx(p.na, p.nb)
            self.model = model
            arrays = self._design_lines(model) if p.predictor == "lines" else self._design_hold_ar(model)
            sizes = {s: a.size for s, a in arrays.items() if s != "pc"}
            if any(self.kernel.section(s).size != n for s, n in sizes.items()):
                raise ValueError("the redesigned error state has another size")
            rho = loop_analysis.spectral_radius(online, loop_analysis.controller_feedback(self))
            if not rho < 1.0:
                raise ValueError(f"predicted closed-loop spectral radius {rho:.4f} >= 1")
        except (ValueError, np.linalg.LinAlgError) as exc:
            self.design, self.model, self._n_error_lags, self._predictor_kind = old
            return f"rejected: {exc}"
        for s, a in arrays.items():
            if s != "pc":  # an adaptive predictor keeps what it learnt
                self.kernel.section(s)[:] = np.ravel(a)
        self._design_arrays = {**self._design_arrays, **arrays}
        return "accepted"

    def _design_lines(self, model: ARXModel) -> dict[int, np.ndarray]:
        p = self.params
        if self.lines_hz is None and self.feedforward_hz is None:
            raise ValueError(
                f"predictor='lines' for {self.name!r} needs lines_hz=[...] (Hz) and fs_hz=...; got no lines_hz"
            )
        if self.fs_hz is None:
            raise ValueError(f"predictor='lines' for {self.name!r} needs fs_hz= (the control rate, Hz); got none")
        lines, predicted = line_set(self.lines_hz or (), self.feedforward_hz, self.ff_rule != FeedforwardRule.NONE)
        sync = self._sync_pair() if p.line_sync == "tach" else None
        d = design_mpsmc_lines(
            model,
            p.alpha,
            p.horizon,
            p.lam,
            lines,
            predicted,
            p.predictor_q,
            self.fs_hz,
            sync_hz=None if sync is None else sync[2],
            speed_range=self.speed_range,
            fixed=None
            if sync is None
            else [bool(np.any(np.isclose(x, self.fixed_hz, rtol=0, atol=1e-6))) for x in lines],
        )
        self.design = d
        self._n_error_lags = d.n_error_lags
        self._predictor_kind = Predictor.LINES
        w = 2.0 * np.pi * d.lines_hz / d.fs_hz
        arrays = {
            "A": d.A,
            "B": d.B,
            "Kx": d.Kx,
            "Kdx": d.Kdx,
            "ocs": np.column_stack([np.cos(w), np.sin(w)]),
            "okg": d.ko,
        }
        if sync is not None:
            arrays |= {
                "lsy": np.column_stack([d.ratios, d.predicted.astype(float), d.fixed_turns]),
                "sys": np.array([sync[0], sync[1], 2.0 * np.pi * sync[2] / d.fs_hz]),
                "okgs": d.schedule,
                "Kdd": d.Kdd,
            }
        return arrays

    def _sync_pair(self) -> tuple[int, int, float]:
        """(sine column, cosine column, pair's nominal frequency) of ``sync_reference``, checked."""
        sr = self.sync_reference
        if sr is None:
            raise ValueError(
                f"line_sync='tach' for {self.name!r} needs sync_reference=(sine column, cosine column, pair Hz) "
                "of a tachometer reference pair (in a scene: reference.quadrature = true); got none"
            )
        try:
            cs, cc, hz = int(sr[0]), int(sr[1]), float(sr[2])
        except (TypeError, ValueError, IndexError):
            raise ValueError(f"sync_reference must be (sine column, cosine column, Hz), got {sr!r}") from None
        if not (0 <= cs < self.n_refs and 0 <= cc < self.n_refs and cs != cc):
            raise ValueError(
                f"sync_reference columns ({cs}, {cc}) must be two different reference columns in 0..{self.n_refs - 1}"
            )
        if not (np.isfinite(hz) and hz > 0.0):
            raise ValueError(f"sync_reference's frequency must be > 0 Hz, got {hz!r}")
        return cs, cc, hz

    def describe(self):
        out = super().describe()
        if self.params.predictor == "lines":
            out |= dict(
                lines_hz=self.design.lines_hz.tolist(), predicted=self.design.predicted.tolist(), fs_hz=self.fs_hz
            )
            if self.params.line_sync == "tach":
                out |= dict(
                    line_sync="tach",
                    sync_reference=list(self._sync_pair()),
                    speed_range=list(self.design.speed_range),
                    schedule_points=int(self.design.schedule.shape[0]),
                    fixed_hz=self.design.lines_hz[self.design.fixed].tolist(),
                )
        return out


@register
class MPSMC(_MPSMCBase):
    name = "mpsmc"
    summary = "model predictive sliding mode control (eq. 13-27) alone"
    Params = MPSMCParams


@dataclass(frozen=True, kw_only=True)
class MPSMLMSParams(LMSParams, MPSMCParams):
    filtered: bool = pfield(False, doc="filter the feedforward's reference through the path model")


@register
class MPSMLMS(_MPSMCBase):
    name = "mpsm-lms"
    summary = "model predictive sliding mode LMS (fig. 5): LMS feedforward + MPSMC feedback"
    Params = MPSMLMSParams
    ff_rule = FeedforwardRule.LMS
