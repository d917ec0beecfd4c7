"""Linear models of the control path (actuator drive -> error sensor).

Two representations are used by the controllers:

* :class:`ControlPath`: a multichannel FIR impulse response ``h`` of shape (L, M, n_taps); filtered-x
  controllers filter their reference through it and the signal-level simulation uses it as the true plant.
* :class:`ARXModel`: the input-output model ``e_k = -sum_{i=1..na} a_i e_{k-i} + sum_{i=0..nb-1} b_i u_{k-i}``
  with ``a_i`` (L, L) and ``b_i`` (L, M); MPSMC builds its measurable error state from it.

Both come from a discrete transfer function, a discrete state-space model, or (ARX) a least-squares fit to
input-output data, so a controller can be designed on a plant it was not derived from.

Time convention: ``u_k`` is the drive given at sample k and ``e_k`` the error measured at sample k after
that drive was given, so ``b_0`` is a direct feed-through and a one-sample computation delay is ``b_0 = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy import signal as sps

from ..core.validation import check_array, check_float, check_int


@njit(cache=True, nogil=True)
def _arx_simulate(a, b, u, e):
    """e_k = -sum_i a_i e_{k-i} + sum_i b_i u_{k-i} from rest, into ``e`` (n, L): the recursion of
    :meth:`ARXModel.simulate` (a (na, L, L), b (nb, L, M), u (n, M)), compiled (a per-sample loop)."""
    na, nb = a.shape[0], b.shape[0]
    L, M = e.shape[1], u.shape[1]
    for k in range(u.shape[0]):
        for r in range(L):
            acc = 0.0
            for i in range(1, na + 1):
                if k - i >= 0:
                    v = 0.0
                    for j in range(L):
                        v += a[i - 1, r, j] * e[k - i, j]
                    acc -= v
            for i in range(nb):
                if k - i >= 0:
                    v = 0.0
                    for j in range(M):
                        v += b[i, r, j] * u[k - i, j]
                    acc += v
            e[k, r] = acc


_MAX_AUTO_TAPS = 4096


def _as_mimo_fir(h: np.ndarray) -> np.ndarray:
    h = np.asarray(h, dtype=np.float64)
    if h.ndim == 1:
        h = h[None, None, :]
    if h.ndim != 3:
        raise ValueError(f"fir must have shape (n_taps,) or (L, M, n_taps), got {h.shape}")
    return check_array("fir", h)


@dataclass(frozen=True, eq=False)
class ARXModel:
    """Multichannel ARX model of a control path.

    Parameters
    ----------
    a : ndarray, shape (na, L, L)
        Autoregressive matrices a_1..a_na (the leading identity is implicit).
    b : ndarray, shape (nb, L, M)
        Input matrices b_0..b_{nb-1}; ``b_0`` is the same-sample feed-through.
    """

    a: np.ndarray
    b: np.ndarray

    def __post_init__(self):
        a = check_array("arx.a", self.a, ndim=3)
        b = check_array("arx.b", self.b, ndim=3)
        if a.shape[1] != a.shape[2] or a.shape[1] != b.shape[1]:
            raise ValueError(f"arx.a must be (na, L, L) and arx.b (nb, L, M) with one L, got {a.shape}, {b.shape}")
        if b.shape[0] < 1:
            raise ValueError("arx.b must hold at least b_0 (nb >= 1)")
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)

    @property
    def n_err(self) -> int:
        return self.b.shape[1]

    @property
    def n_act(self) -> int:
        return self.b.shape[2]

    @classmethod
    def from_tf(cls, num, den) -> ARXModel:
        """SISO ARX from a discrete transfer function in powers of z^-1 (scipy ``lfilter`` convention)."""
        num = check_array("num", np.atleast_1d(num), ndim=1)
        den = check_array("den", np.atleast_1d(den), ndim=1)
        if den[0] == 0.0:
            raise ValueError("den[0] must be non-zero (normalised to 1)")
        num, den = num / den[0], den / den[0]
        a = den[1:].reshape(-1, 1, 1) if den.size > 1 else np.zeros((0, 1, 1))
        return cls(a=a, b=num.reshape(-1, 1, 1))

    @classmethod
    def fit(cls, u, e, na: int, nb: int) -> ARXModel:
        """Least-squares ARX fit to input-output records.

        Parameters
        ----------
        u : ndarray, shape (n,) or (n, M)
            Drive given at each sample.
        e : ndarray, shape (n,) or (n, L)
            Error measured at each sample (after that sample's drive).
        na, nb : int
            Number of autoregressive matrices (>= 0) and of input matrices (>= 1).
        """
        na = check_int("na", na, low=0)
        nb = check_int("nb", nb, low=1)
        u = check_array("u", u)
        e = check_array("e", e)
        u = u[:, None] if u.ndim == 1 else u
        e = e[:, None] if e.ndim == 1 else e
        if u.ndim != 2 or e.ndim != 2 or u.shape[0] != e.shape[0]:
            raise ValueError(f"u and e must be (n, M) and (n, L) with one n, got {u.shape}, {e.shape}")
        n, m = u.shape
        l = e.shape[1]
        lag = max(na, nb - 1)
        rows = n - lag
        if rows < (na * l + nb * m) * 2:
            raise ValueError(f"ARX fit needs more data: {n} samples for na={na}, nb={nb}, L={l}, M={m}")
        cols = [-e[lag - i : n - i] for i in range(1, na + 1)] + [u[lag - i : n - i] for i in range(nb)]
        phi = np.hstack(cols)  # (rows, na*L + nb*M)
        theta, *_ = np.linalg.lstsq(phi, e[lag:], rcond=None)  # (na*L + nb*M, L)
        a = theta[: na * l].reshape(na, l, l).transpose(0, 2, 1)
        b = theta[na * l :].reshape(nb, m, l).transpose(0, 2, 1)
        return cls(a=np.ascontiguousarray(a), b=np.ascontiguousarray(b))

    def simulate(self, u) -> np.ndarray:
        """Noise-free response (n, L) to a drive record ``u`` (n, M) from rest."""
        u = check_array("u", u)
        u = u[:, None] if u.ndim == 1 else u
        if u.shape[1] != self.n_act:
            raise ValueError(f"u must have shape (n, M={self.n_act}), got {u.shape}")
        e = np.zeros((u.shape[0], self.n_err))
        _arx_simulate(self.a, self.b, u, e)
        return e

    def impulse(self, n_taps: int) -> np.ndarray:
        """FIR impulse response (L, M, n_taps)."""
        n_taps = check_int("n_taps", n_taps)
        h = np.zeros((self.n_err, self.n_act, n_taps))
        for m in range(self.n_act):
            u = np.zeros((n_taps, self.n_act))
            u[0, m] = 1.0
            h[:, m, :] = self.simulate(u).T
        return h

    def fit_error_db(self, u, e) -> float:
        """Normalised simulation error 10 log10(|e - e_model|^2 / |e|^2) on a record (held-out data)."""
        e = check_array("e", e)
        e = e[:, None] if e.ndim == 1 else e
        err = e - self.simulate(u)
        return float(10.0 * np.log10(np.sum(err**2) / max(np.sum(e**2), 1e-300)))

    def error_state_space(self, min_error_lags: int = 2) -> tuple[np.ndarray, np.ndarray, int]:
        """Measurable error-state realisation E_{j+1} = A E_j + B U_j (+ d_j) of this model.

        E_j stacks [e_j, ..., e_{j-na'+1}, u_j, ..., u_{j-nb+2}] with na' = max(na, min_error_lags) error
        slots (L each) and nb-1 input slots (M each); U_j is the drive of the next sample.

        Returns
        -------
        A : ndarray, shape (n, n)
        B : ndarray, shape (n, M)
        n_error_lags : int
            na', the number of error slots (the sliding surface needs e_j and e_{j-1}).
        """
        l, m = self.n_err, self.n_act
        na, nb = self.a.shape[0], self.b.shape[0]
        nae = max(na, min_error_lags)
        nu = nb - 1
        n = l * nae + m * nu
        A = np.zeros((n, n))
        B = np.zeros((n, m))
        for i in range(na):  # e_{j+1} = -a_{i+1} e_{j-i} + ...
            A[:l, i * l : (i + 1) * l] = -self.a[i]
        for i in range(1, nb):  # ... + b_i u_{j+1-i}, u_{j+1-i} sits in input slot i-1
            A[:l, l * nae + (i - 1) * m : l * nae + i * m] = self.b[i]
        B[:l] = self.b[0]
        for i in range(1, nae):  # shift the error history
            A[i * l : (i + 1) * l, (i - 1) * l : i * l] = np.eye(l)
        if nu > 0:
            B[l * nae : l * nae + m] = np.eye(m)  # input slot 0 takes U_j
            for i in range(1, nu):
                r0 = l * nae + i * m
                A[r0 : r0 + m, r0 - m : r0] = np.eye(m)
        return A, B, nae


@dataclass(frozen=True, eq=False)
class ControlPath:
    """Multichannel FIR model of a control path.

    Parameters
    ----------
    fir : ndarray, shape (L, M, n_taps)
        Impulse response from each actuator drive (M) to each error sensor (L), sample 0 = same sample.
    arx : ARXModel or None
        Exact ARX form when the path was built from a transfer function; otherwise fitted on demand.
    """

    fir: np.ndarray
    arx: ARXModel | None = None

    def __post_init__(self):
        object.__setattr__(self, "fir", _as_mimo_fir(self.fir))

    @property
    def n_err(self) -> int:
        return self.fir.shape[0]

    @property
    def n_act(self) -> int:
        return self.fir.shape[1]

    @property
    def n_taps(self) -> int:
        return self.fir.shape[2]

    @classmethod
    def identity(cls, n: int = 1) -> ControlPath:
        """e = d + y with no dynamics and no delay (the paper's plain adaptive-filter setting)."""
        n = check_int("n", n)
        return cls(fir=np.eye(n)[:, :, None], arx=ARXModel(a=np.zeros((0, n, n)), b=np.eye(n)[None]))

    @classmethod
    def from_fir(cls, h) -> ControlPath:
        return cls(fir=h)

    @classmethod
    def from_tf(cls, num, den, n_taps: int | None = None, tol: float = 1e-12) -> ControlPath:
        """SISO path from a discrete transfer function (powers of z^-1); FIR truncated at ``n_taps``
        or, when None, where the impulse-response tail energy falls below ``tol`` of the total."""
        arx = ARXModel.from_tf(num, den)
        num = np.atleast_1d(np.asarray(num, float))
        den = np.atleast_1d(np.asarray(den, float))
        if n_taps is None:
            h = sps.lfilter(num, den, np.r_[1.0, np.zeros(_MAX_AUTO_TAPS - 1)])
            n_taps = _tail_length(h, tol)
        else:
            n_taps = check_int("n_taps", n_taps)
            h = sps.lfilter(num, den, np.r_[1.0, np.zeros(n_taps - 1)])
        return cls(fir=h[:n_taps], arx=arx)

    @classmethod
    def from_ss(cls, A, B, C, D, n_taps: int | None = None, tol: float = 1e-12) -> ControlPath:
        """Path from a discrete state-space model x+ = A x + B u, e = C x + D u (any L, M)."""
        A = check_array("A", A, ndim=2)
        B = check_array("B", B, ndim=2)
        C = check_array("C", C, ndim=2)
        D = check_array("D", D, ndim=2)
        nx = A.shape[0]
        if A.shape != (nx, nx) or B.shape[0] != nx or C.shape[1] != nx or D.shape != (C.shape[0], B.shape[1]):
            raise ValueError(f"inconsistent state-space shapes A{A.shape} B{B.shape} C{C.shape} D{D.shape}")
        limit = _MAX_AUTO_TAPS if n_taps is None else check_int("n_taps", n_taps)
        h = np.zeros((C.shape[0], B.shape[1], limit))
        h[:, :, 0] = D
        x = B.copy()
        for i in range(1, limit):
            h[:, :, i] = C @ x
            x = A @ x
        if n_taps is None:
            h = h[:, :, : _tail_length(np.sqrt(np.sum(h**2, axis=(0, 1))), tol)]
        return cls(fir=h)

    def to_arx(self, na: int = 4, nb: int = 4, n_samples: int = 4096, seed: int = 0) -> ARXModel:
        """The exact ARX model if known, else a least-squares fit to this path's white-noise response."""
        if self.arx is not None:
            return self.arx
        rng = np.random.default_rng(seed)
        u = rng.standard_normal((n_samples, self.n_act))
        return ARXModel.fit(u, self.response(u), na, nb)

    def response(self, u) -> np.ndarray:
        """The path's output (n, L) to a drive record ``u`` (n, M) from rest: e_l = sum_m h_lm * u_m."""
        u = check_array("u", u)
        u = u[:, None] if u.ndim == 1 else u
        out = np.zeros((u.shape[0], self.n_err))
        for l in range(self.n_err):
            for m in range(self.n_act):
                out[:, l] += np.convolve(u[:, m], self.fir[l, m])[: u.shape[0]]
        return out

    def dominant_gain(self) -> np.ndarray:
        """The (L, M) tap block of largest Frobenius norm: the sign and direction of the path's gain.

        Sliding-mode feedback needs the sign of the path gain; the steady (DC) gain of an accelerometer
        path is zero, so the dominant impulse-response sample is used instead.
        """
        k = int(np.argmax(np.sum(self.fir**2, axis=(0, 1))))
        return self.fir[:, :, k].copy()

    def frequency_response(self, freqs_hz, fs_hz: float) -> np.ndarray:
        """Complex frequency response (n_freq, L, M) at ``freqs_hz``."""
        fs_hz = check_float("fs_hz", fs_hz, low=0.0, low_open=True)
        f = np.atleast_1d(np.asarray(freqs_hz, float))
        z = np.exp(-2j * np.pi * np.outer(f / fs_hz, np.arange(self.n_taps)))  # (nf, n)
        return np.einsum("fn,lmn->flm", z, self.fir)


def _tail_length(h: np.ndarray, tol: float) -> int:
    energy = np.cumsum(h[::-1] ** 2)[::-1]  # energy from each index to the end
    total = energy[0]
    if total == 0.0:
        return 1
    keep = np.nonzero(energy > tol * total)[0]
    return int(keep[-1] + 1) if keep.size else 1
