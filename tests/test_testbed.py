"""The MuJoCo testbed end to end, checked against oracles (docs/models.md, docs/testbed.md).

- named access: unknown names and components are errors that list what is valid;
- the loop: dynamic part zero at rest, exact delay semantics, seeded determinism (bit equality), chunked
  runs equal one-shot runs;
- identification: the least-squares FIR is exact on noise-free synthetic data; on the bench the identified
  path matches the one derived from the MuJoCo linearisation; the linearisation predicts the simulation;
- closed loop: FxLMS on the referenced tones of the bench takes >= 30 dB off; a step size far over the
  bound is reported as a divergence, the drive goes to zero, nothing is NaN;
- results: save/load round trip, atomic writes, the documented summary keys;
- plant mismatch: the controller is designed on the nominal plant;
- passive transmissibility of the bench equals the closed form with the model's own k, c, m.

Mostly the bench scene (one strut, fast), with shortened runs.
"""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mslms.plant import MujocoPlant, PlantError
from mslms.testbed.evaluate import summarize
from mslms.testbed.identify import fit_fir, linearization_check
from mslms.testbed.loop import ClosedLoop
from mslms.testbed.results import SimResult
from mslms.testbed.scene import SceneError, load_scene
from mslms.testbed.testbed import Testbed, identify_scene, simulate
from mslms.testbed.transmissibility import measure

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "scenes" / "bench_strut.toml"
GEARBOX = REPO / "scenes" / "gearbox_mesh.toml"
BENCH_MODEL = REPO / "models" / "bench_strut.xml"

SHORT = [("sim.off_s", 0.1), ("sim.on_s", 0.2), ("sim.settle_s", 0.1), ("identification.duration_s", 0.3)]


def bench(*extra):
    return load_scene(BENCH, [*SHORT, *extra])


def _finite(*arrays) -> bool:
    return all(np.all(np.isfinite(a)) for a in arrays)


@pytest.fixture(scope="module")
def bench_run():
    """One short FxLMS run of the bench (shared by several read-only checks)."""
    return simulate(bench())


# ---- named access --------------------------------------------------------------------------------------
def _plant(**kw):
    args = dict(
        actuators=["piezo"],
        error_sensors=["foot_force:z"],
        monitor_sensors=["mass_acc:z"],
        excitation_channels=["mesh_force"],
        excitation_gains=[1.0],
    )
    args.update(kw)
    return MujocoPlant(BENCH_MODEL, **args)


@pytest.mark.parametrize(
    "kw, key",
    [(dict(actuators=["piezo", "nope"]), "actuators"), (dict(excitation_channels=["nope"]), "excitation_channels")],
)
def test_unknown_actuator_lists_valid_names(kw, key):
    with pytest.raises(PlantError) as info:
        _plant(**kw)
    msg = str(info.value)
    assert key in msg and "nope" in msg and "piezo" in msg and "mesh_force" in msg


@pytest.mark.parametrize(
    "kw, key", [(dict(error_sensors=["nope:z"]), "error_sensors"), (dict(monitor_sensors=["nope"]), "monitor_sensors")]
)
def test_unknown_sensor_lists_valid_names(kw, key):
    with pytest.raises(PlantError) as info:
        _plant(**kw)
    msg = str(info.value)
    assert key in msg and "nope" in msg
    for s in ("foot_force", "foot_acc", "mass_acc"):
        assert s in msg


def test_bad_component():
    with pytest.raises(PlantError) as info:
        _plant(error_sensors=["foot_force:w"])
    msg = str(info.value)
    assert "foot_force:w" in msg and "x" in msg and "y" in msg and "z" in msg
    with pytest.raises(PlantError) as info:  # a 3-axis sensor needs its component named
        _plant(error_sensors=["foot_force"])
    assert "foot_force" in str(info.value) and "3" in str(info.value)


def test_missing_model_file(tmp_path):
    with pytest.raises(PlantError) as info:
        MujocoPlant(tmp_path / "nope.xml", ["piezo"], ["foot_force:z"])
    assert "nope.xml" in str(info.value)


def test_scene_with_bad_name_fails_before_running():
    with pytest.raises(PlantError) as info:
        simulate(bench(("plant.error_sensors", ["foot_forc:z"])))
    assert "foot_forc" in str(info.value) and "foot_force" in str(info.value)


# ---- the loop ------------------------------------------------------------------------------------------
def test_dynamic_part_is_zero_at_rest():
    p = Testbed(bench()).plant(settle=False)
    p.settle(1.0)  # the 100 Hz, 5 % mode: e^-31 of the gravity transient
    assert np.array_equal(p.error(), np.zeros(1)) and np.array_equal(p.monitor(), np.zeros(2))
    # raw readings are not zero: the accelerometer reads +g and the load cell the static weight
    raw_acc = p.data.sensordata[p.sensor_indices(["mass_acc:z"])[0]]
    raw_force = p.data.sensordata[p.sensor_indices(["foot_force:z"])[0]]
    m = p.model
    weight = 9.81 * (m.body_mass[m.body("mass").id] + m.body_mass[m.body("bench_base").id])
    assert raw_acc == pytest.approx(9.81, rel=1e-3)
    assert raw_force == pytest.approx(weight, rel=1e-3)
    # and they stay at zero with no drive and no excitation (1e-9 of the static load)
    rec = ClosedLoop(p, 2, delay=1).run(500)
    assert np.max(np.abs(rec.error)) < 1e-9 * weight
    assert np.max(np.abs(rec.monitor[:, 0])) < 1e-9 * 9.81
    assert not np.any(rec.drive)


@pytest.mark.parametrize("delay", [0, 1, 2])
def test_delay_semantics(delay):
    """A unit drive computed on tick j is applied during tick j + 1 + D and first seen in the error sampled
    at the end of that tick (the load cell sees the piezo force at once), never earlier."""
    p = Testbed(bench()).plant(settle=False)
    p.settle(0.1)
    state = p.get_state()
    n, j = 24, 5
    loop = ClosedLoop(p, 2, delay=delay)
    base = loop.run(n, probe=np.zeros((n, 1)))
    p.set_state(state)
    loop.reset()
    probe = np.zeros((n, 1))
    probe[j] = 1.0
    rec = loop.run(n, probe=probe)
    diff = rec.error[:, 0] - base.error[:, 0]
    first = j + 1 + delay
    assert np.array_equal(diff[:first], np.zeros(first))  # causal: bit-identical before
    # the response at tick `first`: the blocked force 50 N/V through the 5 kHz amplifier over one 100 us
    # tick (1 - e^-pi = 0.96) less what the strut compliance takes; positive = more compression
    gain = float(p.model.actuator_gainprm[p.actuator_ids(["piezo"])[0], 0])
    assert 0.5 * gain < diff[first] < gain
    assert np.array_equal(rec.computed[:, 0], probe[:, 0])
    expect_drive = np.zeros(n)
    expect_drive[first] = 1.0
    assert np.array_equal(rec.drive[:, 0], expect_drive)


@pytest.mark.slow
def test_seeded_determinism():
    """The same scene twice gives the same bits, with sensor noise and anti-alias filter on."""
    s = bench(("sensing.noise_rms", 0.5), ("sensing.antialias_hz", 3000.0))
    a, b = simulate(s), simulate(s)
    for k in ("error", "drive", "monitor", "reference", "excitation_n", "weights"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert a.divergence_index == b.divergence_index
    c = simulate(bench(("sensing.noise_rms", 0.5), ("sensing.antialias_hz", 3000.0), ("sim.seed", 5)))
    assert not np.array_equal(a.error, c.error)  # the seed matters


def _chunk_setup(scene, n):
    tb = Testbed(scene)
    plant = tb.plant()
    physics_hz = 1.0 / plant.dt
    div = scene.sim.control_divider
    ident = tb.identify_on(tb.loop(plant))
    block = tb.excitation(physics_hz).next(n * div)
    return plant, ident, tb.excitation_input(plant, block.force_n), tb.references(block.shaft_angle_rad), div


@pytest.mark.parametrize("record_divider", [1, 3])
def test_chunked_run_equals_one_shot(record_divider):
    scene = bench(("sensing.noise_rms", 0.2), ("sensing.antialias_hz", 3000.0), ("sensing.delay_samples", 2))
    n, n1 = 700, 301  # n1 is not a multiple of the record divider
    plant, ident, exc, ref, div = _chunk_setup(scene, n)
    state = plant.get_state()

    def fresh():
        c = Testbed(scene, ident).controller(plant.drive_limits)
        c.arm_watchdog(1.0)
        return c, Testbed(scene).loop(plant)

    c, loop = fresh()
    one = loop.run(n, excitation=exc, reference=ref, controller=c, record_divider=record_divider)
    w_one = c.weights
    plant.set_state(state)
    c, loop = fresh()
    a = loop.run(n1, excitation=exc[: n1 * div], reference=ref[:n1], controller=c, record_divider=record_divider)
    b = loop.run(n - n1, excitation=exc[n1 * div :], reference=ref[n1:], controller=c, record_divider=record_divider)
    for k in ("error", "drive", "computed", "monitor"):
        assert np.array_equal(getattr(one, k), np.concatenate([getattr(a, k), getattr(b, k)])), k
    assert np.array_equal(w_one, c.weights)
    assert one.monitor.shape[0] == -(-n // record_divider)  # ticks 0, d, 2d, ... < n
    assert np.any(one.drive) and _finite(one.error, one.drive)


@pytest.mark.slow
def test_monitor_decimation_is_uniform_in_simulate():
    """Monitor channels every record_divider control samples: the decimated record is the full one, decimated
    (simulate runs the on window in segments that are not multiples of the divider)."""
    r1 = simulate(bench(("sim.record_divider", 1)))
    r3 = simulate(bench(("sim.record_divider", 3)))
    assert np.array_equal(r3.error, r1.error)
    assert np.array_equal(r3.monitor, r1.monitor[::3])


# ---- identification ------------------------------------------------------------------------------------
def test_fit_fir_is_exact_on_noise_free_data():
    rng = np.random.default_rng(3)
    L, M, taps, n = 3, 2, 9, 600
    h = rng.standard_normal((L, M, taps))
    u = rng.standard_normal((n, M))
    e = np.zeros((n, L))
    for l in range(L):
        for m in range(M):
            e[:, l] += np.convolve(u[:, m], h[l, m])[:n]
    np.testing.assert_allclose(fit_fir(u, e, taps), h, rtol=0, atol=1e-10)
    with pytest.raises(ValueError):
        fit_fir(u[: 2 * taps * M - 1], e[: 2 * taps * M - 1], taps)


def _linear_path(lin, plant, div, delay, n_imp):
    """Control path (drive computed at tick j -> error sampled at tick j + 1) from the physics-rate
    linearisation: zero-order hold over ``div`` physics steps, sampled after the last step's sensor
    evaluation (MuJoCo evaluates sensors at the start of a step, with that step's control), ``delay`` ticks of
    computation delay.  Returns (frequency response function, impulse response of n_imp taps)."""
    A, B, C, D = lin["A"], lin["B"], lin["C"], lin["D"]
    a = plant.actuator_ids(plant.actuator_names)[0]
    s = plant.sensor_indices(plant.error_names)[0]
    b, c, d = B[:, [a]], C[[s]], D[[s]][:, [a]]
    nx = A.shape[0]
    Ap = [np.linalg.matrix_power(A, i) for i in range(div + 1)]
    Ad = Ap[div]
    Bd = sum(Ap[i] for i in range(div)) @ b
    Cd = c @ Ap[div - 1]
    Dd = c @ sum((Ap[i] for i in range(div - 1)), np.zeros((nx, nx))) @ b + d

    def frf(f_hz, fs_hz):
        z = np.exp(2j * np.pi * f_hz / fs_hz)
        return complex((Cd @ np.linalg.solve(z * np.eye(nx) - Ad, Bd) + Dd)[0, 0]) * z ** (-delay)

    x = np.zeros((nx, 1))
    imp = []
    for k in range(n_imp):
        u = 1.0 if k == 0 else 0.0
        imp.append(float((Cd @ x + Dd * u)[0, 0]))
        x = Ad @ x + Bd * u
    imp = np.concatenate([np.zeros(delay), imp])[:n_imp]
    return frf, imp


@pytest.fixture(scope="module")
def bench_identification():
    s = load_scene(BENCH)  # the scene's own identification settings (1 s, 512 taps)
    plant = Testbed(s).plant(settle=False)
    plant.settle(s.sim.settle_s)
    ident = Testbed(s).identify_on(Testbed(s).loop(plant))
    lin = linearization_check(plant, seed=s.sim.seed)
    return s, plant, ident, lin


def test_identified_path_matches_the_linearisation_at_the_mesh_tone(bench_identification):
    s, plant, ident, lin = bench_identification
    taps = s.identification.fir_taps
    frf, imp = _linear_path(lin, plant, s.sim.control_divider, s.sensing.delay_samples, taps)
    fs = ident.control_hz
    f = s.excitation.teeth * s.excitation.shaft_hz  # the 250 Hz mesh tone
    h = ident.path.fir[0, 0]
    z = np.exp(-2j * np.pi * f / fs * np.arange(taps))
    H_id, H_trunc, H_lin = np.sum(h * z), np.sum(imp * z), frf(f, fs)
    # the linearisation's own impulse response, cut to the same taps: what a least-squares FIR on white
    # noise estimates without bias (the cut-off tail of the 100 Hz mode acts as noise)
    assert abs(H_id - H_trunc) < 0.1 * abs(H_trunc)
    # the full response: the 512 taps (51 ms) leave e^-1.6 of the 5 % mode's ring, ~0.3 dB at 250 Hz
    assert abs(20 * np.log10(abs(H_id) / abs(H_lin))) < 1.0
    assert abs(np.angle(H_id / H_lin, deg=True)) < 10.0
    # with one tick of computation delay nothing is seen at tap 0: |h0| is at the noise level
    assert s.sensing.delay_samples == 1 and abs(h[0]) < 0.02 * np.max(np.abs(h))


def test_identified_fir_predicts_held_out_data(bench_identification):
    s, _, ident, _ = bench_identification
    assert ident.path.fir.shape == (1, 1, s.identification.fir_taps)
    assert np.all(ident.fir_fit_db < -15.0)
    assert np.all(np.isfinite(ident.arx_fit_db))


def test_linearisation_check_gearbox():
    s = load_scene(GEARBOX)
    plant = Testbed(s).plant(settle=False)
    plant.settle(s.sim.settle_s)
    state = plant.get_state()
    lin = linearization_check(plant, seed=s.sim.seed)
    assert lin["max_abs_eig"] < 1.0
    assert len(lin["fit_db"]) == len(s.plant.error_sensors)
    assert all(f < -20.0 for f in lin["fit_db"]), lin["fit_db"]
    assert all(m["zeta"] > 0 for m in lin["modes"])
    assert np.array_equal(plant.get_state(), state)  # the plant state is restored


def test_linearisation_check_bench(bench_identification):
    """The bench is linear (spring, damper, linear actuator, one slide joint): its linearisation must predict
    the simulated load cell to far better than -20 dB."""
    *_, lin = bench_identification
    assert lin["max_abs_eig"] < 1.0
    assert all(f < -20.0 for f in lin["fit_db"]), lin["fit_db"]


def test_linearisation_check_rest_reading_is_the_settled_one():
    """The simulated response starts from rest with zero drive: the prediction error must not contain a
    constant offset (the rest reading must be taken at the settled state, not after the FD perturbations)."""
    s = load_scene(BENCH)
    plant = Testbed(s).plant(settle=False)
    plant.settle(s.sim.settle_s)
    lin = linearization_check(plant, n_steps=400)
    resid = lin["simulated"][:, 0] - lin["predicted"][:, 0]
    assert abs(np.mean(resid)) < 1e-3 * np.std(lin["simulated"][:, 0])


# ---- closed loop on the bench --------------------------------------------------------------------------
def test_fxlms_cancels_the_referenced_tones(bench_run):
    r = bench_run
    assert not r.diverged
    summ = summarize(r)
    att = {t["label"]: t["attenuation_db"]["foot_force:z"] for t in summ["tones"]}
    assert att["1xGM"] >= 30.0 and att["2xGM"] >= 30.0, att
    assert _finite(r.error, r.drive, r.weights)
    # inside the amplifier's range
    lo, hi = r.drive_limits
    assert np.all(r.drive >= lo) and np.all(r.drive <= hi)


def test_step_size_far_over_the_bound_is_reported_as_divergence():
    s = bench(("controller.mu", 1e-3))  # ~300x the scene's 3e-6
    r = simulate(s)
    assert r.diverged
    assert isinstance(r.divergence_reason, str) and r.divergence_reason
    assert r.n_off <= r.divergence_index < r.n_samples
    # the drive computed from the divergence on is zero; it reaches the strut 1 + delay ticks later
    stop = r.divergence_index + 1 + s.sensing.delay_samples
    assert stop < r.n_samples
    assert not np.any(r.drive[stop:])
    assert _finite(r.error, r.drive, r.monitor, r.weights, r.reference)
    summ = summarize(r)
    json.dumps(summ, allow_nan=False)
    assert summ["diverged"] is True
    assert summ["divergence"]["reason"] == r.divergence_reason
    assert summ["divergence"]["time_s"] == pytest.approx(r.divergence_index / r.control_hz, abs=1e-6)


# ---- results -------------------------------------------------------------------------------------------
def test_result_save_load_round_trip(bench_run, tmp_path):
    r = bench_run
    out = tmp_path / "run"
    npz = r.save(out)
    assert npz == out / "result.npz"
    assert sorted(p.name for p in out.iterdir()) == ["result.npz", "scene.json"]  # no temp files left
    r.save(out)  # overwrite in place
    assert sorted(p.name for p in out.iterdir()) == ["result.npz", "scene.json"]
    for src in (out, npz):
        q = SimResult.load(src)
        assert q.meta() == r.meta()
        for k in ("error", "drive", "monitor", "reference", "excitation_n", "shaft_hz", "weights", "weight_index"):
            a, b = getattr(r, k), getattr(q, k)
            assert a.dtype == b.dtype and np.array_equal(a, b), k
        assert summarize(q) == summarize(r)
    assert json.loads((out / "scene.json").read_text()) == r.scene.to_dict()
    with pytest.raises(FileNotFoundError):
        SimResult.load(tmp_path / "nothing")


def test_diverged_result_round_trips(tmp_path):
    r = simulate(bench(("controller.mu", 1e-3)))
    r.save(tmp_path)
    q = SimResult.load(tmp_path)
    assert q.diverged and q.divergence_index == r.divergence_index and q.divergence_reason == r.divergence_reason


def test_summary_has_the_documented_keys(bench_run):
    summ = summarize(bench_run)
    json.dumps(summ, allow_nan=False)
    need = {
        "scene",
        "controller",
        "diverged",
        "tones",
        "broadband_attenuation_db",
        "convergence_time_s",
        "effort",
        "sim",
    }
    assert need <= set(summ)
    assert summ["scene"] == "bench_strut" and summ["controller"] == "fxlms" and summ["diverged"] is False
    assert summ["tones"]
    for t in summ["tones"]:
        assert {"label", "freq_hz", "attenuation_db"} <= set(t)
        assert set(t["attenuation_db"]) == {"foot_force:z"}
    labels = {t["label"] for t in summ["tones"]}
    assert {"1xGM", "2xGM"} <= labels
    freqs = {t["label"]: t["freq_hz"] for t in summ["tones"]}
    assert freqs["1xGM"] == pytest.approx(250.0) and freqs["2xGM"] == pytest.approx(500.0)
    assert set(summ["broadband_attenuation_db"]) == {"foot_force:z"}
    assert {"rms_v", "peak_v", "saturated_fraction"} <= set(summ["effort"])
    assert 0 <= summ["effort"]["rms_v"] <= summ["effort"]["peak_v"] <= 100.0
    assert 0 <= summ["effort"]["saturated_fraction"] <= 1
    sim = summ["sim"]
    assert {"physics_hz", "control_hz", "duration_s", "wall_s", "realtime_factor"} <= set(sim)
    assert sim["physics_hz"] == 20000.0 and sim["control_hz"] == 10000.0
    assert sim["duration_s"] == pytest.approx(0.3)
    assert sim["wall_s"] > 0 and sim["realtime_factor"] > 0


# ---- plant mismatch ------------------------------------------------------------------------------------
@pytest.mark.slow
def test_identification_is_done_on_the_nominal_plant():
    mismatch = [("plant.mass_scale", 1.2), ("plant.stiffness_scale", 0.9)]
    perturbed, nominal = bench(*mismatch), bench()
    a, b = identify_scene(perturbed), identify_scene(nominal)
    assert np.array_equal(a.path.fir, b.path.fir)
    assert np.array_equal(a.arx.a, b.arx.a) and np.array_equal(a.arx.b, b.arx.b)
    # teeth: identified on the perturbed plant itself the path is different
    plant = Testbed(perturbed).plant(settle=False)
    plant.settle(perturbed.sim.settle_s)
    c = Testbed(perturbed).identify_on(Testbed(perturbed).loop(plant))
    assert not np.allclose(c.path.fir, a.path.fir, rtol=0.05, atol=0)
    # and simulate() designs on the nominal plant while running the perturbed one
    rp, rn = simulate(perturbed), simulate(nominal)
    assert rp.identification_fit_db == rn.identification_fit_db
    assert not np.array_equal(rp.error, rn.error)


def test_perturbed_plant_really_is_perturbed():
    p = Testbed(bench(("plant.mass_scale", 1.2), ("plant.stiffness_scale", 0.9))).plant(settle=False)
    q = Testbed(bench()).plant(settle=False)
    i = q.model.body("mass").id
    assert p.model.body_mass[i] == pytest.approx(1.2 * q.model.body_mass[i])
    assert p.model.tendon_stiffness[0] == pytest.approx(0.9 * q.model.tendon_stiffness[0])


# ---- transmissibility ----------------------------------------------------------------------------------
def test_bench_passive_transmissibility_equals_closed_form():
    s = load_scene(BENCH)  # the scene's own measurement: 8 s of broadband force, 8192-point segments
    out = measure(s.with_controller("off"), controlled=False)
    m = mujoco.MjModel.from_xml_path(str(s.model_path()))
    k = float(m.tendon_stiffness[m.tendon("strut").id])
    c = float(m.tendon_damping[m.tendon("strut").id])
    mass = float(m.body_mass[m.body("mass").id])
    fn = np.sqrt(k / mass) / (2 * np.pi)
    zeta = c / (2 * np.sqrt(k * mass))
    f = np.asarray(out["freq_hz"])
    r = f / fn
    closed = np.sqrt((1 + (2 * zeta * r) ** 2) / ((1 - r**2) ** 2 + (2 * zeta * r) ** 2))
    h = out["h"]["mesh->foot_force:z"]
    band = (r >= 0.2) & (r <= 5.0)
    assert band.sum() > 100
    dev_db = 20 * np.log10(np.abs(h[band]) / closed[band])
    assert np.max(np.abs(dev_db)) < 0.5, (f[band][np.argmax(np.abs(dev_db))], dev_db.min(), dev_db.max())
    # noise-free linear system: coherent over the band
    assert np.min(out["coherence"]["mesh->foot_force:z"][band]) > 0.95
    # the peak is at the resonance (within the bin spacing)
    kpk = np.argmax(np.abs(h[band]))
    assert abs(f[band][kpk] - fn) < 3 * (f[1] - f[0])
    assert not out["diverged"]


def test_multichannel_controller_with_more_sensors_than_actuators():
    """L != M: one strut, two error sensors (load cell and mass accelerometer), filtered-x LMS."""
    scene = bench(("plant.error_sensors", ["foot_force:z", "mass_acc:z"]), ("controller.mu", 1e-7))
    r = simulate(scene)
    assert r.error.shape[1] == 2 and r.drive.shape[1] == 1
    assert np.all(np.isfinite(r.error)) and np.all(np.isfinite(r.drive))
    assert r.controller_info["n_err"] == 2 and r.controller_info["n_act"] == 1


def test_windows_shorter_than_two_control_samples_are_a_scene_error():
    with pytest.raises(SceneError, match="off_s"):
        simulate(bench(("sim.off_s", 1e-5)))


def test_line_frequencies_are_the_excitation_lines_with_the_referenced_ones_marked():
    tb = Testbed(bench())
    lf = tb.line_frequencies(10000.0)
    shaft, teeth = tb.scene.excitation.shaft_hz, tb.scene.excitation.teeth
    gen_lines = sorted(ln.freq_hz for ln in tb.excitation(20000.0).lines())
    assert sorted(lf["lines_hz"]) == [f for f in gen_lines if f < 5000.0]
    assert set(lf["feedforward_hz"]) == {h * teeth * shaft for h in tb.scene.reference.harmonics}
    assert lf["fs_hz"] == 10000.0


@pytest.mark.parametrize(
    "scene, expect",
    [("gearbox_mesh", (1.0, 1.0)), ("gearbox_runup", (1.0, 33.0 / 27.0)), ("gearbox_realistic", "drift")],
)
def test_line_frequencies_give_the_tachometer_pair_and_the_speed_range(scene, expect):
    """What a synchronised line predictor needs: the lowest-order reference pair (columns of its sine and
    cosine, its frequency at the nominal speed) and the speed range, e^(±4σ) for a drift; every line stays
    under the control Nyquist frequency up to the top of the range."""
    tb = Testbed(load_scene(REPO / "scenes" / f"{scene}.toml"))
    x = tb.scene.excitation
    lf = tb.line_frequencies(5000.0)
    assert lf["sync_reference"] == (0, 1, x.teeth * x.shaft_hz)  # the first harmonic's pair leads the references
    lo, hi = lf["speed_range"]
    if expect == "drift":
        assert (lo, hi) == pytest.approx((np.exp(-4 * x.drift_rel_rms), np.exp(4 * x.drift_rel_rms)), rel=1e-12)
    else:
        assert (lo, hi) == pytest.approx(expect, rel=1e-12)
    assert lf["lines_hz"] and max(lf["lines_hz"]) * hi < 2500.0
    dropped = [ln.freq_hz for ln in tb.excitation(10000.0).lines() if ln.freq_hz not in lf["lines_hz"]]
    assert all(f * hi >= 2500.0 for f in dropped)


def test_line_predicting_feedback_takes_the_unreferenced_sidebands_off():
    """MPSM-LMS with predictor = "lines" (the bench's tuning): the feedforward removes the referenced tones,
    the feedback the sidebands it models (no other algorithm changes them by more than ~2 dB here)."""
    r = simulate(bench(("sim.on_s", 0.6)).with_controller("mpsm-lms"))
    assert not r.diverged
    att = {t["label"]: t["attenuation_db"]["foot_force:z"] for t in summarize(r)["tones"]}
    assert min(att[k] for k in att if "xS" in k) > 20.0, att
    assert min(att[k] for k in att if "xS" not in k) > 40.0, att


def test_an_accessory_line_no_reference_carries_is_measured_and_only_the_modelling_feedback_takes_it():
    """bench + an accessory line at 180 Hz (not a shaft order of the 25 Hz shaft): summary.json lists it
    (``order`` None) with its DFT and its own angle-domain figure (equal at this constant frequency), the
    controller's line set gets it as a fixed line; FxLMS, whose references cannot carry it, leaves it within
    3 dB, MPSM-LMS's lines law takes it down by more than 20 dB."""
    acc = [("excitation.accessory_hz", [180.0]), ("excitation.accessory_n", [30.0]), ("sim.on_s", 0.6)]
    tb = Testbed(bench(*acc))
    lf = tb.line_frequencies(10000.0)
    assert lf["fixed_hz"] == (180.0,) and 180.0 in lf["lines_hz"]
    got = {}
    for name in ("fxlms", "mpsm-lms"):
        s = summarize(simulate(tb.scene.with_controller(name)))
        tone = next(t for t in s["tones"] if t["label"] == "acc1")
        assert tone["order"] is None and tone["freq_hz"] == 180.0
        att = tone["attenuation_db"]["foot_force:z"]
        if tone["floor_db"]["foot_force:z"] - att > 20.0:
            assert tone["single_bin_db"]["foot_force:z"] == pytest.approx(att, abs=0.5)
        got[name] = att
    assert abs(got["fxlms"]) < 3.0 and got["mpsm-lms"] > 20.0, got
