"""The disturbance predictor of MPSMC / MPSM-LMS (``predictor = "ar"``, beyond the paper) against oracles.

- the compiled horizon recursion with the exact characteristic polynomial of a sum of sinusoids predicts
  that sum to numerical precision over the whole horizon (closed form);
- the NLMS-adapted AR predictor learns such a sum from its samples alone and then predicts it as well;
- a constant disturbance gives the hold's (eq. 26) drive;
- the predictive law of the compiled controller equals the plain per-sample reference loop (in
  ``test_control_oracles``: the ``*-ar-*`` cases, block == streaming bit for bit, chunked == one-shot);
- bad predictor parameters are refused with one line naming the parameter and what is valid.
"""

import numpy as np
import pytest

import mslms.control as mc
from mslms.control import kernels as K
from mslms.signals.plants import first_order_lag_delay

FS = 10000.0
LINES_HZ = (870.0, 930.0, 1860.0)


def _lines(n, phases, amps, t0=0):
    t = (t0 + np.arange(n)) / FS
    return sum(a * np.sin(2 * np.pi * f * t + p) for f, a, p in zip(LINES_HZ, amps, phases, strict=True))


def _characteristic(freqs_hz):
    """Coefficients c of x_k = sum_i c_i x_{k-1-i}, satisfied by any sum of sinusoids at ``freqs_hz``."""
    poly = np.array([1.0])
    for f in freqs_hz:
        poly = np.convolve(poly, [1.0, -2.0 * np.cos(2 * np.pi * f / FS), 1.0])
    return -poly[1:]


def _feed(kind, pc, x, horizon, mu=0.0):
    """Feed the samples of ``x`` (n, L) one by one; returns the horizon predictions after the last one."""
    L, p = pc.shape
    px = np.zeros((L, horizon + p))
    for k in range(x.shape[0]):
        K.predict_horizon(kind, pc, px, np.ascontiguousarray(x[k]), mu, 1e-12)
    return px[:, horizon - 1 :: -1] if horizon > 0 else px[:, :0]  # (L, N): d_{k+1} .. d_{k+N}


def test_fixed_recursion_predicts_a_sum_of_sinusoids_exactly():
    N, n = 25, 40
    x = np.stack([_lines(n + N, (0.3, 1.1, -0.4), (1.0, 0.5, 0.2)), _lines(n + N, (2.0, 0.1, 0.9), (0.1, 2.0, 1.0))], 1)
    pc = np.tile(_characteristic(LINES_HZ), (2, 1))
    pred = _feed(K.PRED_FIXED, pc, x[:n], N)
    np.testing.assert_allclose(pred.T, x[n:], rtol=0, atol=1e-9 * np.abs(x).max())


def test_adapted_ar_predictor_learns_the_lines_from_the_samples(monkeypatch):
    # well-separated lines: NLMS converges geometrically (lines a few tens of Hz apart, like mesh sidebands at
    # 10 kHz, converge orders of magnitude slower: an eigenvalue-spread limit of NLMS, see docs/testbed.md)
    monkeypatch.setattr(__import__(__name__), "LINES_HZ", (500.0, 1200.0, 2100.0))
    N, n, p = 20, 6000, 12
    x = _lines(n + N, (0.3, 1.1, -0.4), (1.0, 0.5, 0.2))[:, None]
    pc = np.zeros((1, p))
    pc[0, 0] = 1.0
    pred = _feed(K.PRED_AR, pc, x[:n], N, mu=0.5)
    err = np.abs(pred[0] - x[n:, 0]).max()
    assert err < 1e-9 * np.abs(x).max(), err
    # a hold (the starting point) is wrong by about the lines themselves over such a horizon
    assert np.abs(x[n - 1, 0] - x[n:, 0]).max() > 0.5


def test_ar_predictor_left_alone_by_a_constant_is_the_hold():
    pc = np.zeros((3, 5))
    pc[:, 0] = 1.0
    x = np.tile([0.7, -2.0, 1e-3], (50, 1))
    pred = _feed(K.PRED_AR, pc, x, 12, mu=0.9)
    np.testing.assert_array_equal(pc[:, 0], 1.0)
    np.testing.assert_array_equal(pc[:, 1:], 0.0)
    np.testing.assert_array_equal(pred, np.repeat(x[-1][:, None], 12, axis=1))


@pytest.mark.parametrize("name", ["mpsmc", "mpsm-lms"])
def test_constant_disturbance_gives_the_holds_drive(name):
    # an FIR model (no AR part): the lumped disturbance of eq. 27 is then the sensor's disturbance itself,
    # constant from the first sample on (an AR part would filter the step into a short transient)
    b = np.array([0.0, 0.6, 0.3, -0.1])
    path = mc.ControlPath.from_tf(b, [1.0])
    n = 400
    d = np.full(n, 0.8)
    r = np.zeros(n)  # a feedforward drive would enter the lumped disturbance and make it vary
    kw = dict(path=path, model=mc.ARXModel.from_tf(b, [1.0]), alpha=2.0, horizon=8, lam=0.1)
    if name == "mpsm-lms":
        kw |= dict(taps=2, mu=0.01)
    hold = mc.run_signal(mc.make_controller(name, **kw), r, d, path=path)
    ar = mc.run_signal(
        mc.make_controller(name, predictor="ar", predictor_order=6, predictor_mu=0.5, **kw), r, d, path=path
    )
    assert not hold.diverged and not ar.diverged
    np.testing.assert_allclose(ar.y, hold.y, rtol=1e-10, atol=1e-12 * np.abs(hold.y).max())


def test_prediction_gains_sum_to_the_hold_gains():
    b, a = first_order_lag_delay(5000.0, 1, 20000.0)
    model = mc.ARXModel.from_tf(b, a)
    d = mc.design_mpsmc(model, 2.0, 7, 0.05)
    np.testing.assert_allclose(d.Kp.sum(axis=1), d.Kd[:, :1], rtol=1e-12, atol=1e-15)


def test_predictor_beats_the_hold_on_lines_behind_a_delay():
    """The paper's tone case behind one sample of delay and an amplifier: the held estimate is stale."""
    b, a = first_order_lag_delay(5000.0, 1, 20000.0)
    path = mc.ControlPath.from_tf(b, a)
    n = 8000
    t = np.arange(n) / 20000.0
    d = np.sin(2 * np.pi * 850 * t) + np.sin(2 * np.pi * 1000 * t) + np.sin(2 * np.pi * 1150 * t)

    def rms_db(**kw):
        res = mc.run_signal(
            mc.make_controller("mpsmc", path=path, alpha=2.0, horizon=10, lam=0.03, **kw), np.zeros(n), d, path=path
        )
        assert not res.diverged
        h = n // 2
        return 20 * np.log10(np.std(res.e[h:, 0]) / np.std(d[h:]))

    hold, ar = rms_db(), rms_db(predictor="ar", predictor_order=12, predictor_mu=0.3)
    assert hold > -10.0  # the hold takes a few dB off (see docs/paper-reproduction.md)
    assert ar < hold - 20.0


@pytest.mark.parametrize(
    "kw, words",
    [
        (dict(predictor="kalman"), ["predictor", "'hold'", "'ar'", "kalman"]),
        (dict(predictor=3), ["predictor", "3"]),
        (dict(predictor="ar", predictor_order=0), ["predictor_order", "0"]),
        (dict(predictor="ar", predictor_mu=0.0), ["predictor_mu", "0"]),
        (dict(predictor="ar", predictor_mu=2.0), ["predictor_mu", "2"]),
        (dict(input_leak=1.0), ["input_leak", "1"]),
        (dict(input_leak=-0.1), ["input_leak", "-0.1"]),
    ],
)
def test_bad_predictor_parameters_are_refused(kw, words):
    path = mc.ControlPath.from_tf([0.0, 1.0], [1.0])
    with pytest.raises(ValueError) as exc:
        mc.make_controller("mpsmc", path=path, **kw)
    msg = str(exc.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg


def test_input_leak_removes_the_drift_mode_of_the_increment_form():
    """ΔU-form MPSMC on a path with no DC gain (an accelerometer) has an uncontrollable integrator: a
    closed-loop eigenvalue at 1.  The leak moves it inside the unit circle and the design knows it."""
    b = np.array([0.0, 1.0, -1.0])  # z^-1 (1 - z^-1): zero DC gain
    model = mc.ARXModel.from_tf(b, [1.0, -0.5])

    def rho(leak):
        d = mc.design_mpsmc(model, 2.0, 10, 0.1, input_leak=leak)
        return np.abs(np.linalg.eigvals(d.Ahat - d.Bhat @ d.Kz)).max()

    assert rho(0.0) == pytest.approx(1.0, abs=1e-9)
    assert rho(0.01) < 1.0 - 1e-4
