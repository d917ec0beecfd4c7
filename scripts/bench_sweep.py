"""Parallel efficiency of ``mslms sweep``: 8 points of the bench scene on 1 and on 2 local Dask workers.

Repetitions are interleaved (1, 2, 1, 2, ...) so that a change in the machine's load hits both worker counts
alike; each repetition is a fresh sweep (a new output folder: nothing is resumed) on a new local cluster.
Two times are reported per sweep:

- start-up: starting the local cluster and warming its workers up (imports, compiled kernels);
- compute: from the first point submitted to the last one stored (the points' work, their transfers and the
  parent's writes).

The ratio 2-worker / 1-worker is taken on the minimum compute time (start-up excluded; it is reported on its
own).  By default each worker identifies the nominal control path once and reuses it (what ``mslms sweep``
does); ``--identify-each-point`` also times sweeps where every point identifies it again, the all-parallel
case.

    python scripts/bench_sweep.py [--reps 3] [--on-s 0.5] [--identify-each-point]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

from mslms.study.runner import run_sweep

GRID = "plant.stiffness_scale=linspace(0.8,1.2,8)"


def one(workers: int, on_s: float, reuse: bool) -> tuple[float, float]:
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        res = run_sweep(
            "bench_strut",
            grids=[GRID],
            fixed=[("sim.on_s", on_s)],
            out=tmp,
            workers=workers,
            progress=False,
            figures=False,
            reuse_identification=reuse,
        )
    if res.counts["ok"] != 8:
        raise SystemExit(f"bench_sweep: expected 8 ok points, got {res.counts}")
    return res.startup_s, res.compute_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3, help="repetitions per worker count (default 3)")
    ap.add_argument("--on-s", type=float, default=0.5, help="sim.on_s of each point (default 0.5)")
    ap.add_argument("--identify-each-point", action="store_true", help="also time sweeps without identification reuse")
    args = ap.parse_args()
    modes = [True] + ([False] if args.identify_each_point else [])
    times: dict[tuple[bool, int], list[tuple[float, float]]] = {}
    t0 = time.perf_counter()
    for rep in range(args.reps):
        for reuse in modes:
            for workers in (1, 2):
                s, c = one(workers, args.on_s, reuse)
                times.setdefault((reuse, workers), []).append((s, c))
                print(
                    f"  rep {rep + 1}: {'reuse' if reuse else 'each '} {workers} worker(s): start-up {s:.2f} s, "
                    f"compute {c:.2f} s",
                    flush=True,
                )
    print(
        f"\nbench_sweep: 8 points of bench_strut ({GRID}, sim.on_s = {args.on_s:g}), {args.reps} repetitions "
        f"interleaved 1,2,1,2,...; {os.cpu_count()} CPUs; {time.perf_counter() - t0:.0f} s in all"
    )
    print(f"{'identification':<22}{'workers':>8}{'compute min s':>15}{'spread %':>10}{'start-up min s':>16}")
    for reuse in modes:
        label = "once per worker" if reuse else "at every point"
        for workers in (1, 2):
            c = [x[1] for x in times[(reuse, workers)]]
            s = [x[0] for x in times[(reuse, workers)]]
            spread = 100.0 * (max(c) - min(c)) / min(c)
            print(f"{label:<22}{workers:>8}{min(c):>15.2f}{spread:>10.1f}{min(s):>16.2f}")
        ratio = min(x[1] for x in times[(reuse, 2)]) / min(x[1] for x in times[(reuse, 1)])
        print(f"{'':<22}ratio 2/1 (compute, min): {ratio:.3f} (target <= 0.6; start-up excluded)")


if __name__ == "__main__":  # the local cluster's worker processes are spawned: they must not rerun this
    main()
