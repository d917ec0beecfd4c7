"""``mslms sweep``: points (grids, seeded draws, ids), up-front validation (exit 2, one line, nothing written),
real sweeps on a local Dask cluster and on a `dask scheduler` / `dask worker` pair, resume, failed and
diverged points, Ctrl-C; the oracle: a point's summary equals a plain in-process run of the same overrides.

Runs use the bench scene with shortened windows.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mslms.cli import main
from mslms.study.results import load_done, point_row, store
from mslms.study.sweep import Axis, Distribution, Point, SceneSource, Study, point_scene, validate

REPO = Path(__file__).resolve().parents[1]
BENCH = str(REPO / "scenes" / "bench_strut.toml")
SHORT = {"sim.off_s": 0.1, "sim.on_s": 0.2, "sim.settle_s": 0.1, "identification.duration_s": 0.3}


def _sets(extra: dict | None = None) -> list[str]:
    out = []
    for k, v in {**SHORT, **(extra or {})}.items():
        out += ["--set", f"{k}={v}"]
    return out


def _env() -> dict:
    return dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def _plain_run(overrides: list[tuple[str, object]], controller: str | None = None) -> dict:
    """What ``mslms run BENCH [--controller C] --set ...`` summarises, in this process."""
    from mslms.testbed.evaluate import summarize
    from mslms.testbed.scene import load_scene
    from mslms.testbed.testbed import Testbed

    scene = load_scene(BENCH, overrides)
    if controller is not None:
        scene = scene.with_controller(controller)
    return json.loads(json.dumps(summarize(Testbed(scene).run())))


def _same_run(a: dict, b: dict) -> None:
    """Two summaries of the same run: the attenuation, divergence and effort to the bit; every other number
    to 1e-12 (a worker process runs its BLAS on one thread: the identification's fit score may differ in the
    last bit); wall times aside."""
    for key in ("tones", "broadband_attenuation_db", "diverged", "divergence", "effort", "convergence_time_s"):
        assert a[key] == b[key], key

    def close(x, y, where):
        if isinstance(x, dict):
            assert isinstance(y, dict) and set(x) == set(y), where
            for k in x:
                if where != "sim" or k not in ("wall_s", "realtime_factor"):
                    close(x[k], y[k], k if where == "" else where)
        elif isinstance(x, list):
            assert isinstance(y, list) and len(x) == len(y), where
            for u, v in zip(x, y, strict=True):
                close(u, v, where)
        elif isinstance(x, float):
            assert y == pytest.approx(x, rel=1e-12, abs=1e-12), where
        else:
            assert x == y, where

    close(a, b, "")


def _read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _no_temp_files(folder: Path) -> bool:
    return not [p for p in folder.rglob(".*")]


# ---- points ----------------------------------------------------------------------------------------------
def test_grid_is_the_cartesian_product_times_the_controllers():
    grids = ["plant.mass_scale=0.9,1.1", "plant.stiffness_scale=linspace(0.5,1.5,3)"]
    s = Study.parse(BENCH, grids, controllers="off,fxlms", fixed=[("sim.on_s", 0.2)])
    pts = s.points()
    assert s.n_points == len(pts) == 2 * 3 * 2
    assert [dict(p.overrides)["plant.stiffness_scale"] for p in pts[:6:2]] == [0.5, 1.0, 1.5]
    assert [p.controller for p in pts[:2]] == ["off", "fxlms"]
    assert all(dict(p.overrides)["sim.on_s"] == 0.2 for p in pts)
    combos = {
        (dict(p.overrides)["plant.mass_scale"], dict(p.overrides)["plant.stiffness_scale"], p.controller) for p in pts
    }
    assert len(combos) == len(pts)
    # ids: unique, stable across parses, independent of the order the overrides were given in
    assert len({p.id for p in pts}) == len(pts)
    again = Study.parse(BENCH, grids, controllers="off,fxlms", fixed=[("sim.on_s", 0.2)])
    assert [p.id for p in pts] == [p.id for p in again.points()]
    a = Point((("plant.mass_scale", 0.9), ("sim.on_s", 0.2)), "fxlms")
    b = Point((("sim.on_s", 0.2), ("plant.mass_scale", 0.9)), "fxlms")
    assert a.id == b.id != Point(a.overrides, "off").id != Point(a.overrides).id


def test_grid_values_are_toml_values_and_brackets_do_not_split():
    ax = Axis.parse("excitation.harmonic_amplitudes_n=[200, 60],[100.0,30.0]")
    assert ax.values == ([200, 60], [100.0, 30.0])
    assert Axis.parse("controller.predictor=lines,ar").values == ("lines", "ar")
    assert Axis.parse("controller.filtered_reference=true,false").values == (True, False)
    assert Axis.parse('scene.description="a, b",c').values == ("a, b", "c")


def test_random_draws_are_seeded_and_in_range():
    r = ["plant.mass_scale=uniform(0.8,1.2)", "plant.stiffness_scale=loguniform(0.5,2)", "sim.seed=randint(3,5)"]
    pts = Study.parse(BENCH, randoms=r, samples=400, seed=7).points()
    again = Study.parse(BENCH, randoms=r, samples=400, seed=7).points()
    other = Study.parse(BENCH, randoms=r, samples=400, seed=8).points()
    assert pts == again and pts != other
    m = np.array([dict(p.overrides)["plant.mass_scale"] for p in pts])
    k = np.array([dict(p.overrides)["plant.stiffness_scale"] for p in pts])
    seeds = [dict(p.overrides)["sim.seed"] for p in pts]
    assert 0.8 <= m.min() and m.max() < 1.2 and m.std() > 0.08  # uniform: std (b - a) / sqrt(12) = 0.115
    assert 0.5 <= k.min() and k.max() < 2.0 and abs(np.mean(np.log(k))) < 0.1  # log-uniform: symmetric in log
    assert set(seeds) == {3, 4, 5} and all(isinstance(s, int) for s in seeds)
    n = Distribution.parse("plant.mass_scale=normal(1,0.05)").draw(2000, 0)
    assert abs(np.mean(n) - 1) < 0.005 and abs(np.std(n) - 0.05) < 0.005
    # each key has its own stream: another random parameter leaves these draws as they were
    alone = Study.parse(BENCH, randoms=r[:1], samples=400, seed=7).points()
    assert [dict(p.overrides)["plant.mass_scale"] for p in alone] == m.tolist()


def test_grid_and_draws_combine_with_common_random_numbers():
    s = Study.parse(BENCH, ["plant.stiffness_scale=0.9,1.1"], ["plant.mass_scale=uniform(0.9,1.1)"], 3, 0)
    pts = s.points()
    assert len(pts) == 6
    draws = [[dict(p.overrides)["plant.mass_scale"] for p in pts[i : i + 3]] for i in (0, 3)]
    assert draws[0] == draws[1]


def test_validation_builds_each_point_as_run_does_without_loading_mujoco():
    code = (
        "import sys; from mslms.study.sweep import Study, SceneSource, validate; "
        f"s = Study.parse({BENCH!r}, ['plant.mass_scale=0.9,1.1', 'controller.mu=1e-6,2e-6'], "
        "controllers='fxlms,nlms'); "
        f"scenes = validate(s, SceneSource.read({BENCH!r}), s.points()); "
        "print(len(scenes), scenes[1].controller.name, scenes[1].controller.params['mu'], 'mujoco' in sys.modules)"
    )
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, env=_env(), timeout=120
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["8", "nlms", "1e-06", "False"]
    # the scene of a point is the scene `mslms run --controller nlms --set ...` runs
    from mslms.testbed.scene import load_scene

    src = SceneSource.read(BENCH)
    mine = point_scene(src, [("plant.mass_scale", 0.9), ("controller.mu", 1e-6)], "nlms")
    theirs = load_scene(BENCH, [("plant.mass_scale", 0.9)]).with_controller("nlms", mu=1e-6)
    assert mine.to_dict() == theirs.to_dict()


# ---- bad input: exit 2, one line, nothing written -----------------------------------------------------------
@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--grid", "plant.mass=1,2"], ["--grid plant.mass", "unknown key plant.mass"]),
        (["--grid", "plant.mass_scale=1,-1"], ["--grid plant.mass_scale", "-1", "> 0"]),
        (["--grid", "sim.seed=1,2.5"], ["--grid sim.seed", "2.5", "integer"]),
        (["--grid", "plant.mass_scale="], ["--grid", "no values"]),
        (["--grid", "plant.mass_scale=1,,2"], ["--grid", "empty value"]),
        (["--grid", "plant.mass_scale=1,1"], ["repeated"]),
        (["--grid", "mass_scale=1,2"], ["--grid", "SECTION.KEY"]),
        (["--random", "plant.mass_scale=gauss(1,2)", "--samples", "3"], ["gauss", "uniform(A,B)", "normal"]),
        (["--random", "plant.mass_scale=uniform(1.2,0.8)", "--samples", "3"], ["A < B"]),
        (["--random", "plant.mass_scale=loguniform(0,2)", "--samples", "3"], ["0 < A < B"]),
        (["--random", "plant.mass_scale=uniform(0.8,1.2)"], ["--samples"]),
        (["--random", "plant.mass_scale=normal(1,3)", "--samples", "50"], ["--random plant.mass_scale", "> 0"]),
        (["--grid", "plant.mass_scale=1,2", "--samples", "3"], ["--samples", "--random"]),
        (["--grid", "plant.mass_scale=1,2", "--set", "plant.mass_scale=1"], ["already given"]),
        (["--controllers", "fxlms,nope"], ["--controllers nope", "'nope'", "fxlms"]),
        (["--controllers", "off", "--grid", "controller.mu=1e-6,2e-6"], ["--controllers off", "no parameters"]),
        ([], ["--grid", "--random", "--controllers"]),
        (["--grid", "plant.mass_scale=1,2", "--workers", "0"], ["--workers 0"]),
        (["--grid", "plant.mass_scale=1,2", "--scheduler", "tcp://127.0.0.1:1"], ["--scheduler tcp://127.0.0.1:1"]),
        (["--grid", "plant.mass_scale=1,2", "--scheduler", "127.0.0.1"], ["--scheduler", "tcp://HOST:PORT"]),
    ],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(args, words, tmp_path, capsys):
    out = tmp_path / "sweep"
    t0 = time.perf_counter()
    rc = main(["sweep", BENCH, "--out", str(out), "--no-progress", *args])
    cap = capsys.readouterr()
    assert rc == 2
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mslms: error: "), cap.err
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert not out.exists() and not list(tmp_path.iterdir())
    assert time.perf_counter() - t0 < 10  # an unreachable scheduler is refused at once, not after retries


def test_bad_scene_through_the_entry_point(tmp_path):
    res = subprocess.run(
        [sys.executable, "-m", "mslms.cli", "sweep", "no_such_scene", "--grid", "plant.mass_scale=1,2"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=_env(),
        timeout=120,
    )
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and "no_such_scene" in res.stderr
    assert "Traceback" not in res.stderr and not list(tmp_path.iterdir())


# ---- stored points -----------------------------------------------------------------------------------------
def test_a_point_counts_as_done_only_with_its_summary_and_the_same_scene(tmp_path):
    p = Point((("plant.mass_scale", 1.0),))
    rec = {"status": "failed", "error": "X: y", "summary": None, "wall_s": 0.1}
    store(tmp_path, p, rec, "abc")
    assert load_done(tmp_path, p.id, "abc") is None  # failed: rerun
    row = point_row(p, "fxlms", ["plant.mass_scale"], rec)
    assert row["status"] == "failed" and row["error"] == "X: y" and row["ref_worst_db"] is None
    summary = {"diverged": False, "tones": [], "broadband_attenuation_db": {"a": 1.0}, "effort": None}
    store(tmp_path, p, {"status": "ok", "summary": summary, "wall_s": 0.2}, "abc")
    assert load_done(tmp_path, p.id, "abc")["summary"] == summary
    assert load_done(tmp_path, p.id, "other") is None  # another scene (the file was edited): rerun
    assert _no_temp_files(tmp_path)


def test_figures_of_a_two_axis_grid_include_the_map(tmp_path):
    from mslms.study.figures import write_sweep_figures

    rows = []
    for c in ("fxlms", "sm-lms2"):
        for k in (0.5, 1.0, 2.0):
            for m in (0.5, 1.0):
                status = "failed" if (k, m) == (2.0, 0.5) else ("diverged" if k == 2.0 else "ok")
                att = None if status == "failed" else (0.0 if status == "diverged" else 60.0 - 10 * k + m)
                rows.append(
                    {
                        "controller": c,
                        "plant.stiffness_scale": k,
                        "plant.mass_scale": m,
                        "status": status,
                        "ref_worst_db": att,
                    }
                )
    paths = write_sweep_figures(rows, ["plant.stiffness_scale", "plant.mass_scale"], [], tmp_path, "x")
    names = sorted(p.name for p in paths)
    assert names == [
        "map_plant_stiffness_scale_vs_plant_mass_scale.png",
        "sweep_plant_mass_scale.png",
        "sweep_plant_stiffness_scale.png",
    ]
    assert all((tmp_path / n).read_bytes()[:4] == b"\x89PNG" for n in names) and _no_temp_files(tmp_path)


# ---- real sweeps -------------------------------------------------------------------------------------------
def test_local_sweep_writes_rows_that_equal_plain_runs_and_resumes(tmp_path, capsys):
    out = tmp_path / "sweep"
    args = ["sweep", BENCH, "--grid", "plant.mass_scale=0.9,1.1", "--workers", "1", "--out", str(out), *_sets()]
    rc = main([*args, "--no-progress"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "worst case per controller" in cap.out and "fxlms" in cap.out
    rows = _read_csv(out / "sweep.csv")
    data = json.loads((out / "sweep.json").read_text())
    assert len(rows) == len(data["points"]) == 2 and data["counts"] == {"ok": 2, "diverged": 0, "failed": 0}
    assert [float(r["plant.mass_scale"]) for r in rows] == [0.9, 1.1]
    assert {
        "point_id",
        "controller",
        "status",
        "diverged",
        "ref_worst_db",
        "broadband_worst_db",
        "effort_rms_v",
    } <= set(rows[0])
    assert {"1xGM worst_db", "1xGM mean_db", "2xGM worst_db", "wall_s", "error"} <= set(rows[0])
    assert "worst_case_table" in data and data["worst_case"]["fxlms"]["points"] == 2
    assert (out / "sweep_plant_mass_scale.png").read_bytes()[:4] == b"\x89PNG"
    reused = []
    for r, mass in zip(rows, (0.9, 1.1), strict=True):
        d = out / "points" / r["point_id"]
        assert sorted(p.name for p in d.iterdir()) == ["point.json", "summary.json"]  # nothing heavy
        summary = json.loads((d / "summary.json").read_text())
        meta = json.loads((d / "point.json").read_text())
        reused.append(meta["identification"])
        # the oracle: the same overrides run in this process, as `mslms run` runs them
        plain = _plain_run([*SHORT.items(), ("plant.mass_scale", mass)])
        _same_run(summary, plain)
        att = {t["label"]: t["attenuation_db"]["foot_force:z"] for t in summary["tones"]}
        assert float(r["1xGM worst_db"]) == att["1xGM"] and r["status"] == "ok" and r["diverged"] == "False"
        gm = next(t for t in summary["tones"] if t["label"] == "1xGM")
        assert r["1xGM at_floor"] == str(gm["near_floor"]["foot_force:z"])
    assert reused == ["identified", "reused"]  # one worker: the nominal path identified once
    assert _no_temp_files(out)
    # resume: the same command runs nothing and rewrites no point
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("points/*/*.json")}
    rc = main([*args, "--no-progress"])
    cap = capsys.readouterr()
    assert rc == 0 and "2 points (2 done before, 0 run)" in cap.out
    assert {p: p.stat().st_mtime_ns for p in out.glob("points/*/*.json")} == stamps
    assert json.loads((out / "sweep.json").read_text())["points"] == data["points"]


def test_failed_and_diverged_points_are_recorded_and_the_sweep_goes_on(tmp_path, capsys):
    out = tmp_path / "sweep"
    # sim.on_s = 0.0001 is a valid scene that no run can do (fewer than 2 control samples); fxlms with
    # mu = 0.01 diverges on the bench
    args = ["sweep", BENCH, "--grid", "sim.on_s=0.0001,0.2", "--controllers", "off,fxlms", "--workers", "2"]
    sets = [a for k, v in SHORT.items() if k != "sim.on_s" for a in ("--set", f"{k}={v}")]
    sets += ["--set", "controller.tuning.fxlms.mu=0.01"]
    rc = main([*args, "--out", str(out), "--no-progress", "--no-figures", "--strict", *sets])
    cap = capsys.readouterr()
    assert rc == 3, cap.err  # --strict: a point diverged or failed
    rows = {(r["sim.on_s"], r["controller"]): r for r in _read_csv(out / "sweep.csv")}
    assert [r["status"] for r in rows.values()] == ["failed", "failed", "ok", "diverged"]
    for c in ("off", "fxlms"):
        failed = rows[("0.0001", c)]
        assert "sim.on_s" in failed["error"] and failed["ref_worst_db"] == ""
        d = out / "points" / failed["point_id"]
        assert (d / "point.json").is_file() and not (d / "summary.json").exists()
    assert rows[("0.2", "fxlms")]["diverged"] == "True" and rows[("0.2", "off")]["diverged"] == "False"
    assert "1 ok, 1 diverged, 2 failed" in cap.out
    assert not list(out.glob("*.png"))


def test_the_local_cluster_listens_on_loopback_only():
    import psutil  # a dependency of distributed

    from mslms.study.executor import dask_client, n_workers

    with dask_client(2) as client:
        assert n_workers(client) == 2
        me = psutil.Process()
        listening = [
            c.laddr.ip
            for p in [me, *me.children(recursive=True)]
            for c in p.net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN
        ]
    assert listening and set(listening) == {"127.0.0.1"}, listening


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=15)


def test_scheduler_option_uses_a_running_dask_cluster(tmp_path, capsys):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    log = open(tmp_path / "dask.log", "w")
    common = {"cwd": tmp_path, "env": _env(), "stdout": log, "stderr": subprocess.STDOUT}
    sched = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "distributed.cli.dask_scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--no-dashboard",
            "--no-show",
        ],
        **common,
    )
    worker = None
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                assert time.monotonic() < deadline and sched.poll() is None, (tmp_path / "dask.log").read_text()
                time.sleep(0.2)
        worker = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "distributed.cli.dask_worker",
                address,
                "--nthreads",
                "1",
                "--nworkers",
                "1",
                "--host",
                "127.0.0.1",
                "--no-dashboard",
            ],
            **common,
        )
        out = tmp_path / "sweep"
        rc = main(
            [
                "sweep",
                BENCH,
                "--grid",
                "plant.stiffness_scale=1.2",
                "--controllers",
                "fxlms",
                "--scheduler",
                address,
                "--out",
                str(out),
                "--no-progress",
                "--no-figures",
                *_sets(),
            ]
        )
        cap = capsys.readouterr()
        assert rc == 0, cap.err + (tmp_path / "dask.log").read_text()
        (row,) = _read_csv(out / "sweep.csv")
        assert row["status"] == "ok" and row["controller"] == "fxlms"
        data = json.loads((out / "sweep.json").read_text())
        assert data["workers"] == 1
        summary = json.loads((out / "points" / row["point_id"] / "summary.json").read_text())
        plain = _plain_run([*SHORT.items(), ("plant.stiffness_scale", 1.2)], "fxlms")
        _same_run(summary, plain)
    finally:
        for p in (worker, sched):
            if p is not None:
                _stop(p)
        log.close()


@pytest.mark.skipif(sys.platform == "win32", reason="process groups and SIGINT")
def test_ctrl_c_stops_the_cluster_and_leaves_only_finished_points(tmp_path):
    out = tmp_path / "sweep"
    cmd = [
        sys.executable,
        "-m",
        "mslms.cli",
        "sweep",
        BENCH,
        "--grid",
        "plant.mass_scale=linspace(0.5,1.5,40)",
        "--workers",
        "2",
        "--out",
        str(out),
        "--no-progress",
        "--no-figures",
        *_sets(),
    ]
    proc = subprocess.Popen(
        cmd,
        cwd=REPO,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.monotonic() + 120
        while len(list(out.glob("points/*/summary.json"))) < 2:
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.1)
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does: the whole foreground group
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130 and err.strip().splitlines() == ["mslms: interrupted"], err
    assert not (out / "sweep.csv").exists() and _no_temp_files(out)
    done = list(out.glob("points/*/summary.json"))
    assert 2 <= len(done) < 40
    for p in done:
        json.loads(p.read_text())  # complete files only
    # no worker process is left behind (the sweep's processes share its process group)
    deadline = time.monotonic() + 20
    while _alive_in_group(proc.pid):
        assert time.monotonic() < deadline, f"processes of the sweep survived it: {_alive_in_group(proc.pid)}"
        time.sleep(0.2)


def _alive_in_group(pgid: int) -> list[int]:
    import psutil  # a dependency of distributed

    alive = []
    for p in psutil.process_iter():
        try:
            if os.getpgid(p.pid) == pgid and p.status() != psutil.STATUS_ZOMBIE:
                alive.append(p.pid)
        except (OSError, psutil.Error):
            pass
    return alive


def test_a_lost_worker_costs_the_point_one_retry_on_another_worker(tmp_path):
    """A point whose worker process dies under it (os._exit: what the OOM killer leaves) runs once more, on
    another worker, and says so; a point that kills every worker it lands on is recorded failed after its
    second try, naming both workers, and the sweep goes on."""
    from mslms.study.executor import dask_client, execute

    def dies(task: dict) -> dict:  # pickled by value: a local function
        import os as _os
        from pathlib import Path as _Path

        mark = _Path(task["mark"])
        if task["always"] or not mark.exists():
            mark.write_text(str(_os.getpid()))
            _os._exit(1)
        return {"status": "ok", "error": None, "summary": None, "worker": str(_os.getpid()), "warnings": []}

    got = {}
    with dask_client(workers=2) as client:
        for key, always in (("once", False), ("always", True)):
            task = {"mark": str(tmp_path / key), "always": always}
            execute(client, [(key, task)], lambda k, rec: got.__setitem__(k, rec), fn=dies)
    once, always = got["once"], got["always"]
    assert once["status"] == "ok" and len(once["lost_workers"]) == 1
    assert once["worker"] != (tmp_path / "once").read_text()  # the retry ran in another process
    assert "its worker was lost" in once["warnings"][-1]
    assert always["status"] == "failed" and len(always["lost_workers"]) == 2
    assert always["lost_workers"][0] != always["lost_workers"][1]  # the retry went to the other worker
    assert "lost on each of 2 tries" in always["error"] and always["lost_workers"][1] in always["error"]
    point = Point(overrides=())
    store(tmp_path, point, once, "digest")
    meta = json.loads((tmp_path / "points" / point.id / "point.json").read_text())
    assert meta["lost_workers"] == once["lost_workers"] and meta["status"] == "ok"


def _cases_file(tmp_path, text: str) -> str:
    p = tmp_path / "cases.toml"
    p.write_text(text)
    return str(p)


def test_cases_are_points_of_overrides_that_go_together(tmp_path):
    """Each [[case]] is one set of overrides; the points are cases x grid x controllers, case keys are swept
    keys, and the shipped studies are found by name and build valid scenes for every point."""
    cases = _cases_file(
        tmp_path,
        '[[case]]\n"plant.mass_scale" = 0.9\n"sim.seed" = 2\n\n[[case]]\n"plant.mass_scale" = 1.1\n',
    )
    st = Study.parse(BENCH, ["plant.stiffness_scale=0.9,1.1"], cases=cases, controllers="off,fxlms")
    pts = st.points()
    assert len(pts) == st.n_points == 2 * 2 * 2
    assert st.swept_keys == ["plant.mass_scale", "sim.seed", "plant.stiffness_scale"]
    assert dict(pts[0].overrides) == {"plant.mass_scale": 0.9, "sim.seed": 2, "plant.stiffness_scale": 0.9}
    assert dict(pts[-1].overrides) == {"plant.mass_scale": 1.1, "plant.stiffness_scale": 1.1}
    assert st.describe()["cases"][1] == {"plant.mass_scale": 1.1}
    for scene, name, n in (("gearbox_plant_change", "plant_changes", 9), ("gearbox_actuator_fault", "faults", 48)):
        study = Study.parse(str(REPO / "scenes" / f"{scene}.toml"), cases=name)
        assert len(study.cases) == n and study.cases_file.endswith(f"{name}.toml")
        validate(study, SceneSource.read(study.scene), study.points())


@pytest.mark.parametrize(
    "text, words",
    [
        ("[other]\nx = 1\n", "unknown table 'other'"),
        ("", "no [[case]] table"),
        ("[[case]]\n", "case 1 is empty"),
        ('[[case]]\n"plant.mass_scale" = 1.1\n[[case]]\n"plant.mass_scale" = 1.1\n', "case 2 repeats"),
        ("[[case]]\nmass = 1.1\n", 'must be "SECTION.KEY" = value'),
        ("[[case\n", "cannot read it as TOML"),
    ],
)
def test_a_bad_cases_file_is_one_line_naming_it(tmp_path, text, words):
    with pytest.raises(ValueError, match="--cases") as e:
        Study.parse(BENCH, cases=_cases_file(tmp_path, text))
    assert words in str(e.value) and "\n" not in str(e.value)


def test_a_case_key_given_twice_and_an_unknown_study_are_refused(tmp_path):
    cases = _cases_file(tmp_path, '[[case]]\n"plant.mass_scale" = 0.9\n')
    with pytest.raises(ValueError, match=r"--grid plant\.mass_scale: already given by --cases"):
        Study.parse(BENCH, ["plant.mass_scale=1,2"], cases=cases)
    with pytest.raises(ValueError, match=r"no shipped study of that name .*plant_changes"):
        Study.parse(BENCH, cases="no_such_study")


def test_change_and_fault_columns_of_a_summary():
    """The study columns read what summary.json says (a hand-made summary: the oracle is its own numbers)."""
    from mslms.study.results import change_columns, fault_columns

    s = {
        "changes": [
            {
                "recovered_after_s": 1.2,
                "worst_loss_db": 9.0,
                "at_end": {
                    "worst_db": -4.5,
                    "raised": ["a x"],
                    "attenuation_db": {"a": {"x": -4.5}, "1xGM": {"x": 31.0, "y": 50.0}},
                    "floor_db": {"a": {"x": 20.0}, "1xGM": {"x": 40.0, "y": 51.0}},
                },
            }
        ],
        "faults": {
            "injected": [{"target": "sensor", "channel": "f0", "kind": "gain"}],
            "sensors": [
                {"sensor": "f0", "first_isolated_s": 1.5, "isolated_at_end": True},
                {"sensor": "f1", "first_isolated_s": None, "isolated_at_end": False},
            ],
            "actuators": [{"actuator": "p0", "first_isolated_s": 1.2, "isolated_at_end": False}],
        },
        "tones": [{"label": "1xGM", "attenuation_db": {"f0": -10.0, "f1": 35.0}}],
    }
    assert change_columns(s) == {
        "change_recovered_s": 1.2,
        "change_worst_loss_db": 9.0,
        "change_end_worst_db": -4.5,
        "change_end_raised": 1,
    }
    # over the referenced lines: 1xGM at y is within 3 dB of its floor (the noise's figure, left out)
    assert change_columns(s, {"1xGM"}) | {} == change_columns(s) | {
        "change_end_ref_worst_db": 31.0,
        "change_end_ref_raised": 0,
    }
    assert fault_columns(s, {"1xGM"}) == {
        "fault_detected_s": 1.2,
        "fault_isolated": "f0",
        "1xGM healthy_worst_db": 35.0,
    }
    assert change_columns({"changes": None}) == {} and fault_columns({"faults": None}, set()) == {}


def test_cases_run_through_the_command_line_with_their_columns(tmp_path, capsys):
    """`mslms sweep --cases FILE`: each case is a point, its keys are columns of sweep.csv (empty where a case
    leaves one out), and each point's summary is the one a plain run of its overrides gives."""
    cases = _cases_file(tmp_path, '[[case]]\n"plant.mass_scale" = 0.9\n\n[[case]]\n"plant.stiffness_scale" = 1.1\n')
    out = tmp_path / "sweep"
    rc = main(
        [
            "sweep",
            BENCH,
            "--cases",
            cases,
            "--workers",
            "1",
            "--out",
            str(out),
            "--no-progress",
            "--no-figures",
            *_sets(),
        ]
    )
    assert rc == 0, capsys.readouterr().err
    rows = _read_csv(out / "sweep.csv")
    assert [(r["plant.mass_scale"], r["plant.stiffness_scale"]) for r in rows] == [("0.9", ""), ("", "1.1")]
    data = json.loads((out / "sweep.json").read_text())
    assert data["study"]["cases"] == [{"plant.mass_scale": 0.9}, {"plant.stiffness_scale": 1.1}]
    summary = json.loads((out / "points" / rows[1]["point_id"] / "summary.json").read_text())
    _same_run(summary, _plain_run([*SHORT.items(), ("plant.stiffness_scale", 1.1)]))
