"""Linear analysis of the MPSMC feedback loop: controller state space, closed-loop poles, sensitivity.

Unconstrained MPSMC (no drive limit hit) is a linear time-invariant map from the error e (L sensors) to its
feedback drive U (M actuators).  This module writes that map as a discrete state space built from an
:class:`~mslms.control.mpsmc.MPSMCDesign`, closes it around a plant model and reports what the loop does
before anything is run.

Timing (the library's, see :func:`mslms.control.run_signal`): at sample t the controller gives the drive
y_t from the errors up to e_{t-1}, the path gives e_t = d_t + Σ_i h_i y_{t-i} (tap 0 is the same sample),
then the controller adapts with e_t.  The controller is therefore strictly causal (J = 0) and

    e = d + P y,   y = C e,   e = (I - P C)^{-1} d = S d.

Controller state before the drive of sample t (the kernel's buffers, FB_MPSMC branch):

    ξ_t = [E_{t-1}; E_{t-2}; U_{t-1}; h_{t-1}]

with E the input-output error state (n), U the last feedback drive (M) and h (L, p) the history of
lumped disturbances of a linear predictor (absent for the paper's hold).  One tick:

    d̂ = E_{t-1} - A E_{t-2} - B U_{t-1}                       (eq. 27, n rows; only the first L non-zero)
    U_t = k U_{t-1} - Kz [E_{t-1}; U_{t-1}] - Kd d̂            (eq. 24 with the hold of eq. 26)
        = k U_{t-1} - Kz [E_{t-1}; U_{t-1}] - Kp Π h_t         (a fixed linear predictor, h_t = [d̂_L, h_{t-1}])
    E_t = A₀ E_{t-1} + B₀ U_t + I_e e_t                       (the shifts of A, B; e_t into the first slot)

A₀, B₀ are A, B with their first L rows (the model's prediction) zeroed: the error slots receive the
measurement, the other rows of E are exact shifts.  k = 1 - ``input_leak`` (1 in the paper: U is then an
integrator, the controller has a pole at z = 1).

The output-disturbance law (``predictor = "lines"``, :func:`mpsmc_lines_feedback`) has the state
ξ_t = [X_{t-1}; xf_{t-1}]: the parallel model and, per sensor, the filtered oscillator-bank estimate
made from e_{t-1}.

Frequencies are in Hz for a sampling rate ``fs_hz``; z = exp(j 2π f / fs).  numpy/scipy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.validation import check_array, check_float, check_int
from .base import Controller
from .decentralized import Decentralized
from .kernels.codes import FeedbackLaw, Predictor
from .mpsmc_design import MPSMCDesign, MPSMCLinesDesign, design_mpsmc, design_mpsmc_lines
from .paths import ARXModel, ControlPath

#: the λ grid of :func:`auto_lambda`: 1e-3 .. 1e6, four values per decade
LAMBDA_GRID = 10.0 ** np.arange(-3.0, 6.0 + 1e-9, 0.25)
#: the modulus margin :func:`auto_lambda` asks for (|S| <= 6 dB at every frequency)
MIN_MODULUS_MARGIN = 0.5
#: closed-loop poles this close to z = 1 are the DC mode (see :func:`split_dc_poles`), not counted as unstable
DC_POLE_TOL = 1e-5


# ---- discrete state space ------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class StateSpace:
    """x_{t+1} = F x_t + G u_t,  y_t = H x_t + J u_t.

    Attributes
    ----------
    F, G, H, J : ndarray, shapes (nx, nx), (nx, nu), (ny, nx), (ny, nu)
    """

    F: np.ndarray
    G: np.ndarray
    H: np.ndarray
    J: np.ndarray

    def __post_init__(self):
        nx = self.F.shape[0]
        if (
            self.F.shape != (nx, nx)
            or self.G.shape[0] != nx
            or self.H.shape[1] != nx
            or self.J.shape != (self.H.shape[0], self.G.shape[1])
        ):
            raise ValueError(
                f"inconsistent state-space shapes F{self.F.shape} G{self.G.shape} H{self.H.shape} J{self.J.shape}"
            )

    @property
    def n_states(self) -> int:
        return self.F.shape[0]

    @property
    def n_in(self) -> int:
        return self.G.shape[1]

    @property
    def n_out(self) -> int:
        return self.H.shape[0]

    def poles(self) -> np.ndarray:
        """Eigenvalues of F (complex, shape (nx,))."""
        return np.linalg.eigvals(self.F) if self.n_states else np.zeros(0, complex)

    def frequency_response(self, freqs_hz, fs_hz: float) -> np.ndarray:
        """H (zI - F)^{-1} G + J at z = exp(j 2π f / fs), shape (n_freq, ny, nu)."""
        z = _z(freqs_hz, fs_hz)
        out = np.broadcast_to(self.J.astype(complex), (z.size, self.n_out, self.n_in)).copy()
        if self.n_states:
            # one eigendecomposition for all frequencies where F is diagonalisable and well conditioned,
            # else a batched solve
            lam, V = np.linalg.eig(self.F)
            # a pole on the unit circle (MPSMC's integrator at z = 1, evaluated at f = 0) is approached from
            # just outside: the response there is its limit, not a singular matrix
            on_pole = np.min(np.abs(z[:, None] - lam[None, :]), axis=1) < 1e-9
            z = np.where(on_pole, z * (1.0 + 1e-9), z)
            if np.linalg.cond(V) < 1e8:
                Hv = self.H @ V
                Gv = np.linalg.solve(V, self.G)
                out += np.einsum("ik,fk,kj->fij", Hv, 1.0 / (z[:, None] - lam[None, :]), Gv)
            else:
                eye = np.eye(self.n_states)
                X = np.linalg.solve(z[:, None, None] * eye - self.F, np.broadcast_to(self.G, (z.size, *self.G.shape)))
                out += self.H @ X
        return out

    def simulate(self, u, x0=None) -> np.ndarray:
        """Response (n, ny) to an input record ``u`` (n, nu) from ``x0`` (default rest)."""
        u = np.asarray(u, float).reshape(len(u), -1)
        x = np.zeros(self.n_states) if x0 is None else np.asarray(x0, float).copy()
        y = np.empty((u.shape[0], self.n_out))
        for t in range(u.shape[0]):
            y[t] = self.H @ x + self.J @ u[t]
            x = self.F @ x + self.G @ u[t]
        return y


def _z(freqs_hz, fs_hz: float) -> np.ndarray:
    fs_hz = check_float("fs_hz", fs_hz, 0.0, low_open=True)
    f = np.atleast_1d(np.asarray(freqs_hz, float))
    return np.exp(2j * np.pi * f / fs_hz)


def block_diagonal(parts: list[StateSpace]) -> StateSpace:
    """The parallel, input- and output-separate stacking of ``parts`` (decentralised controllers)."""
    from scipy.linalg import block_diag

    return StateSpace(
        F=block_diag(*[p.F for p in parts]),
        G=block_diag(*[p.G for p in parts]),
        H=block_diag(*[p.H for p in parts]),
        J=block_diag(*[p.J for p in parts]),
    )


# ---- plant models ----------------------------------------------------------------------------------------
def fir_state_space(path: ControlPath) -> StateSpace:
    """A :class:`ControlPath` as a state space y (M) -> e (L): e_t = Σ_i fir[:, :, i] y_{t-i}.

    The state is the drive history [y_{t-1}; ...; y_{t-n+1}] (M (n-1)).
    """
    fir = path.fir
    L, M, n = fir.shape
    nx = M * (n - 1)
    F = np.zeros((nx, nx))
    G = np.zeros((nx, M))
    if nx:
        G[:M] = np.eye(M)
        F[M:, :-M] = np.eye(nx - M)
    H = np.concatenate([fir[:, :, i] for i in range(1, n)], axis=1) if n > 1 else np.zeros((L, 0))
    return StateSpace(F=F, G=G, H=H, J=fir[:, :, 0].copy())


def arx_state_space(model: ARXModel) -> StateSpace:
    """An :class:`ARXModel` as a state space y (M) -> e (L), built on its error-state realisation.

    The state is E_{t-1} of :meth:`ARXModel.error_state_space`: E_t = A E_{t-1} + B y_t and e_t is the first L
    rows of E_t, so e_t = A[:L] E_{t-1} + B[:L] y_t.
    """
    A, B, _ = model.error_state_space(min_error_lags=1)
    L = model.n_err
    return StateSpace(F=A, G=B, H=A[:L].copy(), J=B[:L].copy())


def plant_state_space(plant: ControlPath | ARXModel | StateSpace) -> StateSpace:
    """Any supported plant model as a :class:`StateSpace` (drive -> error)."""
    if isinstance(plant, StateSpace):
        return plant
    if isinstance(plant, ControlPath):
        return fir_state_space(plant)
    if isinstance(plant, ARXModel):
        return arx_state_space(plant)
    raise ValueError(f"plant must be a ControlPath, ARXModel or StateSpace, got {type(plant).__name__}")


# ---- the MPSMC feedback law --------------------------------------------------------------------------------
def hold_coefficients(n_err: int) -> np.ndarray:
    """Predictor coefficients (L, 1) of the paper's hold (eq. 26): d̂_{j+i} = d_{j-1}."""
    return np.ones((check_int("n_err", n_err), 1))


def prediction_matrix(coefficients, horizon: int) -> np.ndarray:
    """Π (N L, L p): the horizon predictions vec(x) from the disturbance history vec(h).

    Per sensor l, with h[l, 0] the newest lumped disturbance, x_1 = Σ_k c[l, k] h[l, k] and every later
    prediction is the same recursion run on the history with the earlier predictions pushed in front.
    vec(x) is ordered [x_1 (L); x_2 (L); ...; x_N (L)] (the stacked disturbance of eq. 22) and vec(h)
    row-major over (l, k).

    Parameters
    ----------
    coefficients : ndarray, shape (L, p)
    horizon : int
    """
    c = check_array("coefficients", coefficients, ndim=2)
    N = check_int("horizon", horizon)
    L, p = c.shape
    Pi = np.zeros((N * L, L * p))
    for l in range(L):
        hist = np.eye(p)  # rows: the current history in terms of h[l, :]
        for i in range(N):
            x = c[l] @ hist  # (p,)
            Pi[i * L + l, l * p : (l + 1) * p] = x
            hist = np.vstack([x[None], hist[:-1]])
    return Pi


def predictor_gain(design: MPSMCDesign) -> np.ndarray:
    """Kp (M, N L) = e₁ᵀ(HᵀH + λI)⁻¹Hᵀ L (I_N ⊗ D̂), restricted to the first L rows of each disturbance block.

    Uses ``design.Kp`` where the design provides it.
    """
    NM = design.H.shape[1]
    M = design.B.shape[1]
    N = NM // M
    n = design.A.shape[0]
    L = design.G.shape[0]
    kp = getattr(design, "Kp", None)
    if kp is not None:  # (M, N, L): Kp[:, i, l] weighs sensor l's prediction i steps ahead
        return np.asarray(kp).reshape(M, N * L)
    gain = np.linalg.solve(design.H.T @ design.H + design.lam_abs * np.eye(NM), design.H.T)[:M]
    full = gain @ design.Lmat @ np.kron(np.eye(N), design.Dhat)  # (M, N n)
    keep = (np.arange(N)[:, None] * n + np.arange(L)[None, :]).ravel()
    return full[:, keep]


def mpsmc_feedback(design: MPSMCDesign, coefficients=None) -> StateSpace:
    """The exact state space of the MPSMC feedback law, error e (L) -> feedback drive U (M).

    Parameters
    ----------
    design : MPSMCDesign
    coefficients : ndarray, shape (L, p), optional
        A fixed linear disturbance predictor (see :func:`prediction_matrix`); None is the paper's hold
        (eq. 26) with the design's Kd, exactly the kernel's arithmetic.  ``hold_coefficients(L)`` gives the
        same law through the predictor form.

    Returns
    -------
    StateSpace
        State [E_{t-1}; E_{t-2}; U_{t-1}; h_{t-1}] (2 n + M + L p), J = 0 (strictly causal).
    """
    A, B = design.A, design.B
    n, M = B.shape
    L = design.G.shape[0]
    Kz_E, Kz_U = design.Kz[:, :n], design.Kz[:, n:]
    p = 0 if coefficients is None else check_array("coefficients", coefficients, shape=(L, None)).shape[1]
    nh = L * p
    nx = 2 * n + M + nh
    iE, iO, iU, iH = slice(0, n), slice(n, 2 * n), slice(2 * n, 2 * n + M), slice(2 * n + M, nx)
    dh = np.zeros((n, nx))  # eq. 27 as a map of the state
    dh[:, iE] = np.eye(n)
    dh[:, iO] = -A
    dh[:, iU] = -B
    keep = float(design.Ahat[n, n]) if M else 1.0  # 1 - input leak: U_j = keep U_{j-1} + ΔU_j
    Hc = np.zeros((M, nx))
    Hc[:, iE] -= Kz_E
    Hc[:, iU] += keep * np.eye(M) - Kz_U
    hnew = np.zeros((nh, nx))
    if coefficients is None:
        Hc -= design.Kd @ dh
    else:
        for l in range(L):  # h_t[l] = [d̂_l, h_{t-1}[l, :p-1]]
            hnew[l * p] = dh[l]
            for k in range(1, p):
                hnew[l * p + k, 2 * n + M + l * p + k - 1] = 1.0
        Hc -= predictor_gain(design) @ prediction_matrix(coefficients, design.H.shape[1] // M) @ hnew
    A0, B0 = A.copy(), B.copy()
    A0[:L] = 0.0
    B0[:L] = 0.0
    F = np.zeros((nx, nx))
    F[iE, iE] = A0
    F[iO, iE] = np.eye(n)
    F[iH] = hnew
    F += np.vstack([B0, np.zeros((n, M)), np.eye(M), np.zeros((nh, M))]) @ Hc
    G = np.zeros((nx, L))
    G[:L] = np.eye(L)
    return StateSpace(F=F, G=G, H=Hc, J=np.zeros((M, L)))


def mpsmc_lines_feedback(design: MPSMCLinesDesign) -> StateSpace:
    """The exact state space of the output-disturbance MPSMC law (``predictor = "lines"``), e (L) -> U (M).

    With δ = e - C X and, per sensor, xf_l = xo_l + ko (δ_l - Ho xo_l), xo_l <- Φo xf_l, one tick is

        U_t = -Kx X_{t-1} - Kdx xf_{t-1}
        X_t = A X_{t-1} + B U_t
        xf_t = (I - ko Ho) Φo xf_{t-1} + ko (e_t - C X_t)

    (block diagonal over the sensors: Φo, Ho, ko act on each sensor's 2K oscillator states).

    Parameters
    ----------
    design : MPSMCLinesDesign

    Returns
    -------
    StateSpace
        State [X_{t-1}; xf_{t-1}] (n + 2 K L, xf sensor-major), J = 0 (strictly causal).
    """
    A, B, C = design.A, design.B, design.C
    n, M = B.shape
    L = C.shape[0]
    k2 = design.Ho.size
    eye = np.eye(L)
    Phib = np.kron(eye, design.Phio)
    Hb = np.kron(eye, design.Ho[None, :])  # (L, 2K L)
    kb = np.kron(eye, design.ko[:, None])  # (2K L, L)
    Kdx = design.Kdx.reshape(M, L * k2)
    Hc = np.hstack([-design.Kx, -Kdx])  # U_t as a map of ξ_t
    FX = np.hstack([A, np.zeros((n, L * k2))]) + B @ Hc  # X_t
    Fxf = np.hstack([np.zeros((L * k2, n)), (np.eye(L * k2) - kb @ Hb) @ Phib]) - kb @ C @ FX
    F = np.vstack([FX, Fxf])
    G = np.vstack([np.zeros((n, L)), kb])
    return StateSpace(F=F, G=G, H=Hc, J=np.zeros((M, L)))


def has_mpsmc_feedback(ctrl) -> bool:
    """True for a controller (or a decentralised set) whose feedback law is MPSMC."""
    if isinstance(ctrl, Decentralized):
        return all(has_mpsmc_feedback(c) for c in ctrl.controllers)
    return (
        isinstance(ctrl, Controller) and ctrl.fb_law == FeedbackLaw.MPSMC and getattr(ctrl, "design", None) is not None
    )


def predictor_coefficients(ctrl: Controller) -> np.ndarray | None:
    """The controller's current disturbance-predictor coefficients (L, p), or None for the hold.

    An adaptive (``predictor = "ar"``) predictor is analysed frozen at its present coefficients: at the start
    of a run (or after ``reset()``) those are its designed start, the hold.  The ``"lines"`` law has no such
    coefficients (ValueError; :func:`controller_feedback` handles it).
    """
    kind = ctrl.kernel.predictor
    if kind == Predictor.LINES:
        raise ValueError("predictor='lines' has no linear-predictor coefficients; use controller_feedback(ctrl)")
    if kind == Predictor.HOLD:
        return None
    return ctrl.kernel.section("pc").reshape(ctrl.n_err, ctrl.kernel.predictor_order).copy()


def controller_feedback(ctrl, coefficients=None) -> StateSpace:
    """The feedback law of a built MPSMC controller (or of a decentralised set: block diagonal).

    ``coefficients`` (L, p) overrides the controller's own predictor (:func:`predictor_coefficients`).
    """
    if not has_mpsmc_feedback(ctrl):
        raise ValueError(f"controller {getattr(ctrl, 'name', ctrl)!r} has no MPSMC feedback law")
    if isinstance(ctrl, Decentralized):
        return block_diagonal([controller_feedback(c, coefficients) for c in ctrl.controllers])
    if isinstance(ctrl.design, MPSMCLinesDesign):
        if coefficients is not None:
            raise ValueError("coefficients= applies to the hold/ar predictors, not to predictor='lines'")
        return mpsmc_lines_feedback(ctrl.design)
    c = predictor_coefficients(ctrl) if coefficients is None else coefficients
    return mpsmc_feedback(ctrl.design, c)


# ---- the closed loop ---------------------------------------------------------------------------------------
def close_loop(plant: StateSpace, controller: StateSpace) -> StateSpace:
    """The loop e = d + P y, y = C e as a state space d (L) -> e (L), state [x_plant; x_controller]."""
    P, C = plant, controller
    L = P.n_out
    if (P.n_in, P.n_out) != (C.n_out, C.n_in):
        raise ValueError(f"plant is {P.n_out}x{P.n_in} (L x M), controller {C.n_out}x{C.n_in} (M x L)")
    R = np.linalg.inv(np.eye(L) - P.J @ C.J)  # the algebraic loop (absent when either J is zero)
    # e = R (d + Hp xp + Jp Hc xc),  y = Hc xc + Jc e
    He = R @ np.hstack([P.H, P.J @ C.H])
    Hy = np.hstack([np.zeros((C.n_out, P.n_states)), C.H]) + C.J @ He
    F = np.block([[P.F, np.zeros((P.n_states, C.n_states))], [np.zeros((C.n_states, P.n_states)), C.F]])
    F += np.vstack([P.G @ Hy, C.G @ He])
    Ginp = np.vstack([P.G @ C.J @ R, C.G @ R])
    return StateSpace(F=F, G=Ginp, H=He, J=R)


def sensitivity(
    plant: StateSpace, controller: StateSpace, freqs_hz, fs_hz: float, plant_response: np.ndarray | None = None
) -> np.ndarray:
    """S(f) = (I - P(f) C(f))⁻¹, shape (n_freq, L, L); ``plant_response`` (n_freq, L, M) overrides P(f)."""
    Pf = plant.frequency_response(freqs_hz, fs_hz) if plant_response is None else plant_response
    Cf = controller.frequency_response(freqs_hz, fs_hz)
    L = plant.n_out
    return np.linalg.inv(np.eye(L) - Pf @ Cf)


@dataclass(frozen=True, eq=False)
class LoopAnalysis:
    """What :func:`analyse_loop` finds.

    Attributes
    ----------
    poles : ndarray of complex, shape (n_cl,)
        Closed-loop eigenvalues (plant and controller states).
    spectral_radius : float
        Largest |pole| apart from the DC poles.
    dc_poles : ndarray of complex
        Poles within :data:`DC_POLE_TOL` of z = 1 (marginal; see :func:`split_dc_poles`).
    stable : bool
        spectral_radius < 1.
    freqs_hz : ndarray, shape (n_freq,)
        The grid 0 .. fs/2.
    S : ndarray of complex, shape (n_freq, L, L)
        Sensitivity (I - P C)⁻¹ on the grid.
    sensitivity_db : ndarray, shape (n_freq, L)
        20 log10 |S_ll(f)| per error sensor.
    sigma_max_db : ndarray, shape (n_freq,)
        20 log10 σ_max(S(f)).
    modulus_margin : float
        min over the grid of σ_min(I - P C) = 1 / max σ_max(S).
    fs_hz : float
    plant, controller : StateSpace
    """

    poles: np.ndarray
    spectral_radius: float
    dc_poles: np.ndarray
    stable: bool
    freqs_hz: np.ndarray
    S: np.ndarray
    sensitivity_db: np.ndarray
    sigma_max_db: np.ndarray
    modulus_margin: float
    fs_hz: float
    plant: StateSpace
    controller: StateSpace
    plant_fir: ControlPath | None = None

    def sensitivity_at(self, freqs_hz) -> np.ndarray:
        """S at any frequencies (n_freq, L, L)."""
        Pf = None if self.plant_fir is None else self.plant_fir.frequency_response(freqs_hz, self.fs_hz)
        return sensitivity(self.plant, self.controller, freqs_hz, self.fs_hz, Pf)

    def predicted_change_db(self, freqs_hz, disturbance) -> np.ndarray:
        """Predicted change of each sensor's line, 20 log10(|[S(f) d(f)]_l| / |d_l(f)|), dB (negative = lower).

        Parameters
        ----------
        freqs_hz : array_like, shape (n_lines,)
        disturbance : array_like of complex, shape (n_lines, L)
            The control-off phasor of every sensor at each line (its relative phases across sensors matter).

        Returns
        -------
        ndarray, shape (n_lines, L)
            NaN where the control-off line is zero at a sensor.
        """
        d = np.asarray(disturbance, complex)
        S = self.sensitivity_at(freqs_hz)
        if d.shape != S.shape[:2]:
            raise ValueError(f"disturbance must have shape {S.shape[:2]} (lines, sensors), got {d.shape}")
        e = np.einsum("fij,fj->fi", S, d)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(np.abs(d) > 0, 20.0 * np.log10(np.abs(e) / np.abs(d)), np.nan)


def analyse_loop(
    plant: ControlPath | ARXModel | StateSpace,
    controller: StateSpace,
    fs_hz: float,
    n_freq: int = 2049,
    poles: bool = True,
) -> LoopAnalysis:
    """Closed-loop poles, sensitivity and modulus margin of ``controller`` on ``plant``.

    Parameters
    ----------
    plant : ControlPath, ARXModel or StateSpace
        Drive (M) -> error (L) model; a ControlPath's frequency response is its FIR evaluated exactly.
    controller : StateSpace
        Error (L) -> drive (M), e.g. :func:`mpsmc_feedback`.
    fs_hz : float
        Sampling rate, Hz.
    n_freq : int
        Points of the grid 0 .. fs/2 (inclusive).
    poles : bool
        Compute the closed-loop poles (an eigenvalue problem of the plant's and controller's order: seconds
        for a 512-tap FIR); False leaves ``poles`` empty, ``spectral_radius`` NaN and ``stable`` False.
    """
    fs_hz = check_float("fs_hz", fs_hz, 0.0, low_open=True)
    n_freq = check_int("n_freq", n_freq, low=2)
    pss = plant_state_space(plant)
    fir = plant if isinstance(plant, ControlPath) else None
    loop = close_loop(pss, controller)
    if poles:
        z = loop.poles()
        rho, dc = split_dc_poles(z)
    else:
        z, rho, dc = np.zeros(0, complex), float("nan"), np.zeros(0, complex)
    f = np.linspace(0.0, fs_hz / 2.0, n_freq)
    Pf = None if fir is None else fir.frequency_response(f, fs_hz)
    S = sensitivity(pss, controller, f, fs_hz, Pf)
    diag = np.abs(np.diagonal(S, axis1=1, axis2=2))
    smax = np.linalg.svd(S, compute_uv=False)[:, 0]
    return LoopAnalysis(
        poles=z,
        spectral_radius=rho,
        dc_poles=dc,
        stable=rho < 1.0,
        freqs_hz=f,
        S=S,
        sensitivity_db=20.0 * np.log10(np.maximum(diag, 1e-300)),
        sigma_max_db=20.0 * np.log10(np.maximum(smax, 1e-300)),
        modulus_margin=float(1.0 / np.max(smax)),
        fs_hz=fs_hz,
        plant=pss,
        controller=controller,
        plant_fir=fir,
    )


def split_dc_poles(poles: np.ndarray, tol: float = DC_POLE_TOL) -> tuple[float, np.ndarray]:
    """(spectral radius of the poles farther than ``tol`` from z = 1, the poles within ``tol`` of z = 1).

    MPSMC's input U is an integrator (eq. 17 weighs ΔU, never U), so its controller has a pole at z = 1;
    on a path without DC gain (accelerometers, a load cell under a free mass) that pole stays at z = 1 in
    closed loop, and an identified model that nearly cancels a pole against a zero there adds another.
    Such a mode only integrates a DC error; round-off puts it at 1 ± 1e-7 or so.  Poles within ``tol``
    (1e-5: a time constant of 1e5 samples) are reported apart, as marginal, and do not decide stability.
    """
    near = np.abs(poles - 1.0) < tol
    rest = np.abs(poles[~near])
    return (float(np.max(rest)) if rest.size else 0.0), poles[near]


def spectral_radius(plant: ControlPath | ARXModel | StateSpace, controller: StateSpace) -> float:
    """Spectral radius of the closed loop, DC poles apart (:func:`split_dc_poles`): the cheap stability check."""
    return split_dc_poles(close_loop(plant_state_space(plant), controller).poles())[0]


@dataclass(frozen=True, eq=False)
class AutoLambda:
    """What :func:`auto_lambda` picks: ``lam`` (relative, as the ``lam`` parameter), its design and loop."""

    lam: float
    design: MPSMCDesign | MPSMCLinesDesign
    analysis: LoopAnalysis
    tried: list[tuple[float, float, float]]  # (lam, spectral radius, modulus margin) per grid value tried


def auto_lambda(
    model: ARXModel,
    alpha: float,
    horizon: int,
    fs_hz: float,
    plant: ControlPath | ARXModel | StateSpace | None = None,
    coefficients=None,
    grid=None,
    min_margin: float = MIN_MODULUS_MARGIN,
    n_freq: int = 1025,
    lines: dict | None = None,
    input_leak: float = 0.0,
) -> AutoLambda:
    """The smallest ``lam`` of ``grid`` whose loop is stable with a modulus margin >= ``min_margin``.

    Parameters
    ----------
    model : ARXModel
        The model MPSMC is designed on.
    alpha, horizon : float, int
        The design's sliding-surface slope and horizon N.
    fs_hz : float
    plant : ControlPath, ARXModel or StateSpace, optional
        The model the loop is predicted on (default ``model``).
    coefficients : ndarray, shape (L, p), optional
        A fixed disturbance predictor (default the hold).
    grid : array_like, optional
        Candidate ``lam`` values, tried in increasing order (default :data:`LAMBDA_GRID`, 1e-3 .. 1e6, four per
        decade).
    min_margin : float
        Required modulus margin (0.5: no frequency amplified by more than 6 dB).
    lines : dict, optional
        Design the output-disturbance law instead (``predictor = "lines"``): the keyword arguments
        ``lines_hz``, ``predicted`` and ``q`` of :func:`~mslms.control.mpsmc.design_mpsmc_lines` (``fs_hz`` is
        ``fs_hz``); ``coefficients`` is then ignored.  A ``lam`` whose model-internal loop is unstable is skipped.
    input_leak : float
        The increment form's input leak of the controller that will run (ignored with ``lines``).

    Raises
    ------
    ValueError
        When no grid value qualifies (names the best margin found).
    """
    grid = np.sort(np.asarray(LAMBDA_GRID if grid is None else grid, float))
    plant = model if plant is None else plant
    tried = []
    for lam in grid:
        try:
            if lines is None:
                d = design_mpsmc(model, alpha, horizon, float(lam), input_leak)
            else:
                d = design_mpsmc_lines(model, alpha, horizon, float(lam), fs_hz=fs_hz, **lines)
        except ValueError:
            continue  # lam too small for a regular HᵀH + λI (or, lines, an unstable model-internal loop)
        ctrl = mpsmc_feedback(d, coefficients) if lines is None else mpsmc_lines_feedback(d)
        rho = spectral_radius(plant, ctrl)
        if rho >= 1.0:
            tried.append((float(lam), rho, 0.0))
            continue
        a = analyse_loop(plant, ctrl, fs_hz, n_freq)
        tried.append((float(lam), rho, a.modulus_margin))
        if a.modulus_margin >= min_margin:
            return AutoLambda(lam=float(lam), design=d, analysis=a, tried=tried)
    best = max(tried, key=lambda t: t[2], default=None)
    where = "" if best is None else f"; the best was margin {best[2]:.3f} at lam={best[0]:g}"
    raise ValueError(
        f"no lam in {grid[0]:g} .. {grid[-1]:g} gives a stable MPSMC loop with modulus margin "
        f">= {min_margin:g} (alpha={alpha:g}, horizon={horizon}"
        + (f", input_leak={input_leak:g}" if lines is None and input_leak else "")
        + f"){where}"
    )
