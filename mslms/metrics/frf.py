"""Frequency response functions: the H1 estimator (one input, and several at once), and the closed-form SDOF
force transmissibility.

H1 (Welch averages of ``nperseg``-sample segments, each detrended by its mean and windowed)

    H1(f) = S_xy(f) / S_xx(f),   coherence γ²(f) = |S_xy|² / (S_xx S_yy)

with S_xy = E[conj(X) Y] (``scipy.signal.csd``).  Noise on the output y that is uncorrelated with the input
x averages out of S_xy, so H1 is unbiased under output noise; it lowers γ² to
|H|² S_xx / (|H|² S_xx + S_nn).  Noise on the input biases H1 low (use a clean force measurement as x).
The random error of |H1| is about sqrt((1 - γ²) / (2 K γ²)) relative, K the number of averages; the bias
from a system whose memory is not short against ``nperseg`` (lightly damped modes: resolution fs/nperseg
must be finer than the half-power bandwidth) is the other limit.  Where S_xx is zero H1 is undefined and
is NaN.

The passive bench check (docs/models.md): a mass m on a spring k and damper c in parallel, base fixed,
driven by a force F; the force into the base is (c s + k) z and

    |T(f)| = |F_base / F| = sqrt((1 + (2 ζ r)²) / ((1 - r²)² + (2 ζ r)²)),
    r = f / f_n,  f_n = sqrt(k / m) / (2π),  ζ = c / (2 sqrt(k m)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.signal

from ..core.validation import check_array, check_float, check_int
from .tones import as_channels


@dataclass(frozen=True, eq=False)
class FRF:
    """An estimated frequency response from one input to P outputs.

    Attributes
    ----------
    freq_hz : ndarray, shape (nf,)
        Frequencies, Hz (0 .. fs/2, nperseg // 2 + 1 of them).
    h : ndarray of complex, shape (nf, P)
        H1 = S_xy / S_xx: output units per input unit (NaN where S_xx = 0).
    coherence : ndarray, shape (nf, P)
        Magnitude-squared coherence in [0, 1] (NaN where S_xx or S_yy = 0).
    """

    freq_hz: np.ndarray
    h: np.ndarray
    coherence: np.ndarray


def _noverlap(overlap: float, nperseg: int) -> int:
    """Samples two Welch segments share: the fraction ``overlap`` of ``nperseg``, rounded, at most nperseg - 1."""
    return min(math.floor(overlap * nperseg + 0.5), nperseg - 1)


def h1_frf(x: Any, y: Any, fs_hz: float, nperseg: int = 1024, overlap: float = 0.5, window: str = "hann") -> FRF:
    """H1 estimate of the FRF from the input x to each output column of y.

    Parameters
    ----------
    x : array_like, shape (n,)
        Input (e.g. a broadband gear-mesh force, N).
    y : array_like, shape (n,) or (n, P)
        Outputs sampled with x (e.g. footing forces, N, or accelerations, m/s²).
    fs_hz : float
        Sampling rate, Hz, > 0.
    nperseg : int
        Samples per Welch segment, in [2, n]; the resolution is fs_hz / nperseg.
    overlap : float
        Segment overlap as a fraction of ``nperseg``, in [0, 1).
    window : str
        A window name ``scipy.signal.get_window`` knows (e.g. "hann", "hamming", "boxcar").

    Returns
    -------
    FRF
        ``freq_hz`` (nf,), ``h`` (nf, P), ``coherence`` (nf, P), nf = nperseg // 2 + 1.
    """
    xv = check_array("x", x, ndim=1)
    n = xv.shape[0]
    if n < 2:
        raise ValueError(f"x must have at least 2 samples, got shape {xv.shape}")
    ys = as_channels("y", y)
    if ys.shape[0] != n:
        raise ValueError(f"y must have as many samples as x ({n}), got shape {ys.shape}")
    fs_hz = check_float("fs_hz", fs_hz, 0.0, low_open=True)
    nperseg = check_int("nperseg", nperseg, 2, n)
    overlap = check_float("overlap", overlap, 0.0, 1.0, high_open=True)
    if not isinstance(window, str):
        raise ValueError(f"window must be a window name such as 'hann', got {window!r}")
    try:
        win = scipy.signal.get_window(window, nperseg)
    except ValueError as exc:
        raise ValueError(f"window must be a window name scipy.signal.get_window knows, got {window!r}") from exc
    noverlap = _noverlap(overlap, nperseg)
    kw = dict(fs=fs_hz, window=win, nperseg=nperseg, noverlap=noverlap, detrend="constant", axis=0)
    freq, sxx = scipy.signal.welch(xv, **kw)
    _, syy = scipy.signal.welch(ys, **kw)
    _, sxy = scipy.signal.csd(xv[:, None], ys, **kw)
    sxx = sxx[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(sxx > 0.0, sxy / sxx, np.nan)
        coh = np.where((sxx > 0.0) & (syy > 0.0), np.abs(sxy) ** 2 / (sxx * syy), np.nan)
    return FRF(freq_hz=freq, h=h, coherence=np.minimum(coh, 1.0))


def mimo_impulse_response(u: Any, e: Any, nperseg: int, overlap: float = 0.5) -> np.ndarray:
    """The impulse response of a system with M inputs and L outputs from a record of both, through the
    multi-input H1 estimate H(f) = G_eu(f) G_uu(f)^-1 (Welch, Hann segments, mean removed) and an inverse
    FFT to ``nperseg`` taps.

    Unlike a least-squares FIR of the same record, its length costs no more than the FFTs: it serves as the
    reference a short model is measured against (``nperseg`` must exceed the system's memory, else the
    response wraps around; the inputs must excite every frequency, e.g. independent white noise).

    Parameters
    ----------
    u : array_like, shape (n, M)
        Inputs.
    e : array_like, shape (n, L)
        Outputs, sample j paired with input j (tap 0 is the same-sample response).
    nperseg : int
        Segment length and number of taps, in [2, n].
    overlap : float
        Segment overlap as a fraction of ``nperseg``, in [0, 1).

    Returns
    -------
    ndarray, shape (L, M, nperseg)
    """
    uv, ev = as_channels("u", u), as_channels("e", e)
    n = uv.shape[0]
    if ev.shape[0] != n:
        raise ValueError(f"e must have as many samples as u ({n}), got shape {ev.shape}")
    nperseg = check_int("nperseg", nperseg, 2, n)
    overlap = check_float("overlap", overlap, 0.0, 1.0, high_open=True)
    step = nperseg - _noverlap(overlap, nperseg)
    starts = range(0, n - nperseg + 1, step)
    if len(starts) < uv.shape[1]:
        raise ValueError(
            f"a record of {n} samples gives {len(starts)} segments of {nperseg}: at least as many as the "
            f"{uv.shape[1]} inputs are needed to separate them"
        )
    win = scipy.signal.get_window("hann", nperseg)[:, None]
    guu = np.zeros((nperseg // 2 + 1, uv.shape[1], uv.shape[1]), complex)
    geu = np.zeros((nperseg // 2 + 1, ev.shape[1], uv.shape[1]), complex)
    for a in starts:
        su, se = uv[a : a + nperseg], ev[a : a + nperseg]
        fu = np.fft.rfft((su - su.mean(axis=0)) * win, axis=0)  # (nf, M)
        fe = np.fft.rfft((se - se.mean(axis=0)) * win, axis=0)  # (nf, L)
        guu += np.conj(fu)[:, :, None] * fu[:, None, :]
        geu += fe[:, :, None] * np.conj(fu)[:, None, :]
    # e = H u: G_eu = H P with P[i, j] = U_i conj(U_j) = guu[j, i], so guu H^T = G_eu^T per frequency
    h = np.linalg.solve(guu, np.swapaxes(geu, 1, 2))  # (nf, M, L) = H^T
    ir = np.fft.irfft(np.swapaxes(h, 1, 2), n=nperseg, axis=0)  # (nperseg, L, M)
    return np.ascontiguousarray(np.moveaxis(ir, 0, 2))


def frf_magnitude_db(frf: FRF) -> np.ndarray:
    """20 log10 |H| in dB, shape (nf, P); |H| = 0 gives the (finite) dB of the smallest positive float."""
    if not isinstance(frf, FRF):
        raise ValueError(f"frf must be an FRF, got {type(frf).__name__}")
    mag = np.abs(frf.h)
    return 20.0 * np.log10(np.where(np.isnan(mag), np.nan, np.maximum(mag, np.finfo(np.float64).tiny)))


def sdof_force_transmissibility(freq_hz: Any, m_kg: float, k_n_per_m: float, c_ns_per_m: float) -> np.ndarray:
    """Closed-form force transmissibility |T| of a mass on a parallel spring and damper.

    Parameters
    ----------
    freq_hz : float or array_like, any shape
        Frequencies, Hz, >= 0.
    m_kg : float
        Mass, kg, > 0.
    k_n_per_m : float
        Stiffness, N/m, > 0.
    c_ns_per_m : float
        Viscous damping, N s/m, >= 0.

    Returns
    -------
    ndarray, the shape of ``freq_hz``
        |T| = sqrt((1 + (2ζr)²) / ((1 - r²)² + (2ζr)²)); 1 at r = 0, 1 at r = sqrt(2) for every ζ,
        sqrt(1 + 1/(4ζ²)) at r = 1; inf at r = 1 when c = 0.
    """
    shape = np.shape(freq_hz)
    f = check_array("freq_hz", freq_hz).reshape(shape)
    if np.any(f < 0.0):
        raise ValueError(f"freq_hz must be >= 0, got {f[f < 0.0].flat[0]:g}")
    m = check_float("m_kg", m_kg, 0.0, low_open=True)
    k = check_float("k_n_per_m", k_n_per_m, 0.0, low_open=True)
    c = check_float("c_ns_per_m", c_ns_per_m, 0.0)
    fn = np.sqrt(k / m) / (2.0 * np.pi)
    zeta = c / (2.0 * np.sqrt(k * m))
    r = f / fn
    num = 1.0 + (2.0 * zeta * r) ** 2
    den = (1.0 - r * r) ** 2 + (2.0 * zeta * r) ** 2
    with np.errstate(divide="ignore"):
        return np.sqrt(num / den)


def sdof_force_transmissibility_semi_implicit(
    freq_hz: Any, m_kg: float, k_n_per_m: float, c_ns_per_m: float, dt_s: float
) -> np.ndarray:
    """|F_base / F| of the same SDOF as :func:`sdof_force_transmissibility`, integrated as MuJoCo's
    ``implicitfast`` integrates it: the exact response of the simulated discrete system.

    One step of length dt: the damping implicit in the velocity update, the position from the new velocity,

        v+ = v + β (F - k x - c v),   β = dt / (m + c dt),      x+ = x + dt v+,

    and the base force read at the start of the step, y = k x + c v.  With s = [x, v],
    A = [[1 - dt β k, dt (1 - β c)], [-β k, 1 - β c]], B = [dt β, β], C = [k, c] and
    H(f) = C (z I - A)^-1 B at z = exp(j 2π f dt).  It tends to the continuous closed form as dt -> 0, at
    first order in dt (for the bench, 50 kg on 2e7 N/m, ζ = 0.05, at dt = 5e-5 s: 0.27 dB at 5 fn).

    Parameters
    ----------
    freq_hz : array_like, shape (nf,)
        Frequencies, Hz, >= 0.
    m_kg, k_n_per_m, c_ns_per_m : float
        Mass (> 0), stiffness (> 0) and damping (>= 0).
    dt_s : float
        Time step, s, > 0.

    Returns
    -------
    ndarray, shape (nf,)
        Transmissibility magnitude (dimensionless).
    """
    f = check_array("freq_hz", freq_hz, ndim=1)
    m = check_float("m_kg", m_kg, 0.0, low_open=True)
    k = check_float("k_n_per_m", k_n_per_m, 0.0, low_open=True)
    c = check_float("c_ns_per_m", c_ns_per_m, 0.0)
    dt = check_float("dt_s", dt_s, 0.0, low_open=True)
    beta = dt / (m + c * dt)
    a = np.array([[1.0 - dt * beta * k, dt * (1.0 - beta * c)], [-beta * k, 1.0 - beta * c]])
    b = np.array([dt * beta, beta])
    cv = np.array([k, c])
    z = np.exp(2j * np.pi * f * dt)
    # C (zI - A)^-1 B for a 2x2 A in closed form: adj(zI - A) B / det(zI - A)
    det = (z - a[0, 0]) * (z - a[1, 1]) - a[0, 1] * a[1, 0]
    x0 = (z - a[1, 1]) * b[0] + a[0, 1] * b[1]
    x1 = a[1, 0] * b[0] + (z - a[0, 0]) * b[1]
    return np.abs((cv[0] * x0 + cv[1] * x1) / det)
