"""Gear-mesh force generator and tachometer: spectra against closed forms, streaming determinism, validation."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy.signal import hilbert
from scipy.special import jv

from mslms.signals import (
    GearMeshGenerator,
    GearMeshSpec,
    SpeedProfile,
    Tachometer,
    ToneLine,
    mesh_orders,
)

FS = 20000.0
F0 = 40.0  # shaft Hz: 500 samples per revolution at FS
REV = int(FS / F0)


def quiet(**kw) -> GearMeshSpec:
    """A spec with no noise, no impacts and no modulation unless asked for."""
    base = dict(am_depth=(), fm_index_rad=(), noise_rms_n=0.0, impact_n=0.0)
    base.update(kw)
    return GearMeshSpec(**base)


def order_amplitudes(x: np.ndarray, f0: float, fs: float, max_order: int) -> np.ndarray:
    """Single-bin DFT amplitude at shaft orders 0..max_order, with the closed-form angle 2π f0 t."""
    theta = 2.0 * np.pi * f0 * np.arange(x.size) / fs
    q = np.arange(max_order + 1)[:, None]
    return 2.0 * np.abs(np.exp(-1j * q * theta[None, :]) @ x) / x.size


def expected_orders(spec: GearMeshSpec, coef, max_order: int) -> np.ndarray:
    """Closed-form line amplitudes |Σ_k a_k exp(iφ_k) c_{q-kZ}| at orders 0..max_order (no folding needed)."""
    out = np.zeros(max_order + 1)
    for q in range(1, max_order + 1):
        total = 0.0j
        for k, (a, ph) in enumerate(zip(spec.harmonic_amplitudes_n, spec.harmonic_phases_rad, strict=True), 1):
            total += a * np.exp(1j * ph) * coef(q - k * spec.teeth)
        out[q] = abs(total)
    return out


def am_coef(depths):
    return lambda p: 1.0 if p == 0 else (depths[abs(p) - 1] / 2.0 if abs(p) <= len(depths) else 0.0)


def fm_coef(beta, order):
    return lambda p: jv(p // order, beta) if p % order == 0 else 0.0


def amfm_coef(m, beta):  # (1 + m cos θ) exp(iβ sin θ)
    return lambda p: jv(p, beta) + m / 2.0 * (jv(p - 1, beta) + jv(p + 1, beta))


CASES = {
    "am": (dict(am_depth=(0.2, 0.1)), am_coef((0.2, 0.1))),
    "fm1": (dict(fm_index_rad=(0.8,)), fm_coef(0.8, 1)),
    "fm2": (dict(fm_index_rad=(0.0, 0.5)), fm_coef(0.5, 2)),
    "am+fm": (dict(am_depth=(0.3,), fm_index_rad=(1.2,)), amfm_coef(0.3, 1.2)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_spectrum_matches_closed_form(case):
    kw, coef = CASES[case]
    spec = quiet(teeth=25, harmonic_amplitudes_n=(1000.0, 300.0, 100.0), harmonic_phases_rad=(0.3, -1.0, 2.0), **kw)
    gen = GearMeshGenerator(spec, SpeedProfile(shaft_hz=F0), FS)
    x = gen.next(20 * REV).force_n
    measured = order_amplitudes(x, F0, FS, REV // 2 - 1)
    expected = expected_orders(spec, coef, REV // 2 - 1)
    # every harmonic and sideband at its closed-form amplitude, nothing at any other shaft order
    np.testing.assert_allclose(measured, expected, rtol=0, atol=1e-7 * 1000.0)
    assert measured[25] > 100.0 and measured[50] > 30.0 and measured[75] > 10.0

    lines = gen.lines()
    for line in lines:
        q = round(line.freq_hz / F0)
        assert line.freq_hz == pytest.approx(q * F0)
        assert line.amplitude_n == pytest.approx(expected[q], rel=1e-9, abs=1e-9)
    listed = {round(line.freq_hz / F0) for line in lines}
    significant = set(np.nonzero(expected >= 1e-3 * 1000.0)[0])
    assert significant <= listed


def test_lines_agree_with_dft_where_lines_overlap_and_fold():
    # two teeth: sidebands of harmonic 1 land on harmonic 2 and below zero frequency
    spec = quiet(
        teeth=2,
        harmonic_amplitudes_n=(1.0, 0.7),
        harmonic_phases_rad=(0.0, 1.0),
        am_depth=(0.3, 0.2),
        fm_index_rad=(0.4,),
    )
    gen = GearMeshGenerator(spec, SpeedProfile(shaft_hz=F0), FS)
    measured = order_amplitudes(gen.next(20 * REV).force_n, F0, FS, 40)
    lines = gen.lines(max_sideband_order=8)
    qs = [round(line.freq_hz / F0) for line in lines]
    assert len(qs) == len(set(qs)) and all(q > 0 for q in qs)
    for q, line in zip(qs, lines, strict=True):
        assert line.amplitude_n == pytest.approx(measured[q], abs=1e-9)
    labels = {line.label: line for line in lines}
    assert labels["2xGM"].kind == "harmonic" and "1xGM+2xS" not in labels  # harmonic wins the shared order 4
    assert "1xGM-2xS" not in labels  # 0 Hz skipped
    assert "1xGM-1xS" in labels and labels["1xGM-1xS"].freq_hz == pytest.approx(F0)


def test_lines_labels_and_default_orders():
    spec = quiet(teeth=25, harmonic_amplitudes_n=(1000.0, 0.0, 200.0), am_depth=(0.1, 0.05))
    gen = GearMeshGenerator(spec, SpeedProfile(shaft_hz=F0), FS)
    lines = gen.lines()
    assert [ln.label for ln in lines] == [
        "1xGM-2xS", "1xGM-1xS", "1xGM", "1xGM+1xS", "1xGM+2xS",
        "3xGM-2xS", "3xGM-1xS", "3xGM", "3xGM+1xS", "3xGM+2xS",
    ]  # fmt: skip
    assert all(isinstance(ln, ToneLine) for ln in lines)
    assert [ln.kind for ln in lines][:3] == ["sideband", "sideband", "harmonic"]
    assert lines[2].freq_hz == pytest.approx(25 * F0) and lines[4].freq_hz == pytest.approx(25 * F0 + 2 * F0)
    at_30 = gen.lines(shaft_hz=30.0, max_sideband_order=1)
    assert [ln.freq_hz for ln in at_30] == pytest.approx([720.0, 750.0, 780.0, 2220.0, 2250.0, 2280.0])
    gen.set_sidebands(False)
    assert [ln.label for ln in gen.lines()] == ["1xGM", "3xGM"]
    gen.set_sidebands(True)
    gen.set_shaft_hz(35.0)
    assert gen.lines()[2].freq_hz == pytest.approx(25 * 35.0)
    gen.set_amplitude_scale(2.0)
    assert gen.lines()[2].amplitude_n == pytest.approx(2000.0)


def test_sidebands_off_gives_pure_harmonics_and_scale_multiplies():
    spec = GearMeshSpec(noise_rms_n=0.0)  # the default modulated spec
    gen = GearMeshGenerator(spec, SpeedProfile(shaft_hz=F0), FS)
    gen.set_sidebands(False)
    measured = order_amplitudes(gen.next(20 * REV).force_n, F0, FS, REV // 2 - 1)
    expected = np.zeros_like(measured)
    expected[25], expected[50] = spec.harmonic_amplitudes_n
    np.testing.assert_allclose(measured, expected, atol=1e-6)

    one = GearMeshGenerator(GearMeshSpec(impact_n=50.0), SpeedProfile(kind="drift"), FS)
    two = GearMeshGenerator(GearMeshSpec(impact_n=50.0), SpeedProfile(kind="drift"), FS)
    two.set_amplitude_scale(2.0)
    assert np.array_equal(two.next(3000).force_n, 2.0 * one.next(3000).force_n)


def ramp_closed_form(t, f0, f1, t0, dur):
    return f0 + (f1 - f0) * np.clip((t - t0) / dur, 0.0, 1.0)


def test_ramp_instantaneous_frequency_follows_teeth_times_speed():
    sp = SpeedProfile(kind="ramp", shaft_hz=20.0, end_shaft_hz=50.0, ramp_start_s=0.25, ramp_duration_s=1.0)
    gen = GearMeshGenerator(quiet(teeth=25, harmonic_amplitudes_n=(1.0,)), sp, FS)
    blk = gen.next(int(1.5 * FS))
    t = np.arange(blk.force_n.size) / FS
    f_true = ramp_closed_form(t, 20.0, 50.0, 0.25, 1.0)
    np.testing.assert_allclose(blk.shaft_hz, f_true, rtol=1e-12)
    if_phase = 25 * np.diff(blk.shaft_angle_rad) * FS / (2.0 * np.pi)
    np.testing.assert_allclose(if_phase, 25 * f_true[:-1], rtol=1e-9)
    # the force itself: instantaneous frequency of its analytic signal, away from the record ends
    # (mean over 10 ms windows, which removes the ripple of the FFT-based Hilbert transform)
    phase = np.unwrap(np.angle(hilbert(blk.force_n)))
    win = 200
    if_force = (phase[win:] - phase[:-win]) * FS / (2.0 * np.pi * win)
    if_true = 25 * (np.cumsum(f_true)[win:] - np.cumsum(f_true)[:-win]) / win
    mid = slice(int(0.1 * FS), int(1.4 * FS))
    np.testing.assert_allclose(if_force[mid], if_true[mid], atol=0.1)


def test_drift_positive_with_requested_rms_and_correlation_time():
    fs, tau, sigma = 1000.0, 0.2, 0.05
    sp = SpeedProfile(kind="drift", shaft_hz=F0, drift_rel_rms=sigma, drift_time_s=tau, seed=7)
    gen = GearMeshGenerator(quiet(teeth=1, harmonic_amplitudes_n=(1.0,)), sp, fs)
    f = gen.next(200_000).shaft_hz
    assert f[0] == F0 and np.all(f > 0.0)
    rel = f / F0 - 1.0
    assert np.sqrt(np.mean(rel**2)) == pytest.approx(sigma, rel=0.1)
    x = np.log(f / F0)
    lag = int(tau * fs)
    rho = np.mean(x[:-lag] * x[lag:]) / np.mean(x**2)
    assert rho == pytest.approx(np.exp(-1.0), abs=0.06)
    # a violent drift still never reverses the shaft
    wild = SpeedProfile(kind="drift", shaft_hz=F0, drift_rel_rms=1.0, drift_time_s=0.05, seed=3)
    assert np.all(GearMeshGenerator(quiet(teeth=1, harmonic_amplitudes_n=(1.0,)), wild, 1e5).next(50_000).shaft_hz > 0)


FULL = GearMeshSpec(impact_n=400.0, impact_width_s=1.5e-3, noise_rms_n=30.0, seed=11)
PROFILES = {
    "constant": SpeedProfile(shaft_hz=37.3),
    "ramp": SpeedProfile(kind="ramp", shaft_hz=20.0, end_shaft_hz=45.0, ramp_start_s=0.05, ramp_duration_s=0.3),
    "drift": SpeedProfile(kind="drift", shaft_hz=30.0, drift_rel_rms=0.2, drift_time_s=0.05, seed=5),
}


def run_chunks(gen: GearMeshGenerator, sizes) -> tuple[np.ndarray, ...]:
    blocks = [gen.next(int(s)) for s in sizes]
    return tuple(
        np.concatenate([getattr(b, name) for b in blocks]) for name in ("force_n", "shaft_angle_rad", "shaft_hz")
    )


@pytest.mark.parametrize("kind", list(PROFILES))
def test_chunked_equals_one_shot_exactly(kind):
    n = 12_000
    one = run_chunks(GearMeshGenerator(FULL, PROFILES[kind], FS), [n])
    rng = np.random.default_rng(0)
    for trial in range(4):
        cuts = np.sort(rng.integers(0, n, size=rng.integers(1, 40)))
        sizes = np.diff(np.concatenate([[0], cuts, [n]]))  # includes zero-length and one-sample chunks
        if trial == 0:
            sizes = [1] * (n // 4) + [n - n // 4]
        chunked = run_chunks(GearMeshGenerator(FULL, PROFILES[kind], FS), sizes)
        for a, b in zip(one, chunked, strict=True):
            assert np.array_equal(a, b)


@pytest.mark.parametrize("kind", list(PROFILES))
def test_seeded_reset_and_seed_sensitivity(kind):
    sp = PROFILES[kind]
    a = GearMeshGenerator(FULL, sp, FS)
    first = run_chunks(a, [5000])
    again = run_chunks(GearMeshGenerator(FULL, sp, FS), [5000])
    assert all(np.array_equal(x, y) for x, y in zip(first, again, strict=True))
    a.set_amplitude_scale(3.0)
    a.set_sidebands(False)
    if kind != "ramp":
        a.set_shaft_hz(25.0)
    a.next(77)
    a.reset()
    assert a.sample_index == 0 and a.amplitude_scale == 1.0 and a.sidebands_enabled and a.shaft_hz == sp.shaft_hz
    assert all(np.array_equal(x, y) for x, y in zip(first, run_chunks(a, [2000, 3000]), strict=True))

    other_noise = GearMeshSpec(impact_n=400.0, impact_width_s=1.5e-3, noise_rms_n=30.0, seed=12)
    f_other = GearMeshGenerator(other_noise, sp, FS).next(5000)
    assert not np.array_equal(f_other.force_n, first[0])
    if kind == "drift":
        other_speed = SpeedProfile(kind="drift", shaft_hz=30.0, drift_rel_rms=0.2, drift_time_s=0.05, seed=6)
        assert not np.array_equal(GearMeshGenerator(FULL, other_speed, FS).next(5000).shaft_hz, first[2])
        assert np.array_equal(f_other.shaft_hz, first[2])  # the noise seed leaves the speed alone


def test_set_shaft_hz_keeps_phase_continuous():
    spec = quiet(teeth=25, harmonic_amplitudes_n=(1.0,))
    gen = GearMeshGenerator(spec, SpeedProfile(shaft_hz=F0), FS)
    b1 = gen.next(1234)
    gen.set_shaft_hz(31.0)
    b2 = gen.next(1000)
    assert b2.shaft_hz[0] == 31.0 and np.all(b1.shaft_hz == F0)
    theta = np.concatenate([b1.shaft_angle_rad, b2.shaft_angle_rad])
    step = np.diff(theta)
    # the last old sample advances at the old speed, every new one at the new speed: no jump anywhere
    np.testing.assert_allclose(step[:1234], 2 * np.pi * F0 / FS, rtol=1e-9)
    np.testing.assert_allclose(step[1234:], 2 * np.pi * 31.0 / FS, rtol=1e-9)
    force = np.concatenate([b1.force_n, b2.force_n])
    np.testing.assert_allclose(force, np.sin(25 * theta), atol=1e-12)
    assert np.max(np.abs(np.diff(force))) <= 2 * np.pi * 25 * F0 / FS * 1.001  # no step in the force


def test_noise_rms_and_whiteness():
    spec = quiet(harmonic_amplitudes_n=(0.0,), noise_rms_n=50.0, seed=4)
    x = GearMeshGenerator(spec, SpeedProfile(shaft_hz=F0), FS).next(100_000).force_n
    assert np.std(x) == pytest.approx(50.0, rel=0.02)
    assert abs(np.mean(x)) < 5 * 50.0 / np.sqrt(x.size)
    assert abs(np.mean(x[1:] * x[:-1])) / np.var(x) < 0.02


def pulse_starts(x: np.ndarray) -> np.ndarray:
    on = x > 0.0
    return np.nonzero(on & ~np.concatenate([[False], on[:-1]]))[0]


@pytest.mark.parametrize("kind", ["constant", "ramp"])
def test_one_impact_per_revolution(kind):
    sp = SpeedProfile(shaft_hz=F0) if kind == "constant" else PROFILES["ramp"]
    spec = quiet(harmonic_amplitudes_n=(0.0,), impact_n=250.0, impact_width_s=1e-3)
    n = 10 * REV if kind == "constant" else 9000
    blk = GearMeshGenerator(spec, sp, FS).next(n)
    turns = blk.shaft_angle_rad / (2 * np.pi)
    starts = pulse_starts(blk.force_n)
    assert starts.size == int(np.ceil(turns[-1]))  # one per whole turn passed, the first at t = 0
    if kind == "constant":
        assert starts.size == 10
    # each pulse starts right after the shaft passes its whole turn
    for m, s in enumerate(starts):
        assert turns[s - 1] <= m < turns[s]
    assert np.max(blk.force_n) == pytest.approx(250.0, rel=1 - np.cos(np.pi / (1e-3 * FS)))
    assert np.min(blk.force_n) >= 0.0


def test_tachometer_has_the_mesh_phase():
    phi = 0.7
    spec = quiet(teeth=25, harmonic_amplitudes_n=(800.0,), harmonic_phases_rad=(phi,))
    gen = GearMeshGenerator(spec, PROFILES["drift"], FS)
    blk = gen.next(8000)
    tach = Tachometer(mesh_orders(25))
    ref = tach.reference(blk.shaft_angle_rad)
    assert ref.shape == (8000, 2) and tach.labels == ("sin 25xS", "cos 25xS")
    # 800 sin(25θ + φ) = 800 cos φ · sin(25θ) + 800 sin φ · cos(25θ), sample by sample
    np.testing.assert_allclose(blk.force_n, ref @ [800 * np.cos(phi), 800 * np.sin(phi)], atol=1e-9)
    w, *_ = np.linalg.lstsq(ref, blk.force_n, rcond=None)
    np.testing.assert_allclose(w, [800 * np.cos(phi), 800 * np.sin(phi)], rtol=1e-12)
    # zero phase: the sine channel is the harmonic, bit for bit
    g0 = GearMeshGenerator(quiet(teeth=25, harmonic_amplitudes_n=(1.0,)), PROFILES["ramp"], FS)
    b0 = g0.next(4000)
    assert np.array_equal(b0.force_n, tach.reference(b0.shaft_angle_rad)[:, 0])


def test_tachometer_orders_and_shapes():
    assert mesh_orders(25) == (25,)
    assert mesh_orders(23, harmonics=(1, 2, 3)) == (23, 46, 69)
    tach = Tachometer((1, 23, 46), quadrature=False)
    theta = np.linspace(0.0, 10.0, 50)
    ref = tach.reference(theta)
    assert ref.shape == (50, 3) and tach.n_ref == 3 and tach.labels == ("sin 1xS", "sin 23xS", "sin 46xS")
    np.testing.assert_allclose(ref[:, 2], np.sin(46 * theta))
    full = Tachometer((23, 0.5)).reference(theta)
    np.testing.assert_allclose(
        full, np.column_stack([np.sin(23 * theta), np.cos(23 * theta), np.sin(0.5 * theta), np.cos(0.5 * theta)])
    )
    assert Tachometer((23,)).reference(np.zeros(0)).shape == (0, 2)


def test_defaults_are_a_main_gearbox_mesh():
    spec, sp = GearMeshSpec(), SpeedProfile()
    mesh_hz = spec.teeth * sp.shaft_hz
    assert 23 <= spec.teeth <= 40 and 20.0 <= sp.shaft_hz <= 50.0
    assert 500.0 <= mesh_hz <= 2000.0 and 500.0 <= spec.harmonics * mesh_hz <= 2000.0
    assert all(100.0 <= a <= 5000.0 for a in spec.harmonic_amplitudes_n)
    gen = GearMeshGenerator(spec, sp, FS)
    assert gen.mesh_hz == mesh_hz and gen.next(0).force_n.shape == (0,)


def _gen() -> GearMeshGenerator:
    return GearMeshGenerator(GearMeshSpec(), SpeedProfile(), FS)


BAD = [
    (lambda: SpeedProfile(kind="spin"), "kind", "'spin'"),
    (lambda: SpeedProfile(shaft_hz=0.0), "shaft_hz", "0"),
    (lambda: SpeedProfile(shaft_hz=-5.0), "shaft_hz", "-5"),
    (lambda: SpeedProfile(shaft_hz=float("nan")), "shaft_hz", "nan"),
    (lambda: SpeedProfile(shaft_hz="40"), "shaft_hz", "'40'"),
    (lambda: SpeedProfile(kind="ramp"), "end_shaft_hz", "None"),
    (lambda: SpeedProfile(kind="ramp", end_shaft_hz=-1.0), "end_shaft_hz", "-1"),
    (lambda: SpeedProfile(ramp_start_s=-1.0), "ramp_start_s", "-1"),
    (lambda: SpeedProfile(ramp_duration_s=0.0), "ramp_duration_s", "0"),
    (lambda: SpeedProfile(drift_rel_rms=-0.1), "drift_rel_rms", "-0.1"),
    (lambda: SpeedProfile(drift_rel_rms=1.5), "drift_rel_rms", "1.5"),
    (lambda: SpeedProfile(drift_time_s=0.0), "drift_time_s", "0"),
    (lambda: SpeedProfile(seed=-1), "seed", "-1"),
    (lambda: SpeedProfile(seed=1.5), "seed", "1.5"),
    (lambda: GearMeshSpec(teeth=0), "teeth", "0"),
    (lambda: GearMeshSpec(teeth=2.5), "teeth", "2.5"),
    (lambda: GearMeshSpec(harmonic_amplitudes_n=()), "harmonic_amplitudes_n", "()"),
    (lambda: GearMeshSpec(harmonic_amplitudes_n=1000.0), "harmonic_amplitudes_n", "1000.0"),
    (lambda: GearMeshSpec(harmonic_amplitudes_n=(100.0, -1.0)), "harmonic_amplitudes_n[1]", "-1"),
    (lambda: GearMeshSpec(harmonic_phases_rad=(0.0,)), "harmonic_phases_rad", "(0.0,)"),
    (lambda: GearMeshSpec(harmonic_phases_rad=(0.0, float("inf"))), "harmonic_phases_rad[1]", "inf"),
    (lambda: GearMeshSpec(am_depth=(1.2,)), "am_depth[0]", "1.2"),
    (lambda: GearMeshSpec(am_depth=(-0.1,)), "am_depth[0]", "-0.1"),
    (lambda: GearMeshSpec(am_depth=(0.7, 0.6)), "am_depth", "(0.7, 0.6)"),
    (lambda: GearMeshSpec(fm_index_rad=(-0.2,)), "fm_index_rad[0]", "-0.2"),
    (lambda: GearMeshSpec(fm_index_rad="0.2"), "fm_index_rad", "'0.2'"),
    (lambda: GearMeshSpec(noise_rms_n=-1.0), "noise_rms_n", "-1"),
    (lambda: GearMeshSpec(impact_n=-1.0), "impact_n", "-1"),
    (lambda: GearMeshSpec(impact_width_s=0.0), "impact_width_s", "0"),
    (lambda: GearMeshSpec(seed=-3), "seed", "-3"),
    (lambda: GearMeshGenerator(GearMeshSpec(), SpeedProfile(), 0.0), "fs_hz", "0"),
    (lambda: GearMeshGenerator(GearMeshSpec(), SpeedProfile(), 4000.0), "fs_hz", "4000"),
    (
        lambda: GearMeshGenerator(GearMeshSpec(impact_n=1.0, impact_width_s=1e-5), SpeedProfile(), FS),
        "impact_width_s",
        "1e-05",
    ),
    (lambda: GearMeshGenerator(GearMeshSpec(), "fast", FS), "speed", "str"),
    (lambda: _gen().next(-1), "n", "-1"),
    (lambda: _gen().next(2.5), "n", "2.5"),
    (lambda: _gen().set_shaft_hz(0.0), "shaft_hz", "0"),
    (lambda: _gen().set_shaft_hz(1000.0), "shaft_hz", "1000"),
    (lambda: GearMeshGenerator(GearMeshSpec(), PROFILES["ramp"], FS).set_shaft_hz(30.0), "set_shaft_hz", "'ramp'"),
    (lambda: _gen().set_amplitude_scale(-1.0), "amplitude_scale", "-1"),
    (lambda: _gen().set_sidebands("yes"), "enabled", "'yes'"),
    (lambda: _gen().lines(shaft_hz=-1.0), "shaft_hz", "-1"),
    (lambda: _gen().lines(max_sideband_order=-1), "max_sideband_order", "-1"),
    (lambda: Tachometer(()), "orders", "()"),
    (lambda: Tachometer((25, -1)), "orders[1]", "-1"),
    (lambda: Tachometer((25,), quadrature="no"), "quadrature", "'no'"),
    (lambda: Tachometer((25,)).reference(np.zeros((3, 2))), "shaft_angle_rad", "(3, 2)"),
    (lambda: Tachometer((25,)).reference([0.0, np.nan]), "shaft_angle_rad", "nan"),
    (lambda: mesh_orders(0), "teeth", "0"),
    (lambda: mesh_orders(25, (0,)), "harmonics[0]", "0"),
    (lambda: mesh_orders(25, ()), "harmonics", "()"),
]


@pytest.mark.parametrize(("make", "name", "value"), BAD, ids=[f"{n}={v}" for _, n, v in BAD])
def test_invalid_parameters_name_parameter_and_value(make, name, value):
    with pytest.raises(ValueError) as err:
        make()
    msg = str(err.value)
    assert msg.startswith(name) or f"{name} " in msg, msg
    assert value in msg, msg


def test_imports_numpy_scipy_only():
    code = (
        "import sys, mslms.signals.gearmesh; "
        "bad = [m for m in ('mujoco', 'matplotlib', 'viser') if m in sys.modules]; "
        "print(*bad); sys.exit(1 if bad else 0)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stdout + res.stderr


# ---- accessory lines: fixed frequencies, no shaft order ---------------------------------------------------
def test_accessory_lines_have_their_amplitude_at_their_frequency_whatever_the_shaft_does():
    """Two accessory lines beside a mesh whose shaft drifts: the force less the same generator's without
    them is exactly the two sinusoids (DFT over whole periods of both: the set amplitudes to 1e-12), the mesh
    part is untouched bit for bit, chunked = one-shot, and lines() does not list them (no shaft order)."""
    sp = SpeedProfile(kind="drift", shaft_hz=F0, drift_rel_rms=0.01, drift_time_s=0.2, seed=3)
    acc = dict(accessory_hz=(250.0, 1375.0), accessory_n=(40.0, 7.0))
    with_acc = GearMeshGenerator(quiet(**acc), sp, FS)
    without = GearMeshGenerator(quiet(), sp, FS)
    n = 16000  # 200 periods of 250 Hz, 1100 of 1375 Hz
    a, b = with_acc.next(n), without.next(n)
    assert np.array_equal(a.shaft_angle_rad, b.shaft_angle_rad)
    extra = a.force_n - b.force_n
    t = np.arange(n) / FS
    for f, amp in zip(acc["accessory_hz"], acc["accessory_n"], strict=True):
        got = 2.0 * abs(np.exp(-2j * np.pi * f * t) @ extra) / n
        assert got == pytest.approx(amp, rel=1e-12)
    chunked = GearMeshGenerator(quiet(**acc), sp, FS)
    parts = np.concatenate([chunked.next(m).force_n for m in (1, 999, 7000, 8000)])
    assert np.array_equal(parts, a.force_n)
    assert [ln.label for ln in with_acc.accessory_lines()] == ["acc1", "acc2"]
    assert all(ln.kind == "accessory" for ln in with_acc.accessory_lines())
    assert [ln.freq_hz for ln in with_acc.lines()] == [ln.freq_hz for ln in without.lines()]


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(accessory_hz=(100.0,), accessory_n=()), "one amplitude per accessory_hz"),
        (dict(accessory_hz=(0.0,), accessory_n=(1.0,)), "frequencies > 0"),
        (dict(accessory_hz=(100.0,), accessory_n=(-1.0,)), "accessory_n"),
    ],
)
def test_bad_accessory_lines_are_refused_naming_the_key(kw, match):
    with pytest.raises(ValueError, match=match):
        quiet(**kw)


def test_an_accessory_line_over_nyquist_is_refused():
    with pytest.raises(ValueError, match="accessory_hz has 12000 Hz, not under fs_hz / 2"):
        GearMeshGenerator(quiet(accessory_hz=(12000.0,), accessory_n=(1.0,)), SpeedProfile(shaft_hz=F0), FS)
