"""Where ``mj_step`` spends its time: MuJoCo's own stage timers, per step, for each model and variant.

Each model is settled (0.5 s, zero controls), then ``mj_step(m, d, N)`` runs in one call; the table gives
the time per step in each of MuJoCo's timed stages (``d.timer``, read after the run; the timers' own clock
reads are inside these numbers), the part of ``mj_forward`` no timer covers (the acceleration stage and
the sensors) and the wall-clock total of the bare loop: best of ``--reps`` repetitions, interleaved over
the variants so that a noisy machine slows them alike, and the spread (worst over best).  ``--functions``
adds the cost of single pipeline functions (tendon kinematics, sensors, ...), each called from Python with
the call's own overhead (that of an empty ``mj_flex``) subtracted.

A variant is ``LABEL:KEY=VALUE,...`` applied to the compiled model, keys ``integrator`` (euler, implicit,
implicitfast, rk4), ``disable`` / ``enable`` (``mjtDisableBit`` names without the prefix, joined by ``+``:
disable sets them, enable clears them), ``jacobian`` (dense, sparse, auto) and ``timestep`` (s).

Run by hand:  python scripts/profile_step.py [MODEL.xml ...] [--variant euler:integrator=euler] [--functions]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import mujoco
import numpy as np

REPO = Path(__file__).resolve().parents[1]
MODELS = [REPO / "models" / "gearbox_struts.xml", REPO / "models" / "bench_strut.xml"]

T = mujoco.mjtTimer
#: (label, timer or None for a derived row, indent)
STAGES = [
    ("step", T.mjTIMER_STEP, 0),
    ("forward", T.mjTIMER_FORWARD, 1),
    ("position", T.mjTIMER_POSITION, 2),
    ("kinematics + tendons + transmission", T.mjTIMER_POS_KINEMATICS, 3),
    ("inertia (M, factor)", T.mjTIMER_POS_INERTIA, 3),
    ("collision", T.mjTIMER_POS_COLLISION, 3),
    ("make constraint", T.mjTIMER_POS_MAKE, 3),
    ("project constraint", T.mjTIMER_POS_PROJECT, 3),
    ("velocity (passive, bias)", T.mjTIMER_VELOCITY, 2),
    ("actuation", T.mjTIMER_ACTUATION, 2),
    ("constraint solver", T.mjTIMER_CONSTRAINT, 2),
    ("acceleration + sensors (untimed)", None, 2),
    ("advance (integrator)", T.mjTIMER_ADVANCE, 1),
    ("rest of step (checks)", None, 1),
]
INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}
JACOBIANS = {"dense": mujoco.mjtJacobian.mjJAC_DENSE, "sparse": mujoco.mjtJacobian.mjJAC_SPARSE, "auto": 2}
#: single pipeline functions timed by --functions (each after a full mj_forward of the settled state)
FUNCTIONS = [
    "mj_kinematics",
    "mj_comPos",
    "mj_tendon",
    "mj_transmission",
    "mj_makeM",
    "mj_factorM",
    "mj_passive",
    "mj_fwdVelocity",
    "mj_fwdActuation",
    "mj_fwdAcceleration",
    "mj_sensorPos",
    "mj_sensorVel",
    "mj_sensorAcc",
    "mj_rnePostConstraint",
]


def parse_variant(spec: str):
    """``LABEL:KEY=VALUE,...`` -> (label, function applying it to an MjModel)."""
    label, _, body = spec.partition(":")
    if not label or not body:
        raise SystemExit(f"--variant {spec!r}: expected LABEL:KEY=VALUE[,KEY=VALUE...]")
    changes = []
    for item in body.split(","):
        key, _, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if key == "integrator" and value in INTEGRATORS:
            changes.append(("integrator", INTEGRATORS[value]))
        elif key == "jacobian" and value in JACOBIANS:
            changes.append(("jacobian", JACOBIANS[value]))
        elif key == "timestep":
            changes.append(("timestep", float(value)))
        elif key in ("disable", "enable"):
            bits = 0
            for name in value.split("+"):
                flag = getattr(mujoco.mjtDisableBit, f"mjDSBL_{name.strip().upper()}", None)
                if flag is None:
                    raise SystemExit(f"--variant {spec!r}: no disable flag {name!r}")
                bits |= int(flag)
            changes.append((key, bits))
        else:
            raise SystemExit(f"--variant {spec!r}: cannot apply {item!r}")

    def apply(m):
        for key, v in changes:
            if key == "disable":
                m.opt.disableflags |= v
            elif key == "enable":
                m.opt.disableflags &= ~v
            else:
                setattr(m.opt, key, v)

    return label, apply


def settled(path: Path, apply):
    m = mujoco.MjModel.from_xml_path(str(path))
    if apply is not None:
        apply(m)
    d = mujoco.MjData(m)
    mujoco.mj_step(m, d, round(0.5 / m.opt.timestep))
    return m, d


def timed_run(m, d, n):
    """Wall time per step of ``mj_step(m, d, n)`` and MuJoCo's timers over it (µs per step, calls per step)."""
    for t in d.timer:
        t.duration, t.number = 0.0, 0
    t0 = time.perf_counter()
    mujoco.mj_step(m, d, n)
    wall = (time.perf_counter() - t0) / n * 1e6
    stages = {i: (d.timer[i].duration / n * 1e6, d.timer[i].number / n) for i in range(len(d.timer))}
    return wall, stages


def stage_rows(stages):
    """(label, µs per step, calls per step, indent) of every row of STAGES."""
    us = {k: v[0] for k, v in stages.items()}
    rows = []
    for label, timer, indent in STAGES:
        if timer is not None:
            t, calls = stages[int(timer)]
        elif label.startswith("acceleration"):
            parts = (T.mjTIMER_POSITION, T.mjTIMER_VELOCITY, T.mjTIMER_ACTUATION, T.mjTIMER_CONSTRAINT)
            t, calls = us[int(T.mjTIMER_FORWARD)] - sum(us[int(p)] for p in parts), None
        else:
            t, calls = us[int(T.mjTIMER_STEP)] - us[int(T.mjTIMER_FORWARD)] - us[int(T.mjTIMER_ADVANCE)], None
        rows.append((label, t, calls, indent))
    return rows


def function_costs(m, d, n):
    """µs per call of each of FUNCTIONS on the settled state, less the cost of calling an empty function."""
    base = mujoco.MjData(m)
    mujoco.mj_copyData(base, m, d)

    def per_call(fn):
        best = np.inf
        for _ in range(3):
            mujoco.mj_copyData(d, m, base)
            mujoco.mj_forward(m, d)
            t0 = time.perf_counter()
            for _ in range(n):
                fn(m, d)
            best = min(best, (time.perf_counter() - t0) / n * 1e6)
        return best

    empty = per_call(mujoco.mj_flex) if m.nflex == 0 else 0.0
    out = {name: per_call(getattr(mujoco, name)) - empty for name in FUNCTIONS}
    mujoco.mj_copyData(d, m, base)
    return out, empty


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="*", type=Path, default=MODELS, help="MJCF files (default: both models)")
    ap.add_argument("--variant", action="append", default=[], help="LABEL:KEY=VALUE,... (repeatable)")
    ap.add_argument("--steps", type=int, default=20000, help="steps per timed run")
    ap.add_argument("--reps", type=int, default=7, help="interleaved repetitions (best and spread)")
    ap.add_argument("--functions", action="store_true", help="also time single pipeline functions")
    args = ap.parse_args()
    variants = [("as is", None)] + [parse_variant(v) for v in args.variant]
    for path in args.models:
        sims = [settled(path, apply) for _, apply in variants]
        walls = [[] for _ in variants]
        best_stages = [None] * len(variants)
        for _ in range(args.reps):
            for i, (m, d) in enumerate(sims):
                wall, stages = timed_run(m, d, args.steps)
                if not walls[i] or wall < min(walls[i]):
                    best_stages[i] = stages
                walls[i].append(wall)
        m0 = sims[0][0]
        print(f"\n{path.name}: nv {m0.nv}, nu {m0.nu}, ntendon {m0.ntendon}, nsensordata {m0.nsensordata}")
        head = f"  {'stage (us per step; calls per step)':<44}"
        print(head + "".join(f"{label:>20}" for label, _ in variants))
        tables = [stage_rows(s) for s in best_stages]
        for r, (label, *_rest, indent) in enumerate(STAGES):
            cells = ""
            for tab in tables:
                _, t, calls, _ = tab[r]
                cells += f"{t:>12.3f}" + (f" ({calls:4.1f})" if calls is not None else " " * 7) + " "
            print(f"  {'  ' * indent + label:<44}{cells}")
        line = "".join(f"{min(w):>12.3f} {100 * (max(w) / min(w) - 1):>5.0f}%  " for w in walls)
        print(f"  {'wall clock, bare mj_step loop (best, spread)':<44}{line}")
        if args.functions:
            for (label, _), (m, d) in zip(variants, sims, strict=True):
                costs, empty = function_costs(m, d, max(2000, args.steps // 10))
                print(f"  single functions, {label} (us per call, less {empty:.3f} us of Python call):")
                for name, us in costs.items():
                    print(f"    {name:<24}{us:8.3f}")


if __name__ == "__main__":
    main()
