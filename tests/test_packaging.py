"""The package installs anywhere: a wheel built from this tree, installed into a fresh virtual environment
outside the repository, lists and runs the shipped scenes by name from an empty folder."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_every_package_is_listed_in_pyproject():
    listed = set(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(REPO).parts) for p in (REPO / "mslms").rglob("__init__.py")}
    assert found <= listed, f"packages missing from pyproject.toml: {sorted(found - listed)}"
    assert {"mslms.models", "mslms.scenes"} <= listed


def _run(cmd, cwd, env=None, timeout=300):
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, f"{' '.join(map(str, cmd))} exited {res.returncode}:\n{res.stdout}\n{res.stderr}"
    return res.stdout


@pytest.mark.slow
def test_wheel_installs_into_a_fresh_venv_and_runs_a_shipped_scene(tmp_path):
    dist = tmp_path / "dist"
    _run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(dist), str(REPO)],
        cwd=tmp_path,
    )
    wheel = next(dist.glob("mslms-*.whl"))
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=tmp_path)  # this pip installs into it
    py = venv / "bin" / "python"
    site = Path(
        _run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=tmp_path).strip()
    )
    # the dependencies (mujoco, numba, ...) come from this environment, after the new one's own site-packages,
    # so that `mslms` itself can only be the wheel's (this environment has the project installed editable)
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run(
        [sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps", "--no-index", str(wheel)],
        cwd=tmp_path,
    )
    empty = tmp_path / "empty"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    # the installed copy has no compiled kernels cached (numba keys its cache on the source file's path), and
    # compiling them again would be most of this test's time: what it checks is the package, so the runs use
    # the Python reference loop with numba off (the compiled kernels are held to that loop bit for bit elsewhere)
    env["NUMBA_DISABLE_JIT"] = "1"
    python_loop = ["--set", "sim.engine=python", "--set", "identification.duration_s=1"]
    where = _run([str(py), "-c", "import mslms; print(mslms.__file__)"], cwd=empty, env=env).strip()
    assert Path(where).is_relative_to(venv), where
    mslms = venv / "bin" / "mslms"
    listing = _run([str(mslms), "list"], cwd=empty, env=env)
    for name in ("bench_strut", "gearbox_mesh", "gearbox_realistic", "gearbox_runup"):
        assert name in listing
    _run(
        [
            str(mslms),
            "run",
            "bench_strut",
            "--out",
            "x",
            "--set",
            "sim.on_s=0.3",
            "--no-figures",
            "--no-progress",
            *python_loop,
        ],
        cwd=empty,
        env=env,
    )
    summary = json.loads((empty / "x" / "summary.json").read_text())
    assert summary["scene"] == "bench_strut" and not summary["diverged"]
    # a scene of one's own beside no models folder: its model is the shipped one of that name
    mine = (REPO / "scenes" / "bench_strut.toml").read_text()
    assert 'model = "models/bench_strut.xml"' in mine
    (empty / "mine.toml").write_text(mine)
    _run(
        [
            str(mslms),
            "run",
            "./mine.toml",
            "--out",
            "y",
            "--set",
            "sim.on_s=0.2",
            "--no-figures",
            "--no-progress",
            *python_loop,
        ],
        cwd=empty,
        env=env,
    )
    assert (empty / "y" / "summary.json").is_file()
