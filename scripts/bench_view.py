"""Real-time factor of the 3D view with a browser connected (both plants stepping, the view drawing).

Starts ``mslms view`` on the gearbox scene on loopback, opens it in headless Chromium (software WebGL, as in
the browser test: the browser shares this machine's cores with the simulation), lets it run, and prints the
simulation's real-time factor (simulated s per wall s, the number on the view's status line), its capacity
(what the simulation thread alone could do), the frames drawn per second and the drawing time per frame.
Repetitions alternate the compiled and the Python loop (``sim.engine``); min and spread per engine.

Run by hand:  python scripts/bench_view.py [--seconds 10] [--reps 2] [--scene scenes/gearbox_mesh.toml]
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

CHROMIUM = shutil.which("chromium-headless-shell") or "/usr/lib/chromium/chromium-headless-shell"
ARGS = ["--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"]


def one(scene_path: str, engine: str, seconds: float, browser) -> dict:
    from mslms.testbed.scene import load_scene
    from mslms.viz.app import start_view

    scene = load_scene(scene_path, [("sim.engine", engine)])
    with start_view(scene=scene, port=0) as h:
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(h.url)
        page.wait_for_selector("canvas", timeout=30000)
        time.sleep(2.0)  # the first frames and the first rtf estimate
        s0, f0, t0 = h.source.snapshot(), h.viewer.frames, time.perf_counter()
        time.sleep(seconds)
        s1, f1, t1 = h.source.snapshot(), h.viewer.frames, time.perf_counter()
        status = page.inner_text("body")
        page.close()
    return {
        "rtf": (s1.t_s - s0.t_s) / (t1 - t0),
        "capacity": s1.capacity,
        "fps": (f1 - f0) / (t1 - t0),
        "frame_ms": h.viewer.frame_ms,
        "status_has_rtf": "real time" in status or "x rt" in status or "rtf" in status.lower(),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=str(Path(__file__).resolve().parents[1] / "scenes" / "gearbox_mesh.toml"))
    ap.add_argument("--seconds", type=float, default=10.0, help="wall seconds measured per repetition")
    ap.add_argument("--reps", type=int, default=2, help="repetitions per engine (interleaved)")
    args = ap.parse_args()
    if not Path(CHROMIUM).exists():
        raise SystemExit(f"{CHROMIUM}: no headless Chromium (apt-get install -y chromium-headless-shell)")
    from playwright.sync_api import sync_playwright

    rows: dict[str, list[dict]] = {"compiled": [], "python": []}
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        try:
            for _ in range(args.reps):
                for engine in rows:
                    rows[engine].append(one(args.scene, engine, args.seconds, browser))
        finally:
            browser.close()
    print(f"{Path(args.scene).name}: view with headless Chromium connected, {args.seconds:g} s per repetition\n")
    print(f"{'engine':<10}{'real-time factor (min / max)':>30}{'capacity':>10}{'frames/s':>10}{'ms/frame':>10}")
    for engine, rs in rows.items():
        rtf = [r["rtf"] for r in rs]
        print(
            f"{engine:<10}{min(rtf):>20.2f} / {max(rtf):<7.2f}{min(r['capacity'] for r in rs):>10.2f}"
            f"{min(r['fps'] for r in rs):>10.1f}{max(r['frame_ms'] for r in rs):>10.1f}"
        )


if __name__ == "__main__":
    main()
