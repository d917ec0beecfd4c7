"""``mslms design`` and the unstable-feedback warning of ``mslms run`` (bench scene, shortened windows).

Bad input exits 2 with one line on stderr naming what is wrong; the prediction itself is checked against
a run of the same scene: the design's predicted change of each line equals what the run measures.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mslms.cli import main
from mslms.control import CONTROLLERS
from mslms.control import kernels as K
from mslms.testbed.scene import load_scene
from mslms.testbed.testbed import simulate

REPO = Path(__file__).resolve().parents[1]
BENCH = str(REPO / "scenes" / "bench_strut.toml")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SHORT = {"sim.off_s": 0.4, "sim.on_s": 0.6, "identification.duration_s": 0.3, "identification.fir_taps": 64}


def _sets(extra: dict | None = None) -> list[str]:
    out = []
    for k, v in {**SHORT, **(extra or {})}.items():
        out += ["--set", f"{k}={v}"]
    return out


def test_design_writes_json_and_figure_and_predicts_the_run(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["design", BENCH, "--controller", "mpsmc", "--out", str(out), *_sets()]) == 0
    text = capsys.readouterr().out
    assert "spectral radius" in text and "1xGM+1xS" in text
    assert (out / "design.png").read_bytes()[:8] == PNG_MAGIC
    data = json.loads((out / "design.json").read_text())
    assert data["controller"] == "mpsmc" and data["lam"] == 10.0  # the scene's tuning for mpsmc
    loop = data["loop"][data["prediction_model"]]
    assert loop["stable"] is True and 0.0 < loop["modulus_margin"] <= 1.0
    f = np.asarray(data["sensitivity"]["freq_hz"])
    assert f[0] == 0.0 and f[-1] == pytest.approx(data["control_hz"] / 2)
    # the run of the same scene measures what the design predicted, line by line
    run = tmp_path / "r"
    assert (
        main(["run", BENCH, "--controller", "mpsmc", "--out", str(run), "--no-figures", "--no-progress", *_sets()]) == 0
    )
    tones = {t["label"]: t for t in json.loads((run / "summary.json").read_text())["tones"]}
    m = data["prediction_model"]
    biggest = max(line["control_off_amplitude"]["foot_force:z"] for line in data["lines"])
    for line in data["lines"]:
        if line["control_off_amplitude"]["foot_force:z"] < 1e-2 * biggest:
            continue  # a weak line's measurement in these short windows is limited by the plant's transients
        measured = -tones[line["label"]]["attenuation_db"]["foot_force:z"]
        assert line["predicted_change_db"][m]["foot_force:z"] == pytest.approx(measured, abs=1.0), line["label"]


def test_design_auto_lam(tmp_path, capsys):
    out = tmp_path / "d"
    assert (
        main(["design", BENCH, "--controller", "mpsmc", "--auto-lam", "--no-figures", "--out", str(out), *_sets()]) == 0
    )
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("auto lam: ")
    data = json.loads((out / "design.json").read_text())
    assert data["auto_lam"] is True and f"{data['lam']:g}" in first
    assert data["loop"][data["prediction_model"]]["modulus_margin"] >= 0.5
    below = [t for t in data["lambda_search"] if t["lam"] < data["lam"]]
    assert below and all(t["modulus_margin"] < 0.5 for t in below)


@pytest.mark.parametrize("name", ["fxlms", "nope"])
def test_design_refuses_controllers_without_mpsmc_feedback(tmp_path, capsys, name):
    assert main(["design", BENCH, "--controller", name, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and name in err[0]
    have = [n for n, c in CONTROLLERS.items() if c.fb_law == K.FB_MPSMC]
    assert all(n in err[0] for n in have)
    assert not (tmp_path / "design.json").exists()


def test_design_refuses_a_scene_whose_controller_has_no_mpsmc(tmp_path, capsys):
    assert main(["design", BENCH, "--out", str(tmp_path)]) == 2  # the bench's controller is fxlms
    assert "fxlms" in capsys.readouterr().err


@pytest.mark.parametrize(("lam", "warns"), [(0.01, True), (10.0, False)])
def test_run_warns_when_mpsmc_feedback_is_predicted_unstable(capsys, lam, warns):
    scene = load_scene(BENCH, [(k, v) for k, v in {**SHORT, "sim.on_s": 0.1}.items()])
    result = simulate(scene.with_controller("mpsmc", lam=lam))  # what `mslms run` calls
    assert result.n_samples > result.n_off  # the run goes on
    err = [ln for ln in capsys.readouterr().err.splitlines() if "warning" in ln]
    assert len(err) == int(warns)
    if warns:
        assert f"lam={lam:g}" in err[0] and "spectral radius" in err[0] and "mslms design" in err[0]
        assert "--auto-lam" in err[0]


def test_design_of_synchronised_lines_reports_the_loop_at_every_speed_of_its_schedule(tmp_path, capsys):
    """bench with a 25 -> 30 Hz ramp and MPSM-LMS's lines synchronised to the tachometer: design.json's
    ``over_speed`` has one entry per row of the gain schedule (0.. 1.2 x, 9 speeds), the one at the nominal
    speed is the loop of the nominal design, and the CLI prints the worst case over the range."""
    out = tmp_path / "d"
    sets = {
        "controller.name": '"mpsm-lms"',
        "controller.predictor": '"lines"',
        "controller.line_sync": '"tach"',
        "excitation.speed": '"ramp"',
        "excitation.end_shaft_hz": 30.0,
    }
    assert main(["design", BENCH, "--out", str(out), *_sets(sets)]) == 0
    text = capsys.readouterr().out
    assert "over the speed range 1-1.2 x nominal (9 frozen speeds" in text
    data = json.loads((out / "design.json").read_text())
    speeds = data["over_speed"]
    np.testing.assert_allclose([s["speed_ratio"] for s in speeds], np.linspace(1.0, 1.2, 9), rtol=0, atol=1e-9)
    nominal = data["loop"][data["prediction_model"]]
    assert speeds[0]["spectral_radius"] == pytest.approx(nominal["spectral_radius"], abs=1e-8)
    assert speeds[0]["modulus_margin"] == pytest.approx(nominal["modulus_margin"], abs=1e-6)
    # the loop does change with the speed (the slowest pole is the path model's own, which it does not move)
    assert len({s["modulus_margin"] for s in speeds}) == len(speeds)
    assert all(s["spectral_radius"] < 1.0 for s in speeds)


def test_design_predicts_an_accessory_line_and_the_run_measures_it(tmp_path, capsys):
    """bench + an accessory line at 180 Hz (no shaft order), MPSM-LMS's lines law: design.json lists it with
    ``order`` null and a predicted change, and the run of the same scene measures that change within 1 dB."""
    sets = {"excitation.accessory_hz": "[180.0]", "excitation.accessory_n": "[30.0]"}
    out = tmp_path / "d"
    assert main(["design", BENCH, "--controller", "mpsm-lms", "--out", str(out), *_sets(sets)]) == 0
    assert "acc1" in capsys.readouterr().out
    line = next(x for x in json.loads((out / "design.json").read_text())["lines"] if x["label"] == "acc1")
    assert line["order"] is None and line["freq_hz"] == 180.0 and not line["referenced"]
    run = tmp_path / "r"
    argv = ["run", BENCH, "--controller", "mpsm-lms", "--out", str(run), "--no-figures", "--no-progress"]
    assert main([*argv, *_sets(sets)]) == 0
    tone = next(t for t in json.loads((run / "summary.json").read_text())["tones"] if t["label"] == "acc1")
    m = json.loads((out / "design.json").read_text())["prediction_model"]
    assert line["predicted_change_db"][m]["foot_force:z"] == pytest.approx(
        -tone["attenuation_db"]["foot_force:z"], abs=1.0
    )
