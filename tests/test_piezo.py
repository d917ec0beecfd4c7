"""The piezo stack model (mslms/piezo) against closed forms and independent integrations, and in the loop.

Oracles: the quasi-static major loop has the configured width and closes on itself; PI operators and their
analytic inverse compose to the identity; Bouc–Wen's exact pieces equal scipy's ODE integration; a capacitive
load under a sine draws C w V; the amplifier's slew limit is its closed form; a hysteretic stack driven at one
frequency makes the odd harmonics its model predicts.  In the loop: a stack model that changes nothing is the
loop without one, bit for bit; the compiled loop equals the Python loop with hysteresis, creep and limits on,
in uneven chunks; bad settings are one-line errors naming the key.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mslms.metrics import electrical
from mslms.piezo.hysteresis import (
    bouc_wen_parameters,
    bouc_wen_states,
    major_loop_width,
    pi_apply,
    pi_inverse,
    pi_weights,
)
from mslms.piezo.stack import N_REC, R_I2, R_LIMITED, StackModel, StackSettings, stack_tick
from mslms.testbed.scene import SceneError, load_scene
from mslms.testbed.testbed import Testbed

REPO = Path(__file__).resolve().parents[1]
VMAX = 100.0


def _triangle(cycles: int, per_branch: int = 1000) -> np.ndarray:
    """0 -> +VMAX, then ``cycles`` full cycles +VMAX -> -VMAX -> +VMAX (a quasi-static sweep)."""
    down, up = np.linspace(VMAX, -VMAX, per_branch), np.linspace(-VMAX, VMAX, per_branch)
    return np.concatenate([np.linspace(0.0, VMAX, per_branch), *([down[1:], up[1:]] * cycles)])


@pytest.mark.parametrize(("width", "shape"), [(0.12, 1.0), (0.05, 0.0), (0.3, 3.0)])
def test_pi_major_loop_has_its_width_and_closes(width, shape):
    r, w = pi_weights(width, shape, VMAX, 16)
    v = _triangle(100)
    y = pi_apply(r, w, v)
    last = slice(-2 * 999, None)
    assert major_loop_width(v[last], y[last], VMAX) == pytest.approx(width, rel=0.01)
    assert y[-1] == pytest.approx(VMAX, abs=1e-9)  # normalised: full stroke at full voltage
    cycle = 2 * 999
    assert np.max(np.abs(y[-cycle:] - y[-2 * cycle : -cycle])) < 1e-9  # cycle 100 = cycle 99


@pytest.mark.parametrize(("width", "shape"), [(0.12, 1.0), (0.1, 3.0)])
def test_bouc_wen_major_loop_has_its_width_and_closes(width, shape):
    alpha, beta, gamma, g = bouc_wen_parameters(width, shape, VMAX)
    v = _triangle(102)  # the loop settles over its first two cycles from the virgin state, then repeats
    y = g * (v - bouc_wen_states(alpha, beta, gamma, v))
    last = slice(-2 * 999, None)
    assert major_loop_width(v[last], y[last], VMAX) == pytest.approx(width, rel=0.01)
    cycle = 2 * 999
    assert np.max(np.abs(y[-cycle:] - y[-100 * cycle : -99 * cycle])) < 1e-6 * VMAX  # cycle 102 = cycle 3


def test_pi_and_its_inverse_compose_to_the_identity():
    r, w = pi_weights(0.12, 1.0, VMAX, 16)
    rp, wp = pi_inverse(r, w)
    rng = np.random.default_rng(3)
    v = np.cumsum(rng.normal(0, 8.0, 20000)).clip(-VMAX, VMAX)  # random reversals of every size
    assert np.max(np.abs(pi_apply(rp, wp, pi_apply(r, w, v)) - v)) < 1e-9
    assert np.max(np.abs(pi_apply(r, w, pi_apply(rp, wp, v)) - v)) < 1e-9


def test_bouc_wen_equals_an_independent_ode_integration():
    alpha, beta, gamma, g = bouc_wen_parameters(0.12, 1.0, VMAX)
    t = np.linspace(0.0, 2.0, 4001)
    v = VMAX * np.sin(2 * np.pi * 1.3 * t) * (0.4 + 0.6 * t / 2)  # growing, with reversals at every level

    def vdot(tt):  # the input moves linearly between the samples, as the exact pieces assume
        i = min(int(tt / (t[1] - t[0])), t.size - 2)
        return (v[i + 1] - v[i]) / (t[1] - t[0])

    def rhs(tt, z):
        d = vdot(tt)
        return [alpha * d - beta * abs(d) * z[0] - gamma * d * abs(z[0])]

    sol = solve_ivp(rhs, (0.0, 2.0), [0.0], t_eval=t, rtol=1e-11, atol=1e-12, max_step=(t[1] - t[0]) / 4)
    z = bouc_wen_states(alpha, beta, gamma, v - v[0])
    assert np.max(np.abs(g * (z - sol.y[0]))) < 1e-6 * 2 * VMAX


def _stack(**kw) -> StackModel:
    settings = StackSettings(**kw)
    return StackModel(settings, 1, np.array([[-VMAX, VMAX]]), np.array([0.0]), 5e-5)


def _drive(stack: StackModel, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The effective voltage and the record rows (one sub-step per tick) of a drive sequence."""
    y, out = np.zeros(v.size), np.zeros(1)
    rec = np.zeros((v.size, 1, N_REC))
    for k, x in enumerate(v):
        stack_tick(
            stack.par, stack.state, stack.plays, stack.thresholds, stack.weights, np.array([x]), out, rec[k], True
        )
        y[k] = out[0]
    return y, rec


def test_a_capacitive_load_under_a_sine_draws_c_omega_v():
    dt, f, amp, c = 5e-5, 930.0, 40.0, 3e-6
    st = _stack(capacitance_uf=3.0)
    t = np.arange(40000) * dt
    _, rec = _drive(st, amp * np.sin(2 * np.pi * f * t))
    i_rms = math.sqrt(np.mean(rec[20000:, 0, R_I2]))
    # the current of sampled steps is C (v_k - v_{k-1}) / dt: C w V times sin(w dt / 2) / (w dt / 2)
    x = 2 * np.pi * f * dt / 2
    assert i_rms == pytest.approx(c * 2 * np.pi * f * amp / math.sqrt(2) * math.sin(x) / x, rel=1e-6)


def test_the_slew_limit_is_its_closed_form():
    dt = 5e-5
    st = _stack(slew_limit_v_per_us=0.05)  # 0.05 V/us: 2.5 V per step
    y, rec = _drive(st, np.full(100, 60.0))  # a 60 V step
    assert np.allclose(y[:24], 2.5 * np.arange(1, 25))  # a ramp at the limit, 24 steps to 60 V
    assert np.all(y[23:] == 60.0)  # then exactly the drive
    assert np.all(rec[:23, 0, R_LIMITED] == 1.0) and np.all(rec[23:, 0, R_LIMITED] == 0.0)  # the last step fits
    st = _stack(current_limit_a=0.5, capacitance_uf=2.0)  # I / C = 0.25 V/us
    y, _ = _drive(st, np.full(10, 60.0))
    assert y[0] == pytest.approx(0.5 / 2e-6 * dt)


def test_a_hysteretic_stack_makes_the_odd_harmonics_its_model_predicts():
    """A PI stack under a sine: its output's harmonics, by DFT, equal those of the operator applied to the
    same sine offline (the model's prediction), within 0.5 dB; the even ones are absent (a symmetric loop)."""
    dt = 5e-5
    st = _stack(hysteresis="prandtl-ishlinskii", width=0.12, shape=1.0)
    t = np.arange(40000) * dt
    v = 80.0 * np.sin(2 * np.pi * 50.0 * t)  # 50 Hz: 400 samples a period, whole periods in the window
    y, _ = _drive(st, v)
    pred = pi_apply(st.thresholds, st.weights, v)
    win = slice(4000, 40000)
    tt = t[win]

    def harm(x, k):
        return abs(2 * np.mean(x[win] * np.exp(-2j * np.pi * 50.0 * k * tt)))

    for k in (1, 3, 5, 7):
        assert 20 * math.log10(harm(y, k) / harm(pred, k)) == pytest.approx(0.0, abs=0.5)
    assert harm(y, 3) > 1e-3 * harm(y, 1)  # there is a third harmonic to measure
    assert harm(y, 2) < 1e-9 * harm(y, 1)


# ---- in the loop --------------------------------------------------------------------------------------------
SHORT = [("sim.off_s", 0.07), ("sim.on_s", 0.1), ("sim.settle_s", 0.05), ("identification.duration_s", 0.3)]
HYST = [
    ("actuators.hysteresis", "prandtl-ishlinskii"),
    ("actuators.creep", 0.02),
    ("actuators.amplifier", "limited"),
    ("actuators.current_limit_a", 0.02),
    ("excitation.harmonic_amplitudes_n", [20000.0, 8000.0, 3000.0]),
]


def _loop_runs(tb: Testbed, engine: str, cuts=(0, 233, 234, 700)):
    plant = tb.plant()
    loop = tb.loop(plant)
    loop.engine = engine
    div = tb.scene.sim.control_divider
    block = tb.excitation(1.0 / plant.dt).next(cuts[-1] * div)
    exc = tb.excitation_input(plant, block.force_n)
    ref = tb.references(block.shaft_angle_rad)
    ctrl = tb.controller(plant.drive_limits)
    ctrl.arm_watchdog(1.0)
    out = [
        loop.run(b - a, excitation=exc[a * div : b * div], reference=ref[a:b], controller=ctrl)
        for a, b in itertools.pairwise(cuts)
    ]
    return out


@pytest.mark.parametrize("kind", ["prandtl-ishlinskii", "bouc-wen"])
def test_compiled_equals_python_with_stacks_in_chunks(kind):
    scene = load_scene(REPO / "scenes" / "gearbox_mesh.toml", [*SHORT, *HYST, ("actuators.hysteresis", kind)])
    tb = Testbed(scene)
    compiled, python = _loop_runs(tb, "compiled"), _loop_runs(tb, "python")
    for a, b in zip(compiled, python, strict=True):
        for name in ("error", "drive", "stack"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
    one = _loop_runs(tb, "compiled", cuts=(0, 700))[0]
    assert np.array_equal(np.concatenate([r.stack for r in compiled]), one.stack)  # chunked = one-shot
    stack = np.concatenate([r.stack for r in compiled]).reshape(700, 4, N_REC)
    assert np.mean(stack[:, :, R_LIMITED]) > 0  # the current limit acts in this case


def test_a_stack_model_that_changes_nothing_is_the_loop_without_one():
    base = load_scene(REPO / "scenes" / "gearbox_mesh.toml", SHORT)
    same = load_scene(
        REPO / "scenes" / "gearbox_mesh.toml",
        [*SHORT, ("actuators.amplifier", "limited"), ("actuators.current_limit_a", 1e4)],
    )
    assert Testbed(base).loop(Testbed(base).plant(settle=False)).stacks is None
    a, b = Testbed(base).run(), Testbed(same).run()
    assert b.stack.shape[0] == a.n_samples and a.stack.shape[0] == 0
    assert np.array_equal(a.error, b.error) and np.array_equal(a.drive, b.drive)
    # and the electrical effort of the ideal amplifier, from the drive, is the stack record's
    M = len(a.actuator_names)
    ra = electrical.from_drive(a.drive, 2, 1.0 / a.physics_hz, a.actuator_poles_s, a.actuator_ranges_v, 3e-6, a.n_off)
    rb = electrical.from_record(b.stack, M, b.n_off, limited=False)
    for k in ("current_rms_a", "current_peak_a", "stack_v_rms", "reactive_power_va"):
        assert np.allclose(ra[k], rb[k], rtol=1e-9, atol=1e-15), k


@pytest.mark.parametrize(
    ("key", "value", "says"),
    [
        ("width", -0.1, "actuators.width = -0.1"),
        ("width", 1.0, "actuators.width = 1.0"),
        ("capacitance_uf", 0.0, "actuators.capacitance_uf = 0.0"),
        ("current_limit_a", 0.0, "actuators.current_limit_a = 0.0"),
        ("hysteresis", "preisach", "actuators.hysteresis = 'preisach'"),
        ("amplifier", "class-d", "actuators.amplifier = 'class-d'"),
    ],
)
def test_bad_actuator_settings_are_one_line_errors(key, value, says):
    kind = [] if key == "hysteresis" else [("actuators.hysteresis", "bouc-wen")]
    with pytest.raises(SceneError) as err:
        load_scene(REPO / "scenes" / "gearbox_mesh.toml", [*kind, (f"actuators.{key}", value)])
    msg = str(err.value)
    assert says in msg and "\n" not in msg


def test_a_run_reports_the_lines_the_stacks_make_and_its_electrical_effort():
    """A short gearbox_hysteresis run: 4xGM and 5xGM (above the mesh's three harmonics, under Nyquist) are
    reported as the stacks' own lines, well above the noise floor they sit at without hysteresis; the
    electrical effort carries the amplifier's limit; the compensator's identification is in the summary."""
    from mslms.testbed.evaluate import summarize

    short = [("sim.settle_s", 0.1), ("sim.off_s", 0.2), ("sim.on_s", 0.4), ("identification.duration_s", 0.3)]

    def made(extra):
        s = summarize(Testbed(load_scene(REPO / "scenes" / "gearbox_hysteresis.toml", short + extra)).run())
        lines = {d["label"]: max(d["re_passive_1xgm_db"].values()) for d in s["actuators"]["made_lines"]}
        return s, lines

    s, hyst = made([])
    assert set(hyst) == {"4xGM", "5xGM"}
    el = s["effort"]["electrical"]
    assert el["current_limit_a"] == 2.0 and max(el["current_peak_a"]) <= 2.0 + 1e-9 and el["limited_fraction"]
    # on an ideal amplifier (its current limit makes such lines too): Bouc-Wen stacks against linear ones (a
    # creep too small to matter keeps the stack model, and the report, on)
    ideal = [("actuators.amplifier", "ideal")]
    _, bw = made(ideal)
    _, linear = made([*ideal, ("actuators.hysteresis", "none"), ("actuators.creep", 1e-9)])
    assert all(bw[k] > linear[k] + 10.0 for k in bw)  # the hysteresis makes them
    s, _ = made([("controller.compensation", "inverse")])
    comp = s["actuators"]["compensation"]
    assert comp["compensated_residual"] < 0.5 * comp["uncompensated_residual"]
