"""Metrics of a run: per-tone and broadband attenuation, convergence, effort (``summary.json``).

Windows: the control-off baseline is the second half of the off window; the controlled level is the same
number of samples at the end of the on window (steady state).  A line's attenuation is measured in the
shaft-angle domain (:mod:`mslms.testbed.order_track`): every line fitted at once over whole revolutions of
the shaft angle, with the floor the window can show.  The single-bin DFT at each window's mean shaft speed
(the shaft rate as the common fundamental) is kept beside it as ``single_bin_db``: equal at constant
speed, smeared under drift and run-up.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np

from ..core.arrays import max_value, tail_rows
from ..metrics import broadband_attenuation_db, convergence_time_s, effort, electrical, tone_amplitudes
from ..metrics.orders import order_amplitudes
from ..metrics.tones import ratio_db
from .change_metrics import change_report, online_report, tone_track
from .order_track import fixed_line_domain, order_domain, shaft_angle
from .results import SimResult


def steady_windows(r: SimResult) -> tuple[slice, slice]:
    """(off, on) sample ranges of equal length used for attenuation."""
    n_on = r.n_samples - r.n_off
    w = min(r.n_off // 2, n_on // 2)
    return slice(r.n_off - w, r.n_off), slice(r.n_samples - w, r.n_samples)


def lines_under_nyquist(lines, nominal_shaft_hz: float, shaft_hz: float, control_hz: float) -> list[tuple[str, float]]:
    """(label, shaft order) of every line (label, Hz at the nominal shaft speed) that stays under the
    control-rate Nyquist frequency at shaft speed ``shaft_hz``."""
    out = []
    for label, f in lines:
        order = f / nominal_shaft_hz
        if 0 < order * shaft_hz < 0.5 * control_hz:
            out.append((label, order))
    return out


def line_orders(r: SimResult) -> list[tuple[str, float]]:
    """(label, shaft order) of every excitation line under the control-rate Nyquist frequency."""
    return lines_under_nyquist(r.lines, r.scene.excitation.shaft_hz, max_value(r.shaft_hz), r.control_hz)


#: a line whose attenuation is within this of the most its window can show is at the measurement floor
NEAR_FLOOR_DB = 3.0


def summarize(r: SimResult) -> dict:
    """The ``summary.json`` of a run (see the README for the keys)."""
    off, on = steady_windows(r)
    f_off, f_on = float(np.mean(r.shaft_hz[off])), float(np.mean(r.shaft_hz[on]))
    orders = line_orders(r)
    theta = shaft_angle(r)  # once: every tone figure of the summary is taken against it
    tones = []
    if orders:
        o = np.array([x[1] for x in orders])
        a_off = tone_amplitudes(r.error[off], o * f_off, r.control_hz, fundamental_hz=f_off)
        a_on = tone_amplitudes(r.error[on], o * f_on, r.control_hz, fundamental_hz=f_on)
        single = ratio_db(a_off, a_on, 1e-12)
        o_att, o_floor = order_domain(r, o, off, on, theta)
        for i, (label, order) in enumerate(orders):
            tones.append(_tone(label, round(order, 6), order * f_on, o_att[i], o_floor[i], single[i], r.error_names))
    tones += _accessory_tones(r, off, on)
    bb = broadband_attenuation_db(r.error[off], r.error[on], r.control_hz)
    t_conv = None
    if not r.diverged and r.n_samples - r.n_off > 0:
        e_on = tail_rows(r.error, r.n_off)  # a long record on disk is read block by block
        dur = e_on.shape[0] / r.control_hz
        t_conv = convergence_time_s(
            e_on, r.control_hz, 0.0, tol_db=1.0, smooth_s=min(0.05, dur / 10), final_window_s=min(0.5, dur / 4)
        )
    eff = effort(tail_rows(r.drive, r.n_off), r.drive_limits) if r.n_samples > r.n_off else None
    sim_s = r.n_samples / r.control_hz
    return {
        "scene": r.scene.name,
        "controller": r.controller,
        "diverged": r.diverged,
        "divergence": None
        if not r.diverged
        else {"time_s": round(r.divergence_index / r.control_hz, 6), "reason": r.divergence_reason},
        "restarts": list(r.restarts),
        "tones": tones,
        "broadband_attenuation_db": {s: finite_or_none(v) for s, v in zip(r.error_names, bb, strict=True)},
        "convergence_time_s": None if t_conv is None else round(float(t_conv), 4),
        "effort": None
        if eff is None
        else {
            "rms_v": finite_or_none(eff["rms_v"]),
            "peak_v": finite_or_none(eff["peak_v"]),
            "saturated_fraction": finite_or_none(eff["saturated_fraction"]),
            "electrical": _electrical(r),
        },
        "actuators": _actuators(r, off, on, theta),
        "identification_fit_db": r.identification_fit_db,
        "faults": _faults(r),
        "changes": change_report(r, tone_track(r, theta), theta) if r.scene.changes else None,
        "online_path": online_report(r),
        "sim": {
            "physics_hz": r.physics_hz,
            "control_hz": r.control_hz,
            "duration_s": round(sim_s, 6),
            "wall_s": round(r.wall_s, 3),
            "realtime_factor": round(sim_s / r.loop_wall_s, 3),
        },
    }


def _actuators(r, off: slice, on: slice, theta) -> dict[str, Any] | None:
    """The stacks' model, the compensator and the lines the stacks make themselves, None when the scene
    leaves the drive as it is.

    A hysteretic stack driven at the mesh harmonics makes harmonics and intermodulation products of them: on
    the mesh orders the excitation has (indistinguishable there from the mesh's own) and on those it has not
    (``made_lines``: k x teeth for k above the excitation's harmonics, under the control-rate Nyquist
    frequency), where everything the record holds is the stacks' doing.  Each: its amplitude at each sensor
    with control on (the record's units), the window's floor, and the level against the control-off 1xGM
    at that sensor, dB."""
    a = r.scene.actuators
    if not a.settings().active and r.compensation is None:
        return None
    x = r.scene.excitation
    n_harm = len(x.harmonic_amplitudes_n)
    top = max_value(r.shaft_hz) * x.teeth
    ks = [k for k in range(n_harm + 1, 64) if k * top < 0.5 * r.control_hz]
    made = []
    if ks:
        orders = np.array([float(k * x.teeth) for k in ks])
        amp_on, floor_on = order_amplitudes(r.error[on], theta[on], orders, r.control_hz)
        ref = order_amplitudes(r.error[off], theta[off], np.array([float(x.teeth)]), r.control_hz, with_floor=False)
        for i, k in enumerate(ks):
            made.append(
                {
                    "label": f"{k}xGM",
                    "freq_hz": round(k * x.teeth * x.shaft_hz, 6),
                    "amplitude": {n: finite_or_none(v) for n, v in zip(r.error_names, amp_on[i], strict=True)},
                    "floor": {n: finite_or_none(v) for n, v in zip(r.error_names, floor_on[i], strict=True)},
                    "re_passive_1xgm_db": {
                        n: finite_or_none(20 * np.log10(max(v, 1e-300) / max(ref0, 1e-300)))
                        for n, v, ref0 in zip(r.error_names, amp_on[i], ref[0], strict=True)
                    },
                }
            )
    return {"model": asdict(a), "compensation": r.compensation, "made_lines": made}


def _electrical(r) -> dict[str, Any] | None:
    """The stacks' electrical effort over the on window (:mod:`mslms.metrics.electrical`): from the loop's
    stack record with a stack model, else from the commanded drive through an ideal amplifier."""
    act = r.scene.actuators
    st = act.settings()
    M = len(r.actuator_names)
    if r.stack.shape[0]:
        el = electrical.from_record(r.stack, M, r.n_off, limited=act.amplifier == "limited")
    elif r.actuator_poles_s is None:  # a result saved before the amplifiers were kept in it
        return None
    else:
        div = r.scene.sim.control_divider
        el = electrical.from_drive(
            r.drive, div, 1.0 / r.physics_hz, r.actuator_poles_s, r.actuator_ranges_v, st.capacitance_uf * 1e-6, r.n_off
        )
    out: dict[str, Any] = {"capacitance_uf": st.capacitance_uf}
    for k, v in el.items():
        out[k] = None if v is None else (finite_or_none(v) if np.ndim(v) == 0 else [finite_or_none(x) for x in v])
    if act.amplifier == "limited":
        out["current_limit_a"], out["slew_limit_v_per_us"] = act.current_limit_a, act.slew_limit_v_per_us
    return out


def _accessory_tones(r: SimResult, off: slice, on: slice) -> list[dict]:
    """The tones of the accessory lines under the control Nyquist frequency (fixed frequencies, no shaft
    order: ``order`` is None): measured in the line's own angle with its floor
    (:func:`~mslms.testbed.order_track.fixed_line_domain`), and by the single-bin DFT over whole periods."""
    out = []
    for j, f in enumerate(r.scene.excitation.accessory_hz):
        if not f < 0.5 * r.control_hz:
            continue
        a_off = tone_amplitudes(r.error[off], np.array([f]), r.control_hz, fundamental_hz=f)
        a_on = tone_amplitudes(r.error[on], np.array([f]), r.control_hz, fundamental_hz=f)
        o_att, o_floor = fixed_line_domain(r, f, off, on)
        out.append(_tone(f"acc{j + 1}", None, f, o_att, o_floor, ratio_db(a_off, a_on, 1e-12)[0], r.error_names))
    return out


def _tone(label, order, freq_hz, att, floor, single, names) -> dict:
    """One tone of ``summary.json``: per sensor (each (L,), dB) its attenuation in the shaft-angle domain,
    the floor of that figure, whether it is near the floor, and the single-bin DFT's attenuation."""
    return {
        "label": label,
        "order": order,
        "freq_hz": round(float(freq_hz), 4),
        "attenuation_db": {s: finite_or_none(att[j]) for j, s in enumerate(names)},
        "floor_db": {s: finite_or_none(floor[j]) for j, s in enumerate(names)},
        "near_floor": {s: bool(att[j] >= floor[j] - NEAR_FLOOR_DB) for j, s in enumerate(names)},
        "single_bin_db": {s: finite_or_none(single[j]) for j, s in enumerate(names)},
    }


def _faults(r: SimResult) -> dict | None:
    """What was injected (times from the start of the excited run, s) and what the controller did about each
    sensor and, supervised through the online model, each actuator (isolated, why, when); None for a scene
    without faults and without isolations."""
    injected = [asdict(f) | {"end_s": f.end_s or None} for f in r.scene.active_faults]

    def isolation(h: dict, key: str) -> dict:
        def at_s(k):
            return None if k is None else round(k / r.control_hz, 6)

        return {
            key: h[key],
            "isolated_at_end": h["isolated"],
            "isolations": h["isolations"],
            "reason": h["reason"],
            "first_isolated_s": at_s(h["first_isolated"]),
            "last_change_s": at_s(h["last_change"]),
        } | ({"bias_found_s": at_s(h.get("bias_found")), "bias_at_end": h.get("bias")} if key == "sensor" else {})

    sensors = [isolation(h, "sensor") for h in r.sensor_health]
    actuators = [
        isolation(h, "actuator")
        | {"path_level_db_at_end": finite_or_none(h["level_db"], 2), "path_gain_at_end": finite_or_none(h["gain"], 4)}
        for h in r.actuator_health
    ]
    if not injected and not any(s["isolations"] or s.get("bias_found_s") is not None for s in sensors + actuators):
        return None
    return {
        "injected": injected,
        "sensors": sensors,
        # supervised through the online path model only: without it a stack that fails shows in the error alone
        "actuators": actuators
        if r.actuator_health
        else "not monitored: actuator faults are detected from the path identified online (controller.online_path)",
    }


def finite_or_none(x, digits: int = 4) -> float | None:
    """``x`` rounded for JSON, or None when it is not finite (JSON has no NaN or infinity)."""
    x = float(x)
    return round(x, digits) if np.isfinite(x) else None


def tone_table(summary: dict) -> str:
    """Per-tone attenuation table (dB, positive = reduced) for stdout."""
    sensors = list(summary["broadband_attenuation_db"])
    head = f"{'line':<12}{'f, Hz':>9}" + "".join(f"{s:>13}" for s in sensors)
    lines = [
        f"{summary['scene']}: controller {summary['controller']}"
        + (
            "  ** DIVERGED: " + summary["divergence"]["reason"] + f" at t = {summary['divergence']['time_s']} s"
            if summary["diverged"]
            else ""
        ),
        head,
    ]
    marked = False
    for t in summary["tones"]:
        near = t.get("near_floor") or {}
        cells = "".join(f"{_fmt(t['attenuation_db'][s]):>12}{'*' if near.get(s) else ' '}" for s in sensors)
        marked |= any(near.get(s) for s in sensors)
        lines.append(f"{t['label']:<12}{t['freq_hz']:>9.1f}{cells}")
    cells = "".join(f"{_fmt(summary['broadband_attenuation_db'][s]):>12} " for s in sensors)
    lines.append(f"{'broadband':<12}{'':>9}{cells}")
    if marked:
        lines.append(
            f"* within {NEAR_FLOOR_DB:g} dB of the line's measurement floor (shaft-angle domain): the record "
            "shows no more"
        )
    for x in summary.get("restarts") or []:
        lines.append(
            f"diverged at {x['diverged_s']:g} s ({x['reason']}); started again at {x['restarted_s']:g} s, "
            f"re-identifying the path, step x{x['step_scale']:g}"
        )
    eff = summary["effort"]
    if eff:
        lines.append(f"effort: rms {eff['rms_v']} V, peak {eff['peak_v']} V, saturated {eff['saturated_fraction']}")
        act = summary.get("actuators")
        if act:
            m, comp = act["model"], act["compensation"]
            what = m["hysteresis"] if m["hysteresis"] == "none" else f"{m['hysteresis']} {m['width']:g} wide"
            lines.append(
                f"stacks: hysteresis {what}, creep {m['creep']:g}/decade, amplifier {m['amplifier']}"
                + (
                    ""
                    if comp is None
                    else f"; inverse-PI compensation (fitted loop {comp['fitted_width']:.3g} wide, residual "
                    f"{100 * comp['compensated_residual']:.2g} % of the stroke against "
                    f"{100 * comp['uncompensated_residual']:.2g} % without)"
                )
            )
            made = act.get("made_lines") or []
            if made and m["hysteresis"] != "none":
                worst = [
                    (d["label"], d["freq_hz"], max(v for v in d["re_passive_1xgm_db"].values() if v is not None))
                    for d in made
                ]
                lines.append(
                    "lines the stacks make (no mesh line there): "
                    + ", ".join(f"{lab} ({f:.0f} Hz) {db:+.1f} dB" for lab, f, db in worst)
                    + " re control-off 1xGM, worst sensor"
                )
        el = eff.get("electrical")
        if el:
            at = (
                ""
                if el["limited_fraction"] is None
                else f", at the amplifier's limit {max(el['limited_fraction']):.3g}"
            )
            lines.append(
                f"electrical: current rms {max(el['current_rms_a']):.3g} A, peak {max(el['current_peak_a']):.3g} A "
                f"(worst stack, {el['capacitance_uf']:g} uF), reactive power {el['reactive_power_total_va']:.3g} VA "
                f"in all{at}"
            )
    lines.append(
        f"convergence time: {summary['convergence_time_s']} s;  real-time factor {summary['sim']['realtime_factor']}"
    )
    for c in summary.get("changes") or []:
        head = f"plant change {c['name']}: {c['what']} of {c['target']} x{c['scale']:g} at {c['at_s']:g} s"
        if "worst_loss_db" in c:
            back = c.get("recovered_after_s")
            head += f"; worst loss {c['worst_loss_db']:.1f} dB at {c['after_at_s']:g} s; " + (
                f"every referenced line >= {c['recovered_to_db']:g} dB at every sensor {back:g} s after it"
                if back is not None
                else f"the referenced lines never all came back to {c['recovered_to_db']:g} dB"
            )
        lines.append(head)
    op = summary.get("online_path")
    if op:
        end = op["at_end"]
        errs = ", ".join(f"{k} {_fmt(v)}" for k, v in end["modelling_error_db"].items())
        cost = [v for v in end["noise_cost_db"].values() if v is not None]
        lines.append(
            f"online path identification ({op['scheme']}): model error at the end {errs} dB; noise "
            f"{end['noise_v']:.3g} V, costing {max(cost):.2f} dB at worst at the sensors"
            if cost
            else f"online path identification ({op['scheme']}): model error at the end {errs} dB; noise "
            f"{end['noise_v']:.3g} V (its cost at the sensors unknown: the model's noise estimate is not "
            "below the error)"
        )
        for rf in op.get("refits", []):
            scaled = rf.get("step_scale_db")
            steps = f"; reference steps {min(scaled):+.1f} to {max(scaled):+.1f} dB" if scaled else ""
            lines.append(f"  least-squares refit by {rf['by_s']:.3g} s on {rf['samples']} samples{steps}")
    faults = summary.get("faults")
    if faults:
        for f in faults["injected"]:
            end = f" to {f['end_s']:g} s" if f["end_s"] else ""
            lines.append(
                f"fault injected: {f['name']}: {f['target']} {f['channel']} {f['kind']} from {f['start_s']:g} s{end}"
            )
        stacks = faults["actuators"] if isinstance(faults["actuators"], list) else []
        for key, rows in (("sensor", faults["sensors"]), ("actuator", stacks)):
            for h in rows:
                if h["isolations"]:
                    lines.append(
                        f"{key} {h[key]}: isolated at {h['first_isolated_s']:g} s ({h['reason']}), "
                        + (
                            "still isolated at the end"
                            if h["isolated_at_end"]
                            else f"taken back at {h['last_change_s']:g} s"
                        )
                        + (f", {h['isolations']} isolations" if h["isolations"] > 1 else "")
                    )
                if h.get("bias_found_s") is not None:
                    lines.append(
                        f"sensor {h[key]}: a bias found at {h['bias_found_s']:g} s and removed from its reading "
                        f"(its mean at the end {h['bias_at_end']:+.4g})"
                    )
    return "\n".join(lines)


def _fmt(v) -> str:
    return "n/a" if v is None else f"{v:.1f}"


def compare_table(summaries: dict[str, dict]) -> str:
    """One table: per tone the attenuation (dB, mean over the error sensors / worst sensor) per controller."""
    names = list(summaries)
    first = next(iter(summaries.values()))
    head = f"{'line':<12}{'f, Hz':>9}" + "".join(f"{n:>16}" for n in names)
    out = [f"{first['scene']}: per-tone attenuation, dB: mean over sensors / worst sensor", head]
    marked = False
    for i, t in enumerate(first["tones"]):
        cells = ""
        for n in names:
            tone = summaries[n]["tones"][i]
            near = _worst_near_floor(tone)
            marked |= near
            cells += f"{_mean_worst(tone['attenuation_db']):>15}{'*' if near else ' '}"
        out.append(f"{t['label']:<12}{t['freq_hz']:>9.1f}{cells}")
    cells = "".join(f"{_mean_worst(summaries[n]['broadband_attenuation_db']):>15} " for n in names)
    out.append(f"{'broadband':<12}{'':>9}{cells}")
    out.append(
        f"{'rms drive V':<21}"
        + "".join(f"{(summaries[n]['effort'] or {}).get('rms_v', 0.0) or 0.0:>16.2f}" for n in names)
    )
    out.append(f"{'diverged':<21}" + "".join(f"{('YES' if summaries[n]['diverged'] else 'no'):>16}" for n in names))
    if marked:
        out.append(
            f"* the worst sensor's line is within {NEAR_FLOOR_DB:g} dB of its measurement floor (shaft-angle "
            "domain): the record shows no more there"
        )
    return "\n".join(out)


def _worst_near_floor(tone: dict) -> bool:
    """Whether the sensor with the lowest attenuation of ``tone`` is within NEAR_FLOOR_DB of its floor."""
    near = tone.get("near_floor") or {}
    vals = {s: v for s, v in tone["attenuation_db"].items() if v is not None}
    return bool(vals) and bool(near.get(min(vals, key=vals.get)))


def _mean_worst(per_sensor: dict) -> str:
    vals = [v for v in per_sensor.values() if v is not None]
    return f"{np.mean(vals):.1f} / {min(vals):.1f}" if vals else "n/a"
