"""Result files that are not whole: every way a ``result.npz`` can be damaged gives one line naming it.

A saved run is truncated at many lengths, bytes are flipped inside it, another program's npz and a
tampered record are given to ``SimResult.load`` and to ``mslms view --replay``: a ``ResultError`` (a
``ValueError``: exit 2 from the CLI) with one line, never a traceback or a half-loaded result.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mslms.cli import main
from mslms.testbed.results import ResultError, SimResult
from mslms.testbed.scene import load_scene
from mslms.testbed.testbed import simulate

REPO = Path(__file__).resolve().parents[1]
SHORT = [("sim.off_s", 0.1), ("sim.on_s", 0.2), ("sim.settle_s", 0.1), ("identification.duration_s", 0.3)]


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    simulate(load_scene(REPO / "scenes" / "bench_strut.toml", SHORT)).save(d)
    return (d / "result.npz").read_bytes()


def _damaged(data: bytes, rng) -> list[bytes]:
    out = [b"", b"not a zip at all" * 8]
    out += [data[: int(f * len(data))] for f in (0.01, 0.1, 0.3, 0.5, 0.7, 0.9, 0.999)]
    for _ in range(12):
        a = int(rng.integers(0, len(data) - 64))
        b = bytearray(data)
        b[a : a + 64] = bytes(x ^ 0x5A for x in b[a : a + 64])
        out.append(bytes(b))
    return out


def test_every_damaged_result_is_one_line(saved, tmp_path):
    rng = np.random.default_rng(0)
    for k, data in enumerate(_damaged(saved, rng)):
        p = tmp_path / f"bad{k}.npz"
        p.write_bytes(data)
        try:
            r = SimResult.load(p)
        except ResultError as exc:
            msg = str(exc)
            assert msg.startswith(str(p)) and "\n" not in msg, msg
        else:  # a flip that hit only padding or a stored name: the result must then be whole
            assert r.error.shape[0] == r.drive.shape[0] > 0


def test_another_programs_npz_and_a_tampered_record(tmp_path, saved):
    np.savez(tmp_path / "other.npz", a=np.arange(3))
    with pytest.raises(ResultError, match=r"other\.npz: not a result of `mslms run` \(no meta"):
        SimResult.load(tmp_path / "other.npz")
    (tmp_path / "ok.npz").write_bytes(saved)
    with np.load(tmp_path / "ok.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays["drive"] = arrays["drive"][:-5]
    np.savez(tmp_path / "tampered.npz", **arrays)
    with pytest.raises(ResultError, match=r"tampered\.npz: drive has shape"):
        SimResult.load(tmp_path / "tampered.npz")


def test_replay_of_a_truncated_result_exits_2_with_one_line(saved, tmp_path, capsys):
    (tmp_path / "result.npz").write_bytes(saved[: len(saved) // 3])
    assert main(["view", "--replay", str(tmp_path), "--port", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert "result.npz: unreadable result file" in err and "\n" not in err and "Traceback" not in err
