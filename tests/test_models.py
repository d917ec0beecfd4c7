"""Checks of the MJCF models in models/ against physics, not against numbers taken from the code.

- every model compiles, names every element, and uses the project's integrator settings;
- the gearbox model, settled under gravity and rotor thrust, linearises (mjd_transitionFD) to a discrete
  system with every eigenvalue strictly inside the unit circle, and the test has teeth: without the
  anti-torque membrane the same linearisation is only marginally stable (a near-mechanism);
- the settled strut loads are kN-level and satisfy statics; the load cells see the strut force;
- the bench's passive force transmissibility equals the closed form
  sqrt((1 + (2 zeta r)^2) / ((1 - r^2)^2 + (2 zeta r)^2)) with m, k, c read from the model, both from the
  linearisation and from a stepped-sine simulation.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

MODELS_DIR = Path(__file__).resolve().parents[1] / "models"
MODEL_PATHS = sorted(MODELS_DIR.glob("*.xml"))
GEARBOX = MODELS_DIR / "gearbox_struts.xml"
BENCH = MODELS_DIR / "bench_strut.xml"

SETTLE_S = 0.5  # s; slowest mode decays with zeta*omega ~ 16 1/s (gearbox) -> e^-8 of the transient


def _settled(path: Path, seconds: float = SETTLE_S) -> tuple[mujoco.MjModel, mujoco.MjData]:
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    for _ in range(round(seconds / m.opt.timestep)):
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    return m, d


def _linearise(m: mujoco.MjModel, d: mujoco.MjData):
    """Discrete linearisation x+ = A x + B u, y = C x + D u with x = [dq, qvel, act]."""
    nx = 2 * m.nv + m.na
    A = np.zeros((nx, nx))
    B = np.zeros((nx, m.nu))
    C = np.zeros((m.nsensordata, nx))
    D = np.zeros((m.nsensordata, m.nu))
    mujoco.mjd_transitionFD(m, d, 1e-6, True, A, B, C, D)
    return A, B, C, D


def _sensor_slice(m: mujoco.MjModel, name: str) -> slice:
    i = m.sensor(name).id
    adr = int(m.sensor_adr[i])
    return slice(adr, adr + int(m.sensor_dim[i]))


def _closed_form_transmissibility(r: np.ndarray, zeta: float) -> np.ndarray:
    return np.sqrt((1 + (2 * zeta * r) ** 2) / ((1 - r**2) ** 2 + (2 * zeta * r) ** 2))


@pytest.fixture(scope="module")
def gearbox():
    m, d = _settled(GEARBOX)
    return m, d, _linearise(m, d)


@pytest.fixture(scope="module")
def bench():
    m, d = _settled(BENCH)
    mass = float(m.body_mass[m.body("mass").id])
    k = float(m.tendon_stiffness[m.tendon("strut").id])
    c = float(m.tendon_damping[m.tendon("strut").id])
    return m, d, _linearise(m, d), (mass, k, c)


# ---------------------------------------------------------------------------------------------- all models


def test_models_present():
    assert GEARBOX in MODEL_PATHS and BENCH in MODEL_PATHS


@pytest.mark.parametrize("path", MODEL_PATHS, ids=lambda p: p.name)
def test_model_compiles_with_project_settings(path: Path):
    m = mujoco.MjModel.from_xml_path(str(path))
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.timestep == pytest.approx(5e-5)
    assert m.opt.gravity[2] == pytest.approx(-9.81)
    # piezo amplifiers: exact first-order filter (Euler 'filter' diverges silently for dt > 2 tau)
    for i in range(m.nu):
        if m.actuator_dyntype[i] != mujoco.mjtDyn.mjDYN_NONE:
            assert m.actuator_dyntype[i] == mujoco.mjtDyn.mjDYN_FILTEREXACT, m.actuator(i).name


@pytest.mark.parametrize("path", MODEL_PATHS, ids=lambda p: p.name)
def test_every_element_is_named(path: Path):
    m = mujoco.MjModel.from_xml_path(str(path))
    kinds = {
        mujoco.mjtObj.mjOBJ_BODY: range(1, m.nbody),  # body 0 is the world
        mujoco.mjtObj.mjOBJ_JOINT: range(m.njnt),
        mujoco.mjtObj.mjOBJ_SITE: range(m.nsite),
        mujoco.mjtObj.mjOBJ_TENDON: range(m.ntendon),
        mujoco.mjtObj.mjOBJ_ACTUATOR: range(m.nu),
        mujoco.mjtObj.mjOBJ_SENSOR: range(m.nsensor),
    }
    for kind, ids in kinds.items():
        for i in ids:
            assert mujoco.mj_id2name(m, kind, i), f"{path.name}: unnamed {kind.name} #{i}"


# ------------------------------------------------------------------------------------------ gearbox model


def test_gearbox_interface_names(gearbox):
    m, _, _ = gearbox
    for i in range(4):
        for name in (f"foot{i}_acc", f"top{i}_acc", f"foot{i}_force"):
            assert m.sensor(name).dim[0] == 3
        assert m.actuator(f"piezo{i}").trntype == mujoco.mjtTrn.mjTRN_TENDON
        assert m.tendon(f"strut{i}").id >= 0
    assert m.actuator("mesh_force").trntype == mujoco.mjtTrn.mjTRN_SITE
    # piezo drive voltage saturates (ctrl clamped), the excitation does not
    piezo = [m.actuator(f"piezo{i}").id for i in range(4)]
    assert all(m.actuator_ctrllimited[piezo])
    assert not m.actuator_ctrllimited[m.actuator("mesh_force").id]


def test_gearbox_settles(gearbox):
    _, d, _ = gearbox
    assert np.all(np.isfinite(d.qpos))
    assert np.abs(d.qvel).max() < 1e-4  # m/s, rad/s


def test_gearbox_linearisation_strictly_stable(gearbox):
    m, _, (A, _, _, _) = gearbox
    z = np.linalg.eigvals(A)
    assert np.all(np.isfinite(z))
    assert np.abs(z).max() < 1.0 - 1e-5
    # every structural mode damped by a few tenths of a percent at least (design: a few %)
    s = np.log(z.astype(complex)) / m.opt.timestep
    osc = s[np.abs(s.imag) > 1.0]
    assert osc.size == 2 * m.nv  # every mechanical DOF oscillates: no rigid-body mode is left
    zeta = -osc.real / np.abs(osc)
    assert zeta.min() > 0.005


def test_gearbox_without_membrane_is_a_mechanism():
    """The stability assertion above has teeth: four focal-point struts alone leave rotations free."""
    m = mujoco.MjModel.from_xml_path(str(GEARBOX))
    for i in range(m.ntendon):
        if m.tendon(i).name.startswith("membrane"):
            m.tendon_stiffness[i] = 0.0
            m.tendon_damping[i] = 0.0
    d = mujoco.MjData(m)
    for _ in range(round(0.05 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    A, _, _, _ = _linearise(m, d)
    assert np.abs(np.linalg.eigvals(A)).max() > 1.0 - 1e-6


def test_gearbox_strut_loads_kN_and_statics(gearbox):
    m, d, _ = gearbox
    gb = m.body("gearbox").id
    axial = np.array([d.sensordata[_sensor_slice(m, f"foot{i}_force")][2] for i in range(4)])
    # kN to tens of kN (docs/models.md); the rotor thrust puts the struts in tension (z < 0)
    assert np.all(axial < -1e3) and np.all(axial > -1e5), axial
    # the load cell sees the strut force: spring + damper + piezo, up to the 1 kg foot's weight/inertia
    for i in range(4):
        t = m.tendon(f"strut{i}").id
        spring = -m.tendon_stiffness[t] * (d.ten_length[t] - m.tendon_lengthspring[t, 0])
        damper = -m.tendon_damping[t] * d.ten_velocity[t]
        strut = spring + damper + d.actuator_force[m.actuator(f"piezo{i}").id]
        foot_weight = m.body_mass[m.body(f"foot{i}").id] * 9.81
        assert abs(axial[i] - strut) < 2.0 * foot_weight
    # statics of the gearbox: thrust - weight = sum of the vertical strut + membrane pulls on it
    thrust = d.actuator_force[m.actuator("rotor_thrust").id]
    weight = m.body_mass[gb] * 9.81
    vertical = 0.0
    for t in range(m.ntendon):
        f = -m.tendon_stiffness[t] * (d.ten_length[t] - m.tendon_lengthspring[t, 0])
        f += d.actuator_force[m.actuator(f"piezo{t}").id] if t < 4 else 0.0
        adr = m.tendon_adr[t]
        a, b = m.wrap_objid[adr], m.wrap_objid[adr + 1]  # deck-side site, gearbox-side site
        u = (d.site_xpos[b] - d.site_xpos[a]) / d.ten_length[t]
        vertical += f * u[2]  # positive tendon force pushes the gearbox end along +u
    assert vertical + thrust - weight == pytest.approx(0.0, abs=1e-3 * thrust)


# -------------------------------------------------------------------------------------------- bench model


def test_bench_linearisation_stable(bench):
    _, _, (A, _, _, _), _ = bench
    assert np.abs(np.linalg.eigvals(A)).max() < 1.0


def test_bench_transmissibility_linearisation_matches_closed_form(bench):
    m, _, (A, B, C, D), (mass, k, c) = bench
    fn = np.sqrt(k / mass) / (2 * np.pi)
    zeta = c / (2 * np.sqrt(k * mass))
    iu = m.actuator("mesh_force").id
    iy = _sensor_slice(m, "foot_force").start + 2  # axial (site z) component
    r = np.geomspace(0.2, 5.0, 81)
    zs = np.exp(1j * 2 * np.pi * r * fn * m.opt.timestep)
    eye = np.eye(A.shape[0])
    H = np.array([C[iy] @ np.linalg.solve(z * eye - A, B[:, iu]) + D[iy, iu] for z in zs])
    err_db = 20 * np.log10(np.abs(H) / _closed_form_transmissibility(r, zeta))
    assert np.abs(err_db).max() < 0.5
    # sign: pushing the mass up off the strut unloads the (compression-positive) load cell
    assert H[0].real < 0


def test_bench_transmissibility_stepped_sine_matches_closed_form(bench):
    """Nonlinear simulation, single-bin DFT over an integer number of periods of a steady window."""
    m0, d0, _, (mass, k, c) = bench
    fn = np.sqrt(k / mass) / (2 * np.pi)
    zeta = c / (2 * np.sqrt(k * mass))
    dt = m0.opt.timestep
    n_win = 4000  # 0.2 s window -> 5 Hz bin spacing; test tones on bins
    iu = m0.actuator("mesh_force").id
    iy = _sensor_slice(m0, "foot_force").start + 2
    amp = 100.0  # N
    for f in (100.0, 300.0):  # r ~ 1.0 and ~ 3.0
        m, d = m0, mujoco.MjData(m0)
        d.qpos[:], d.qvel[:], d.act[:] = d0.qpos, d0.qvel, d0.act
        n_settle = round(0.3 / dt)  # transient decays as exp(-zeta omega t) = e^-9.5
        y = np.empty(n_win)
        u = np.empty(n_win)
        for n in range(n_settle + n_win):
            d.ctrl[iu] = amp * np.sin(2 * np.pi * f * n * dt)
            mujoco.mj_step(m, d)  # sensors are those of the state before the step
            if n >= n_settle:
                y[n - n_settle] = d.sensordata[iy]
                u[n - n_settle] = d.ctrl[iu]
        ph = np.exp(-1j * 2 * np.pi * f * dt * np.arange(n_win))
        gain = abs(y @ ph) / abs(u @ ph)
        err_db = 20 * np.log10(gain / _closed_form_transmissibility(np.array(f / fn), zeta))
        assert abs(err_db) < 0.5, (f, err_db)
