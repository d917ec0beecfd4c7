"""The order-domain tone metric against closed forms: shaft-order signals of known amplitudes (15 lines,
40 dB apart at most) at constant speed (equal to the single-bin DFT), under a 0.2 % drift and through a
27 -> 33 Hz run-up in 1 s, with the simulation's shaft angle and with the angle a once-per-revolution
tachometer pulse gives."""

from __future__ import annotations

import numpy as np
import pytest

from mslms.metrics.orders import angle_from_pair, angle_from_pulses, order_amplitudes, pulse_times
from mslms.metrics.tones import tone_amplitudes

FS = 10_000.0
ORDERS = np.array([28, 29, 30, 31, 32, 58, 59, 60, 61, 62, 88, 89, 90, 91, 92], float)
AMPS = 10.0 ** (np.linspace(0.0, -2.0, ORDERS.size)[np.random.default_rng(1).permutation(ORDERS.size)])  # 40 dB


def _signal(theta, noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    ph = rng.uniform(0, 2 * np.pi, ORDERS.size)
    x = np.cos(np.outer(theta, ORDERS) + ph) @ AMPS
    return x + noise * rng.standard_normal(theta.size)


def _db(a, b):
    return 20 * np.log10(a / b)


def test_at_constant_speed_it_is_the_single_bin_dft():
    f0 = 31.0  # 10 000 samples are 31 whole revolutions: the DFT's exact window
    t = np.arange(int(2 * FS)) / FS
    theta = 2 * np.pi * f0 * t + 0.4
    x = _signal(theta)
    got = order_amplitudes(x, theta, ORDERS, FS, with_floor=False)[:, 0]
    want = tone_amplitudes(x, ORDERS * f0, FS, fundamental_hz=f0)[:, 0]
    assert np.max(np.abs(got / want - 1.0)) < 1e-9
    assert np.max(np.abs(got / AMPS - 1.0)) < 1e-9


def _drift(n):
    t = np.arange(n) / FS
    f = 31.0 * (1.0 + 0.002 * np.sqrt(2) * np.sin(2 * np.pi * 0.9 * t + 0.3))  # 0.2 % rms
    return np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) / FS)]) * 2 * np.pi


def _runup(n):
    t = np.arange(n) / FS
    return 2 * np.pi * (27.0 * t + 3.0 * t**2)  # 27 -> 33 Hz in 1 s


@pytest.mark.parametrize("profile", [_drift, _runup], ids=["drift", "runup"])
def test_every_line_within_a_tenth_of_a_db_under_drift_and_runup(profile):
    n = int(FS)  # 1 s
    theta = profile(n)
    x = _signal(theta, noise=1e-4)
    amp, floor = order_amplitudes(x, theta, ORDERS, FS)
    above = _db(amp[:, 0], floor[:, 0]) >= 20.0
    assert above.all()  # the noise sits far below every line
    assert np.max(np.abs(_db(amp[:, 0], AMPS))) < 0.1
    # the single-bin DFT at the mean speed smears the same lines (what the order domain is for)
    f_mean = (theta[-1] - theta[0]) / (2 * np.pi) * FS / (n - 1)
    dft = tone_amplitudes(x, ORDERS * f_mean, FS, fundamental_hz=f_mean)[:, 0]
    assert np.max(np.abs(_db(dft, AMPS))) > 0.5


@pytest.mark.parametrize("profile", [_drift, _runup], ids=["drift", "runup"])
def test_the_tachometer_pulse_gives_the_same_within_a_tenth_of_a_db(profile):
    n = int(FS)
    theta = profile(n)
    x = _signal(theta, noise=1e-4)
    keyphasor = np.sin(theta)  # once per revolution; its rising zero crossings are at whole revolutions
    times = pulse_times(keyphasor, FS)
    est, valid = angle_from_pulses(times, n, FS)
    true_amp = order_amplitudes(x, theta, ORDERS, FS, valid=valid, with_floor=False)
    tach_amp = order_amplitudes(x, est, ORDERS, FS, valid=valid, with_floor=False)
    assert np.max(np.abs(_db(tach_amp[:, 0], true_amp[:, 0]))) < 0.1
    assert np.max(np.abs(_db(tach_amp[:, 0], AMPS))) < 0.1


def test_the_angle_of_a_reference_pair_is_the_shaft_angle():
    theta = _runup(5000)
    got = angle_from_pair(np.sin(30 * theta), np.cos(30 * theta), 30.0)
    assert np.max(np.abs(got - theta)) < 1e-9


def test_the_floor_follows_the_noise_and_bounds_what_the_record_shows():
    theta = _drift(int(FS))
    f1 = order_amplitudes(_signal(theta, noise=1e-3, seed=2), theta, ORDERS, FS)[1]
    f2 = order_amplitudes(_signal(theta, noise=1e-2, seed=2), theta, ORDERS, FS)[1]
    ratio = f2 / f1
    assert np.all((ratio > 7.0) & (ratio < 14.0))  # ten times the noise: about ten times the floor
    # white noise of rms s over N samples: a bin's amplitude has rms 2 s / sqrt(N)
    n_win = FS  # about 31 revolutions at 31 Hz
    assert np.all(np.abs(_db(f2[:, 0], 2e-2 / np.sqrt(n_win))) < 3.0)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"orders": [30.0, -1.0]}, "positive shaft orders"),
        ({"theta": np.zeros(2000)}, "must increase"),
    ],
)
def test_bad_input_is_named(kw, match):
    theta = _drift(2000)
    args = {"x": _signal(theta), "theta": theta, "orders": ORDERS, "fs_hz": FS} | kw
    with pytest.raises(ValueError, match=match):
        order_amplitudes(**args)


def test_a_run_summary_carries_the_order_domain_figures_and_their_floors():
    """Wired end to end: every tone of summary.json has its order-domain attenuation and floor per sensor, and
    the single-bin DFT's figure beside them; at constant speed, where a line stands well above its floor, the
    two are near each other (not equal: this short window is not an exact number of samples, so the DFT leaks
    up to pi / (2 N) of the other lines into a weak one, which the joint fit does not).  The order-domain
    figure is recomputed here from the record by the metric itself (the oracle of the wiring)."""
    import contextlib
    import io

    from mslms.testbed.evaluate import steady_windows, summarize
    from mslms.testbed.order_track import angle_from_speed
    from mslms.testbed.scene import load_scene
    from mslms.testbed.testbed import Testbed

    short = [("sim.settle_s", 0.05), ("sim.off_s", 0.4), ("sim.on_s", 0.6)]
    with contextlib.redirect_stderr(io.StringIO()):
        r = Testbed(load_scene("bench_strut", short)).run(progress=False)
    summary = summarize(r)
    off, on = steady_windows(r)
    # the simulation's shaft angle integrated from its speed, not read from the references as summarize does
    theta = angle_from_speed(r.shaft_hz, r.control_hz)
    shaft = [t for t in summary["tones"] if t["order"] is not None]
    orders = np.array([t["order"] for t in shaft])
    a_off = order_amplitudes(r.error[off], theta[off], orders, r.control_hz, with_floor=False)
    a_on = order_amplitudes(r.error[on], theta[on], orders, r.control_hz, with_floor=False)
    compared = 0
    for i, tone in enumerate(shaft):
        assert {"attenuation_db", "floor_db", "near_floor", "single_bin_db"} <= set(tone)
        for j, s in enumerate(r.error_names):
            att, floor, dft = tone["attenuation_db"][s], tone["floor_db"][s], tone["single_bin_db"][s]
            assert tone["near_floor"][s] == (att >= floor - 3.0)
            assert att == pytest.approx(20 * np.log10(a_off[i, j] / a_on[i, j]), abs=1e-3)
            if floor - att > 20.0:
                assert abs(att - dft) < 0.5, (tone["label"], s, att, dft)
                compared += 1
    assert compared > 0


def test_the_compare_table_marks_a_line_whose_worst_sensor_is_at_its_floor():
    """The mark follows the worst sensor's own near_floor flag (not another sensor's), one footnote."""
    from mslms.testbed.evaluate import compare_table

    def summary(att: dict, near: dict) -> dict:
        tone = {
            "label": "1xGM",
            "freq_hz": 930.0,
            "attenuation_db": att,
            "floor_db": att,
            "near_floor": near,
        }
        return {
            "scene": "s",
            "tones": [tone],
            "broadband_attenuation_db": {"a": 1.0, "b": 2.0},
            "effort": {"rms_v": 0.5},
            "diverged": False,
        }

    table = compare_table(
        {
            "x": summary({"a": 40.0, "b": 20.0}, {"a": True, "b": False}),  # the loud foot at its floor only
            "y": summary({"a": 40.0, "b": 20.0}, {"a": False, "b": True}),  # the worst foot at its floor
        }
    )
    row = next(line for line in table.splitlines() if line.startswith("1xGM"))
    assert row.endswith("30.0 / 20.0     30.0 / 20.0*")
    assert table.splitlines()[-1].startswith("* the worst sensor's line is within 3 dB of its measurement floor")
    plain = compare_table({"x": summary({"a": 40.0, "b": 20.0}, {"a": True, "b": False})})
    assert "*" not in plain


def test_the_views_window_measures_shaft_orders_and_a_fixed_line_in_their_own_angles():
    """The 3D view's attenuation plot (live and replay) measures each line over one window as the summary
    does: the shaft orders in the shaft angle under the 0.2 % drift, a line at a fixed frequency (no shaft
    order, as an accessory line) in its own phase; each within 0.1 dB of its true amplitude."""
    from mslms.testbed.order_track import window_line_amplitudes

    n = 6000
    theta = _drift(n)
    fixed_hz, fixed_amp = 1234.5, 0.05
    t = np.arange(n) / FS
    x = _signal(theta) + fixed_amp * np.sin(2 * np.pi * fixed_hz * t + 0.7)
    x2 = np.column_stack([x, 0.5 * x])
    orders = [*ORDERS.tolist(), None]
    freqs = [*(ORDERS * 31.0).tolist(), fixed_hz]
    a = window_line_amplitudes(x2, theta, orders, freqs, FS)
    truth = np.append(AMPS, fixed_amp)
    assert a.shape == (ORDERS.size + 1, 2)
    assert np.max(np.abs(_db(a[:, 0], truth))) < 0.1
    assert np.allclose(a[:, 1], 0.5 * a[:, 0], rtol=1e-9)
    with pytest.raises(ValueError, match="less than one shaft revolution"):
        window_line_amplitudes(x2[:100], theta[:100], orders, freqs, FS)
