"""Figures comparing controllers on one scene: overlaid steady on-window spectra, per-tone attenuation bars."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..testbed.evaluate import steady_windows
from . import pyplot, save
from .run_figures import (
    ACCEL_UNIT,
    amplitude_spectrum,
    finite_peak,
    label_height_ratios,
    legend_above,
    mark_tones,
    n_levels,
    set_db_limits,
    spectrum_xmax,
    to_db,
    tone_label_levels,
)


def _scene_name(results: dict, summaries: dict) -> str:
    names = {s.get("scene") for s in summaries.values() if s.get("scene")}
    if not names:
        names = {r.scene.name for r in results.values()}
    return ", ".join(sorted(str(n) for n in names))


def _tones_union(summaries: dict) -> list[dict]:
    """Every tone label across the summaries once (first frequency seen), sorted by frequency."""
    seen: dict[str, dict] = {}
    for s in summaries.values():
        for t in s.get("tones", []):
            seen.setdefault(t["label"], t)
    return sorted(seen.values(), key=lambda t: float(t["freq_hz"]))


def _legend_name(name: str, summary: dict) -> str:
    return f"{name} (DIVERGED)" if summary.get("diverged") else name


def _compare_spectra(results: dict, summaries: dict, path: Path) -> Path:
    plt = pyplot()
    first = next(iter(results.values()))
    names = list(first.error_names)
    fs = first.control_hz
    tones = _tones_union(summaries)
    xmax = spectrum_xmax(fs, tones)
    width = 10.0
    placed = tone_label_levels(tones, xmax, 0.86 * width)
    spectra = {}  # name -> (f, amplitude (nf, L) in the first result's sensor order, or None)
    for name, r in results.items():
        _, on = steady_windows(r)
        cols = [r.error_names.index(s) if s in r.error_names else None for s in names]
        if on.stop - on.start < 8:
            spectra[name] = None
            continue
        f, a = amplitude_spectrum(r.error[on], r.control_hz)
        a = np.column_stack([a[:, c] if c is not None else np.full(a.shape[0], np.nan) for c in cols])
        spectra[name] = (f, a)
    off, _ = steady_windows(first)
    base = amplitude_spectrum(first.error[off], fs) if off.stop - off.start >= 8 else None
    floor = 1e-9 * finite_peak(
        *[s[1] for s in spectra.values() if s is not None], *([base[1]] if base is not None else [])
    )
    ratios = label_height_ratios(len(names), n_levels(placed))
    fig, axes = plt.subplots(
        len(names),
        1,
        figsize=(width, 2.4 * sum(ratios) + 1.2),
        sharex=True,
        squeeze=False,
        gridspec_kw={"height_ratios": ratios},
    )
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j, ax in enumerate(axes[:, 0]):
        curves = []
        if base is not None:
            band = base[0] <= xmax
            d = to_db(base[1][band, j], floor)
            ax.plot(base[0][band], d, color="k", lw=1.1, label="control off (baseline)")
            curves.append(d)
        for i, (name, s) in enumerate(spectra.items()):
            if s is None:
                continue
            band = s[0] <= xmax
            d = to_db(s[1][band, j], floor)
            diverged = bool(summaries.get(name, {}).get("diverged"))
            ax.plot(
                s[0][band],
                d,
                lw=0.8,
                alpha=0.85,
                color=colors[i % len(colors)],
                ls=":" if diverged else "-",
                label=_legend_name(name, summaries.get(name, {})),
            )
            curves.append(d)
        set_db_limits(ax, curves, n_levels(placed) if j == 0 else 0)
        mark_tones(ax, placed, labels=j == 0)
        ax.set_xlim(0.0, xmax)
        ax.set_ylabel(f"{names[j]}\namplitude, dB re 1 {ACCEL_UNIT}", fontsize=8)
        ax.grid(True, lw=0.3, alpha=0.5)
        if j == 0:
            legend_above(ax, ncol=min(5, len(spectra) + 1))
    axes[-1, 0].set_xlabel("frequency, Hz   (Hann-windowed FFT of the steady windows)")
    fig.suptitle(
        f"{_scene_name(results, summaries)}: error spectra, steady state with control on, per controller", fontsize=10
    )
    fig.tight_layout()
    save(fig, path)
    return path


def _mean_db(values: dict) -> float:
    v = [float(x) for x in values.values() if x is not None]
    return float(np.mean(v)) if v else np.nan


def _compare_tones(summaries: dict, title: str, path: Path) -> Path:
    plt = pyplot()
    tones = _tones_union(summaries)
    groups = [f"{t['label']}\n{float(t['freq_hz']):.0f} Hz" for t in tones] + ["broadband"]
    ctrls = list(summaries)
    n = max(len(ctrls), 1)
    width = 0.8 / n
    x = np.arange(len(groups), dtype=float)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, ax = plt.subplots(figsize=(max(8.0, 0.75 * len(groups) * max(1.0, n / 3) + 2.0), 4.4))
    lo_hi = [0.0]
    for i, name in enumerate(ctrls):
        s = summaries[name]
        by_label = {t["label"]: t for t in s.get("tones", [])}
        vals = [(_mean_db(by_label[t["label"]]["attenuation_db"]) if t["label"] in by_label else np.nan) for t in tones]
        vals.append(_mean_db(s.get("broadband_attenuation_db", {})))
        vals = np.array(vals)
        diverged = bool(s.get("diverged"))
        xi = x - 0.4 + width * (i + 0.5)
        ax.bar(
            xi,
            np.nan_to_num(vals),
            width,
            color=colors[i % len(colors)],
            label=_legend_name(name, s),
            hatch="///" if diverged else None,
            edgecolor="k" if diverged else "none",
            lw=0.6,
        )
        for xx, v in zip(xi, vals, strict=True):
            if not np.isfinite(v):
                ax.text(xx, 0.0, "n/a", ha="center", va="bottom", fontsize=6, rotation=90)
        lo_hi.extend(vals[np.isfinite(vals)].tolist())
    if len(groups) > 1:
        ax.axvline(x[-1] - 0.5, color="0.5", lw=0.8, ls=":")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(x, groups, fontsize=7)
    ax.set_xlim(-0.6, len(groups) - 0.4)
    lo, hi = min(lo_hi), max(lo_hi)
    pad = 0.08 * max(hi - lo, 1.0)
    ax.set_ylim(lo - pad, hi + pad)
    ax.set_ylabel("attenuation, dB\n(mean over error sensors; + = reduced)", fontsize=8)
    ax.grid(True, axis="y", lw=0.3, alpha=0.5)
    ax.legend(fontsize=7, framealpha=0.85, ncol=min(4, n), loc="best")
    ax.set_title(f"{title}: steady-state attenuation per tone line (hatched = diverged)", fontsize=10)
    fig.tight_layout()
    save(fig, path)
    return path


def write_compare_figures(results: dict, summaries: dict, out_dir) -> list[Path]:
    """Write ``compare_spectra.png`` and ``compare_tones.png`` for several controllers on one scene.

    Parameters
    ----------
    results : dict of str -> SimResult
        One run per controller (same scene); the control-off baseline is the first run's off window.
    summaries : dict of str -> dict
        ``mslms.testbed.evaluate.summarize`` of each run, same keys.
    out_dir : path
        Folder (created if missing).

    Returns
    -------
    list of Path, the files written.
    """
    if not results:
        raise ValueError("results must hold at least one run, got none")
    missing = [k for k in results if k not in summaries]
    if missing:
        raise ValueError(f"summaries lacks the runs {missing}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summaries = {k: summaries[k] for k in results}
    return [
        _compare_spectra(results, summaries, out / "compare_spectra.png"),
        _compare_tones(summaries, _scene_name(results, summaries), out / "compare_tones.png"),
    ]
