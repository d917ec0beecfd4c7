"""The compiled closed loop (mslms/testbed/loop_kernel.py) against the Python reference loop, bit for bit.

Every registered controller, on the 4x4 gearbox and the SISO bench, with every loop feature switched on:
computation delay (0 and 2 ticks), sensor noise, the anti-alias filter, decimated monitor channels, weight
snapshots, a probe instead of a controller, and runs split into uneven chunks.  And the chunked
``Testbed.run`` against one uninterrupted Python-loop run of the same scene (the oracle for chunked input
generation and the weight snapshots).
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from mslms.control import controller_names
from mslms.testbed.loop import ClosedLoop
from mslms.testbed.scene import SceneError, load_scene
from mslms.testbed.testbed import Testbed

REPO = Path(__file__).resolve().parents[1]
SHORT = [("sim.off_s", 0.08), ("sim.on_s", 0.1), ("sim.settle_s", 0.05), ("identification.duration_s", 0.3)]
FEATURES = [("sensing.noise_rms", 0.05), ("sensing.antialias_hz", 3000.0)]
FIELDS = ("error", "drive", "computed", "monitor", "weights", "weight_index")


@pytest.fixture(scope="module")
def gearbox():
    scene = load_scene(REPO / "scenes" / "gearbox_mesh.toml", [*SHORT, *FEATURES, ("sensing.delay_samples", 2)])
    tb = Testbed(scene)
    tb.identification  # noqa: B018  (one identification for every controller)
    return tb


@pytest.fixture(scope="module")
def bench():
    scene = load_scene(REPO / "scenes" / "bench_strut.toml", [*SHORT, *FEATURES, ("sensing.delay_samples", 0)])
    tb = Testbed(scene)
    tb.identification  # noqa: B018
    return tb


def _runs(tb: Testbed, name: str, engine: str, cuts=(0, 233, 234, 700)):
    """One plant, loop and controller per engine; the ticks split at ``cuts``; weights every 25 ticks."""
    tbc = tb.with_controller(name)
    plant = tbc.plant()
    s = tbc.scene
    loop = ClosedLoop(
        plant,
        s.sim.control_divider,
        delay=s.sensing.delay_samples,
        noise_rms=s.sensing.noise_rms,
        antialias_hz=s.sensing.antialias_hz,
        seed=s.sim.seed,
        engine=engine,
    )
    div = s.sim.control_divider
    block = tbc.excitation(1.0 / plant.dt).next(cuts[-1] * div)
    exc = tbc.excitation_input(plant, block.force_n)
    ref = tbc.references(block.shaft_angle_rad)
    ctrl = tbc.controller(plant.drive_limits)
    if ctrl is not None:
        ctrl.arm_watchdog(1.0)
    out = []
    for a, b in itertools.pairwise(cuts):
        out.append(
            loop.run(
                b - a,
                excitation=exc[a * div : b * div],
                reference=ref[a:b] if ctrl is not None else None,
                controller=ctrl,
                record_divider=3,
                weights_every=25,
                weights_origin=10,
            )
        )
    return out, ctrl


def _assert_same(a, b):
    for ra, rb in zip(a, b, strict=True):
        for f in FIELDS:
            assert np.array_equal(getattr(ra, f), getattr(rb, f)), f


@pytest.mark.parametrize("name", ["off", *controller_names()])
def test_compiled_equals_python_on_the_gearbox(gearbox, name):
    py, c_py = _runs(gearbox, name, "python")
    co, c_co = _runs(gearbox, name, "compiled")
    _assert_same(py, co)
    if c_py is not None:
        assert np.array_equal(c_py.weights, c_co.weights)
        assert (c_py.divergence is None) == (c_co.divergence is None)
        assert any(r.weights.shape[0] for r in co)  # the snapshots really were taken
    assert np.any(co[-1].error) and np.all(np.isfinite(co[-1].error))


@pytest.mark.parametrize("name", ["fxlms", "mpsm-lms", "sm-lms2"])
def test_compiled_equals_python_on_the_bench_without_delay(bench, name):
    _assert_same(_runs(bench, name, "python")[0], _runs(bench, name, "compiled")[0])


def test_probe_and_zero_drive_compiled_equal_python(bench):
    recs = {}
    for engine in ("python", "compiled"):
        tb = bench
        plant = tb.plant()
        loop = ClosedLoop(plant, 2, delay=1, noise_rms=0.1, seed=3, engine=engine)
        probe = np.random.default_rng(1).standard_normal((300, 1))
        recs[engine] = [loop.run(300, probe=probe, record_divider=2), loop.run(101)]
    _assert_same(recs["python"], recs["compiled"])
    assert not np.any(recs["compiled"][1].drive[2:])  # the zero drive after the probe's last pending row


def test_decentralized_structure_runs_under_the_compiled_engine(gearbox):
    """A controller without a compiled tick (one SISO controller per strut) runs in the Python loop."""
    tb = Testbed(
        load_scene(
            REPO / "scenes" / "gearbox_mesh.toml",
            [*SHORT, *FEATURES, ("sensing.delay_samples", 2), ("controller.structure", "decentralized")],
        )
    )
    tb._ident = gearbox._ident
    py, _ = _runs(tb, "fxlms", "python")
    co, _ = _runs(tb, "fxlms", "compiled")
    _assert_same(py, co)


@pytest.mark.parametrize("name", ["fxlms", "mpsm-lms", "sm-lms2"])
def test_compiled_equals_python_with_the_phasor_filtered_reference(gearbox, name):
    tb = Testbed(
        load_scene(
            REPO / "scenes" / "gearbox_mesh.toml",
            [*SHORT, *FEATURES, ("sensing.delay_samples", 2), ("controller.reference_filter", "phasor")],
        )
    )
    tb._ident = gearbox._ident
    py, _ = _runs(tb, name, "python")
    co, c_co = _runs(tb, name, "compiled")
    _assert_same(py, co)
    assert c_co.phasor_pairs == 3 and np.any(c_co.filtered_reference())


@pytest.mark.parametrize("variant", ["mpsm-lms", "fxlms-all"])
def test_compiled_equals_python_for_synchronised_lines_and_every_line_referenced(variant):
    """gearbox_runup's MPSM-LMS (lines synchronised to the tachometer, the Kalman gain scheduled over the
    run-up) and its fxlms-all variant (every line a reference), with the speed ramping inside the run."""
    over = [*SHORT, *FEATURES, ("excitation.ramp_start_s", 0.05), ("excitation.ramp_duration_s", 0.1)]
    tb = Testbed(load_scene(REPO / "scenes" / "gearbox_runup.toml", over))
    py, _ = _runs(tb, variant, "python")
    co, c_co = _runs(tb, variant, "compiled")
    _assert_same(py, co)
    assert not c_co.diverged
    if variant == "mpsm-lms":
        assert c_co.params.line_sync == "tach" and c_co.design.schedule.shape[0] == 9
    else:
        assert c_co.n_refs == 30  # 15 lines of the run-up scene as sine/cosine pairs


def _one_shot_reference(tb: Testbed):
    """What Testbed.run records, computed the plain way: inputs generated at once, one Python-loop call for
    the off window, one per weight snapshot for the on window (the weights read after each)."""
    s = tb.scene.sim
    plant = tb.plant()
    loop = ClosedLoop(
        plant,
        s.control_divider,
        delay=tb.scene.sensing.delay_samples,
        noise_rms=tb.scene.sensing.noise_rms,
        antialias_hz=tb.scene.sensing.antialias_hz,
        seed=s.seed,
        engine="python",
    )
    hz = 1.0 / plant.dt / s.control_divider
    n_off, n_on = round(s.off_s * hz), round(s.on_s * hz)
    div = s.control_divider
    block = tb.excitation(1.0 / plant.dt).next((n_off + n_on) * div)
    exc = tb.excitation_input(plant, block.force_n)
    ref = tb.references(block.shaft_angle_rad)
    ctrl = tb.controller(plant.drive_limits)
    ctrl.warm_up()
    off = loop.run(n_off, excitation=exc[: n_off * div], record_divider=s.record_divider)
    ctrl.arm_watchdog(max(float(np.mean(off.error[n_off // 2 :] ** 2)), 1e-300))
    every = max(1, round(hz / 200))
    errors, weights = [off.error], []
    done = 0
    while done < n_on:
        m = min(every, n_on - done)
        a = n_off + done
        seg = loop.run(m, excitation=exc[a * div : (a + m) * div], reference=ref[a : a + m], controller=ctrl)
        errors.append(seg.error)
        weights.append(ctrl.weights)
        done += m
    return np.concatenate(errors), np.array(weights), ref


@pytest.mark.parametrize("on_s", [0.1, 0.8])  # 0.8 s: over one 4096-tick chunk, not a multiple of the snapshots
def test_chunked_testbed_run_equals_one_uninterrupted_reference_run(bench, on_s):
    tb = Testbed(load_scene(REPO / "scenes" / "bench_strut.toml", [*SHORT, *FEATURES, ("sim.on_s", on_s)]))
    tb._ident = bench._ident
    r = tb.run()
    error, weights, ref = _one_shot_reference(tb)
    assert np.array_equal(r.error, error)
    assert np.array_equal(r.weights, weights)
    assert np.array_equal(r.reference, ref)
    assert r.weight_index[-1] == r.n_samples - 1


def test_unknown_engine_is_a_scene_error():
    with pytest.raises(SceneError, match=r"sim\.engine = 'numba'.*'compiled' or 'python'"):
        load_scene(REPO / "scenes" / "bench_strut.toml", [("sim.engine", "numba")])


@pytest.mark.parametrize("name", ["off", "fxlms", "mpsm-lms"])
@pytest.mark.parametrize("divider", [2, 3])
def test_compiled_equals_python_without_antialias_filter(name, divider):
    """Without the filter the compiled loop steps a sensor-less copy of the model on every sub-step but a
    tick's last (nobody reads those sensors): the sampled records are the same bits."""
    over = [*SHORT, ("sensing.noise_rms", 0.05), ("sim.control_divider", divider)]
    tb = Testbed(load_scene(REPO / "scenes" / "gearbox_mesh.toml", over))
    loop = tb.loop(tb.plant())
    assert loop._quiet_model is not None  # the path under test is taken
    _assert_same(_runs(tb, name, "python")[0], _runs(tb, name, "compiled")[0])


def test_the_compiled_code_is_recompiled_when_any_kernel_module_changes():
    """numba caches a compiled function by its own file: every module that compiles code of the kernel package
    in carries the package's digest, which must be the current one."""
    from mslms.control.kernels import digest

    carriers = {p.name for p in digest.carriers()}
    # every module of the package with compiled code, and the closed loop
    assert {"tick.py", "blocks.py", "siso.py", "online_id.py", "refit.py", "layout.py", "loop_kernel.py"} <= carriers
    assert not digest.stale(), (
        f"stale kernels digest in {[str(p) for p in digest.stale()]}: run python -m mslms.control.kernels.digest "
        "--write (else numba loads stale compiled code from its cache)"
    )


def test_the_digest_changes_with_any_module(tmp_path, monkeypatch):
    """An edit to one module changes the package's digest (not only the module's own), and writing it updates
    every carrier; the digest does not depend on the digest lines themselves."""
    import shutil

    from mslms.control.kernels import digest

    pkg = tmp_path / "kernels"
    shutil.copytree(digest.PACKAGE, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    consumer = tmp_path / "loop_kernel.py"
    shutil.copy(digest.CONSUMERS[0], consumer)
    elsewhere = []
    for src in digest.COMPILED_ELSEWHERE:  # the piezo modules, copied too: the real files are never written
        elsewhere.append(tmp_path / src.name)
        shutil.copy(src, elsewhere[-1])
    monkeypatch.setattr(digest, "PACKAGE", pkg)
    monkeypatch.setattr(digest, "CONSUMERS", (consumer,))
    monkeypatch.setattr(digest, "COMPILED_ELSEWHERE", tuple(elsewhere))
    before = digest.package_digest()
    assert not digest.stale()
    (pkg / "smc.py").write_text((pkg / "smc.py").read_text() + "\n# an edit\n")
    assert digest.package_digest() != before
    assert {p.name for p in digest.stale()} == {p.name for p in digest.carriers()}
    written = digest.write()
    assert consumer in written and not digest.stale()
    assert digest.package_digest() != before
