"""``plant_change.png``: a run whose plant changes, or that identifies its path online, over time.

Three panels sharing the time axis (s from the start of the excited run), the plant changes marked:
the referenced lines' attenuation (worst foot, each line against the passive level of the plant of its
time); the online model's error at those lines (matrix measure, dB); the auxiliary noise (V per actuator)
and the model's estimate of its rms at the sensors against the rms control error.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..testbed.change_metrics import RECOVERED_DB, tone_track
from . import pyplot, save
from .titles import figure_title


def write_plant_change_figure(result, summary: dict, path: Path) -> Path | None:
    """Write the figure; None (nothing written) for a run with neither plant changes nor online identification."""
    track = tone_track(result) if result.scene.changes or result.online else None
    online = result.online
    if track is None and not online:
        return None
    plt = pyplot()
    n_panels = 1 + (2 if online else 0)
    fig, axes = plt.subplots(n_panels, 1, figsize=(10, 2.6 * n_panels + 0.8), sharex=True, squeeze=False)
    axes = axes[:, 0]
    ax = axes[0]
    if track is not None:
        t = np.array(track["time_s"])
        att = track["attenuation_db"]  # (n_t, n_lines, L)
        for i, lab in enumerate(track["labels"]):
            ax.plot(t, np.min(att[:, i, :], axis=1), lw=1.0, label=f"{lab} (worst sensor)")
        ax.axhline(RECOVERED_DB, color="k", ls=":", lw=0.8, label=f"{RECOVERED_DB:g} dB")
    ax.set_ylabel("attenuation, dB")
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(fontsize=7, ncol=3, loc="lower right")
    if online:
        ts = np.array(online["time_s"])
        me = online["modelling_error_db"]
        mat = np.array(me["matrix"], dtype=float)
        for i, lab in enumerate(me["lines"]):
            axes[1].plot(ts, mat[:, i], lw=1.0, label=lab)
        axes[1].axhline(-20.0, color="k", ls=":", lw=0.8, label="-20 dB")
        axes[1].set_ylabel("online model error\n10 log ||S-Ŝ||²/||S||², dB", fontsize=8)
        axes[1].grid(True, lw=0.3, alpha=0.5)
        axes[1].legend(fontsize=7, ncol=4, loc="upper right")
        ax3 = axes[2]
        ax3.semilogy(
            ts, _pos(online["model_noise_rms"]), lw=1.0, color="tab:orange", label="noise at the sensors (model), rms"
        )
        ax3.semilogy(ts, _pos(online["control_error_rms"]), lw=1.0, color="tab:blue", label="control error e - Ŝv, rms")
        ax3.set_ylabel("m/s²")
        ax3.grid(True, lw=0.3, alpha=0.5)
        axr = ax3.twinx()
        axr.plot(
            ts, np.array(online["noise_v"], dtype=float), lw=1.0, color="tab:green", label="noise per actuator, V rms"
        )
        axr.set_ylabel("V", color="tab:green")
        h1, l1 = ax3.get_legend_handles_labels()
        h2, l2 = axr.get_legend_handles_labels()
        ax3.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper right")
    for a in axes:
        a.axvline(result.n_off / result.control_hz, color="k", lw=0.8)
        for c in result.scene.changes:
            a.axvline(c.at_s, color="tab:red", lw=1.0, ls="--")
    axes[-1].set_xlabel("time, s (black: control on; red dashed: plant changes)")
    scheme = f"online identification: {online['scheme']}" if online else "online identification off"
    fig.suptitle(f"{figure_title(summary, result)}\nplant changes and {scheme}", fontsize=10)
    fig.tight_layout()
    save(fig, path)
    return path


def _pos(x) -> np.ndarray:
    a = np.array([np.nan if v is None else v for v in x], dtype=float)
    return np.where(a > 0, a, np.nan)
