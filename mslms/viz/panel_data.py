"""What the viewer's panel shows, computed from a snapshot: plot series, attenuation table, status text.

Pure functions (numpy and strings, no viser), so they can be tested without a server.
"""

from __future__ import annotations

import numpy as np

TRACE_POINTS = 250  # a few hundred points per series are enough for a plot a few hundred pixels wide
SPECTRUM_POINTS = 600
SPECTRUM_RANGE_DB = 90.0  # window side lobes of a noise-free record go far lower and would squash the plot


def number_step(v) -> float:
    """Step of a number box for ``v``: two decades below its leading digit (0.001 for 0 or NaN)."""
    v = abs(float(v))
    if not v > 0:
        return 0.001
    return 10.0 ** (np.floor(np.log10(v)) - 2)


def peak_decimate(x: np.ndarray, step: int) -> np.ndarray:
    """The maximum of each run of ``step`` values (the last run may be shorter), so narrow peaks survive."""
    if step <= 1:
        return np.asarray(x, float)
    n = (x.size // step) * step
    out = np.asarray(x[:n], float).reshape(-1, step).max(axis=1)
    return np.concatenate([out, [np.max(x[n:])]]) if n < x.size else out


def trace_data(snap, max_points: int = TRACE_POINTS) -> tuple | None:
    """The foot acceleration plot's series ``(t, e_0, ..., e_{L-1})``; None while the trace is too short."""
    if snap.trace.shape[0] < 2:
        return None
    step = max(1, snap.trace.shape[0] // max_points)
    tt = np.asarray(snap.trace_t[::step], float)
    return (tt, *[np.asarray(snap.trace[::step, i], float) for i in range(snap.trace.shape[1])])


def spectrum_data(snap, max_points: int = SPECTRUM_POINTS) -> tuple | None:
    """The spectrum plot's series ``(f, now_db, off_db, marks)``; None while there is no spectrum yet.

    Bins go up to the top excitation line + 20 % (at most the Nyquist rate), peak-decimated to about
    ``max_points``.  uPlot gets no NaN (it would blank the plot): missing values sit at the floor, and the
    excitation lines are a comb from the floor to 3 dB above the top.
    """
    f = np.asarray(snap.spec_f, float)
    if not (f.size and np.isfinite(snap.spec_now_db).any()):
        return None
    fmax = min(f[-1], 1.2 * max([lf for _, lf in snap.lines], default=f[-1]))
    keep = f <= fmax
    now_db, off_db = np.asarray(snap.spec_now_db)[keep], np.asarray(snap.spec_off_db)[keep]
    fk = f[keep]
    step = max(1, fk.size // max_points)
    fk, now_db, off_db = fk[::step], peak_decimate(now_db, step), peak_decimate(off_db, step)
    both = np.concatenate([now_db, off_db])
    both = both[np.isfinite(both)]
    floor, top = (float(both.min()), float(both.max())) if both.size else (0.0, 1.0)
    floor = max(floor, top - SPECTRUM_RANGE_DB)
    now_db, off_db = np.maximum(now_db, floor), np.maximum(off_db, floor)
    now_db = np.where(np.isfinite(now_db), now_db, floor)
    off_db = np.where(np.isfinite(off_db), off_db, floor)
    marks = np.full(fk.shape, floor)
    for _, lf in snap.lines:
        marks[int(np.argmin(np.abs(fk - lf)))] = top + 3.0
    return fk, now_db, off_db, marks


def atten_html(lines, atten) -> str:
    """HTML table of the per-tone attenuation: one row per ``(label, f)`` line with a bar (50 dB = full width).

    Parameters
    ----------
    lines : sequence of (str, float)
        Tone label and frequency (Hz).
    atten : sequence of float
        Attenuation (dB) of each line vs control off; NaN while unknown.
    """
    if not lines:
        return "<i>no tone lines</i>"
    rows = []
    for (label, f), a in zip(lines, atten, strict=False):
        if not np.isfinite(a):
            bar, txt = "", "…"
        else:
            w = min(100.0, abs(a) * 2.0)
            col = "#2ca02c" if a >= 0 else "#d62728"
            bar = f'<div style="width:{w:.0f}%;height:9px;background:{col}"></div>'
            txt = f"{a:+.1f} dB"
        rows.append(
            f'<tr><td style="font-size:0.75em;white-space:nowrap">{label} {f:.0f} Hz</td>'
            f'<td style="width:55%">{bar}</td><td style="font-size:0.75em">{txt}</td></tr>'
        )
    return (
        '<div style="font-size:0.85em">per-tone attenuation vs control off (foot sensors)</div>'
        f'<table style="width:100%">{"".join(rows)}</table>'
    )


def status_markdown(snap, kind: str, frame_ms: float) -> str:
    """The status line (markdown): mode, time, controller, real-time factor, frame time, excitation, message.

    Parameters
    ----------
    snap : Snapshot
        The source's latest state.
    kind : str
        The source's kind, ``"live"`` or ``"replay"``.
    frame_ms : float
        Smoothed drawing time per frame (ms).
    """
    mode = "replay" if kind == "replay" else "live"
    ctrl = f"{snap.controller} ({'on' if snap.enabled else 'off'})"
    return (
        f"**{mode}** t = {snap.t_s:.2f} s | controller {ctrl} | real-time factor {snap.rtf:.2f}"
        + (f" (max {snap.capacity:.2f})" if np.isfinite(snap.capacity) and snap.capacity > 0 else "")
        + f" | frame {frame_ms:.1f} ms"
        + f"  \nshaft {snap.shaft_hz:.1f} Hz, amplitude x{snap.amplitude_scale:g}"
        + ("" if snap.sidebands else ", no sidebands")
        + ("  \n" + snap.message if snap.message else "")
        + ("  \n**⚠ " + snap.health + "**" if getattr(snap, "health", "") else "")
    )


def divergence_markdown(snap) -> str:
    """The warning line (markdown) for a diverged controller; empty when there is none."""
    return f"**⚠ divergence:** {snap.divergence}" if snap.divergence else ""


def stack_html(stack, m: int, name: str, size: tuple[int, int] = (240, 170)) -> str:
    """SVG of stack ``m``'s loop (effective voltage against the stack's voltage over the last shaft
    revolution) and a line of its current against the amplifier's limit; empty without a stack model.

    Parameters
    ----------
    stack : StackView or None
        :attr:`mslms.viz.live.Snapshot.stack`.
    m : int
        The stack shown.
    name : str
        Its actuator's name.
    """
    if stack is None:
        return ""
    v, y = stack.voltage[:, m], stack.stroke[:, m]
    w, h = size
    top = max(1e-9, float(np.max(np.abs(np.concatenate([v, y])))))
    xs = (v / top * 0.45 + 0.5) * w
    ys = (0.5 - y / top * 0.45) * h
    pts = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(xs, ys, strict=True))
    lim = stack.current_limit_a
    cur = f"current rms {stack.current_rms[m]:.2f} A, peak {stack.current_peak[m]:.2f} A"
    cur += " (ideal amplifier)" if lim is None else f" of the {lim:g} A limit, at it {100 * stack.limited[m]:.1f} %"
    frac = 0.0 if lim is None else min(1.0, float(stack.current_peak[m]) / lim)
    col = "#d62728" if frac >= 0.999 else "#1f77b4"
    return (
        f'<div style="font-size:0.85em">{name}: stroke (V of a linear stack) against voltage, +-{top:.0f} V</div>'
        f'<svg width="{w}" height="{h}" style="background:#fafafa;border:1px solid #ddd">'
        f'<line x1="0" y1="{h / 2}" x2="{w}" y2="{h / 2}" stroke="#ccc"/>'
        f'<line x1="{w / 2}" y1="0" x2="{w / 2}" y2="{h}" stroke="#ccc"/>'
        f'<polyline fill="none" stroke="#1f77b4" stroke-width="1" points="{pts}"/></svg>'
        f'<div style="width:100%;height:8px;background:#eee"><div style="width:{100 * frac:.0f}%;height:8px;'
        f'background:{col}"></div></div><div style="font-size:0.75em">{cur}</div>'
    )
