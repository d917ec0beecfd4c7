"""How long the 3D view's simulation stalls at a least-squares refit of online identification.

Runs the view's live simulation (:class:`mslms.viz.live.LiveSim`, no browser: the drawing is not what is
measured) on ``gearbox_plant_change`` through its plant change and the identification after it, chunk by
chunk (10 ms simulated each, the view's), and prints per setting of ``controller.online_refit_work`` the
median and the longest chunk's wall time (the longest is the view's pause: no snapshot is published while a
chunk runs), the chunk in which the refit's model was swapped in, and the ratio of the longest chunk to the
median.  ``0`` solves the refit in the tick its identification ends (the loop waits for the solve); the
scene's default spreads it over the ticks after.  Settings alternate over the repetitions: min and spread.

Run by hand:  python scripts/bench_refit_pause.py [--reps 2] [--until 4.5] [--work 0,500000]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from mslms.testbed.scene import load_scene
from mslms.testbed.testbed import identify_scene
from mslms.viz.live import LiveSim

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "gearbox_plant_change.toml"


def one(work: int, until_s: float, ident) -> dict:
    sim = LiveSim(load_scene(SCENE, [("controller.online_refit_work", work)]), identification=ident)
    walls, swap = [], None
    while sim.t_s < until_s:
        t = time.perf_counter()
        sim.step(publish=False)
        walls.append(time.perf_counter() - t)
        st = sim.ctrl.online_status()
        if swap is None and st["refits"] > 0:
            swap = sim.t_s
    return dict(median=statistics.median(walls), longest=max(walls), swap=swap, diverged=sim.ctrl.diverged)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=2, help="alternating repetitions of every setting")
    ap.add_argument("--until", type=float, default=4.5, help="simulated seconds per run (the change is at 2.5 s)")
    ap.add_argument("--work", default=f"0,{load_scene(SCENE).controller.online_refit_work}", help="settings")
    args = ap.parse_args()
    works = [int(w) for w in args.work.split(",")]
    ident = identify_scene(load_scene(SCENE))
    one(works[0], 0.05, ident)  # compile / warm
    res = {w: [] for w in works}
    for _ in range(args.reps):
        for w in works:
            res[w].append(one(w, args.until, ident))
    print(f"{SCENE.name}: the view's 10 ms chunks up to {args.until:g} s, {args.reps} alternating repetitions\n")
    print(f"{'online_refit_work':>18}{'median ms':>11}{'longest ms':>12}{'spread':>8}{'x median':>10}{'swap at s':>11}")
    for w, rs in res.items():
        lo = min(r["longest"] for r in rs)
        hi = max(r["longest"] for r in rs)
        med = min(r["median"] for r in rs)
        swaps = sorted({r["swap"] for r in rs if r["swap"] is not None})
        flag = "  (diverged)" if any(r["diverged"] for r in rs) else ""
        print(
            f"{w:>18}{med * 1e3:>11.1f}{lo * 1e3:>12.1f}{(hi - lo) / lo:>8.1%}{lo / med:>10.1f}"
            f"{', '.join(f'{s:.2f}' for s in swaps) or '-':>11}{flag}"
        )


if __name__ == "__main__":
    main()
