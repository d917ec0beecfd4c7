"""Compile every compiled kernel of the package once, in the one signature each is called with.

numba compiles a function the first time it is called and keeps the machine code in its cache (``cache=True``:
``__pycache__`` beside the source, or ``NUMBA_CACHE_DIR``), keyed on the source file.  A fresh clone therefore
compiles everything once.  :func:`compile_kernels` does that in one process, up front: before the workers of a
parallel test session or of a Dask study start, so that they load the cache instead of compiling the same
functions side by side (and writing the same cache entries at once, which numba does not guard against).

Every kernel takes C-contiguous float64 / int64 arrays and int64 scalars, and the controller modes are
run-time values in the controller's integer buffer, so one closed loop and one signal-level block compile
every kernel in every mode; ``tests/test_compile_once.py`` checks that nothing compiles a second signature.
"""

from __future__ import annotations

import contextlib
import io
import subprocess
import sys
import time

import numpy as np

#: the warm-up scene: the shipped bench, a few samples long, a tiny identification
WARM_UP_SCENE = [
    ("sim.settle_s", 0.001),
    ("sim.off_s", 0.08),  # two shaft revolutions of the bench: the shortest windows a run measures
    ("sim.on_s", 0.08),
    ("identification.duration_s", 0.02),
    ("identification.fir_taps", 4),
]


def compile_signal_kernels() -> None:
    """The signal-level kernels (block and streaming forms, the path simulator, the noise generator and the
    predictor): a few samples of a filtered-x controller, which compiles the specialised loops too."""
    from ..control import ControlPath, kernels, make_controller, run_signal
    from ..control.simulate import PathSimulator

    path = ControlPath.from_tf([0.0, 0.5], [1.0, -0.2])
    ctrl = make_controller("fxlms", n_refs=1, n_act=1, n_err=1, taps=2, mu=0.01, path=path)
    t = np.arange(16) / 16.0
    r, d = np.sin(2 * np.pi * t)[:, None], np.cos(2 * np.pi * t)[:, None]
    run_signal(ctrl, r, d, path=path)
    # the general loop alone: the reference the specialised loops are held to
    sim = PathSimulator(path)
    y, e, w = np.zeros((16, 1)), np.zeros((16, 1)), np.zeros((16, ctrl.taps))
    kernels.run_block_general(ctrl.kernel.ib, ctrl.kernel.fb, r, d, sim.path.fir, sim.history, y, e, w, 1, 0)
    ctrl.reset()
    ctrl.output(np.zeros(1))
    ctrl.adapt(np.zeros(1))
    ctrl.warm_up()  # the fused tick
    kernels.auxiliary_noise(1, 0, 0)


def compile_loop_kernels() -> None:
    """The closed loop's kernel: a tiny run of the bench with FxLMS (the loop and the controller kernels it
    calls; every controller and mode runs the same compiled code)."""
    from .scene import load_scene
    from .testbed import Testbed

    with contextlib.redirect_stderr(io.StringIO()):
        Testbed(load_scene("bench_strut", WARM_UP_SCENE).with_controller("fxlms")).run(progress=False)


def compile_kernels() -> float:
    """Compile (or load from numba's cache) every kernel: :func:`compile_signal_kernels` and
    :func:`compile_loop_kernels`; seconds taken."""
    t0 = time.perf_counter()
    compile_signal_kernels()
    compile_loop_kernels()
    return time.perf_counter() - t0


def compile_kernels_in_two_processes(timeout_s: float = 1800.0) -> float:
    """:func:`compile_kernels` split over two child processes that run side by side: the signal-level kernels
    in one, the closed loop's in the other; seconds taken.

    Both compile the shared per-sample bodies (``_output``, ``_adapt``) on a cold cache, for the same
    signature, so either one's cache entry is right; on a warm cache both only load.  The wall time is that of
    the longer half (on this project's 2-core machine about 60 s against about 95 s in one process).
    """
    t0 = time.perf_counter()
    procs = [
        subprocess.Popen([sys.executable, "-m", __name__, "--part", part], stdout=subprocess.DEVNULL)
        for part in ("signal", "loop")
    ]
    for p in procs:
        if p.wait(timeout=timeout_s) != 0:
            raise RuntimeError(f"compiling the kernels failed: {' '.join(map(str, p.args))} exited {p.returncode}")
    return time.perf_counter() - t0


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m mslms.testbed.warm", description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=("all", "signal", "loop"), default="all")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    if args.part in ("all", "signal"):
        compile_signal_kernels()
    if args.part in ("all", "loop"):
        compile_loop_kernels()
    print(f"kernels ({args.part}) compiled or loaded in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
