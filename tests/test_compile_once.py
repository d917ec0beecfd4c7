"""Every compiled kernel compiles for one signature: what :func:`mslms.testbed.warm.compile_kernels` compiles is
all that the package's entry points ever need, whatever the controller, its modes, MIMO sizes or a chunked
run.  A second signature of a large kernel costs its whole compile again (minutes on a fresh clone), and would
be compiled by parallel test workers side by side.

Run in a fresh interpreter, so that no other test's calls count.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

_PROBE = r"""
import json
import numpy as np
from numba.core.dispatcher import Dispatcher

from mslms.control import ControlPath, kernels, make_controller, paths, run_signal
from mslms.control.simulate import PathSimulator
from mslms.testbed import loop_kernel
from mslms.testbed.scene import load_scene
from mslms.testbed.testbed import Testbed
from mslms.testbed.warm import compile_kernels

compile_kernels()
rng = np.random.default_rng(0)
# signal level: every controller that runs without a plant model of its own, MIMO, chunked, streaming
path = ControlPath.from_fir(rng.normal(size=(2, 2, 3)) * 0.1)
n = 64
r, d = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
for name, kw in [("lms", {}), ("nlms", {}), ("fxlms", {"path": path}), ("sm-lms1", {}), ("sm-lms2", {"path": path})]:
    c = make_controller(name, n_refs=2, n_act=2, n_err=2, taps=3, mu=1e-3, **kw)
    sim = PathSimulator(path)
    run_signal(c, r[:20], d[:20], path=sim, record_every=3)
    run_signal(c, r[20:], d[20:], path=sim, record_every=3)
    c.output(r[0]); c.adapt(d[0]); c.update(d[1], r[1])
# the closed loop with online identification, the refit and sensor screening on
scene = load_scene("gearbox_plant_change", [("sim.settle_s", 0.01), ("sim.off_s", 0.16), ("sim.on_s", 0.16),
                   ("identification.duration_s", 0.05), ("identification.fir_taps", 16)])
try:
    Testbed(scene).run(progress=False)
except Exception as exc:  # a tuning unfit for so short a run is not what this checks
    print("run:", exc)
short = [("sim.settle_s", 0.01), ("sim.off_s", 0.07), ("sim.on_s", 0.07), ("identification.duration_s", 0.2)]
Testbed(load_scene("gearbox_mesh", short).with_controller("mpsm-lms")).run(progress=False)
import importlib, pkgutil
mods = [importlib.import_module(f"{kernels.__name__}.{m.name}") for m in pkgutil.iter_modules(kernels.__path__)]
out = {}
for mod in (*mods, paths, loop_kernel):
    for name, obj in vars(mod).items():
        if isinstance(obj, Dispatcher) and obj.signatures:
            out[f"{mod.__name__}.{name}"] = [str(s) for s in obj.signatures]
print("SIGNATURES " + json.dumps(out))
"""


@pytest.mark.slow
def test_every_kernel_compiles_for_one_signature():
    proc = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=1800)
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(x for x in proc.stdout.splitlines() if x.startswith("SIGNATURES "))
    sigs = json.loads(line.removeprefix("SIGNATURES "))
    # every module of the kernel package is walked (a body compiled into a caller loaded from the cache is not
    # compiled again, so only what Python calls shows up)
    assert "mslms.control.kernels.blocks.run_block" in sigs and "mslms.control.kernels.layout.section_shapes" in sigs
    assert "mslms.testbed.loop_kernel.run_ticks" in sigs
    many = {k: v for k, v in sigs.items() if len(v) > 1}
    assert not many, f"kernels compiled for more than one signature: {many}"
