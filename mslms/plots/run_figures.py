"""Figures of one run: steady spectra off vs on, the switch-on transient, the drive, the weight norms.

Every figure is titled with the scene name and the controller (and flags a diverged run).  Spectra are
Hann-windowed amplitude spectra scaled so that a sinusoid of peak amplitude A that falls on a bin reads
20 log10(A) dB re 1 (sensor unit).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.arrays import DiskArray, row_blocks, tail_rows
from ..testbed.evaluate import steady_windows
from . import pyplot, save
from .online_figures import write_plant_change_figure
from .titles import figure_title

ACCEL_UNIT = "m/s²"
_SWITCH_BEFORE_S = 0.1
_SWITCH_AFTER_S = 0.3
_MAX_TRACE_POINTS = 6000  # long traces are drawn as their min/max envelope per pixel-sized bin
_LABEL_FONTSIZE = 7
_LEVEL_STEP = 0.075  # axes fraction between stacked rows of tone labels
_LIMITS_IN_VIEW = 0.2  # drive limits are drawn in view when the peak drive reaches this fraction of them


# ---- shared helpers (also used by compare_figures) ----------------------------------------------------------
def amplitude_spectrum(x: np.ndarray, fs_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided Hann-windowed amplitude spectrum of a record (n,) or (n, L) along axis 0.

    Returns (freq_hz (n // 2 + 1,), amplitude (n // 2 + 1, L)) in the units of x; a sinusoid of peak
    amplitude A centred on a bin reads A (coherent gain of the window removed).
    """
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    n = x.shape[0]
    w = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n) / n)  # periodic Hann
    spec = np.abs(np.fft.rfft(x * w[:, None], axis=0)) / np.sum(w)
    spec[1 : (n + 1) // 2] *= 2.0  # DC and (n even) Nyquist have no negative-frequency twin
    return np.fft.rfftfreq(n, 1.0 / fs_hz), spec


def to_db(amp: np.ndarray, floor: float) -> np.ndarray:
    return 20.0 * np.log10(np.maximum(amp, floor))


def finite_peak(*arrays) -> float:
    """Largest finite value over the arrays (1e-300 if none), for a dB floor that survives a NaN record."""
    vals = [float(np.max(a[np.isfinite(a)])) for a in map(np.asarray, arrays) if np.any(np.isfinite(a))]
    return max([*vals, 1e-300])


def spectrum_xmax(control_hz: float, tones: list[dict]) -> float:
    """min(control_hz / 2, 1.3 x the highest tone); control_hz / 2 without tones."""
    nyq = 0.5 * control_hz
    freqs = [float(t["freq_hz"]) for t in tones if t.get("freq_hz") is not None]
    return min(nyq, 1.3 * max(freqs)) if freqs else nyq


def set_db_limits(ax, curves: list[np.ndarray], n_label_levels: int, span_db: float = 120.0) -> None:
    """y limits from the curves shown, leaving head room at the top for ``n_label_levels`` rows of labels."""
    vals = np.concatenate([np.ravel(c) for c in curves if np.size(c)]) if curves else np.zeros(1)
    vals = vals[np.isfinite(vals)]
    if vals.size == 0:
        vals = np.zeros(1)
    hi = float(np.max(vals))
    lo = max(float(np.min(vals)), hi - span_db)
    if hi - lo < 10.0:
        lo = hi - 10.0
    lo -= 3.0
    hi += 3.0
    data_frac = 1.0 - 0.03 - _LEVEL_STEP * n_label_levels  # the data keeps the lower part of the axes
    ax.set_ylim(lo, lo + (hi - lo) / max(data_frac, 0.3))


def tone_label_levels(tones: list[dict], xmax: float, axes_width_in: float) -> list[tuple[dict, int]]:
    """Tones inside (0, xmax] with a label row each, so that no two labels in a row overlap.

    Label widths are estimated from the character count at ``_LABEL_FONTSIZE`` against the axes width.
    """
    shown = sorted(
        (t for t in tones if t.get("freq_hz") is not None and 0.0 < float(t["freq_hz"]) <= xmax),
        key=lambda t: float(t["freq_hz"]),
    )
    char_frac = (_LABEL_FONTSIZE * 0.62 / 72.0) / max(axes_width_in, 1.0)  # one character, axes fraction
    row_end: list[float] = []  # right edge (axes fraction) of the last label in each row
    out = []
    for t in shown:
        x = float(t["freq_hz"]) / xmax
        half = 0.5 * (len(str(t["label"])) + 1.5) * char_frac
        for level, end in enumerate(row_end):
            if x - half > end:
                row_end[level] = x + half
                break
        else:
            level = len(row_end)
            row_end.append(x + half)
        out.append((t, level))
    return out


def mark_tones(ax, placed: list[tuple[dict, int]], labels: bool = True) -> None:
    """A thin vertical line at every tone and (``labels``) its label in its row at the top of the axes."""
    trans = ax.get_xaxis_transform()  # x in data, y in axes fraction
    for t, level in placed:
        f = float(t["freq_hz"])
        ax.axvline(f, color="0.45", lw=0.6, ls=":", zorder=0.5)
        if not labels:
            continue
        ax.text(
            f,
            0.985 - level * _LEVEL_STEP,
            str(t["label"]),
            transform=trans,
            ha="center",
            va="top",
            fontsize=_LABEL_FONTSIZE,
            color="0.2",
            zorder=5,
            bbox={"boxstyle": "square,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.8},
        )


def n_levels(placed: list[tuple[dict, int]]) -> int:
    return 1 + max((lv for _, lv in placed), default=-1)


def label_height_ratios(n_axes: int, levels: int) -> list[float]:
    """Stacked axes sharing x, tone labels in the top one only: it is taller by its label rows, so that the
    data of every axes gets the same height."""
    data_frac_top = max(1.0 - 0.03 - _LEVEL_STEP * levels, 0.3)
    return [0.97 / data_frac_top] + [1.0] * (n_axes - 1)


def envelope(t: np.ndarray, x: np.ndarray, max_points: int = _MAX_TRACE_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """(t, x) thinned to the min and max of each of ``max_points // 2`` bins (looks like the full trace)."""
    n = x.size
    if n <= max_points:
        return t, x
    nb = max_points // 2
    edges = np.linspace(0, n, nb + 1).astype(int)
    lo = np.minimum.reduceat(x, edges[:-1])
    hi = np.maximum.reduceat(x, edges[:-1])
    tm = t[(edges[:-1] + edges[1:]) // 2]
    return np.repeat(tm, 2), np.column_stack([lo, hi]).ravel()


def envelope_rows(t: np.ndarray, x, column: int, max_points: int = _MAX_TRACE_POINTS):
    """:func:`envelope` of column ``column`` of an ndarray or of a record on disk, read block by block."""
    if not isinstance(x, DiskArray):
        return envelope(t, x[:, column], max_points)
    n = x.shape[0]
    if n <= max_points:
        return envelope(t, np.asarray(x)[:, column], max_points)
    nb = max_points // 2
    edges = np.linspace(0, n, nb + 1).astype(int)
    lo, hi = np.full(nb, np.inf), np.full(nb, -np.inf)
    for a, block in row_blocks(x):
        col = block[:, column]
        i0, i1 = np.searchsorted(edges, [a, a + col.size], side="right") - 1
        for i in range(max(i0, 0), min(i1, nb - 1) + 1):  # the bins this block overlaps
            seg = col[max(edges[i], a) - a : min(edges[i + 1], a + col.size) - a]
            if seg.size:
                lo[i], hi[i] = min(lo[i], seg.min()), max(hi[i], seg.max())
    tm = t[(edges[:-1] + edges[1:]) // 2]
    return np.repeat(tm, 2), np.column_stack([lo, hi]).ravel()


def limit_rows(limits, m: int) -> np.ndarray | None:
    """Drive limits as an (M, 2) array of (low, high), or None (scalar L means (-L, L))."""
    if limits is None:
        return None
    lim = np.asarray(limits, dtype=float)
    if lim.ndim == 0:
        return np.tile([-abs(float(lim)), abs(float(lim))], (m, 1))
    if lim.shape == (2,):
        return np.tile(lim, (m, 1))
    return lim.reshape(m, 2)


def _g(v) -> str:
    return "n/a" if v is None else f"{v:.3g}"


def legend_above(ax, ncol: int = 4) -> None:
    """The axes' legend in one row just above its top right corner (out of the way of dense traces)."""
    ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=7, framealpha=0.85, ncol=ncol, borderaxespad=0.2)


def _window_text(sl: slice, fs: float) -> str:
    return f"{sl.start / fs:.2f}–{sl.stop / fs:.2f} s"


# ---- the figures ------------------------------------------------------------------------------------------
def _spectra(result, summary, path: Path) -> Path:
    plt = pyplot()
    fs = result.control_hz
    off, on = steady_windows(result)
    names = list(result.error_names)
    L = len(names)
    tones = summary.get("tones", [])
    xmax = spectrum_xmax(fs, tones)
    width = 10.0
    placed = tone_label_levels(tones, xmax, 0.86 * width)
    ratios = label_height_ratios(L, n_levels(placed))
    fig, axes = plt.subplots(
        L,
        1,
        figsize=(width, 2.2 * sum(ratios) + 1.0),
        sharex=True,
        squeeze=False,
        gridspec_kw={"height_ratios": ratios},
    )
    ok = off.stop - off.start >= 8 and on.stop - on.start >= 8
    if ok:
        f, a_off = amplitude_spectrum(result.error[off], fs)
        _, a_on = amplitude_spectrum(result.error[on], fs)
        floor = 1e-9 * finite_peak(a_off, a_on)
        d_off, d_on = to_db(a_off, floor), to_db(a_on, floor)
        band = f <= xmax
    for j, ax in enumerate(axes[:, 0]):
        if ok:
            ax.plot(f[band], d_off[band, j], color="0.25", lw=0.9, label=f"control off ({_window_text(off, fs)})")
            ax.plot(
                f[band],
                d_on[band, j],
                color="tab:red",
                lw=0.9,
                alpha=0.85,
                label=f"control on ({_window_text(on, fs)})",
            )
            set_db_limits(ax, [d_off[band, j], d_on[band, j]], n_levels(placed) if j == 0 else 0)
            bb = summary.get("broadband_attenuation_db", {}).get(names[j])
            bb_text = None if bb is None else f"broadband attenuation {round(bb, 1) + 0.0:.1f} dB"
            ax.legend(loc="best", fontsize=7, framealpha=0.85, title=bb_text, title_fontsize=7)
        else:
            ax.text(0.5, 0.5, "steady windows too short for a spectrum", transform=ax.transAxes, ha="center")
        mark_tones(ax, placed, labels=j == 0)
        ax.set_xlim(0.0, xmax)
        ax.set_ylabel(f"{names[j]}\namplitude, dB re 1 {ACCEL_UNIT}", fontsize=8)
        ax.grid(True, lw=0.3, alpha=0.5)
    n_fft = off.stop - off.start
    axes[-1, 0].set_xlabel(f"frequency, Hz   (Hann window, {n_fft} samples, bin {fs / max(n_fft, 1):.2f} Hz)")
    fig.suptitle(f"{figure_title(summary, result)}\nerror spectra, steady state: control off vs on", fontsize=10)
    fig.tight_layout()
    save(fig, path)
    return path


def _mark_divergence(
    ax, result, t_ref: float, t_lo: float | None = None, t_hi: float | None = None, label: bool = True
) -> bool:
    """Red dashed line at the divergence time (relative to t_ref) if it lies in [t_lo, t_hi]."""
    if result.divergence_index is None:
        return False
    td = result.divergence_index / result.control_hz - t_ref
    if (t_lo is not None and td < t_lo) or (t_hi is not None and td > t_hi):
        return False
    ax.axvline(td, color="tab:red", ls="--", lw=1.0, label="diverged" if label else None)
    return True


def _switch_on(result, summary, path: Path) -> Path:
    plt = pyplot()
    fs = result.control_hz
    t_on = result.n_off / fs
    a = max(0, result.n_off - round(_SWITCH_BEFORE_S * fs))
    b = min(result.n_samples, result.n_off + round(_SWITCH_AFTER_S * fs))
    t = np.arange(a, b) / fs - t_on
    names = list(result.error_names)
    fig, axes = plt.subplots(len(names), 1, figsize=(10, 1.9 * len(names) + 0.9), sharex=True, squeeze=False)
    shown_div = False
    for j, ax in enumerate(axes[:, 0]):
        tt, xx = envelope(t, result.error[a:b, j])
        ax.plot(tt, xx, lw=0.5, color="tab:blue")
        ax.axvline(0.0, color="k", lw=1.0, label="control switched on")
        if b > a:
            shown_div = _mark_divergence(ax, result, t_on, t[0], t[-1]) or shown_div
        ax.set_ylabel(f"{names[j]}\n{ACCEL_UNIT}", fontsize=8)
        ax.grid(True, lw=0.3, alpha=0.5)
        if j == 0:
            legend_above(ax)
    if b > a:
        axes[-1, 0].set_xlim(t[0], t[-1])
    axes[-1, 0].set_xlabel(f"time since switch-on, s   (switch-on at t = {t_on:.3f} s of the excited run)")
    note = ""
    if result.divergence_index is not None and not shown_div:
        note = f"\n(divergence at t = {result.divergence_index / fs:.3f} s lies outside this window)"
    fig.suptitle(f"{figure_title(summary, result)}\nerror sensors through the switch-on{note}", fontsize=10)
    fig.tight_layout()
    save(fig, path)
    return path


def _drive(result, summary, path: Path) -> Path:
    plt = pyplot()
    fs = result.control_hz
    t_on = result.n_off / fs
    names = list(result.actuator_names) or [f"actuator {i}" for i in range(result.drive.shape[1])]
    M = result.drive.shape[1]
    drive = tail_rows(result.drive, result.n_off)
    t = np.arange(drive.shape[0]) / fs
    lim = limit_rows(result.drive_limits, M)
    traces = [envelope_rows(t, drive, m) for m in range(M)] if drive.shape[0] else []
    peak = max((float(np.max(np.abs(vv))) for _, vv in traces), default=0.0)
    # limits far outside the drive would flatten it to a line: then they are named instead of drawn in view
    lim_in_view = lim is not None and peak >= _LIMITS_IN_VIEW * float(np.min(np.abs(lim)))
    fig, axes = plt.subplots(max(M, 1), 1, figsize=(10, 1.7 * max(M, 1) + 1.0), sharex=True, sharey=True, squeeze=False)
    for m, ax in enumerate(axes[:, 0]):
        if m >= M or drive.shape[0] == 0:
            ax.text(0.5, 0.5, "no drive recorded in the on window", transform=ax.transAxes, ha="center")
            continue
        tt, vv = traces[m]
        ax.plot(tt, vv, lw=0.5, color="tab:green", label="drive")
        if lim_in_view:
            ax.axhline(lim[m, 0], color="k", ls="--", lw=0.8, label="drive limits")
            ax.axhline(lim[m, 1], color="k", ls="--", lw=0.8)
        _mark_divergence(ax, result, t_on)
        ax.set_ylabel(f"{names[m]}\nV", fontsize=8)
        ax.grid(True, lw=0.3, alpha=0.5)
        if m == 0:
            legend_above(ax)
    if lim is not None and not lim_in_view and peak > 0:
        axes[0, 0].set_ylim(-1.15 * peak, 1.15 * peak)
    if t.size:
        axes[-1, 0].set_xlim(0.0, t[-1])
    axes[-1, 0].set_xlabel("time since switch-on, s")
    eff = summary.get("effort")
    sub = "drive voltages, on window"
    if eff:
        sub += (
            f"  (rms {_g(eff['rms_v'])} V, peak {_g(eff['peak_v'])} V, "
            f"{100 * (eff['saturated_fraction'] or 0.0):.1f} % of samples at a limit)"
        )
    if lim is None:
        sub += "\nno drive limits"
    elif not lim_in_view:
        rng = ", ".join(sorted({f"({_g(a)}, {_g(b)}) V" for a, b in lim}))
        sub += (
            f"\ndrive limits {rng} are off this scale "
            f"(peak drive = {100 * peak / float(np.min(np.abs(lim))):.2g} % of the nearest limit)"
        )
    fig.suptitle(f"{figure_title(summary, result)}\n{sub}", fontsize=10)
    fig.tight_layout()
    save(fig, path)
    return path


def _weights(result, summary, path: Path) -> Path:
    plt = pyplot()
    fs = result.control_hz
    t_on = result.n_off / fs
    w = np.asarray(result.weights)
    idx = np.asarray(result.weight_index)
    fig, ax = plt.subplots(figsize=(10, 3.6))
    if w.size == 0 or idx.size == 0 or w.ndim < 2:
        ax.text(
            0.5,
            0.5,
            f"no adaptive weights (controller: {result.controller})",
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=11,
        )
        ax.set_axis_off()
    else:
        norm = np.sqrt(np.sum(w.reshape(w.shape[0], w.shape[1], -1) ** 2, axis=2))  # (n_w, M)
        t = idx / fs - t_on
        names = list(result.actuator_names)
        for m in range(norm.shape[1]):
            ax.plot(t, norm[:, m], lw=1.0, label=names[m] if m < len(names) else f"actuator {m}")
        _mark_divergence(ax, result, t_on)
        ax.set_xlabel("time since switch-on, s")
        ax.set_ylabel("‖w‖ (all references and taps)")
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.legend(loc="best", fontsize=7, framealpha=0.85, ncol=min(4, norm.shape[1] + 1))
        shape = "x".join(str(s) for s in w.shape[1:])
        ax.set_title(f"weight norm per actuator ({w.shape[0]} snapshots of M x R x taps = {shape})", fontsize=9)
    fig.suptitle(figure_title(summary, result), fontsize=10)
    fig.tight_layout()
    save(fig, path)
    return path


def write_run_figures(result, summary: dict, out_dir) -> list[Path]:
    """Write ``spectra.png``, ``switch_on.png``, ``drive.png`` and ``weights.png`` for one run, and
    ``plant_change.png`` when its plant changes or it identifies its path online.

    Parameters
    ----------
    result : SimResult
    summary : dict
        ``mslms.testbed.evaluate.summarize(result)`` (tones, broadband attenuation, effort, divergence).
    out_dir : path
        Folder (created if missing).

    Returns
    -------
    list of Path, the files written, in the order above.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures = [
        _spectra(result, summary, out / "spectra.png"),
        _switch_on(result, summary, out / "switch_on.png"),
        _drive(result, summary, out / "drive.png"),
        _weights(result, summary, out / "weights.png"),
    ]
    changed = write_plant_change_figure(result, summary, out / "plant_change.png")
    return figures + ([changed] if changed is not None else [])
