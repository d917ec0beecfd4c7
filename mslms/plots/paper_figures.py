"""Figures like the paper's figures 6-14: desired vs output, and the estimation error per algorithm."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..paper.reproduction import BEYOND_PAPER
from . import pyplot, save

_WINDOW_S = 0.01  # the last 10 ms of each run, as the paper shows a few periods
# time-response figures: name -> algorithms overlaid (fig. 6/9/12 with the predictive variant, fig. 7/10/13)
_RESPONSES = (("lms_mpsm", ("lms", "mpsm-lms", "mpsm-lms-ar")), ("smlms", ("sm-lms1", "sm-lms2")))


def _tail(run, fs_hz):
    n = min(run.d.size, int(_WINDOW_S * fs_hz))
    t = (np.arange(run.d.size) / fs_hz)[-n:] * 1e3
    return t, slice(run.d.size - n, run.d.size)


def write_paper_figures(result, out_dir: Path) -> list[Path]:
    """Figures of both settings of a :class:`mslms.paper.reproduction.PaperResult`.

    Paper setting, per case: ``{case}_lms_mpsm.png`` (fig. 6/9/12, with the predictive variant when run),
    ``{case}_smlms.png`` (fig. 7/10/13), ``{case}_error.png`` (fig. 8/11/14); plus ``robustness.png``.
    The realistic-latency setting: ``realistic_{case}_error.png`` and ``realistic_robustness.png`` (the
    time responses are left out to keep the run fast). Returns the paths written.
    """
    written = _write_setting(result, Path(out_dir), "", "paper setting", responses=True)
    if result.realistic_latency is not None:
        written += _write_setting(result.realistic_latency, Path(out_dir), "realistic_", "realistic latency")
    return written


def _write_setting(result, out_dir: Path, prefix: str, setting: str, responses: bool = False) -> list[Path]:
    plt = pyplot()
    fs = result.config.fs_hz
    written = []
    for case, runs in result.runs.items():
        for name, algos in _RESPONSES if responses else ():
            algos = [a for a in algos if a in runs]
            if not algos:
                continue
            fig, axes = plt.subplots(len(algos), 1, figsize=(8, 2.6 * len(algos)), sharex=True, squeeze=False)
            for ax, a in zip(axes[:, 0], algos, strict=True):
                t, sl = _tail(runs[a], fs)
                ax.plot(t, runs[a].d[sl], "k-", lw=1.2, label="desired d")
                ax.plot(t, runs[a].output[sl], "r--", lw=1.0, label="output y* = -S y")
                beyond = " (beyond the paper: AR disturbance predictor)" if a in BEYOND_PAPER else ""
                ax.set_title(f"{setting}, {case}: {a}{beyond}" + (" (DIVERGED)" if runs[a].diverged else ""))
                ax.set_ylabel("amplitude")
                ax.legend(loc="upper right", fontsize=8)
            axes[-1, 0].set_xlabel("time, ms")
            fig.tight_layout()
            path = out_dir / f"{prefix}{case}_{name}.png"
            save(fig, path)
            written.append(path)
        fig, axes = plt.subplots(len(runs), 1, figsize=(8, 1.8 * len(runs)), sharex=True, squeeze=False)
        lim = max(np.max(np.abs(r.e[_tail(r, fs)[1]])) for r in runs.values())
        for ax, (a, r) in zip(axes[:, 0], runs.items(), strict=True):
            t, sl = _tail(r, fs)
            ax.plot(t, r.e[sl], lw=0.9)
            ax.set_ylim(-1.1 * lim, 1.1 * lim)
            ax.set_ylabel("e")
            beyond = " (beyond the paper)" if a in BEYOND_PAPER else ""
            ax.set_title(f"{setting}, {case}: estimation error, {a}{beyond}: {r.rms_error_db():.2f} dB", fontsize=9)
        axes[-1, 0].set_xlabel("time, ms")
        fig.tight_layout()
        path = out_dir / f"{prefix}{case}_error.png"
        save(fig, path)
        written.append(path)
    if result.robustness:
        fig, ax = plt.subplots(figsize=(11, 3.4))
        algos = list(next(iter(next(iter(result.robustness.values())).values())))  # mpsm-lms [, mpsm-lms-ar]
        bars = [(lab, a) for a in algos for lab in ("nominal", *result.robustness)]
        cases = list(result.runs)
        width = 0.8 / len(bars)
        for i, (lab, a) in enumerate(bars):
            src = {c: result.runs[c][a] if lab == "nominal" else result.robustness[lab][c][a] for c in cases}
            vals = [np.nan if src[c].diverged else src[c].rms_error_db() for c in cases]
            star = " (beyond the paper)" if a in BEYOND_PAPER else ""
            ax.bar(np.arange(len(cases)) + i * width, vals, width, label=f"{a}{star}: {lab}")
        ax.set_xticks(np.arange(len(cases)) + width * (len(bars) - 1) / 2, cases)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_ylabel("rms error, dB re. d")
        ax.set_title(f"{setting}: robustness (designed on the nominal plant; missing bar = diverged)", fontsize=9)
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
        fig.tight_layout()
        path = out_dir / f"{prefix}robustness.png"
        save(fig, path)
        written.append(path)
    return written
