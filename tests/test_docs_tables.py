"""The documented comparison tables are what the code gives today: each ``docs/testbed/<scene>/compare.json`` is
run again (``mslms compare`` of the shipped scene, its controllers) and every per-foot line attenuation and
broadband figure is held to the documented one.

Tolerance: 0.05 dB where the documented figure is within [-60, 60] dB (the tables print one decimal; on the
tested set the run repeats them bit for bit, so this leaves room only for another CPU's rounding in MuJoCo);
beyond that a line sits at the numerical floor of a noise-free scene, where a figure of 97 dB or 216 dB
carries no physics, and it must only stay beyond 60 dB with the same sign.

The tables were made with the versions in ``constraints.txt``; other versions of the simulation's numerical
libraries move them (MuJoCo 4.2 moves gearbox_mesh's MPSM-LMS sidebands by up to 11 dB), so the test is
skipped, with the versions named, outside the tested set.
"""

from __future__ import annotations

import json
import re
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import pytest

from mslms.testbed.evaluate import summarize
from mslms.testbed.scene import load_scene
from mslms.testbed.testbed import Testbed

REPO = Path(__file__).resolve().parents[1]
TABLES = sorted(p.parent.name for p in (REPO / "docs" / "testbed").glob("*/compare.json"))
#: the libraries whose versions change the simulated numbers
NUMERICAL = ("mujoco", "numpy", "scipy", "numba", "llvmlite")
TOL_DB, FLOOR_DB = 0.05, 60.0


def _tested_set_differences() -> list[str]:
    pinned = {}
    for line in (REPO / "constraints.txt").read_text().splitlines():
        m = re.fullmatch(r"([A-Za-z0-9_.-]+)==(\S+)", line.strip())
        if m:
            pinned[m.group(1).lower()] = m.group(2)
    out = []
    for name in NUMERICAL:
        try:
            have = version(name)
        except PackageNotFoundError:
            have = "not installed"
        if pinned.get(name) != have:
            out.append(f"{name} {have} (tested: {pinned.get(name)})")
    return out


def _figures(summary: dict):
    """(label, foot, dB) of every line and the broadband figure of one controller's summary."""
    for tone in summary["tones"]:
        for foot, db in tone["attenuation_db"].items():
            yield tone["label"], foot, db
    for foot, db in summary["broadband_attenuation_db"].items():
        yield "broadband", foot, db


def _moved(doc: float, new: float) -> bool:
    if abs(doc) <= FLOOR_DB:
        return not abs(new - doc) <= TOL_DB
    return not (abs(new) > FLOOR_DB and (new > 0) == (doc > 0))


def test_the_documented_tables_are_found():
    assert {"gearbox_mesh", "gearbox_realistic", "gearbox_runup", "bench_strut"} <= set(TABLES)


@pytest.mark.slow
@pytest.mark.parametrize("scene", TABLES)
def test_documented_compare_table_is_reproduced(scene):
    differ = _tested_set_differences()
    if differ:
        pytest.skip("the documented tables were made with the tested set (constraints.txt); here " + ", ".join(differ))
    doc = json.loads((REPO / "docs" / "testbed" / scene / "compare.json").read_text())
    names = list(doc["controllers"])
    results = Testbed(load_scene(REPO / "scenes" / f"{scene}.toml")).compare(names)
    moved = []
    for name in names:
        new = summarize(results[name])
        assert new["diverged"] == doc["controllers"][name]["diverged"], (scene, name)
        was = {(lab, foot): db for lab, foot, db in _figures(doc["controllers"][name])}
        now = {(lab, foot): db for lab, foot, db in _figures(new)}
        assert was.keys() == now.keys(), (scene, name)
        moved += [f"{name} {k[0]} {k[1]}: {was[k]} -> {now[k]}" for k in was if _moved(was[k], now[k])]
    assert not moved, f"{scene}: {len(moved)} documented figures moved:\n" + "\n".join(moved[:40])


def test_the_tolerance_rule():
    assert not _moved(10.0, 10.04) and _moved(10.0, 10.06) and _moved(-3.0, -2.9)
    assert not _moved(97.1, 75.5) and _moved(97.1, 59.0) and _moved(-70.0, 65.0)
    assert _moved(59.0, 61.0)  # within the band the tolerance holds, whatever the new figure
