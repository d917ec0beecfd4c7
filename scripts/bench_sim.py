"""Closed-loop speed and memory of the MuJoCo testbed, against a bare ``mj_step`` loop in the same run.

Prints per physics step: a bare Python ``mj_step`` loop on the gearbox model (the baseline), the loop with
excitation and sampling but no controller, and the closed loop with 4-channel FxLMS and MPSM-LMS (filtered
references, identified path); then the peak RSS of a long ``simulate`` run in a fresh process.

Run by hand:  python scripts/bench_sim.py [--seconds 1.0] [--long-s 60]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import mujoco

from mslms.testbed.scene import load_scene
from mslms.testbed.testbed import Testbed

SCENE = "scenes/gearbox_mesh.toml"


def _long_run(seconds: float) -> dict:
    """Child process: one simulate() of ``seconds`` on-window with MPSM-LMS; report peak RSS and timing."""
    import resource

    from mslms.testbed.testbed import simulate

    scene = load_scene(SCENE, [("sim.on_s", seconds), ("sim.off_s", 0.5)]).with_controller("mpsm-lms")
    t = time.perf_counter()
    r = simulate(scene)
    return {
        "sim_s": r.duration_s,
        "wall_s": time.perf_counter() - t,
        "loop_wall_s": r.loop_wall_s,
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "diverged": r.diverged,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per loop measurement")
    ap.add_argument("--long-s", type=float, default=60.0, help="on-window length of the memory run, s")
    ap.add_argument("--child", type=float, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        print(json.dumps(_long_run(args.child)))
        return

    scene = load_scene(SCENE)
    tb = Testbed(scene)
    plant = tb.plant()
    physics_hz = 1.0 / plant.dt
    div = scene.sim.control_divider
    n_steps = round(args.seconds * physics_hz)
    n_ticks = n_steps // div
    state = plant.get_state()
    m, d = plant.model, plant.data

    rows = []
    t = time.perf_counter()
    for _ in range(n_steps):
        mujoco.mj_step(m, d)
    bare = (time.perf_counter() - t) / n_steps
    rows.append(("bare mj_step loop (baseline)", bare))

    loop = tb.loop(plant)
    ident = tb.identify_on(loop)
    gen = tb.excitation(physics_hz, 0)
    block = gen.next(n_ticks * div)
    exc = tb.excitation_input(plant, block.force_n)
    ref = tb.references(block.shaft_angle_rad)

    def timed(controller):
        plant.set_state(state)
        loop.reset()
        t0 = time.perf_counter()
        loop.run(n_ticks, excitation=exc, reference=ref, controller=controller)
        dt = (time.perf_counter() - t0) / (n_ticks * div)
        if controller is not None and controller.divergence is not None:
            raise SystemExit(f"{controller.name} diverged in the benchmark: {controller.divergence}")
        return dt

    rows.append(("loop: excitation + sampling, no controller", timed(None)))
    for name in ("fxlms", "mpsm-lms"):
        ctrl = Testbed(scene, ident).with_controller(name).controller(plant.drive_limits)
        ctrl.warm_up()
        rows.append((f"closed loop, 4x4 {name} (R={ref.shape[1]}, path {ident.path.n_taps} taps)", timed(ctrl)))

    print(f"gearbox model, physics {physics_hz:g} Hz, control {physics_hz / div:g} Hz, {args.seconds:g} s per row\n")
    print(f"{'loop':<58}{'us/step':>9}{'steps/s':>11}{'x real time':>13}{'x bare':>8}")
    for label, dt in rows:
        print(f"{label:<58}{dt * 1e6:>9.2f}{1 / dt:>11,.0f}{1 / (dt * physics_hz):>13.2f}{dt / bare:>8.2f}")

    out = subprocess.run(
        [sys.executable, __file__, "--child", str(args.long_s)], capture_output=True, text=True, check=True
    )
    long = json.loads(out.stdout.strip().splitlines()[-1])
    print(
        f"\nsimulate(): {long['sim_s']:.1f} s simulated (MPSM-LMS, all channels kept at the control rate) in "
        f"{long['wall_s']:.1f} s wall ({long['sim_s'] / long['loop_wall_s']:.2f} x real time in the loop), "
        f"peak RSS {long['peak_rss_mib']:.0f} MiB, diverged: {long['diverged']}"
    )


if __name__ == "__main__":
    main()
