"""Online path identification wired through the testbed: scene keys, run records, summary, figure, view.

Oracles: on the bench (one strut) the piezo stack loses half its gain (the path halves: the old model is
0 dB wrong against it, closed form), and the model identified online
ends close to the path identified offline on the changed plant (the truth the summary measures against),
while the model the run started with does not; a fixed-model run has no online record; the record's
snapshots come every 50 ms of the on window; the result file keeps it; bad settings are one-line errors.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mslms.cli import main
from mslms.control.online import matrix_error_db
from mslms.testbed.results import SimResult
from mslms.testbed.scene import SceneError, load_scene
from mslms.testbed.testbed import Testbed

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "scenes" / "bench_strut.toml"
CHANGE = [
    ("changes.soft.at_s", 1.0),
    ("changes.soft.what", "actuator_gain"),
    ("changes.soft.target", "piezo"),
    ("changes.soft.scale", 0.5),
]
BASE = [
    ("sim.off_s", 0.5),
    ("sim.on_s", 2.0),
    ("sim.settle_s", 0.3),
    ("identification.duration_s", 1.0),
    ("controller.online_path", "cleaned"),
    ("controller.online_mu", 0.5),
    *CHANGE,
]


@pytest.fixture(scope="module")
def bench_run():
    tb = Testbed(load_scene(BENCH, BASE))
    return tb, tb.run()


def test_the_online_model_ends_near_the_changed_plants_path(bench_run):
    tb, r = bench_run
    o = r.online
    assert o is not None and o["scheme"] == "cleaned"
    assert [p["from_s"] for p in o["true_paths"]] == [0.0, 1.0]
    # the offline truth after the change, identified here independently of the run's own record
    plant = tb._changed_plant([(round(1.0 * r.control_hz), tb.scene.changes[0])], round(1.0 * r.control_hz))
    truth = tb.identify_on(tb.loop(plant)).path.fir
    lines = np.array([250.0, 500.0])
    start = matrix_error_db(tb.identification.path.fir, truth, lines, r.control_hz)
    end = np.array(o["modelling_error_db"]["matrix"][-1])
    assert np.allclose(start, 0.0, atol=0.5), start  # |S - 2 S| / |S| = 1 with S the halved path
    # the offline model is 0 dB wrong after the change; the online one is re-identified to well below that
    # (the run measures it against the changed plant's 4096-tap impulse response, not a fit of its own length)
    assert np.all(end < start - 8.0), (start, end)
    long_truth = o["true_paths"][1]
    assert long_truth["identified_on"] == "the plant after soft"
    assert (
        matrix_error_db(
            truth, tb.true_paths([(round(r.control_hz), tb.scene.changes[0])])[1][2], lines, r.control_hz
        ).max()
        < -15.0
    )


def test_snapshots_every_50_ms_of_the_on_window(bench_run):
    _, r = bench_run
    t = np.array(r.online["time_s"])
    assert t[0] == pytest.approx(0.55) and np.allclose(np.diff(t), 0.05)
    assert len(r.online["noise_v"]) == len(t) == len(r.online["modelling_error_db"]["matrix"])


def test_the_summary_reports_the_change_and_the_online_model(bench_run, tmp_path):
    _, r = bench_run
    from mslms.testbed.evaluate import summarize, tone_table

    s = summarize(r)
    (c,) = s["changes"]
    assert c["name"] == "soft" and set(c["attenuation_before_db"]) == {"1xGM", "2xGM"}
    assert "worst_loss_db" in c and "recovered_after_s" in c
    assert set(s["online_path"]["at_end"]["noise_cost_db"]) == {"foot_force:z"}
    assert "plant change soft" in tone_table(s) and "online path identification (cleaned)" in tone_table(s)
    r.save(tmp_path)
    back = SimResult.load(tmp_path)
    assert back.online == json.loads(json.dumps(r.online)) and back.passive_after == r.passive_after


def test_a_fixed_model_run_has_no_online_record_and_the_cli_writes_the_figure(tmp_path):
    sets = [f"{k}={v}" for k, v in BASE if k != "controller.online_path"] + ["controller.online_path=off"]
    args = ["run", str(BENCH), "--out", str(tmp_path / "r"), "--no-progress"]
    for x in sets:
        args += ["--set", x]
    assert main(args) == 0
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["online_path"] is None and s["changes"][0]["name"] == "soft"
    assert (tmp_path / "r" / "plant_change.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("controller.online_path", "kalman", "online_path = 'kalman' is invalid; must be off or eriksson or cleaned"),
        ("controller.online_mu", 2.5, r"online_mu = 2.5 is invalid; must be in \(0, 2\)"),
        ("controller.online_noise_v", 0.0, "online_noise_v = 0.0 is invalid"),
        ("controller.online_refresh_s", -1.0, "online_refresh_s = -1.0 is invalid"),
        ("controller.online_cancel_mu", 2.0, r"online_cancel_mu = 2.0 is invalid; must be in \(0, 2\)"),
        ("controller.online_holdoff_samples", -1, "online_holdoff_samples = -1 is invalid"),
        ("controller.online_identify_samples", 0, "online_identify_samples = 0 is invalid"),
        ("controller.online_model_floor_db", 3.0, "online_model_floor_db = 3.0 is invalid"),
    ],
)
def test_bad_online_settings_are_one_line_errors(key, value, match):
    with pytest.raises(SceneError, match=match):
        load_scene(BENCH, [(key, value)])


def test_online_on_a_controller_without_a_path_model_is_left_off():
    tb = Testbed(load_scene(BENCH, [("controller.online_path", "cleaned")]).with_controller("lms", mu=1e-6))
    ctrl = tb.controller()
    assert not ctrl.online.on  # plain LMS acts through no path model: nothing to identify


def test_the_view_switches_online_identification(tmp_path):
    from mslms.viz.live import LiveSim

    scene = load_scene(BENCH, [("sim.settle_s", 0.05), ("identification.duration_s", 0.3)])
    live = LiveSim(scene, shadow=False)
    assert live.ctrl.online.on and not live.ctrl.online_active  # built for the switch, paused: the scene has it off
    live.command("online", True)
    live.step()
    assert live.ctrl.online_active and "online path identification" in live.snapshot().health
    live.command("online", False)
    live.step()
    assert not live.ctrl.online_active


def test_model_based_parts_are_redesigned_from_the_online_model(monkeypatch):
    """SM-LMS2's direction is the online model's dominant tap block (closed form, G0ᵀ / max |G0|), MPSMC's
    redesign is installed when predicted stable and refused, with the old design kept, when it is not."""
    from mslms.control import ControlPath, make_controller
    from mslms.control.online import OnlinePath
    from mslms.control.smlms import feedback_direction

    rng = np.random.default_rng(3)
    fir = rng.standard_normal((2, 2, 8)) * np.exp(-np.arange(8) / 2.0)
    on = OnlinePath(scheme="cleaned")
    sm = make_controller("sm-lms2", 2, 2, 2, path=ControlPath(fir=fir), online=on, mu=1e-4)
    sm.kernel.section("sp")[:] = (-fir).ravel()  # as if the online model had found the path's sign reversed
    assert sm.refresh_from_online() == "accepted"
    want = feedback_direction(ControlPath(fir=-fir), 2, 2)
    assert np.array_equal(sm.kernel.section("gam").reshape(2, 2), want)

    path = ControlPath.from_tf([0.0, 0.5, 0.2], [1.0, -0.5])
    mp = make_controller("mpsmc", 1, 1, 1, path=path, online=on, lam=1.0)
    kz = mp.kernel.section("Kz").copy()
    assert mp.refresh_from_online() == "accepted"  # the same path: a stable redesign
    assert np.allclose(mp.kernel.section("Kz"), kz, rtol=0.05, atol=1e-6 * np.max(np.abs(kz)))  # refit, same path
    # a redesign predicted unstable is refused and the design in use stays, bit for bit
    import mslms.control.loop_analysis as la

    monkeypatch.setattr(la, "spectral_radius", lambda plant, ctrl: 1.5)
    mp.kernel.section("sp")[:] *= 3.0
    before = mp.kernel.section("Kz").copy()
    outcome = mp.refresh_from_online()
    assert outcome.startswith("rejected: predicted closed-loop spectral radius 1.5000")
    assert np.array_equal(mp.kernel.section("Kz"), before) and mp.design is not None


def test_every_line_at_the_end_is_measured_against_the_changed_plants_passive_level(bench_run):
    """``changes[-1].at_end``: the final window's lines against the control-off level of the plant as
    changed (the run's own passive_after record), recomputed here from the record with the shaft angle
    integrated from the recorded speed (not the references the summary reads it from)."""
    from mslms.metrics.orders import order_amplitudes
    from mslms.study.results import change_columns
    from mslms.testbed.evaluate import summarize
    from mslms.testbed.order_track import angle_from_speed

    _, r = bench_run
    s = summarize(r)
    end = s["changes"][-1]["at_end"]
    w = min(r.n_off // 2, (r.n_samples - r.n_off) // 2)
    theta = angle_from_speed(r.shaft_hz, r.control_hz)
    labels = list(end["attenuation_db"])
    assert {"1xGM", "2xGM"} <= set(labels)
    f0 = r.scene.excitation.shaft_hz
    orders = np.array([dict(r.lines)[lab] / f0 for lab in labels])
    amps = order_amplitudes(r.error[-w:], theta[-w:], orders, r.control_hz, with_floor=False)
    passive = r.passive_after["soft"]
    for i, lab in enumerate(labels):
        want = 20 * np.log10(passive[lab][0] / amps[i, 0])
        assert end["attenuation_db"][lab]["foot_force:z"] == pytest.approx(want, abs=0.01), lab
    above = [
        v["foot_force:z"]
        for lab, v in end["attenuation_db"].items()
        if v["foot_force:z"] < end["floor_db"][lab]["foot_force:z"] - 3.0
    ]
    assert end["worst_db"] == pytest.approx(min(above), abs=0.01)
    assert all(item.endswith(" foot_force:z") for item in end["raised"])
    cols = change_columns(s)
    assert cols["change_end_worst_db"] == end["worst_db"] and cols["change_end_raised"] == len(end["raised"])
    assert cols["change_recovered_s"] == s["changes"][-1]["recovered_after_s"]
