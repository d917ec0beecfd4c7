"""Runs side by side on threads (``mslms compare`` and ``mslms paper``, ``--workers``) give the bits of the same
runs one after the other, and a run stopped from another thread writes nothing.

The oracle is the serial run (``workers=1``): every array of every result, bit for bit.
"""

from __future__ import annotations

import threading
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from mslms.cli import main
from mslms.paper.reproduction import PaperConfig, reproduce
from mslms.testbed.scene import load_scene
from mslms.testbed.testbed import RunStopped, Testbed

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "scenes" / "bench_strut.toml"
SHORT = [("sim.off_s", 0.1), ("sim.on_s", 0.2), ("sim.settle_s", 0.1), ("identification.duration_s", 0.3)]


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    return a == b


def test_compare_on_threads_equals_compare_one_after_the_other():
    names = ["off", "lms", "fxlms", "sm-lms1"]
    tb = Testbed(load_scene(BENCH, SHORT))
    serial = tb.compare(names, workers=1)
    threaded = tb.compare(names, workers=3)
    assert list(threaded) == names
    skip = {"wall_s", "loop_wall_s", "scene"}  # timings; the scene object is compared by its dict
    for name in names:
        a, b = serial[name], threaded[name]
        assert a.scene.to_dict() == b.scene.to_dict()
        for f in fields(a):
            if f.name not in skip:
                assert _same(getattr(a, f.name), getattr(b, f.name)), (name, f.name)


def test_a_run_stopped_from_another_thread_raises_before_its_end():
    stop = threading.Event()
    stop.set()
    with pytest.raises(RunStopped):
        Testbed(load_scene(BENCH, SHORT)).run(stop=stop)


def test_paper_on_threads_equals_the_paper_one_after_the_other():
    cfg = PaperConfig(duration_s=0.05)
    assert reproduce(cfg, workers=1).summary() == reproduce(cfg, workers=2).summary()


@pytest.mark.parametrize("cmd", [["compare", str(BENCH)], ["paper", "--quick"]])
def test_workers_below_one_is_a_one_line_error(cmd, tmp_path, capsys):
    assert main([*cmd, "--workers", "0", "--out", str(tmp_path / "x"), "--no-figures"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--workers 0" in err[0]
    assert not (tmp_path / "x").exists()
