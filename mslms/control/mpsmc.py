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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kernels as K
from .base import Controller, Params, pfield
from .lms import LMSParams
from .paths import ARXModel
from .registry import register


@dataclass(frozen=True)
class MPSMCDesign:
    """Everything eq. 17-24 produce for one model, alpha, N and λ.

    Attributes
    ----------
    A, B : ndarray, shapes (n, n), (n, M)
        Error-state model (eq. 16).
    Ahat, Bhat, Dhat : ndarray, shapes (nz, nz), (nz, M), (nz, n)
        Augmented model (eq. 17-18), nz = n + M.
    G : ndarray, shape (L, nz)
        Sliding surface (eq. 19).
    P, H, Lmat : ndarray, shapes (N L, nz), (N L, N M), (N L, N nz)
        Prediction matrices (eq. 22).
    lam_abs : float
        The absolute λ used.
    Kz, Kd : ndarray, shapes (M, nz), (M, n)
        Precomputed gain rows of eq. 24 (Kd for the held disturbance estimate of eq. 26).
    Kp : ndarray, shape (M, N, L)
        Gain rows of eq. 24 for a predicted disturbance sequence: ``Kp[:, i, l]`` multiplies the
        prediction of sensor l's lumped disturbance i steps ahead (d_{j+i}); summed over i it is the
        first L columns of Kd.
    n_error_lags : int
    """

    A: np.ndarray
    B: np.ndarray
    Ahat: np.ndarray
    Bhat: np.ndarray
    Dhat: np.ndarray
    G: np.ndarray
    P: np.ndarray
    H: np.ndarray
    Lmat: np.ndarray
    lam_abs: float
    Kz: np.ndarray
    Kd: np.ndarray
    Kp: np.ndarray
    n_error_lags: int


def design_mpsmc(model: ARXModel, alpha: float, horizon: int, lam: float, input_leak: float = 0.0) -> MPSMCDesign:
    """Build eq. 17-22 and the eq. 24 gain rows for ``model`` (see the module docstring).

    ``input_leak`` κ makes the input recursion U_j = (1 - κ) U_{j-1} + ΔU_j (κ = 0: eq. 17-18); the
    augmented model carries it, so the design stays exact.
    """
    A, B, nae = model.error_state_space(min_error_lags=2)
    n, M = B.shape
    L, N = model.n_err, horizon
    nz = n + M
    keep = 1.0 - input_leak
    Ahat = np.block([[A, keep * B], [np.zeros((M, n)), keep * np.eye(M)]])
    Bhat = np.vstack([B, np.eye(M)])
    Dhat = np.vstack([np.eye(n), np.zeros((M, n))])
    G = np.zeros((L, nz))
    G[:, :L] = alpha * np.eye(L)  # alpha e_j
    G[:, L : 2 * L] = np.eye(L)  # + e_{j-1}
    powers = [np.eye(nz)]
    for _ in range(N):
        powers.append(powers[-1] @ Ahat)
    P = np.vstack([G @ powers[i] for i in range(1, N + 1)])
    H = np.zeros((N * L, N * M))
    Lmat = np.zeros((N * L, N * nz))
    for i in range(N):
        for c in range(i + 1):
            H[i * L : (i + 1) * L, c * M : (c + 1) * M] = G @ powers[i - c] @ Bhat
            Lmat[i * L : (i + 1) * L, c * nz : (c + 1) * nz] = G @ powers[i - c]
    HtH = H.T @ H
    scale = np.trace(HtH) / (N * M)
    if not scale > 0.0:
        raise ValueError(
            f"horizon={N} does not reach the control path's response (H = 0): the path delay is "
            f"at least N samples; increase horizon"
        )
    lam_abs = lam * scale
    reg = HtH + lam_abs * np.eye(N * M)
    if np.linalg.cond(reg) > 1e12:
        raise ValueError(f"lam={lam:g} leaves HᵀH + λI singular for this model and horizon={N}; use lam > 0")
    gain = np.linalg.solve(reg, H.T)[:M]  # e₁ᵀ (HᵀH + λI)⁻¹ Hᵀ, first M rows
    Ld = Lmat @ np.kron(np.ones((N, 1)), Dhat)  # L (1_N ⊗ D̂): the held disturbance estimate
    # L (I_N ⊗ D̂) keeps one block per horizon step; only the first L rows of the input-output error state
    # carry a disturbance (the other rows are exact shifts), so only those columns are kept
    Lp = (Lmat @ np.kron(np.eye(N), Dhat)).reshape(N * L, N, n)[:, :, :L]
    return MPSMCDesign(
        A=A,
        B=B,
        Ahat=Ahat,
        Bhat=Bhat,
        Dhat=Dhat,
        G=G,
        P=P,
        H=H,
        Lmat=Lmat,
        lam_abs=lam_abs,
        Kz=gain @ P,
        Kd=gain @ Ld,
        Kp=np.einsum("mr,ril->mil", gain, Lp),
        n_error_lags=nae,
    )


@dataclass(frozen=True, kw_only=True)
class MPSMCParams(Params):
    alpha: float = pfield(2.0, low=0.0, low_open=True, doc="sliding surface s = alpha e_j + e_{j-1}")
    horizon: int = pfield(10, low=1, doc="receding horizon N (samples)")
    lam: float = pfield(0.1, low=0.0, doc="input-change weight λ relative to trace(HᵀH)/(N M)")
    na: int = pfield(4, low=0, doc="ARX error lags when the model is fitted from the path")
    nb: int = pfield(4, low=1, doc="ARX input lags when the model is fitted from the path")
    input_leak: float = pfield(
        0.0, low=0.0, high=1.0, high_open=True, doc="leak of the feedback input, U_j = (1 - leak) U_{j-1} + dU_j"
    )
    predictor: str = pfield(
        "hold",
        choices=("hold", "ar"),
        doc="disturbance over the horizon: 'hold' = eq. 26 (the paper), 'ar' = online AR linear predictor",
    )
    predictor_order: int = pfield(12, low=1, doc="AR predictor order p per error sensor (2 per spectral line)")
    predictor_mu: float = pfield(
        0.1, low=0.0, high=2.0, low_open=True, high_open=True, doc="NLMS step of the AR predictor"
    )


class _MPSMCBase(Controller):
    fb_law = K.FB_MPSMC
    _predictor_delta = 1e-12  # NLMS regularisation: negligible against any disturbance above ~1e-5 units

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
        self.design = design_mpsmc(model, p.alpha, p.horizon, p.lam, p.input_leak)
        self._n_error_lags = self.design.n_error_lags
        d = self.design
        arrays = {K.S_A: d.A, K.S_B: d.B, K.S_KZ: d.Kz, K.S_KD: d.Kd}
        if p.predictor == "ar":
            self._predictor_kind = K.PRED_AR
            pc = np.zeros((self.n_err, p.predictor_order))
            pc[:, 0] = 1.0  # start from the hold: a constant disturbance is never adapted away from it
            arrays |= {K.S_KP: d.Kp, K.S_PC: pc}
        return arrays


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
    ff_rule = K.FF_LMS
