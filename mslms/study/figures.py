"""Figures of a study (matplotlib, Agg, written atomically).

- ``sweep_<key>.png`` for every swept key: the attenuation of the referenced lines at the worst sensor
  (``ref_worst_db``) against the key's value, one colour per controller; for a grid axis with other swept
  keys, the worst (solid) and the mean (dashed) over the other keys at each value; diverged points are
  crosses, failed points are left out (counted in the legend);
- ``map_<key1>_vs_<key2>.png`` when exactly two numeric grid axes are swept (no random draws): one panel
  per controller, each cell that attenuation (a number in the cell, "div" when the controller diverged,
  grey when the point failed), one colour scale for all panels: the robustness map.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..plots import pyplot, save

Y = "ref_worst_db"
Y_LABEL = "referenced lines, worst sensor, dB"


def _slug(key: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", key).strip("_")


def _numeric(values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def json_key(v) -> str:
    return repr(v)


def _controllers(rows):
    return list(dict.fromkeys(r["controller"] for r in rows))


def sweep_figure(rows: list[dict], key: str, grid: bool, others: bool, path: Path, scene: str) -> Path:
    """Attenuation against ``key`` (see the module docstring)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.0, 4.2), layout="constrained")
    values = list(dict.fromkeys(r[key] for r in rows))
    numeric = _numeric(values)
    pos = {json_key(v): (v if numeric else i) for i, v in enumerate(values)}
    for i, name in enumerate(_controllers(rows)):
        color = f"C{i % 10}"
        mine = [r for r in rows if r["controller"] == name]
        ran = [r for r in mine if r[Y] is not None]
        failed = len(mine) - len(ran)
        x = np.array([pos[json_key(r[key])] for r in ran], dtype=float)
        y = np.array([r[Y] for r in ran], dtype=float)
        div = np.array([r["status"] == "diverged" for r in ran], dtype=bool)
        label = name + (f" ({failed} failed)" if failed else "")
        if grid and len(ran):
            xs = sorted(set(x.tolist()))
            worst = [y[x == v].min() for v in xs]
            ax.plot(xs, worst, "-", color=color, label=label + (": worst" if others else ""))
            if others:
                ax.plot(xs, [y[x == v].mean() for v in xs], "--", color=color, label=f"{name}: mean")
            label = None
        ax.scatter(x[~div], y[~div], s=14, color=color, alpha=0.5, label=label)
        if div.any():
            ax.scatter(x[div], y[div], s=36, marker="x", color=color, label=f"{name}: diverged")
    if not numeric:
        ax.set_xticks(range(len(values)), [str(v) for v in values])
    elif min(values) > 0 and max(values) >= 4 * min(values):  # a scale factor over a wide range: log axis
        ax.set_xscale("log")
        ax.set_xticks(sorted(values)[:: max(1, len(values) // 8)], minor=False)
        from matplotlib.ticker import FuncFormatter, NullFormatter

        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel(key)
    ax.set_ylabel(f"attenuation, {Y_LABEL}")
    ax.set_title(f"{scene}: attenuation against {key}", fontsize=10)
    ax.ticklabel_format(axis="y", useOffset=False)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    save(fig, path)
    return path


def map_figure(rows: list[dict], kx: str, ky: str, path: Path, scene: str) -> Path:
    """The robustness map over two grid axes (see the module docstring)."""
    plt = pyplot()
    names = _controllers(rows)
    xs = sorted(dict.fromkeys(r[kx] for r in rows))
    ys = sorted(dict.fromkeys(r[ky] for r in rows))
    grids = {}
    for name in names:
        z = np.full((len(ys), len(xs)), np.nan)
        status = np.full((len(ys), len(xs)), "", dtype=object)
        for r in rows:
            if r["controller"] != name:
                continue
            j, i = ys.index(r[ky]), xs.index(r[kx])
            status[j, i] = r["status"]
            if r[Y] is not None:
                z[j, i] = r[Y]
        grids[name] = (z, status)
    finite = np.concatenate([z[np.isfinite(z)] for z, _ in grids.values()] + [np.zeros(0)])
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if vmax <= vmin:
        vmax = vmin + 1.0
    cols = 2 if len(names) == 4 else min(len(names), 3)
    nrows = -(-len(names) // cols)
    fig, axes = plt.subplots(
        nrows, cols, figsize=(3.8 * cols + 1.2, 3.3 * nrows + 0.5), squeeze=False, layout="constrained"
    )
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.85")  # a failed point: grey
    im = None
    for ax, name in zip(axes.flat, names, strict=False):
        z, status = grids[name]
        im = ax.imshow(z, origin="lower", cmap=cmap, vmin=vmin, vmax=vmax, aspect="auto")
        for j in range(len(ys)):
            for i in range(len(xs)):
                text = "fail" if status[j, i] == "failed" else ("" if np.isnan(z[j, i]) else f"{z[j, i]:.0f}")
                text = "0" if text == "-0" else text
                if status[j, i] == "diverged":
                    text += "\ndiv"
                level = 0.0 if np.isnan(z[j, i]) else (z[j, i] - vmin) / (vmax - vmin)
                ax.text(i, j, text, ha="center", va="center", fontsize=7, color="k" if level > 0.6 else "w")
        ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs], fontsize=7)
        ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys], fontsize=7)
        ax.set_xlabel(kx, fontsize=8)
        ax.set_ylabel(ky, fontsize=8)
        ax.set_title(name, fontsize=9)
    for ax in list(axes.flat)[len(names) :]:
        ax.set_visible(False)
    fig.suptitle(f"{scene}: attenuation, {Y_LABEL}", fontsize=10)
    if im is not None:
        fig.colorbar(im, ax=axes.ravel().tolist(), shrink=0.8, label="dB")
    save(fig, path)
    return path


def write_sweep_figures(rows: list[dict], grid_keys: list[str], random_keys: list[str], out: Path, scene: str):
    """Every figure of the module docstring; the paths written."""
    out = Path(out)
    keys = grid_keys + random_keys
    paths = []
    for key in keys:
        others = len(keys) > 1
        paths.append(sweep_figure(rows, key, key in grid_keys, others, out / f"sweep_{_slug(key)}.png", scene))
    if len(grid_keys) == 2 and not random_keys and all(_numeric([r[k] for r in rows]) for k in grid_keys):
        kx, ky = grid_keys
        paths.append(map_figure(rows, kx, ky, out / f"map_{_slug(kx)}_vs_{_slug(ky)}.png", scene))
    return paths
