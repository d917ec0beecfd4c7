"""Results of a study: the files of each point, one row per point, ``sweep.csv``, ``sweep.json`` and the
worst-case table.

A point's folder ``DIR/points/<id>/`` holds ``point.json`` (its overrides, controller, status, error line,
wall time, the worker, the workers lost under it before, the digest of its resolved scene) and, when it ran
to the end (ok or diverged), ``summary.json``: the very file ``mslms run`` writes.  ``summary.json`` is
written last and is the mark of a finished point; a rerun of the same command skips a point whose
``summary.json`` exists for the same scene.

Attenuation columns (dB, positive = reduced; a line's figure in the shaft-angle domain, as in
``summary.json``): per line ``LABEL worst_db`` (the worst error sensor), ``LABEL mean_db`` (the mean over
the sensors) and ``LABEL at_floor``, whether the worst sensor's line is within 3 dB of its measurement floor
(the record shows no more); ``ref_worst_db`` is the worst of the worst-sensor values over the lines the
tachometer references (the lines the feedforward cancels), ``ref_mean_db`` the mean of the means over them;
``broadband_worst_db`` / ``broadband_mean_db`` likewise for the broadband attenuation.  A run with plant
changes or injected faults adds the columns of :func:`change_columns` and :func:`fault_columns`.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from ..core.atomic import atomic_path, write_json
from ..testbed.change_metrics import RAISED_DB
from .sweep import Point

POINTS_DIR = "points"
METRICS = (
    "status",
    "diverged",
    "ref_worst_db",
    "ref_mean_db",
    "broadband_worst_db",
    "broadband_mean_db",
    "effort_rms_v",
    "convergence_time_s",
    "wall_s",
    "error",
)


def point_dir(out: Path, point_id: str) -> Path:
    return Path(out) / POINTS_DIR / point_id


def load_done(out: Path, point_id: str, digest: str) -> dict | None:
    """The record of a point finished earlier for the same resolved scene, or None (to be run)."""
    d = point_dir(out, point_id)
    try:
        meta = json.loads((d / "point.json").read_text())
        summary = json.loads((d / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    if meta.get("scene_digest") != digest or meta.get("status") not in ("ok", "diverged"):
        return None
    return {**meta, "summary": summary, "resumed": True}


def store(out: Path, point: Point, rec: dict, digest: str) -> None:
    """Write one point's files, atomically: ``point.json``, then (when it ran) ``summary.json``."""
    d = point_dir(out, point.id)
    (d / "summary.json").unlink(missing_ok=True)  # a stale one must never mark this point done
    meta = {
        "id": point.id,
        "overrides": dict(point.overrides),
        "controller": point.controller,
        "scene_digest": digest,
        **{k: rec.get(k) for k in ("status", "error", "wall_s", "worker", "identification", "referenced")},
        "lost_workers": rec.get("lost_workers", []),
        "warnings": rec.get("warnings", []),
    }
    write_json(d / "point.json", meta)
    if rec.get("summary") is not None:
        write_json(d / "summary.json", rec["summary"])


def _worst_mean(per_sensor: dict) -> tuple[float | None, float | None]:
    vals = [v for v in per_sensor.values() if v is not None]
    return (min(vals), round(float(np.mean(vals)), 4)) if vals else (None, None)


def point_row(point: Point, controller: str, keys: list[str], rec: dict) -> dict:
    """One row: id, controller, the swept values, the metrics (see the module docstring), per-line columns."""
    values = dict(point.overrides)
    row = {"point_id": point.id, "controller": controller, **{k: values.get(k) for k in keys}}
    row |= {k: None for k in METRICS}
    row |= {"status": rec["status"], "error": rec.get("error"), "wall_s": rec.get("wall_s")}
    s = rec.get("summary")
    if s is None:
        return row
    row["diverged"] = bool(s["diverged"])
    referenced = set(rec.get("referenced") or [])
    ref_worst, ref_mean = [], []
    tones = {}
    for t in s["tones"]:
        worst, mean = _worst_mean(t["attenuation_db"])
        tones[f"{t['label']} worst_db"], tones[f"{t['label']} mean_db"] = worst, mean
        at = {k: v for k, v in t["attenuation_db"].items() if v is not None}
        tones[f"{t['label']} at_floor"] = bool(t["near_floor"][min(at, key=at.get)]) if at else None
        if t["label"] in referenced and worst is not None:
            ref_worst.append(worst)
            ref_mean.append(mean)
    row["ref_worst_db"] = min(ref_worst) if ref_worst else None
    row["ref_mean_db"] = round(float(np.mean(ref_mean)), 4) if ref_mean else None
    row["broadband_worst_db"], row["broadband_mean_db"] = _worst_mean(s["broadband_attenuation_db"])
    row["effort_rms_v"] = (s.get("effort") or {}).get("rms_v")
    row["convergence_time_s"] = s.get("convergence_time_s")
    return row | tones | change_columns(s, referenced) | fault_columns(s, referenced)


def change_columns(s: dict, referenced: set | None = None) -> dict:
    """The last plant change of a run (``changes`` of ``summary.json``): ``change_recovered_s`` (from the
    change until every referenced line is back to 30 dB at every sensor for good; empty when never),
    ``change_worst_loss_db``, and at the end of the run against the changed plant's passive level
    ``change_end_worst_db`` (the worst line over the sensors, where it stands above its floor),
    ``change_end_raised`` (how many line-sensor pairs ended more than 3 dB above it), and the same two over
    the ``referenced`` lines alone (``change_end_ref_worst_db``, ``change_end_ref_raised``); none without
    changes."""
    changes = s.get("changes") or []
    if not changes:
        return {}
    c = changes[-1]
    end = c.get("at_end") or {}
    out = {
        "change_recovered_s": c.get("recovered_after_s"),
        "change_worst_loss_db": c.get("worst_loss_db"),
        "change_end_worst_db": end.get("worst_db"),
        "change_end_raised": len(end["raised"]) if "raised" in end else None,
    }
    if referenced is not None and "attenuation_db" in end:
        att, floor = end["attenuation_db"], end["floor_db"]
        vals = [
            v
            for lab in referenced
            if lab in att
            for k, v in att[lab].items()
            if v is not None and floor[lab][k] is not None and v < floor[lab][k] - RAISED_DB
        ]
        out["change_end_ref_worst_db"] = min(vals) if vals else None
        out["change_end_ref_raised"] = sum(item.rsplit(" ", 1)[0] in referenced for item in end["raised"])
    return out


def fault_columns(s: dict, referenced: set) -> dict:
    """A run with injected faults: ``fault_detected_s`` (the first isolation of a sensor or an actuator, or
    the first bias found on a sensor, s; empty when none), ``fault_isolated`` (what is isolated at the end,
    ``;``-separated), and per referenced line ``LABEL healthy_worst_db``: its worst attenuation over the
    sensors no sensor fault was injected on (the healthy feet); none without faults."""
    f = s.get("faults")
    if not f or not f.get("injected"):
        return {}
    stacks = f["actuators"] if isinstance(f["actuators"], list) else []
    rows = [(h["sensor"], h) for h in f["sensors"]] + [(h["actuator"], h) for h in stacks]
    first = [h["first_isolated_s"] for _, h in rows if h["first_isolated_s"] is not None]
    first += [h["bias_found_s"] for _, h in rows if h.get("bias_found_s") is not None]  # a bias found and removed
    out = {
        "fault_detected_s": min(first) if first else None,
        "fault_isolated": ";".join(name for name, h in rows if h["isolated_at_end"]),
    }
    faulty = {x["channel"] for x in f["injected"] if x["target"] == "sensor" and x["kind"] != "none"}
    for t in s["tones"]:
        if t["label"] in referenced:
            healthy = [v for k, v in t["attenuation_db"].items() if k not in faulty and v is not None]
            out[f"{t['label']} healthy_worst_db"] = min(healthy) if healthy else None
    return out


def columns(rows: list[dict]) -> list[str]:
    """Every column, in first-seen order (the per-line columns of all points)."""
    out: dict[str, None] = {}
    for r in rows:
        out |= dict.fromkeys(r)
    return list(out)


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return repr(v) if isinstance(v, float) else str(v)


def write_csv(path: Path, rows: list[dict]) -> None:
    """``sweep.csv``: one header line, one row per point (``pandas.read_csv`` reads it as it is)."""
    cols = columns(rows)
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in rows:
            w.writerow([_cell(r.get(c)) for c in cols])


def worst_case(rows: list[dict], keys: list[str]) -> dict:
    """Per controller: counts, and the worst point (lowest ``ref_worst_db``) with its swept values."""
    out = {}
    for name in dict.fromkeys(r["controller"] for r in rows):
        mine = [r for r in rows if r["controller"] == name]
        ran = [r for r in mine if r["ref_worst_db"] is not None]
        worst = min(ran, key=lambda r: r["ref_worst_db"]) if ran else None
        bb = [r["broadband_worst_db"] for r in mine if r["broadband_worst_db"] is not None]
        eff = [r["effort_rms_v"] for r in mine if r["effort_rms_v"] is not None]
        out[name] = {
            "points": len(mine),
            **{s: sum(r["status"] == s for r in mine) for s in ("ok", "diverged", "failed")},
            "worst_ref_db": None if worst is None else worst["ref_worst_db"],
            "worst_at": None if worst is None else {k: worst[k] for k in keys},
            "worst_point_id": None if worst is None else worst["point_id"],
            "median_ref_db": round(float(np.median([r["ref_worst_db"] for r in ran])), 4) if ran else None,
            "min_broadband_db": min(bb) if bb else None,
            "max_effort_rms_v": max(eff) if eff else None,
        }
    return out


def worst_case_table(scene: str, cases: dict) -> str:
    """The worst-case table for stdout and ``sweep.json``."""

    def f(v):
        text = "n/a" if v is None else f"{v:.1f}"
        return "0.0" if text == "-0.0" else text

    head = (
        f"{'controller':<12}{'points':>7}{'ok':>5}{'div':>5}{'fail':>5}{'worst dB':>10}{'median dB':>11}"
        f"{'min bb dB':>11}{'max rms V':>11}  worst at"
    )
    lines = [
        f"{scene}: worst case per controller (referenced lines, worst sensor; bb = broadband, worst sensor)",
        head,
    ]
    for name, c in cases.items():
        at = " ".join(f"{k}={v}" for k, v in (c["worst_at"] or {}).items()) or "-"
        eff = "n/a" if c["max_effort_rms_v"] is None else f"{c['max_effort_rms_v']:.2f}"
        lines.append(
            f"{name:<12}{c['points']:>7}{c['ok']:>5}{c['diverged']:>5}{c['failed']:>5}{f(c['worst_ref_db']):>10}"
            f"{f(c['median_ref_db']):>11}{f(c['min_broadband_db']):>11}{eff:>11}  {at}"
        )
    return "\n".join(lines)


def write_tables(out: Path, rows: list[dict], meta: dict, keys: list[str]) -> str:
    """``sweep.csv`` and ``sweep.json`` (``meta``, the rows, the worst case); returns the worst-case table."""
    cases = worst_case(rows, keys)
    table = worst_case_table(meta.get("scene", ""), cases)
    write_csv(Path(out) / "sweep.csv", rows)
    write_json(
        Path(out) / "sweep.json",
        {**meta, "columns": columns(rows), "points": rows, "worst_case": cases, "worst_case_table": table},
    )
    return table
