"""``mslms sweep`` put together: parse and validate every point, skip those already done, run the rest on
Dask, write each point as it arrives, then the tables and figures.

Nothing is written and no cluster starts before every point's scene is valid and the cluster is reachable;
every file is written atomically, so an interrupted sweep leaves finished points only and the same command
resumes it.
"""

from __future__ import annotations

import os
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .results import load_done, point_row, store, write_tables
from .sweep import SceneSource, Study, scene_digest, validate


@dataclass
class SweepOutcome:
    """What a sweep did: the rows, the worst-case table, counts and timings (s)."""

    out: Path
    rows: list[dict]
    table: str
    counts: dict[str, int]
    n_points: int
    n_resumed: int
    n_run: int
    workers: int | None
    startup_s: float  # starting (or connecting to) the cluster and warming its workers up
    compute_s: float  # from the first task submitted to the last result stored
    wall_s: float
    figures: list[Path] = field(default_factory=list)

    @property
    def n_bad(self) -> int:
        return self.counts.get("diverged", 0) + self.counts.get("failed", 0)


def run_sweep(
    scene: str,
    grids: list[str] = (),
    randoms: list[str] = (),
    samples: int | None = None,
    seed: int = 0,
    controllers: str | None = None,
    fixed: list[tuple[str, Any]] = (),
    out: str | Path = "results/sweep",
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    figures: bool = True,
    reuse_identification: bool = True,
    connect_timeout_s: float = 3.0,
    cases: str | None = None,
) -> SweepOutcome:
    """Run a study (the options of ``mslms sweep``; see :mod:`mslms.study.sweep` for their syntax).

    Raises
    ------
    ValueError
        One line, before anything is written or started: a malformed option, a point whose scene is
        invalid, an unreachable scheduler.
    """
    t0 = time.perf_counter()
    study = Study.parse(scene, list(grids), list(randoms), samples, seed, controllers, list(fixed), cases)
    source = SceneSource.read(scene)
    points = study.points()
    scenes = validate(study, source, points)
    digests = {p.id: scene_digest(s) for p, s in zip(points, scenes, strict=True)}
    out = Path(out)
    unique = list({p.id: p for p in points}.values())  # a repeated random draw runs once
    records = {}
    for p in unique:
        rec = load_done(out, p.id, digests[p.id])
        if rec is not None:
            records[p.id] = rec
    n_resumed = len(records)
    todo = [p for p in unique if p.id not in records]
    if n_resumed:
        print(f"resuming: {n_resumed} of {len(unique)} points already done in {out}", file=sys.stderr)
    startup_s = compute_s = 0.0
    n_workers = None
    if todo:
        from .executor import dask_client, execute
        from .executor import n_workers as count_workers

        if scheduler is None:  # no more local workers than points to run
            n = (os.cpu_count() or 1) if workers is None else workers
            workers = min(n, len(todo)) if n >= 1 else n
        t1 = time.perf_counter()
        with dask_client(workers, scheduler, connect_timeout_s) as client:
            startup_s = time.perf_counter() - t1
            n_workers = count_workers(client)
            by_key = {f"mslms-{p.id}-{digests[p.id]}": p for p in todo}
            tasks = [
                (
                    key,
                    {
                        "raw": source.raw,
                        "where": source.where,
                        "overrides": [list(kv) for kv in p.overrides],
                        "controller": p.controller,
                        "reuse_identification": reuse_identification,
                    },
                )
                for key, p in by_key.items()
            ]
            bar = _bar(len(unique), n_resumed, f"{scenes[0].name} on {n_workers} worker(s)", progress)
            tally: Counter = Counter()

            def on_result(key: str, rec: dict) -> None:
                p = by_key[key]
                store(out, p, rec, digests[p.id])
                records[p.id] = rec
                tally[rec["status"]] += 1
                if bar is not None:
                    bar.set_postfix(tally, refresh=False)
                    bar.update(1)

            t2 = time.perf_counter()
            try:
                execute(client, tasks, on_result)
            finally:
                if bar is not None:
                    bar.close()
            compute_s = time.perf_counter() - t2
        _print_warnings(records[p.id] for p in todo)
    names = [s.controller.name for s in scenes]
    keys = study.swept_keys
    rows = [point_row(p, name, keys, records[p.id]) for p, name in zip(points, names, strict=True)]
    counts = {s: sum(r["status"] == s for r in rows) for s in ("ok", "diverged", "failed")}
    wall_s = time.perf_counter() - t0
    meta = {
        "scene": scenes[0].name,
        "scene_path": source.where,
        "study": study.describe(),
        "n_points": len(points),
        "counts": counts,
        "resumed": n_resumed,
        "run": len(todo),
        "lost_worker_retries": sum(len(records[p.id].get("lost_workers") or []) for p in todo if p.id in records),
        "workers": n_workers,
        "timing_s": {"startup": round(startup_s, 3), "compute": round(compute_s, 3), "wall": round(wall_s, 3)},
    }
    table = write_tables(out, rows, meta, keys)
    paths = []
    if figures:
        from .figures import write_sweep_figures

        paths = write_sweep_figures(
            rows, [a.key for a in study.axes], [d.key for d in study.random], out, meta["scene"]
        )
    return SweepOutcome(
        out, rows, table, counts, len(points), n_resumed, len(todo), n_workers, startup_s, compute_s, wall_s, paths
    )


def _bar(total: int, initial: int, desc: str, progress: bool):
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="point", desc=desc, smoothing=0.1)


def _print_warnings(records) -> None:
    """Each distinct warning the runs wrote on stderr, once, with the number of points that wrote it."""
    seen: Counter = Counter()
    for rec in records:
        seen.update(dict.fromkeys(rec.get("warnings") or []))
    for line, n in seen.items():
        print(f"{line} ({n} point{'s' if n > 1 else ''})", file=sys.stderr)
