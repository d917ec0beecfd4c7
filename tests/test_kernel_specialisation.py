"""The specialised block loops of :func:`mslms.control.kernels.run_block` against the general one.

A SISO pure feedforward (lms, nlms, fxlms, sm-lms1) runs a loop of its own in the block form (the drive,
the error and the watchdog's state in registers, the modes that are off compiled out).  It must give the
bits of the general loop (``run_block_general``, the streaming calls' per-sample code) in every mode, stop
at the same sample for the same reason when the watchdog trips, and leave the same state behind; and the
general loop must still equal the per-sample streaming calls.  Expectations come from those two loops,
never from stored numbers.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import mslms.control as mc
from mslms.control import kernels as K

N = 400


def _signals(n, seed):
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    r = 0.5 * rng.standard_normal(n) + np.sin(2 * np.pi * 0.03 * k)
    d = 0.7 * r - 0.4 * np.r_[0.0, r[:-1]] + 0.05 * rng.standard_normal(n)
    return r[:, None], d[:, None]


#: true paths (1, 1, n): the identity (its own branch), a one-tap gain, and FIRs starting at 1.0 and not
PATHS = {
    "identity": [1.0],
    "gain": [0.5],
    "fir-1": [1.0, 0.3, -0.1],
    "fir": [0.8, 0.3, -0.1, 0.05],
}
#: (controller, its parameters beyond taps / leakage, needs a path model)
RULES = {
    "lms": (dict(mu=0.02), False),
    "nlms": (dict(mu=0.3, delta=1e-3), False),
    "nlms-filtered": (dict(mu=0.3, delta=1e-3, filtered=True), True),
    "sm-lms1": (dict(mu=0.005, alpha=1.5), False),
    "sm-lms1-filtered": (dict(mu=0.005, alpha=1.5, filtered=True), True),
    "fxlms": (dict(mu=0.02), True),
}


def _make(rule, taps, leakage, limit, path, watchdog=None):
    kw, needs_path = RULES[rule]
    name = rule.removesuffix("-filtered")
    model = mc.ControlPath.from_fir(np.array(PATHS["fir"])[None, None, :]) if needs_path else None
    return mc.make_controller(
        name, 1, 1, 1, taps=taps, leakage=leakage, limit=limit, path=model, watchdog=watchdog, **kw
    )


def _block(fn, c, r, d, fir, record_every=1, cuts=None):
    """Run ``fn`` (run_block or run_block_general) over the chunks ``cuts``; everything it produced."""
    n = r.shape[0]
    cuts = [0, n] if cuts is None else cuts
    yh = np.zeros((c.n_act, fir.shape[2]))
    ys, es, ws = [], [], []
    for a, b in itertools.pairwise(cuts):
        k0 = c.n_samples
        first = (-k0) % record_every
        n_rec = 0 if first >= b - a else (b - a - 1 - first) // record_every + 1
        y, e = np.zeros((b - a, 1)), np.zeros((b - a, 1))
        w = np.zeros((n_rec, c.kernel.section("w").size))
        got = fn(c.kernel.ib, c.kernel.fb, r[a:b], d[a:b], fir, yh, y, e, w, record_every, k0)
        assert got == n_rec
        ys.append(y)
        es.append(e)
        ws.append(w)
    return dict(
        y=np.concatenate(ys),
        e=np.concatenate(es),
        w=np.concatenate(ws),
        fb=c.kernel.fb.copy(),
        ib=c.kernel.ib.copy(),
        yh=yh,
    )


def _assert_same_bits(a, b):
    for key in a:
        assert a[key].shape == b[key].shape, key
        assert a[key].tobytes() == b[key].tobytes(), f"{key} differs"


def _both(make, r, d, fir, **kw):
    """The specialised and the general loop on two fresh controllers from ``make``; asserts the bits."""
    fast, slow = make(), make()
    got = _block(K.run_block, fast, r, d, fir, **kw)
    want = _block(K.run_block_general, slow, r, d, fir, **kw)
    _assert_same_bits(got, want)
    assert fast.divergence == slow.divergence
    return fast, got


# ---- every mode: the same bits ----------------------------------------------------------------------------
MODES = list(itertools.product(RULES, (1, 2, 5), (0.0, 0.1), (None, 0.3)))


@pytest.mark.parametrize("path", list(PATHS))
@pytest.mark.parametrize(("rule", "taps", "leakage", "limit"), MODES, ids=["-".join(map(str, m)) for m in MODES])
def test_specialised_loop_equals_general(rule, taps, leakage, limit, path):
    fir = np.array(PATHS[path])[None, None, :]
    r, d = _signals(N, seed=taps)

    def make():
        return _make(rule, taps, leakage, limit, path)

    c = make()
    plain_lms = rule == "lms" and leakage == 0.0 and limit is None
    assert K.block_loop(c.kernel.ib, c.kernel.fb) == (K.LOOP_SISO_LMS if plain_lms else K.LOOP_SISO)
    fast, out = _both(make, r, d, fir, record_every=3, cuts=[0, 1, 2, 57, 250, 251, N])
    assert not fast.diverged, fast.divergence
    assert fast.n_samples == N
    if limit is not None and rule != "nlms":  # the limit is exercised: it saturates on some samples
        assert 0 < np.mean(np.abs(out["y"]) == limit) < 0.9


@pytest.mark.parametrize("rule", list(RULES))
def test_general_loop_equals_streaming(rule):
    """The reference of the tests above is itself the per-sample streaming code."""
    fir = np.array(PATHS["fir"])[None, None, :]
    r, d = _signals(200, seed=3)
    c = _make(rule, 2, 0.05, 0.3, "fir")
    out = _block(K.run_block, c, r, d, fir)
    s = _make(rule, 2, 0.05, 0.3, "fir")
    sim = mc.PathSimulator(mc.ControlPath.from_fir(fir))
    y, e = np.zeros_like(out["y"]), np.zeros_like(out["e"])
    for k in range(r.shape[0]):
        y[k] = s.output(r[k])
        e[k] = sim.step(y[k], d[k])
        s.adapt(e[k])
    assert y.tobytes() == out["y"].tobytes()
    assert e.tobytes() == out["e"].tobytes()
    assert s.kernel.fb.tobytes() == out["fb"].tobytes()


def test_other_controllers_take_the_general_loop():
    path = mc.ControlPath.from_fir(np.array(PATHS["fir"])[None, None, :])
    for c in (
        mc.make_controller("sm-lms2", 1, 1, 1),
        mc.make_controller("mpsmc", 1, 1, 1, path=path, horizon=3),
        mc.make_controller("mpsm-lms", 1, 1, 1, path=path, horizon=3),
        mc.make_controller("lms", 2, 1, 1),
        mc.make_controller("lms", 1, 2, 2),
    ):
        assert K.block_loop(c.kernel.ib, c.kernel.fb) == K.LOOP_GENERAL, c


def test_run_signal_takes_the_specialised_loop_with_its_bits():
    r, d = _signals(N, seed=5)
    c = mc.make_controller("lms", 1, 1, 1, mu=0.02)
    res = mc.run_signal(c, r, d, record_every=7)
    g = mc.make_controller("lms", 1, 1, 1, mu=0.02)
    want = _block(K.run_block_general, g, r, d, np.ones((1, 1, 1)), record_every=7)
    assert res.y.tobytes() == want["y"].tobytes()
    assert res.e.tobytes() == want["e"].tobytes()
    assert res.weights.reshape(-1, 2).tobytes() == want["w"].tobytes()
    assert np.array_equal(res.weight_index, np.arange(0, N, 7))


# ---- divergence on the specialised loop: the same sample, the same reason, the same state ----------------
def _diverging(why, k):
    """(signals, watchdog settings) that trip the watchdog's check ``why`` at sample ``k``."""
    r, d = _signals(N, seed=7)
    wd = {}
    if why == 6:
        r[k] = np.nan
    elif why == 1:
        d[k] = np.inf
    elif why == 5:  # the drive's first excursion over the limit
        wd = dict(drive_limit=0.5)
    elif why == 4:  # a step of 100 in the disturbance (after the watchdog's window): 40 dB over its level
        d[k:] += 100.0
        wd = dict(window=64, fast_coef=0.5)
    elif why == 3:
        wd = dict(weight_limit=0.4)
    elif why == 2:  # zero reference (the weights stay 0) until one huge sample: the update overflows
        r[:k] = 0.0
        r[k] = 1e308
        d[k] = 1e10
        wd = dict(window=N)
    return r, d, wd


@pytest.mark.parametrize("k", [0, 1, 150, N - 1])
@pytest.mark.parametrize("why", [1, 2, 3, 4, 5, 6])
@pytest.mark.parametrize("mode", ["lms", "lms-limited", "sm-lms1-leaky", "fxlms", "nlms"])
def test_divergence_on_the_specialised_loop(mode, why, k):
    rule = mode.split("-")[0] if mode != "sm-lms1-leaky" else "sm-lms1"
    limit = 1.0 if mode == "lms-limited" else None
    leakage = 0.1 if mode.endswith("leaky") else 0.0
    if why == 2 and rule == "nlms":
        pytest.skip("a huge reference sample normalises its own step to 0: no overflow to trip on")
    if why == 4:
        k = max(k, 100)  # after the window: the step is not part of the reference level
    r, d, wd = _diverging(why, k)
    fir = np.array(PATHS["identity" if rule != "fxlms" else "fir"])[None, None, :]

    def make():
        return _make(rule, 2, leakage, limit, "identity", watchdog=mc.Watchdog(**wd))

    fast, out = _both(make, r, d, fir, record_every=5, cuts=[0, 150, 151, N])
    assert fast.diverged
    div = fast.divergence
    assert div.reason == K.DIVERGENCE_TEXT[K.DivergenceReason(why)]
    if why in (1, 2, 4, 6):
        assert div.index == k
    after = div.index + 1
    assert np.all(out["y"][after:] == 0.0)  # stopped: zero drive from then on, the path still runs
    if rule != "fxlms":
        assert np.array_equal(out["e"][after:], d[after:] + 0.0)


# ---- the rules the package declares, not a hand-written list ----------------------------------------------
@pytest.mark.parametrize("rule", [r for r in K.FeedforwardRule if r != K.FeedforwardRule.NONE], ids=lambda r: r.name)
def test_the_siso_loop_takes_only_the_rules_it_knows(rule):
    """A rule the SISO loop does not know would silently run as another there: the loop is taken only for the
    rules of SISO_RULES (its explicit branches; any other runs the general loop, see the test below), and every
    one of those is exercised by this file's RULES against the general loop."""
    from mslms.control.kernels.blocks import _siso_rule
    from mslms.control.kernels.feedforward import SISO_RULES

    assert _siso_rule(int(rule)) == (rule in SISO_RULES)
    if rule in SISO_RULES:
        tested = {mc.CONTROLLERS[name.removesuffix("-filtered")].ff_rule for name in RULES}
        assert rule in tested


@pytest.mark.parametrize("name", sorted(mc.CONTROLLERS))
def test_every_registered_controller_takes_a_loop_that_gives_the_general_bits(name):
    """Every registered controller, SISO: the loop run_block picks is the SISO one exactly when its rule is in
    SISO_RULES and it has no feedback, and it gives the general loop's bits."""
    from mslms.control.kernels.feedforward import SISO_RULES

    cls = mc.CONTROLLERS[name]
    path = mc.ControlPath.from_fir(np.array(PATHS["fir"])[None, None, :])
    kw = {"horizon": 3} if "horizon" in {f.name for f in __import__("dataclasses").fields(cls.Params)} else {}

    def make():
        return mc.make_controller(name, 1, 1, 1, path=path, **kw)

    c = make()
    siso = cls.ff_rule in SISO_RULES and cls.fb_law == K.FeedbackLaw.NONE
    assert (K.block_loop(c.kernel.ib, c.kernel.fb) != K.LOOP_GENERAL) == siso
    r, d = _signals(120, seed=5)
    _both(make, r, d, np.array(PATHS["fir"])[None, None, :], cuts=[0, 40, 120])
