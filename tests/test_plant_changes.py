"""Changes of the running plant ([changes.NAME]): applied between two ticks, with the physics they say.

Oracles: after a change the bench's linearisation equals the closed form with the changed mass, stiffness or
damping (so the change really is in the dynamics); a run with a change at tick k records the same bits as
the run without it before k and differs after; the actuator gain scales the drive's effect exactly;
unknown targets and bad values are one-line errors before anything runs.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from mslms.metrics import sdof_force_transmissibility_semi_implicit
from mslms.plant import PlantError
from mslms.testbed.frequency_response import linear_frf
from mslms.testbed.scene import SceneError, load_scene
from mslms.testbed.testbed import Testbed

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "scenes" / "bench_strut.toml"
SHORT = [("sim.off_s", 0.1), ("sim.on_s", 0.2), ("sim.settle_s", 0.05), ("identification.duration_s", 0.3)]


def _change(name, **kw):
    return [(f"changes.{name}.{k}", v) for k, v in kw.items()]


@pytest.mark.parametrize(
    ("what", "target", "scale"),
    [("mass", "mass", 1.7), ("stiffness", "strut", 0.6), ("damping", "strut", 2.5)],
)
def test_a_change_moves_the_bench_response_as_the_closed_form_says(what, target, scale):
    tb = Testbed(load_scene(BENCH, [("sim.settle_s", 0.05)]).with_controller("off"))
    m0 = mujoco.MjModel.from_xml_path(str(tb.scene.model_path()))
    mass, k, c = float(m0.body_mass[m0.body("mass").id]), float(m0.tendon_stiffness[0]), float(m0.tendon_damping[0])
    plant = tb.plant()
    plant.apply_change(what, target, scale)
    mass, k, c = {"mass": (mass * scale, k, c), "stiffness": (mass, k * scale, c), "damping": (mass, k, c * scale)}[
        what
    ]
    f = np.geomspace(20.0, 500.0, 20)
    tb.plant = lambda *a, **kw: plant  # the changed plant, linearised as it is
    lin = linear_frf(tb, f)["mesh->foot_force:z"]
    exact = sdof_force_transmissibility_semi_implicit(f, mass, k, c, plant.dt)
    assert np.max(np.abs(20 * np.log10(np.abs(lin) / exact))) < 1e-3


def test_a_run_with_a_change_equals_the_plain_run_before_it_and_not_after():
    base = Testbed(load_scene(BENCH, SHORT)).run()
    changed = Testbed(load_scene(BENCH, SHORT + _change("c", at_s=0.15, what="stiffness", target="strut", scale=0.8)))
    changed._ident = [None]
    r = changed.run()
    k = round(0.15 * r.control_hz)
    assert np.array_equal(r.error[:k], base.error[:k])
    assert not np.array_equal(r.error[k : k + 5], base.error[k : k + 5])
    assert r.scene.to_dict()["changes"]["c"]["scale"] == 0.8


def test_the_actuator_gain_scales_the_drive_effect():
    tb = Testbed(load_scene(BENCH, SHORT))
    p1, p2 = tb.plant(), tb.plant()
    p2.apply_change("actuator_gain", "piezo", 0.5)
    probe = np.random.default_rng(0).standard_normal((200, 1))
    e1 = tb.loop(p1).run(200, probe=probe).error
    e2 = tb.loop(p2).run(200, probe=2 * probe).error
    assert np.allclose(e1, e2, rtol=1e-9, atol=1e-9 * np.abs(e1).max())


@pytest.mark.parametrize(
    ("over", "err", "match"),
    [
        (
            _change("c", at_s=1.0, what="mass", target="nowhere"),
            PlantError,
            r"no mass target 'nowhere'.*valid: bench_base, foot, mass|no mass target 'nowhere'.*valid:",
        ),
        (
            _change("c", at_s=1.0, what="colour"),
            SceneError,
            r"changes\.c\.what = 'colour' is invalid; must be one of mass",
        ),
        (_change("c", at_s=0.0, what="mass"), SceneError, r"changes\.c\.at_s = 0\.0 is invalid"),
        (_change("c", at_s=1.0, what="mass", scale=-1.0), SceneError, r"changes\.c\.scale = -1\.0 is invalid"),
    ],
)
def test_bad_changes_are_one_line_errors(over, err, match):
    with pytest.raises(err, match=match):
        Testbed(load_scene(BENCH, SHORT + over)).run()
