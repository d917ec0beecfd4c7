"""Oracle tests of the controller library (mslms.control).

Every expectation comes from an independent source: the plain per-sample loops of ``reference_loops``
(written from the paper and the documented contract), the Wiener solution, eq. 24 with a dense
inverse, scipy's ``lfilter``, or an exact identity (block == streaming, chunked == one-shot,
seeded runs).  No number here is copied from the library's own output.
"""

from __future__ import annotations

import functools
import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_loops import (
    arx_error_state,
    dominant_tap,
    eq24_delta_u,
    eq24_matrices,
    make_reference,
    run_reference,
)
from scipy import signal as sps

import mslms.control as mc
from mslms.control.smlms import boundary_layer


def assert_close(actual, desired, rtol=1e-10, what=""):
    """allclose relative to the largest |desired| entry; NaN or inf anywhere fails."""
    a = np.asarray(actual, float)
    b = np.asarray(desired, float)
    assert a.shape == b.shape, f"{what}: shape {a.shape} != {b.shape}"
    assert np.all(np.isfinite(a)), f"{what}: non-finite values in the library's result"
    assert np.all(np.isfinite(b)), f"{what}: non-finite values in the oracle"
    scale = float(np.max(np.abs(b))) if b.size else 0.0
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * max(scale, 1e-300), err_msg=what)


# ---- test systems ---------------------------------------------------------------------------------------
def true_path(L: int, M: int, seed: int = 1) -> np.ndarray:
    """A diagonally dominant FIR (L, M, 3) whose direct paths have positive real part at every frequency."""
    rng = np.random.default_rng(seed)
    h = 0.15 * rng.standard_normal((L, M, 3))
    for i in range(min(L, M)):
        h[i, i] = [1.0, 0.3, -0.1]
    return h


def stable_arx(L: int, M: int, seed: int = 2) -> mc.ARXModel:
    """e_k = 1.2 e_{k-1} - 0.5 e_{k-2} (+ small coupling) + b_1 u_{k-1} + b_2 u_{k-2}: one-sample delay."""
    rng = np.random.default_rng(seed)
    a = np.zeros((2, L, L))
    a[0] = -1.2 * np.eye(L) + 0.03 * rng.standard_normal((L, L))
    a[1] = 0.5 * np.eye(L)
    b = np.zeros((3, L, M))
    b[1] = 0.5 * rng.standard_normal((L, M))
    b[2] = 0.25 * rng.standard_normal((L, M))
    for i in range(min(L, M)):
        b[1, i, i] = 1.0
    return mc.ARXModel(a=a, b=b)


def signals(n: int, R: int, L: int, seed: int = 0):
    """Reference: white noise plus a tone per channel; disturbance: a mix of filtered references + noise."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    r = rng.standard_normal((n, R)) * 0.5
    r += np.sin(2 * np.pi * (0.03 + 0.02 * np.arange(R)) * k[:, None])
    mix = rng.standard_normal((R, L))
    d = sps.lfilter([0.7, -0.4, 0.2], [1.0], r, axis=0) @ mix + 0.05 * rng.standard_normal((n, L))
    return r, d


# (id, name, R, M, L, params, uses_path, uses_model)
CASES = [
    ("lms-siso", "lms", 1, 1, 1, dict(taps=4, mu=0.02, leakage=0.1), False, False),
    ("lms-mimo", "lms", 2, 2, 2, dict(taps=3, mu=0.01, leakage=0.05), False, False),
    ("nlms-siso", "nlms", 1, 1, 1, dict(taps=4, mu=0.3, leakage=0.1, delta=1e-3), False, False),
    ("nlms-mimo", "nlms", 2, 2, 2, dict(taps=3, mu=0.2, leakage=0.0, delta=1e-2), False, False),
    ("nlms-filtered", "nlms", 2, 2, 3, dict(taps=3, mu=0.2, leakage=0.05, delta=1e-3, filtered=True), True, False),
    ("fxlms-siso", "fxlms", 1, 1, 1, dict(taps=4, mu=0.02, leakage=0.1), True, False),
    ("fxlms-mimo", "fxlms", 2, 2, 3, dict(taps=3, mu=0.01, leakage=0.05), True, False),
    ("smlms1-siso", "sm-lms1", 1, 1, 1, dict(taps=4, mu=0.005, leakage=0.1, alpha=1.5), False, False),
    ("smlms1-mimo", "sm-lms1", 2, 2, 2, dict(taps=3, mu=0.003, leakage=0.05, alpha=2.0), False, False),
    (
        "smlms1-filtered",
        "sm-lms1",
        2,
        2,
        3,
        dict(taps=3, mu=0.003, leakage=0.05, alpha=2.0, filtered=True),
        True,
        False,
    ),
    (
        "smlms2-siso",
        "sm-lms2",
        1,
        1,
        1,
        dict(taps=4, mu=0.02, leakage=0.1, alpha=2.0, gain=0.2, epsilon=0.3),
        False,
        False,
    ),
    (
        "smlms2-mimo-path",
        "sm-lms2",
        2,
        2,
        2,
        dict(taps=3, mu=0.01, leakage=0.05, alpha=1.5, gain=0.3, epsilon=0.2),
        True,
        False,
    ),
    (
        "smlms2-filtered",
        "sm-lms2",
        2,
        2,
        3,
        dict(taps=3, mu=0.01, leakage=0.05, alpha=1.5, gain=0.3, epsilon=0.2, filtered=True),
        True,
        False,
    ),
    ("mpsmc-siso", "mpsmc", 1, 1, 1, dict(alpha=2.0, horizon=5, lam=0.5), False, True),
    ("mpsmc-mimo", "mpsmc", 2, 2, 2, dict(alpha=2.0, horizon=4, lam=1.0), False, True),
    (
        "mpsmlms-siso",
        "mpsm-lms",
        1,
        1,
        1,
        dict(taps=4, mu=0.01, leakage=0.1, alpha=2.0, horizon=5, lam=0.5),
        False,
        True,
    ),
    (
        "mpsmc-ar-siso",
        "mpsmc",
        1,
        1,
        1,
        dict(alpha=2.0, horizon=5, lam=0.5, predictor="ar", predictor_order=3, predictor_mu=0.3),
        False,
        True,
    ),
    (
        "mpsmlms-ar-mimo",
        "mpsm-lms",
        2,
        2,
        2,
        dict(
            taps=3,
            mu=0.005,
            alpha=2.0,
            horizon=4,
            lam=1.0,
            predictor="ar",
            predictor_order=4,
            predictor_mu=0.2,
            input_leak=0.01,
        ),
        False,
        True,
    ),
    (
        "mpsmlms-filtered",
        "mpsm-lms",
        2,
        2,
        3,
        dict(taps=3, mu=0.005, leakage=0.05, alpha=2.0, horizon=4, lam=1.0, filtered=True),
        True,
        True,
    ),
    # the output-disturbance law with an oscillator bank (predictor "lines"); line frequencies at fs = 1 Hz
    # near the references' 0.03 and 0.05 cycles/sample; mpsm-lms leaves its referenced lines to the LMS
    (
        "mpsmc-lines-siso",
        "mpsmc",
        1,
        1,
        1,
        dict(alpha=2.0, horizon=6, lam=0.5, predictor="lines", predictor_q=1e-3, lines_hz=(0.03, 0.11), fs_hz=1.0),
        False,
        True,
    ),
    (
        "mpsmlms-lines-mimo",
        "mpsm-lms",
        2,
        2,
        2,
        dict(
            taps=3,
            mu=0.005,
            alpha=2.0,
            horizon=5,
            lam=1.0,
            predictor="lines",
            predictor_q=1e-2,
            lines_hz=(0.02, 0.04, 0.12),
            feedforward_hz=(0.03, 0.05),
            fs_hz=1.0,
        ),
        False,
        True,
    ),
    # the lines synchronised to a tachometer pair (line_sync "tach"): the reference is a sine/cosine pair
    # whose frequency runs from 0.028 to 0.034 cycles/sample (chirp_pair), the lines are its orders 2, 3, 4
    # and the Kalman gain's schedule covers 0.9-1.25 times its nominal 0.03
    (
        "mpsmlms-lines-tach-mimo",
        "mpsm-lms",
        2,
        2,
        2,
        dict(
            taps=3,
            mu=0.005,
            alpha=2.0,
            horizon=5,
            lam=1.0,
            predictor="lines",
            predictor_q=1e-2,
            lines_hz=(0.06, 0.09, 0.12),
            feedforward_hz=(0.03,),
            fs_hz=1.0,
            line_sync="tach",
            sync_reference=(0, 1, 0.03),
            speed_range=(0.9, 1.25),
        ),
        False,
        True,
    ),
    # and with a line no shaft order moves (an accessory drive's, fixed_hz): it turns at its own rate
    (
        "mpsmc-lines-tach-fixed-siso",
        "mpsmc",
        2,
        1,
        1,
        dict(
            alpha=2.0,
            horizon=6,
            lam=0.5,
            predictor="lines",
            predictor_q=1e-3,
            lines_hz=(0.06, 0.09, 0.137),
            fs_hz=1.0,
            line_sync="tach",
            sync_reference=(0, 1, 0.03),
            speed_range=(0.9, 1.25),
            fixed_hz=(0.137,),
        ),
        False,
        True,
    ),
]
CASE_IDS = [c[0] for c in CASES]


def chirp_pair(n: int) -> np.ndarray:
    """(n, 2) sin, cos of a phase whose frequency rises linearly from 0.028 to 0.034 cycles/sample."""
    f = np.linspace(0.028, 0.034, n)
    phase = 2 * np.pi * np.cumsum(f)
    return np.column_stack([np.sin(phase), np.cos(phase)])


@functools.cache
def case_limit(case_id: str) -> float:
    """Half the largest drive of the free reference run: every limited case saturates now and then."""
    case = CASES[CASE_IDS.index(case_id)]
    _, make_ref, plant, r, d = setup_case(case)
    y, _, _ = run_reference(make_ref(), r, d, plant)
    return 0.5 * float(np.max(np.abs(y)))


def setup_case(case, limit=None):
    """(controller factory, reference factory, true FIR path (L, M, n), reference r, disturbance d)."""
    _, name, R, M, L, params, uses_path, uses_model = case
    model = stable_arx(L, M) if uses_model else None
    if uses_model:
        plant = model.impulse(40)
    else:
        plant = true_path(L, M)
    path = mc.ControlPath(fir=plant) if uses_path else None
    design = None
    if params.get("predictor") == "lines":
        design = dict(a=model.a, b=model.b)  # the reference designs the "lines" law itself
    elif uses_model:
        design = mc.design_mpsmc(
            model, params["alpha"], params["horizon"], params["lam"], params.get("input_leak", 0.0)
        )

    def make_lib():
        kw = dict(params)
        if path is not None:
            kw["path"] = path
        if model is not None:
            kw["model"] = model
        return mc.make_controller(name, R, M, L, limit=limit, **kw)

    def make_ref():
        return make_reference(name, R, M, L, path=path, design=design, limit=limit, **params)

    n = 400 if uses_model else 600
    r, d = signals(n, R, L, seed=CASE_IDS.index(case[0]))
    if params.get("line_sync") == "tach":
        r = chirp_pair(n)
    if uses_model:
        d = d * 0.3
    return make_lib, make_ref, plant, r, d


# ---- (1) compiled run == plain reference loop -----------------------------------------------------------
@pytest.mark.parametrize("limited", [False, True], ids=["free", "limited"])
@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_run_signal_matches_reference_loop(case, limited):
    limit = case_limit(case[0]) if limited else None
    make_lib, make_ref, plant, r, d = setup_case(case, limit)
    c = make_lib()
    res = mc.run_signal(c, r, d, path=mc.ControlPath(fir=plant))
    ref = make_ref()
    y_ref, e_ref, w_ref = run_reference(ref, r, d, plant)
    assert not res.diverged, res.divergence
    assert not ref.diverged
    assert_close(res.y, y_ref, what="drive")
    assert_close(res.e, e_ref, what="error")
    if ref.T:
        assert_close(res.weights, w_ref, what="weights")
        assert_close(c.weights, ref.weights, what="final weights")
    if limit is not None:
        hit = np.abs(res.y) == limit
        assert 0 < hit.mean() < 0.9, "the limit case must saturate on some samples and not all"
        assert np.all(np.abs(res.y) <= limit)


def test_mpsmc_reference_with_own_eq24_gains():
    """The MPSMC loop with gains built from eq. 24 (dense inverse, own A/B) reproduces the library."""
    case = next(c for c in CASES if c[0] == "mpsmlms-siso")
    make_lib, _, plant, r, d = setup_case(case, case_limit(case[0]))
    p = case[5]
    model = stable_arx(1, 1)
    A, B, nae = arx_error_state(model.a, model.b)
    n, M = B.shape
    nz = n + M
    Kz = np.column_stack(
        [-eq24_delta_u(A, B, 1, p["alpha"], p["horizon"], p["lam"], z, np.zeros(n)) for z in np.eye(nz)]
    )
    Kd = np.column_stack(
        [-eq24_delta_u(A, B, 1, p["alpha"], p["horizon"], p["lam"], np.zeros(nz), dd) for dd in np.eye(n)]
    )
    own = dict(A=A, B=B, Kz=Kz, Kd=Kd, n_error_lags=nae)
    ref = make_reference("mpsm-lms", 1, 1, 1, design=own, limit=case_limit(case[0]), **p)
    y_ref, e_ref, _ = run_reference(ref, r, d, plant)
    res = mc.run_signal(make_lib(), r, d, path=mc.ControlPath(fir=plant))
    assert_close(res.y, y_ref, rtol=1e-8, what="drive")
    assert_close(res.e, e_ref, rtol=1e-8, what="error")


# ---- (2) block form == streaming form, exactly ----------------------------------------------------------
@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_block_equals_streaming_exactly(case):
    make_lib, _, plant, r, d = setup_case(case, case_limit(case[0]))
    path = mc.ControlPath(fir=plant)
    n = r.shape[0]
    res = mc.run_signal(make_lib(), r, d, path=path)

    c = make_lib()
    sim = mc.PathSimulator(path)
    y = np.zeros_like(res.y)
    e = np.zeros_like(res.e)
    for k in range(n):
        y[k] = c.output(r[k])
        e[k] = sim.step(y[k], d[k])
        c.adapt(e[k])
    assert np.array_equal(y, res.y)
    assert np.array_equal(e, res.e)

    f = make_lib()
    sim = mc.PathSimulator(path)
    yf = np.zeros_like(res.y)
    ef = np.zeros_like(res.e)
    yf[0] = f.output(r[0])
    ef[0] = sim.step(yf[0], d[0])
    for k in range(1, n):
        yf[k] = f.update(ef[k - 1], r[k])
        ef[k] = sim.step(yf[k], d[k])
    f.adapt(ef[-1])
    assert np.array_equal(yf, res.y)
    assert np.array_equal(ef, res.e)
    assert np.array_equal(c.weights, f.weights)
    assert np.array_equal(c.weights, res.weights[-1])
    assert c.n_samples == f.n_samples == n


# ---- (3) chunked == one-shot, exactly -------------------------------------------------------------------
@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_chunked_equals_one_shot(case):
    make_lib, _, plant, r, d = setup_case(case, case_limit(case[0]))
    path = mc.ControlPath(fir=plant)
    n = r.shape[0]
    one = mc.run_signal(make_lib(), r, d, path=path, record_every=3)
    c = make_lib()
    sim = mc.PathSimulator(path)
    cuts = [0, 1, 8, 13, 100, 101, 257, n]
    parts = [mc.run_signal(c, r[a:b], d[a:b], path=sim, record_every=3) for a, b in itertools.pairwise(cuts)]
    assert np.array_equal(np.concatenate([p.y for p in parts]), one.y)
    assert np.array_equal(np.concatenate([p.e for p in parts]), one.e)
    assert np.array_equal(np.concatenate([p.weight_index for p in parts]), one.weight_index)
    assert np.array_equal(np.concatenate([p.weights for p in parts]), one.weights)
    # weight rows are the global samples 0, 3, 6, ...
    assert np.array_equal(one.weight_index, np.arange(0, n, 3))


def test_weight_rows_are_the_weights_after_those_samples():
    case = CASES[1]
    make_lib, make_ref, plant, r, d = setup_case(case)
    res = mc.run_signal(make_lib(), r, d, path=mc.ControlPath(fir=plant), record_every=3)
    _, _, w_ref = run_reference(make_ref(), r, d, plant)
    assert_close(res.weights, w_ref[res.weight_index], what="decimated weights")


# ---- (4) seeded determinism -----------------------------------------------------------------------------
SEEDED = [CASES[4], CASES[12], CASES[16]]


@pytest.mark.parametrize("case", SEEDED, ids=[c[0] for c in SEEDED])
def test_seeded_runs_are_bit_identical(case):
    make_lib, _, plant, _, _ = setup_case(case, case_limit(case[0]))
    R, L = case[2], case[4]
    path = mc.ControlPath(fir=plant)
    runs = []
    for _ in range(2):
        r, d = signals(300, R, L, seed=1234)
        runs.append(mc.run_signal(make_lib(), r, d, path=path))
    a, b = runs
    assert np.array_equal(a.y, b.y) and np.array_equal(a.e, b.e) and np.array_equal(a.weights, b.weights)
    # reset() returns a used controller to the state of a fresh one
    c = make_lib()
    r, d = signals(300, R, L, seed=1234)
    mc.run_signal(c, r, d, path=path)
    c.reset()
    again = mc.run_signal(c, r, d, path=path)
    assert np.array_equal(again.y, a.y) and np.array_equal(again.e, a.e)


def test_mpsmc_fitted_model_is_deterministic():
    """A FIR-only path makes MPSMC fit its ARX model from seeded noise: two fresh controllers agree."""
    plant = stable_arx(1, 1).impulse(40)
    path = mc.ControlPath(fir=plant)
    r, d = signals(300, 1, 1, seed=5)
    runs = [
        mc.run_signal(
            mc.make_controller("mpsmc", path=path, alpha=2.0, horizon=5, lam=0.5, na=2, nb=3), r, 0.3 * d, path=path
        )
        for _ in range(2)
    ]
    assert np.array_equal(runs[0].y, runs[1].y)
    assert np.array_equal(runs[0].e, runs[1].e)


# ---- (5) LMS converges to the Wiener solution -----------------------------------------------------------
def test_lms_converges_to_wiener_solution():
    """System identification with e = d + y: the weights go to -R^-1 P (R, P estimated from the data).

    Steady-state weight-error covariance of LMS with small mu is about (mu J_min / 2) I, J_min the
    Wiener error power (here the noise power), so each weight fluctuates with std sqrt(mu J_min / 2);
    the excess mean-square error is the misadjustment mu tr(R) / 2.
    """
    rng = np.random.default_rng(42)
    n, taps, mu, sigma_v = 20000, 4, 0.005, 0.1
    u = rng.standard_normal(n)
    w_true = np.array([0.8, -0.5, 0.3, 0.1])
    d = sps.lfilter(w_true, [1.0], u) + sigma_v * rng.standard_normal(n)
    c = mc.make_controller("lms", taps=taps, mu=mu)
    res = mc.run_signal(c, u, d)
    assert not res.diverged
    X = np.column_stack([np.r_[np.zeros(j), u[: n - j]] for j in range(taps)])
    Rm = X.T @ X / n
    P = X.T @ d / n
    w_opt = np.linalg.solve(Rm, P)
    j_min = np.mean((d - X @ w_opt) ** 2)
    sd = np.sqrt(mu * j_min / 2.0)
    w_final = c.weights[0, 0]
    assert np.max(np.abs(w_final + w_opt)) < 6 * sd, (w_final, -w_opt, sd)
    # time average over the second half: converged long before (time constant 1/mu = 200 samples)
    w_mean = res.weights[n // 2 :, 0, 0].mean(axis=0)
    assert np.max(np.abs(w_mean + w_opt)) < 1.5 * sd
    mse = np.mean(res.e[n // 2 :, 0] ** 2)
    misadj = mu * np.trace(Rm) / 2
    assert j_min * 0.9 < mse < j_min * (1 + misadj) * 1.1


# ---- (6) FxLMS needs the path model; plain LMS on a > 90 deg path diverges ------------------------------
F_TONE = 0.125  # cycles per sample
S_PHASE = np.array([0.0, 0.0, 1.0, 0.4])  # two-sample delay: phase > 90 deg at F_TONE


def tone_problem(n=20000):
    k = np.arange(n)
    r = np.cos(2 * np.pi * F_TONE * k)
    d = 0.8 * np.sin(2 * np.pi * F_TONE * k + 0.3)
    return r, d


def test_path_phase_precondition():
    H = np.sum(S_PHASE * np.exp(-2j * np.pi * F_TONE * np.arange(S_PHASE.size)))
    assert abs(np.angle(H, deg=True)) > 90.0


def test_fxlms_converges_where_lms_diverges():
    r, d = tone_problem()
    path = mc.ControlPath(fir=S_PHASE)
    fx = mc.run_signal(mc.make_controller("fxlms", path=path, taps=2, mu=0.02), r, d, path=path)
    assert not fx.diverged
    tail = slice(-2000, None)
    att_db = 10 * np.log10(np.mean(fx.e[tail] ** 2) / np.mean(d[tail] ** 2))
    assert att_db < -40.0

    lms = mc.run_signal(mc.make_controller("lms", taps=2, mu=0.02), r, d, path=path)
    assert lms.diverged
    assert isinstance(lms.divergence.reason, str) and lms.divergence.reason
    assert 0 <= lms.divergence.index < r.size
    for arr in (lms.y, lms.e, lms.weights):
        assert np.all(np.isfinite(arr))
    assert np.all(lms.y[lms.divergence.index + 1 :] == 0.0)
    # after the drive stops, the error is the disturbance itself
    assert np.array_equal(lms.e[lms.divergence.index + 5 :, 0], d[lms.divergence.index + 5 :])


def test_fxlms_with_negated_path_model_diverges():
    r, d = tone_problem()
    path = mc.ControlPath(fir=S_PHASE)
    wrong = mc.ControlPath(fir=-S_PHASE)
    res = mc.run_signal(mc.make_controller("fxlms", path=wrong, taps=2, mu=0.02), r, d, path=path)
    assert res.diverged
    assert np.all(np.isfinite(res.y)) and np.all(np.isfinite(res.e))
    assert np.all(res.y[res.divergence.index + 1 :] == 0.0)


@pytest.mark.parametrize("name", ["lms", "sm-lms1"])
def test_identity_path_sign(name):
    """Plain setting e = d + y: the LMS family cancels; with the sign flipped (e = d - y) it diverges."""
    r, d = tone_problem(8000)
    kw = dict(taps=2, mu=0.02) if name == "lms" else dict(taps=2, mu=0.005, alpha=1.5)
    ok = mc.run_signal(mc.make_controller(name, **kw), r, d)
    assert not ok.diverged
    assert np.mean(ok.e[-1000:] ** 2) < 1e-4 * np.mean(d**2)
    bad = mc.run_signal(mc.make_controller(name, **kw), r, d, path=mc.ControlPath(fir=[-1.0]))
    assert bad.diverged


# ---- (7) a step size far over the bound is reported, no NaN ---------------------------------------------
def test_mu_far_over_bound_is_reported():
    rng = np.random.default_rng(7)
    n, taps = 3000, 4
    u = rng.standard_normal(n)
    d = sps.lfilter([0.5, 0.2], [1.0], u)
    power = np.mean(u**2)
    mu = 100 * 2.0 / (taps * power)
    c = mc.make_controller("lms", taps=taps, mu=mu)
    res = mc.run_signal(c, u, d, record_every=1)
    assert res.diverged and c.diverged
    k = res.divergence.index
    assert 0 <= k < n
    assert res.divergence.reason
    for arr in (res.y, res.e, res.weights, c.weights):
        assert np.all(np.isfinite(arr)), "NaN/inf leaked out of a diverged run"
    assert np.all(res.y[k + 1 :] == 0.0)
    assert np.any(res.y[:k] != 0.0)
    assert c.n_samples == n
    # the weights stop changing once the controller gave up
    assert np.all(res.weights[k + 1 :] == res.weights[k + 1])
    # up to the stop the run is the plain LMS loop
    ref = make_reference("lms", taps=taps, mu=mu, watchdog=c.watchdog)
    y_ref, _, _ = run_reference(ref, u, d)
    assert ref.diverged and ref.div_index == k
    assert_close(res.y[:k], y_ref[:k], rtol=1e-8, what="drive before the stop")
    # a later call keeps the drive at zero
    assert np.all(c.output([1.0]) == 0.0)


def test_mu_under_bound_converges():
    rng = np.random.default_rng(8)
    n, taps = 6000, 4
    u = rng.standard_normal(n)
    d = sps.lfilter([0.5, 0.2], [1.0], u)
    mu = 0.1 * 2.0 / (taps * np.mean(u**2))
    res = mc.run_signal(mc.make_controller("lms", taps=taps, mu=mu), u, d)
    assert not res.diverged
    assert np.mean(res.e[-500:] ** 2) < 1e-10 * np.mean(d**2)


# ---- (8) MPSMC gain = eq. 24; λ scale-free ---------------------------------------------------------------
def small_arx(scale=1.0):
    return mc.ARXModel(a=np.array([-1.3, 0.6]).reshape(2, 1, 1), b=scale * np.array([0.0, 0.5, 0.25]).reshape(3, 1, 1))


def test_error_state_space_matches_definition():
    for model in (small_arx(), stable_arx(2, 2), stable_arx(3, 2)):
        A, B, nae = model.error_state_space(min_error_lags=2)
        A2, B2, nae2 = arx_error_state(model.a, model.b)
        assert nae == nae2
        assert np.array_equal(A, A2) and np.array_equal(B, B2)
        # E_{j+1} = A E_j + B u_{j+1} reproduces the ARX simulation
        rng = np.random.default_rng(3)
        u = rng.standard_normal((50, model.n_act))
        e = model.simulate(u)
        L, M = model.n_err, model.n_act
        nu = model.b.shape[0] - 1
        for j in range(5, 49):
            E = np.concatenate([e[j - i] for i in range(nae)] + [u[j - i] for i in range(nu)])
            E1 = np.concatenate([e[j + 1 - i] for i in range(nae)] + [u[j + 1 - i] for i in range(nu)])
            assert_close(A @ E + B @ u[j + 1], E1, rtol=1e-12)
        assert A.shape == (L * nae + M * nu,) * 2


@pytest.mark.parametrize("model_id", ["siso", "mimo"])
def test_design_gain_is_eq24(model_id):
    model = small_arx() if model_id == "siso" else stable_arx(3, 2)
    alpha, N, lam = 1.7, 5, 0.3
    des = mc.design_mpsmc(model, alpha, N, lam)
    A, B, _ = arx_error_state(model.a, model.b)
    mats = eq24_matrices(A, B, model.n_err, alpha, N)
    for key, lib in (
        ("Ahat", des.Ahat),
        ("Bhat", des.Bhat),
        ("Dhat", des.Dhat),
        ("G", des.G),
        ("P", des.P),
        ("H", des.H),
        ("L", des.Lmat),
    ):
        assert_close(lib, mats[key], rtol=1e-12, what=key)
    rng = np.random.default_rng(11)
    n, M = B.shape
    for _ in range(5):
        Z = rng.standard_normal(n + M)
        dd = rng.standard_normal(n)
        du = eq24_delta_u(A, B, model.n_err, alpha, N, lam, Z, dd)
        assert_close(-(des.Kz @ Z + des.Kd @ dd), du, rtol=1e-9, what="eq. 24")
    H = mats["H"]
    assert des.lam_abs == pytest.approx(lam * np.trace(H.T @ H) / (N * M), rel=1e-12)


def test_lambda_is_scale_free():
    """Scaling the path gain by 1e-6 (plant and model) scales the drive by 1e6 and leaves e unchanged."""
    rng = np.random.default_rng(9)
    n = 1500
    k = np.arange(n)
    d = np.sin(2 * np.pi * 0.01 * k) + 0.5 * np.sin(2 * np.pi * 0.037 * k + 1.0)
    d += 0.05 * rng.standard_normal(n)
    r = np.zeros(n)
    out = {}
    for scale in (1.0, 1e-6):
        model = small_arx(scale)
        plant = mc.ControlPath(fir=model.impulse(200))
        c = mc.make_controller("mpsmc", model=model, alpha=2.0, horizon=5, lam=0.2)
        out[scale] = mc.run_signal(c, r, d, path=plant)
        assert not out[scale].diverged
    a, b = out[1.0], out[1e-6]
    assert_close(b.e, a.e, rtol=1e-6, what="error")
    assert_close(b.y * 1e-6, a.y, rtol=1e-6, what="drive x 1e-6")
    # and the loop really does something: it attenuates the slow disturbance
    assert np.mean(a.e[500:] ** 2) < 0.5 * np.mean(d[500:] ** 2)


def test_mpsmc_with_negated_model_diverges():
    """The path sign lives in the model's b: MPSMC designed on -b pushes the error up and is stopped."""
    n = 3000
    k = np.arange(n)
    d = np.sin(2 * np.pi * 0.01 * k) + 0.5 * np.sin(2 * np.pi * 0.037 * k + 1.0)
    model = small_arx()
    plant = mc.ControlPath(fir=model.impulse(200))
    good = mc.run_signal(
        mc.make_controller("mpsmc", model=model, alpha=2.0, horizon=5, lam=0.2), np.zeros(n), d, path=plant
    )
    assert not good.diverged
    assert np.mean(good.e[1000:] ** 2) < 0.2 * np.mean(d[1000:] ** 2)
    wrong = mc.ARXModel(a=model.a, b=-model.b)
    bad = mc.run_signal(
        mc.make_controller("mpsmc", model=wrong, alpha=2.0, horizon=5, lam=0.2), np.zeros(n), d, path=plant
    )
    assert bad.diverged and bad.divergence.reason
    assert np.all(np.isfinite(bad.y)) and np.all(np.isfinite(bad.e))
    assert np.all(bad.y[bad.divergence.index + 1 :] == 0.0)


# ---- (9) boundary layer ----------------------------------------------------------------------------------
def test_boundary_layer_continuity():
    for gain, eps in ((0.3, 0.1), (2.0, 1e-3), (1.0, 5.0)):
        for sgn in (1.0, -1.0):
            edge = sgn * eps
            inside = boundary_layer(edge * (1 - 1e-12), gain, eps)
            outside = boundary_layer(edge * (1 + 1e-12), gain, eps)
            at = boundary_layer(edge, gain, eps)
            assert at == pytest.approx(-sgn * gain, rel=1e-15)
            assert abs(inside - at) < 1e-9 * gain and abs(outside - at) < 1e-9 * gain
        assert boundary_layer(0.5 * eps, gain, eps) == pytest.approx(-0.5 * gain)  # -(M/eps) s inside
        assert boundary_layer(7 * eps, gain, eps) == -gain  # -M sign(s) outside
        assert boundary_layer(0.0, gain, eps) == 0.0


@settings(max_examples=200, deadline=None)
@given(
    s=st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=2, max_size=30),
    gain=st.floats(0.0, 1e3, allow_nan=False),
    eps=st.floats(1e-6, 1e3, allow_nan=False),
)
def test_boundary_layer_bounded_and_monotone(s, gain, eps):
    s = np.sort(np.asarray(s))
    y = boundary_layer(s, gain, eps)
    assert np.all(np.isfinite(y))
    assert np.all(np.abs(y) <= gain * (1 + 1e-15))
    assert np.all(np.diff(y) <= 0.0)  # non-increasing: opposes s


def test_smlms2_feedback_uses_path_sign():
    """sm-lms2's feedback direction is G0^T / max|G0| of the path, so a negative path flips it."""
    for sign in (1.0, -1.0):
        h = sign * np.array([0.1, -0.9, 0.3])
        path = mc.ControlPath(fir=h)
        c = mc.make_controller("sm-lms2", path=path, taps=2, mu=0.01, alpha=2.0, gain=0.5, epsilon=0.1)
        assert np.array_equal(path.dominant_gain(), dominant_tap(path.fir))
        c.output([0.0])
        c.adapt([0.02])  # s = alpha e = 0.04, inside the layer
        c.output([0.0])
        g0 = -0.9 * sign
        expected = -0.5 * np.clip((g0 / 0.9) * 0.04 / 0.1, -1, 1)
        assert c.feedback_output[0] == pytest.approx(expected, rel=1e-12)


# ---- (10) ARX and path models ---------------------------------------------------------------------------
def test_arx_fit_recovers_exact_model():
    for model in (small_arx(), stable_arx(2, 2), stable_arx(3, 2)):
        rng = np.random.default_rng(21)
        u = rng.standard_normal((600, model.n_act))
        e = model.simulate(u)
        fit = mc.ARXModel.fit(u, e, na=model.a.shape[0], nb=model.b.shape[0])
        assert_close(fit.a, model.a, rtol=1e-9, what="a")
        assert_close(fit.b, model.b, rtol=1e-9, what="b")
        u2 = rng.standard_normal((400, model.n_act))
        assert fit.fit_error_db(u2, model.simulate(u2)) < -150.0


def test_arx_simulate_is_the_difference_equation():
    model = small_arx()
    u = np.random.default_rng(4).standard_normal(200)
    num = model.b[:, 0, 0]
    den = np.r_[1.0, model.a[:, 0, 0]]
    assert_close(model.simulate(u)[:, 0], sps.lfilter(num, den, u), rtol=1e-12)
    assert_close(model.impulse(60)[0, 0], sps.lfilter(num, den, np.r_[1.0, np.zeros(59)]), rtol=1e-12)


def test_control_path_from_tf_is_lfilter_impulse():
    num, den = [0.0, 0.4, 0.2], [1.0, -1.1, 0.45]
    imp = sps.lfilter(num, den, np.r_[1.0, np.zeros(99)])
    p = mc.ControlPath.from_tf(num, den, n_taps=100)
    assert_close(p.fir[0, 0], imp, rtol=1e-13)
    auto = mc.ControlPath.from_tf(num, den)
    m = min(auto.n_taps, 100)
    assert_close(auto.fir[0, 0, :m], imp[:m], rtol=1e-13)
    # the automatic length keeps all but a 1e-12 share of the energy
    full = sps.lfilter(num, den, np.r_[1.0, np.zeros(3999)])
    assert np.sum(full[auto.n_taps :] ** 2) <= 1e-12 * np.sum(full**2)


def test_control_path_from_ss_equals_from_tf():
    num, den = [0.3, 0.4, 0.2], [1.0, -1.1, 0.45]
    A, B, C, D = sps.tf2ss(num, den)
    p_ss = mc.ControlPath.from_ss(A, B, C, D, n_taps=80)
    p_tf = mc.ControlPath.from_tf(num, den, n_taps=80)
    assert_close(p_ss.fir, p_tf.fir, rtol=1e-11)


def test_frequency_response_of_delay():
    p = mc.ControlPath(fir=S_PHASE)
    f = np.array([0.0, 0.05, F_TONE])
    H = p.frequency_response(f * 1000.0, 1000.0)[:, 0, 0]
    expect = [np.sum(S_PHASE * np.exp(-2j * np.pi * fi * np.arange(4))) for fi in f]
    assert_close(H.real, np.real(expect), rtol=1e-13)
    assert_close(H.imag, np.imag(expect), rtol=1e-13)
