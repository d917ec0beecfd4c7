"""Online identification of the control-path model with auxiliary noise (mslms/control/online.py and the
``_online_model`` kernel), held to oracles that do not come from the code's own output:

* NLMS theory: with white unit noise on M actuators and a model of Ls taps per path, the normalised step
  ``mu`` shrinks the model error energy by (1 - mu (2 - mu) / (M Ls)) per sample when nothing but the noise
  drives the sensors, and Eriksson's scheme, which keeps an uncancelled disturbance of power σ_d² in its
  modelling error, settles at a misadjustment ||Ŝ - S||² ≈ mu / (2 - mu) Σ_l σ_d,l² / σ_v².
* The comparison between the schemes, over several seeds.
* Exact equalities: chunked = one-shot, streaming = block, compiled = Python loop, seeded = seeded, the
  drive with a zero reference = the documented counter-based noise, reset = fresh, paused = held.
* Closed forms of :func:`modelling_error_db` (a model 0.5 x truth is 20 log10 0.5 dB off at every frequency,
  an FFT of the two responses gives the same curve).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from mslms.control import ControlPath, make_controller
from mslms.control import kernels as K
from mslms.control.online import OnlinePath, modelling_error_db, resized_fir

REPO = Path(__file__).resolve().parents[1]

L = M = R = 2  # sensors, actuators, reference channels (sin, cos of one tone)
NT = 16  # taps of the true path and of the model
FS, F0 = 1000.0, 50.0
MU = 0.05  # the modelling step
# "cleaned" comparable with Eriksson: the noise stays at its full level (min_noise_db = 0) and the step ceiling
# is constant (mu_min = mu); the step is still scaled by the noise's share of the modelling error
FULL = dict(min_noise_db=0.0, mu_min=MU)


def true_path(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.standard_normal((L, M, NT)) * np.exp(-np.arange(NT) / 4.0)


def signals(n: int, dist: float, k0: int = 0):
    """The reference (n, 2) of a 50 Hz tone and the tonal primary disturbance (n, 2) at the sensors."""
    k = np.arange(k0, k0 + n)
    w = 2 * np.pi * F0 / FS
    r = np.stack([np.sin(w * k), np.cos(w * k)], axis=1)
    d = dist * np.stack([3.0 * np.sin(w * k + 1.0), 2.0 * np.cos(w * k)], axis=1)
    return r, d


def disturbance_power(dist: float) -> float:
    """Σ_l σ_d,l² of :func:`signals`' disturbance: (9 + 4) / 2 per unit amplitude squared."""
    return dist**2 * (9.0 + 4.0) / 2.0


def err_db(model: np.ndarray, true: np.ndarray) -> float:
    return 10.0 * math.log10(np.sum((model - true) ** 2) / np.sum(true**2))


def build(scheme: str, init: np.ndarray, *, name="fxlms", cmu=1e-3, **online):
    kw = dict(mu=cmu, taps=2) if name in ("fxlms", "lms", "nlms", "sm-lms1", "sm-lms2") else {}
    return make_controller(name, R, M, L, path=ControlPath(fir=init), online=OnlinePath(scheme=scheme, **online), **kw)


class Block:
    """The controller on the signal-level FIR plant ``true`` through :func:`K.run_block`, in chunks."""

    def __init__(self, c, true, fn=K.run_block, record_every=10**9, n_rec=1):
        self.c, self.true, self.fn, self.record_every = c, true, fn, record_every
        self.yh = np.zeros((M, true.shape[2]))
        self.k = 0
        self.n_rec = n_rec
        self.rows = []

    def run(self, r, d):
        n = r.shape[0]
        y, e = np.zeros((n, M)), np.zeros((n, L))
        w = np.zeros((self.n_rec, max(1, self.c.kernel.section("w").size)))
        nrec = self.fn(self.c.kernel.ib, self.c.kernel.fb, r, d, self.true, self.yh, y, e, w, self.record_every, self.k)
        self.rows.append(w[:nrec].copy())
        self.k += n
        return y, e


def run_with_snapshots(c, true, n, dist, every=100):
    """Run ``n`` samples; the model error (dB) after every ``every`` samples; the drives and errors."""
    r, d = signals(n, dist)
    blk = Block(c, true)
    errs, ys, es = [], [], []
    for a in range(0, n, every):
        y, e = blk.run(r[a : a + every], d[a : a + every])
        ys.append(y)
        es.append(e)
        errs.append(err_db(c.online_model().fir, true))
    return np.array(errs), np.concatenate(ys), np.concatenate(es)


def nlms_decay_db(mu: float, n_regressors: int, samples: int, regularised: bool = False) -> float:
    """NLMS with white unit regressors v (N of them), in dB after ``samples``: the weight error energy shrinks
    per sample by 1 - E[2 mu c - mu² c²] / N, c = ||v||² / p for the normalisation p.  Normalised by ||v||²
    (c = 1): 1 - mu (2 - mu) / N.  Regularised, p = max(||v||², N σ_v²): c = min(1, χ²_N / N), slower."""
    if regularised:
        c = np.minimum(1.0, np.random.default_rng(0).chisquare(n_regressors, 200_000) / n_regressors)
        k = float(np.mean(2 * mu * c - mu**2 * c**2))
    else:
        k = mu * (2.0 - mu)
    return samples * 10.0 * math.log10(1.0 - k / n_regressors)


def nlms_band_db(start_db: float, samples: int, margin: float = 3.0) -> tuple[float, float]:
    """The model error NLMS theory allows after ``samples`` from ``start_db``: no faster than the plain
    normalisation, no slower than the regularised one, each with ``margin`` dB."""
    fast = start_db + nlms_decay_db(MU, M * NT, samples)
    slow = start_db + nlms_decay_db(MU, M * NT, samples, regularised=True)
    return fast - margin, slow + margin


SCHEMES = [("eriksson", {}), ("cleaned", FULL)]
SEEDS = (0, 1, 2)


# ---- 1. convergence to a known FIR -------------------------------------------------------------------
@pytest.mark.parametrize("scheme, kw", SCHEMES, ids=["eriksson", "cleaned"])
@pytest.mark.parametrize("seed", SEEDS)
def test_converges_at_the_nlms_rate_without_disturbance(scheme, kw, seed):
    """Initial model 0.5 x truth (-6.02 dB), no primary disturbance: after 2000 samples the model error is
    the NLMS prediction: -6.02 dB + 2000 x 10 log10(1 - mu (2 - mu) / (M Ls)) = -32.5 dB normalised by the
    noise history's power, -29.9 dB with that power floored at its expected value; within 3 dB of that band."""
    true = true_path(seed)
    c = build(scheme, 0.5 * true, seed=seed, **kw)
    errs, _, _ = run_with_snapshots(c, true, 2000, 0.0)
    lo, hi = nlms_band_db(20.0 * math.log10(0.5), 2000)
    assert lo < errs[-1] < hi, (errs[-1], lo, hi)
    assert np.all(np.diff(errs) < 0.5)  # falls steadily
    assert not c.diverged


@pytest.mark.parametrize("scheme, kw", SCHEMES, ids=["eriksson", "cleaned"])
@pytest.mark.parametrize("seed", SEEDS)
def test_converges_below_minus_30_db_with_a_tonal_disturbance_while_controlling(scheme, kw, seed):
    """With the primary tone on and the fxlms controller adapting on the online model, the model error falls
    below -30 dB within 8000 samples, and the controller cancels the tone: what stays at the sensors is the
    auxiliary noise through the true path, σ_v² Σ_m,i S_lm,i² per sensor (within 1.5 dB)."""
    true = true_path(seed)
    c = build(scheme, 0.5 * true, seed=seed, **kw)
    errs, _, e = run_with_snapshots(c, true, 8000, 1.0)
    assert errs[-1] < -30.0, errs[-1]
    assert not c.diverged
    residual = np.mean(e[-2000:] ** 2, axis=0)
    noise_only = np.sum(true**2, axis=(1, 2))  # σ_v = 1
    assert np.all(np.abs(10 * np.log10(residual / noise_only)) < 1.5), (residual, noise_only)
    st = c.online_status()
    assert st["active"] and st["noise_v"] == pytest.approx(1.0)


@pytest.mark.xfail(
    strict=True,
    reason="known limitation: 'cleaned' refines a model and re-identifies after a detected "
    "change, it does not identify from scratch: without an excess over the floors (taken during its warm-up) "
    "its step stays at mu_min times the noise's share of the modelling error, which it estimates from the "
    "model itself (floored at kernels.SHARE_MIN), so a zero or tiny model learns at a fraction of the NLMS "
    "rate, while Eriksson's scheme converges at it",
)
@pytest.mark.parametrize("gain", [0.0, 0.1])
def test_cleaned_identifies_from_a_zero_or_small_initial_model(gain):
    """From Ŝ = 0 (0 dB) or 0.1 x truth (-0.9 dB), no disturbance, noise at full level: NLMS predicts about
    -26.5 dB after 2000 samples (what Eriksson achieves, the test below); ask for much less."""
    true = true_path(0)
    c = build("cleaned", gain * true, **FULL)
    errs, _, _ = run_with_snapshots(c, true, 2000, 0.0)
    assert errs[-1] < -15.0, (errs[-1], c.online_status())


@pytest.mark.parametrize("gain", [0.0, 0.1])
def test_eriksson_identifies_from_a_zero_or_small_initial_model(gain):
    """The counterpart of the xfail above: Eriksson from gain x truth at the NLMS rate (-26.5 dB in 2000
    samples from 0 dB, -23.9 dB regularised), within the band of the test above."""
    true = true_path(0)
    c = build("eriksson", gain * true)
    errs, _, _ = run_with_snapshots(c, true, 2000, 0.0)
    lo, hi = nlms_band_db(20.0 * math.log10(1.0 - gain), 2000)
    assert lo < errs[-1] < hi, (errs[-1], lo, hi)


# ---- 2. cleaned against eriksson with a disturbance ----------------------------------------------------
def test_cleaned_beats_eriksson_under_an_uncancelled_tonal_disturbance():
    """The controller barely adapts (mu = 1e-7), so the primary tone stays in the error.  Eriksson keeps it
    in its modelling error and settles at the NLMS misadjustment mu/(2-mu) Σσ_d²/σ_v² (its linear mean over
    the second half checked within 3 dB), some -17 dB, fluctuating by several dB; "cleaned" removes it with
    the cancelling filter.  Over four seeds: "cleaned" reaches -30 dB and stays below it within 6000 samples,
    Eriksson never stays below; the late mean error at least 15 dB lower for "cleaned"."""
    n, every = 8000, 100
    for seed in range(4):
        true = true_path(seed)
        res = {}
        for scheme, kw in SCHEMES:
            c = build(scheme, 0.5 * true, cmu=1e-7, seed=seed, **kw)
            errs, _, _ = run_with_snapshots(c, true, n, 1.0, every)
            above = np.nonzero(errs >= -30.0)[0]  # below -30 dB for good after the last of these
            stays = (above[-1] + 2) * every if above.size else every
            late = 10 * np.log10(np.mean(10 ** (errs[n // (2 * every) :] / 10)))  # linear mean, second half
            res[scheme] = (stays if stays <= n - 1000 else None, late)
        floor = 10 * math.log10(MU / (2 - MU) * disturbance_power(1.0) / np.sum(true**2))
        (t_e, late_e), (t_c, late_c) = res["eriksson"], res["cleaned"]
        assert abs(late_e - floor) < 3.0, (seed, late_e, floor)
        assert t_e is None, (seed, res)
        assert t_c is not None and t_c <= 6000, (seed, res)
        assert late_c < late_e - 15.0, (seed, res)


# ---- 3, 4. chunked = one-shot, streaming = block, run_block = run_block_general -------------------------
CHUNK_CASES = [
    ("eriksson", {}),
    ("cleaned", {}),  # the scheduled noise and step
    ("cleaned", dict(FULL, cancel_taps=3, taps=12)),
]


@pytest.mark.parametrize("scheme, kw", CHUNK_CASES, ids=["eriksson", "cleaned-scheduled", "cleaned-full"])
def test_chunked_equals_one_shot_bit_for_bit(scheme, kw):
    true = true_path(5)
    n = 1500
    r, d = signals(n, 1.0)
    init = 0.5 * true + 0.05 * np.random.default_rng(9).standard_normal(true.shape)

    one = Block(build(scheme, init, seed=3, **kw), true, record_every=25, n_rec=n // 25 + 1)
    y1, e1 = one.run(r, d)

    ch = Block(build(scheme, init, seed=3, **kw), true, record_every=25, n_rec=n // 25 + 1)
    ys, es = [], []
    cuts = (0, 1, 7, 300, 301, 777, 1024, 1500)
    for a, b in itertools.pairwise(cuts):
        y, e = ch.run(r[a:b], d[a:b])
        ys.append(y)
        es.append(e)
    assert np.array_equal(np.concatenate(ys), y1)
    assert np.array_equal(np.concatenate(es), e1)
    assert np.array_equal(ch.c.online_model().fir, one.c.online_model().fir)
    assert np.array_equal(ch.c.weights, one.c.weights)
    assert ch.c.online_status() == one.c.online_status()
    assert np.array_equal(np.concatenate(ch.rows), one.rows[0])
    assert one.rows[0].shape[0] == n // 25
    assert not np.array_equal(one.c.online_model().fir, init)  # it did identify

    gen = Block(build(scheme, init, seed=3, **kw), true, fn=K.run_block_general, record_every=25, n_rec=n // 25 + 1)
    y3, e3 = gen.run(r, d)
    assert np.array_equal(y3, y1) and np.array_equal(e3, e1)
    assert np.array_equal(gen.c.online_model().fir, one.c.online_model().fir)


def streaming(c, true, r, d):
    """The same closed loop sample by sample: output(r_0), then update(e_{k-1}, r_k), then adapt(e_last)."""
    n = r.shape[0]
    yh = np.zeros((M, true.shape[2]))
    y, e = np.zeros((n, M)), np.zeros((n, L))
    y[0] = c.output(r[0])
    K.path_step(true, yh, y[0], d[0], e[0])
    for k in range(1, n):
        y[k] = c.update(e[k - 1], r[k])
        K.path_step(true, yh, y[k], d[k], e[k])
    c.adapt(e[-1])
    return y, e


@pytest.mark.parametrize("scheme, kw", CHUNK_CASES, ids=["eriksson", "cleaned-scheduled", "cleaned-full"])
def test_streaming_update_equals_run_block_bit_for_bit(scheme, kw):
    true = true_path(6)
    n = 1200
    r, d = signals(n, 1.0)
    init = 0.5 * true
    blk = Block(build(scheme, init, seed=4, **kw), true)
    yb, eb = blk.run(r, d)
    c = build(scheme, init, seed=4, **kw)
    ys, es = streaming(c, true, r, d)
    assert np.array_equal(ys, yb)
    assert np.array_equal(es, eb)
    assert np.array_equal(c.online_model().fir, blk.c.online_model().fir)
    assert np.array_equal(c.weights, blk.c.weights)
    assert c.online_status() == blk.c.online_status()
    assert c.n_samples == blk.c.n_samples == n


PATH_USERS = [
    ("fxlms", {}),
    ("nlms", dict(filtered=True, mu=0.01)),
    ("sm-lms1", dict(filtered=True)),
    ("sm-lms2", dict(filtered=True)),
    ("sm-lms2", {}),
    ("mpsmc", {}),
    ("mpsm-lms", {}),
]


PATH_IDS = [f"{n}{'-filtered' if p.get('filtered') else ''}" for n, p in PATH_USERS]


@pytest.mark.parametrize("name, params", PATH_USERS, ids=PATH_IDS)
@pytest.mark.parametrize("scheme", ["eriksson", "cleaned"])
def test_every_path_model_user_streams_and_blocks_the_same_bits(name, params, scheme):
    """Each controller that uses a path model accepts online identification; streaming = block (300 samples)."""
    true = true_path(7)
    r, d = signals(300, 0.05)

    def mk():
        return make_controller(
            name,
            R,
            M,
            L,
            path=ControlPath(fir=0.5 * true),
            online=OnlinePath(scheme=scheme, noise_v=0.1, seed=2),
            **params,
        )

    blk = Block(mk(), true)
    yb, eb = blk.run(r, d)
    c = mk()
    assert np.array_equal(c.online_model().fir, 0.5 * true)
    ys, es = streaming(c, true, r, d)
    assert np.array_equal(ys, yb) and np.array_equal(es, eb)
    assert np.array_equal(c.online_model().fir, blk.c.online_model().fir)
    assert np.all(np.isfinite(ys))
    assert c.describe()["online"]["scheme"] == scheme


# ---- 5. the noise -------------------------------------------------------------------------------------
@pytest.mark.parametrize("scheme, kw", SCHEMES, ids=["eriksson", "cleaned"])
def test_seeded_runs_are_identical_and_another_seed_draws_other_noise(scheme, kw):
    true = true_path(1)
    r, d = signals(1000, 1.0)
    runs = {}
    for tag, seed in (("a", 11), ("b", 11), ("c", 12)):
        blk = Block(build(scheme, 0.5 * true, seed=seed, **kw), true)
        y, e = blk.run(r, d)
        runs[tag] = (y, e, blk.c.online_model().fir)
    for x, y in zip(runs["a"], runs["b"], strict=True):
        assert np.array_equal(x, y)
    ya, yc = runs["a"][0], runs["c"][0]
    assert not np.array_equal(ya, yc)
    # the drives differ by the noise: two independent unit noises, difference of variance ~2 per actuator
    assert np.all(np.var(ya - yc, axis=0) > 1.5)
    assert not np.array_equal(runs["a"][2], runs["c"][2])


@pytest.mark.parametrize("scheme, kw", SCHEMES, ids=["eriksson", "cleaned"])
def test_with_a_zero_reference_the_drive_is_exactly_the_scaled_counter_noise(scheme, kw):
    """Zero reference: no feedforward (y_F = 0), so each drive is noise_v · auxiliary_noise(seed, k, m)."""
    true = true_path(2)
    n, seed, nv = 600, 7, 0.7
    blk = Block(build(scheme, 0.5 * true, seed=seed, noise_v=nv, **kw), true)
    y, _ = blk.run(np.zeros((n, R)), np.zeros((n, L)))
    expect = np.array([[nv * K.auxiliary_noise(seed, k, m) for m in range(M)] for k in range(n)])
    assert np.array_equal(y, expect)
    assert blk.c.online_status()["noise_v"] == nv


def test_auxiliary_noise_is_standard_normal_and_independent_across_actuators():
    n, seed = 200_000, 5
    x = np.array([[K.auxiliary_noise(seed, k, m) for m in range(3)] for k in range(n)])
    tol = 5.0 / math.sqrt(n)  # five standard errors
    assert np.all(np.abs(x.mean(axis=0)) < tol)
    assert np.all(np.abs(x.var(axis=0) - 1.0) < 5.0 * math.sqrt(2.0 / n))
    # fourth moment of a normal: 3 (standard error sqrt(96 / n))
    assert np.all(np.abs(np.mean(x**4, axis=0) - 3.0) < 5.0 * math.sqrt(96.0 / n))
    # white: lag-1 correlation, and independent across actuators and seeds
    cc = np.corrcoef(x.T)
    assert np.all(np.abs(cc[np.triu_indices(3, 1)]) < tol)
    assert np.all(np.abs([np.corrcoef(x[1:, m], x[:-1, m])[0, 1] for m in range(3)]) < tol)
    other = np.array([K.auxiliary_noise(seed + 1, k, 0) for k in range(n)])
    assert abs(np.corrcoef(x[:, 0], other)[0, 1]) < tol
    # a function of (seed, k, m) alone
    assert K.auxiliary_noise(seed, 1234, 1) == x[1234, 1]


# ---- 6. reset, pause, describe, taps --------------------------------------------------------------------
@pytest.mark.parametrize("scheme, kw", [*SCHEMES, ("cleaned", {})], ids=["eriksson", "cleaned", "cleaned-scheduled"])
def test_reset_restores_the_initial_model_and_status_and_replays_the_same_run(scheme, kw):
    true = true_path(3)
    init = 0.5 * true
    c = build(scheme, init, seed=1, **kw)
    s0 = c.online_status()
    r, d = signals(1000, 1.0)
    blk = Block(c, true)
    y1, e1 = blk.run(r, d)
    m1 = c.online_model().fir
    assert not np.array_equal(m1, init) and c.online_status() != s0
    c.reset()
    assert np.array_equal(c.online_model().fir, init)
    assert c.online_status() == s0
    assert c.online_status() == build(scheme, init, seed=1, **kw).online_status()
    again = Block(c, true)
    y2, e2 = again.run(r, d)
    assert np.array_equal(y2, y1) and np.array_equal(e2, e1)
    assert np.array_equal(c.online_model().fir, m1)


def test_online_model_is_a_copy():
    true = true_path(3)
    c = build("eriksson", 0.5 * true)
    m = c.online_model()
    m.fir[:] = 99.0
    assert np.array_equal(c.online_model().fir, 0.5 * true)


@pytest.mark.parametrize("scheme, kw", SCHEMES, ids=["eriksson", "cleaned"])
def test_pause_holds_the_model_and_adds_no_noise_and_resume_continues(scheme, kw):
    true = true_path(4)
    seed = 3
    c = build(scheme, 0.5 * true, cmu=1e-9, seed=seed, **kw)  # the control drive stays ~0
    r, _ = signals(1500, 0.0)
    d = np.zeros((1500, L))
    blk = Block(c, true)
    y0, _ = blk.run(r[:500], d[:500])
    assert np.std(y0) == pytest.approx(1.0, abs=0.1)  # the unit noise
    held = c.online_model().fir
    c.set_online_active(False)
    st = c.online_status()
    assert st["active"] is False and st["noise_v"] == 0.0 and st["noise_db"] == -math.inf
    assert not c.online_active
    y1, _ = blk.run(r[500:1000], d[500:1000])
    assert np.array_equal(c.online_model().fir, held)
    assert np.max(np.abs(y1)) < 1e-4  # no noise; the control drive with mu = 1e-9 is tiny
    c.set_online_active(True)
    assert c.online_status()["active"] is True
    y2, _ = blk.run(r[1000:], d[1000:])
    assert not np.array_equal(c.online_model().fir, held)
    # the noise resumes where the sample counter is: sample k draws auxiliary_noise(seed, k, m)
    expect = np.array([[K.auxiliary_noise(seed, k, m) for m in range(M)] for k in range(1000, 1500)])
    assert np.allclose(y2, expect, atol=1e-4)


def test_describe_and_the_off_scheme():
    true = true_path(0)
    on = OnlinePath(scheme="cleaned", mu=0.02, seed=4)
    c = make_controller("fxlms", R, M, L, path=ControlPath(fir=true), mu=1e-3, taps=2, online=on)
    assert c.describe()["online"] == dataclasses.asdict(on)
    off = make_controller("fxlms", R, M, L, path=ControlPath(fir=true), mu=1e-3, taps=2)
    assert off.describe()["online"] is None
    assert off.online_model() is None and off.online_status() is None
    assert not off.online_active
    with pytest.raises(ValueError):
        off.set_online_active(True)
    assert not OnlinePath().on and OnlinePath(scheme="eriksson").on


@pytest.mark.parametrize("taps", [0, 8, 16, 24])
def test_online_taps_resize_the_initial_model(taps):
    true = true_path(0)
    c = build("eriksson", true, taps=taps)
    want = resized_fir(true, taps)
    assert np.array_equal(c.online_model().fir, want)
    n = NT if taps == 0 else taps
    assert want.shape == (L, M, n)
    assert np.array_equal(want[:, :, : min(n, NT)], true[:, :, : min(n, NT)])
    assert not np.any(want[:, :, NT:])
    blk = Block(c, true)
    blk.run(*signals(200, 0.0))
    assert c.online_model().fir.shape == (L, M, n)


# ---- 7. validation -----------------------------------------------------------------------------------
BAD = [
    ("noise_v", 0.0),
    ("noise_v", -1.0),
    ("mu", 0.0),
    ("mu", 2.0),
    ("mu_min", -0.1),
    ("mu_min", 0.5),  # above mu = 0.05
    ("cancel_mu", 0.0),
    ("cancel_mu", 2.0),
    ("cancel_taps", 0),
    ("taps", -1),
    ("power_samples", 0),
    ("floor_rise_samples", 0),
    ("noise_floor_db", 50.0),
    ("trigger_db", 0.0),
    ("kappa", -1.0),
    ("min_noise_db", 1.0),
    ("gain_samples", 0),
    ("holdoff_samples", -1),
    ("model_floor_db", 1.0),
    ("identify_samples", 0),
    ("seed", -1),
    ("noise_v", float("nan")),
    ("mu", "0.1"),
]


@pytest.mark.parametrize("field, value", BAD)
def test_bad_online_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=rf"online\.{field}\b"):
        OnlinePath(scheme="cleaned", **{field: value})


def test_bad_scheme_and_misuse():
    with pytest.raises(ValueError, match="bogus"):
        OnlinePath(scheme="bogus")
    true = true_path(0)
    path = ControlPath(fir=true)
    on = OnlinePath(scheme="eriksson")
    with pytest.raises(ValueError, match="lms"):
        make_controller("lms", R, M, L, mu=1e-3, online=on)
    with pytest.raises(ValueError, match="sm-lms1"):  # without a filtered reference it uses no path model
        make_controller("sm-lms1", R, M, L, online=on)
    for name, kw in (("fxlms", {}), ("nlms", dict(filtered=True)), ("sm-lms2", {})):
        with pytest.raises(ValueError, match="path"):
            make_controller(name, R, M, L, online=on, **kw)
    with pytest.raises(ValueError, match="OnlinePath"):
        make_controller("fxlms", R, M, L, path=path, online={"scheme": "eriksson"})
    # "off" is allowed everywhere
    make_controller("lms", R, M, L, mu=1e-3, online=OnlinePath())


# ---- 8. divergence ------------------------------------------------------------------------------------
@pytest.mark.parametrize("scheme, kw", SCHEMES, ids=["eriksson", "cleaned"])
def test_nan_error_stops_the_controller_never_nan_drives(scheme, kw):
    true = true_path(1)
    c = build(scheme, 0.5 * true, **kw)
    assert not c.watchdog.isolate_sensors
    r, d = signals(600, 1.0)
    d[300, 1] = np.nan
    blk = Block(c, true)
    y, _ = blk.run(r, d)
    assert c.diverged
    assert c.divergence.index == 300
    assert c.divergence.reason == K.DIVERGENCE_TEXT[K.DivergenceReason.ERROR_NONFINITE]
    assert np.all(np.isfinite(y))
    assert not np.any(y[301:])  # stopped: zero drive, no noise
    held = c.online_model().fir
    assert np.all(np.isfinite(held))
    # streaming: a NaN error on a fresh controller
    c2 = build(scheme, 0.5 * true, **kw)
    for k in range(50):
        c2.update(np.zeros(L), r[k])
    before = c2.online_model().fir
    out = c2.update(np.array([np.nan, 0.0]), r[50])
    assert c2.diverged and c2.divergence.reason == K.DIVERGENCE_TEXT[K.DivergenceReason.ERROR_NONFINITE]
    assert np.all(out == 0.0)
    assert np.array_equal(c2.online_model().fir, before)
    assert np.all(c2.update(np.zeros(L), r[51]) == 0.0)


def test_runaway_model_stops_the_controller():
    """A model blown up to 1e200 overflows on its first step: reason 8, zero (finite) drives after."""
    true = true_path(1)
    c = build("eriksson", 0.5 * true)
    c.kernel.section("sp")[:] = 1e200
    blk = Block(c, true)
    y, _ = blk.run(*signals(100, 0.0))
    assert c.diverged and c.divergence.reason == K.DIVERGENCE_TEXT[K.DivergenceReason.PATH_MODEL_NONFINITE]
    assert np.all(np.isfinite(y)) and not np.any(y[2:])


# ---- 9. compiled MuJoCo loop = Python loop -------------------------------------------------------------
@pytest.fixture(scope="module")
def gearbox_base():
    from test_compiled_loop import FEATURES, SHORT

    from mslms.testbed.scene import load_scene
    from mslms.testbed.testbed import Testbed

    scene = load_scene(REPO / "scenes" / "gearbox_mesh.toml", [*SHORT, *FEATURES, ("sensing.delay_samples", 2)])
    tb = Testbed(scene)
    tb.identification  # noqa: B018
    return tb


@pytest.mark.parametrize("scheme", ["cleaned", "eriksson"])
def test_compiled_loop_equals_python_loop_with_online_identification(gearbox_base, scheme):
    from test_compiled_loop import FEATURES, SHORT, _assert_same, _runs

    from mslms.testbed.scene import load_scene
    from mslms.testbed.testbed import Testbed

    online = [("controller.online_path", scheme), ("controller.online_taps", 16)]
    over = [*SHORT, *FEATURES, ("sensing.delay_samples", 2), *online]
    tb = Testbed(load_scene(REPO / "scenes" / "gearbox_mesh.toml", over))
    tb._ident = gearbox_base._ident
    py, c_py = _runs(tb, "fxlms", "python")
    co, c_co = _runs(tb, "fxlms", "compiled")
    assert c_py.online.scheme == scheme and c_py.online.taps == 16
    _assert_same(py, co)
    assert np.array_equal(c_py.online_model().fir, c_co.online_model().fir)
    assert c_py.online_status() == c_co.online_status()
    assert np.array_equal(c_py.weights, c_co.weights)
    assert not c_co.diverged
    assert c_co.online_model().fir.shape[2] == 16
    assert not np.array_equal(c_co.online_model().fir, c_co.path.fir)  # it identified
    # the auxiliary noise is in the drive: it differs from the same run without online identification
    plain, _ = _runs(gearbox_base, "fxlms", "compiled")
    assert not np.array_equal(plain[-1].drive, co[-1].drive)


# ---- 10. modelling_error_db ---------------------------------------------------------------------------
def test_modelling_error_db_closed_forms():
    true = true_path(8)
    f = [0.0, 13.0, 50.0, 123.4, 499.0]
    exact = modelling_error_db(true, true, f, FS)
    assert exact.shape == (5, L, M)
    assert np.all(exact < -200.0)
    half = modelling_error_db(0.5 * true, true, f, FS)
    assert half.shape == (5, L, M)
    assert np.allclose(half, 20 * math.log10(0.5), atol=1e-9)  # |S - S/2|² / |S|² = 1/4 at every frequency
    assert modelling_error_db(0.5 * true, true, 50.0, FS).shape == (1, L, M)
    assert np.allclose(modelling_error_db(np.zeros_like(true), true, f, FS), 0.0, atol=1e-9)
    dead = true.copy()
    dead[:, 1] = 0.0  # actuator 1's paths gone: their relative error is undefined, the others' unchanged
    got = modelling_error_db(0.5 * true, dead, f, FS)
    assert np.all(np.isnan(got[:, :, 1])) and np.allclose(got[:, :, 0], 20 * math.log10(0.5), atol=1e-9)


def test_modelling_error_db_against_an_fft_with_zero_padding():
    true = true_path(9)
    model = true[:, :, :8] + 0.1  # shorter: zero-padded to the truth's length
    nfft = 64
    bins = np.arange(0, 33, 4)
    fa = np.fft.rfft(model, n=nfft, axis=2)[:, :, bins]
    fb = np.fft.rfft(true, n=nfft, axis=2)[:, :, bins]
    want = 10 * np.log10(np.abs(fb - fa) ** 2 / np.abs(fb) ** 2).transpose(2, 0, 1)
    got = modelling_error_db(model, true, bins * FS / nfft, FS)
    assert got.shape == (bins.size, L, M)
    assert np.allclose(got, want, atol=1e-8)
    # either argument may be the shorter
    swapped = 10 * np.log10(np.abs(fb - fa) ** 2 / np.abs(fa) ** 2).transpose(2, 0, 1)
    assert np.allclose(modelling_error_db(true, model, bins * FS / nfft, FS), swapped, atol=1e-8)
