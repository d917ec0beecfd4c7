"""Figures like the paper's figures 6-14: desired vs output, and the estimation error per algorithm."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import pyplot, save

_WINDOW_S = 0.01  # the last 10 ms of each run, as the paper shows a few periods


def _tail(run, fs_hz):
    n = min(run.d.size, int(_WINDOW_S * fs_hz))
    t = (np.arange(run.d.size) / fs_hz)[-n:] * 1e3
    return t, slice(run.d.size - n, run.d.size)


def write_paper_figures(result, out_dir: Path) -> list[Path]:
    """Per case: ``{case}_lms_mpsm.png`` (fig. 6/9/12), ``{case}_smlms.png`` (fig. 7/10/13),
    ``{case}_error.png`` (fig. 8/11/14); plus ``robustness.png``. Returns the paths written."""
    plt = pyplot()
    fs = result.config.fs_hz
    written = []
    for case, runs in result.runs.items():
        for name, algos in (("lms_mpsm", ("lms", "mpsm-lms")), ("smlms", ("sm-lms1", "sm-lms2"))):
            algos = [a for a in algos if a in runs]
            if not algos:
                continue
            fig, axes = plt.subplots(len(algos), 1, figsize=(8, 2.6 * len(algos)), sharex=True, squeeze=False)
            for ax, a in zip(axes[:, 0], algos, strict=True):
                t, sl = _tail(runs[a], fs)
                ax.plot(t, runs[a].d[sl], "k-", lw=1.2, label="desired d")
                ax.plot(t, runs[a].output[sl], "r--", lw=1.0, label="output y* = -S y")
                ax.set_title(f"{case}: {a}" + (" (DIVERGED)" if runs[a].diverged else ""))
                ax.set_ylabel("amplitude")
                ax.legend(loc="upper right", fontsize=8)
            axes[-1, 0].set_xlabel("time, ms")
            fig.tight_layout()
            path = out_dir / f"{case}_{name}.png"
            save(fig, path)
            written.append(path)
        fig, axes = plt.subplots(len(runs), 1, figsize=(8, 1.8 * len(runs)), sharex=True, squeeze=False)
        lim = max(np.max(np.abs(r.e[_tail(r, fs)[1]])) for r in runs.values())
        for ax, (a, r) in zip(axes[:, 0], runs.items(), strict=True):
            t, sl = _tail(r, fs)
            ax.plot(t, r.e[sl], lw=0.9)
            ax.set_ylim(-1.1 * lim, 1.1 * lim)
            ax.set_ylabel("e")
            ax.set_title(f"{case}: estimation error, {a}: {r.rms_error_db():.2f} dB", fontsize=9)
        axes[-1, 0].set_xlabel("time, ms")
        fig.tight_layout()
        path = out_dir / f"{case}_error.png"
        save(fig, path)
        written.append(path)
    if result.robustness:
        fig, ax = plt.subplots(figsize=(8, 3.2))
        labels = ["nominal", *result.robustness]
        cases = list(result.runs)
        width = 0.8 / len(labels)
        for i, lab in enumerate(labels):
            src = {c: result.runs[c]["mpsm-lms"] for c in cases} if lab == "nominal" else result.robustness[lab]
            vals = [np.nan if src[c].diverged else src[c].rms_error_db() for c in cases]
            ax.bar(np.arange(len(cases)) + i * width, vals, width, label=lab)
        ax.set_xticks(np.arange(len(cases)) + width * (len(labels) - 1) / 2, cases)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_ylabel("rms error, dB re. d")
        ax.set_title("MPSM-LMS robustness (designed on the nominal plant; missing bar = diverged)")
        ax.legend(fontsize=7)
        fig.tight_layout()
        path = out_dir / "robustness.png"
        save(fig, path)
        written.append(path)
    return written
