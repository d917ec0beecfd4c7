"""Cost per control tick of the gearbox scenes' multispectral choices, at the scenes' own sizes.

The controllers are built exactly as a run of ``gearbox_realistic`` builds them (its identified path, its
tuning, its references): FxLMS on the three mesh harmonics (the baseline of the table), ``fxlms-all`` (every
one of the 21 lines referenced, 42 reference channels), and MPSM-LMS with the lines law at fixed frequencies
and synchronised to the tachometer (21 lines over the scene's 80-sample horizon, and over the 40 samples of
its tuning before).  Each runs the compiled block loop on
the same signals (a drifting-speed reference of the scene's tachometer, lines at the sensors) through the
identified path, in ``--rounds`` interleaved rounds; the table gives the best round's time per tick, the
spread (worst round over best) and the ratio to FxLMS's best.  A controller that diverges is refused (a
stopped controller skips its arithmetic).

Run by hand:  python scripts/bench_multispectral.py [--ticks 20000] [--rounds 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mslms.control import ControlPath, run_signal
from mslms.testbed.scene import load_scene
from mslms.testbed.testbed import Testbed

CHOICES = (
    ("fxlms (baseline)", "fxlms", []),
    ("fxlms-all", "fxlms-all", []),
    ("mpsm-lms lines, fixed", "mpsm-lms", [("controller.line_sync", "fixed")]),
    ("mpsm-lms lines, tach", "mpsm-lms", []),
    ("mpsm-lms tach, horizon 40", "mpsm-lms", [("controller.horizon", 40), ("controller.lam", 0.01)]),
)


def _signals(tb: Testbed, n: int, control_hz: float, seed: int = 0):
    """(reference (n, R), disturbance (n, L)): the tachometer at a shaft speed drifting 0.2 % around 30 Hz,
    and each of its reference columns mixed into every sensor (the lines the controllers chase)."""
    rng = np.random.default_rng(seed)
    f = 30.0 * np.exp(0.002 * np.cumsum(rng.standard_normal(n)) / np.sqrt(n))
    theta = 2 * np.pi * np.cumsum(f) / control_hz
    r = np.ascontiguousarray(tb.tachometer().reference(theta))
    d = 0.05 * r @ rng.standard_normal((r.shape[1], 4)) + 0.01 * rng.standard_normal((n, 4))
    return r, np.ascontiguousarray(d)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=20000, help="control ticks a call")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds (best and spread)")
    args = ap.parse_args()
    base = load_scene("gearbox_realistic")
    ident = Testbed(base).identification
    path = ControlPath(fir=ident.path.fir)
    rows = []
    for label, name, overrides in CHOICES:
        tb = Testbed(load_scene("gearbox_realistic", overrides, name), ident)
        ctrl = tb.controller()
        r, d = _signals(tb, args.ticks, ident.control_hz)
        rows.append((label, ctrl, r, d))

    def once(ctrl, r, d):
        ctrl.reset()
        t0 = time.perf_counter()
        run_signal(ctrl, r, d, path=path, record_every=r.shape[0])
        dt = time.perf_counter() - t0
        if ctrl.diverged:
            raise SystemExit(f"{ctrl.name} diverged in the benchmark ({ctrl.divergence}); the rate would mean nothing")
        return dt / r.shape[0]

    for _, ctrl, r, d in rows:
        once(ctrl, r[:200], d[:200])  # compile / load
    best = [np.inf] * len(rows)
    worst = [0.0] * len(rows)
    for _ in range(args.rounds):
        for i, (_, ctrl, r, d) in enumerate(rows):
            t = once(ctrl, r, d)
            best[i], worst[i] = min(best[i], t), max(worst[i], t)
    print(f"gearbox_realistic controllers, {args.ticks} ticks a call, {args.rounds} interleaved rounds")
    print(f"{'controller':<26}{'refs':>5}{'us/tick':>10}{'spread':>8}{'x fxlms':>9}")
    for (label, _, r, _), b, w in zip(rows, best, worst, strict=True):
        print(f"{label:<26}{r.shape[1]:>5}{1e6 * b:>10.2f}{100 * (w / b - 1):>7.0f}%{b / best[0]:>9.2f}")


if __name__ == "__main__":
    main()
