"""The ``mslms design`` figure: predicted sensitivity of the MPSMC loop per error sensor, mesh lines marked."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import pyplot, save


def write_design_figure(report, out_path) -> Path:
    """Predicted |S_ll(f)| in dB over 0 .. Nyquist, one panel per error sensor, with σ_max(S) dashed.

    Parameters
    ----------
    report : mslms.testbed.design.DesignReport
        Uses ``analysis`` (``freqs_hz`` (n_freq,), ``sensitivity_db`` (n_freq, L), ``sigma_max_db``
        (n_freq,)), ``lines`` (labels and ``freqs_hz`` of the excitation lines, marked), ``error_names``.
    out_path : path

    Returns
    -------
    Path
    """
    plt = pyplot()
    a = report.analysis
    f = np.asarray(a.freqs_hz, float)
    s_db = np.asarray(a.sensitivity_db, float)
    names = list(report.error_names)
    if s_db.shape != (f.size, len(names)):
        raise ValueError(f"sensitivity_db must have shape ({f.size}, {len(names)}), got {s_db.shape}")
    n = len(names)
    fig, axes = plt.subplots(n, 1, figsize=(8.5, 1.9 * n + 1.1), sharex=True, squeeze=False)
    lo = max(float(np.min(s_db)), -60.0) - 3.0
    hi = max(float(np.max(a.sigma_max_db)), 3.0) + 3.0
    for j, (ax, name) in enumerate(zip(axes[:, 0], names, strict=True)):
        ax.plot(f, s_db[:, j], color="tab:blue", lw=1.1, label=f"|S| {name}")
        ax.plot(f, a.sigma_max_db, color="0.4", lw=0.8, ls="--", label="σ_max(S)")
        ax.axhline(0.0, color="k", lw=0.8)
        for k, fl in enumerate(report.lines.freqs_hz):
            ax.axvline(fl, color="tab:red", lw=0.6, alpha=0.6, label="mesh lines" if k == 0 else None)
        ax.set_ylim(lo, hi)
        ax.set_ylabel("dB", fontsize=8)
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.legend(loc="upper right", fontsize=7, framealpha=0.85)
    axes[-1, 0].set_xlim(0.0, float(f[-1]))
    axes[-1, 0].set_xlabel("frequency, Hz")
    state = "stable" if a.stable else "UNSTABLE"
    fig.suptitle(
        f"{report.scene}: {report.controller} predicted sensitivity, lam = {report.lam:g} "
        f"({report.model.upper()} model: {state}, spectral radius {a.spectral_radius:.6f}, "
        f"modulus margin {a.modulus_margin:.4f})",
        fontsize=9,
    )
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / fig.get_size_inches()[1]))
    out = Path(out_path)
    save(fig, out)
    return out
