"""Throughput of every controller: block (compiled loop) and streaming (per-sample calls) forms.

SISO with 2 taps and multichannel (4 references x 4 actuators x 4 sensors), against a plain numpy
per-sample LMS measured in the same run (the baseline; ratio = samples/s over the baseline's).
Run by hand:  python scripts/bench_control.py [--seconds 0.5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mslms.control import ControlPath, make_controller, run_signal
from mslms.signals.plants import first_order_lag_delay


def numpy_lms(r, d, taps, mu):
    """The baseline: textbook per-sample numpy LMS (identity path)."""
    w = np.zeros(taps)
    x = np.zeros(taps)
    e_out = np.empty(r.size)
    for k in range(r.size):
        x[1:] = x[:-1]
        x[0] = r[k]
        e = d[k] + w @ x
        w -= mu * e * x
        e_out[k] = e
    return e_out


def _signals(n, R, L, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 20000.0
    r = np.stack([np.sin(2 * np.pi * (500 + 150 * i) * t) for i in range(R)], axis=1)
    d = r @ rng.standard_normal((R, L)) * 0.5 + 0.01 * rng.standard_normal((n, L))
    return r, d


def _path(M, L):
    b, a = first_order_lag_delay(5000.0, 1, 20000.0)
    siso = ControlPath.from_tf(b, a, n_taps=16).fir[0, 0]
    rng = np.random.default_rng(1)
    mix = np.eye(L, M) + 0.3 * rng.standard_normal((L, M)) if (M, L) != (1, 1) else np.ones((1, 1))
    return ControlPath.from_fir(mix[:, :, None] * siso[None, None, :])


def _kwargs(name, path, mimo):
    """SISO: the paper's setting (plain references where the algorithm allows); 4x4x4: filtered-x."""
    mu = 0.002 if mimo else 0.01
    kw = {
        "lms": dict(mu=mu),
        "nlms": dict(mu=0.05 if mimo else 0.5, filtered=mimo),
        "fxlms": dict(mu=mu),
        "sm-lms1": dict(mu=mu, filtered=mimo),
        "sm-lms2": dict(mu=mu, filtered=mimo),
        "mpsmc": dict(horizon=10),
        "mpsm-lms": dict(mu=mu, horizon=10, filtered=mimo),
    }[name]
    if name != "lms":
        kw["path"] = path
    return kw


def _block(ctrl, r, d, path):
    ctrl.reset()
    run_signal(ctrl, r, d, path=path, record_every=r.shape[0])


def _stream(ctrl, r, d, n):
    """Per-sample fused calls, as a closed loop makes them (the error fed open loop: the cost is the call)."""
    ctrl.reset()
    y = np.zeros(ctrl.n_act)
    for k in range(n):
        ctrl.update(d[k], r[k], out=y)


def _rate(fn, n, seconds, *args):
    fn(*args)  # compile / warm up
    reps, t0 = 0, time.perf_counter()
    while True:
        fn(*args)
        reps += 1
        dt = time.perf_counter() - t0
        if dt > seconds:
            return reps * n / dt


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=0.5, help="minimum time per measurement")
    args = ap.parse_args()
    names = ["lms", "nlms", "fxlms", "sm-lms1", "sm-lms2", "mpsmc", "mpsm-lms"]
    n_block, n_stream = 200_000, 20_000
    r1, d1 = _signals(n_block, 1, 1)
    base = _rate(numpy_lms, n_stream, args.seconds, r1[:n_stream, 0], d1[:n_stream, 0], 2, 0.01)
    rows = [("numpy per-sample LMS (baseline)", "SISO", "stream", base)]
    for mimo in (False, True):
        R = M = L = 4 if mimo else 1
        r, d = _signals(n_block, R, L)
        path = _path(M, L)
        for name in names:
            if mimo and name == "lms":
                continue  # plain LMS pairs actuator m with sensor m: not a 4x4 coupled path
            ctrl = make_controller(name, R, M, L, **_kwargs(name, path, mimo))
            nb = n_block if not mimo else n_block // 10

            tag = "4x4x4" if mimo else "SISO"
            rows.append((name, tag, "block", _rate(_block, nb, args.seconds, ctrl, r[:nb], d[:nb], path)))
            if ctrl.diverged:  # a stopped controller skips its arithmetic: the rate would be meaningless
                raise SystemExit(f"{name} {tag} diverged in the benchmark ({ctrl.divergence}); fix its step size")
            rows.append((name, tag, "stream", _rate(_stream, n_stream, args.seconds, ctrl, r, d, n_stream)))
            if ctrl.diverged:
                raise SystemExit(f"{name} {tag} diverged in the streaming benchmark ({ctrl.divergence})")
    print(f"{'controller':<34}{'size':<7}{'form':<8}{'samples/s':>14}{'us/sample':>11}{'x baseline':>12}")
    for name, tag, form, rate in rows:
        print(f"{name:<34}{tag:<7}{form:<8}{rate:>14,.0f}{1e6 / rate:>11.3f}{rate / base:>12.1f}")


if __name__ == "__main__":
    main()
