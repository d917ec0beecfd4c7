"""Attenuation during a run-up: the last part of the ramp, each controller against the ``off`` run.

A run's own figures compare the end of the run with the control-off window before it, which for a run-up
are two different speeds.  This compares every controller with the uncontrolled run of the same scene in
the same window of the ramp (the same speeds, the same excitation: the runs are seeded), in the shaft-angle
domain (:func:`mslms.metrics.orders.order_amplitudes` on the simulation's shaft angle), mean over the error
sensors / worst sensor, dB.  The runs are ``mslms compare``'s (one identified path, side by side).

Run by hand:  python scripts/ramp_window.py [--scene gearbox_runup] [--last-s 0.5] [--controllers ...]
"""

from __future__ import annotations

import argparse

import numpy as np

from mslms.metrics.orders import order_amplitudes
from mslms.testbed.evaluate import line_orders
from mslms.testbed.order_track import shaft_angle
from mslms.testbed.scene import load_scene
from mslms.testbed.testbed import Testbed

LINES = ("1xGM-1xS", "1xGM+1xS", "2xGM-1xS", "2xGM+1xS", "1xGM", "2xGM", "3xGM")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="gearbox_runup")
    ap.add_argument("--last-s", type=float, default=0.5, help="the window: the ramp's last seconds")
    ap.add_argument("--controllers", default="fxlms,mpsm-lms,fxlms-all")
    args = ap.parse_args()
    scene = load_scene(args.scene)
    x = scene.excitation
    if x.speed != "ramp":
        raise SystemExit(f"{args.scene}: excitation.speed = {x.speed!r}; this script measures a ramp")
    names = ["off", *[c.strip() for c in args.controllers.split(",") if c.strip()]]
    runs = Testbed(scene).compare(names)
    off = runs["off"]
    fs = off.control_hz
    end = x.ramp_start_s + x.ramp_duration_s  # from the start of the excited run, the records' first sample
    a, b = round((end - args.last_s) * fs), round(end * fs)
    if not 0 <= a < b <= off.n_samples:
        raise SystemExit(f"the window {end - args.last_s:g}-{end:g} s is outside the run")
    lines = dict(line_orders(off))
    orders = np.array(sorted(lines.values()))
    amp = {}
    for name, r in runs.items():
        th = shaft_angle(r)
        amp[name] = order_amplitudes(np.asarray(r.error[a:b]), th[a:b], orders, fs, with_floor=False)
    f0, f1 = float(off.shaft_hz[a]), float(off.shaft_hz[b - 1])
    print(f"{scene.name}: {end - args.last_s:g}-{end:g} s of the excited run ({f0:.2f} -> {f1:.2f} Hz shaft),")
    print("attenuation against the off run in the same window, shaft-angle domain, mean / worst sensor, dB")
    shown = [lb for lb in LINES if lb in lines]
    print(f"{'controller':<12}" + "".join(f"{lb:>16}" for lb in shown))
    for name in names[1:]:
        att = 20.0 * np.log10(amp["off"] / amp[name])
        cells = ""
        for lb in shown:
            i = int(np.argmin(np.abs(orders - lines[lb])))
            cells += f"{f'{att[i].mean():.1f} / {att[i].min():.1f}':>16}"
        print(f"{name:<12}{cells}" + ("  (diverged)" if runs[name].diverged else ""))


if __name__ == "__main__":
    main()
