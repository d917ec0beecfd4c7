"""The output-disturbance MPSMC with an oscillator-bank line predictor (``predictor = "lines"``).

- once the steady-state filter has converged on a sum of sinusoids at the modelled lines, the closed-form
  horizon prediction Psi x equals that sum over the whole horizon, to numerical precision, with the state
  the compiled kernel estimated from the error it measured;
- on a signal-level plant equal to the model, a disturbance at the lines is cancelled at the predicted lines
  (down to the lam-limited residual) while the lines the feedforward owns pass the feedback untouched;
- the design's checks (no lines, a line outside (0, fs/2), an unstable model-internal loop, coincident lines)
  and bad parameters are refused with one line naming the parameter.

The compiled law against the plain per-sample reference loop (and block == streaming, chunked == one-shot) is
in ``test_control_oracles`` (the ``*-lines-*`` cases); its state space in ``test_loop_analysis``.
"""

import numpy as np
import pytest
from arx_models import mimo_model, siso_model

import mslms.control as mc
from mslms.control.mpsmc import design_mpsmc_lines

FS = 1000.0
LINES = (37.0, 120.0, 250.0)


def lines_signal(n: int, freqs, L: int, seed: int = 0) -> np.ndarray:
    """(n, L) sum of sinusoids at ``freqs`` with random amplitudes and phases per sensor."""
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None] / FS
    amp = rng.uniform(0.2, 1.0, (len(freqs), L))
    ph = rng.uniform(0, 2 * np.pi, (len(freqs), L))
    return sum(amp[k] * np.sin(2 * np.pi * f * t + ph[k]) for k, f in enumerate(freqs))


def phasor(x: np.ndarray, f: float, n: int) -> np.ndarray:
    k = np.arange(x.shape[0] - n, x.shape[0])
    return 2.0 / n * (np.exp(-2j * np.pi * f / FS * k) @ x[-n:])


def lines_ctrl(name, model, **kw):
    params = dict(alpha=2.0, horizon=10, lam=1e-6, predictor="lines", predictor_q=1e-2, lines_hz=LINES, fs_hz=FS)
    if name == "mpsm-lms":
        params |= dict(taps=2, mu=0.01)
    params |= kw
    return mc.make_controller(name, 1, model.n_act, model.n_err, model=model, **params)


@pytest.mark.parametrize("make", [siso_model, mimo_model])
def test_horizon_prediction_of_a_sum_of_sinusoids_is_exact(make):
    model = make()
    L = model.n_err
    ctrl = lines_ctrl("mpsmc", model, horizon=15)
    d = ctrl.design
    assert d.observer_radius < 0.99  # converges to 1e-13 within the record below
    n = 4000
    s = lines_signal(n + d.Psi.shape[0], LINES, L)
    # the plant is the model itself: the error the parallel model does not explain is exactly s
    res = mc.run_signal(ctrl, np.zeros(n), s[:n], path=mc.ControlPath(fir=model.impulse(600)))
    assert not res.diverged
    # the last output filtered with e_{n-2}: Psi[i] xf predicts s_{n-1+i}, i = 0..N
    xf = ctrl.kernel.section("xfo").reshape(L, -1)
    pred = xf @ d.Psi.T  # (L, N + 1)
    np.testing.assert_allclose(pred.T, s[n - 1 : n - 1 + d.Psi.shape[0]], rtol=0, atol=1e-9 * np.abs(s).max())


def test_steady_state_gain_is_the_riccati_fixed_point():
    d = design_mpsmc_lines(siso_model(), 2.0, 10, 1e-3, LINES, [True] * 3, 1e-3, FS)
    P = np.eye(d.Ho.size)
    for _ in range(20000):
        P = d.Phio @ (P - np.outer(P @ d.Ho, d.Ho @ P) / (d.Ho @ P @ d.Ho + 1.0)) @ d.Phio.T + 1e-3 * np.eye(P.shape[0])
    np.testing.assert_allclose(d.ko, P @ d.Ho / (d.Ho @ P @ d.Ho + 1.0), rtol=1e-8)
    # the closed form horizon prediction is the oscillator run forward: Psi[i] x = Ho Phi^(i+1) x
    x = np.random.default_rng(1).standard_normal(d.Ho.size)
    for i in range(d.Psi.shape[0]):
        x = d.Phio @ x
        assert d.Psi[i] @ np.linalg.matrix_power(d.Phio, -(i + 1)) @ x == pytest.approx(d.Ho @ x, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("make", [siso_model, mimo_model])
def test_predicted_lines_cancelled_feedforward_lines_left_alone(make):
    model = make()
    L = model.n_err
    path = mc.ControlPath(fir=model.impulse(600))
    owned = (120.0,)
    # zero reference: the LMS gives nothing, what is left at its line is what the feedback leaves to it
    ctrl = lines_ctrl("mpsm-lms", model, feedforward_hz=owned, filtered=True, path=path)
    assert ctrl.design.predicted.tolist() == [True, False, True]
    n, win = 6000, 1000
    d = lines_signal(n, LINES, L, seed=4)
    res = mc.run_signal(ctrl, np.zeros((n, 1)), d, path=path)
    assert not res.diverged
    for f in LINES:
        ratio = np.abs(phasor(res.e, f, win)) / np.abs(phasor(d, f, win))
        if f in owned:
            np.testing.assert_allclose(ratio, 1.0, atol=1e-6)
        else:
            assert np.all(ratio < 1e-4), (f, ratio)
    # the same lines with a real reference at the owned line: the LMS takes it down too
    r = np.column_stack([np.sin(2 * np.pi * owned[0] / FS * np.arange(n))])
    ctrl.reset()
    res = mc.run_signal(ctrl, r, d, path=path)
    assert not res.diverged
    assert np.all(np.abs(phasor(res.e, owned[0], win)) < 0.1 * np.abs(phasor(d, owned[0], win)))
    # mpsmc has no feedforward: feedforward_hz is ignored, every line is predicted
    assert lines_ctrl("mpsmc", model, feedforward_hz=owned).design.predicted.all()


def test_lam_sets_the_residual():
    model = siso_model()
    path = mc.ControlPath(fir=model.impulse(600))
    n = 5000
    d = lines_signal(n, LINES, 1, seed=2)
    worst = []
    for lam in (1e-2, 1e-4):
        res = mc.run_signal(lines_ctrl("mpsmc", model, lam=lam), np.zeros(n), d, path=path)
        worst.append(max(abs(phasor(res.e, f, 1000)[0]) / abs(phasor(d, f, 1000)[0]) for f in LINES))
    assert worst[1] < 0.05 * worst[0]


def test_watchdog_and_limits_still_work():
    model = siso_model()
    path = mc.ControlPath(fir=-model.impulse(600))  # the wrong sign: the loop runs away
    ctrl = lines_ctrl("mpsmc", model, lam=1e-3)
    n = 4000
    d = lines_signal(n, LINES, 1) + 0.01 * np.random.default_rng(0).standard_normal((n, 1))
    res = mc.run_signal(ctrl, np.zeros(n), d, path=path)
    assert res.diverged and np.all(np.isfinite(res.y)) and np.all(np.isfinite(res.e))
    ctrl = mc.make_controller(
        "mpsmc",
        1,
        1,
        1,
        model=model,
        limit=0.05,
        predictor="lines",
        lines_hz=LINES,
        fs_hz=FS,
        horizon=10,
        lam=1e-3,
        predictor_q=1e-2,
    )
    res = mc.run_signal(ctrl, np.zeros(n), d, path=mc.ControlPath(fir=model.impulse(600)))
    assert not res.diverged and np.max(np.abs(res.y)) <= 0.05
    ctrl.reset()
    assert not np.any(ctrl.kernel.section("E")) and not np.any(ctrl.kernel.section("xo"))


# ---- refusals --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kw", "match"),
    [
        (dict(lines_hz=None), "needs lines_hz"),
        (dict(fs_hz=None), "needs fs_hz"),
        (dict(lines_hz=(37.0, 500.0)), "lines_hz has 500 Hz outside"),
        (dict(lines_hz=(0.0, 37.0)), "lines_hz has 0 Hz outside"),
        (dict(lines_hz=(37.0, np.nan)), "finite"),
        (dict(predictor_q=0.0), "predictor_q must be"),
        (dict(predictor_q=-1.0), "predictor_q must be"),
        (dict(predictor="lines2"), "predictor must be one of 'hold', 'ar', 'lines'"),
    ],
)
def test_bad_lines_input_is_refused_in_one_line(kw, match):
    with pytest.raises(ValueError, match=match) as exc:
        lines_ctrl("mpsmc", siso_model(), **kw)
    assert "\n" not in str(exc.value)


def test_unstable_model_loop_says_increase_horizon_or_lam():
    nmp = mc.ARXModel(a=np.array([[[-0.5]]]), b=np.array([[[0.0]], [[1.0]], [[-2.0]]]))  # zero at z = 2
    with pytest.raises(ValueError, match=r"horizon=2 with lam=1e-08 .* increase horizon or lam") as exc:
        lines_ctrl("mpsmc", nmp, horizon=2, lam=1e-8)
    assert "\n" not in str(exc.value)
    assert lines_ctrl("mpsmc", nmp, horizon=2, lam=10.0).design.model_radius < 1.0


def test_coincident_lines_are_merged_or_refused():
    ctrl = lines_ctrl("mpsmc", siso_model(), lines_hz=(120.0, 37.0, 120.0))
    assert ctrl.design.lines_hz.tolist() == [37.0, 120.0]
    with pytest.raises(ValueError, match="lines_hz cannot be tracked") as exc:
        design_mpsmc_lines(siso_model(), 2.0, 10, 1e-3, (120.0, 120.0), [True, True], 1e-3, FS)
    assert "\n" not in str(exc.value)


def test_specs_list_the_new_choice():
    specs = {s["name"]: s for s in mc.get_controller("mpsm-lms").Params.specs()}
    assert specs["predictor"]["choices"] == ("hold", "ar", "lines")
    assert specs["predictor_q"]["default"] == 1e-6


# ---- the lines synchronised to the tachometer (line_sync = "tach") -------------------------------------
PAIR_HZ = 10.0  # the tachometer pair's frequency at the nominal speed: LINES are its orders 3.7, 12 and 25


def shaft_signals(n: int, L: int, start: float, end: float, seed: int = 1):
    """(reference pair (n, 2), disturbance (n, L)): the pair sin, cos of the shaft phase θ, whose frequency
    runs linearly from ``start`` to ``end`` times PAIR_HZ, and the lines LINES as orders of θ with random
    amplitudes and phases per sensor."""
    rng = np.random.default_rng(seed)
    f = PAIR_HZ * np.linspace(start, end, n)
    theta = 2 * np.pi * np.cumsum(f) / FS
    d = sum(
        rng.uniform(0.2, 1.0, L) * np.sin(o * theta[:, None] + rng.uniform(0, 2 * np.pi, L))
        for o in np.array(LINES) / PAIR_HZ
    )
    return np.column_stack([np.sin(theta), np.cos(theta)]), d


def sync_ctrl(model, **kw):
    """The law of ``lines_ctrl`` on a two-column reference; synchronised to its pair unless ``kw`` says."""
    if "line_sync" not in kw:
        kw = dict(line_sync="tach", sync_reference=(0, 1, PAIR_HZ)) | kw
    return mc.make_controller(
        "mpsmc",
        2,
        model.n_act,
        model.n_err,
        model=model,
        alpha=2.0,
        horizon=10,
        lam=1e-6,
        predictor="lines",
        predictor_q=1e-2,
        lines_hz=LINES,
        fs_hz=FS,
        **kw,
    )


@pytest.mark.parametrize("make", [siso_model, mimo_model])
def test_synchronised_lines_at_constant_speed_are_the_fixed_lines(make):
    """At the nominal speed the pair turns by 2π PAIR_HZ / fs a sample: the synchronised law is the fixed one
    (its rotations from atan2 and cos/sin of the pair instead of the design's, to rounding)."""
    model = make()
    r, d = shaft_signals(3000, model.n_err, 1.0, 1.0)
    path = mc.ControlPath(fir=model.impulse(600))
    fixed = mc.run_signal(sync_ctrl(model, line_sync="fixed"), r, d, path=path)
    synced = mc.run_signal(sync_ctrl(model), r, d, path=path)
    assert not fixed.diverged and not synced.diverged
    np.testing.assert_allclose(synced.e, fixed.e, rtol=0, atol=1e-10 * np.abs(fixed.e).max())
    assert np.abs(fixed.e[-300:]).max() < 1e-3 * np.abs(d).max()  # and both cancel the lines


@pytest.mark.parametrize("make", [siso_model, mimo_model])
def test_synchronised_lines_follow_a_run_up_the_fixed_ones_lose(make):
    """The shaft speeds up by 10 % over the record: on a plant equal to the model the synchronised law takes
    the lines down by more than 60 dB at the end, the fixed one by less than 6 dB (its lines are elsewhere)."""
    model = make()
    r, d = shaft_signals(6000, model.n_err, 1.0, 1.1)
    path = mc.ControlPath(fir=model.impulse(600))
    rms = lambda x: float(np.sqrt(np.mean(x[-1000:] ** 2)))  # noqa: E731
    fixed = mc.run_signal(sync_ctrl(model, line_sync="fixed"), r, d, path=path)
    synced = mc.run_signal(sync_ctrl(model, speed_range=(1.0, 1.1)), r, d, path=path)
    assert not synced.diverged
    assert 20 * np.log10(rms(d) / rms(synced.e)) > 60.0
    assert 20 * np.log10(rms(d) / rms(fixed.e)) < 6.0


def test_gain_schedule_rows_are_the_riccati_fixed_point_at_their_speed():
    d = design_mpsmc_lines(
        siso_model(), 2.0, 10, 1e-3, LINES, [True] * 3, 1e-3, FS, sync_hz=PAIR_HZ, speed_range=(0.9, 1.2)
    )
    rows = d.schedule
    np.testing.assert_allclose(rows[:, 0], np.unique(np.r_[np.linspace(0.9, 1.2, 9), 1.0]), rtol=0, atol=0)
    np.testing.assert_array_equal(rows[rows[:, 0] == 1.0, 1:][0], d.ko)
    Ho = d.Ho
    for rho, *gain in rows[::3]:
        w = 2 * np.pi * rho * np.array(LINES) / FS
        Phi = np.zeros((6, 6))
        for k, x in enumerate(w):
            Phi[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[np.cos(x), -np.sin(x)], [np.sin(x), np.cos(x)]]
        P = np.eye(6)
        for _ in range(20000):
            P = Phi @ (P - np.outer(P @ Ho, Ho @ P) / (Ho @ P @ Ho + 1.0)) @ Phi.T + 1e-3 * np.eye(6)
        np.testing.assert_allclose(gain, P @ Ho / (Ho @ P @ Ho + 1.0), rtol=1e-8)
    np.testing.assert_allclose(d.ratios, np.array(LINES) / PAIR_HZ)
    # frozen at a speed: the lines there, Psi and Kdx of that speed; at 1 the design itself
    same = d.at_speed(1.0)
    np.testing.assert_allclose(same.Kdx, d.Kdx, rtol=1e-12, atol=0)
    fast = d.at_speed(1.2)
    np.testing.assert_allclose(fast.lines_hz, 1.2 * np.array(LINES))
    np.testing.assert_allclose(fast.ko, rows[-1, 1:], rtol=1e-12)
    assert fast.observer_radius <= d.observer_radius + 1e-12  # the design's radius is the worst over its rows


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(line_sync="tach"), "needs sync_reference"),
        (dict(line_sync="tach", sync_reference=(0, 0, PAIR_HZ)), "two different reference columns"),
        (dict(line_sync="tach", sync_reference=(0, 1, -1.0)), "frequency must be > 0"),
        (dict(line_sync="tach", sync_reference=(0, 1, PAIR_HZ), speed_range=(1.1, 1.3)), "must hold 1"),
        (dict(line_sync="tach", sync_reference=(0, 1, PAIR_HZ), speed_range=(1.0, 2.5)), "over fs/2"),
        (dict(line_sync="both"), "line_sync"),
    ],
)
def test_bad_synchronisation_is_refused_naming_it(kw, match):
    with pytest.raises(ValueError, match=match):
        sync_ctrl(siso_model(), **kw)


def test_a_fixed_line_keeps_its_frequency_in_the_schedule_and_turns_at_its_own_rate():
    """LINES[2] (250 Hz) declared fixed (an accessory line): every row of the schedule is the Riccati fixed
    point of the bank with the other two lines at ρ f and it at f; its ratio is 0 and its own turn 2π f / fs;
    ``fixed`` without synchronisation is refused."""
    fixed = [False, False, True]
    d = design_mpsmc_lines(
        siso_model(), 2.0, 10, 1e-3, LINES, [True] * 3, 1e-3, FS, sync_hz=PAIR_HZ, speed_range=(1.0, 1.2), fixed=fixed
    )
    assert d.ratios[2] == 0.0 and d.fixed_turns[2] == pytest.approx(2 * np.pi * 250.0 / FS, rel=1e-15)
    np.testing.assert_allclose(d.ratios[:2], np.array(LINES[:2]) / PAIR_HZ)
    rho, *gain = d.schedule[-1]
    assert rho == pytest.approx(1.2)
    f = np.array([LINES[0] * rho, LINES[1] * rho, LINES[2]])
    Phi = np.zeros((6, 6))
    for k, x in enumerate(2 * np.pi * f / FS):
        Phi[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[np.cos(x), -np.sin(x)], [np.sin(x), np.cos(x)]]
    P, Ho = np.eye(6), d.Ho
    for _ in range(20000):
        P = Phi @ (P - np.outer(P @ Ho, Ho @ P) / (Ho @ P @ Ho + 1.0)) @ Phi.T + 1e-3 * np.eye(6)
    np.testing.assert_allclose(gain, P @ Ho / (Ho @ P @ Ho + 1.0), rtol=1e-8)
    np.testing.assert_allclose(d.at_speed(1.2).lines_hz, f)
    with pytest.raises(ValueError, match="fixed lines apply to lines synchronised"):
        design_mpsmc_lines(siso_model(), 2.0, 10, 1e-3, LINES, [True] * 3, 1e-3, FS, fixed=fixed)
