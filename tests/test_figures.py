"""Figures from synthetic records (no MuJoCo run): every writer makes readable PNGs atomically."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from mslms.control import ARXModel, ControlPath
from mslms.plots.compare_figures import write_compare_figures
from mslms.plots.frf_figures import write_identification_figure, write_transmissibility_figure
from mslms.plots.run_figures import amplitude_spectrum, write_run_figures
from mslms.testbed.evaluate import summarize
from mslms.testbed.identify import PathIdentification
from mslms.testbed.results import SimResult
from mslms.testbed.scene import scene_from_mapping

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FS = 4000.0
SHAFT = 10.0
TEETH = 12


def _lines() -> list[tuple[str, float]]:
    out = []
    for k in (1, 2, 3):
        f = k * TEETH * SHAFT
        out += [(f"{k}xGM-1xS", f - SHAFT), (f"{k}xGM", f), (f"{k}xGM+1xS", f + SHAFT)]
    return out


def synthetic_result(
    controller: str = "fxlms",
    residual: float = 0.1,
    diverge_at_s: float | None = None,
    weights: bool = True,
    seed: int = 0,
) -> SimResult:
    """Two sensors, two actuators: the tones fall to ``residual`` of their level after switch-on."""
    rng = np.random.default_rng(seed)
    n_off, n_on = 2000, 4000
    n = n_off + n_on
    t = np.arange(n) / FS
    lines = _lines()
    amps = np.array([0.2, 1.0, 0.2, 0.15, 0.5, 0.15, 0.05, 0.2, 0.05])
    tone = np.stack(
        [
            sum(
                a * np.cos(2 * np.pi * f * t + 0.7 * i + j)
                for i, ((_, f), a) in enumerate(zip(lines, amps, strict=True))
            )
            for j in range(2)
        ],
        axis=1,
    )
    gain = np.ones(n)
    gain[n_off:] = residual + (1 - residual) * np.exp(-(t[n_off:] - t[n_off]) / 0.05)
    error = tone * gain[:, None] + 1e-3 * rng.standard_normal((n, 2))
    drive = np.zeros((n, 2))
    ramp = 1 - np.exp(-(t[n_off:] - t[n_off]) / 0.05)
    drive[n_off:, 0] = np.clip(6.0 * ramp * np.sin(2 * np.pi * TEETH * SHAFT * t[n_off:]), -5.0, 5.0)
    drive[n_off:, 1] = 3.0 * ramp * np.cos(2 * np.pi * TEETH * SHAFT * t[n_off:])
    if weights:
        w_index = np.arange(n_off + 99, n, 100)
        growth = 1 - np.exp(-(w_index - n_off) / FS / 0.05)
        w = growth[:, None, None, None] * rng.standard_normal((1, 2, 6, 2))
    else:
        w_index, w = np.zeros(0, dtype=np.int64), np.zeros((0, 0, 0, 0))
    div = None if diverge_at_s is None else n_off + round(diverge_at_s * FS)
    return SimResult(
        scene=scene_from_mapping({"scene": {"name": "synthetic_box"}, "excitation": {"shaft_hz": SHAFT}}),
        controller=controller,
        controller_info={},
        physics_hz=2 * FS,
        control_hz=FS,
        n_off=n_off,
        error=error,
        drive=drive,
        monitor=np.zeros((n, 1)),
        record_divider=1,
        reference=np.zeros((n, 6)),
        excitation_n=np.zeros(n),
        shaft_hz=np.full(n, SHAFT),
        weights=w,
        weight_index=w_index,
        divergence_index=div,
        divergence_reason=None if div is None else "weight norm above the limit",
        error_names=["foot_fl_acc", "foot_rr_acc"],
        actuator_names=["strut_fl", "strut_rr"],
        monitor_names=["case_acc"],
        reference_labels=[f"r{i}" for i in range(6)],
        lines=lines,
        drive_limits=(-5.0, 5.0),
        identification_fit_db=None,
        wall_s=1.0,
        loop_wall_s=0.5,
    )


def synthetic_identification(seed: int = 1) -> PathIdentification:
    rng = np.random.default_rng(seed)
    L = M = 2
    taps = 24
    decay = np.exp(-np.arange(taps) / 5.0)
    h = rng.standard_normal((L, M, taps)) * decay * 0.3
    h[0, 0] += np.sin(np.arange(taps) * 0.9) * decay
    h[1, 1] += np.cos(np.arange(taps) * 0.6) * decay
    n = 3000
    u = rng.standard_normal((n, M))
    e = np.zeros((n, L))
    for l in range(L):
        for m in range(M):
            e[:, l] += np.convolve(u[:, m], h[l, m])[:n]
    e += 0.05 * rng.standard_normal((n, L))
    n_fit = 2250
    fir_db = 10 * np.log10(
        np.sum((0.05 * rng.standard_normal((n - n_fit, L))) ** 2, axis=0) / np.sum(e[n_fit:] ** 2, axis=0)
    )
    arx = ARXModel(a=np.zeros((1, L, L)), b=h[:, :, :2].transpose(2, 0, 1).copy())
    return PathIdentification(
        path=ControlPath(fir=h),
        arx=arx,
        fir_fit_db=fir_db,
        arx_fit_db=fir_db + 3.0,
        drive=u,
        error=e,
        n_fit=n_fit,
        control_hz=FS,
    )


def assert_pngs(paths, out_dir: Path, names: list[str], min_kb: float = 15.0) -> None:
    assert [Path(p) for p in paths] == [out_dir / nm for nm in names]
    for p in paths:
        data = Path(p).read_bytes()
        assert data[:8] == PNG_MAGIC, p
        assert len(data) > min_kb * 1024, f"{p}: only {len(data)} bytes"
    leftovers = [q.name for q in out_dir.iterdir() if q.name.startswith(".")]
    assert not leftovers, f"temporary files left behind: {leftovers}"


def test_amplitude_spectrum_reads_peak_amplitude_on_a_bin():
    n = 1000
    t = np.arange(n) / FS
    f, a = amplitude_spectrum(np.c_[0.7 * np.cos(2 * np.pi * 400.0 * t), np.full(n, 0.3)], FS)  # 400 Hz: bin 100
    assert f.shape == (n // 2 + 1,) and a.shape == (n // 2 + 1, 2)
    assert abs(a[100, 0] - 0.7) < 1e-9
    assert abs(a[0, 1] - 0.3) < 1e-9


def test_run_figures(tmp_path):
    r = synthetic_result(diverge_at_s=0.2)
    s = summarize(r)
    paths = write_run_figures(r, s, tmp_path / "run")
    assert_pngs(paths, tmp_path / "run", ["spectra.png", "switch_on.png", "drive.png", "weights.png"])


def test_run_figures_without_weights(tmp_path):
    r = synthetic_result(controller="off", residual=1.0, weights=False)
    paths = write_run_figures(r, summarize(r), tmp_path)
    assert_pngs(paths, tmp_path, ["spectra.png", "switch_on.png", "drive.png", "weights.png"], min_kb=5.0)


def test_compare_figures(tmp_path):
    results = {
        "fxlms": synthetic_result("fxlms", 0.1),
        "nlms": synthetic_result("nlms", 0.3, seed=2),
        "mpsmc": synthetic_result("mpsmc", 0.8, diverge_at_s=0.5, seed=3),
    }
    summaries = {k: summarize(r) for k, r in results.items()}
    paths = write_compare_figures(results, summaries, tmp_path)
    assert_pngs(paths, tmp_path, ["compare_spectra.png", "compare_tones.png"])
    with pytest.raises(ValueError, match="summaries"):
        write_compare_figures(results, {"fxlms": summaries["fxlms"]}, tmp_path)


def test_transmissibility_figure(tmp_path):
    f = np.logspace(1, 4, 300)
    wn, z = 2 * np.pi * 180.0, 0.015
    w = 2 * np.pi * f
    passive = np.abs((wn**2 + 2j * z * wn * w) / (wn**2 - w**2 + 2j * z * wn * w))
    controlled = passive / (1 + 30.0 * np.exp(-(((f - 930.0) / 60.0) ** 2)))
    data = {
        "freq_hz": f.tolist(),
        "paths": {
            "mesh force → foot fl": {
                "passive": passive.tolist(),
                "controlled": controlled.tolist(),
                "unit": "(m/s²)/N",
            },
            "mesh force → foot rr": {"passive": (0.5 * passive).tolist(), "controlled": None, "unit": "(m/s²)/N"},
        },
    }
    out = write_transmissibility_figure(data, tmp_path / "transmissibility.png")
    assert_pngs([out], tmp_path, ["transmissibility.png"])


def test_identification_figure(tmp_path):
    out = write_identification_figure(synthetic_identification(), tmp_path / "identification.png")
    assert_pngs([out], tmp_path, ["identification.png"])


def test_plot_modules_import_matplotlib_only_inside_functions():
    """No module-level matplotlib import (the package stays importable, and fast, without a display)."""
    import mslms.plots.compare_figures as cf
    import mslms.plots.frf_figures as ff
    import mslms.plots.run_figures as rf

    for mod in (rf, cf, ff):
        tree = ast.parse(Path(mod.__file__).read_text())
        for node in tree.body:  # top-level statements only; imports inside functions are fine
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            assert not any(n.split(".")[0] == "matplotlib" for n in names), f"{mod.__name__} imports {names}"
