"""The testbed's Python API (:mod:`mslms.api`): the README's example block, run as it stands on a shortened
scene, gives the documented summary keys, records of the right shapes and the files ``mslms run`` writes;
:func:`mslms.api.load_scene` is the command line's router.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from mslms import api
from mslms.testbed.warm import WARM_UP_SCENE

REPO = Path(__file__).resolve().parents[1]
#: the keys of summary.json the README lists (``mslms run``) and the Run docstring repeats
SUMMARY_KEYS = {
    "scene",
    "controller",
    "diverged",
    "tones",
    "broadband_attenuation_db",
    "convergence_time_s",
    "effort",
    "sim",
}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
#: the warm-up scene's windows (a few seconds in all); the identification of the bench's own taps from 0.3 s
#: (the warm-up's 0.02 s and 4 taps leave mpsm-lms's model-internal loop unstable: refused before it runs)
SHORT = [*(kv for kv in WARM_UP_SCENE if not kv[0].startswith("identification.")), ("identification.duration_s", 0.3)]


def readme_example() -> str:
    """The first Python block of the README's "The testbed" subsection of "Python API"."""
    text = (REPO / "README.md").read_text()
    section = text.partition("\n## Python API\n")[2].partition("\n### The testbed\n")[2]
    block = re.search(r"```python\n(.*?)```", section, re.S)
    assert block, "README: no ```python block under ## Python API / ### The testbed"
    return block.group(1)


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    """The README block's namespace after running it in a fresh folder, every scene it loads shortened
    (:data:`SHORT` after the block's own overrides, so the short windows win)."""
    folder = tmp_path_factory.mktemp("notebook")
    real = api.load_scene

    def short(scene, overrides=None, controller=None):
        return real(scene, [*dict(overrides or {}).items(), *SHORT], controller)

    mp = pytest.MonkeyPatch()
    mp.setattr(api, "load_scene", short)
    mp.chdir(folder)
    namespace: dict = {}
    try:
        exec(compile(readme_example(), "README.md (Python API)", "exec"), namespace)
    finally:
        mp.undo()
    return namespace, folder


def test_the_readme_example_runs_and_gives_the_documented_summary(example):
    ns, _ = example
    run, scene = ns["run"], ns["scene"]
    assert isinstance(run, api.Run)
    assert SUMMARY_KEYS <= set(run.summary)
    assert run.summary["scene"] == "bench_strut" and run.summary["controller"] == "fxlms"
    assert scene.controller.params["mu"] == 2e-6 and scene.sim.on_s == dict(SHORT)["sim.on_s"]
    assert {"physics_hz", "control_hz", "duration_s", "wall_s", "realtime_factor"} <= set(run.summary["sim"])
    assert run.summary["tones"] and all("attenuation_db" in t for t in run.summary["tones"])
    assert "1xGM" in run.table()


def test_the_records_have_the_documented_shapes(example):
    ns, _ = example
    r = ns["run"].result
    s = r.scene
    n = r.n_samples
    fs = r.control_hz
    assert n == round((s.sim.off_s + s.sim.on_s) * fs) and r.n_off == round(s.sim.off_s * fs)
    assert r.error.shape == (n, len(s.plant.error_sensors)) and r.drive.shape == (n, len(s.plant.actuators))
    assert r.monitor.shape[1] == len(s.plant.monitor_sensors)
    assert r.reference.shape[0] == n and r.excitation_n.shape == (n,) and r.shaft_hz.shape == (n,)
    m, refs, taps = r.weights.shape[1:]
    assert (m, taps) == (len(s.plant.actuators), s.controller.params["taps"]) and refs == r.reference.shape[1]
    assert np.all(np.isfinite(r.error))


def test_save_writes_what_mslms_run_writes_and_load_run_reads_it_back(example):
    ns, folder = example
    out = folder / "results" / "notebook"
    for name in ("result.npz", "scene.json", "summary.json", "spectra.png", "switch_on.png", "drive.png"):
        assert (out / name).is_file(), name
    assert (out / "spectra.png").read_bytes()[:8] == PNG_MAGIC
    run, again = ns["run"], ns["again"]
    assert again.summary == json.loads(json.dumps(run.summary))
    assert json.loads((out / "scene.json").read_text()) == json.loads(json.dumps(run.scene.to_dict()))
    np.testing.assert_array_equal(again.result.error, run.result.error)
    np.testing.assert_array_equal(again.result.drive, run.result.drive)


def test_the_comparison_has_one_run_per_controller_and_its_figures(example):
    ns, folder = example
    comparison = ns["comparison"]
    assert list(comparison.results) == ["off", "fxlms", "mpsm-lms"] == list(comparison.summaries)
    for name in comparison.results:
        one = comparison[name]
        assert one.summary["controller"] == name and SUMMARY_KEYS <= set(one.summary)
        assert one.result.error.shape == ns["run"].result.error.shape
    assert "mpsm-lms" in comparison.table()
    figures = list((folder / "results" / "notebook-compare").glob("*.png"))
    assert figures and all(p.read_bytes()[:8] == PNG_MAGIC for p in figures)


def test_save_refuses_another_scene_s_folder(example, tmp_path):
    ns, _ = example
    (tmp_path / "summary.json").write_text(json.dumps({"scene": "another"}))
    with pytest.raises(ValueError, match="another"):
        ns["run"].save(tmp_path, figures=False)
    ns["run"].save(tmp_path, figures=False, overwrite=True)
    assert json.loads((tmp_path / "summary.json").read_text())["scene"] == "bench_strut"


def test_load_scene_is_the_command_line_s_router():
    """A dict or pairs, a name or a path, with a controller: what ``--set`` and ``--controller`` resolve."""
    from mslms.testbed.scene import load_scene

    sets = {"controller.online_path": "cleaned", "controller.mu": 1e-6, "sim.seed": 3}
    mine = api.load_scene("bench_strut", sets, controller="nlms")
    theirs = load_scene("bench_strut", list(sets.items()), "nlms")
    assert mine.to_dict() == theirs.to_dict()
    by_path = api.load_scene(REPO / "scenes" / "bench_strut.toml", list(sets.items()), "nlms").to_dict()
    assert {k: v for k, v in by_path.items() if k != "scene"} == {
        k: v for k, v in mine.to_dict().items() if k != "scene"
    }
    assert mine.controller.name == "nlms" and mine.controller.online_path == "cleaned"
    assert mine.controller.params["mu"] == 1e-6
    assert api.load_scene("bench_strut").to_dict() == load_scene("bench_strut").to_dict()
