"""Validation of the controller library: every bad input is a ValueError that names the parameter and
the value; bad samples in the middle of a run are reported as a divergence, never as NaN."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import mslms.control as mc

IDENTITY = mc.ControlPath.identity(1)
ARX1 = mc.ARXModel(a=np.array([-1.2, 0.5]).reshape(2, 1, 1), b=np.array([0.0, 1.0, 0.4]).reshape(3, 1, 1))

# what each algorithm needs besides its parameters to be constructible
NEEDS = {
    "lms": {},
    "nlms": {},
    "fxlms": {"path": IDENTITY},
    "sm-lms1": {},
    "sm-lms2": {},
    "mpsmc": {"model": ARX1},
    "mpsm-lms": {"model": ARX1},
}
FF = ["lms", "nlms", "fxlms", "sm-lms1", "sm-lms2", "mpsm-lms"]
ALPHA = ["sm-lms1", "sm-lms2", "mpsmc", "mpsm-lms"]
MPC = ["mpsmc", "mpsm-lms"]


def raises_naming(fn, name: str, value: str | None):
    """fn() raises ValueError whose message names ``name`` (as a word) and shows ``value``."""
    with pytest.raises(ValueError) as info:
        fn()
    msg = str(info.value)
    assert re.search(rf"(?<![\w.]){re.escape(name)}(?!\w)", msg), f"{name!r} not named in: {msg}"
    if value is not None:
        assert value in msg, f"value {value!r} not shown in: {msg}"
    return msg


def make(name, n_refs=1, n_act=1, n_err=1, **kw):
    return mc.make_controller(name, n_refs, n_act, n_err, **{**NEEDS[name], **kw})


def test_every_algorithm_constructs_with_defaults():
    assert set(mc.controller_names()) >= set(NEEDS)
    for name in NEEDS:
        make(name)


# ---- parameter ranges -----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", FF)
@pytest.mark.parametrize("mu", [0.0, -0.5])
def test_mu_not_positive(name, mu):
    raises_naming(lambda: make(name, mu=mu), "mu", f"{mu:g}")


@pytest.mark.parametrize("mu", [2.0, 3.5])
def test_nlms_mu_at_or_over_two(mu):
    raises_naming(lambda: make("nlms", mu=mu), "mu", f"{mu:g}")
    make("nlms", mu=1.99)


@pytest.mark.parametrize("name", FF)
@pytest.mark.parametrize("taps", [0, -3, 2.5])
def test_taps_under_one_or_not_integer(name, taps):
    raises_naming(lambda: make(name, taps=taps), "taps", f"{taps:g}")


@pytest.mark.parametrize("name", MPC)
@pytest.mark.parametrize("horizon", [0, -1])
def test_horizon_under_one(name, horizon):
    raises_naming(lambda: make(name, horizon=horizon), "horizon", str(horizon))


@pytest.mark.parametrize("name", MPC)
def test_lam_negative(name):
    raises_naming(lambda: make(name, lam=-0.25), "lam", "-0.25")


@pytest.mark.parametrize("epsilon", [0.0, -1.0])
def test_epsilon_not_positive(epsilon):
    raises_naming(lambda: make("sm-lms2", epsilon=epsilon), "epsilon", f"{epsilon:g}")


def test_gain_negative():
    raises_naming(lambda: make("sm-lms2", gain=-0.5), "gain", "-0.5")
    make("sm-lms2", gain=0.0)  # zero feedback is allowed: plain LMS


@pytest.mark.parametrize("name", ALPHA)
@pytest.mark.parametrize("alpha", [0.0, -2.0])
def test_alpha_not_positive(name, alpha):
    raises_naming(lambda: make(name, alpha=alpha), "alpha", f"{alpha:g}")


@pytest.mark.parametrize("name", FF)
def test_leakage_negative(name):
    raises_naming(lambda: make(name, leakage=-0.1), "leakage", "-0.1")


@pytest.mark.parametrize("name", ["lms", "fxlms", "sm-lms1", "mpsm-lms"])
def test_mu_times_leakage_at_least_one(name):
    msg = raises_naming(lambda: make(name, mu=0.5, leakage=2.0), "leakage", "2")
    assert re.search(r"\bmu\b", msg) and "0.5" in msg
    make(name, mu=0.5, leakage=1.99)


def test_nlms_delta_not_positive():
    raises_naming(lambda: make("nlms", delta=0.0), "delta", "0")


@pytest.mark.parametrize("name", list(NEEDS))
def test_unknown_parameter(name):
    msg = raises_naming(lambda: make(name, step_size=0.1), "step_size", None)
    assert name in msg


@pytest.mark.parametrize("param", ["mu", "leakage", "alpha", "gain", "epsilon"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_parameter(param, bad):
    raises_naming(lambda: make("sm-lms2", **{param: bad}), param, str(bad))


@pytest.mark.parametrize("value", ["0.1", None, [0.1]])
def test_non_numeric_parameter(value):
    raises_naming(lambda: make("lms", mu=value), "mu", repr(value))


def test_bool_parameter_must_be_bool():
    raises_naming(lambda: make("nlms", filtered=1), "filtered", "1")


# ---- channels and paths -----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["lms", "nlms", "sm-lms1", "sm-lms2"])
def test_unfiltered_needs_as_many_actuators_as_sensors(name):
    msg = raises_naming(lambda: make(name, 1, 2, 3), "n_act", "2")
    assert "n_err" in msg and "3" in msg


def test_fxlms_without_path():
    raises_naming(lambda: mc.make_controller("fxlms"), "path", None)


@pytest.mark.parametrize("name", ["nlms", "sm-lms1", "sm-lms2", "mpsm-lms"])
def test_filtered_without_path(name):
    kw = {"model": ARX1} if name == "mpsm-lms" else {}
    raises_naming(lambda: mc.make_controller(name, filtered=True, **kw), "path", None)


@pytest.mark.parametrize("name", ["fxlms", "nlms", "sm-lms2"])
def test_path_shape_mismatch(name):
    path = mc.ControlPath(fir=np.ones((3, 2, 4)))
    kw = {"filtered": True} if name == "nlms" else {}
    msg = raises_naming(lambda: mc.make_controller(name, 1, 2, 2, path=path, **kw), "path", "L=3")
    assert "L=2" in msg


def test_model_shape_mismatch():
    model = mc.ARXModel(a=np.zeros((1, 2, 2)), b=np.ones((2, 2, 1)))
    msg = raises_naming(lambda: mc.make_controller("mpsmc", 1, 2, 2, model=model), "model", "M=1")
    assert "M=2" in msg


def test_path_and_model_types():
    raises_naming(lambda: mc.make_controller("fxlms", path=np.ones(3)), "path", "ndarray")
    raises_naming(lambda: mc.make_controller("mpsmc", model=IDENTITY), "model", "ControlPath")


def test_mpsmc_without_any_model():
    raises_naming(lambda: mc.make_controller("mpsmc"), "model", None)


@pytest.mark.parametrize("n", [0, -1])
def test_channel_counts(n):
    raises_naming(lambda: mc.make_controller("lms", n, 1, 1), "n_refs", str(n))
    raises_naming(lambda: mc.make_controller("lms", 1, n, n), "n_act", str(n))


def test_non_finite_path_and_model():
    raises_naming(lambda: mc.ControlPath(fir=np.array([1.0, np.nan])), "fir", "nan")
    raises_naming(lambda: mc.ControlPath(fir=np.ones((2, 2))), "fir", "(2, 2)")
    raises_naming(lambda: mc.ARXModel(a=np.full((1, 1, 1), np.inf), b=np.ones((1, 1, 1))), "arx.a", "inf")
    raises_naming(lambda: mc.ControlPath.from_tf([1.0], [0.0, 1.0]), "den[0]", None)


# ---- limits and watchdog ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "limit, shown",
    [
        ((1.0, -1.0), "(1, -1)"),
        ((0.5, 0.5), "(0.5, 0.5)"),
        (0.0, "0"),
        (-2.0, "-2"),
        (math.nan, "nan"),
        ((0.0, math.inf), "inf"),
    ],
)
def test_bad_limits(limit, shown):
    raises_naming(lambda: mc.make_controller("lms", limit=limit), "limit", shown)


def test_numpy_scalar_limit_is_a_scalar():
    """A 0-d array (what numpy reductions and some config loaders hand over) is a symmetric limit too."""
    for lim in (np.float64(0.5), np.array(0.5)):
        c = mc.make_controller("lms", limit=lim)
        assert c.limits == (-0.5, 0.5)


def test_asymmetric_limit_is_honoured():
    c = mc.make_controller("mpsmc", model=ARX1, limit=(-0.1, 0.3))
    rng = np.random.default_rng(0)
    res = mc.run_signal(c, np.zeros(400), rng.standard_normal(400), path=mc.ControlPath(fir=ARX1.impulse(30)))
    assert res.y.min() >= -0.1 and res.y.max() <= 0.3
    assert np.any(res.y == -0.1) and np.any(res.y == 0.3)


@pytest.mark.parametrize(
    "field, bad",
    [
        ("weight_limit", 0.0),
        ("growth_db", -3.0),
        ("window", 0),
        ("fast_coef", 1.5),
        ("fast_coef", 0.0),
        ("drive_limit", math.nan),
    ],
)
def test_bad_watchdog(field, bad):
    raises_naming(lambda: mc.Watchdog(**{field: bad}), f"watchdog.{field}", f"{bad:g}")


# ---- run_signal shapes ------------------------------------------------------------------------------------
def test_run_signal_shape_mismatches():
    c = mc.make_controller("lms", 2, 2, 2)
    raises_naming(lambda: mc.run_signal(c, np.zeros((10, 3)), np.zeros((10, 2))), "reference", "(10, 3)")
    raises_naming(lambda: mc.run_signal(c, np.zeros((10, 2)), np.zeros((9, 2))), "disturbance", "(9, 2)")
    raises_naming(lambda: mc.run_signal(c, np.zeros((10, 2)), np.zeros((10, 1))), "disturbance", "(10, 1)")
    raises_naming(
        lambda: mc.run_signal(c, np.zeros((10, 2)), np.zeros((10, 2)), path=mc.ControlPath(fir=np.ones((3, 2, 2)))),
        "path",
        "L=3",
    )
    raises_naming(lambda: mc.run_signal(c, np.zeros((4, 2)), np.zeros((4, 2)), record_every=0), "record_every", "0")
    assert c.n_samples == 0, "a rejected call must not touch the controller"


def test_run_signal_rejects_non_finite_arrays():
    c = mc.make_controller("lms")
    raises_naming(lambda: mc.run_signal(c, np.r_[0.0, np.nan, 0.0], np.zeros(3)), "reference", "nan")
    raises_naming(lambda: mc.run_signal(c, np.zeros(3), np.r_[0.0, 0.0, np.inf]), "disturbance", "inf")


def test_streaming_sample_shapes():
    c = mc.make_controller("lms", 2, 1, 1)
    raises_naming(lambda: c.output([1.0]), "r", "(1,)")
    raises_naming(lambda: c.adapt([1.0, 2.0]), "e", "(2,)")


# ---- non-finite samples mid-run: a divergence, not an exception, not NaN --------------------------------
@pytest.mark.parametrize("name", list(NEEDS))
@pytest.mark.parametrize("where", ["reference", "error", "fused-error"])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_sample_mid_run_is_divergence(name, where, bad):
    c = make(name)
    rng = np.random.default_rng(1)
    n_bad = 37
    ys = []
    e = np.zeros(1)
    for k in range(80):
        r = np.array([rng.standard_normal()])
        if k == n_bad and where == "reference":
            r[0] = bad
        if where == "fused-error" and k > 0:
            if k == n_bad + 1:
                e = np.array([bad])
            y = c.update(e, r)
        else:
            y = c.output(r)
        ys.append(y)
        e = 0.1 * r + 0.5 * y
        if k == n_bad and where == "error":
            e = np.array([bad])
        if where != "fused-error":
            c.adapt(e)
    ys = np.array(ys)
    assert np.all(np.isfinite(ys))
    assert c.diverged
    div = c.divergence
    assert div.index == n_bad
    reason = "reference" if where == "reference" else "error"
    assert reason in div.reason and "non-finite" in div.reason
    assert np.all(ys[n_bad + 1 :] == 0.0)
    assert np.all(np.isfinite(c.weights))
    c.reset()
    assert not c.diverged and c.divergence is None


# ---- import hygiene ---------------------------------------------------------------------------------------
