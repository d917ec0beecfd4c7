"""Fault-tolerant control: a failed error sensor is isolated, the controller goes on with the others.

Signal level (4 references x 4 actuators x 4 sensors, a known FIR path, tones in the disturbance):
- a healthy run gives the same bits with the health screening on as off (the oracle: it changes nothing
  until a sensor fails);
- a NaN, a stuck and an implausibly loud sensor are each isolated at the sample it fails (stuck: after
  ``stuck_samples`` repeats), the others converge; a sensor that recovers is taken back after
  ``recover_samples`` clean readings; with every sensor failed the controller stops (reason 7); a step size
  over the stability bound is a divergence, not a sensor fault; with the screening off a NaN stops everything.
Testbed level: scenes/gearbox_sensor_fault.toml (foot0 NaN at 1 s) keeps every foot >= 30 dB at 1xGM with
the fault reported; a dead piezo stack at 1 s leaves the other three controlling.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mslms.control import ControlPath, Watchdog, make_controller
from mslms.control import kernels as K
from mslms.testbed.evaluate import summarize
from mslms.testbed.scene import load_scene
from mslms.testbed.testbed import Testbed

REPO = Path(__file__).resolve().parents[1]
FS = 10000.0


def _plant(seed=0, L=4, M=4, taps=6):
    rng = np.random.default_rng(seed)
    fir = rng.standard_normal((L, M, taps)) * 0.3
    fir[:, :, 0] += np.eye(L, M)  # well conditioned at every frequency
    return ControlPath(fir)


def _signals(n, seed=0, L=4):
    rng = np.random.default_rng(seed + 1)
    t = np.arange(n) / FS
    r = np.stack([f(2 * np.pi * fr * t) for fr in (500.0, 1300.0) for f in (np.sin, np.cos)], axis=1)
    d = r @ rng.standard_normal((4, L)) + 1e-3 * rng.standard_normal((n, L))
    return r, d


def _run(ctrl, path, r, d, fault=None):
    """Streaming closed loop; ``fault(k, e)`` changes the sample the controller sees (in place)."""
    n, L = d.shape
    M = ctrl.n_act
    yh = np.zeros((M, path.n_taps))
    y = np.zeros(M)
    e = np.zeros(L)
    seen = np.zeros(L)
    E = np.empty((n, L))
    for k in range(n):
        K.path_step(path.fir, yh, y, d[k], e)
        E[k] = e
        seen[:] = e
        if fault is not None:
            fault(k, seen)
        ctrl.update(seen, r[k], out=y)
    return E


def _ctrl(path, isolate=True, mu=0.03, **wd):
    c = make_controller("fxlms", 4, 4, 4, path=path, mu=mu, watchdog=Watchdog(isolate_sensors=isolate, **wd))
    return c


@pytest.fixture(scope="module")
def plant():
    return _plant()


def _armed(c, d):
    c.arm_watchdog(float(np.mean(d[:2000] ** 2)), np.mean(d[:2000] ** 2, axis=0))
    return c


def test_healthy_run_is_the_same_bits_with_the_screening_on(plant):
    r, d = _signals(6000)
    a = _run(_armed(_ctrl(plant, isolate=True), d), plant, r, d)
    b = _run(_armed(_ctrl(plant, isolate=False), d), plant, r, d)
    assert np.array_equal(a, b)


def _late_rms(E, cols):
    return np.sqrt(np.mean(E[-1000:, cols] ** 2, axis=0))


@pytest.mark.parametrize("kind", ["nan", "stuck", "loud"])
def test_a_failed_sensor_is_isolated_and_the_others_converge(plant, kind):
    r, d = _signals(20000)
    k0 = 3000

    def fault(k, e):
        if k >= k0:
            e[0] = {"nan": np.nan, "stuck": 0.123, "loud": 1e5 * e[0]}[kind]

    c = _armed(_ctrl(plant), d)
    E = _run(c, plant, r, d, fault)
    h = c.sensor_health()
    assert c.divergence is None
    assert h[0]["isolated"] and h[0]["isolations"] == 1
    first = h[0]["first_isolated"]
    if kind == "nan":
        assert first == k0 and h[0]["reason"] == "non-finite reading"
    elif kind == "stuck":
        # the reading at k0 differs from the one before; the next stuck_samples repeat it
        assert first == k0 + c.watchdog.stuck_samples and h[0]["reason"].startswith("stuck")
    else:
        assert k0 <= first < k0 + 200 and h[0]["reason"] == "implausible level"
    assert not any(x["isolated"] for x in h[1:])
    off = np.sqrt(np.mean(d[:2000, 1:] ** 2, axis=0))
    assert np.all(_late_rms(E, [1, 2, 3]) < 1e-2 * off)  # 40 dB down with three sensors


def test_a_sensor_that_recovers_is_taken_back(plant):
    r, d = _signals(20000)

    def fault(k, e):
        if 3000 <= k < 5000:
            e[2] = np.nan

    c = _armed(_ctrl(plant, recover_samples=500), d)
    E = _run(c, plant, r, d, fault)
    h = c.sensor_health()[2]
    assert not h["isolated"] and h["isolations"] == 1 and h["first_isolated"] == 3000
    assert h["last_change"] == 5000 + 500 - 1  # the 500th clean reading
    off = np.sqrt(np.mean(d[:2000] ** 2, axis=0))
    assert np.all(_late_rms(E, [0, 1, 2, 3]) < 1e-2 * off)


def test_every_sensor_failed_stops_the_controller(plant):
    r, d = _signals(4000)

    def fault(k, e):
        if k >= 1000:
            e[:] = np.nan

    c = _armed(_ctrl(plant), d)
    _run(c, plant, r, d, fault)
    assert c.divergence is not None and c.divergence.index == 1000
    assert c.divergence.reason == K.DIVERGENCE_TEXT[K.DivergenceReason.ALL_SENSORS_ISOLATED]


def test_without_the_screening_a_nan_stops_everything(plant):
    r, d = _signals(4000)

    def fault(k, e):
        if k >= 1000:
            e[0] = np.nan

    c = _armed(_ctrl(plant, isolate=False), d)
    _run(c, plant, r, d, fault)
    assert c.divergence is not None and c.divergence.reason == K.DIVERGENCE_TEXT[K.DivergenceReason.ERROR_NONFINITE]


def test_a_divergence_is_not_taken_for_sensor_faults(plant):
    r, d = _signals(20000)
    c = _armed(_ctrl(plant, mu=3.0), d)
    _run(c, plant, r, d)
    assert (
        c.divergence is not None and c.divergence.reason != K.DIVERGENCE_TEXT[K.DivergenceReason.ALL_SENSORS_ISOLATED]
    )
    assert not any(h["isolations"] for h in c.sensor_health())


# ---- the testbed ---------------------------------------------------------------------------------------
def _attenuation_1xgm(summary):
    tone = next(t for t in summary["tones"] if t["label"] == "1xGM")
    return tone["attenuation_db"]


def test_gearbox_sensor_fault_scene_keeps_the_other_feet_controlled():
    r = Testbed(load_scene(REPO / "scenes" / "gearbox_sensor_fault.toml")).run()
    s = summarize(r)
    assert not s["diverged"] and np.all(np.isfinite(r.drive))
    att = _attenuation_1xgm(s)
    assert all(att[f"foot{i}_acc:z"] >= 30.0 for i in (1, 2, 3)), att
    faults = s["faults"]
    assert faults["injected"][0]["kind"] == "nan" and faults["injected"][0]["channel"] == "foot0_acc:z"
    foot0 = faults["sensors"][0]
    assert foot0["isolated_at_end"] and foot0["first_isolated_s"] == pytest.approx(1.0, abs=2e-4)
    assert not any(h["isolations"] for h in faults["sensors"][1:])


def test_a_dead_stack_leaves_the_other_three_controlling():
    over = [
        ("faults.foot0_nan.kind", "none"),
        ("faults.stack3.target", "actuator"),
        ("faults.stack3.channel", "piezo3"),
        ("faults.stack3.kind", "dead"),
        ("faults.stack3.start_s", 1.0),
    ]
    r = Testbed(load_scene(REPO / "scenes" / "gearbox_sensor_fault.toml", over)).run()
    s = summarize(r)
    assert not s["diverged"]
    assert all(v >= 30.0 for v in _attenuation_1xgm(s).values()), _attenuation_1xgm(s)
    assert s["faults"]["injected"][0]["name"] == "stack3"


def test_a_sensor_bias_is_found_and_removed_and_no_healthy_sensor_is_taken_for_one(plant):
    """A constant offset on one sensor (a zero drift): its reading's mean, against its fluctuation, marks it
    within the slow mean's time constant (16 of the screening's); from then on the controller adapts on the reading less
    its mean (the sensor stays in service); the healthy sensors, tones and noise, are never marked."""
    r, d = _signals(20000)
    k0, bias = 3000, 0.5

    def fault(k, e):
        if k >= k0:
            e[2] += bias

    c = _armed(_ctrl(plant), d)
    _run(c, plant, r, d, fault)
    h = c.sensor_health()
    assert c.divergence is None and not any(x["isolated"] for x in h)
    tau = 1.0 / c.watchdog.fast_coef  # the slow mean's time constant is 16 of these
    assert k0 < h[2]["bias_found"] < k0 + 16 * tau
    assert h[2]["bias"] == pytest.approx(bias, rel=0.05)
    # nothing before the fault (here, on a plant with a DC gain, the biased sensor's error does pass a little DC
    # into the drive through the adaptation, which another sensor may read and have removed too: harmless)
    assert all(x["bias_found"] is None or x["bias_found"] > h[2]["bias_found"] for i, x in enumerate(h) if i != 2)
    assert abs(c.kernel.view("ec")[2]) < 0.1 * bias  # the last sample adapted on, without its offset
    clean = _armed(_ctrl(plant), d)
    _run(clean, plant, r, d)
    assert all(x["bias_found"] is None for x in clean.sensor_health())  # 20000 healthy samples: none marked
