"""Metrics of a run whose plant changes, and of online path identification (``summary.json``).

Attenuation after a change is taken against the passive level of the plant *as changed* (a control-off run
of the changed plant, :meth:`Testbed._passive_after <mslms.testbed.testbed.Testbed>`), not against the
run's own baseline: a heavier deck also changes what the struts pass without control, and that is not the
controller's doing.  Levels over time are the lines' amplitudes in the shaft-angle domain
(:mod:`mslms.metrics.orders`, the run's shaft angle from :func:`~mslms.testbed.order_track.shaft_angle`) in
windows of ``WINDOW_REVS`` shaft revolutions, every ``HOP_REVS`` revolutions.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.arrays import tail_rows
from ..metrics.orders import order_amplitudes
from ..metrics.tones import ratio_db
from .order_track import shaft_angle
from .results import SimResult

RECOVERED_DB = 30.0  # a referenced tone is back when every foot has this much attenuation
SETTLE_AFTER_S = 2.0  # the "after" attenuation of a change is measured this long after it
# tone windows: whole shaft revolutions (the sidebands are one shaft order apart).  Four, not two: on
# gearbox_plant_change the broadband at the feet beside the 382 Hz line (the excitation noise through the
# deck mode), read by the same estimator at the half orders between the lines, is only 24-40 dB under that
# line's passive level in two-revolution windows, so a 30 dB threshold there measured the floor's
# fluctuation; four revolutions take the floor 3 dB further down and halve the estimate's variance
WINDOW_REVS = 4
HOP_REVS = 1


def line_labels(lines, orders, shaft_hz: float) -> list[str | None]:
    """The label of the line (label, Hz at ``shaft_hz``) at each shaft order, None where there is none."""
    out = []
    for o in orders:
        hit = [lab for lab, f in lines if abs(f - o * shaft_hz) <= 1e-9 * o * shaft_hz]
        out.append(hit[0] if hit else None)
    return out


def referenced_lines(r: SimResult) -> list[tuple[str, float]]:
    """(label, shaft order) of the lines the tachometer references (the feedforward's targets)."""
    orders = r.scene.reference_orders
    f0 = r.scene.excitation.shaft_hz
    labels = line_labels(r.lines, orders, f0)
    return [(lab, float(o)) for lab, o in zip(labels, orders, strict=True) if lab and o * f0 < 0.5 * r.control_hz]


def _amplitudes(r: SimResult, theta: np.ndarray, a: int, b: int, orders: np.ndarray) -> np.ndarray:
    """Amplitudes (n_lines, L) of the error's shaft ``orders`` over whole revolutions of samples a .. b."""
    return order_amplitudes(np.asarray(r.error[a:b]), theta[a:b], orders, r.control_hz, with_floor=False)


def _passive(r: SimResult, base: np.ndarray, labels: list[str], k: int) -> np.ndarray:
    """The control-off amplitudes (n_lines, L) of the plant as it was at sample ``k``: ``base`` (the run's own
    control-off window's) until a change with a known passive level."""
    last = None
    for c in r.scene.changes:
        if round(c.at_s * r.control_hz) <= k and r.passive_after and c.name in r.passive_after:
            last = c.name
    if last is None:
        return base
    known = r.passive_after[last]
    return np.array([known[lab] if lab in known else base[i] for i, lab in enumerate(labels)])


def tone_track(r: SimResult, theta: np.ndarray | None = None) -> dict | None:
    """The referenced lines' attenuation over the on window: ``time_s`` (window ends), ``labels`` and
    ``attenuation_db`` (n_t, n_lines, L), each against the passive level of the plant of its time.
    ``theta``: the run's shaft angle (:func:`~mslms.testbed.order_track.shaft_angle`, computed when not
    given)."""
    lines = referenced_lines(r)
    if not lines or r.n_samples <= r.n_off:
        return None
    labels = [lab for lab, _ in lines]
    orders = np.array([o for _, o in lines])
    rev = r.control_hz / r.scene.excitation.shaft_hz
    w, hop = max(2, round(WINDOW_REVS * rev)), max(1, round(HOP_REVS * rev))
    ends = list(range(r.n_off + w, r.n_samples + 1, hop))
    theta = shaft_angle(r) if theta is None else theta
    base = _amplitudes(r, theta, r.n_off - r.n_off // 2, r.n_off, orders)  # the run's own control-off window
    att = [ratio_db(_passive(r, base, labels, b - 1), _amplitudes(r, theta, b - w, b, orders), 1e-12) for b in ends]
    return {"time_s": [b / r.control_hz for b in ends], "labels": labels, "attenuation_db": np.array(att)}


def change_report(r: SimResult, track: dict | None, theta: np.ndarray | None = None) -> list[dict] | None:
    """Per plant change: the referenced lines' attenuation just before it and ``SETTLE_AFTER_S`` after it
    (each against its own passive level), the worst loss, and when every referenced line was back to
    ``RECOVERED_DB`` at every foot (and stayed there until the next change or the end); the last one also
    every line at the end (``at_end``).  ``theta`` as for :func:`tone_track`."""
    fs = r.control_hz
    changes = [c for c in r.scene.changes if c.at_s * fs < r.n_samples]
    if not changes:
        return None
    out = []
    times = np.array(track["time_s"]) if track else np.zeros(0)
    for i, c in enumerate(changes):
        entry = {"name": c.name, "at_s": c.at_s, "what": c.what, "target": c.target or "all", "scale": c.scale}
        if track is not None and c.at_s > r.n_off / fs:
            nxt = changes[i + 1].at_s if i + 1 < len(changes) else math.inf
            att = track["attenuation_db"]
            before = np.nonzero(times <= c.at_s)[0]
            after_t = min(c.at_s + SETTLE_AFTER_S, r.n_samples / fs, nxt)
            after = np.nonzero((times > c.at_s) & (times <= after_t + 1e-9))[0]
            if before.size and after.size:
                ab, aa = att[before[-1]], att[after[-1]]
                entry["attenuation_before_db"] = _per_line(track["labels"], r.error_names, ab)
                entry["attenuation_after_db"] = _per_line(track["labels"], r.error_names, aa)
                entry["after_at_s"] = round(float(times[after[-1]]), 4)
                entry["worst_loss_db"] = round(float(np.max(ab - aa)), 2)
            ok = np.all(att >= RECOVERED_DB, axis=(1, 2))
            seg = np.nonzero((times > c.at_s) & (times < nxt))[0]
            rec = None
            for j in seg[::-1]:  # the first window from which every later one of the segment is good
                if not ok[j]:
                    break
                rec = j
            entry["recovered_to_db"] = RECOVERED_DB
            entry["recovered_after_s"] = None if rec is None else round(float(times[rec] - c.at_s), 4)
        out.append(entry)
    end = _lines_at_end(r, changes[-1], shaft_angle(r) if theta is None else theta)
    if end is not None:
        out[-1]["at_end"] = end
    return out


#: a line at the end of a run is raised when it is this much above the changed plant's passive level (and
#: stands this much above its measurement floor, so that the figure is the line's, not the noise's)
RAISED_DB = 3.0


def _lines_at_end(r: SimResult, change, theta: np.ndarray) -> dict | None:
    """Every line of the excitation at the end of the run against the passive level of the plant as the last
    change left it (both in the shaft-angle domain, the summary's steady window at the end, a window of the
    same length for the passive level): ``attenuation_db`` and ``floor_db`` per line and sensor, the
    ``worst_db`` over lines and sensors where the line stands above its floor, and ``raised`` (``LABEL
    SENSOR`` of the lines more than ``RAISED_DB`` above the passive level there); None when the change
    falls inside the final window or its passive level is not known."""
    fs = r.control_hz
    w = min(r.n_off // 2, (r.n_samples - r.n_off) // 2)
    start = r.n_samples - w
    known = (r.passive_after or {}).get(change.name)
    if w < 2 or known is None or change.at_s * fs >= start:
        return None
    nyq = 0.5 * fs / float(np.max(r.shaft_hz))
    f0 = r.scene.excitation.shaft_hz
    lines = [(lab, f / f0) for lab, f in r.lines if lab in known and 0 < f / f0 < nyq]
    if not lines:
        return None
    orders = np.array([o for _, o in lines])
    a_on, floor_on = order_amplitudes(np.asarray(r.error[start:]), theta[start:], orders, fs)
    passive = np.array([known[lab] for lab, _ in lines])
    att, floor = ratio_db(passive, a_on, 1e-12), ratio_db(passive, floor_on, 1e-12)
    above = att < floor - RAISED_DB  # the line, not the residual, is what the window reads
    names = r.error_names
    raised = [
        f"{lab} {names[j]}"
        for i, (lab, _) in enumerate(lines)
        for j in range(len(names))
        if above[i, j] and att[i, j] < -RAISED_DB
    ]
    return {
        "attenuation_db": _per_line([lab for lab, _ in lines], names, att),
        "floor_db": _per_line([lab for lab, _ in lines], names, floor),
        "worst_db": round(float(np.min(att[above])), 2) if np.any(above) else None,
        "raised": raised,
    }


def online_report(r: SimResult) -> dict | None:
    """Online identification in ``summary.json``: its record over time (model error at the referenced lines,
    noise level, the model's estimate of the noise at the sensors), the end values, and what the noise
    costs at each foot at the end: 10 log10(P_e / (P_e - P_v)) over the final steady window, P_v the model's
    estimate of the noise's mean square at that foot (exact when the model is)."""
    o = r.online
    if not o:
        return None
    me = o["modelling_error_db"]
    mat = np.array(me["matrix"])  # (n_snap, n_lines)
    w = min(r.n_off // 2, (r.n_samples - r.n_off) // 2)
    e_end = tail_rows(r.error, r.n_samples - w)
    pe = np.mean(np.asarray(e_end) ** 2, axis=0)
    cost = {}
    for j, s in enumerate(r.error_names):
        pv = o["final_model_noise_ms"].get(s)
        cost[s] = None if pv is None or not pv < pe[j] else round(10.0 * math.log10(pe[j] / (pe[j] - pv)), 3)
    vals = np.array(me["values"], dtype=float)  # (n_snap, n_lines, L * M); NaN: a path the plant does not have
    return {
        "scheme": o["scheme"],
        "noise_v_full": o["noise_v_full"],
        "at_end": {
            "modelling_error_db": dict(zip(me["lines"], np.round(mat[-1], 2).tolist(), strict=True)),
            "worst_path_error_db": dict(zip(me["lines"], [_worst(row) for row in vals[-1]], strict=True)),
            "noise_v": o["noise_v"][-1],
            "noise_at_sensors_rms": o["model_noise_rms"][-1],
            "noise_cost_db": cost,
        },
        "refreshes": o["refreshes"],
        "refits": o.get("refits", []),
        "true_paths": o["true_paths"],
        "over_time": {
            "time_s": o["time_s"],
            "noise_v": o["noise_v"],
            "noise_at_sensors_rms": o["model_noise_rms"],
            "modelling_error_rms": o["modelling_error_rms"],
            "control_error_rms": o["control_error_rms"],
            "modelling_error_db": {"lines": me["lines"], "matrix": me["matrix"]},
        },
        "paths_over_time_db": me,
        # per actuator, its column of the online model against the offline one (the actuator supervisor's view)
        "actuator_paths": o["actuator_paths"],
        "actuator_events": o["actuator_events"],
    }


def _worst(row: np.ndarray) -> float | None:
    """The largest finite entry, rounded, or None when no path is defined."""
    ok = row[np.isfinite(row)]
    return round(float(ok.max()), 2) if ok.size else None


def _per_line(labels, sensors, att) -> dict:
    return {lab: {s: _f(att[i, j]) for j, s in enumerate(sensors)} for i, lab in enumerate(labels)}


def _f(x) -> float | None:
    x = float(x)
    return round(x, 2) if math.isfinite(x) else None
