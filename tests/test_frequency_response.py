"""Exact frequency responses (mslms/testbed/frequency_response.py) against closed forms and each other.

- bench: the linearisation and the stepped sine equal the discrete closed form of the simulated SDOF (the
  ``implicitfast`` step, derived in ``metrics.frf``) from 0.2 to 5 fn, and the continuous closed form within
  0.1 dB up to 2.5 fn (above, the 20 kHz time step itself departs from it: first order in dt);
- the discrete closed form tends to the continuous one as dt -> 0, with first-order error;
- the continuous-time linearisation equals the continuous closed form on the bench from 0.2 to 5 fn, does not
  depend on the time step, and the discrete linearisation's modes tend to its modes at first order in dt
  (gearbox);
- gearbox: the linearisation and the stepped sine through the simulation agree on every path;
- ``transmissibility`` reports the method, the linearisation alongside and its worst difference.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from mslms.metrics import sdof_force_transmissibility, sdof_force_transmissibility_semi_implicit
from mslms.testbed.frequency_response import continuous_frf, linear_frf, stepped_sine
from mslms.testbed.scene import SceneError, load_scene
from mslms.testbed.testbed import Testbed
from mslms.testbed.transmissibility import transmissibility

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "scenes" / "bench_strut.toml"
GEARBOX = REPO / "scenes" / "gearbox_mesh.toml"


@pytest.fixture(scope="module")
def bench():
    scene = load_scene(BENCH, [("sim.settle_s", 0.1)]).with_controller("off")
    m = mujoco.MjModel.from_xml_path(str(scene.model_path()))
    k = float(m.tendon_stiffness[m.tendon("strut").id])
    c = float(m.tendon_damping[m.tendon("strut").id])
    mass = float(m.body_mass[m.body("mass").id])
    return Testbed(scene), mass, k, c, float(m.opt.timestep)


def _db(a, b):
    return 20.0 * np.log10(np.abs(a) / np.abs(b))


def test_discrete_closed_form_tends_to_the_continuous_one_at_first_order():
    m, k, c = 50.0, 2e7, 3162.28
    f = np.geomspace(20.0, 500.0, 30)
    cont = sdof_force_transmissibility(f, m, k, c)
    e1 = np.max(np.abs(_db(sdof_force_transmissibility_semi_implicit(f, m, k, c, 5e-5), cont)))
    e2 = np.max(np.abs(_db(sdof_force_transmissibility_semi_implicit(f, m, k, c, 2.5e-5), cont)))
    assert 1.8 < e1 / e2 < 2.2  # halving dt halves the difference
    assert e1 < 0.5


def test_bench_linearisation_and_stepped_sine_equal_the_simulated_closed_form(bench):
    tb, mass, k, c, dt = bench
    fn = np.sqrt(k / mass) / (2 * np.pi)
    f = fn * np.geomspace(0.2, 5.0, 15)
    exact = sdof_force_transmissibility_semi_implicit(f, mass, k, c, dt)
    lin = linear_frf(tb, f)["mesh->foot_force:z"]
    sine = stepped_sine(tb, f, 100.0)["mesh->foot_force:z"]
    assert np.max(np.abs(_db(lin, exact))) < 1e-3
    assert np.max(np.abs(_db(sine, exact))) < 0.02
    cont = sdof_force_transmissibility(f, mass, k, c)
    low = f <= 2.5 * fn
    for h in (lin, sine):
        assert np.max(np.abs(_db(h[low], cont[low]))) < 0.1
    # the peak is the resonance, at fn within the grid's spacing
    assert abs(np.log(f[np.argmax(np.abs(lin))] / fn)) < np.log(f[1] / f[0])


def test_bench_continuous_linearisation_equals_the_continuous_closed_form(bench):
    tb, mass, k, c, _ = bench
    fn = np.sqrt(k / mass) / (2 * np.pi)
    f = fn * np.geomspace(0.2, 5.0, 41)
    h = continuous_frf(tb, f)["mesh->foot_force:z"]
    assert np.max(np.abs(_db(h, sdof_force_transmissibility(f, mass, k, c)))) < 1e-6


def _modes_hz(eigs: np.ndarray) -> np.ndarray:
    """Damped natural frequencies (Hz) of the oscillatory modes, ascending."""
    w = np.imag(eigs)
    return np.sort(w[w > 1.0]) / (2 * np.pi)


def test_continuous_linearisation_is_independent_of_the_time_step_and_the_discrete_one_tends_to_it():
    """The gearbox: the continuous-time A, B, C, D do not change with the time step; the discrete
    linearisation's modes (log(eig)/dt) move onto the continuous ones at first order or faster (a quarter of
    the step: at most a quarter of the shift), and not faster than second order (at least a sixteenth).

    MuJoCo 4.1 gives a quarter (every mode low by about the same, first order); 4.2's ``implicitfast`` step is
    more accurate on most modes and mixes the orders before the first-order term takes over (a sixth at 20 kHz,
    then halving with the step): both are what a consistent first-order integrator may do."""
    plant = Testbed(load_scene(GEARBOX).with_controller("off")).plant()
    cont = plant.linearize_continuous(1e-3)
    target = _modes_hz(np.linalg.eigvals(cont[0]))
    shift = []
    dt0 = plant.model.opt.timestep
    for scale in (1.0, 0.25):
        plant.model.opt.timestep = dt0 * scale
        again = plant.linearize_continuous(1e-3)
        for a, b in zip(cont, again, strict=True):
            np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-9 * np.abs(a).max())
        ad = plant.linearize(1e-3)[0]
        modes = _modes_hz(np.log(np.linalg.eigvals(ad).astype(complex)) / (dt0 * scale))
        assert modes.shape == target.shape
        shift.append(np.abs(modes / target - 1.0).max())
    assert 1e-4 < shift[0] < 1e-2  # the 20 kHz step lowers the modes measurably
    assert 3.0 < shift[0] / shift[1] < 16.0


def test_gearbox_linearisation_agrees_with_the_stepped_sine_through_the_simulation():
    tb = Testbed(load_scene(GEARBOX).with_controller("off"))
    f = np.array([60.0, 224.6, 410.0, 930.0, 1860.0])
    lin, sine = linear_frf(tb, f), stepped_sine(tb, f, 500.0, settle_s=0.4)
    assert set(lin) == set(sine) and len(lin) == 8
    for label in lin:
        strong = np.abs(lin[label]) > 1e-2 * np.abs(lin[label]).max()
        assert np.max(np.abs(_db(sine[label][strong], lin[label][strong]))) < 0.1, label


def test_transmissibility_reports_the_method_and_the_linearisation(bench):
    tb, *_ = bench
    scene = tb.scene
    d = transmissibility(scene, "off", "linear")
    p = d["paths"]["mesh->foot_force:z"]
    assert d["method"] == "linear" and p["passive"] == p["linear"] and p["passive_vs_linear_worst_db"] == 0.0
    d = transmissibility(load_scene(BENCH, [("transmissibility.duration_s", 2.0)]), "off", "h1")
    p = d["paths"]["mesh->foot_force:z"]
    assert d["method"] == "h1" and abs(p["passive_vs_linear_worst_db"]) < 1.0 and p["passive_coherence"]
    assert len(p["linear"]) == len(p["passive"]) == len(d["freq_hz"])
    step = p["linear_vs_continuous_worst_db"]
    assert len(p["continuous"]) == len(d["freq_hz"]) and 0.05 < abs(step) < 0.5  # the bench's 0.27 dB at 5 fn
    d = transmissibility(scene, "off", "continuous")
    p = d["paths"]["mesh->foot_force:z"]
    assert d["method"] == "continuous" and p["passive"] == p["continuous"]
    assert p["passive_vs_linear_worst_db"] == pytest.approx(-p["linear_vs_continuous_worst_db"], abs=0.01)
    with pytest.raises(ValueError, match="--method must be one of h1, linear, continuous, sine, got 'exact'"):
        transmissibility(scene, "off", "exact")


def test_bad_method_in_a_scene_names_the_key():
    with pytest.raises(SceneError, match=r"transmissibility\.method = 'fft' is invalid; must be 'h1' or 'linear'"):
        load_scene(BENCH, [("transmissibility.method", "fft")])


def test_the_cli_offers_every_method_the_scene_accepts(capsys):
    """The CLI lists the methods itself (it imports lazily): the same set as the scene's."""
    from mslms.cli import main
    from mslms.testbed.scene import TRANSMISSIBILITY_METHODS

    with pytest.raises(SystemExit):
        main(["transmissibility", "bench_strut", "--method", "fft"])
    err = capsys.readouterr().err
    offered = err.split("(choose from ", 1)[1].split(")", 1)[0].replace("'", "").split(", ")
    assert tuple(offered) == TRANSMISSIBILITY_METHODS


@pytest.mark.parametrize(("mass_scale", "stiffness_scale"), [(2.0, 1.0), (1.0, 2.0), (0.5, 1.5)])
def test_mass_and_stiffness_scales_move_the_bench_resonance_as_the_closed_form_says(bench, mass_scale, stiffness_scale):
    """fn = sqrt(k / m) / 2π: the scales change the dynamics, not only the fields (a changed mass needs the
    model's derived constants recomputed)."""
    _, mass, k, c, dt = bench
    over = [("sim.settle_s", 0.1), ("plant.mass_scale", mass_scale), ("plant.stiffness_scale", stiffness_scale)]
    tb = Testbed(load_scene(BENCH, over).with_controller("off"))
    m2, k2 = mass * mass_scale, k * stiffness_scale
    f = np.geomspace(20.0, 500.0, 25)
    lin = linear_frf(tb, f)["mesh->foot_force:z"]
    assert np.max(np.abs(_db(lin, sdof_force_transmissibility_semi_implicit(f, m2, k2, c, dt)))) < 1e-3
