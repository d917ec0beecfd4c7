"""Plain numpy per-sample reference implementations of the mslms controllers (test oracles).

Written from the paper (Kim, Washington, Singh: multispectral LMS, eq. 11-41) and from the documented
contract of :mod:`mslms.control`, never by calling its kernels.  Only plain data is taken from the
library objects (a path's FIR array, an ARX model's coefficients, and, where the brief allows it, the
A, B, Kz, Kd matrices of ``design_mpsmc``).

Library sign convention: the error at a sensor is e = d + S y.  Every law below descends the gradient
of that error, so the paper's ``w + mu u e`` becomes ``w - mu u e``.

Per-sample contract reproduced here (one tick = ``output(r)``, true plant, ``adapt(e)``):

output(r_k)
    push r_k into the reference history u (R, taps + Ls - 1) (u[:, 0] = r_k);
    filtered variants push x'_{l,m,q}(k) = sum_i S*_{l,m,i} u_{q,k-i} into their filtered history;
    y_F,m = sum_{q,j} w_{m,q,j} u_{q,k-j};
    sm-lms2 feedback:  y_fb = -gain * clip((Gamma s_prev) / epsilon, -1, 1), Gamma = G0^T / max|G0|;
    MPSMC feedback:    d_hat = E - A E_old - B U (eq. 27), dU = -(Kz [E; U] + Kd d_hat) (eq. 24),
                       y_fb = (1 - input_leak) U + dU, then E_old <- E;
    with predictor "ar" the first L entries of d_hat (one per sensor) feed an AR(p) predictor per sensor
    (coefficients c_l start at [1, 0, ...], the hold): one NLMS step c_l += mu_p eps h_l / (1e-12 + |h_l|^2)
    on the error eps of its one-step prediction c_l . h_l of d_hat_l, then d_hat_l is pushed into the
    history h_l and the recursion is iterated N times for d_j .. d_{j+N-1}, and
    dU = -(Kz [E; U] + Kp d->) with Kp = e1^T (H^T H + lam I)^-1 H^T L (I_N kron Dhat) (first L rows of
    each step);
    with predictor "lines" (output-disturbance form) the state is a parallel model X (driven by the feedback
    only) and an oscillator prior xo_l (2K) per sensor: delta = e_{k-1} - X[:L], xf_l = xo_l + k_o (delta_l -
    Ho xo_l), the disturbance predictions d_{k+i} = (Ho * mask) Phi^{i+1} xf_l for i = 0..N, and
    y_fb = -(Kx X + Kdd d->) with Kx, Kdd the first move of min |Sop (Phiy X + Gamma U + d->)|^2 + lam |U|^2;
    y = y_F + y_fb, clipped to the limits (saturated actuators flagged);
    MPSMC stores U <- y_fb, or for a saturated actuator the input really applied, clip(y - y_F, lo, hi);
    "lines" then steps X <- A X + B U and xo_l <- Phi xf_l.

adapt(e_k)
    g = e_k (LMS, NLMS, FxLMS) or alpha (alpha e_k + e_{k-1}) (sm-lms1, eq. 35);
    for every actuator that is not saturated:
        w_m <- (1 - mu leak) w_m - step * grad_m,
        grad_m = g_m u (unfiltered, sensor m paired with actuator m) or sum_l g_l x'_{l,m} (filtered),
        step = mu, or mu / (delta + |x_m|^2) for NLMS (x_m the actuator's whole regressor);
    sm-lms2: s <- alpha e_k + e_{k-1};
    MPSMC: E <- [e_k, e_{k-1}, ..., U_k, U_{k-1}, ...] (error slots and input slots shifted; not "lines");
    e_{k-1} <- e_k.

Watchdog (as documented in ``mslms.control.base.Watchdog``): non-finite inputs, non-finite or runaway
weights (|w| > weight_limit), non-finite or runaway drive (|y| > drive_limit), or the fast mean square of
the error above ``10^(growth_db/10)`` times its largest value over the first ``window`` samples with a
non-zero error: stop adapting, drive zero from then on, remember the sample index.
"""

from __future__ import annotations

import numpy as np

FF_RULES = {
    "lms": "lms",
    "nlms": "nlms",
    "fxlms": "lms",
    "sm-lms1": "smlms1",
    "sm-lms2": "lms",
    "mpsmc": None,
    "mpsm-lms": "lms",
}
FB_LAWS = {
    "lms": None,
    "nlms": None,
    "fxlms": None,
    "sm-lms1": None,
    "sm-lms2": "smc",
    "mpsmc": "mpsmc",
    "mpsm-lms": "mpsmc",
}


def _fir_of(path) -> np.ndarray | None:
    if path is None:
        return None
    h = np.asarray(getattr(path, "fir", path), dtype=float)
    if h.ndim == 1:
        h = h[None, None, :]
    return h


def dominant_tap(fir: np.ndarray) -> np.ndarray:
    """The (L, M) impulse-response block with the largest Frobenius norm."""
    norms = [np.sqrt(np.sum(fir[:, :, i] ** 2)) for i in range(fir.shape[2])]
    return fir[:, :, int(np.argmax(norms))].copy()


class ReferenceController:
    """One controller of the library, written as a plain per-sample loop."""

    def __init__(
        self,
        n_refs: int,
        n_act: int,
        n_err: int,
        *,
        ff: str | None = None,
        taps: int = 0,
        mu: float = 0.0,
        leakage: float = 0.0,
        alpha: float = 1.0,
        delta: float = 0.0,
        model_fir=None,
        fb: str | None = None,
        gain: float = 0.0,
        epsilon: float = 1.0,
        direction=None,
        mpsmc=None,
        predictor: str = "hold",
        predictor_order: int = 1,
        predictor_mu: float = 0.0,
        input_leak: float = 0.0,
        limits=None,
        weight_limit: float = 1e8,
        drive_limit: float = 1e12,
        growth_db: float = 60.0,
        window: int = 1024,
        fast_coef: float = 1.0 / 64.0,
    ):
        self.R, self.M, self.L = n_refs, n_act, n_err
        self.ff, self.fb = ff, fb
        self.T = taps if ff is not None else 0
        self.mu, self.leak, self.alpha, self.delta = mu, leakage, alpha, delta
        self.sfir = None if model_fir is None else np.asarray(model_fir, float)
        self.filtered = self.sfir is not None and ff is not None
        ls = self.sfir.shape[2] if self.filtered else 1
        self.gain, self.eps = gain, epsilon
        if fb == "smc":
            self.direction = np.eye(n_act) if direction is None else np.asarray(direction, float)
        self.limits = None if limits is None else (float(limits[0]), float(limits[1]))
        self.wlim, self.dlim = weight_limit, drive_limit
        self.growth = 10.0 ** (growth_db / 10.0)
        self.window, self.fast = window, fast_coef
        # state
        self.w = np.zeros((n_act, n_refs, self.T))
        self.u = np.zeros((n_refs, self.T + ls - 1 if self.T else 0))
        self.xf = np.zeros((n_err, n_act, n_refs, self.T)) if self.filtered else None
        self.e_prev = np.zeros(n_err)
        self.s = np.zeros(n_err)
        self.sat = np.zeros(n_act, dtype=bool)
        if fb == "mpsmc":
            self.A = np.asarray(mpsmc["A"], float)
            self.B = np.asarray(mpsmc["B"], float)
            if predictor != "lines":
                self.Kz = np.asarray(mpsmc["Kz"], float)
                self.Kd = np.asarray(mpsmc["Kd"], float)
            self.nae = int(mpsmc["n_error_lags"])
            n = self.A.shape[0]
            self.nu = (n - n_err * self.nae) // n_act
            self.E = np.zeros(n)
            self.E_old = np.zeros(n)
            self.U = np.zeros(n_act)
            self.keep = 1.0 - input_leak
            self.predictor = predictor
            if predictor == "lines":
                self.Kx = np.asarray(mpsmc["Kx"], float)  # (M, n)
                self.Kdd = np.asarray(mpsmc["Kdd"], float)  # (M, (N + 1) L), columns (step, sensor)
                self.Phio = np.asarray(mpsmc["Phio"], float)
                self.ko = np.asarray(mpsmc["ko"], float)
                self.Hp = np.asarray(mpsmc["Hp"], float)  # (Ho * mask)
                self.Ho = np.zeros(self.Phio.shape[0])
                self.Ho[0::2] = 1.0
                self.N = self.Kdd.shape[1] // n_err - 1
                self.xo = np.zeros((n_err, self.Phio.shape[0]))
                self.sync = mpsmc.get("sync")  # synchronised to the tachometer: see _sync_turn
                self.pair_prev = None
            if predictor == "ar":
                self.Kp = np.asarray(mpsmc["Kp"], float)  # (M, N * L), columns (step, sensor)
                self.N = self.Kp.shape[1] // n_err
                self.pc = np.zeros((n_err, predictor_order))
                self.pc[:, 0] = 1.0
                self.ph = np.zeros((n_err, predictor_order))
                self.pmu = predictor_mu
        self.k = 0
        self.div_index = None
        self.div_why = None
        self.ms_fast = 0.0
        self.ms_ref = 0.0
        self.n_ref = 0

    # ------------------------------------------------------------------------------------------------
    def _diverge(self, why: str) -> None:
        self.div_index = self.k
        self.div_why = why

    @property
    def diverged(self) -> bool:
        return self.div_index is not None

    def output(self, r) -> np.ndarray:
        M = self.M
        r = np.asarray(r, float).reshape(self.R)
        if self.diverged:
            return np.zeros(M)
        if not np.all(np.isfinite(r)):
            self._diverge("reference")
            return np.zeros(M)
        y_ff = np.zeros(M)
        if self.ff is not None:
            for q in range(self.R):
                for i in range(self.u.shape[1] - 1, 0, -1):
                    self.u[q, i] = self.u[q, i - 1]
                self.u[q, 0] = r[q]
            if self.filtered:
                for l in range(self.L):
                    for m in range(M):
                        for q in range(self.R):
                            for j in range(self.T - 1, 0, -1):
                                self.xf[l, m, q, j] = self.xf[l, m, q, j - 1]
                            acc = 0.0
                            for i in range(self.sfir.shape[2]):
                                acc += self.sfir[l, m, i] * self.u[q, i]
                            self.xf[l, m, q, 0] = acc
            for m in range(M):
                acc = 0.0
                for q in range(self.R):
                    for j in range(self.T):
                        acc += self.w[m, q, j] * self.u[q, j]
                y_ff[m] = acc
        y_fb = np.zeros(M)
        if self.fb == "smc":
            for m in range(M):
                acc = 0.0
                for l in range(self.L):
                    acc += self.direction[m, l] * self.s[l]
                y_fb[m] = -self.gain * min(max(acc / self.eps, -1.0), 1.0)
        elif self.fb == "mpsmc" and self.predictor == "lines":
            if self.sync is not None:
                self._sync_turn(r)
            delta = self.e_prev - self.E[: self.L]  # the error the parallel model does not explain
            xf = self.xo + np.outer(delta - self.xo @ self.Ho, self.ko)
            seq = np.zeros((self.N + 1, self.L))
            x = xf.copy()
            for i in range(self.N + 1):
                x = x @ self.Phio.T
                seq[i] = x @ self.Hp
            y_fb = -(self.Kx @ self.E + self.Kdd @ seq.ravel())
            self.xo = xf @ self.Phio.T
        elif self.fb == "mpsmc":
            d_hat = self.E - self.A @ self.E_old - self.B @ self.U  # eq. 27
            z = np.concatenate([self.E, self.U])  # Z_j = [E_j; U_{j-1}]
            if self.predictor == "ar":
                seq = np.zeros((self.N, self.L))
                for l in range(self.L):
                    h = self.ph[l]
                    eps = d_hat[l] - self.pc[l] @ h
                    self.pc[l] = self.pc[l] + self.pmu * eps * h / (1e-12 + h @ h)
                    self.ph[l] = np.r_[d_hat[l], h[:-1]]
                    past = list(self.ph[l])  # newest first
                    for i in range(self.N):
                        x = float(self.pc[l] @ np.array(past[: self.pc.shape[1]]))
                        seq[i, l] = x
                        past.insert(0, x)
                du = -(self.Kz @ z + self.Kp @ seq.ravel())
            else:
                du = -(self.Kz @ z + self.Kd @ d_hat)  # eq. 24
            y_fb = self.keep * self.U + du
            self.E_old = self.E.copy()
        y = y_ff + y_fb
        self.sat = np.zeros(M, dtype=bool)
        if self.limits is not None:
            lo, hi = self.limits
            self.sat = (y > hi) | (y < lo)
            y = np.minimum(np.maximum(y, lo), hi)
        if not np.all(np.isfinite(y)) or np.any(np.abs(y) > self.dlim):
            self._diverge("drive")
            return np.zeros(M)
        if self.fb == "mpsmc":
            applied = y_fb.copy()
            if self.limits is not None:
                lo, hi = self.limits
                back = np.minimum(np.maximum(y - y_ff, lo), hi)
                applied[self.sat] = back[self.sat]
            self.U = applied
            if self.predictor == "lines":
                self.E = self.A @ self.E + self.B @ applied
        return y.copy()

    def _sync_turn(self, r) -> None:
        """Lines synchronised to the tachometer: the pair's turn since its last sample (the nominal one at the
        first), every shaft line turning ratio_k times as much (a fixed line by its own turn), the Kalman gain
        interpolated in the speed ratio."""
        sy = self.sync
        s1, c1 = r[sy["sin"]], r[sy["cos"]]
        if self.pair_prev is None:
            dphi = sy["w0"]
        else:
            s0, c0 = self.pair_prev
            dphi = np.arctan2(s1 * c0 - c1 * s0, c1 * c0 + s1 * s0)
        self.pair_prev = (s1, c1)
        K2 = self.Phio.shape[0]
        self.Phio = np.zeros((K2, K2))
        for k, (ratio, turn) in enumerate(zip(sy["ratios"], sy["turns"], strict=True)):
            a = ratio * dphi if ratio else turn
            self.Phio[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
        rho = dphi / sy["w0"]
        self.ko = np.array([np.interp(rho, sy["speeds"], g) for g in sy["gains"].T])

    def adapt(self, e) -> None:
        e = np.asarray(e, float).reshape(self.L)
        try:
            self._adapt(e)
        finally:
            self.k += 1

    def _adapt(self, e: np.ndarray) -> None:
        if self.diverged:
            return
        if not np.all(np.isfinite(e)):
            self._diverge("error")
            return
        ms = float(np.mean(e * e))
        self.ms_fast += self.fast * (ms - self.ms_fast)
        if self.n_ref < self.window:
            if ms > 0.0:
                self.n_ref += 1
                self.ms_ref = max(self.ms_ref, self.ms_fast)
        elif self.ms_fast > self.growth * self.ms_ref:
            self._diverge("growth")
            return
        if self.ff is not None:
            if self.ff == "smlms1":
                g = self.alpha * (self.alpha * e + self.e_prev)  # eq. 35 in the library's sign
            else:
                g = e.copy()  # eq. 11 / 12
            keep = 1.0 - self.mu * self.leak
            for m in range(self.M):
                if self.sat[m]:
                    continue  # anti-windup: a saturated actuator does not adapt
                if self.filtered:
                    x = self.xf[:, m]  # (L, R, T)
                    grad = np.zeros((self.R, self.T))
                    for l in range(self.L):
                        grad += g[l] * x[l]
                else:
                    x = self.u[:, : self.T]
                    grad = g[m] * x
                step = self.mu
                if self.ff == "nlms":
                    step = self.mu / (self.delta + float(np.sum(x * x)))
                self.w[m] = keep * self.w[m] - step * grad
            if not np.all(np.isfinite(self.w)):
                self._diverge("weights non-finite")
                return
            if np.any(np.abs(self.w) > self.wlim):
                self._diverge("weights ran away")
                return
        if self.fb == "smc":
            self.s = self.alpha * e + self.e_prev
        elif self.fb == "mpsmc" and self.predictor != "lines":
            L, M, nae, nu = self.L, self.M, self.nae, self.nu
            errs = self.E[: L * nae].reshape(nae, L).copy()
            ins = self.E[L * nae :].reshape(nu, M).copy()
            errs = np.vstack([e[None, :], errs[:-1]])
            if nu:
                ins = np.vstack([self.U[None, :], ins[:-1]])
            self.E = np.concatenate([errs.ravel(), ins.ravel()])
        self.e_prev = e.copy()

    def update(self, e, r) -> np.ndarray:
        self.adapt(e)
        return self.output(r)

    @property
    def weights(self) -> np.ndarray:
        return self.w.copy()


def make_reference(
    name: str,
    n_refs: int = 1,
    n_act: int = 1,
    n_err: int = 1,
    *,
    path=None,
    design=None,
    limit=None,
    watchdog=None,
    **params,
) -> ReferenceController:
    """Reference twin of ``mslms.control.make_controller(name, ...)``.

    ``design`` is the MPSMC design (an object or dict with A, B, Kz, Kd, n_error_lags); pass every
    algorithm parameter explicitly (the reference has no defaults of its own to mirror).
    """
    ff, fb = FF_RULES[name], FB_LAWS[name]
    fir = _fir_of(path)
    filtered = name == "fxlms" or bool(params.get("filtered", False))
    kw = {}
    if ff is not None:
        kw.update(taps=params["taps"], mu=params["mu"], leakage=params.get("leakage", 0.0))
        if ff == "nlms":
            kw["delta"] = params["delta"]
        if ff == "smlms1":
            kw["alpha"] = params["alpha"]
        if filtered:
            kw["model_fir"] = fir
    if fb == "smc":
        kw.update(gain=params["gain"], epsilon=params["epsilon"], alpha=params["alpha"])
        if fir is not None:
            g0 = dominant_tap(fir)
            kw["direction"] = g0.T / np.max(np.abs(g0))
    if fb == "mpsmc" and params.get("predictor") == "lines":
        kw.update(predictor="lines", mpsmc=lines_design(design["a"], design["b"], ff is not None, **params))
    elif fb == "mpsmc":
        if not isinstance(design, dict):
            design = {k: getattr(design, k) for k in ("A", "B", "Kz", "Kd", "n_error_lags")}
        keep = 1.0 - params.get("input_leak", 0.0)
        if params.get("predictor", "hold") == "ar":
            design = dict(
                design,
                Kp=eq24_prediction_gains(
                    design["A"], design["B"], n_err, params["alpha"], params["horizon"], params["lam"], keep
                ),
            )
            kw.update(predictor="ar", predictor_order=params["predictor_order"], predictor_mu=params["predictor_mu"])
        kw["input_leak"] = 1.0 - keep
        kw["mpsmc"] = design
    if limit is not None:
        kw["limits"] = (-abs(limit), abs(limit)) if np.isscalar(limit) else tuple(limit)
    if watchdog is not None:
        kw.update(
            weight_limit=watchdog.weight_limit,
            drive_limit=watchdog.drive_limit,
            growth_db=watchdog.growth_db,
            window=watchdog.window,
            fast_coef=watchdog.fast_coef,
        )
    return ReferenceController(n_refs, n_act, n_err, ff=ff, fb=fb, **kw)


def run_reference(ctrl: ReferenceController, reference, disturbance, true_fir=None):
    """Close the loop through a true FIR path: e_k = d_k + sum_{m,i} S_{l,m,i} y_{m,k-i}.

    Returns (y (n, M), e (n, L), weights after each sample (n, M, R, T)).
    """
    r = np.asarray(reference, float)
    d = np.asarray(disturbance, float)
    r = r[:, None] if r.ndim == 1 else r
    d = d[:, None] if d.ndim == 1 else d
    n = r.shape[0]
    S = np.eye(ctrl.M)[:, :, None] if true_fir is None else _fir_of(true_fir)
    hist = np.zeros((ctrl.M, S.shape[2]))
    ys = np.zeros((n, ctrl.M))
    es = np.zeros((n, ctrl.L))
    ws = np.zeros((n, *ctrl.w.shape))
    for k in range(n):
        y = ctrl.output(r[k])
        hist[:, 1:] = hist[:, :-1].copy()
        hist[:, 0] = y
        e = d[k].copy()
        for l in range(ctrl.L):
            for m in range(ctrl.M):
                for i in range(S.shape[2]):
                    e[l] += S[l, m, i] * hist[m, i]
        ctrl.adapt(e)
        ys[k], es[k], ws[k] = y, e, ctrl.w
    return ys, es, ws


# ---- MPSMC design, directly from eq. 16-25 -------------------------------------------------------------
def arx_error_state(a, b, min_error_lags: int = 2):
    """E_j = [e_j..e_{j-na'+1}, u_j..u_{j-nb+2}] with e_{j+1} = -sum a_i e_{j+1-i} + sum b_i u_{j+1-i}.

    Returns A, B (E_{j+1} = A E_j + B u_{j+1}) and na'.
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    na, nb = a.shape[0], b.shape[0]
    L, M = b.shape[1], b.shape[2]
    nae = max(na, min_error_lags)
    nu = nb - 1
    n = L * nae + M * nu
    A = np.zeros((n, n))
    B = np.zeros((n, M))

    def eslot(i):  # e_{j-i}
        return slice(i * L, (i + 1) * L)

    def uslot(i):  # u_{j-i}
        return slice(L * nae + i * M, L * nae + (i + 1) * M)

    # new e_{j+1}
    for i in range(1, na + 1):  # -a_i e_{j+1-i}, e_{j+1-i} is error slot i-1
        A[eslot(0), eslot(i - 1)] = -a[i - 1]
    B[eslot(0)] = b[0]  # b_0 u_{j+1}
    for i in range(1, nb):  # b_i u_{j+1-i}: input slot i-1
        A[eslot(0), uslot(i - 1)] = b[i]
    for i in range(1, nae):  # e_{j+1-i} <- e_{j-(i-1)}
        A[eslot(i), eslot(i - 1)] = np.eye(L)
    if nu:
        B[uslot(0)] = np.eye(M)  # u_{j+1}
        for i in range(1, nu):
            A[uslot(i), uslot(i - 1)] = np.eye(M)
    return A, B, nae


def eq24_matrices(A, B, n_err: int, alpha: float, N: int, keep: float = 1.0):
    """Ahat, Bhat, Dhat (eq. 17-18), G (eq. 19), P, H, L (eq. 22) by their definitions; ``keep`` = 1 - the
    input leak (U_j = keep U_{j-1} + dU_j; 1 in the paper)."""
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n, M = B.shape
    Lc = n_err
    nz = n + M
    Ahat = np.zeros((nz, nz))
    Ahat[:n, :n] = A
    Ahat[:n, n:] = keep * B
    Ahat[n:, n:] = keep * np.eye(M)
    Bhat = np.zeros((nz, M))
    Bhat[:n] = B
    Bhat[n:] = np.eye(M)
    Dhat = np.zeros((nz, n))
    Dhat[:n] = np.eye(n)
    G = np.zeros((Lc, nz))
    for l in range(Lc):
        G[l, l] = alpha  # alpha e_j
        G[l, Lc + l] = 1.0  # + e_{j-1}

    def apow(p):
        out = np.eye(nz)
        for _ in range(p):
            out = out @ Ahat
        return out

    P = np.zeros((N * Lc, nz))
    H = np.zeros((N * Lc, N * M))
    Lm = np.zeros((N * Lc, N * nz))
    for i in range(N):  # block row i predicts S_{k+i+1}
        P[i * Lc : (i + 1) * Lc] = G @ apow(i + 1)
        for c in range(i + 1):
            H[i * Lc : (i + 1) * Lc, c * M : (c + 1) * M] = G @ apow(i - c) @ Bhat
            Lm[i * Lc : (i + 1) * Lc, c * nz : (c + 1) * nz] = G @ apow(i - c)
    return dict(Ahat=Ahat, Bhat=Bhat, Dhat=Dhat, G=G, P=P, H=H, L=Lm)


def eq24_delta_u(A, B, n_err: int, alpha: float, N: int, lam_rel: float, Z, d):
    """Eq. 24 with the disturbance held over the horizon (eq. 26), dense inverse:

    dU = -e1^T (H^T H + lam I)^-1 H^T (P Z + L (1_N kron Dhat) d),  lam = lam_rel trace(H^T H) / (N M).
    """
    mats = eq24_matrices(A, B, n_err, alpha, N)
    P, H, Lm, Dhat = mats["P"], mats["H"], mats["L"], mats["Dhat"]
    M = np.asarray(B).shape[1]
    HtH = H.T @ H
    lam = lam_rel * np.trace(HtH) / (N * M)
    inv = np.linalg.inv(HtH + lam * np.eye(N * M))
    d_future = np.kron(np.ones(N), np.asarray(d, float))  # [d, d, ..., d]
    Dblk = np.kron(np.eye(N), Dhat)  # D̂ applied to each future step
    rhs = P @ np.asarray(Z, float) + Lm @ (Dblk @ d_future)
    full = -inv @ H.T @ rhs
    return full[:M]  # e1^T picks ΔU_k


def eq24_prediction_gains(A, B, n_err: int, alpha: float, N: int, lam_rel: float, keep: float = 1.0):
    """Eq. 24's rows for a predicted disturbance sequence d-> = (d_j, ..., d_{j+N-1}), dense inverse, only the
    first ``n_err`` rows of each d (the sensors' rows): (M, N * n_err), columns ordered (step, sensor)."""
    mats = eq24_matrices(A, B, n_err, alpha, N, keep)
    H, Lm, Dhat = mats["H"], mats["L"], mats["Dhat"]
    n, M = np.asarray(B).shape
    HtH = H.T @ H
    lam = lam_rel * np.trace(HtH) / (N * M)
    rows = (np.linalg.inv(HtH + lam * np.eye(N * M)) @ H.T)[:M] @ Lm @ np.kron(np.eye(N), Dhat)  # (M, N n)
    cols = [i * n + l for i in range(N) for l in range(n_err)]
    return rows[:, cols]


# ---- the output-disturbance law with an oscillator bank ("lines"), from its definition ------------------
def lines_design(
    a,
    b,
    has_ff: bool,
    *,
    alpha,
    horizon,
    lam,
    lines_hz,
    fs_hz,
    predictor_q,
    feedforward_hz=None,
    line_sync="fixed",
    sync_reference=None,
    speed_range=(1.0, 1.0),
    fixed_hz=(),
    **_,
):
    """Gains of the "lines" law from the ARX coefficients ``a``, ``b``, by simulating the model.

    Phiy and Gamma are built column by column from the model's free and forced responses, the first move
    from a stacked least-squares problem [Hs; sqrt(lam) I], the Kalman gain by iterating the Riccati
    recursion to its fixed point.  Modelled lines: lines_hz and feedforward_hz merged; with a feedforward
    its lines are modelled, not predicted.  Synchronised to the tachometer (``line_sync = "tach"``) the
    gain is that fixed point at each speed of the schedule: 9 ratios evenly over ``speed_range`` and 1, with
    the lines of ``fixed_hz`` where they are at every speed.
    """
    A, B, nae = arx_error_state(a, b, min_error_lags=1)
    n, M = B.shape
    L = np.asarray(b).shape[1]
    N = horizon

    def outputs(x0, u_seq):  # y_{t+i} = X_{t+i}[:L], i = 0..N, from X_{t-1} = x0 and U_{t..t+N-1}
        x, out = x0.copy(), []
        for i in range(N + 1):
            x = A @ x + B @ (u_seq[i] if i < N else np.zeros(M))
            out.append(x[:L])
        return np.concatenate(out)

    Phiy = np.column_stack([outputs(col, np.zeros((N, M))) for col in np.eye(n)])
    Gamma = np.column_stack([outputs(np.zeros(n), col.reshape(N, M)) for col in np.eye(N * M)])
    Sop = np.zeros((N * L, (N + 1) * L))
    for i in range(N):  # s_{t+i+1} = alpha e_{t+i+1} + e_{t+i}
        for l in range(L):
            Sop[i * L + l, (i + 1) * L + l] = alpha
            Sop[i * L + l, i * L + l] = 1.0
    Hs = Sop @ Gamma
    lam_abs = lam * np.sum(Hs * Hs) / (N * M)
    stacked = np.vstack([Hs, np.sqrt(lam_abs) * np.eye(N * M)])
    first = np.linalg.pinv(stacked)[:M, : N * L]  # U = -pinv([Hs; sqrt(lam) I]) [free surface; 0]
    f = np.unique(np.concatenate([np.ravel(lines_hz), np.ravel([] if feedforward_hz is None else feedforward_hz)]))
    ff = np.ravel([] if feedforward_hz is None else feedforward_hz)
    mask = np.array([not (has_ff and np.any(np.abs(ff - x) < 1e-6)) for x in f], float)
    K2 = 2 * f.size

    def bank(freqs):
        Phi = np.zeros((K2, K2))
        for k, w in enumerate(2 * np.pi * freqs / fs_hz):
            Phi[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[np.cos(w), -np.sin(w)], [np.sin(w), np.cos(w)]]
        return Phi

    Ho = np.zeros(K2)
    Ho[0::2] = 1.0

    def gain(Phi):
        P = np.eye(K2)
        for _ in range(200000):  # prior covariance: P <- Phi (P - P H' H P / (H P H' + 1)) Phi' + q I
            Pn = Phi @ (P - np.outer(P @ Ho, Ho @ P) / (Ho @ P @ Ho + 1.0)) @ Phi.T + predictor_q * np.eye(K2)
            done = np.max(np.abs(Pn - P)) < 1e-15 * np.max(np.abs(P))
            P = Pn
            if done:
                break
        return P @ Ho / (Ho @ P @ Ho + 1.0)

    Phio = bank(f)
    ko = gain(Phio)
    sync = None
    if line_sync == "tach":
        lo, hi = speed_range
        speeds = np.unique(np.concatenate([np.linspace(lo, hi, 9), [1.0]])) if hi > lo else np.ones(1)
        sin_col, cos_col, pair_hz = sync_reference
        fixed = np.array([any(abs(x - y) < 1e-6 for y in fixed_hz) for x in f])  # lines no shaft order moves
        sync = dict(
            sin=sin_col,
            cos=cos_col,
            w0=2 * np.pi * pair_hz / fs_hz,
            ratios=np.where(fixed, 0.0, f / pair_hz),
            turns=np.where(fixed, 2 * np.pi * f / fs_hz, 0.0),
            speeds=speeds,
            gains=np.array([gain(bank(np.where(fixed, f, rho * f))) for rho in speeds]),
        )
    return dict(
        A=A,
        B=B,
        n_error_lags=nae,
        Kx=first @ Sop @ Phiy,
        Kdd=first @ Sop,
        Phio=Phio,
        ko=ko,
        Hp=Ho * np.repeat(mask, 2),
        sync=sync,
    )
