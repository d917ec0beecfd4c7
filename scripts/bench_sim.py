"""Closed-loop speed and memory of the MuJoCo testbed, against the bare ``mj_step(m, d, nstep)`` loop in the same run.

Per physics step, on the gearbox model: the baseline (``mujoco.mj_step(m, d, nstep=n)``: MuJoCo's own loop,
no Python per step), the loop with excitation and sampling but no controller, and the closed loop with every
registered controller (4x4, identified path), each in the compiled loop and (for the loop without a
controller and FxLMS) in the Python reference loop; every controller that filters its reference again with
the phasor form (``controller.reference_filter = "phasor"``), and FxLMS with all 15 mesh lines referenced
(30 references, mu 0.002) in both forms.  Repetitions are interleaved (every row once, then
again): min and spread (max - min over min) per row.  Then the peak RSS of ``mslms run`` of the bench scene
at two on-window lengths, each in its own process.

Run by hand:  python scripts/bench_sim.py [--seconds 1.0] [--reps 5] [--memory 30,300]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco

from mslms.control import controller_names, controller_needs, get_controller
from mslms.control.registry import filters_reference
from mslms.testbed.loop import ClosedLoop
from mslms.testbed.scene import load_scene
from mslms.testbed.testbed import Testbed

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "scenes" / "gearbox_mesh.toml"
BENCH = REPO / "scenes" / "bench_strut.toml"
#: the first two sidebands of each mesh harmonic (31-tooth mesh), shaft orders: with the harmonics, all 15 lines
SIDEBANDS = (29, 30, 32, 33, 60, 61, 63, 64, 91, 92, 94, 95)


def _peak_rss_mib(on_s: float) -> tuple[float, float]:
    """(peak RSS MiB, wall s) of `mslms run BENCH --set sim.on_s=ON_S` in a child process."""
    exe = Path(sys.executable).with_name("mslms")
    with tempfile.TemporaryDirectory() as out:
        cmd = [str(exe), "run", str(BENCH), "--set", f"sim.on_s={on_s:g}", "--out", out, "--no-progress"]
        t = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed: {proc.stderr.read().decode().strip()}")
    return usage.ru_maxrss / 1024.0, wall


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per measurement")
    ap.add_argument("--reps", type=int, default=5, help="interleaved repetitions of every row")
    ap.add_argument("--memory", default="30,300", help="on-window lengths (s) of the memory runs; '' skips them")
    ap.add_argument("--only", default="", help="time only the rows whose label holds this text (and the baseline)")
    args = ap.parse_args()

    scene = load_scene(SCENE)
    tb = Testbed(scene)
    plant = tb.plant()
    physics_hz = 1.0 / plant.dt
    div = scene.sim.control_divider
    n_ticks = round(args.seconds * physics_hz) // div
    n_steps = n_ticks * div
    state = plant.get_state()
    m, d = plant.model, plant.data
    loops = {e: ClosedLoop(plant, div, delay=scene.sensing.delay_samples, engine=e) for e in ("compiled", "python")}
    ident = tb.identify_on(loops["python"])
    block = tb.excitation(physics_hz, 0).next(n_ticks * div)
    exc = tb.excitation_input(plant, block.force_n)
    ref = tb.references(block.shaft_angle_rad)

    def bare():
        plant.set_state(state)
        t = time.perf_counter()
        mujoco.mj_step(m, d, nstep=n_steps)
        return time.perf_counter() - t

    def closed(engine, name, overrides=()):
        ctrl = None
        sc = load_scene(SCENE, list(overrides)) if overrides else scene
        refs = Testbed(sc).references(block.shaft_angle_rad) if overrides else ref
        if name != "off":
            ctrl = Testbed(sc, ident).with_controller(name).controller(plant.drive_limits)
            ctrl.warm_up()
        loop = loops[engine]
        stacks = Testbed(sc).stacks(plant)
        if stacks is not None:  # the piezo stacks between the drive and the actuators, at the physics rate
            loop = ClosedLoop(plant, div, delay=scene.sensing.delay_samples, engine=engine, stacks=stacks)

        def run():
            plant.set_state(state)
            loop.reset()
            if ctrl is not None:
                ctrl.reset()
            t = time.perf_counter()
            loop.run(n_ticks, excitation=exc, reference=refs if ctrl is not None else None, controller=ctrl)
            dt = time.perf_counter() - t
            run.diverged = ctrl is not None and ctrl.divergence is not None
            return dt

        run.diverged = False
        return run

    rows = {"bare mj_step(m, d, nstep) (baseline)": bare}
    rows["compiled loop: excitation + sampling, no controller"] = closed("compiled", "off")
    rows["python loop: excitation + sampling, no controller"] = closed("python", "off")
    for name in controller_names():
        rows[f"compiled closed loop, 4x4 {name}"] = closed("compiled", name)
    phasor = [("controller.reference_filter", "phasor")]
    for name in controller_names():
        cls = get_controller(name)
        if filters_reference(cls, "filtered" in controller_needs(cls) and scene.controller.filtered_reference):
            rows[f"compiled closed loop, 4x4 {name}, phasor reference"] = closed("compiled", name, phasor)
    every_line = [("reference.shaft_orders", list(SIDEBANDS)), ("controller.mu", 0.002)]
    rows["compiled closed loop, 4x4 fxlms, 15 lines referenced"] = closed("compiled", "fxlms", every_line)
    rows["compiled closed loop, 4x4 fxlms, 15 lines, phasor"] = closed("compiled", "fxlms", every_line + phasor)
    for kind in ("bouc-wen", "prandtl-ishlinskii"):  # every stack hysteretic, creeping, on a limited amplifier
        stacks = [("actuators.hysteresis", kind), ("actuators.creep", 0.01), ("actuators.amplifier", "limited")]
        rows[f"compiled closed loop, 4x4 fxlms, {kind} stacks"] = closed("compiled", "fxlms", stacks)
    rows["python closed loop, 4x4 fxlms"] = closed("python", "fxlms")
    if args.only:
        rows = {k: f for i, (k, f) in enumerate(rows.items()) if i == 0 or args.only in k}
    for fn in rows.values():  # compile / warm every path before timing
        fn()
    times = {label: [] for label in rows}
    for _ in range(args.reps):
        for label, fn in rows.items():
            times[label].append(fn() / n_steps)
    base = min(times["bare mj_step(m, d, nstep) (baseline)"])

    print(
        f"gearbox model, physics {physics_hz:g} Hz, control {physics_hz / div:g} Hz, path {ident.path.n_taps} taps, "
        f"{args.seconds:g} s simulated per row, {args.reps} interleaved repetitions\n"
    )
    print(f"{'loop':<60}{'us/step':>9}{'spread':>8}{'x real time':>13}{'x bare':>8}")
    for label, ts in times.items():
        lo, hi = min(ts), max(ts)
        flag = "  (diverged)" if getattr(rows[label], "diverged", False) else ""
        print(f"{label:<60}{lo * 1e6:>9.2f}{(hi - lo) / lo:>8.1%}{1 / (lo * physics_hz):>13.2f}{lo / base:>8.3f}{flag}")

    lengths = [float(x) for x in args.memory.split(",") if x.strip()]
    if lengths:
        print(f"\npeak RSS of `mslms run {BENCH.relative_to(REPO)} --set sim.on_s=...` (one process each):")
        res = [(s, *_peak_rss_mib(s)) for s in lengths]
        for s, rss, wall in res:
            print(f"  on_s = {s:>7g} s: {rss:8.0f} MiB  ({rss / res[0][1]:.3f} x the first), {wall:.1f} s wall")


if __name__ == "__main__":
    main()
