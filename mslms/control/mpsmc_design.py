"""The design of model predictive sliding mode control: MPSMC's gains (eq. 17-24) and the lines law's.

Pure design arithmetic on an ARX model of the control path; the controllers that run these designs are in
:mod:`mslms.control.mpsmc`, and :mod:`mslms.control.loop_analysis` closes them around a plant.  See
:mod:`mslms.control.mpsmc` for the error state, the cost and the sign convention.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg as sla

from ..core.validation import check_float
from .paths import ARXModel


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


@dataclass(frozen=True)
class MPSMCLinesDesign:
    """The output-disturbance MPSMC with an oscillator-bank line predictor (``predictor = "lines"``).

    Model X_t = A X_{t-1} + B U_t, ŷ_t = C X_t (n states, C = [I_L 0]); predicted error e = ŷ + d̂ over
    i = 0..N; surface s_{t+i} = alpha e_{t+i} + e_{t+i-1}, i = 1..N; cost |s|² + λ|U|² over U_t..U_{t+N-1}.

    Attributes
    ----------
    A, B, C : ndarray, shapes (n, n), (n, M), (L, n)
        Parallel model (:meth:`ARXModel.error_state_space` with one error lag at least).
    Phiy, Gamma : ndarray, shapes ((N+1) L, n), ((N+1) L, N M)
        Output prediction ŷ_{t..t+N} = Phiy X_{t-1} + Gamma [U_t; ...; U_{t+N-1}].
    Sop : ndarray, shape (N L, (N+1) L)
        The surface as a map of the stacked errors e_{t..t+N}.
    lam_abs : float
        The absolute λ used (``lam`` trace(HsᵀHs) / (N M), Hs = Sop Gamma).
    Kx : ndarray, shape (M, n)
        First-move gain of the model state.
    Kdd : ndarray, shape (M, (N+1) L)
        First-move gain of the stacked disturbance prediction d̂_{t..t+N} (step-major, sensor-minor).
    lines_hz : ndarray, shape (K,)
        Modelled line frequencies, Hz.
    predicted : ndarray of bool, shape (K,)
        Lines predicted over the horizon (the others are modelled only: the feedforward owns them).
    Phio, Ho : ndarray, shapes (2K, 2K), (2K,)
        Oscillator bank (a 2x2 rotation by ω_k = 2π f_k / fs per line) and its output row [1 0 1 0 ...].
    ko : ndarray, shape (2K,)
        Steady-state filtered Kalman gain (process noise q I, measurement noise 1), one for every sensor.
    Psi : ndarray, shape (N+1, 2K)
        d̂_{t+i} = Psi[i] x_{t-1|t-1}: row i is (Ho ⊙ mask) Φo^{i+1}.
    Kdx : ndarray, shape (M, L, 2K)
        Kdx[m, l] = Σ_i Kdd[m, i L + l] Psi[i]: the gain of sensor l's filtered oscillator state.
    model_radius, observer_radius : float
        ρ(A - B Kx) (the model-internal loop) and ρ(Φo - Φo ko Ho) (the prior's error dynamics).
    fs_hz, q : float
    n_error_lags : int
    sync_hz : float or None
        Synchronised to the tachometer (``line_sync = "tach"``): the frequency of the reference pair the
        controller reads the shaft's turn from, at the nominal speed, Hz; None for fixed lines.
    speed_range : tuple of float
        The speed ratios (to the nominal speed) the schedule covers, (low, high); (1, 1) for fixed lines.
    schedule : ndarray, shape (G, 1 + 2K)
        Per row a speed ratio (rising, 1 among them) and the steady-state Kalman gain of the bank frozen at
        that speed (``ko`` is the row at 1); shape (0, 1 + 2K) for fixed lines.
    fixed : ndarray of bool, shape (K,)
        Synchronised: the lines that keep their frequency whatever the shaft does (lines no tachometer
        reference describes, e.g. an accessory drive's); all False for fixed-frequency designs.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Phiy: np.ndarray
    Gamma: np.ndarray
    Sop: np.ndarray
    lam_abs: float
    Kx: np.ndarray
    Kdd: np.ndarray
    lines_hz: np.ndarray
    predicted: np.ndarray
    Phio: np.ndarray
    Ho: np.ndarray
    ko: np.ndarray
    Psi: np.ndarray
    Kdx: np.ndarray
    model_radius: float
    observer_radius: float
    fs_hz: float
    q: float
    n_error_lags: int
    sync_hz: float | None = None
    speed_range: tuple[float, float] = (1.0, 1.0)
    schedule: np.ndarray | None = None
    fixed: np.ndarray | None = None

    @property
    def ratios(self) -> np.ndarray:
        """Each line's frequency over the synchronising reference pair's (K,): its turn per sample is this
        times the pair's; 0 for a line that keeps its frequency (``fixed``; unsynchronised designs: over the
        first line's)."""
        r = self.lines_hz / (self.sync_hz if self.sync_hz is not None else self.lines_hz[0])
        return np.where(self._fixed, 0.0, r)

    @property
    def fixed_turns(self) -> np.ndarray:
        """Each fixed line's turn per sample, rad (0 for the lines that follow the shaft), (K,)."""
        return np.where(self._fixed, 2.0 * np.pi * self.lines_hz / self.fs_hz, 0.0)

    @property
    def _fixed(self) -> np.ndarray:
        return np.zeros(self.lines_hz.size, bool) if self.fixed is None else self.fixed

    def frequencies_at(self, ratio: float) -> np.ndarray:
        """The lines (Hz) at ``ratio`` times the nominal speed: the shaft's lines move, the fixed ones stay."""
        return np.where(self._fixed, self.lines_hz, self.lines_hz * ratio)

    def at_speed(self, ratio: float) -> MPSMCLinesDesign:
        """The law frozen at ``ratio`` times the nominal speed: every line there, the Kalman gain the schedule
        gives there (interpolated as the kernel does), Psi and Kdx for that speed; the model's gains stay.
        What :mod:`~mslms.control.loop_analysis` closes around the plant at one speed of the range."""
        ratio = check_float("ratio", ratio, 0.0, low_open=True)
        f = self.frequencies_at(ratio)
        Phio, Ho = oscillator_bank(f, self.fs_hz)
        sched = self.schedule if self.schedule is not None and self.schedule.shape[0] else None
        ko = self.ko if sched is None else np.array([np.interp(ratio, sched[:, 0], c) for c in sched[:, 1:].T])
        Psi, Kdx = _horizon_gains(Phio, Ho, self.predicted, self.Kdd, self.Psi.shape[0] - 1)
        radius = float(np.max(np.abs(np.linalg.eigvals(Phio - np.outer(Phio @ ko, Ho)))))
        # frozen: every line is then a fixed line of the loop analysed
        return replace(self, lines_hz=f, Phio=Phio, ko=ko, Psi=Psi, Kdx=Kdx, observer_radius=radius)


def _horizon_gains(Phio, Ho, mask, Kdd, N):
    """Psi (N + 1, 2K), row i = (Ho ⊙ mask) Φo^{i+1}, and Kdx (M, L, 2K) = Σ_i Kdd[:, i L + l] Psi[i]."""
    hp = Ho * np.repeat(np.asarray(mask, bool).astype(float), 2)
    k2 = Ho.size
    Psi = np.zeros((N + 1, k2))
    Pk = Phio.copy()
    for i in range(N + 1):  # row i: (Ho ⊙ mask) Φo^{i+1}
        Psi[i] = hp @ Pk
        Pk = Pk @ Phio
    M = Kdd.shape[0]
    L = Kdd.shape[1] // (N + 1)
    return Psi, np.einsum("mil,ik->mlk", Kdd.reshape(M, N + 1, L), Psi)


def _steady_kalman(f, fs_hz: float, q: float) -> tuple[np.ndarray, float]:
    """The bank's steady-state filtered Kalman gain (2K,) at lines ``f`` (Hz) and its observer radius."""
    Phio, Ho = oscillator_bank(f, fs_hz)
    k2 = Ho.size
    try:
        P = sla.solve_discrete_are(Phio.T, Ho[:, None], q * np.eye(k2), np.ones((1, 1)))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(
            f"lines_hz cannot be tracked with predictor_q={q:g} (no stabilising Kalman gain: {exc}); "
            "merge lines that coincide or raise predictor_q"
        ) from None
    ko = P @ Ho / (Ho @ P @ Ho + 1.0)
    return ko, float(np.max(np.abs(np.linalg.eigvals(Phio - np.outer(Phio @ ko, Ho)))))


#: speed points of the synchronised lines' Kalman gain schedule (besides the nominal speed)
SCHEDULE_POINTS = 9


def oscillator_bank(lines_hz, fs_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Φo (2K, 2K), block diagonal 2x2 rotations by ω_k = 2π f_k / fs, and Ho = [1 0 1 0 ...] (2K,)."""
    f = np.asarray(lines_hz, float)
    k2 = 2 * f.size
    Phi = np.zeros((k2, k2))
    for k, w in enumerate(2.0 * np.pi * f / fs_hz):
        c, s = np.cos(w), np.sin(w)
        Phi[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[c, -s], [s, c]]
    Ho = np.zeros(k2)
    Ho[0::2] = 1.0
    return Phi, Ho


def design_mpsmc_lines(
    model: ARXModel,
    alpha: float,
    horizon: int,
    lam: float,
    lines_hz,
    predicted,
    q: float = 1e-6,
    fs_hz: float = 1.0,
    sync_hz: float | None = None,
    speed_range=(1.0, 1.0),
    fixed=None,
) -> MPSMCLinesDesign:
    """Design the output-disturbance MPSMC with a line predictor (see :class:`MPSMCLinesDesign`), at fixed
    frequencies or synchronised to the tachometer.

    Parameters
    ----------
    model : ARXModel
        Control-path model (drive, V -> error units), L sensors, M actuators.
    alpha : float
        Sliding-surface slope (s = alpha e_j + e_{j-1}).
    horizon : int
        N, samples.
    lam : float
        Weight of |U|² relative to trace(HsᵀHs) / (N M).
    lines_hz : array_like, shape (K,)
        Modelled line frequencies, Hz, each in (0, fs/2).
    predicted : array_like of bool, shape (K,)
        Which lines are predicted over the horizon.
    q : float
        Process-noise intensity of each oscillator state relative to a unit measurement noise (> 0): larger
        tracks amplitude and frequency changes faster, smaller rejects broadband better.
    fs_hz : float
        Control rate, Hz.
    sync_hz : float, optional
        Synchronise the lines to the tachometer: the frequency (Hz, at the nominal speed) of the reference
        pair whose turn per sample sets every line's (each line a shaft order, ``lines_hz`` at the nominal
        speed).  The Kalman gain is then scheduled over ``speed_range``.
    speed_range : (float, float)
        The lowest and highest speed over the nominal one the scene reaches (synchronised lines only):
        the schedule's rows are :data:`SCHEDULE_POINTS` ratios evenly over it and 1; every line and the pair
        must stay under fs/2 over it, and the observer must be stable at each row.
    fixed : array_like of bool, shape (K,), optional
        Synchronised only: the lines that keep their frequency (not shaft orders: an accessory drive's line
        no tachometer reference describes); default none.

    Raises
    ------
    ValueError
        One line naming the parameter: no lines, a line outside (0, fs/2) (over the speed range when
        synchronised), an unstable model-internal loop (increase horizon or lam), an unobservable line bank.
    """
    fs_hz = check_float("fs_hz", fs_hz, 0.0, low_open=True)
    q = check_float("predictor_q", q, 0.0, low_open=True)
    f = np.atleast_1d(np.asarray(lines_hz, float)).ravel()
    if f.size == 0:
        raise ValueError("lines_hz is empty: predictor='lines' needs the line frequencies (Hz) it models")
    bad = f[~((f > 0.0) & (f < fs_hz / 2.0))]
    if bad.size:
        raise ValueError(
            f"lines_hz has {bad[0]:g} Hz outside (0, fs/2) = (0, {fs_hz / 2:g}) Hz; drop it or check fs_hz"
        )
    mask = np.asarray(predicted, bool).ravel()
    if mask.shape != f.shape:
        raise ValueError(f"predicted must have one flag per line ({f.size}), got shape {np.shape(predicted)}")
    A, B, nae = model.error_state_space(min_error_lags=1)
    n, M = B.shape
    L, N = model.n_err, horizon
    C = np.zeros((L, n))
    C[:, :L] = np.eye(L)
    # ŷ_{t+i} = C A^{i+1} X_{t-1} + Σ_{c <= min(i, N-1)} C A^{i-c} B U_{t+c},  i = 0..N
    CA = [C]  # C A^k, k = 0..N+1
    for _ in range(N + 1):
        CA.append(CA[-1] @ A)
    Phiy = np.vstack(CA[1 : N + 2])
    CAB = [x @ B for x in CA]
    Gamma = np.zeros(((N + 1) * L, N * M))
    for i in range(N + 1):
        for c in range(min(i, N - 1) + 1):
            Gamma[i * L : (i + 1) * L, c * M : (c + 1) * M] = CAB[i - c]
    Sop = np.zeros((N * L, (N + 1) * L))
    for i in range(1, N + 1):  # s_{t+i} = alpha e_{t+i} + e_{t+i-1}
        Sop[(i - 1) * L : i * L, i * L : (i + 1) * L] = alpha * np.eye(L)
        Sop[(i - 1) * L : i * L, (i - 1) * L : i * L] = np.eye(L)
    Hs = Sop @ Gamma
    HtH = Hs.T @ Hs
    scale = np.trace(HtH) / (N * M)
    if not scale > 0.0:
        raise ValueError(
            f"horizon={N} does not reach the control path's response (Hs = 0): the path delay is at least N "
            "samples; increase horizon"
        )
    lam_abs = lam * scale
    reg = HtH + lam_abs * np.eye(N * M)
    if np.linalg.cond(reg) > 1e12:
        raise ValueError(f"lam={lam:g} leaves HsᵀHs + λI singular for this model and horizon={N}; use lam > 0")
    gain = np.linalg.solve(reg, Hs.T)[:M]  # first move of the unconstrained optimum
    Kx = gain @ Sop @ Phiy
    Kdd = gain @ Sop
    model_radius = float(np.max(np.abs(np.linalg.eigvals(A - B @ Kx))))
    if not model_radius < 1.0:
        raise ValueError(
            f"horizon={N} with lam={lam:g} leaves the model-internal loop unstable (spectral radius of A - B Kx "
            f"= {model_radius:.4f}); increase horizon or lam (`mslms design --auto-lam` finds the smallest lam)"
        )
    Phio, Ho = oscillator_bank(f, fs_hz)
    ko, observer_radius = _steady_kalman(f, fs_hz, q)
    if not observer_radius < 1.0:
        raise ValueError(
            f"lines_hz cannot be tracked with predictor_q={q:g} (observer spectral radius {observer_radius:.6f}); "
            "merge lines that coincide or raise predictor_q"
        )
    Psi, Kdx = _horizon_gains(Phio, Ho, mask, Kdd, N)
    schedule, rng = np.zeros((0, 1 + Ho.size)), (1.0, 1.0)
    fx = np.zeros(f.size, bool) if fixed is None else np.asarray(fixed, bool).ravel()
    if fx.shape != f.shape:
        raise ValueError(f"fixed must have one flag per line ({f.size}), got shape {np.shape(fixed)}")
    if fx.any() and sync_hz is None:
        raise ValueError("fixed lines apply to lines synchronised to the tachometer (sync_hz=...); got no sync_hz")
    if sync_hz is not None:
        schedule, rng, observer_radius = _gain_schedule(f, fx, fs_hz, q, ko, observer_radius, sync_hz, speed_range)
    return MPSMCLinesDesign(
        A=A,
        B=B,
        C=C,
        Phiy=Phiy,
        Gamma=Gamma,
        Sop=Sop,
        lam_abs=float(lam_abs),
        Kx=Kx,
        Kdd=Kdd,
        lines_hz=f,
        predicted=mask,
        Phio=Phio,
        Ho=Ho,
        ko=ko,
        Psi=Psi,
        Kdx=Kdx,
        model_radius=model_radius,
        observer_radius=observer_radius,
        fs_hz=fs_hz,
        q=q,
        n_error_lags=nae,
        sync_hz=None if sync_hz is None else float(sync_hz),
        speed_range=rng,
        schedule=schedule,
        fixed=fx,
    )


def _gain_schedule(f, fixed, fs_hz, q, ko, radius, sync_hz, speed_range):
    """(schedule (G, 1 + 2K), (low, high), the worst observer radius over it) of :func:`design_mpsmc_lines`."""
    sync_hz = check_float("sync_hz", sync_hz, 0.0, low_open=True)
    try:
        lo, hi = (float(v) for v in speed_range)
    except (TypeError, ValueError):
        raise ValueError(f"speed_range must be (low, high) speed ratios, got {speed_range!r}") from None
    if not (0.0 < lo <= 1.0 <= hi and np.isfinite(hi)):
        raise ValueError(f"speed_range must hold 1 with 0 < low <= 1 <= high, got ({lo:g}, {hi:g})")
    top = max(float(f[~fixed].max()) if (~fixed).any() else 0.0, sync_hz) * hi
    if not top < fs_hz / 2.0:
        raise ValueError(
            f"at {hi:g} times the nominal speed a line or the synchronising reference pair reaches {top:g} Hz, "
            f"over fs/2 = {fs_hz / 2:g} Hz; drop the lines above {fs_hz / 2 / hi:g} Hz at the nominal speed"
        )
    ratios = np.unique(np.concatenate([np.linspace(lo, hi, SCHEDULE_POINTS), [1.0]])) if hi > lo else np.ones(1)
    rows = []
    for rho in ratios:
        k, r = (ko, radius) if rho == 1.0 else _steady_kalman(np.where(fixed, f, f * rho), fs_hz, q)
        if not r < 1.0:
            raise ValueError(
                f"lines_hz cannot be tracked at {rho:g} times the nominal speed with predictor_q={q:g} "
                f"(observer spectral radius {r:.6f}); raise predictor_q or narrow the speed range"
            )
        rows.append(np.concatenate([[rho], k]))
        radius = max(radius, r)
    return np.array(rows), (lo, hi), radius


def line_set(lines_hz, feedforward_hz, has_feedforward: bool) -> tuple[np.ndarray, np.ndarray]:
    """(modelled lines (K,), predicted flags (K,)): lines_hz ∪ feedforward_hz, sorted, coincident ones merged;
    a line the feedforward cancels is modelled but not predicted (only when there is a feedforward)."""
    f = np.atleast_1d(np.asarray(lines_hz, float)).ravel()
    ff = np.atleast_1d(np.asarray([] if feedforward_hz is None else feedforward_hz, float)).ravel()
    if not (np.all(np.isfinite(f)) and np.all(np.isfinite(ff))):
        raise ValueError("lines_hz and feedforward_hz must be finite frequencies in Hz")
    allf = np.sort(np.concatenate([f, ff]))
    keep = np.ones(allf.size, bool)
    keep[1:] = ~np.isclose(allf[1:], allf[:-1], rtol=0.0, atol=1e-6)
    allf = allf[keep]
    owned = np.array([bool(np.any(np.isclose(x, ff, rtol=0.0, atol=1e-6))) for x in allf], bool)
    return allf, ~owned if has_feedforward else np.ones(allf.size, bool)
