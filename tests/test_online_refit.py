"""The least-squares refit of online identification (``online_refit``, ``online_refit_weights``) and the
impulse-response truth the online model is measured against, held to oracles that are not the code's output:

* the kernel's refit (normal equations built along their diagonals, conjugate gradients) equals numpy's
  least squares on the same record, and recovers a known FIR under a tone and white interference;
* the kernel's weight step equals a numpy ridge least-squares solve written out from its definition;
* closed loop at signal level: after a plant change the refit model is within the interference's floor of
  the new path, where the normalised step alone is still many dB off, and the weight step removes most of
  the tone at once; chunked equals one-shot with the refit in the run;
* the impulse-response truth predicts the loop's response to a random probe (superposition), and is linear.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from test_online_path import Block, build, err_db, signals, true_path

from mslms.control import kernels as K
from mslms.control.online import OnlinePath
from mslms.testbed.scene import SceneError, load_scene

REPO = Path(__file__).resolve().parents[1]


def record(M, L, R, Ls, n, fir, seed=0, interference=0.01, tone=1.0):
    """A refit record (Ls - 1 + n, M + L + R): white noise, the error through ``fir`` (L, M, Ls) plus a tone
    on every sensor (phases of its own) and white interference, the sin/cos references of the tone."""
    rng = np.random.default_rng(seed)
    v = rng.standard_normal((Ls - 1 + n, M))
    k = np.arange(n)
    refs = np.stack([np.sin(0.3 * k + 0.1 * q) if q % 2 == 0 else np.cos(0.3 * k) for q in range(R)], axis=1)
    e = np.zeros((n, L))
    for l in range(L):
        for m in range(M):
            e[:, l] += np.convolve(v[:, m], fir[l, m])[Ls - 1 : Ls - 1 + n]
        e[:, l] += tone * (1.0 + l) * np.sin(0.3 * k + l) + interference * rng.standard_normal(n)
    ow = np.zeros((Ls - 1 + n, M + L + R))
    ow[:, :M] = v
    ow[Ls - 1 :, M : M + L] = e
    ow[Ls - 1 :, M + L :] = refs
    return ow


def regressors(ow, M, L, R, Ls, n):
    """The least-squares design (n, M Ls + R) of a record, written out: v_m(s - i), then r_q(s)."""
    cols = [ow[Ls - 1 - i : Ls - 1 - i + n, m] for m in range(M) for i in range(Ls)]
    cols += [ow[Ls - 1 :, M + L + q] for q in range(R)]
    return np.stack(cols, axis=1)


def scratch(M, L, R, Ls):
    """The refit's scratch (``og``): the normal equations' rows, four CG vectors per sensor, a row of
    per-sensor scalars, the tones' row last (the layout of ``kernels._shapes``)."""
    nv = M * Ls + R
    return np.zeros((max(nv, M * R + 2) + 4 * L + 2, max(nv, L * M * R, 4 * L)))


# L = 3: one pass of the grouped products short of a full group; 5 and 6: a full group of four and a remainder
@pytest.mark.parametrize(("M", "L", "R", "Ls"), [(2, 3, 2, 12), (1, 5, 2, 6), (2, 6, 2, 5)])
def test_refit_equals_numpy_least_squares_and_finds_the_path(M, L, R, Ls):
    n = 400
    fir = np.random.default_rng(1).standard_normal((L, M, Ls)) * np.exp(-np.arange(Ls) / 3.0)
    ow = record(M, L, R, Ls, n, fir)
    og = scratch(M, L, R, Ls)
    sp = 0.3 * fir  # the warm start: must not matter
    assert K._refit(ow, og, sp, np.zeros((0, K.N_HL)), M, L, R, Ls, n, np.zeros((M, R, 2)), False)
    X = regressors(ow, M, L, R, Ls, n)
    sol, *_ = np.linalg.lstsq(X, ow[Ls - 1 :, M : M + L], rcond=None)
    want = sol[: M * Ls].T.reshape(L, M, Ls)
    np.testing.assert_allclose(sp, want, rtol=0, atol=1e-9 * np.abs(want).max())
    assert err_db(sp, fir) < -30.0  # interference 0.01 against unit noise: about -40 dB
    # the tones' coefficients went to the last row (sensor-major), the numpy ones are the last R of each column
    np.testing.assert_allclose(og[-1, : L * R], sol[M * Ls :].T.ravel(), atol=1e-9)


@pytest.mark.parametrize(("L", "isolated"), [(2, (1,)), (6, (1, 4))])
def test_refit_skips_an_isolated_sensor(L, isolated):
    M, R, Ls, n = 2, 2, 8, 300
    fir = np.random.default_rng(2).standard_normal((L, M, Ls))
    ow = record(M, L, R, Ls, n, fir)
    sp = np.zeros((L, M, Ls))
    hl = np.zeros((L, K.N_HL))
    hl[list(isolated), K.H_STATUS] = 1.0
    K._refit(ow, scratch(M, L, R, Ls), sp, hl, M, L, R, Ls, n, np.zeros((M, R, 2)), False)
    healthy = [l for l in range(L) if l not in isolated]
    assert np.all(sp[list(isolated)] == 0.0) and err_db(sp[healthy], fir[healthy]) < -30.0


def test_each_sensor_gets_the_bits_it_gets_alone():
    """The sensors' conjugate gradients run side by side, four to a pass over the normal equations: each
    sensor's model is bit for bit the one a refit of that sensor alone gives (its own record's columns)."""
    M, L, R, Ls, n = 2, 6, 2, 8, 300
    fir = np.random.default_rng(3).standard_normal((L, M, Ls))
    ow = record(M, L, R, Ls, n, fir, interference=0.3)
    sp = 0.5 * fir
    K._refit(ow, scratch(M, L, R, Ls), sp, np.zeros((0, K.N_HL)), M, L, R, Ls, n, np.zeros((M, R, 2)), False)
    for l in range(L):
        alone = np.concatenate([ow[:, :M], ow[:, M + l : M + l + 1], ow[:, M + L :]], axis=1)
        one = 0.5 * fir[l : l + 1].copy()
        K._refit(alone, scratch(M, 1, R, Ls), one, np.zeros((0, K.N_HL)), M, 1, R, Ls, n, np.zeros((M, R, 2)), False)
        assert np.array_equal(one[0], sp[l]), l


def test_weight_step_equals_a_ridge_least_squares_solve():
    """dw minimises sum_s sum_l (tone_l(s) + sum_mq dw_mq x_lmq(s))^2 + ridge ||dw||^2 over s >= Ls - 1, with
    x_lmq = ŝ_lm * r_q and the ridge JUMP_RIDGE times the mean diagonal: built here with np.convolve."""
    M, L, R, Ls, n = 2, 3, 2, 10, 500
    fir = np.random.default_rng(3).standard_normal((L, M, Ls)) * np.exp(-np.arange(Ls) / 3.0)
    ow = record(M, L, R, Ls, n, fir, interference=0.0)
    og = scratch(M, L, R, Ls)
    sp = np.zeros((L, M, Ls))
    w0 = np.random.default_rng(4).standard_normal((M, R, 2))
    w = w0.copy()
    K._refit(ow, og, sp, np.zeros((0, K.N_HL)), M, L, R, Ls, n, w, True)
    tones = og[-1, : L * R].reshape(L, R)
    refs = ow[Ls - 1 :, M + L :]
    s = np.arange(Ls - 1, n)
    rows, rhs = [], []
    for l in range(L):
        x = np.stack(
            [np.convolve(refs[:, q], sp[l, m])[:n][s] for m in range(M) for q in range(R)], axis=1
        )  # (len(s), M R), column m R + q
        rows.append(x)
        rhs.append(-(refs[s] @ tones[l]))
    A, b = np.concatenate(rows), np.concatenate(rhs)
    G = A.T @ A
    G += K.JUMP_RIDGE * np.trace(G) / G.shape[0] * np.eye(G.shape[0])
    dw = np.linalg.solve(G, A.T @ b).reshape(M, R)
    np.testing.assert_allclose(w[:, :, 0] - w0[:, :, 0], dw, rtol=1e-7, atol=1e-10)
    np.testing.assert_array_equal(w[:, :, 1], w0[:, :, 1])  # the newest taps only


@pytest.mark.parametrize("budget", [1.0, 997.0, 20_000.0])
def test_a_refit_in_slices_is_the_bits_of_the_refit_at_once_and_swaps_at_its_end(budget):
    """The refit spread over calls of about ``budget`` multiply-adds each (the kernel's background solve):
    model and weights bit for bit those of the refit done at once, nothing swapped in before the last call,
    and about (its work) / budget calls (at budget 1: one item, a dot product or a row, per call)."""
    M, L, R, Ls, n = 2, 3, 2, 12, 200
    fir = np.random.default_rng(5).standard_normal((L, M, Ls)) * np.exp(-np.arange(Ls) / 3.0)
    ow = record(M, L, R, Ls, n, fir, interference=0.05)
    w0 = np.random.default_rng(6).standard_normal((M, R, 2))
    sp1, w1 = 0.5 * fir, w0.copy()
    assert K._refit(ow, scratch(M, L, R, Ls), sp1, np.zeros((0, K.N_HL)), M, L, R, Ls, n, w1, True)
    sp2, w2 = 0.5 * fir, w0.copy()
    og, rs = scratch(M, L, R, Ls), np.zeros(K.N_RS)
    rs[K.RS_STAGE], rs[K.RS_K], rs[K.RS_JUMP] = K.RF_NOISE, n, 1.0
    calls = 0
    while True:
        calls += 1
        done = K._refit_slice(ow, og, sp2, np.zeros((0, K.N_HL)), M, L, R, Ls, w2, rs, budget)
        if done:
            break
        assert np.array_equal(sp2, 0.5 * fir) and np.array_equal(w2, w0), calls  # nothing swapped in yet
        assert rs[K.RS_STAGE] != K.RF_IDLE and calls < 10**6
    assert np.array_equal(sp1, sp2) and np.array_equal(w1, w2) and not np.array_equal(w1, w0)
    assert rs[K.RS_STAGE] == K.RF_IDLE and rs[K.RS_ITER] > 5
    nv, K_ = M * Ls + R, n
    dots = M * M * (2 * Ls - 1) + R * M * Ls + R * R + L * nv  # products over the record, K_ each
    work = dots * K_ + rs[K.RS_ITER] * L * nv * nv  # ...and the iterations' products alone: a lower bound
    assert calls >= 0.9 * work / max(budget, 1.0) if budget > 1.0 else calls > dots + rs[K.RS_ITER] * nv


# ---- closed loop, signal level: a plant change --------------------------------------------------------
A, B = true_path(1), true_path(2)
REFIT = dict(holdoff_samples=200, identify_samples=1500, noise_v=1.0)


def change_run(n1=4000, n2=3000, chunks=200, **online):
    """fxlms on path A, then on B from sample n1, in chunks; the model error (dB) against the plant of the
    time and the tone's amplitude at the sensors after each chunk."""
    c = build("cleaned", A.copy(), seed=3, cmu=1e-3, **REFIT, **online)
    blk = Block(c, A)
    r, d = signals(n1 + n2, 1.0)
    d = d + 0.05 * np.random.default_rng(7).standard_normal(d.shape)
    out = []
    for a in range(0, n1 + n2, chunks):
        if a == n1:
            blk.true = B
        _, e = blk.run(r[a : a + chunks], d[a : a + chunks])
        tone = np.abs(np.fft.rfft(e, axis=0)[round(chunks * 50.0 / 1000.0)]).max() * 2.0 / chunks
        out.append((a + chunks, err_db(c.online_model().fir, blk.true), tone))
    return c, out


@pytest.fixture(scope="module")
def runs():
    return {k: change_run(**kw) for k, kw in (("nlms", {}), ("refit", dict(refit=True, refit_weights=True)))}


def test_refit_puts_the_model_at_the_interference_floor_where_the_step_alone_is_still_far_off(runs):
    """The same run with and without the refit: after the identification (it ends ~1700 samples after the
    change) the refit model is below -30 dB (interference 0.05 rms against unit noise), the normalised step's
    still above -15 dB (its rate for 32 coefficients at the step it takes, with the tone in its error)."""
    at = {k: dict((t, e) for t, e, _ in out) for k, (_, out) in runs.items()}
    t = 6000
    assert at["refit"][t] < -30.0, at["refit"]
    assert at["nlms"][t] > -15.0, at["nlms"]
    assert not runs["refit"][0].diverged
    st = runs["refit"][0].online_status()
    assert st["refits"] == 1 and 1.5 * (2 * 16 + 2) <= st["refit_samples"] <= 1500, st
    assert runs["nlms"][0].online_status()["refits"] == 0


def test_the_weight_step_removes_most_of_the_tone_at_once(runs):
    """The tone at the sensors in the chunk after the identification ends against the chunk before it: the
    weight step takes at least 15 dB off at once; without it the controller has barely moved there."""
    out = runs["refit"][1]
    models = [e for _, e, _ in out]
    j = next(i for i in range(1, len(out)) if models[i] < models[i - 1] - 20.0)  # the refit's chunk
    before, after = out[j - 1][2], out[j + 1][2]
    assert 20 * math.log10(before / after) > 15.0, (before, after)


@pytest.mark.parametrize("work", [0, 3000])
def test_chunked_equals_one_shot_with_a_refit(work):
    true_a, true_b = A, B
    n, k1 = 6500, 4000
    r, d = signals(n, 1.0)
    kw = dict(REFIT, refit=True, refit_weights=True, refit_work=work)

    def go(cuts):
        c = build("cleaned", true_a.copy(), seed=3, **kw)
        blk = Block(c, true_a, record_every=25, n_rec=n // 25 + 1)
        ys, es = [], []
        for a, b in itertools.pairwise(cuts):
            blk.true = true_a if a < k1 else true_b
            y, e = blk.run(r[a:b], d[a:b])
            ys.append(y)
            es.append(e)
        return c, np.concatenate(ys), np.concatenate(es)

    one = go((0, k1, n))
    ch = go((0, 1, 7, 300, 1024, 2500, k1, 4001, 4777, 5000, 5001, 5500, 5731, n))
    assert np.array_equal(one[1], ch[1]) and np.array_equal(one[2], ch[2])
    assert np.array_equal(one[0].online_model().fir, ch[0].online_model().fir)
    assert np.array_equal(one[0].weights, ch[0].weights)
    assert err_db(one[0].online_model().fir, true_b) < -25.0  # a refit did happen


def test_a_refit_beside_the_loop_swaps_the_same_model_in_later():
    """The plant-change run with the solve spread over the ticks after the identification (refit_work) and
    at once: the sliced run swaps its model in some hundreds of samples later, and that model is bit for bit
    the one the other run has held since its refit (the model is held after an identification); the run
    reports the solve while it is in progress."""
    models, running = {}, {}
    for work in (0, 700):
        c = build("cleaned", A.copy(), seed=3, cmu=1e-3, **REFIT, refit=True, refit_weights=True, refit_work=work)
        blk = Block(c, A)
        r, d = signals(7000, 1.0)
        d = d + 0.05 * np.random.default_rng(7).standard_normal(d.shape)
        seen, busy = [], []
        for a in range(0, 7000, 50):
            if a == 4000:
                blk.true = B
            blk.run(r[a : a + 50], d[a : a + 50])
            st = c.online_status()
            seen.append((a + 50, st["refits"], c.online_model().fir.copy()))
            busy.append(st["refit_running"])
        models[work], running[work] = seen, busy
    first = {w: next(i for i, (_, k, _) in enumerate(seen) if k == 1) for w, seen in models.items()}
    assert 4 <= first[700] - first[0] <= 30, first  # 50-sample chunks: 200 to 1500 samples later
    assert np.array_equal(models[700][first[700]][2], models[0][first[700]][2])
    assert not np.array_equal(models[700][first[700] - 1][2], models[0][first[700] - 1][2])
    assert any(running[700]) and not any(running[0])


# ---- settings -----------------------------------------------------------------------------------------
def test_refit_settings_are_checked():
    with pytest.raises(ValueError, match=r"online\.refit must be false with online_path 'eriksson'"):
        OnlinePath(scheme="eriksson", refit=True)
    with pytest.raises(ValueError, match=r"online\.refit_weights must be false without refit"):
        OnlinePath(scheme="cleaned", refit_weights=True)
    with pytest.raises(ValueError, match=r"online\.refit must be true or false"):
        OnlinePath(scheme="cleaned", refit=1)
    with pytest.raises(ValueError, match=r"online\.refit_work must be .*>= 0.*-1"):
        OnlinePath(scheme="cleaned", refit=True, refit_work=-1)


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("controller.online_refit", "yes", "online_refit = 'yes' must be true or false"),
        ("controller.online_refit_weights", True, "online_refit_weights = True is invalid"),
        ("controller.online_refit_work", -5, "online_refit_work = -5 is invalid"),
        ("controller.online_refit_work", 0.5, "online_refit_work = 0.5 must be an integer"),
    ],
)
def test_bad_refit_keys_are_one_line_errors(key, value, match):
    overrides = [(key, value)] + ([("controller.online_refit", False)] if key.endswith("weights") else [])
    with pytest.raises(SceneError, match=match):
        load_scene(REPO / "scenes" / "gearbox_plant_change.toml", overrides)


# ---- the truth: the loop's impulse response -----------------------------------------------------------
def test_the_impulse_response_truth_predicts_a_random_probe_and_is_linear():
    from mslms.testbed.identify import probe_record, reference_path
    from mslms.testbed.testbed import Testbed

    tb = Testbed(load_scene(REPO / "scenes" / "gearbox_plant_change.toml"))
    plant = tb.plant()
    h = reference_path(tb.loop(plant), 5.0, taps=2048)
    h50 = reference_path(tb.loop(plant), 50.0, taps=2048)
    assert 10 * math.log10(np.sum((h - h50) ** 2) / np.sum(h**2)) < -50.0
    loop = tb.loop(plant)
    loop.noise_rms = 0.0
    u, e = probe_record(loop, 6000, 5.0, seed=4)
    pred = np.zeros_like(e)
    for l, m in itertools.product(range(e.shape[1]), range(u.shape[1])):
        pred[:, l] += np.convolve(u[:, m], h[l, m])[: e.shape[0]]
    tail = slice(0, None)  # from rest: the convolution holds from the first sample
    assert 10 * math.log10(np.sum((e[tail] - pred[tail]) ** 2) / np.sum(e[tail] ** 2)) < -40.0
