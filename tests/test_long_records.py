"""Runs too long for memory: records streamed to disk, metrics and figures that read them block by block.

Oracles: the in-memory run of the same scene (bit-identical records, the same summary), the whole-record
running-RMS algorithm for the convergence time (the block-wise backward scan gives the same number), numpy
reductions for the effort, the in-memory envelope for the drive figure, and ``np.load`` for the files.
"""

from __future__ import annotations

import gc
import math
from pathlib import Path

import numpy as np
import pytest

from mslms.core.arrays import DiskArray, NpyWriter, max_value, row_blocks, tail_rows, write_npz
from mslms.metrics import convergence as conv
from mslms.metrics import effort
from mslms.plots.run_figures import envelope, envelope_rows
from mslms.testbed import records
from mslms.testbed.evaluate import summarize
from mslms.testbed.results import SimResult
from mslms.testbed.scene import SceneError, load_scene
from mslms.testbed.testbed import Testbed

REPO = Path(__file__).resolve().parents[1]
SHORT = [("sim.off_s", 0.1), ("sim.on_s", 0.6), ("sim.settle_s", 0.1), ("identification.duration_s", 0.3)]


def _disk(tmp_path, x, name="x.npy", pieces=3) -> DiskArray:
    w = NpyWriter(tmp_path / name, x.shape, x.dtype)
    for part in np.array_split(x, pieces):
        w.write(part)
    return w.close()


# ---- the files -------------------------------------------------------------------------------------------
def test_disk_array_reads_what_numpy_reads(tmp_path):
    x = np.random.default_rng(0).standard_normal((1001, 3))
    da = _disk(tmp_path, x)
    assert np.array_equal(np.load(tmp_path / "x.npy"), x)
    assert da.shape == x.shape and len(da) == 1001 and da.ndim == 2
    for key in (slice(None), slice(10, 500, 7), slice(990, 2000), slice(-5, None), (slice(3, 9), 1), 0, -1, 500):
        assert np.array_equal(da[key], x[key]), key
    assert np.array_equal(np.asarray(da), x)
    assert np.array_equal(np.asarray(da.rows_from(700)), x[700:])
    assert np.array_equal(da.rows_from(700)[5:9], x[705:709])
    assert max_value(da) == np.max(x)
    assert np.array_equal(np.concatenate([b for _, b in row_blocks(da, 3, 1000, rows=97)]), x[3:1000])
    assert np.array_equal(np.asarray(tail_rows(da, 10)), tail_rows(x, 10))
    with pytest.raises(IndexError):
        da[1001]


def test_writer_checks_the_rows(tmp_path):
    w = NpyWriter(tmp_path / "w.npy", (4, 2))
    with pytest.raises(ValueError, match="do not fit"):
        w.write(np.zeros((2, 3)))
    w.write(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="do not fit"):
        w.write(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="3 rows written of 4"):
        w.close()


def test_npz_of_disk_and_memory_arrays_loads_with_numpy(tmp_path):
    x = np.random.default_rng(1).standard_normal((5000, 2))
    write_npz(tmp_path / "r.npz", {"x": _disk(tmp_path, x), "i": np.arange(4), "meta": np.array("{}")})
    with np.load(tmp_path / "r.npz", allow_pickle=False) as z:
        assert np.array_equal(z["x"], x) and np.array_equal(z["i"], np.arange(4)) and str(z["meta"]) == "{}"


# ---- the metrics -----------------------------------------------------------------------------------------
def _whole_record_convergence(e, fs, t_on, tol_db, smooth_s, final_window_s):
    """The definition computed on the whole record at once (the module docstring, step by step)."""
    es = np.asarray(e, float).reshape(len(e), -1)
    n = es.shape[0]
    w = max(1, math.floor(smooth_s * fs + 0.5))
    nf = max(1, math.floor(final_window_s * fs + 0.5))
    start = math.ceil(t_on * fs - 1e-9)
    if n - start < max(w, nf):
        return None
    final = np.sqrt(np.mean(es[n - nf :] ** 2, axis=0))
    r = np.sqrt(conv._running_ms(es, start, w))
    band = 10.0 ** (tol_db / 20.0)
    inside = (r >= final / band) & (r <= final * band)
    worst = 0.0
    for ch in range(es.shape[1]):
        bad = np.flatnonzero(~inside[:, ch])
        first = 0 if bad.size == 0 else int(bad[-1]) + 1
        if first == r.shape[0] or start + first > n - nf:
            return None
        worst = max(worst, (start + first + (w - 1) / 2.0) / fs - t_on)
    return worst


@pytest.mark.parametrize("block", [7, 64, 1 << 16])
def test_block_wise_convergence_equals_the_whole_record_definition(tmp_path, block, monkeypatch):
    monkeypatch.setattr(conv._last_windows_outside, "__defaults__", (block,))
    rng = np.random.default_rng(block)
    settled = 0
    for trial in range(60):
        n, L, fs = int(rng.integers(50, 2500)), int(rng.integers(1, 4)), 1000.0
        decay = np.exp(-np.arange(n)[:, None] / rng.uniform(10, 2000))
        e = rng.standard_normal((n, L)) * (decay * rng.uniform(0, 10) + 1)
        kw = dict(tol_db=rng.uniform(0.2, 3), smooth_s=rng.uniform(0.001, 0.2), final_window_s=rng.uniform(0.01, 0.5))
        t_on = float(rng.uniform(0, 0.3))
        want = _whole_record_convergence(e, fs, t_on, **kw)
        assert conv.convergence_time_s(e, fs, t_on, **kw) == want
        assert conv.convergence_time_s(_disk(tmp_path, e, f"e{trial}.npy"), fs, t_on, **kw) == want
        settled += want is not None
    assert 10 < settled < 60  # both outcomes exercised


def test_effort_of_a_record_on_disk_equals_the_in_memory_one(tmp_path):
    v = np.clip(np.random.default_rng(2).standard_normal((200_003, 3)) * 40, -100, 100)
    a, b = effort(v, 100.0), effort(_disk(tmp_path, v), 100.0)
    assert b["peak_v"] == a["peak_v"] and b["saturated_fraction"] == a["saturated_fraction"]
    assert np.array_equal(b["saturated_fraction_per_actuator"], a["saturated_fraction_per_actuator"])
    assert np.allclose(b["rms_v_per_actuator"], a["rms_v_per_actuator"], rtol=1e-13, atol=0)
    assert 0 < a["saturated_fraction"] < 1


def test_drive_envelope_of_a_record_on_disk_equals_the_in_memory_one(tmp_path):
    x = np.random.default_rng(3).standard_normal((300_001, 2))
    da, t = _disk(tmp_path, x), np.arange(x.shape[0]) / 1e4
    for c in (0, 1):
        for got, want in zip(envelope_rows(t, da, c), envelope(t, x[:, c]), strict=True):
            assert np.array_equal(got, want)


# ---- a run streamed to disk ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def bench():
    tb = Testbed(load_scene(REPO / "scenes" / "bench_strut.toml", SHORT))
    tb.identification  # noqa: B018
    return tb


def _strip(summary):
    summary["sim"].pop("wall_s")
    summary["sim"].pop("realtime_factor")
    return summary


def test_a_run_on_disk_equals_the_run_in_memory(bench, tmp_path, monkeypatch):
    mem = bench.run()
    monkeypatch.setattr(records, "IN_MEMORY_BYTES", 0)
    disk = bench.run()
    assert isinstance(disk.error, DiskArray) and not isinstance(mem.error, DiskArray)
    names = ("error", "drive", "monitor", "reference", "excitation_n", "shaft_hz", "weights", "weight_index")
    for k in names:
        assert np.array_equal(np.asarray(getattr(disk, k)), getattr(mem, k)), k
    assert _strip(summarize(disk)) == _strip(summarize(mem))
    disk.save(tmp_path)
    back = SimResult.load(tmp_path)
    for k in names:
        assert np.array_equal(getattr(back, k), getattr(mem, k)), k
    scratch = disk.error.path.parent
    assert scratch.exists()
    del disk
    gc.collect()
    assert not scratch.exists()  # the scratch folder goes with the last array that reads it


def test_an_interrupted_run_leaves_no_scratch_files(bench, monkeypatch):
    monkeypatch.setattr(records, "IN_MEMORY_BYTES", 0)
    made = []
    real = records._Scratch.__init__

    def spy(self):
        real(self)
        made.append(self.path)

    monkeypatch.setattr(records._Scratch, "__init__", spy)

    def interrupt(*args, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(Testbed, "_chunk", interrupt)
    with pytest.raises(KeyboardInterrupt):
        bench.run()
    assert made and not made[0].exists()


def test_records_beyond_the_free_disk_are_refused_before_the_run(monkeypatch):
    import shutil

    monkeypatch.setattr(records, "IN_MEMORY_BYTES", 0)
    monkeypatch.setattr(shutil, "disk_usage", lambda p: shutil._ntuple_diskusage(10**9, 10**9 - 1000, 1000))
    tb = Testbed(load_scene(REPO / "scenes" / "bench_strut.toml", [("sim.on_s", 5.0)]))
    with pytest.raises(SceneError, match=r"sim\.off_s \+ sim\.on_s = 5\.5 s needs about .* GiB of records"):
        tb.run()
