"""Recovery after a divergence: with online identification a controller the watchdog stopped starts again,
re-identifying the path, with its feedforward step halved, at most ``controller.restarts`` times.

Oracles: on the bench strut FxLMS at mu = 1e-5 is past its stability bound (3e-6 is the scene's; 1e-5
diverges, reported); half of it, 5e-6, is under the bound, so one restart recovers and the tones end well
down; at mu = 3e-5 a quarter is still over it, so both restarts diverge again and the last stop stays.
Without online identification, or with ``restarts = 0``, the first stop is final, as it always was.  A session
driven in the view's chunks restarts at a run's ticks (the snapshot grid), bit for bit.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
import pytest

from mslms.control.kernels.codes import DivergenceReason
from mslms.testbed.evaluate import summarize, tone_table
from mslms.testbed.scene import load_scene
from mslms.testbed.testbed import Testbed

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "scenes" / "bench_strut.toml"
BASE = [
    ("sim.settle_s", 0.3),
    ("sim.off_s", 0.5),
    ("sim.on_s", 1.5),
    ("identification.duration_s", 1.0),
    ("controller.online_path", "cleaned"),
    ("controller.online_mu", 0.5),
]


def _run(*extra):
    with contextlib.redirect_stderr(io.StringIO()):
        return Testbed(load_scene(BENCH, [*BASE, *extra])).run(progress=False)


@pytest.fixture(scope="module")
def once():
    return _run(("controller.mu", 1e-5))


def test_a_step_over_the_bound_diverges_restarts_at_half_and_recovers(once):
    r = once
    s = summarize(r)
    (x,) = s["restarts"]
    assert x["step_scale"] == 0.5 and x["diverged_s"] > r.n_off / r.control_hz
    assert 0.1 <= x["restarted_s"] - x["diverged_s"] <= 0.15 + 1e-9  # the hold, then the next snapshot tick
    assert x["reason"].startswith("error grew")
    assert not s["diverged"] and s["divergence"] is None
    att = {t["label"]: t["attenuation_db"]["foot_force:z"] for t in s["tones"]}
    assert att["1xGM"] > 20.0, att
    assert "started again at" in tone_table(s) and "step x0.5" in tone_table(s)


def test_restarts_are_bounded_and_the_last_stop_stays():
    r = _run(("controller.mu", 3e-5))
    assert [x["step_scale"] for x in r.restarts] == [0.5, 0.25]
    assert r.diverged and r.divergence_index / r.control_hz > r.restarts[-1]["restarted_s"]


@pytest.mark.parametrize("extra", [("controller.restarts", 0), ("controller.online_path", "off")])
def test_without_online_identification_or_restarts_the_stop_is_final(extra):
    r = _run(("controller.mu", 1e-5), extra)
    assert r.diverged and r.restarts == []


def test_a_negative_restart_count_is_a_one_line_error():
    from mslms.testbed.scene import SceneError

    with pytest.raises(SceneError, match=r"controller\.restarts = -1 is invalid; must be an integer >= 0"):
        load_scene(BENCH, [("controller.restarts", -1)])


def test_a_restart_keeps_the_model_the_count_and_the_isolations_and_a_reset_restores_the_step(once):
    """The kernel's restart against its reset: the sample count and the online model stay, the weights go
    to zero, the stop is cleared; a full reset puts the step back to the built one."""
    tb = Testbed(load_scene(BENCH, [*BASE, ("controller.mu", 1e-5)]))
    ctrl = tb.controller()
    k = ctrl.kernel
    ctrl.warm_up()
    rng = np.random.default_rng(0)
    for _ in range(200):
        ctrl.update(rng.standard_normal(ctrl.n_err), rng.standard_normal(ctrl.n_refs), out=np.zeros(ctrl.n_act))
    k.stop(DivergenceReason.ALL_ACTUATORS_ISOLATED)
    model = k.view("sp").copy()
    n = ctrl.n_samples
    assert ctrl.diverged
    assert ctrl.restart_after_divergence() is not None
    assert not ctrl.diverged and ctrl.n_samples == n and np.array_equal(k.view("sp"), model)
    assert not np.any(ctrl.weights) and ctrl.step_scale == 0.5
    assert ctrl.restart_after_divergence() is None  # running: nothing to restart
    ctrl.reset()
    assert ctrl.step_scale == 1.0


def test_a_session_in_the_views_chunks_restarts_at_the_runs_ticks(once):
    r = once
    tb = Testbed(load_scene(BENCH, [*BASE, ("controller.mu", 1e-5)]))
    n_off, n = r.n_off, r.error.shape[0]
    sess = tb.session(record_online=True)
    sess.end_at(n)
    ctrl = tb.controller(sess.plant.drive_limits)
    ctrl.warm_up()
    sess.loop.reset()
    chunk = round(0.01 * r.control_hz) + 7  # off every grid
    error = []

    def through(ticks):
        while ticks:
            m = min(chunk, ticks)
            error.extend(block.record.error for block in sess.advance(m))
            ticks -= m

    through(n_off)
    sess.switch_on(ctrl, np.concatenate(error)[n_off // 2 :])
    through(n - n_off)
    assert np.array_equal(np.concatenate(error), r.error)
    assert [round(x["restarted_tick"] / r.control_hz, 6) for x in sess.restarts] == [
        x["restarted_s"] for x in r.restarts
    ]


def test_the_views_status_line_says_when_the_controller_started_again():
    from mslms.viz.live import LiveSim

    sim = LiveSim(load_scene(BENCH, [*BASE, ("controller.mu", 1e-5)]))
    said = []
    for _ in range(150):  # 1.5 s of 10 ms chunks: armed from the shadow at 0.2 s, diverged and started again
        sim.step(publish=False)
        said.append(sim.message)
        if "started again" in sim.message:
            break
    line = next(m for m in said if "started again" in m)
    assert "re-identifying, step x0.5 (restart 1 of 2)" in line
    assert sim.session.restarts and sim.session.ctrl is sim.ctrl and not sim.ctrl.diverged
