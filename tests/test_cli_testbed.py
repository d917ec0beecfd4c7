"""The testbed commands of the command line (run, compare, transmissibility, identify, list): what they write,
what they print, and their exit codes (bad input: 2 with one line on stderr; divergence: 0, or 3 with
--strict).

Most calls go through ``mslms.cli.main`` in-process (fast); two go through ``python -m mslms.cli`` to check the
real entry point.  Runs use the bench scene with shortened windows.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mslms.cli import main
from mslms.control import CONTROLLERS
from mslms.testbed.evaluate import summarize
from mslms.testbed.results import SimResult
from mslms.testbed.scene import SceneError, load_scene

REPO = Path(__file__).resolve().parents[1]
BENCH = str(REPO / "scenes" / "bench_strut.toml")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SHORT = {"sim.off_s": 0.1, "sim.on_s": 0.2, "sim.settle_s": 0.1, "identification.duration_s": 0.3}


def _sets(extra: dict | None = None) -> list[str]:
    out = []
    for k, v in {**SHORT, **(extra or {})}.items():
        out += ["--set", f"{k}={v}"]
    return out


def _png(p: Path) -> bool:
    return p.is_file() and p.read_bytes()[:8] == PNG_MAGIC


def _no_temp_files(folder: Path) -> bool:
    return not [p for p in folder.iterdir() if p.name.startswith(".")]


def _cli(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run(
        [sys.executable, "-m", "mslms.cli", *args], capture_output=True, text=True, cwd=REPO, env=env, timeout=120
    )


# ---- run -----------------------------------------------------------------------------------------------
def test_run_writes_result_summary_scene_and_figures(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["run", BENCH, "--out", str(out), "--no-progress", *_sets()])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    for name in ("result.npz", "summary.json", "scene.json"):
        assert (out / name).is_file(), name
    for name in ("spectra.png", "switch_on.png", "drive.png", "weights.png"):
        assert _png(out / name), name
    assert _no_temp_files(out)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scene"] == "bench_strut" and summary["controller"] == "fxlms" and summary["diverged"] is False
    # summary.json is the summary of the saved result
    assert summary == json.loads(json.dumps(summarize(SimResult.load(out))))
    # scene.json is the resolved scene, overrides included
    scene = load_scene(BENCH, list(SHORT.items()))
    assert json.loads((out / "scene.json").read_text()) == json.loads(json.dumps(scene.to_dict()))
    # the attenuation table is printed
    assert "1xGM" in cap.out and "2xGM" in cap.out and "DIVERGED" not in cap.out


def test_run_with_controller_override(tmp_path, capsys):
    out = tmp_path / "off"
    rc = main(["run", BENCH, "--controller", "off", "--out", str(out), "--no-progress", "--no-figures", *_sets()])
    assert rc == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"] == "off" and summary["diverged"] is False
    assert not list(out.glob("*.png"))
    r = SimResult.load(out)
    assert not np.any(r.drive)  # control off: no drive at all


# ---- compare -------------------------------------------------------------------------------------------
def test_compare_writes_both_controllers(tmp_path, capsys):
    out = tmp_path / "cmp"
    rc = main(["compare", BENCH, "--controllers", "off,fxlms", "--out", str(out), "--no-progress", *_sets()])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    data = json.loads((out / "compare.json").read_text())
    assert data["scene"] == "bench_strut"
    assert list(data["controllers"]) == ["off", "fxlms"]
    for name, s in data["controllers"].items():
        assert s["controller"] == name and s["diverged"] is False
    att = {
        n: {t["label"]: t["attenuation_db"]["foot_force:z"] for t in s["tones"]} for n, s in data["controllers"].items()
    }
    assert att["fxlms"]["1xGM"] >= 30.0 and att["fxlms"]["2xGM"] >= 30.0
    # control off: the same tone in both windows (the carriers are steady; only the sidebands move)
    assert abs(att["off"]["1xGM"]) < 1.0 and abs(att["off"]["2xGM"]) < 1.0
    assert _png(out / "compare_spectra.png") and _png(out / "compare_tones.png")
    assert _no_temp_files(out)
    assert "off" in cap.out and "fxlms" in cap.out


# ---- transmissibility ----------------------------------------------------------------------------------
def test_transmissibility_writes_passive_and_controlled(tmp_path, capsys):
    out = tmp_path / "tr"
    rc = main(
        [
            "transmissibility",
            BENCH,
            "--out",
            str(out),
            "--no-progress",
            *_sets({"transmissibility.duration_s": 1.0, "transmissibility.nperseg": 2048}),
        ]
    )
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    data = json.loads((out / "transmissibility.json").read_text())
    f = np.asarray(data["freq_hz"])
    assert f.size > 10 and np.all(np.diff(f) > 0) and f[-1] <= load_scene(BENCH).transmissibility.fmax_hz
    assert data["paths"]
    for label, p in data["paths"].items():
        assert len(p["passive"]) == f.size and len(p["controlled"]) == f.size, label
        assert np.all(np.isfinite(p["passive"])) and np.all(np.isfinite(p["controlled"]))
    passive = np.asarray(data["paths"]["mesh->foot_force:z"]["passive"])
    # the 100.7 Hz strut resonance (sqrt(k/m)/2pi of the bench) is the peak, well above 1
    assert abs(f[np.argmax(passive)] - 100.66) < 3 * (f[1] - f[0]) and passive.max() > 5.0
    assert data["diverged"] is False
    assert _png(out / "transmissibility.png")
    assert _no_temp_files(out)


def test_transmissibility_passive_only(tmp_path, capsys):
    out = tmp_path / "tr"
    rc = main(
        [
            "transmissibility",
            BENCH,
            "--controller",
            "off",
            "--out",
            str(out),
            "--no-figures",
            *_sets({"transmissibility.duration_s": 0.5, "transmissibility.nperseg": 1024}),
        ]
    )
    assert rc == 0, capsys.readouterr().err
    data = json.loads((out / "transmissibility.json").read_text())
    for p in data["paths"].values():
        assert len(p["passive"]) == len(data["freq_hz"]) and p["controlled"] is None


# ---- identify ------------------------------------------------------------------------------------------
def test_identify_writes_json_and_npz(tmp_path, capsys):
    out = tmp_path / "id"
    rc = main(["identify", BENCH, "--out", str(out), *_sets()])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    data = json.loads((out / "identification.json").read_text())
    scene = load_scene(BENCH)
    assert data["scene"] == "bench_strut" and data["control_hz"] == 10000.0
    assert data["fir_taps"] == scene.identification.fir_taps
    assert set(data["fir_fit_db"]) == {"foot_force:z"} and set(data["arx_fit_db"]) == {"foot_force:z"}
    assert data["linearization"]["stable"] is True and data["linearization"]["max_abs_eig"] < 1.0
    # the bench's one mode: fn = sqrt(k/m)/2pi = 100.66 Hz, zeta = c/(2 sqrt(k m)) = 0.05
    modes = data["linearization"]["modes"]
    assert any(abs(m["freq_hz"] - 100.66) < 0.5 and abs(m["zeta"] - 0.05) < 0.005 for m in modes), modes
    with np.load(out / "identification.npz") as z:
        assert z["fir"].shape == (1, 1, scene.identification.fir_taps)
        assert np.all(np.isfinite(z["fir"]))
        assert float(z["control_hz"]) == 10000.0 and float(z["physics_hz"]) == 20000.0
        nx = z["A"].shape[0]
        assert z["A"].shape == (nx, nx) and z["B"].shape[0] == nx and z["C"].shape[1] == nx
    assert _png(out / "identification.png")
    assert _no_temp_files(out)


# ---- list ----------------------------------------------------------------------------------------------
def test_list_prints_scenes_models_controllers(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for p in sorted((REPO / "scenes").glob("*.toml")):
        assert f"\n  {p.stem} " in out  # by the name `mslms run NAME` takes
    for p in sorted((REPO / "models").glob("*.xml")):
        assert p.name in out
    for name in CONTROLLERS:
        assert name in out


def test_run_finds_a_shipped_scene_by_name_and_controller_overrides_apply_to_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no scenes/ folder here: the name is the shipped scene's
    args = [
        "run",
        "bench_strut",
        "--controller",
        "mpsmc",
        "--set",
        "controller.lam=50",
        "--set",
        "sim.on_s=0.2",
        "--out",
        "r",
        "--no-figures",
        "--no-progress",
    ]
    assert main(args) == 0
    saved = json.loads((tmp_path / "r" / "scene.json").read_text())
    assert saved["scene"]["name"] == "bench_strut"
    assert saved["controller"]["name"] == "mpsmc" and saved["controller"]["lam"] == 50


def test_unknown_scene_name_lists_the_shipped_ones(capsys):
    assert main(["run", "no_such_scene", "--out", "x"]) == 2
    err = capsys.readouterr().err.strip()
    assert "no_such_scene" in err and "bench_strut" in err and "\n" not in err


def test_list_through_the_module_entry_point():
    res = _cli("list")
    assert res.returncode == 0, res.stderr
    assert "\n  bench_strut " in res.stdout and "bench_strut.xml" in res.stdout
    assert "fxlms" in res.stdout


# ---- bad input -----------------------------------------------------------------------------------------
BAD = {
    "missing_scene": ["run", "scenes/no_such_scene.toml"],
    "unknown_set_key": ["run", BENCH, "--set", "sim.no_such_key=1"],
    "unknown_set_section": ["run", BENCH, "--set", "simulation.off_s=0.1"],
    "set_without_value": ["run", BENCH, "--set", "sim.off_s"],
    "bad_value_type": ["run", BENCH, "--set", "sim.off_s=fast"],
    "bad_value_range": ["run", BENCH, "--set", "sim.control_divider=0"],
    "bad_controller_param": ["run", BENCH, "--set", "controller.mu=-1"],
    "unknown_controller": ["run", BENCH, "--controller", "bogus"],
    "unknown_compare_controller": ["compare", BENCH, "--controllers", "off,bogus"],
    "unknown_transmissibility_controller": ["transmissibility", BENCH, "--controller", "bogus"],
    "identify_missing_scene": ["identify", "scenes/no_such_scene.toml"],
    "bad_sensor_name": ["run", BENCH, "--set", 'plant.error_sensors=["nope:z"]'],
}


@pytest.mark.parametrize("args", BAD.values(), ids=BAD.keys())
def test_bad_input_exits_2_with_one_line(args, tmp_path, capsys):
    rc = main([*args, "--out", str(tmp_path / "out"), "--no-progress", "--no-figures"])
    cap = capsys.readouterr()
    assert rc == 2
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1, cap.err
    assert "Traceback" not in cap.err and "Traceback" not in cap.out
    assert not (tmp_path / "out").exists()  # nothing written


def test_bad_input_messages_name_the_problem(tmp_path, capsys):
    main(["run", BENCH, "--set", "sim.no_such_key=1", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert "sim.no_such_key" in err and "off_s" in err  # names the key and the valid ones
    main(["run", BENCH, "--controller", "bogus", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert "bogus" in err and "fxlms" in err
    main(["run", "scenes/no_such_scene.toml", "--out", str(tmp_path)])
    assert "no_such_scene.toml" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args",
    [["run", "scenes/no_such_scene.toml"], ["run", BENCH, "--controller", "bogus"]],
    ids=["missing_scene", "bad_controller"],
)
def test_bad_input_through_the_module_entry_point(args, tmp_path):
    res = _cli(*args, "--out", str(tmp_path / "out"), "--no-progress")
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "Traceback" not in res.stderr


@pytest.mark.parametrize(
    "args",
    [
        ["transmissibility", BENCH, "--controller", "bogus"],
        ["run", BENCH, "--controller", "bogus"],
        ["compare", BENCH, "--controllers", "off,bogus"],
    ],
    ids=["transmissibility", "run", "compare"],
)
def test_bad_controller_is_rejected_before_any_simulation(args, tmp_path, capsys, monkeypatch):
    """A wrong name must not cost a full measurement first (``compare`` validates every name up front; the
    transmissibility command should too)."""
    import mslms.testbed.testbed
    import mslms.testbed.transmissibility

    calls = []

    def spy(*a, **k):
        calls.append(a)
        raise AssertionError("simulated before the input was validated")

    monkeypatch.setattr(mslms.testbed.transmissibility, "measure", spy)
    monkeypatch.setattr(mslms.testbed.testbed, "simulate", spy)
    rc = main([*args, "--out", str(tmp_path / "out"), "--no-progress", "--no-figures"])
    capsys.readouterr()
    assert rc == 2 and not calls


# ---- divergence ----------------------------------------------------------------------------------------
def test_diverging_run_exits_0_and_reports_it(tmp_path, capsys):
    out = tmp_path / "div"
    rc = main(["run", BENCH, "--out", str(out), "--no-progress", "--no-figures", *_sets({"controller.mu": 1e-3})])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "DIVERGED" in cap.out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["diverged"] is True
    assert summary["divergence"]["reason"] and summary["divergence"]["time_s"] > 0


def test_diverging_run_exits_3_with_strict(tmp_path, capsys):
    out = tmp_path / "div"
    rc = main(
        ["run", BENCH, "--strict", "--out", str(out), "--no-progress", "--no-figures", *_sets({"controller.mu": 1e-3})]
    )
    cap = capsys.readouterr()
    assert rc == 3
    assert "DIVERGED" in cap.out
    assert json.loads((out / "summary.json").read_text())["diverged"] is True  # still written


def test_converging_run_exits_0_with_strict(tmp_path, capsys):
    rc = main(["run", BENCH, "--strict", "--out", str(tmp_path), "--no-progress", "--no-figures", *_sets()])
    assert rc == 0, capsys.readouterr().err


def test_tuning_overrides_reach_the_compared_controller(tmp_path):
    scene = load_scene(BENCH, [("controller.tuning.mpsm-lms.lam", 0.5)])
    assert scene.with_controller("mpsm-lms").controller.params["lam"] == 0.5
    with pytest.raises(SceneError, match=r"controller\.tuning\.NAME\.KEY"):
        load_scene(BENCH, [("controller.tuning.lam", 0.5)])


def test_saved_scene_finds_the_model_beside_its_own_scene_from_anywhere(tmp_path, monkeypatch):
    """A scene whose model sits next to it; its run's scene.json, rerun from another folder, still finds it."""
    own = tmp_path / "own"
    own.mkdir()
    (own / "m.xml").write_text((REPO / "models" / "bench_strut.xml").read_text())
    (own / "s.toml").write_text(
        (REPO / "scenes" / "bench_strut.toml")
        .read_text()
        .replace('model = "models/bench_strut.xml"', 'model = "m.xml"')
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    quick = ["--set", "sim.on_s=0.1", "--set", "sim.off_s=0.1", "--no-figures", "--no-progress"]
    assert main(["run", str(own / "s.toml"), "--controller", "off", "--out", "a", *quick]) == 0
    saved = json.loads((elsewhere / "a" / "scene.json").read_text())
    assert saved["scene"]["path"] == str((own / "s.toml").resolve())
    assert main(["run", str(elsewhere / "a" / "scene.json"), "--out", "b", *quick]) == 0


@pytest.mark.parametrize("cmd", ["run", "compare", "identify", "transmissibility", "design"])
def test_bad_out_is_refused_before_any_work(tmp_path, monkeypatch, capsys, cmd):
    import mslms.testbed.testbed as tbm

    def no_work(*a, **k):
        raise AssertionError("work started before --out was checked")

    monkeypatch.setattr(tbm.Testbed, "run", no_work)
    monkeypatch.setattr(tbm.Testbed, "identification", property(no_work))
    a_file = tmp_path / "taken"
    a_file.write_text("keep me")
    for out in (a_file, a_file / "sub"):
        assert main([cmd, str(BENCH), "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert "--out" in err and str(a_file) in err and "\n" not in err
    assert a_file.read_text() == "keep me"


def test_a_run_that_cannot_fit_in_memory_is_refused_in_one_line(tmp_path, capsys):
    assert main(["run", str(BENCH), "--set", "sim.on_s=1e9", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "sim.on_s" in err and "GiB" in err and "\n" not in err
    assert not (tmp_path / "o").exists()


def test_compare_runs_the_scenes_variants_by_default_and_a_variant_runs_by_name(monkeypatch, tmp_path):
    """``mslms compare`` without --controllers: the six algorithms then the scene's variants (gearbox_mesh's
    fxlms-all, every line referenced); ``--controller fxlms-all`` runs the variant's scene."""
    from mslms.testbed.testbed import Testbed

    seen = {}

    class Stop(Exception):
        pass

    def fake_compare(self, names, **kw):
        seen["names"] = list(names)
        seen["scenes"] = {n: self.with_controller(n).scene for n in names}
        raise Stop

    monkeypatch.setattr(Testbed, "compare", fake_compare)
    mesh = str(REPO / "scenes" / "gearbox_mesh.toml")
    with pytest.raises(Stop):
        main(["compare", mesh, "--out", str(tmp_path / "c"), "--no-progress"])
    assert seen["names"] == ["off", "lms", "fxlms", "sm-lms1", "sm-lms2", "mpsm-lms", "fxlms-all"]
    fa = seen["scenes"]["fxlms-all"]
    assert fa.controller.name == "fxlms" and fa.reference.all_lines and len(fa.reference_orders) == 15
    assert not seen["scenes"]["fxlms"].reference.all_lines
    monkeypatch.setattr(Testbed, "run", lambda self, **kw: (_ for _ in ()).throw(Stop(self.scene)))
    with pytest.raises(Stop) as stopped:
        main(["run", mesh, "--controller", "fxlms-all", "--out", str(tmp_path / "r"), "--no-progress"])
    assert stopped.value.args[0].reference.all_lines
    assert main(["run", mesh, "--controller", "fxlms-most", "--out", str(tmp_path / "x")]) == 2


def test_progress_bars_only_on_a_terminal_unless_asked(tmp_path, capsys):
    """stderr captured (not a terminal): a run writes no progress bar; --progress forces one; --quiet and
    --progress together are a usage error (exit 2, one line)."""
    base = ["run", BENCH, "--controller", "fxlms", "--no-figures", *_sets()]
    assert main([*base, "--out", str(tmp_path / "a")]) == 0
    quiet = capsys.readouterr()
    assert "tick/s" not in quiet.err and "\r" not in quiet.err
    assert "attenuation" in quiet.out or "1xGM" in quiet.out  # the summary lines stay
    assert main([*base, "--out", str(tmp_path / "b"), "--progress"]) == 0
    assert "tick/s" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:
        main([*base, "--out", str(tmp_path / "c"), "--progress", "--quiet"])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not allowed with argument" in err[0]


@pytest.mark.parametrize("sig, code", [("SIGTERM", 143), ("SIGHUP", 129)])
def test_a_stop_signal_ends_a_run_as_ctrl_c_does(tmp_path, sig, code):
    """A 600 s bench run streams its records to scratch files; SIGTERM (a scheduler, a Dask nanny) or SIGHUP
    while it runs: exit 128 + the signal, one line on stderr, the scratch folder removed, nothing in --out."""
    import signal
    import time

    scratch = tmp_path / "tmp"
    scratch.mkdir()
    env = dict(os.environ, TMPDIR=str(scratch))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mslms.cli", "run", BENCH, "--set", "sim.on_s=600", "--out", str(out), "--no-figures"],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        t0 = time.monotonic()
        while not any(scratch.glob("mslms-records-*/*")):  # the run is under way and has written scratch
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() - t0 < 90, "the run never started streaming its records"
            time.sleep(0.2)
        proc.send_signal(getattr(signal, sig))
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == code, err
    assert err.strip().splitlines()[-1] == f"mslms: stopped by {sig}"
    assert not list(scratch.iterdir()), list(scratch.rglob("*"))
    assert not (out / "summary.json").exists() and not (out / "result.npz").exists()


def test_an_output_folder_in_use_by_a_live_process_is_refused_and_a_stale_lock_taken_over(tmp_path, capsys):
    """The lock of --out held by a live process (a child that sleeps): exit 2, one line naming the folder and
    the process, nothing written; held by a process that is gone: taken over, the run goes on, and its lock
    is removed at the end."""
    from mslms.core.atomic import OutputLock

    out = tmp_path / "o"
    argv = ["run", BENCH, "--controller", "off", "--no-figures", "--out", str(out), *_sets()]
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        lock = OutputLock(out)
        lock.file.write_text(f"{sleeper.pid}\n{out}\n")
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"in use by another mslms process (pid {sleeper.pid}" in err[0], err
        assert not out.exists()
    finally:
        sleeper.kill()
        sleeper.wait()
    assert main(argv) == 0  # the sleeper is gone: its lock is stale
    assert (out / "summary.json").exists() and not lock.file.exists()
