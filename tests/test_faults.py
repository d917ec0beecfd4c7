"""Injected faults: the scene's [faults.NAME] tables, what the loop does with each kind, both engines alike.

Oracles: an actuator fault equals the same run with the probe transformed by hand (dead = zero, sign =
negated, gain = scaled, stuck = held) from the fault's tick; a sensor fault changes what a controller sees
(recorded by a controller that keeps its inputs) and not the recorded error; the compiled loop equals the
Python loop bit for bit with every kind on; bad fault tables are one-line scene errors.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mslms.testbed.faults import LoopFaults
from mslms.testbed.scene import SceneError, load_scene
from mslms.testbed.testbed import Testbed

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "scenes" / "bench_strut.toml"
GEARBOX = REPO / "scenes" / "gearbox_mesh.toml"
SHORT = [("sim.off_s", 0.08), ("sim.on_s", 0.1), ("sim.settle_s", 0.05), ("identification.duration_s", 0.3)]


def _fault(name, **kw):
    return [(f"faults.{name}.{k}", v) for k, v in kw.items()]


def _loop(tb, plant, engine, faults_from_scene=True):
    loop = tb.loop(plant, faults=faults_from_scene)
    loop.engine = engine
    return loop


class _Keeper:
    """A controller that records the samples it is given and outputs zero."""

    def __init__(self, n_act, n_err, n_refs):
        self.n_act, self.n_err, self.n_refs = n_act, n_err, n_refs
        self.seen = []

    def update(self, e, r, out):
        self.seen.append(e.copy())
        out[:] = 0.0
        return out


@pytest.mark.parametrize(
    ("kind", "value", "expect"),
    [
        ("dead", 0.0, lambda p, k0: np.where(np.arange(p.size)[:, None] >= k0, 0.0, p)),
        ("sign", 0.0, lambda p, k0: np.where(np.arange(p.size)[:, None] >= k0, -p, p)),
        ("gain", 0.25, lambda p, k0: np.where(np.arange(p.size)[:, None] >= k0, 0.25 * p, p)),
        ("stuck", 0.0, lambda p, k0: np.where(np.arange(p.size)[:, None] >= k0, p[k0 - 1], p)),
    ],
)
@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_actuator_fault_equals_the_probe_transformed_by_hand(kind, value, expect, engine):
    # delay 0: probe row k is computed on tick k and applied during tick k + 1
    over = [*SHORT, ("sensing.delay_samples", 0)]
    faulty = Testbed(
        load_scene(BENCH, over + _fault("a", target="actuator", channel="piezo", kind=kind, start_s=0.01, value=value))
    )
    clean = Testbed(load_scene(BENCH, over))
    probe = np.random.default_rng(0).standard_normal((400, 1))
    k0 = 100 - 1  # the fault starts at tick 100 (0.01 s at 10 kHz): on the drive computed on tick 99
    rec = _loop(faulty, faulty.plant(), engine).run(400, probe=probe)
    ref = _loop(clean, clean.plant(), engine).run(400, probe=expect(probe, k0))
    assert np.array_equal(rec.error, ref.error)
    assert np.array_equal(rec.computed, probe)  # the record keeps the commanded drive
    assert not np.array_equal(rec.error, _loop(clean, clean.plant(), engine).run(400, probe=probe).error)


@pytest.mark.parametrize(
    ("kind", "value"), [("dropout", 0.0), ("nan", 0.0), ("stuck", 0.0), ("noise", 0.3), ("gain", 2.0)]
)
def test_sensor_fault_changes_what_the_controller_sees_not_the_record(kind, value):
    over = [*SHORT, *_fault("s", channel="foot0_acc:z", kind=kind, start_s=0.005, end_s=0.012, value=value)]
    tb = Testbed(load_scene(GEARBOX, over))
    plant = tb.plant()
    loop = _loop(tb, plant, "python")
    keeper = _Keeper(4, 4, 1)
    rec = loop.run(200, reference=np.zeros((200, 1)), controller=keeper)
    seen = np.array(keeper.seen)
    a, b = 50, 120  # 0.005 s and 0.012 s at 10 kHz
    assert np.array_equal(seen[:a], rec.error[:a]) and np.array_equal(seen[b:], rec.error[b:])
    assert np.array_equal(seen[:, 1:], rec.error[:, 1:])  # the other sensors untouched
    got, true = seen[a:b, 0], rec.error[a:b, 0]
    if kind == "dropout":
        assert not np.any(got)
    elif kind == "nan":
        assert np.all(np.isnan(got))
    elif kind == "stuck":
        assert np.all(got == rec.error[a - 1, 0])
    elif kind == "gain":
        assert np.array_equal(got, 2.0 * true)
    else:
        noise = got - true
        assert 0.2 < np.std(noise) < 0.4 and abs(np.mean(noise)) < 0.1


def test_compiled_equals_python_with_every_fault_kind_on():
    faults = []
    for i, kind in enumerate(("dropout", "stuck", "noise", "gain")):
        faults += _fault(f"s{i}", channel=f"foot{i}_acc:z", kind=kind, start_s=0.01 + 0.005 * i, end_s=0.05, value=0.5)
    for i, kind in enumerate(("dead", "stuck", "gain", "sign")):
        faults += _fault(f"a{i}", target="actuator", channel=f"piezo{i}", kind=kind, start_s=0.02, value=0.5)
    scene = load_scene(GEARBOX, [*SHORT, ("sensing.noise_rms", 0.01), *faults]).with_controller("fxlms")
    recs = {}
    for engine in ("python", "compiled"):
        tb = Testbed(scene)
        plant = tb.plant()
        loop = _loop(tb, plant, engine)
        block = tb.excitation(1.0 / plant.dt).next(900 * 2)
        ctrl = tb.controller(plant.drive_limits)
        ctrl.arm_watchdog(1.0)
        ref = tb.references(block.shaft_angle_rad)
        exc = tb.excitation_input(plant, block.force_n)
        recs[engine] = [
            loop.run(m, excitation=exc[2 * a : 2 * (a + m)], reference=ref[a : a + m], controller=ctrl)
            for a, m in ((0, 333), (333, 567))
        ]
    for a, b in zip(recs["python"], recs["compiled"], strict=True):
        assert np.array_equal(a.error, b.error) and np.array_equal(a.drive, b.drive)


def test_faults_are_off_for_identification_and_on_in_a_run():
    scene = load_scene(BENCH, [*SHORT, *_fault("a", target="actuator", channel="piezo", kind="dead")])
    tb = Testbed(scene)
    assert not tb.loop(tb.plant(settle=False)).faults.any and tb.loop(tb.plant(settle=False), faults=True).faults.any
    clean = Testbed(load_scene(BENCH, SHORT))
    assert np.array_equal(tb.identification.path.fir, clean.identification.path.fir)  # the healthy plant


def test_loop_faults_layout():
    scene = load_scene(
        GEARBOX,
        _fault("x", channel="foot2_acc:z", kind="gain", start_s=0.5, end_s=1.0, value=3.0)
        + _fault("off", channel="foot1_acc:z"),
    )
    lf = LoopFaults.from_faults(scene.active_faults, scene.plant.error_sensors, scene.plant.actuators, 10000.0)
    assert lf.sf.tolist() == [[2, 4, 5000, 10000]] and lf.sv.tolist() == [3.0] and lf.names == ("x",)
    assert scene.to_dict()["faults"]["off"]["kind"] == "none"  # kept, inactive


@pytest.mark.parametrize(
    ("over", "match"),
    [
        (
            _fault("f", channel="foot9_acc:z", kind="nan"),
            r"faults\.f\.channel = 'foot9_acc:z' is invalid; must be one of the plant's error_sensors",
        ),
        (
            _fault("f", channel="foot0_acc:z", kind="dead"),
            r"faults\.f\.kind = 'dead' is invalid; must be one of none, dropout",
        ),
        (
            _fault("f", target="actuator", channel="piezo0", kind="nan"),
            r"faults\.f\.kind = 'nan' is invalid; must be one of none, dead",
        ),
        (_fault("f", channel="foot0_acc:z", kind="nan", start_s=2.0, end_s=1.0), r"faults\.f\.end_s = 1\.0 is invalid"),
        (_fault("f", channel="foot0_acc:z", kind="noise"), r"faults\.f\.value = 0\.0 is invalid; must be > 0"),
        (_fault("f", channel="foot0_acc:z", colour="red"), r"unknown key faults\.f\.colour"),
        (_fault("f", target="motor"), r"faults\.f\.target = 'motor' is invalid"),
    ],
)
def test_bad_fault_tables_are_one_line_scene_errors(over, match):
    with pytest.raises(SceneError, match=match):
        load_scene(GEARBOX, over)


def test_the_live_view_shows_active_faults_and_isolated_sensors():
    from mslms.viz.live import LiveSim
    from mslms.viz.panel_data import status_markdown

    scene = load_scene(REPO / "scenes" / "gearbox_sensor_fault.toml", [*SHORT, ("faults.foot0_nan.start_s", 0.02)])
    live = LiveSim(scene, shadow=False)
    snap = live.step()
    assert snap.health == ""  # before the fault
    for _ in range(3):
        snap = live.step()
    assert "fault foot0_nan: foot0_acc:z nan" in snap.health and "foot0_acc:z isolated (non-finite" in snap.health
    assert snap.health in status_markdown(snap, "live", 1.0)
