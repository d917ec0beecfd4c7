"""gearbox_plant_change held to what it is for (the targets of online path identification), not to numbers
copied from a run:

* with the path model fixed, the change breaks FxLMS: the run diverges after the change, and says so;
* with online identification (the scene's default), every referenced line is back to 30 dB at every foot
  within 2 s of the change and stays there, nothing diverges, the model's error at every referenced line
  ends below -20 dB (against the changed plant's impulse response), and the auxiliary noise, scheduled
  down, costs at most 3 dB at any foot at the end;
* the actuator supervisor isolates no stack: the heavier deck reshapes every column of the path but keeps
  its level within a few dB.

One run of the scene with online identification serves every check of it (the longest scene of the suite).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mslms.control.actuator_health import ISOLATE_DB
from mslms.testbed.evaluate import summarize
from mslms.testbed.scene import load_scene
from mslms.testbed.testbed import Testbed

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "gearbox_plant_change.toml"
pytestmark = pytest.mark.slow  # the scene's acceptance checks: two 5 s runs of the gearbox


def _summary(overrides=()):
    return summarize(Testbed(load_scene(SCENE, list(overrides))).run())


@pytest.fixture(scope="module")
def online_run():
    return Testbed(load_scene(SCENE)).run()


@pytest.fixture(scope="module")
def online(online_run):
    return summarize(online_run)


def test_a_fixed_model_diverges_after_the_change_and_the_run_says_so():
    s = _summary([("controller.online_path", "off")])
    assert s["diverged"]
    change_s = s["changes"][0]["at_s"]
    assert change_s < s["divergence"]["time_s"] < change_s + 2.0
    assert s["changes"][0]["recovered_after_s"] is None


def test_online_identification_brings_every_line_back_within_2_s(online):
    assert not online["diverged"]
    (c,) = online["changes"]
    assert c["recovered_after_s"] is not None and c["recovered_after_s"] <= 2.0, c["recovered_after_s"]
    after = c["attenuation_after_db"]  # 2 s after the change, against the changed plant's passive level
    assert set(after) == {"1xGM", "1xGM-1xS", "1xGM+1xS"}
    worst = min(min(per_foot.values()) for per_foot in after.values())
    assert worst >= 30.0, after


def test_the_noise_is_scheduled_down_to_at_most_3_db_at_the_feet(online):
    end = online["online_path"]["at_end"]
    assert end["noise_v"] < 0.5 * online["online_path"]["noise_v_full"]
    assert max(end["noise_cost_db"].values()) <= 3.0, end["noise_cost_db"]


def test_the_model_ends_below_minus_20_db_at_every_referenced_line(online):
    end = online["online_path"]["at_end"]["modelling_error_db"]
    assert set(end) == {"1xGM", "1xGM-1xS", "1xGM+1xS"}
    assert max(end.values()) < -20.0, end
    (refit,) = online["online_path"]["refits"]  # one identification, after the change, solved on its record
    assert 2.5 < refit["by_s"] < 4.5 and refit["samples"] > 2 * (4 * 512 + 6), refit


def test_the_plant_change_isolates_no_stack(online_run):
    """The column gains along the old model fall to about 0.3, but their levels stay within a few dB of the
    offline ones: well above the isolation threshold."""
    r = online_run
    assert r.actuator_health and not any(h["isolations"] for h in r.actuator_health)
    levels = np.array(r.online["actuator_paths"]["level_db"], dtype=float)
    assert np.min(levels) > ISOLATE_DB + 3.0
