"""The filtered reference from the path model's complex gain (``reference_filter = "phasor"``).

Oracles:

* a steady tone through an FIR is the tone scaled and shifted by the FIR's complex gain: once the model's
  length of history is in, the phasor form equals ``numpy.convolve`` of the reference with the model;
* a sweeping tone: the FIR's output holds the tone's past phases, the phasor form applies the present
  frequency.  For a linear chirp theta(k) = w0 k + a k^2 / 2 the phase of tap i differs by a i (i - 1) / 2,
  so per path the two differ by at most sum_i |g_i| a i (i - 1) / 2 (|sin x - sin y| <= |x - y|), plus the
  first-order expansion between refreshes, (PHASOR_SPAN)^2 / 2 sum_i |g_i|;
* FxLMS converges to the same weights with either form (the same fixed point, the same error);
* the streaming and the block forms give the same bits; the options are checked.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mslms.control import kernels as K
from mslms.control import make_controller
from mslms.control.online import OnlinePath
from mslms.control.paths import ControlPath
from mslms.control.simulate import PathSimulator, run_signal
from mslms.testbed.scene import SceneError, load_scene

REPO = Path(__file__).resolve().parents[1]
L, M, LS = 2, 3, 24


def model(seed=1, taps=LS):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((L, M, taps)) * np.exp(-np.arange(taps) / 8.0)


def pairs(theta, amplitudes):
    """Sine/cosine reference pairs (n, 2P) of the phases ``theta`` (n, P)."""
    cols = []
    for p, a in enumerate(amplitudes):
        cols += [a * np.sin(theta[:, p]), a * np.cos(theta[:, p])]
    return np.stack(cols, axis=1)


def streamed_filtered_reference(fir, r, form):
    """x'(k) (n, L, M, R) of FxLMS (mu tiny: the weights stay ~0) over reference rows ``r``."""
    c = make_controller("fxlms", r.shape[1], M, L, path=ControlPath(fir=fir), mu=1e-12, reference_filter=form)
    y = np.zeros(M)
    out = np.empty((r.shape[0], L, M, r.shape[1]))
    for k in range(r.shape[0]):
        c.update(np.zeros(L), r[k], out=y)
        out[k] = c.filtered_reference()
    return out


def convolved(fir, r):
    n = r.shape[0]
    out = np.empty((n, L, M, r.shape[1]))
    for l in range(L):
        for m in range(M):
            for q in range(r.shape[1]):
                out[:, l, m, q] = np.convolve(r[:, q], fir[l, m])[:n]
    return out


def test_phasor_equals_the_fir_for_steady_tones():
    fir = model()
    k = np.arange(300.0)
    r = pairs(np.stack([0.31 * k + 0.4, 1.17 * k - 1.0], axis=1), (0.7, 1.3))
    want = convolved(fir, r)
    got = streamed_filtered_reference(fir, r, "phasor")
    scale = np.abs(fir).sum(axis=2).max() * 1.3
    assert np.max(np.abs(got[LS:] - want[LS:])) < 1e-12 * scale
    # the FIR form is the convolution from the first sample on (its history starts at zero)
    assert np.max(np.abs(streamed_filtered_reference(fir, r, "fir") - want)) < 1e-12 * scale


def test_phasor_follows_a_sweeping_tone_within_its_bound():
    """A chirp from 0.3 to 0.9 rad/sample over 3000 samples: the gains are refreshed many times (without
    refreshing, the first-order expansion 0.6 rad/sample away would be off by ~(24 x 0.6)^2 / 2)."""
    fir = model(2)
    n, w0, w1 = 3000, 0.3, 0.9
    a = (w1 - w0) / n
    k = np.arange(float(n))
    r = pairs((w0 * k + 0.5 * a * k**2)[:, None], (1.0,))
    err = np.abs(streamed_filtered_reference(fir, r, "phasor") - convolved(fir, r))[LS:]
    i = np.arange(LS)
    bound = (np.abs(fir) * (0.5 * a * i * (i - 1))).sum(axis=2) + 0.5 * K.PHASOR_SPAN**2 * np.abs(fir).sum(axis=2)
    assert np.all(err <= bound[None, :, :, None] + 1e-12)
    assert err.max() > 1e-3 * bound.max()  # the bound is not vacuous: the sweep does show


def test_fxlms_converges_to_the_same_weights_with_either_form():
    fir = model(3)
    n = 20000
    k = np.arange(float(n))
    r = pairs(np.stack([0.4 * k, 0.9 * k], axis=1), (1.0, 1.0))
    rng = np.random.default_rng(4)
    d = np.zeros((n, L))
    for l in range(L):  # the tones at the sensors, some amplitude and phase each
        for p, w in enumerate((0.4, 0.9)):
            d[:, l] += rng.uniform(0.5, 1.5) * np.sin(w * k + rng.uniform(0, 2 * np.pi)) * (p + 1)
    runs, weights = {}, {}
    for form in ("fir", "phasor"):  # two actuators, two sensors: one solution
        c = make_controller("fxlms", 4, 2, L, path=ControlPath(fir=fir[:, :2]), mu=0.005, taps=1, reference_filter=form)
        runs[form] = run_signal(c, r, d, PathSimulator(ControlPath(fir=fir[:, :2])))
        weights[form] = c.weights
    assert np.max(np.abs(weights["phasor"] - weights["fir"])) < 1e-9 * np.max(np.abs(weights["fir"]))
    for form, res in runs.items():
        assert not res.diverged, form
        assert np.sqrt(np.mean(res.e[-500:] ** 2)) < 1e-9 * np.sqrt(np.mean(d**2)), form


def test_block_form_equals_streaming_bit_for_bit():
    fir = model(5)
    n = 700
    k = np.arange(float(n))
    r = pairs(np.stack([(0.5 + 1e-4 * np.sin(k / 50.0)) * k, 1.3 * k], axis=1), (1.0, 0.5))
    d = np.sin(0.5 * k)[:, None] * np.array([[1.0, -0.5]])
    out = {}
    for how in ("stream", "block"):
        c = make_controller("fxlms", 4, M, L, path=ControlPath(fir=fir), mu=0.003, taps=3, reference_filter="phasor")
        sim = PathSimulator(ControlPath(fir=fir))
        if how == "block":
            e = run_signal(c, r, d, sim).e
        else:
            e = np.empty((n, L))
            y = np.zeros(M)
            for t in range(n):
                y = c.output(r[t])
                err = sim.step(y, d[t])
                c.adapt(err)
                e[t] = err
        out[how] = (e, c.weights)
    assert np.array_equal(out["stream"][0], out["block"][0])
    assert np.array_equal(out["stream"][1], out["block"][1])


def test_reset_recomputes_the_gains():
    """After reset() the first sample computes the gains again from the model (a stale frequency would not be
    refreshed at once): the same bits as a fresh controller."""
    fir = model(6)
    k = np.arange(200.0)
    r1 = pairs(np.stack([0.2 * k, 0.7 * k], axis=1), (1.0, 1.0))
    r2 = pairs(np.stack([0.2003 * k, 0.7002 * k], axis=1), (1.0, 1.0))
    c = make_controller("fxlms", 4, M, L, path=ControlPath(fir=fir), mu=0.001, reference_filter="phasor")
    run_signal(c, r1, np.zeros((200, L)), PathSimulator(ControlPath(fir=fir)))
    c.reset()
    a = run_signal(c, r2, np.ones((200, L)), PathSimulator(ControlPath(fir=fir))).e
    fresh = make_controller("fxlms", 4, M, L, path=ControlPath(fir=fir), mu=0.001, reference_filter="phasor")
    b = run_signal(fresh, r2, np.ones((200, L)), PathSimulator(ControlPath(fir=fir))).e
    assert np.array_equal(a, b)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(name="lms", n_refs=4), "needs a filtered reference"),
        (dict(name="fxlms", n_refs=3), r"sine/cosine pairs \(an even number\), got 3"),
        (dict(name="fxlms", n_refs=4, online=OnlinePath(scheme="eriksson")), "needs a fixed path model"),
    ],
)
def test_phasor_options_are_checked(kw, match):
    name, R = kw.pop("name"), kw.pop("n_refs")
    path = ControlPath(fir=model()) if name != "lms" else None
    n = (M, L) if name != "lms" else (2, 2)
    with pytest.raises(ValueError, match=match):
        make_controller(name, R, *n, path=path, reference_filter="phasor", **kw)
    with pytest.raises(ValueError, match="reference_filter must be one of 'fir', 'phasor', got 'dft'"):
        make_controller("fxlms", 4, M, L, path=ControlPath(fir=model()), reference_filter="dft")


def test_scene_checks_the_phasor_option():
    mesh = REPO / "scenes" / "gearbox_mesh.toml"
    with pytest.raises(SceneError, match=r"controller.reference_filter = 'phasor' needs reference.quadrature = true"):
        load_scene(mesh, [("controller.reference_filter", "phasor"), ("reference.quadrature", False)])
    with pytest.raises(SceneError, match=r"controller.reference_filter = 'fft' is invalid; must be 'fir' or 'phasor'"):
        load_scene(mesh, [("controller.reference_filter", "fft")])
    with pytest.raises(SceneError, match=r"reference_filter = 'phasor' is invalid; must be 'fir' with online"):
        load_scene(REPO / "scenes" / "gearbox_plant_change.toml", [("controller.reference_filter", "phasor")])
