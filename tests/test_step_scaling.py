"""The feedforward step tied to the online model's gain (mslms/control/step_scaling.py, online_normalise_step).

Oracles: a sinusoid's frequency from its history is exact; a model scaled by c asks for steps scaled by
1 / c^2 at every sinusoidal reference (clipped to the limit); in the kernel, a reference's step scale q is
the step mu q (a uniform scale equals the scaled mu bit for bit; q = 0 freezes that reference's weights).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mslms.control import ControlPath, make_controller
from mslms.control.kernels import layout
from mslms.control.online import OnlinePath
from mslms.control.step_scaling import STEP_LIMIT_DB, path_gain, reference_frequency, step_scales
from mslms.testbed.scene import SceneError, load_scene

REPO = Path(__file__).resolve().parents[1]
RNG = np.random.default_rng(11)
L, M, LS = 3, 2, 24
FIR = RNG.normal(0.0, 0.1, (L, M, LS)) * np.exp(-np.arange(LS) / 6.0)


def _sines(omegas, n=64, phase=0.3):
    k = np.arange(n)
    return np.array([np.sin(w * k + phase + i) for i, w in enumerate(omegas)])


@pytest.mark.parametrize("omega", [0.05, 0.6, 1.7, 3.0])
def test_a_sinusoid_gives_its_frequency(omega):
    assert reference_frequency(3.0 * np.sin(omega * np.arange(40) + 1.1)) == pytest.approx(omega, abs=1e-9)


def test_what_is_not_one_sinusoid_gives_none():
    assert reference_frequency(np.zeros(50)) is None
    assert reference_frequency(RNG.normal(size=200)) is None
    assert reference_frequency(np.sin(0.3 * np.arange(80)) + np.sin(1.1 * np.arange(80))) is None


@pytest.mark.parametrize("c", [0.5, 1.0, 1.8])
def test_a_scaled_model_asks_for_the_inverse_squared_step(c):
    omegas = [0.2, 0.2, 0.9, 0.9]
    scales, got = step_scales(c * FIR, FIR, _sines(omegas))
    assert np.allclose(got, omegas, atol=1e-9)
    assert np.allclose(scales, 1.0 / c**2, rtol=1e-9)


def test_the_scale_follows_each_reference_and_stays_within_its_limit():
    model = FIR.copy()
    omegas = [0.3, 1.2]
    big = 10.0 ** (2 * STEP_LIMIT_DB / 20)  # the model's gain up twice the limit: the step down to the limit only
    scales, _ = step_scales(big * model, model, _sines(omegas))
    assert np.allclose(scales, 10.0 ** (-STEP_LIMIT_DB / 10))
    hist = np.vstack([_sines([0.3]), RNG.normal(size=(1, 64))])  # the second is broadband: left at 1
    scales, got = step_scales(2.0 * model, model, hist)
    assert scales[1] == 1.0 and math.isnan(got[1])
    g, g0 = path_gain(2.0 * model, 0.3), path_gain(model, 0.3)
    assert scales[0] == pytest.approx((g0 / g) ** 2)


def _fxlms(mu, **kw):
    return make_controller("fxlms", 2, M, L, path=ControlPath(fir=FIR), taps=2, mu=mu, **kw)


def _run(ctrl, n=400):
    k = np.arange(n)
    r = np.stack([np.sin(0.4 * k), np.cos(0.4 * k)], axis=1)
    d = np.stack([np.sin(0.4 * k + p) for p in (0.1, 0.7, 1.9)], axis=1)
    e = d.copy()
    for t in range(n):  # a static plant through the true FIR's gain at 0.4 rad/sample: enough to adapt on
        y = ctrl.update(e[t - 1] if t else np.zeros(L), r[t])
        e[t] = d[t] + FIR[:, :, 0] @ y
    return np.asarray(ctrl.weights).copy()


def test_a_uniform_step_scale_is_the_scaled_step_bit_for_bit():
    a = _fxlms(0.02)
    a.kernel.write({"qs": np.full(2, 2.0)})
    b = _fxlms(0.04)
    assert np.array_equal(_run(a), _run(b))


def test_a_zero_step_scale_freezes_that_reference():
    a = _fxlms(0.02)
    a.kernel.write({"qs": np.array([1.0, 0.0])})
    w = _run(a)
    assert np.all(w[:, 1, :] == 0.0) and np.any(w[:, 0, :] != 0.0)


def test_the_controller_rescales_at_each_refit_only():
    on = OnlinePath(scheme="cleaned", refit=True, normalise_step=True, identify_samples=200, seed=1)
    ctrl = _fxlms(0.01, online=on)
    k = ctrl.kernel
    hist = k.view("rbuf")
    hist[:] = _sines([0.4, 0.4], n=hist.shape[1])
    assert ctrl.normalise_steps() is None  # no refit yet
    k.view("sp")[:] = 0.5 * FIR  # the refit found half the gain: four times the step
    k.section("os")[layout.O_NREFIT] = 1.0
    assert np.allclose(ctrl.normalise_steps(), 4.0) and np.allclose(ctrl.reference_step_scales, 4.0)
    assert ctrl.normalise_steps() is None  # once per refit
    ctrl.reset()
    assert np.all(ctrl.reference_step_scales == 1.0)


def test_normalising_needs_the_refit_and_a_filtered_feedforward():
    with pytest.raises(ValueError, match="normalise_step must be false without refit"):
        OnlinePath(scheme="cleaned", normalise_step=True)
    with pytest.raises(SceneError, match="online_normalise_step"):
        load_scene(REPO / "scenes" / "gearbox_mesh.toml", [("controller.online_normalise_step", True)])
