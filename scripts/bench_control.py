"""Throughput of every controller: block (compiled loop) and streaming (per-sample calls) forms.

SISO with 2 taps and multichannel (4 references x 4 actuators x 4 sensors), against two baselines measured
in the same run: a plain numpy per-sample LMS, and padasip's ``FilterLMS(n=2).run(d, x)`` (the reference
Python adaptive-filter library, ``pip install -e '.[bench]'``) on the same 2-tap problem as the row
``lms SISO block, identity path``: the error e = d + w·x with no control path.  Every row is measured in
``--rounds`` interleaved rounds (a noisy machine slows all rows alike, not one of them); the table gives the
best round, the spread (worst round over best, %) and the ratios of the best rates to each baseline's.
Run by hand:  python scripts/bench_control.py [--seconds 0.5] [--rounds 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mslms.control import ControlPath, make_controller, run_signal
from mslms.signals.plants import first_order_lag_delay


def numpy_lms(r, d, taps, mu):
    """The first baseline: textbook per-sample numpy LMS (identity path)."""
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


def _padasip():
    try:
        import padasip
    except ImportError:
        raise SystemExit(
            "bench_control.py needs padasip for its baseline row: pip install -e '.[bench]' (or pip install padasip)"
        ) from None
    return padasip


def tap_matrix(r, taps):
    """padasip's input matrix: row k holds r_k, r_{k-1}, ... (zeros before the start), the LMS regressor."""
    x = np.zeros((r.size, taps))
    for j in range(taps):
        x[j:, j] = r[: r.size - j]
    return x


def padasip_lms(d, x, mu):
    """The second baseline: padasip's LMS over the block.  padasip writes e = d - w·x and w += mu e x; with
    its weights the negated library's (e = d + w·x, w -= mu e x) it is the same filter, the same errors."""
    f = _padasip().filters.FilterLMS(n=x.shape[1], mu=mu, w="zeros")
    _, e, _ = f.run(d, x)
    return e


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
    if ctrl.diverged:  # a stopped controller skips its arithmetic: the rate would be meaningless
        raise SystemExit(f"{ctrl.name} diverged in the block benchmark ({ctrl.divergence}); fix its step size")


def _stream(ctrl, r, d, n):
    """Per-sample fused calls, as a closed loop makes them (the error fed open loop: the cost is the call)."""
    ctrl.reset()
    y = np.zeros(ctrl.n_act)
    for k in range(n):
        ctrl.update(d[k], r[k], out=y)
    if ctrl.diverged:
        raise SystemExit(f"{ctrl.name} diverged in the streaming benchmark ({ctrl.divergence})")


def _round(fn, args, seconds):
    """Samples/s of ``fn(*args)`` (``n`` samples a call) over at least ``seconds``."""
    reps, t0 = 0, time.perf_counter()
    while True:
        fn(*args)
        reps += 1
        dt = time.perf_counter() - t0
        if dt > seconds:
            return reps / dt


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=0.5, help="time per row, all rounds together")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds per row (best and spread)")
    args = ap.parse_args()
    names = ["lms", "nlms", "fxlms", "sm-lms1", "sm-lms2", "mpsmc", "mpsm-lms"]
    n_block, n_stream, n_pad = 200_000, 20_000, 20_000
    mu = 0.01
    r1, d1 = _signals(n_block, 1, 1)
    x_pad = tap_matrix(r1[:n_pad, 0], 2)
    # rows: (name, size, form, n samples a call, fn, args)
    np_args = (r1[:n_stream, 0], d1[:n_stream, 0], 2, mu)
    rows = [
        ("numpy per-sample LMS (baseline)", "SISO", "stream", n_stream, numpy_lms, np_args),
        ("padasip FilterLMS.run (baseline)", "SISO", "block", n_pad, padasip_lms, (d1[:n_pad, 0], x_pad, mu)),
    ]
    lms_id = make_controller("lms", 1, 1, 1, mu=mu)
    rows.append(("lms, identity path (= padasip's)", "SISO", "block", n_block, _block, (lms_id, r1, d1, None)))
    for mimo in (False, True):
        R = M = L = 4 if mimo else 1
        r, d = _signals(n_block, R, L)
        path = _path(M, L)
        tag = "4x4x4" if mimo else "SISO"
        for name in names:
            if mimo and name == "lms":
                continue  # plain LMS pairs actuator m with sensor m: not a 4x4 coupled path
            ctrl = make_controller(name, R, M, L, **_kwargs(name, path, mimo))
            nb = n_block if not mimo else n_block // 10
            rows.append((name, tag, "block", nb, _block, (ctrl, r[:nb], d[:nb], path)))
            rows.append((name, tag, "stream", n_stream, _stream, (ctrl, r, d, n_stream)))

    # the same filter as padasip's, the same errors (a wrong baseline would make a meaningless ratio)
    lms_id.reset()
    e_lib = run_signal(lms_id, r1[:n_pad], d1[:n_pad]).e[:, 0]
    e_pad = padasip_lms(d1[:n_pad, 0], x_pad, mu)
    gap = float(np.max(np.abs(e_lib - e_pad)) / np.max(np.abs(e_pad)))
    if not gap < 1e-9:
        raise SystemExit(f"padasip's LMS and the library's differ on the same data (max |de|/max|e| = {gap:.2e})")

    for *_, fn, fargs in rows:
        fn(*fargs)  # compile / warm up
    best = [0.0] * len(rows)
    worst = [np.inf] * len(rows)
    per_round = args.seconds / args.rounds
    for _ in range(args.rounds):
        for i, (*_, n, fn, fargs) in enumerate(rows):
            rate = n * _round(fn, fargs, per_round)
            best[i], worst[i] = max(best[i], rate), min(worst[i], rate)
    base_np, base_pad = best[0], best[1]
    print(f"{args.rounds} interleaved rounds of {per_round:.2f} s a row; padasip's errors = the library's to {gap:.1e}")
    head = f"{'controller':<34}{'size':<7}{'form':<8}{'samples/s':>14}{'ns/sample':>11}{'spread':>8}"
    print(f"{head}{'x numpy':>9}{'x padasip':>11}")
    for (name, tag, form, *_), b, w in zip(rows, best, worst, strict=True):
        spread = f"{100.0 * (b / w - 1.0):.0f}%"
        line = f"{name:<34}{tag:<7}{form:<8}{b:>14,.0f}{1e9 / b:>11.1f}{spread:>8}"
        print(f"{line}{b / base_np:>9.1f}{b / base_pad:>11.1f}")


if __name__ == "__main__":
    main()
