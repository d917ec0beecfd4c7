"""Actuator fault detection and isolation from the online path model (mslms/control/actuator_health.py, the
per-actuator statistics of the ``_online_model`` kernel and ``Controller.supervise_actuators``).

Oracles:

* closed forms of :func:`path_gains` (a column scaled by a is 20 log10 |a| dB and gain a; an orthogonal one
  keeps its level with gain 0) and of the hysteresis of :func:`decide`;
* the kernel's per-actuator projection E[f ŝv_m] / E[ŝv_m²] equals <S_m - Ŝ_m, Ŝ_m> / <Ŝ_m, Ŝ_m> (the noises
  of the actuators are independent), measured on a signal-level plant whose true path differs from a held
  model by known factors per column;
* on that plant a dead actuator is isolated, then gets exactly the documented full-level probe and no
  control, its weights stay zero, and it is taken back once it moves the structure again;
* the gearbox: a dead stack of ``scenes/gearbox_actuator_fault.toml`` is isolated and reported while the
  other three keep the mesh tone down (that the plant change of ``gearbox_plant_change``, which reshapes
  every column, isolates nothing is checked on that scene's own run, in tests/test_plant_change_scene.py).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from test_online_path import Block, build, signals, true_path

from mslms.cli import main
from mslms.control import kernels as K
from mslms.control.actuator_health import ISOLATE_DB, RESTORE_DB, ActuatorHealth, decide, path_gains
from mslms.testbed.scene import load_scene
from mslms.testbed.testbed import Testbed

REPO = Path(__file__).resolve().parents[1]
FAULT_SCENE = REPO / "scenes" / "gearbox_actuator_fault.toml"
M = 2


def test_path_gains_closed_forms():
    s0 = true_path(1)
    s = s0.copy()
    s[:, 0] *= 0.5
    s[:, 1] *= -1.0
    level, gain = path_gains(s, s0)
    np.testing.assert_allclose(level, [20 * math.log10(0.5), 0.0], atol=1e-12)
    np.testing.assert_allclose(gain, [0.5, -1.0], atol=1e-12)
    s[:, 0] = 0.0
    assert path_gains(s, s0)[0][0] == -math.inf and path_gains(s, s0)[1][0] == 0.0
    # a column orthogonal to the original one, of the same energy: level 0 dB, gain 0
    col = s0[:, 1].ravel()
    other = np.random.default_rng(2).standard_normal(col.size)
    other -= other @ col / (col @ col) * col
    other *= np.linalg.norm(col) / np.linalg.norm(other)
    s[:, 1] = other.reshape(s0[:, 1].shape)
    level, gain = path_gains(s, s0)
    assert abs(level[1]) < 1e-9 and abs(gain[1]) < 1e-12
    with pytest.raises(ValueError, match="same"):
        path_gains(s[:, :1], s0)
    z = s0.copy()
    z[:, 1] = 0.0
    with pytest.raises(ValueError, match="zero column"):
        path_gains(s0, z)


def test_decide_isolates_below_and_restores_above_with_hysteresis():
    h = ActuatorHealth()
    between = 0.5 * (ISOLATE_DB + RESTORE_DB)
    assert decide(h, -3.0, 1.0, 10) is None and not h.isolated
    assert decide(h, ISOLATE_DB - 0.1, 0.3, 20) == "isolate" and h.isolated
    assert h.first_isolated == h.last_change == 20 and h.isolations == 1 and "dead" in h.reason
    assert decide(h, between, 0.4, 30) is None and h.isolated  # inside the hysteresis band: stays
    assert decide(h, RESTORE_DB + 0.1, -0.9, 40) == "restore" and not h.isolated
    assert h.last_change == 40 and h.first_isolated == 20 and h.gain == -0.9 and "dead" in h.reason
    assert decide(h, between, 0.4, 50) is None and not h.isolated  # inside the band from above: stays in
    assert decide(h, -math.inf, 0.0, 60) == "isolate" and h.isolations == 2 and h.first_isolated == 20


def _held_model_projection(factors, seed=5):
    """A model held at S0 (modelling step 1e-12) on a plant whose column m is factors[m] S0_m: the kernel's
    per-actuator projection after the run, and its closed form."""
    s0 = true_path(seed)
    plant = s0 * np.asarray(factors)[None, :, None]
    c = build("eriksson", s0.copy(), cmu=1e-12, noise_v=1.0, mu=1e-12, mu_min=0.0)
    blk = Block(c, plant)
    r, d = signals(60_000, 0.0)
    blk.run(r, d)
    measured = c.kernel.actuator_projection()
    expect = np.sum((plant - s0) * s0, axis=(0, 2)) / np.sum(s0 * s0, axis=(0, 2))
    return measured, expect


@pytest.mark.parametrize("factors", [(1.0, 0.0), (0.5, -1.0), (1.0, 1.0)])
def test_per_actuator_projection_is_each_columns_gain_error(factors):
    measured, expect = _held_model_projection(factors)
    np.testing.assert_allclose(expect, np.asarray(factors) - 1.0, atol=1e-12)
    # the average of a product of independent noises over ~1000 samples: within a few hundredths
    np.testing.assert_allclose(measured, expect, atol=0.08)


def _supervised(c, blk, n_blocks, k0, every=500):
    """Run ``n_blocks`` blocks of ``every`` samples from sample ``k0``, the supervisor after each: the events
    (sample, actuator, action) and the drives (n, M)."""
    events, ys = [], []
    for b in range(n_blocks):
        r, d = signals(every, 1.0, k0 + b * every)
        y, _ = blk.run(r, d)
        ys.append(y)
        events += [(k0 + (b + 1) * every, m, what) for m, what in c.supervise_actuators()]
    return events, np.concatenate(ys)


def test_a_dead_actuator_is_isolated_probed_and_taken_back():
    s = true_path(3)
    c = build("cleaned", s.copy(), cmu=1e-3, noise_v=1.0, mu=0.05, mu_min=0.005, seed=11)
    blk = Block(c, s.copy())
    events, _ = _supervised(c, blk, 40, 0)
    assert events == []  # healthy: nothing isolated
    w_before = c.weights
    blk.true[:, 1, :] = 0.0  # actuator 1 dies at sample 20000
    events, y = _supervised(c, blk, 40, 20_000)
    assert [(m, what) for _, m, what in events] == [(1, "isolate")], events
    k_iso = events[0][0]
    assert k_iso - 20_000 < 15_000  # within 1.5 s at 10 kHz (the hold-off and one identification)
    h = c.actuator_health()[1]
    assert h["isolated"] and h["first_isolated"] == k_iso and h["level_db"] < ISOLATE_DB
    assert not c.actuator_health()[0]["isolated"]
    # from the isolation on, actuator 1's drive is exactly the full-level counter noise, and its weights 0
    ks = np.arange(k_iso, 40_000)
    probe = np.array([1.0 * K.auxiliary_noise(11, int(k), 1) for k in ks])
    np.testing.assert_array_equal(y[ks - 20_000, 1], probe)
    assert np.all(c.weights[1] == 0.0) and np.any(c.weights[0] != w_before[0])
    blk.true[:, 1, :] = s[:, 1, :]  # it comes back
    events, y = _supervised(c, blk, 40, 40_000)
    assert [(m, what) for _, m, what in events] == [(1, "restore")], events
    k_back = events[0][0]
    assert k_back - 40_000 < 15_000 and not c.actuator_health()[1]["isolated"]
    assert c.actuator_health()[1]["level_db"] > RESTORE_DB
    probe = np.array([K.auxiliary_noise(11, int(k), 1) for k in range(k_back + 5000, 60_000)])
    assert np.any(y[k_back + 5000 - 40_000 :, 1] != c.online_status()["noise_v"] * probe)  # controlled again
    c.reset()
    assert not any(h["isolated"] for h in c.actuator_health())
    assert np.all(c.kernel.section("ah") == 0.0)


def test_the_controller_stops_when_every_actuator_is_isolated():
    s = true_path(3)
    c = build("cleaned", s.copy(), cmu=1e-3)
    sp = c.kernel.section("sp").reshape(s.shape)
    sp[:, 0] = 0.0
    assert c.supervise_actuators() == [(0, "isolate")] and not c.diverged  # one left: go on with it
    sp[:, 1] = 0.0
    assert c.supervise_actuators() == [(1, "isolate")] and c.diverged
    assert c.divergence.reason == "every actuator failed (all isolated by the actuator supervisor)"
    y = c.update(np.ones(M), np.ones(2))
    assert np.all(y == 0.0)  # a stopped controller drives nothing, the probe neither
    assert c.supervise_actuators() == []


def test_supervision_needs_online_identification_and_stops_when_paused():
    s = true_path(3)
    off = build("off", s.copy(), cmu=1e-3)
    assert off.supervise_actuators() == [] and off.actuator_health() == []
    c = build("cleaned", s.copy(), cmu=1e-3)
    c.kernel.section("sp").reshape(s.shape)[:, 0] = 0.0  # a model that says actuator 0 is gone ...
    c.set_online_active(False)
    assert c.supervise_actuators() == []  # ... is not acted on while identification is paused
    c.set_online_active(True)
    assert c.supervise_actuators() == [(0, "isolate")]


@pytest.fixture(scope="module")
def fault_run():
    return Testbed(load_scene(FAULT_SCENE)).run()


def test_gearbox_dead_stack_is_isolated_and_the_other_three_keep_the_mesh_tone_down(fault_run):
    from mslms.testbed.evaluate import summarize

    r = fault_run
    assert not r.diverged and np.all(np.isfinite(r.drive))
    s = summarize(r)
    acts = {a["actuator"]: a for a in s["faults"]["actuators"]}
    assert [n for n, a in acts.items() if a["isolations"]] == ["piezo1"]
    a = acts["piezo1"]
    assert a["isolated_at_end"] and 1.0 < a["first_isolated_s"] < 2.5 and a["path_level_db_at_end"] < ISOLATE_DB
    assert s["faults"]["injected"][0]["channel"] == "piezo1"
    ev = s["online_path"]["actuator_events"]
    assert ev == [{"time_s": a["first_isolated_s"], "actuator": "piezo1", "action": "isolate"}]
    gm = next(t for t in s["tones"] if t["label"] == "1xGM")
    assert min(gm["attenuation_db"].values()) >= 30.0, gm
    # the true path it is measured against has the dead stack's column zeroed from the fault on
    assert s["online_path"]["true_paths"][-1]["identified_on"].endswith("with stack1_dead")
    # after the isolation piezo1 is commanded the probe alone: no control drive
    k = round(a["first_isolated_s"] * r.control_hz) + 10
    assert np.std(r.drive[k:, 1]) > 0.9 * r.scene.controller.online_noise_v


def test_cli_reports_the_isolated_stack(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", str(FAULT_SCENE), "--out", str(out), "--no-figures", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "actuator piezo1: isolated at " in text and "still isolated at the end" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["faults"]["actuators"][1]["isolated_at_end"] is True


def test_the_view_isolates_the_dead_stack_and_says_so():
    from mslms.viz.live import LiveSim

    live = LiveSim(load_scene(FAULT_SCENE), shadow=False)
    assert live.ctrl.online_active and live.enabled
    while live.loop.ticks < 3.0 * live.control_hz:
        live.step(publish=False)
    live.step()
    assert [h["isolated"] for h in live.ctrl.actuator_health()] == [False, True, False, False]
    health = live.snapshot().health
    assert "fault stack1_dead: piezo1 dead" in health and "piezo1 isolated (its path" in health
