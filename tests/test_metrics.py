"""Evaluation metrics against oracles: exact tones, Parseval, scipy's freqz, the SDOF equation of motion,
analytic decay and clipping times.  Every bad input is a ValueError naming the parameter and the value."""

from __future__ import annotations

import itertools
import math
import re
import subprocess
import sys

import numpy as np
import pytest
import scipy.signal as ss

import mslms.metrics as mm


def raises_naming(fn, name: str, value: str | None):
    """fn() raises ValueError whose message names ``name`` (as a word) and shows ``value``."""
    with pytest.raises(ValueError) as info:
        fn()
    msg = str(info.value)
    assert re.search(rf"(?<![\w.]){re.escape(name)}(?!\w)", msg), f"{name!r} not named in: {msg}"
    if value is not None:
        assert value in msg, f"value {value!r} not shown in: {msg}"
    return msg


def tones(t, freqs, amps, phases):
    """Σ A cos(2π f t + φ), shape of t."""
    return sum(a * np.cos(2 * np.pi * f * t + p) for f, a, p in zip(freqs, amps, phases, strict=True))


# ---- tones ------------------------------------------------------------------------------------------------
def test_pure_tone_exact_amplitude_and_phase_on_whole_periods():
    fs = 8000.0
    n = 12345  # not a multiple of any period: the window is the last whole periods
    t = np.arange(n) / fs
    for f in (50.0, 200.0, 1000.0, 1600.0):  # fs / f = 160, 40, 8, 5 samples: whole-period windows exist
        amp, phase = 0.37 + f / 1e4, -1.1 + f / 1e3
        x = np.c_[amp * np.cos(2 * np.pi * f * t + phase), -2.0 * amp * np.cos(2 * np.pi * f * t + phase)]
        ph, win = mm.tone_phasors(x, f, fs)
        period = round(fs / f)
        assert win[0] % period == 0 and n - period < win[0] <= n
        np.testing.assert_allclose(ph[0], [amp * np.exp(1j * phase), -2.0 * amp * np.exp(1j * phase)], atol=1e-9)
        a, win2 = mm.tone_amplitudes(x[:, 0], f, fs, return_window=True)
        assert a.shape == (1, 1) and win2[0] == win[0]
        assert abs(a[0, 0] - amp) < 1e-9


def test_harmonic_lines_exact_with_fundamental():
    fs, f0 = 8000.0, 20.0  # 400 samples per fundamental period
    freqs = f0 * np.array([3, 7, 8, 50])
    amps, phases = np.array([1.0, 0.2, 3e-4, 0.05]), np.array([0.3, -2.0, 1.0, 2.9])
    n = 9999
    x = tones(np.arange(n) / fs, freqs, amps, phases)
    ph, win = mm.tone_phasors(x, freqs, fs, fundamental_hz=f0)
    assert np.all(win == 9600)  # 24 whole periods of the fundamental, the last samples
    np.testing.assert_allclose(ph[:, 0], amps * np.exp(1j * phases), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(mm.tone_window(n, freqs, fs, f0), win)


def test_window_off_whole_periods_stays_within_stated_bound():
    fs, f0 = 10000.0, 23.7  # 421.94... samples per period: the window is off by up to half a sample
    freqs = f0 * np.array([5, 12, 13, 40])
    amps, phases = np.array([1.0, 0.5, 0.25, 0.8]), np.array([0.1, 1.2, -0.7, 2.2])
    for n in (5000, 30001, 77777):
        x = tones(np.arange(n) / fs, freqs, amps, phases)
        amp, win = mm.tone_amplitudes(x, freqs, fs, fundamental_hz=f0, return_window=True)
        w = int(win[0])
        m = round(w * f0 / fs)
        assert abs(w - m * fs / f0) <= 0.5 and (m + 1) * fs / f0 > n + 0.5  # longest whole-period window
        bound = math.pi / (2 * w) * amps.sum()  # module docstring: lines with f + f' <= fs/2
        assert np.all(np.abs(amp[:, 0] - amps) <= bound), (n, np.abs(amp[:, 0] - amps), bound)


def test_sidebands_separated_with_fundamental_and_leaky_without():
    fs, f0 = 10000.0, 25.0
    mesh = 40 * f0
    freqs = np.array([mesh - 2 * f0, mesh - f0, mesh, mesh + f0, mesh + 2 * f0])
    amps = np.array([2e-4, 1e-3, 1.0, 1e-3, 5e-4])
    phases = np.array([0.5, -1.0, 0.3, 2.0, -2.5])
    x = tones(np.arange(20000 - 37) / fs, freqs, amps, phases)
    with_f0 = mm.tone_amplitudes(x, freqs, fs, fundamental_hz=f0)[:, 0]
    np.testing.assert_allclose(with_f0, amps, rtol=1e-8)  # 1e-8 of a line 5000 times smaller than the mesh
    alone, win = mm.tone_amplitudes(x, freqs, fs, return_window=True)
    assert len(set(win.tolist())) == len(freqs)  # each line its own whole periods, not the fundamental's
    sideband_error = np.abs(alone[:, 0] - amps)[[0, 1, 3, 4]] / amps[[0, 1, 3, 4]]
    assert np.all(sideband_error > 0.1)  # the mesh tone leaks into every sideband window
    assert abs(alone[2, 0] - 1.0) < 1e-2  # the mesh itself is barely touched by the small sidebands


def test_tone_attenuation_of_scaled_record():
    fs, f0 = 4000.0, 10.0
    freqs = np.array([100.0, 110.0, 330.0])
    t = np.arange(8000) / fs
    x = tones(t, freqs, [1.0, 0.1, 0.4], [0.0, 1.0, 2.0])
    x_off = np.c_[x, 3.0 * x]
    x_on = np.c_[x / 10.0, 3.0 * x / 0.5][:6000]  # control on: a shorter record is fine
    att = mm.tone_attenuation_db(x_off, x_on, freqs, fs, fundamental_hz=f0)
    assert att.shape == (3, 2)
    np.testing.assert_allclose(att[:, 0], 20.0, atol=1e-9)
    np.testing.assert_allclose(att[:, 1], 20.0 * np.log10(0.5), atol=1e-9)
    removed = mm.tone_attenuation_db(x, np.zeros_like(x), freqs, fs, fundamental_hz=f0)
    np.testing.assert_allclose(removed, 240.0)  # the documented floor, not inf
    nothing = mm.tone_attenuation_db(np.zeros(100), np.zeros(100), 100.0, fs)
    assert nothing[0, 0] == 0.0


# ---- broadband --------------------------------------------------------------------------------------------
def test_band_rms_of_white_noise_is_variance_times_band_fraction():
    rng = np.random.default_rng(7)
    fs, n, sigma = 1000.0, 2**16, 2.0
    x = sigma * rng.standard_normal((n, 2))
    for lo, hi in [(100.0, 250.0), (10.0, 500.0), (400.0, 420.0)]:
        frac = (hi - lo) / (fs / 2)
        bins = frac * n / 2  # each bin's power ~ exponential: the band sum has relative std 1/sqrt(bins)
        ms = mm.band_rms(x, fs, (lo, hi)) ** 2
        np.testing.assert_allclose(ms, sigma**2 * frac, rtol=5.0 / math.sqrt(bins))
    np.testing.assert_allclose(mm.band_rms(x, fs), np.sqrt(np.mean(x**2, axis=0)), rtol=1e-12)


@pytest.mark.parametrize("n", [4096, 4097])
def test_band_squares_add_up_to_total_parseval(n):
    rng = np.random.default_rng(n)
    fs = 2000.0
    x = rng.standard_normal((n, 3)) + np.array([0.5, -1.0, 0.0])  # DC included
    df = fs / n
    edges = np.r_[0.5 * df, (np.array([37, 400, 401, 1500]) + 0.5) * df, fs / 2]  # between bins: disjoint
    total = sum(mm.band_rms(x, fs, (lo, hi)) ** 2 for lo, hi in itertools.pairwise(edges))
    total = total + np.mean(x, axis=0) ** 2  # the DC bin lies below every band
    np.testing.assert_allclose(total, np.mean(x**2, axis=0), rtol=1e-12)


def test_band_edges_are_inclusive():
    fs, n = 1000.0, 1000
    f = 125.0  # exactly on bin 125
    x = 2.0 * np.cos(2 * np.pi * f * np.arange(n) / fs)
    np.testing.assert_allclose(mm.band_rms(x, fs, (f, 200.0)), [math.sqrt(2.0)], rtol=1e-12)
    np.testing.assert_allclose(mm.band_rms(x, fs, (50.0, f)), [math.sqrt(2.0)], rtol=1e-12)
    assert mm.band_rms(x, fs, (f + 0.5, 200.0))[0] < 1e-12


def test_broadband_attenuation_of_scaled_record():
    rng = np.random.default_rng(3)
    x = rng.standard_normal((5000, 2))
    x_on = x * np.array([0.1, 2.0])
    np.testing.assert_allclose(mm.broadband_attenuation_db(x, x_on, 500.0, (20.0, 100.0)), [20.0, -6.0206], atol=1e-4)
    np.testing.assert_allclose(mm.broadband_attenuation_db(x, np.zeros_like(x), 500.0), 240.0)


# ---- FRF --------------------------------------------------------------------------------------------------
FILTERS = {"fir": ([1.0, 0.5, -0.3], [1.0]), "butter2": ss.butter(2, 0.2)}


@pytest.mark.parametrize("name", list(FILTERS))
def test_h1_of_known_filter_matches_freqz(name):
    b, a = FILTERS[name]
    rng = np.random.default_rng(11)
    fs, n, nperseg = 1000.0, 2**17, 1024
    x = rng.standard_normal(n)
    y = ss.lfilter(b, a, x)
    frf = mm.h1_frf(x, np.c_[y, -2.0 * y], fs, nperseg=nperseg)
    _, h_true = ss.freqz(b, a, worN=frf.freq_hz, fs=fs)
    assert frf.h.shape == frf.coherence.shape == (nperseg // 2 + 1, 2)
    np.testing.assert_allclose(frf.freq_hz, np.arange(nperseg // 2 + 1) * fs / nperseg)
    strong = np.abs(h_true) > 0.1 * np.abs(h_true).max()  # butter2 has a zero at fs/2
    # Without output noise the only part of y not explained by x inside a segment is the response to input
    # from before the segment: a fraction ~ (impulse-response memory, 1-3 samples) / nperseg of the power,
    # so 1 - γ² is ~1e-3 and the random error of H1 per bin sqrt((1-γ²)/(2Kγ²)) with K >= n/nperseg
    # averages; the window's resolution bias ~ |H''| (fs/nperseg)² is far below it for these smooth filters.
    k = n // nperseg
    coh = frf.coherence[:, 0]
    assert np.all(coh[strong] > 0.98)
    sigma = np.sqrt((1 - coh) / (2 * k * coh)) * np.abs(h_true)
    assert np.all(np.abs(frf.h[strong, 0] - h_true[strong]) <= 6 * sigma[strong] + 1e-6)
    np.testing.assert_allclose(frf.h[:, 1], -2.0 * frf.h[:, 0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(mm.frf_magnitude_db(frf)[:, 0], 20 * np.log10(np.abs(frf.h[:, 0])))


def test_h1_unbiased_under_output_noise_while_coherence_drops():
    b, a = FILTERS["butter2"]
    rng = np.random.default_rng(5)
    fs, n, nperseg = 1000.0, 2**17, 512
    x = rng.standard_normal(n)
    sigma_n = 0.7
    y = ss.lfilter(b, a, x) + sigma_n * rng.standard_normal(n)
    frf = mm.h1_frf(x, y, fs, nperseg=nperseg, overlap=0.5, window="hann")
    _, h_true = ss.freqz(b, a, worN=frf.freq_hz, fs=fs)
    g2 = np.abs(h_true) ** 2 / (np.abs(h_true) ** 2 + sigma_n**2)  # white x (var 1) and white noise
    band = (frf.freq_hz > 5.0) & (frf.freq_hz < 150.0)  # |H| ~ 1: γ² ~ 0.67
    k = n // nperseg  # non-overlapped count: conservative for 50 % overlap
    sigma = np.sqrt((1 - g2) / (2 * k * g2)) * np.abs(h_true)
    err = frf.h[:, 0] - h_true
    assert np.all(np.abs(err[band]) <= 6 * sigma[band])  # random error only...
    assert abs(np.mean(err[band] / h_true[band])) <= 6 * np.mean(sigma[band]) / math.sqrt(band.sum())  # ...no bias
    sigma_g = np.sqrt(2.0 * g2) * (1 - g2) / math.sqrt(k)
    assert np.all(np.abs(frf.coherence[band, 0] - g2[band]) <= 6 * sigma_g[band] + 0.01)
    assert np.all(frf.coherence[band, 0] < 0.8)


def test_sdof_transmissibility_closed_form_properties():
    m, k = 2.0, 8.0e4
    fn = math.sqrt(k / m) / (2 * math.pi)
    for zeta in (0.02, 0.1, 0.5):
        c = 2 * zeta * math.sqrt(k * m)
        t = mm.sdof_force_transmissibility(np.array([0.0, fn, math.sqrt(2) * fn]), m, k, c)
        np.testing.assert_allclose(t, [1.0, math.sqrt(1 + 1 / (4 * zeta**2)), 1.0], rtol=1e-12)
        f = np.linspace(0.0, 5 * fn, 20001)
        tf = mm.sdof_force_transmissibility(f, m, k, c)
        s = 2j * np.pi * f  # equation of motion m z'' + c z' + k z = F; base force (c s + k) z
        np.testing.assert_allclose(tf, np.abs((c * s + k) / (m * s**2 + c * s + k)), rtol=1e-10)
        assert np.all(tf[f > math.sqrt(2) * fn * 1.0001] < 1.0)  # isolation above sqrt(2) fn
        if zeta <= 0.1:  # light damping: peak near r = 1 of about sqrt(1 + 1/(4ζ²))
            i = int(np.argmax(tf))
            assert abs(f[i] / fn - 1.0) < zeta
            assert abs(tf[i] / math.sqrt(1 + 1 / (4 * zeta**2)) - 1.0) < 2 * zeta**2
    assert mm.sdof_force_transmissibility(3.0, m, k, 10.0).shape == ()


# ---- convergence ------------------------------------------------------------------------------------------
def decaying(fs, t_on, tau, a0, floor, f=50.0, duration=8.0):
    """Sine of amplitude a0 before t_on, then floor + a0 exp(-(t - t_on)/tau)."""
    t = np.arange(round(duration * fs)) / fs
    env = np.where(t < t_on, a0 + floor, floor + a0 * np.exp(-np.clip(t - t_on, 0.0, None) / tau))
    return t, env * np.sin(2 * np.pi * f * t)


def test_convergence_time_of_exponential_decay_matches_analytic():
    fs, t_on, smooth = 2000.0, 0.5, 0.1  # 0.1 s = 5 whole periods of the 50 Hz carrier
    for tau, tol_db in [(0.3, 1.0), (0.1, 3.0), (0.5, 0.5)]:
        a0, floor = 1.0, 0.01
        _, e = decaying(fs, t_on, tau, a0, floor)
        expected = tau * math.log(a0 / (floor * (10 ** (tol_db / 20) - 1)))  # envelope reaches floor·10^(tol/20)
        got = mm.convergence_time_s(e, fs, t_on, tol_db=tol_db, smooth_s=smooth, final_window_s=1.0)
        # centre-stamped windows carry no lag: what is left is the window's smoothing of a convex envelope
        # (a few ms here), well inside the smoothing window's resolution
        assert got is not None and abs(got - expected) <= smooth / 10, (tau, got, expected)


def test_convergence_channels_growth_and_short_records():
    fs, t_on = 2000.0, 0.5
    _, fast = decaying(fs, t_on, 0.1, 1.0, 0.01)
    _, slow = decaying(fs, t_on, 0.4, 1.0, 0.01)
    both = mm.convergence_time_s(np.c_[fast, slow], fs, t_on)
    assert both == mm.convergence_time_s(slow, fs, t_on) > mm.convergence_time_s(fast, fs, t_on)
    t = np.arange(16000) / fs
    steady = np.sin(2 * np.pi * 50 * t)
    assert abs(mm.convergence_time_s(steady, fs, t_on, smooth_s=0.1) - 0.05) <= 1 / fs  # resolution floor
    growing = np.exp((t - t_on) / 0.5) * np.sin(2 * np.pi * 50 * t)  # 17 dB per second: never steady
    assert mm.convergence_time_s(growing, fs, t_on) is None
    assert mm.convergence_time_s(np.c_[steady, growing], fs, t_on) is None
    assert mm.convergence_time_s(steady, fs, 7.5, final_window_s=1.0) is None  # 0.5 s left < final window
    assert mm.convergence_time_s(steady, fs, 100.0) is None


def test_running_rms_of_steady_sine_and_floor_precision():
    fs = 1000.0
    t = np.arange(5000) / fs
    e = np.where(t < 1.0, 1e4, 1e-6) * np.sin(2 * np.pi * 20 * t)  # 200 dB drop: summed backwards, kept
    tc, r = mm.running_rms(e, fs, smooth_s=0.25, t_start_s=1.0)
    assert tc[0] == pytest.approx(1.0 + 0.1245) and r.shape == (4000 - 249, 1)
    np.testing.assert_allclose(r[:, 0], 1e-6 / math.sqrt(2), rtol=1e-9)


# ---- effort -----------------------------------------------------------------------------------------------
def test_effort_of_sine_and_clipped_sine():
    per, periods = 4000, 10  # samples per period: a multiple of 4, so a sample sits on each crest
    k = np.arange(per * periods)
    amp = 80.0
    v = amp * np.sin(2 * np.pi * k / per)
    res = mm.effort(np.c_[v, 0.5 * v])
    assert res["rms_v"] == pytest.approx(amp / math.sqrt(2), rel=1e-12)
    assert res["peak_v"] == pytest.approx(amp, rel=1e-12)
    assert res["saturated_fraction"] == 0.0
    np.testing.assert_allclose(res["rms_v_per_actuator"], [amp / math.sqrt(2), amp / (2 * math.sqrt(2))])
    np.testing.assert_allclose(res["peak_v_per_actuator"], [amp, amp / 2])
    lim = 50.0
    clipped = np.clip(v, -lim, lim)
    expected = 1 - 2 / math.pi * math.asin(lim / amp)  # time share with |sin| >= lim/amp
    for limits in (lim, (-lim, lim), np.array([[-lim, lim]])):
        res = mm.effort(clipped, limits)
        assert abs(res["saturated_fraction"] - expected) <= 4.0 / per  # 4 crossings per period, 1 sample each
    one_sided = mm.effort(np.c_[clipped, np.zeros_like(v)], np.array([[-100.0, lim], [-1.0, 1.0]]))
    assert abs(one_sided["saturated_fraction"] - expected / 2) <= 4.0 / per
    np.testing.assert_allclose(one_sided["saturated_fraction_per_actuator"][1], 0.0)


# ---- validation -------------------------------------------------------------------------------------------
X = np.zeros(1000)
BAD = [
    ("tone fs", lambda: mm.tone_amplitudes(X, 10.0, 0.0), "fs_hz", "0"),
    ("tone fs neg", lambda: mm.tone_amplitudes(X, 10.0, -5.0), "fs_hz", "-5"),
    ("tone freq at nyquist", lambda: mm.tone_amplitudes(X, 500.0, 1000.0), "freqs_hz", "500"),
    ("tone freq zero", lambda: mm.tone_amplitudes(X, [10.0, 0.0], 1000.0), "freqs_hz", "0"),
    ("tone freq 2-D", lambda: mm.tone_amplitudes(X, [[10.0]], 1000.0), "freqs_hz", "(1, 1)"),
    ("tone x 3-D", lambda: mm.tone_amplitudes(np.zeros((10, 2, 2)), 10.0, 1000.0), "x", "(10, 2, 2)"),
    ("tone x nan", lambda: mm.tone_amplitudes(np.r_[X, np.nan], 10.0, 1000.0), "x", "nan"),
    ("tone x short", lambda: mm.tone_amplitudes(np.zeros(50), 10.0, 1000.0), "x", "50"),
    ("tone not harmonic", lambda: mm.tone_amplitudes(X, [20.0, 25.0], 1000.0, 10.0), "freqs_hz", "25"),
    ("tone fundamental", lambda: mm.tone_amplitudes(X, 20.0, 1000.0, -1.0), "fundamental_hz", "-1"),
    ("tone short f0", lambda: mm.tone_amplitudes(np.zeros(50), 20.0, 1000.0, 10.0), "x", "50"),
    ("window n", lambda: mm.tone_window(0, 10.0, 1000.0), "n", "0"),
    ("att channels", lambda: mm.tone_attenuation_db(np.zeros((1000, 2)), X, 10.0, 1e3), "x_on", "(1000, 1)"),
    ("att short on", lambda: mm.tone_attenuation_db(X, np.zeros(50), 10.0, 1e3), "x_on", "50"),
    ("att floor", lambda: mm.tone_attenuation_db(X, X, 10.0, 1e3, floor_rel=0.0), "floor_rel", "0"),
    ("band fs", lambda: mm.band_rms(X, 0.0), "fs_hz", "0"),
    ("band above nyquist", lambda: mm.band_rms(X, 1000.0, (10.0, 600.0)), "band_hz", "600"),
    ("band low zero", lambda: mm.band_rms(X, 1000.0, (0.0, 100.0)), "band_hz", "0"),
    ("band reversed", lambda: mm.band_rms(X, 1000.0, (200.0, 100.0)), "band_hz", "200"),
    ("band shape", lambda: mm.band_rms(X, 1000.0, (1.0, 2.0, 3.0)), "band_hz", "3"),
    ("band x 3-D", lambda: mm.band_rms(np.zeros((4, 1, 1)), 1000.0), "x", "(4, 1, 1)"),
    ("bb channels", lambda: mm.broadband_attenuation_db(X, np.zeros((10, 3)), 1e3), "x_on", "(10, 3)"),
    ("frf x 2-D", lambda: mm.h1_frf(np.zeros((1000, 2)), X, 1e3), "x", "(1000, 2)"),
    ("frf y length", lambda: mm.h1_frf(X, np.zeros(999), 1e3, nperseg=64), "y", "(999, 1)"),
    ("frf nperseg > n", lambda: mm.h1_frf(X, X, 1e3, nperseg=2048), "nperseg", "2048"),
    ("frf nperseg 1", lambda: mm.h1_frf(X, X, 1e3, nperseg=1), "nperseg", "1"),
    ("frf nperseg float", lambda: mm.h1_frf(X, X, 1e3, nperseg=64.0), "nperseg", "64"),
    ("frf fs", lambda: mm.h1_frf(X, X, -1.0, nperseg=64), "fs_hz", "-1"),
    ("frf overlap", lambda: mm.h1_frf(X, X, 1e3, nperseg=64, overlap=1.0), "overlap", "1"),
    ("frf window", lambda: mm.h1_frf(X, X, 1e3, nperseg=64, window="nowindow"), "window", "nowindow"),
    ("frf mag", lambda: mm.frf_magnitude_db(np.zeros(3)), "frf", "ndarray"),
    ("sdof freq", lambda: mm.sdof_force_transmissibility([1.0, -2.0], 1.0, 1.0, 0.1), "freq_hz", "-2"),
    ("sdof mass", lambda: mm.sdof_force_transmissibility(1.0, 0.0, 1.0, 0.1), "m_kg", "0"),
    ("sdof k", lambda: mm.sdof_force_transmissibility(1.0, 1.0, -3.0, 0.1), "k_n_per_m", "-3"),
    ("sdof c", lambda: mm.sdof_force_transmissibility(1.0, 1.0, 1.0, -0.1), "c_ns_per_m", "-0.1"),
    ("conv fs", lambda: mm.convergence_time_s(X, 0.0, 0.1), "fs_hz", "0"),
    ("conv t_on", lambda: mm.convergence_time_s(X, 1e3, -0.1), "t_on_s", "-0.1"),
    ("conv tol", lambda: mm.convergence_time_s(X, 1e3, 0.1, tol_db=0.0), "tol_db", "0"),
    ("conv smooth", lambda: mm.convergence_time_s(X, 1e3, 0.1, smooth_s=-1.0), "smooth_s", "-1"),
    ("conv final", lambda: mm.convergence_time_s(X, 1e3, 0.1, final_window_s=0.0), "final_window_s", "0"),
    ("conv e 3-D", lambda: mm.convergence_time_s(np.zeros((9, 1, 1)), 1e3, 0.0), "e", "(9, 1, 1)"),
    ("effort shape", lambda: mm.effort(np.zeros((5, 2, 2))), "drive_v", "(5, 2, 2)"),
    ("effort limit", lambda: mm.effort(np.zeros((5, 2)), 0.0), "limits_v", "0"),
    ("effort limit order", lambda: mm.effort(np.zeros((5, 2)), (3.0, -3.0)), "limits_v", "(3, -3)"),
    ("effort limit shape", lambda: mm.effort(np.zeros((5, 2)), np.ones((3, 2))), "limits_v", "(3, 2)"),
    ("effort tol", lambda: mm.effort(np.zeros((5, 2)), 1.0, rel_tol=1.5), "rel_tol", "1.5"),
]


@pytest.mark.parametrize(("fn", "name", "value"), [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_invalid_input_names_parameter_and_value(fn, name, value):
    raises_naming(fn, name, value)


def test_metrics_import_no_mujoco_matplotlib_viser():
    code = "import sys, mslms.metrics; print(sorted({'mujoco', 'matplotlib', 'viser'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_exact_whole_period_window_preferred_to_a_longer_rounded_one():
    """30 Hz at 10 kHz: 7 periods are 2333.3 samples (rounded: leaks), 6 are exactly 2000 (orthogonal)."""
    fs, f0 = 10000.0, 30.0
    freqs = np.array([900.0, 930.0, 960.0])
    amps, phases = np.array([1e-4, 1.0, 3e-5]), np.array([0.2, -0.4, 1.3])
    x = tones(np.arange(2400) / fs, freqs, amps, phases)
    amp, win = mm.tone_amplitudes(x, freqs, fs, fundamental_hz=f0, return_window=True)
    assert int(win[0]) == 2000
    np.testing.assert_allclose(amp[:, 0], amps, rtol=1e-7)
    # no exact window within half the longest: the rounded longest is kept (f0 = 23.7 Hz)
    assert int(mm.tone_window(5000, [237.0], fs, 23.7)[0]) == round(11 * fs / 23.7)


def test_mimo_impulse_response_recovers_a_known_multichannel_fir():
    """Three outputs of four independent white inputs through known decaying FIRs (200 taps) plus output
    noise 40 dB down: the multi-input H1 read back as 1024 taps is the true response, zero-padded, to
    better than -30 dB, and its first 200 taps carry it (no wrap-around)."""
    rng = np.random.default_rng(0)
    L, M, n = 3, 4, 40_000
    true = rng.standard_normal((L, M, 200)) * np.exp(-np.arange(200) / 40.0)
    u = rng.standard_normal((n, M))
    e = np.stack([sum(np.convolve(u[:, m], true[l, m])[:n] for m in range(M)) for l in range(L)], axis=1)
    e += 0.01 * np.std(e) * rng.standard_normal(e.shape)
    h = mm.mimo_impulse_response(u, e, 1024)
    assert h.shape == (L, M, 1024)
    pad = np.zeros_like(h)
    pad[:, :, :200] = true
    assert 10 * np.log10(np.sum((h - pad) ** 2) / np.sum(pad**2)) < -30.0
    assert np.sum(h[:, :, 200:] ** 2) < 1e-3 * np.sum(h**2)


def test_mimo_impulse_response_bad_input():
    u = np.zeros((100, 4))
    with pytest.raises(ValueError, match="e must have as many samples as u"):
        mm.mimo_impulse_response(u, np.zeros((99, 2)), 16)
    with pytest.raises(ValueError, match="segments of 64: at least as many as the 4 inputs"):
        mm.mimo_impulse_response(u, np.zeros((100, 2)), 64)
    with pytest.raises(ValueError, match="nperseg"):
        mm.mimo_impulse_response(u, np.zeros((100, 2)), 1000)
