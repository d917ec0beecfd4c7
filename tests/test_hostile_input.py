"""Hostile input: mutated scenes and ``--set`` values never end in a traceback.

A property test (hypothesis, derandomised: the same cases in every run) builds ``mslms run`` command lines
from the bench scene with random overrides — every key of every section plus unknown ones, values of the
wrong type, out of range, huge and tiny, NaN and infinity, unicode — and random edits of the scene file
itself (keys removed, retyped, added; sections replaced).  Every outcome must be exit 0 (ran), 2 (bad
input: one line on stderr, nothing written) or 3 (diverged with ``--strict``), never a traceback.

The run itself is kept short (a few control samples) unless the case overrides the timing; timing values
are drawn small, absurd (refused before the run) or invalid, never "long but legal".
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from mslms.cli import main
from mslms.testbed.scene import SECTIONS

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "scenes" / "bench_strut.toml"
FAST = {
    "sim.off_s": 0.08,
    "sim.on_s": 0.08,
    "sim.settle_s": 0.01,
    "identification.duration_s": 0.05,
    "identification.fir_taps": 32,
    "transmissibility.duration_s": 0.2,
}
TIMING = {"sim.off_s", "sim.on_s", "sim.settle_s", "identification.duration_s", "transmissibility.duration_s"}
SIZES = {"identification.fir_taps", "identification.arx_na", "identification.arx_nb", "controller.taps"}


def _keys() -> list[str]:
    out = []
    for section, cls in SECTIONS.items():
        out += [f"{section}.{f.name}" for f in dataclasses.fields(cls) if f.name not in ("params", "tuning")]
    return [*out, "controller.mu", "controller.lam", "controller.horizon", "controller.predictor"]


KEYS = _keys()
WORDS = st.sampled_from(["nan", "inf", "-inf", "true", "false", "", "fxlms", "off", "ÿ€𝄞", "1e999", "[1, 2", '"x"'])
NUMBERS = st.one_of(
    st.integers(min_value=-(10**12), max_value=10**12),
    st.floats(allow_nan=False, allow_infinity=False, width=64),
    st.sampled_from([0, -1, 1, 2, 1e-300, -1e-300, 1e300, 1e12, 0.5, 3]),
)


def _literal(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


@st.composite
def override(draw):
    key = draw(st.one_of(st.sampled_from(KEYS), st.sampled_from(KEYS).map(lambda k: k + "x"), st.text(max_size=12)))
    if key in TIMING:  # small, absurd or invalid: never a legal run of minutes
        raw = draw(st.one_of(st.sampled_from(["0.01", "0.09", "1e12", "-1", "0", "nan", '"a"', "1e-9"])))
    elif key in SIZES:
        raw = draw(st.sampled_from(["0", "1", "2", "-3", "4", "1000000000", "2.5", "true", '"x"']))
    else:
        raw = draw(st.one_of(NUMBERS.map(_literal), WORDS, st.lists(NUMBERS, max_size=3).map(lambda x: str(list(x)))))
    return f"{key}={raw}"


def _scene_text() -> dict:
    return tomllib.loads(BENCH.read_text())


def _toml(data: dict) -> str:
    """A minimal TOML writer for the mutated scene (tables of scalars and lists, one level of sub-tables)."""

    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, float):
            return repr(v) if v == v and abs(v) != float("inf") else ("nan" if v != v else ("inf" if v > 0 else "-inf"))
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return str(v)

    lines = []
    for section, table in data.items():
        if not isinstance(table, dict):
            lines.append(f"{section} = {val(table)}")
            continue
        lines.append(f"[{section}]")
        subs = {k: v for k, v in table.items() if isinstance(v, dict)}
        for k, v in table.items():
            if not isinstance(v, dict):
                lines.append(f'"{k}" = {val(v)}')
        for k, sub in subs.items():
            lines.append(f'[{section}."{k}"]')
            for kk, vv in sub.items():
                if not isinstance(vv, dict):
                    lines.append(f'"{kk}" = {val(vv)}')
    return "\n".join(lines) + "\n"


@st.composite
def mutated_scene(draw) -> str:
    data = _scene_text()
    for _ in range(draw(st.integers(1, 3))):
        section = draw(st.sampled_from(sorted(data)))
        table = data[section]
        op = draw(st.sampled_from(["delete", "retype", "add", "replace_section", "unicode"]))
        if op == "replace_section":
            data[section] = draw(st.one_of(st.integers(), st.text(max_size=5), st.lists(st.integers(), max_size=2)))
            continue
        if not isinstance(table, dict) or not table:
            continue
        key = draw(st.sampled_from(sorted(table)))
        if op == "delete":
            del table[key]
        elif op == "retype":
            table[key] = draw(st.one_of(st.text(max_size=6), st.booleans(), st.lists(st.floats(), max_size=2), NUMBERS))
        elif op == "add":
            table[draw(st.text(min_size=1, max_size=8))] = draw(NUMBERS)
        else:
            table[key] = "ÿ€𝄞" + str(table[key])
    return _toml(data)


@pytest.fixture(autouse=True, scope="module")
def _in_a_scratch_folder(tmp_path_factory):
    """MuJoCo writes MUJOCO_LOG.TXT into the working folder when a hostile case makes it warn."""
    here = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("cwd"))
    yield
    os.chdir(here)


def _main(args) -> int:
    try:
        return main(args)
    except SystemExit as exc:  # argparse's own errors exit here, with code 2 and one line
        return exc.code


def _check(code: int, out: Path, err: str) -> None:
    assert code in (0, 2, 3), (code, err)
    assert "Traceback" not in err, err
    if code == 2:
        lines = [ln for ln in err.strip().splitlines() if ln.startswith("mslms: error")]
        assert len(lines) == 1, err
        assert not out.exists() or not any(out.iterdir()), f"exit 2 but wrote {list(out.iterdir())}"


_SETTINGS = settings(
    max_examples=200,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@_SETTINGS
@given(sets=st.lists(override(), min_size=1, max_size=3))
def test_mutated_overrides_exit_0_2_or_3_without_a_traceback(tmp_path_factory, capsys, sets):
    out = tmp_path_factory.mktemp("out") / "o"
    args = ["run", str(BENCH), "--out", str(out), "--no-figures", "--no-progress", "--strict"]
    for k, v in FAST.items():
        args += ["--set", f"{k}={v}"]
    for s in sets:
        args += ["--set", s]
    code = _main(args)
    event(f"exit {code}")
    _check(code, out, capsys.readouterr().err)


@settings(max_examples=120, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(text=mutated_scene())
def test_mutated_scene_files_exit_0_2_or_3_without_a_traceback(tmp_path_factory, capsys, text):
    d = tmp_path_factory.mktemp("scene")
    (d / "bench_strut.xml").write_bytes((REPO / "models" / "bench_strut.xml").read_bytes())
    scene = d / "mutated.toml"
    scene.write_text(text, encoding="utf-8")
    out = d / "o"
    args = ["run", str(scene), "--out", str(out), "--no-figures", "--no-progress"]
    for k, v in FAST.items():
        args += ["--set", f"{k}={v}"]
    code = _main(args)
    event(f"exit {code}")
    _check(code, out, capsys.readouterr().err)


@pytest.mark.parametrize(
    "arg",
    [
        "sim.on_s=1e9",
        "sim.on_s=nan",
        "excitation.harmonic_amplitudes_n=[1e300, 1]",
        'plant.model="nowhere.xml"',
        "controller.name=ÿ",
        "sim=1",
        "=1",
        "sim.on_s",
    ],
)
def test_known_hostile_overrides(tmp_path, capsys, arg):
    out = tmp_path / "o"
    code = _main(["run", str(BENCH), "--set", arg, "--out", str(out), "--no-figures", "--no-progress"])
    assert code == 2
    _check(code, out, capsys.readouterr().err)


def test_out_naming_a_file_exits_2_at_once(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("keep me")
    assert main(["run", str(BENCH), "--out", str(f)]) == 2
    assert f.read_text() == "keep me" and "exists and is not a folder" in capsys.readouterr().err
