"""The run session a run and the 3D view share: the controller armed as a run arms it, one hook between
blocks, at the same ticks whatever chunks drive it.

Oracles: a foot sensor whose reading is multiplied by 1e4 (80 dB over its own control-off level, the others
unchanged) is isolated as "implausible level" by the sensor screening, in the live view as in a run, and the
controller goes on (without the per-sensor levels the watchdog would see the level over all sensors grow by
~74 dB and stop it); a session driven in the view's 10 ms chunks gives a run's records and online snapshots
bit for bit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mslms.testbed.scene import load_scene
from mslms.testbed.testbed import Testbed, identify_scene

REPO = Path(__file__).resolve().parents[1]
LOUD = "foot1_acc:z"
LOUD_SCENE = [
    ("sim.settle_s", 0.2),
    ("sim.off_s", 0.1),  # the shortest window that holds 2 shaft revolutions in its half at 30 Hz
    ("sim.on_s", 0.2),
    ("faults.loud.target", "sensor"),
    ("faults.loud.channel", LOUD),
    ("faults.loud.kind", "gain"),
    ("faults.loud.value", 1e4),
    ("faults.loud.start_s", 0.25),  # after the view's arming window (SPECTRUM_N = 0.2048 s)
]


@pytest.fixture(scope="module")
def loud():
    scene = load_scene(REPO / "scenes" / "gearbox_mesh.toml", LOUD_SCENE)
    assert scene.controller.isolate_sensors  # the screening is on by default
    return scene, identify_scene(scene)


def _loud_isolated(health: list[dict]) -> None:
    assert [h["isolated"] for h in health] == [False, True, False, False], health
    assert health[1]["reason"] == "implausible level"


def test_the_view_isolates_a_loud_sensor_as_a_run_does(loud):
    from mslms.viz.live import LiveSim

    scene, ident = loud
    sim = LiveSim(scene, identification=ident)
    for _ in range(30):  # 0.3 s: armed from the shadow at 0.21 s, the fault from 0.25 s
        s = sim.step(publish=False)
    s = sim.snapshot()
    assert s.divergence is None and sim.session.ctrl is sim.ctrl  # the controller goes on with three sensors
    _loud_isolated(sim.ctrl.sensor_health())
    assert f"{LOUD} isolated (implausible level)" in s.health
    assert sim.ctrl.sensor_health()[1]["first_isolated"] >= round(0.25 * sim.control_hz) - 1

    r = Testbed(scene, ident).run()
    assert r.divergence_index is None
    _loud_isolated(r.sensor_health)
    assert r.sensor_health[1]["sensor"] == LOUD and r.sensor_health[1]["first_isolated"] >= round(0.25 * r.control_hz)


def test_a_session_in_the_views_chunks_gives_the_runs_bits():
    """The boundaries (snapshots every 50 ms from switch-on, the plant change at its tick, every BLOCK_TICKS)
    do not depend on the chunks a caller asks for: the view, which runs 10 ms chunks, supervises at a run's
    ticks."""
    scene = load_scene(
        REPO / "scenes" / "bench_strut.toml",
        [
            ("sim.settle_s", 0.3),
            ("sim.off_s", 0.5),
            ("sim.on_s", 0.5),
            ("identification.duration_s", 1.0),
            ("controller.online_path", "cleaned"),
            ("controller.online_refresh_s", 0.1),
            ("changes.soft.at_s", 0.7123),  # off the snapshot grid: a boundary of its own
            ("changes.soft.what", "actuator_gain"),
            ("changes.soft.target", "piezo"),
            ("changes.soft.scale", 0.5),
        ],
    )
    tb = Testbed(scene)
    r = tb.run()
    n_off, n = r.n_off, r.error.shape[0]

    sess = tb.session(record_online=True)
    sess.end_at(n)
    ctrl = tb.controller(sess.plant.drive_limits)
    ctrl.warm_up()
    sess.loop.reset()
    chunk = round(0.01 * r.control_hz)
    error, drive = [], []

    def through(ticks):
        while ticks:
            m = min(chunk, ticks)
            for block in sess.advance(m):
                error.append(block.record.error)
                drive.append(block.record.drive)
            ticks -= m

    through(n_off)
    sess.switch_on(ctrl, np.concatenate(error)[n_off // 2 :])
    through(n - n_off)
    sess.between_blocks()
    assert np.array_equal(np.concatenate(error), r.error) and np.array_equal(np.concatenate(drive), r.drive)
    assert sess.made == {"soft"}
    t = [round(k / r.control_hz, 6) for k in sess.track.ticks]
    assert t == r.online["time_s"] and 0.7123 in t  # the change's tick is a snapshot too, as in a run
