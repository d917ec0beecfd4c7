"""Oracle tests of mslms.control.loop_analysis: the MPSMC feedback law as a state space and its closed loop.

Every expectation comes from running the compiled controller: its drive sequence (the state space must
reproduce it), its steady-state response to sinusoidal disturbances in closed loop with ``run_signal`` (the
predicted sensitivity must equal it), its closed-loop impulse response (the modulus margin), and the
watchdog (a predicted spectral radius above 1 must diverge).  No number is copied from the code's output.
"""

from __future__ import annotations

import numpy as np
import pytest
from arx_models import mimo_model, siso_model

import mslms.control as mc
from mslms.control import kernels as K
from mslms.control import loop_analysis as la

FS = 1000.0


def own_path(model: mc.ARXModel, taps: int = 400) -> mc.ControlPath:
    """The model's own impulse response as the true plant (tail below 1e-18 of the peak)."""
    return mc.ControlPath(fir=model.impulse(taps), arx=model)


def mpsmc(model, lam, **kw):
    return mc.make_controller(
        "mpsmc",
        1,
        model.n_act,
        model.n_err,
        model=model,
        path=own_path(model),
        lam=lam,
        watchdog=mc.Watchdog(growth_db=200.0),
        **kw,
    )


def drives(ctrl, e: np.ndarray) -> np.ndarray:
    """The compiled controller's drive after each error sample, zero reference (the closed-loop tick)."""
    r = np.zeros(1)
    return np.array([ctrl.update(row, r) for row in e])


def state_space_drives(ss: la.StateSpace, e: np.ndarray) -> np.ndarray:
    """The drive given after error e_t is y_{t+1} = H x_{t+1}: run one sample further and drop the first."""
    return ss.simulate(np.vstack([e, np.zeros((1, e.shape[1]))]))[1:]


def phasor(x: np.ndarray, f: float, n: int) -> np.ndarray:
    """Complex amplitude (per column) of line f over the last n samples (n whole periods)."""
    k = np.arange(x.shape[0] - n, x.shape[0])
    return 2.0 / n * (np.exp(-2j * np.pi * f / FS * k) @ x[-n:])


def sine_response(ctrl, path, f: float, rng, n: int = 6000, win: int = 1000):
    """(d phasor, steady error phasor) of the closed loop under a sinusoidal disturbance at f with random
    amplitudes and phases per sensor (compiled controller, ``run_signal``)."""
    L = path.n_err
    d_ph = rng.standard_normal(L) + 1j * rng.standard_normal(L)
    d = np.real(np.exp(2j * np.pi * f / FS * np.arange(n))[:, None] * d_ph[None, :])
    ctrl.reset()
    res = mc.run_signal(ctrl, np.zeros(n), d, path=path)
    assert not res.diverged
    return d_ph, phasor(res.e, f, win)


# ---- (c) the state space is the kernel's law -----------------------------------------------------------
@pytest.mark.parametrize("make", [siso_model, mimo_model])
@pytest.mark.parametrize("lam", [1.0, 10.0])
def test_state_space_reproduces_compiled_drives(make, lam):
    model = make()
    ctrl = mpsmc(model, lam, horizon=6)
    ss = la.controller_feedback(ctrl)
    assert np.max(np.abs(ss.poles())) < 1.0 + 1e-9  # a bounded drive sequence to compare
    e = np.random.default_rng(0).standard_normal((400, model.n_err))
    want = drives(ctrl, e)
    got = state_space_drives(ss, e)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.max(np.abs(want)))
    # the predictor form with the hold's coefficients is the same law
    hold = la.mpsmc_feedback(ctrl.design, la.hold_coefficients(model.n_err))
    np.testing.assert_allclose(state_space_drives(hold, e), want, rtol=0, atol=1e-12 * np.max(np.abs(want)))


def test_state_space_reproduces_input_leak():
    model = mimo_model()
    ctrl = mpsmc(model, 3.0, input_leak=0.05)
    e = np.random.default_rng(5).standard_normal((300, 2))
    want = drives(ctrl, e)
    got = state_space_drives(la.controller_feedback(ctrl), e)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.max(np.abs(want)))


@pytest.mark.skipif(not hasattr(K, "PRED_FIXED"), reason="the kernel has no fixed linear predictor")
def test_state_space_reproduces_fixed_predictor():
    model = mimo_model()
    ctrl = mpsmc(model, 10.0, horizon=5, predictor="ar", predictor_order=3)
    c = np.array([[1.6, -0.9, 0.1], [0.5, 0.2, 0.1]])
    ctrl.kernel.fix_predictor(c)  # freeze the kernel's predictor at chosen coefficients
    e = np.random.default_rng(1).standard_normal((300, 2))
    want = drives(ctrl, e)
    got = state_space_drives(la.mpsmc_feedback(ctrl.design, c), e)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.max(np.abs(want)))


def test_prediction_matrix_runs_the_recursion():
    c = np.array([[1.8, -0.9]])  # a resonator: x_{i+1} = 1.8 x_i - 0.9 x_{i-1}
    h = np.array([0.3, -0.2])  # newest first
    seq = [h[1], h[0]]
    for _ in range(4):
        seq.append(1.8 * seq[-1] - 0.9 * seq[-2])
    np.testing.assert_allclose(la.prediction_matrix(c, 4) @ h, seq[2:], rtol=1e-14)


# ---- (a) predicted sensitivity = steady-state closed-loop response ----------------------------------------
@pytest.mark.parametrize("make", [siso_model, mimo_model])
def test_sensitivity_matches_signal_level_loop(make):
    model = make()
    path = own_path(model)
    L = model.n_err
    ctrl = mpsmc(model, 10.0)
    fb = la.controller_feedback(ctrl)
    on_fir = la.analyse_loop(path, fb, FS, n_freq=65)
    on_arx = la.analyse_loop(model, fb, FS, n_freq=65)
    assert on_fir.stable and on_arx.stable
    rng = np.random.default_rng(2)
    for f in (37.0, 120.0, 250.0, 410.0):
        d_ph, e_ph = sine_response(ctrl, path, f, rng)
        for a in (on_fir, on_arx):
            pred = a.sensitivity_at([f])[0] @ d_ph
            np.testing.assert_allclose(e_ph, pred, rtol=0, atol=1e-6 * np.max(np.abs(pred)))
        want_db = 20 * np.log10(np.abs(e_ph) / np.abs(d_ph))
        np.testing.assert_allclose(on_fir.predicted_change_db([f], d_ph[None])[0], want_db, atol=1e-5)
    if L == 1:  # the grid's |S| at a grid frequency, SISO: amplitude ratio of a unit tone
        k = 8  # 125 Hz on the 65-point grid
        f = on_fir.freqs_hz[k]
        d_ph, e_ph = sine_response(ctrl, path, f, rng)
        ratio = np.abs(e_ph[0]) / np.abs(d_ph[0])
        assert on_fir.sensitivity_db[k, 0] == pytest.approx(20 * np.log10(ratio), abs=1e-5)


# ---- (b) a predicted spectral radius above 1 diverges ----------------------------------------------------
@pytest.mark.parametrize(("lam", "diverges"), [(0.01, True), (10.0, False)])
def test_predicted_instability_diverges(lam, diverges):
    model = siso_model()
    # the true plant has one more sample of delay than the model
    true = mc.ControlPath(fir=np.concatenate([np.zeros((1, 1, 1)), model.impulse(400)], axis=2))
    ctrl = mc.make_controller("mpsmc", 1, 1, 1, model=model, lam=lam)
    rho = la.spectral_radius(true, la.controller_feedback(ctrl))
    assert (rho > 1.0) == diverges
    n = 8000
    d = np.sin(2 * np.pi * 0.05 * np.arange(n)) + 0.01 * np.random.default_rng(3).standard_normal(n)
    res = mc.run_signal(ctrl, np.zeros(n), d, path=true)
    assert res.diverged == diverges
    if diverges:
        assert "error grew" in res.divergence.reason or "drive" in res.divergence.reason


# ---- (d) auto_lambda -------------------------------------------------------------------------------------
def impulse_margin(model, lam) -> float:
    """1 / max |S| from the compiled controller's closed-loop impulse response (inf when it does not decay)."""
    ctrl = mpsmc(model, lam)
    n = 8192
    d = np.zeros(n)
    d[0] = 1.0
    res = mc.run_signal(ctrl, np.zeros(n), d, path=own_path(model))
    s = res.e[:, 0]
    if res.diverged or not np.max(np.abs(s[-512:])) < 1e-9 * np.max(np.abs(s)):
        return 0.0  # no decay: not stable
    return float(1.0 / np.max(np.abs(np.fft.rfft(s))))


def test_auto_lambda_margin_and_grid():
    model = siso_model()
    grid = 10.0 ** np.arange(-2.0, 4.01, 0.5)
    pick = la.auto_lambda(model, 2.0, 10, FS, grid=grid)
    assert pick.lam in grid
    assert pick.analysis.stable and pick.analysis.modulus_margin >= 0.5
    assert impulse_margin(model, pick.lam) >= 0.5 - 1e-3
    i = int(np.flatnonzero(grid == pick.lam)[0])
    assert i > 0, "the grid's smallest value qualified: the test needs a failing one below it"
    assert impulse_margin(model, grid[i - 1]) < 0.5
    assert pick.tried[-2][0] == grid[i - 1] and pick.tried[-2][2] < 0.5


def test_auto_lambda_none_qualifies():
    model = siso_model()
    true = mc.ControlPath(fir=-model.impulse(400))  # the wrong sign: no lam gives a margin of 0.5
    with pytest.raises(ValueError, match="no lam in"):
        la.auto_lambda(model, 2.0, 10, FS, plant=true, grid=[0.01, 0.1, 1.0])


def test_margin_is_min_singular_value_of_return_difference():
    model = mimo_model()
    ctrl = mpsmc(model, 1.0)
    a = la.analyse_loop(model, la.controller_feedback(ctrl), FS, n_freq=129)
    Pf = la.plant_state_space(model).frequency_response(a.freqs_hz, FS)
    Cf = la.controller_feedback(ctrl).frequency_response(a.freqs_hz, FS)
    smin = np.linalg.svd(np.eye(2) - Pf @ Cf, compute_uv=False)[:, -1]
    assert a.modulus_margin == pytest.approx(np.min(smin), rel=1e-9)


def test_fir_and_arx_state_spaces_match_their_responses():
    model = mimo_model()
    u = np.random.default_rng(4).standard_normal((200, 2))
    np.testing.assert_allclose(la.arx_state_space(model).simulate(u), model.simulate(u), atol=1e-12)
    path = own_path(model, 50)
    np.testing.assert_allclose(la.fir_state_space(path).simulate(u), path.response(u), atol=1e-12)


def test_controller_without_mpsmc_feedback_is_refused():
    ctrl = mc.make_controller("lms", 1, 1, 1)
    with pytest.raises(ValueError, match="no MPSMC feedback"):
        la.controller_feedback(ctrl)


# ---- the output-disturbance law (predictor "lines") -------------------------------------------------------
LINES = (37.0, 120.0, 250.0)


def lines_mpsmc(model, name="mpsmc", **kw):
    extra = dict(taps=2, mu=0.01, filtered=True) if name == "mpsm-lms" else {}
    return mc.make_controller(
        name,
        1,
        model.n_act,
        model.n_err,
        model=model,
        path=own_path(model),
        predictor="lines",
        lines_hz=LINES,
        fs_hz=FS,
        predictor_q=1e-3,
        horizon=8,
        watchdog=mc.Watchdog(growth_db=200.0),
        **(extra | kw),
    )


@pytest.mark.parametrize("make", [siso_model, mimo_model])
@pytest.mark.parametrize("lam", [1e-3, 1.0])
def test_lines_state_space_reproduces_compiled_drives(make, lam):
    model = make()
    for ctrl in (lines_mpsmc(model, lam=lam), lines_mpsmc(model, "mpsm-lms", lam=lam, feedforward_hz=(120.0,))):
        ss = la.controller_feedback(ctrl)
        assert ss.n_states == ctrl.design.A.shape[0] + 2 * len(LINES) * model.n_err
        e = np.random.default_rng(0).standard_normal((400, model.n_err))
        want = drives(ctrl, e)  # zero reference: the LMS part is zero
        got = state_space_drives(ss, e)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.max(np.abs(want)))


@pytest.mark.parametrize("make", [siso_model, mimo_model])
def test_lines_sensitivity_matches_signal_level_loop(make):
    model = make()
    path = own_path(model)
    ctrl = lines_mpsmc(model, lam=1e-2)
    fb = la.controller_feedback(ctrl)
    a = la.analyse_loop(path, fb, FS, n_freq=65)
    assert a.stable and not a.dc_poles.size  # no integrator: no pole at z = 1
    rng = np.random.default_rng(2)
    for f in (60.0, 120.0, 300.0):  # off a line, on a line, off
        d_ph, e_ph = sine_response(ctrl, path, f, rng)
        pred = a.sensitivity_at([f])[0] @ d_ph
        np.testing.assert_allclose(e_ph, pred, rtol=0, atol=1e-6 * np.max(np.abs(d_ph)))
    # exact model: at a predicted line S is the lam-limited residual, which vanishes with lam
    fine = la.analyse_loop(path, la.controller_feedback(lines_mpsmc(model, lam=1e-6)), FS, n_freq=65)
    assert np.all(np.abs(fine.sensitivity_at(list(LINES))) < 1e-3)
    with pytest.raises(ValueError, match="no linear-predictor coefficients"):
        la.predictor_coefficients(ctrl)


def test_auto_lambda_designs_the_lines_law():
    model = siso_model()
    pick = la.auto_lambda(
        model, 2.0, 8, FS, grid=[1e-4, 1e-3, 1e-2, 1e-1], lines=dict(lines_hz=LINES, predicted=[True] * 3, q=1e-3)
    )
    assert pick.analysis.stable and pick.analysis.modulus_margin >= 0.5
    assert hasattr(pick.design, "Kdx")


def test_auto_lambda_designs_with_the_input_leak_of_the_controller_that_runs():
    model = siso_model()
    leaky = la.auto_lambda(model, 2.0, 6, 10000.0, input_leak=0.01)
    assert leaky.design.Ahat[-1, -1] == pytest.approx(0.99)  # U_j = 0.99 U_{j-1} + dU_j
    plain = la.auto_lambda(model, 2.0, 6, 10000.0)
    assert plain.design.Ahat[-1, -1] == 1.0
