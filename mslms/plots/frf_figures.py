"""Frequency-response figures: transmissibility passive vs controlled, and the control-path identification."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import pyplot, save

_IDENT_WINDOW_S = 0.02  # held-out stretch shown for measured vs predicted error
_IDENT_MAX_SAMPLES = 400


def _mag_db(x, floor: float) -> np.ndarray:
    a = np.abs(np.asarray(x, dtype=float))
    return 20.0 * np.log10(np.maximum(a, floor))


def write_transmissibility_figure(data: dict, out_path) -> Path:
    """One subplot per path: |T| in dB against log frequency, passive solid, controlled dashed.

    Parameters
    ----------
    data : dict
        ``{"freq_hz": [...], "paths": {label: {"passive": [...], "controlled": [...] or None, "unit": str}}}``,
        magnitudes (linear, in ``unit``) at ``freq_hz``.  Frequencies <= 0 are left out (log axis).
    out_path : path

    Returns
    -------
    Path
    """
    plt = pyplot()
    f = np.asarray(data["freq_hz"], dtype=float)
    paths = dict(data.get("paths", {}))
    if not paths:
        raise ValueError("data['paths'] must hold at least one path, got none")
    keep = f > 0
    fc = np.asarray(data["controlled_freq_hz"], dtype=float) if data.get("controlled_freq_hz") is not None else f
    keep_c = fc > 0
    method = data.get("method", "h1")
    n = len(paths)
    fig, axes = plt.subplots(n, 1, figsize=(8.5, 2.6 * n + 0.7), sharex=True, squeeze=False)
    for ax, (label, p) in zip(axes[:, 0], paths.items(), strict=True):
        passive = np.asarray(p["passive"], dtype=float)
        if passive.shape != f.shape:
            raise ValueError(f"path {label!r}: passive has {passive.size} values for {f.size} frequencies")
        ctrl = p.get("controlled")
        ctrl = None if ctrl is None else np.asarray(ctrl, dtype=float)
        if ctrl is not None and ctrl.shape != fc.shape:
            raise ValueError(f"path {label!r}: controlled has {ctrl.size} values for {fc.size} frequencies")
        lin = p.get("linear")
        lin = None if lin is None or method == "linear" else np.asarray(lin, dtype=float)
        peak = max(
            float(np.max(np.abs(passive[keep]), initial=0.0)),
            0.0 if ctrl is None else float(np.max(np.abs(ctrl[keep_c]), initial=0.0)),
            1e-300,
        )
        floor = 1e-8 * peak
        style = "k.-" if method == "sine" else "k-"
        ax.semilogx(f[keep], _mag_db(passive[keep], floor), style, lw=1.2, ms=3, label=f"passive ({method})")
        if lin is not None:
            worst = p.get("passive_vs_linear_worst_db")
            note = "" if worst is None else f", worst {worst:+.2f} dB"
            ax.semilogx(
                f[keep], _mag_db(lin[keep], floor), color="tab:blue", ls=":", lw=1.2, label=f"linearisation{note}"
            )
        cont = p.get("continuous")
        if cont is not None and method != "continuous":
            step = p.get("linear_vs_continuous_worst_db")
            note = "" if step is None else f", linearisation {step:+.2f} dB off it"
            cont = np.asarray(cont, dtype=float)
            ax.semilogx(
                f[keep], _mag_db(cont[keep], floor), color="tab:green", ls="-.", lw=0.9, label=f"continuous-time{note}"
            )
        if ctrl is not None:
            ax.semilogx(
                fc[keep_c], _mag_db(ctrl[keep_c], floor), color="tab:red", ls="--", lw=1.2, label="controlled (h1)"
            )
        unit = str(p.get("unit") or "1")
        ax.set_ylabel(f"|T|, dB re 1 {unit}", fontsize=8)
        ax.set_title(str(label) + ("" if ctrl is not None else "  (no controlled response)"), fontsize=9)
        ax.grid(True, which="both", lw=0.3, alpha=0.5)
        ax.legend(loc="best", fontsize=7, framealpha=0.85)
    if np.any(keep):
        axes[-1, 0].set_xlim(float(f[keep].min()), float(f[keep].max()))  # the passive method's band
    axes[-1, 0].set_xlabel("frequency, Hz")
    fig.suptitle("transmissibility: passive vs controlled", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / fig.get_size_inches()[1]))  # leave the suptitle its own row
    out = Path(out_path)
    save(fig, out)
    return out


def write_identification_figure(ident, out_path) -> Path:
    """Per error sensor: measured held-out error vs the FIR prediction (left), diagonal FIR impulse response (right).

    Parameters
    ----------
    ident : mslms.testbed.identify.PathIdentification
    out_path : path

    Returns
    -------
    Path
    """
    plt = pyplot()
    h = np.asarray(ident.path.fir, dtype=float)
    L, M, taps = h.shape
    fs = float(ident.control_hz)
    u = np.asarray(ident.drive, dtype=float)
    e = np.asarray(ident.error, dtype=float)
    n = e.shape[0]
    n_show = max(2, min(_IDENT_MAX_SAMPLES, round(_IDENT_WINDOW_S * fs)))
    a = min(int(ident.n_fit), max(n - n_show, 0))
    b = min(n, a + n_show)
    pred = ident.path.response(u[:b])[a:b]  # the prediction runs from the record's start, as in the fit score
    t_ms = np.arange(a, b) / fs * 1e3
    fir_db = np.ravel(ident.fir_fit_db)
    arx_db = np.ravel(ident.arx_fit_db)
    fig, axes = plt.subplots(L, 2, figsize=(11, 2.3 * L + 0.8), squeeze=False, gridspec_kw={"width_ratios": [2.2, 1.0]})
    tap_ms = np.arange(taps) / fs * 1e3
    for l in range(L):
        ax = axes[l, 0]
        ax.plot(t_ms, e[a:b, l], "k-", lw=1.0, label="measured (held out)")
        ax.plot(t_ms, pred[:, l], color="tab:orange", ls="--", lw=1.0, label="FIR prediction")
        fit = f"FIR fit {fir_db[l]:.1f} dB" if l < fir_db.size else "FIR fit n/a"
        if l < arx_db.size:
            fit += f", ARX fit {arx_db[l]:.1f} dB"
        ax.set_title(f"sensor {l}: {fit}  (10 log10 |e - ê|² / |e|²)", fontsize=9)
        ax.set_ylabel("error, m/s²", fontsize=8)
        ax.grid(True, lw=0.3, alpha=0.5)
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo, hi + 0.25 * (hi - lo))  # head room for the legend
        if b > a:
            ax.set_xlim(t_ms[0], t_ms[-1])
        ax.legend(loc="upper right", fontsize=7, framealpha=0.85, ncol=2)
        ax2 = axes[l, 1]
        if l < M:
            ax2.plot(tap_ms, h[l, l], color="tab:blue", lw=0.9, marker="." if taps <= 64 else None, ms=3)
            ax2.set_title(f"FIR impulse response, actuator {l} → sensor {l}", fontsize=9)
        else:
            ax2.text(0.5, 0.5, "no actuator of this index", transform=ax2.transAxes, ha="center")
        ax2.axhline(0.0, color="0.5", lw=0.6)
        ax2.set_ylabel("h, (m/s²)/V", fontsize=8)
        ax2.grid(True, lw=0.3, alpha=0.5)
    axes[-1, 0].set_xlabel("time, ms (held-out part of the probe record)")
    axes[-1, 1].set_xlabel(f"lag, ms ({taps} taps at {fs:g} Hz)")
    fig.suptitle(
        f"control-path identification: {L} sensors x {M} actuators, fitted on {ident.n_fit} of {n} samples", fontsize=10
    )
    fig.tight_layout()
    out = Path(out_path)
    save(fig, out)
    return out
