"""Scene files -> validated frozen dataclasses (docs: README, Scenes): strict loading, overrides through the same
validation, lossless ``to_dict`` round trip, ``with_controller`` parameter hand-over.

No MuJoCo run here: these tests only parse and validate.
"""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from dataclasses import fields
from pathlib import Path

import pytest

from mslms.control import CONTROLLERS
from mslms.testbed.scene import SECTIONS, Scene, SceneError, load_scene, scene_from_mapping

REPO = Path(__file__).resolve().parents[1]
SCENES = sorted((REPO / "scenes").glob("*.toml"))
BENCH = REPO / "scenes" / "bench_strut.toml"


def _err(path, overrides) -> str:
    with pytest.raises(SceneError) as info:
        load_scene(path, overrides)
    return str(info.value)


def _write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


# ---- every shipped scene ---------------------------------------------------------------------------------
def test_there_are_scenes():
    assert len(SCENES) >= 2 and BENCH in SCENES


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.stem)
def test_every_scene_loads(path):
    s = load_scene(path)
    assert isinstance(s, Scene)
    assert dataclasses.is_dataclass(s)
    assert s.model_path().exists(), s.model_path()
    assert s.name
    # every section is the frozen dataclass of its name
    for name, cls in SECTIONS.items():
        assert isinstance(getattr(s, name), cls)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.sim.seed = 99  # type: ignore[misc]
    # the tuning tables name real controllers with real parameters
    for cname, params in s.controller.tuning.items():
        assert cname in CONTROLLERS
        assert set(params) <= {f.name for f in fields(CONTROLLERS[cname].Params)}


# ---- unknown sections and keys ---------------------------------------------------------------------------
def test_unknown_section_in_file_names_file_and_valid_sections(tmp_path):
    p = _write(tmp_path, '[scene]\nname = "x"\n[simulation]\noff_s = 0.1\n')
    msg = _err(p, None)
    assert str(p) in msg and "simulation" in msg
    for s in SECTIONS:
        assert s in msg


def test_unknown_key_in_file_names_file_key_and_valid_keys(tmp_path):
    p = _write(tmp_path, "[sim]\noff_s = 0.1\nof_s = 0.2\n")
    msg = _err(p, None)
    assert str(p) in msg and "sim.of_s" in msg
    for f in fields(SECTIONS["sim"]):
        assert f.name in msg


def test_unknown_key_in_scene_head(tmp_path):
    p = _write(tmp_path, '[scene]\nname = "x"\nauthor = "me"\n')
    msg = _err(p, None)
    assert str(p) in msg and "author" in msg and "name" in msg and "description" in msg


@pytest.mark.parametrize("section", [s for s in SECTIONS if s != "controller"])
def test_unknown_key_every_section(section):
    msg = _err(BENCH, [(f"{section}.no_such_key", 1.0)])
    assert str(BENCH) in msg and f"{section}.no_such_key" in msg
    for f in fields(SECTIONS[section]):
        if f.name not in ("params", "tuning"):
            assert f.name in msg


def test_section_must_be_a_table(tmp_path):
    p = _write(tmp_path, "sim = 3\n")
    msg = _err(p, None)
    assert str(p) in msg and "sim" in msg


def test_missing_file_and_bad_toml(tmp_path):
    msg = _err(tmp_path / "nope.toml", None)
    assert "nope.toml" in msg
    p = _write(tmp_path, "[sim\noff_s = \n")
    msg = _err(p, None)
    assert str(p) in msg


# ---- types ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "key, value",
    [
        ("sim.off_s", "0.1"),  # string for a float
        ("sim.off_s", True),  # bool is not a number
        ("sim.off_s", float("nan")),
        ("sim.off_s", float("inf")),
        ("sim.control_divider", 2.0),  # float for an int
        ("sim.control_divider", "2"),
        ("sim.control_divider", True),  # bool is not an int
        ("sim.seed", 1.5),
        ("reference.quadrature", 1),  # int for a bool
        ("reference.quadrature", "true"),
        ("plant.model", 3),  # int for a string
        ("plant.actuators", "piezo"),  # string for a list
        ("plant.actuators", [1]),  # list of the wrong type
        ("reference.harmonics", [1.0]),
        ("excitation.harmonic_amplitudes_n", ["200"]),
    ],
)
def test_wrong_type_is_rejected_naming_the_key(key, value):
    msg = _err(BENCH, [(key, value)])
    assert str(BENCH) in msg and key in msg


def test_int_is_accepted_for_float():
    s = load_scene(BENCH, [("sim.off_s", 1)])
    assert s.sim.off_s == 1.0 and isinstance(s.sim.off_s, float)


# ---- ranges --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "key, value",
    [
        ("sim.control_divider", 0),
        ("sim.control_divider", -2),
        ("sim.record_divider", 0),
        ("sim.off_s", 0.0),
        ("sim.on_s", -1.0),
        ("sim.settle_s", -0.1),
        ("sensing.noise_rms", -1.0),
        ("sensing.antialias_hz", -5.0),
        ("sensing.delay_samples", -1),
        ("excitation.speed", "warp"),
        ("plant.mass_scale", 0.0),
        ("plant.stiffness_scale", -1.0),
        ("plant.actuators", []),
        ("plant.excitation_gains", [1.0, 2.0]),  # one per channel
        ("reference.harmonics", [0]),
        ("controller.structure", "anarchic"),
        ("controller.limit_v", -1.0),
        ("identification.duration_s", 0.0),
        ("identification.fir_taps", 0),
        ("identification.holdout", 1.0),
        ("transmissibility.nperseg", 8),
    ],
)
def test_out_of_range_is_rejected_naming_key_and_value(key, value):
    msg = _err(BENCH, [(key, value)])
    assert str(BENCH) in msg and key in msg


def test_speed_message_lists_valid_speeds():
    msg = _err(BENCH, [("excitation.speed", "warp")])
    assert "warp" in msg
    for v in ("constant", "ramp", "drift"):
        assert v in msg


def test_ramp_needs_an_end_speed():
    msg = _err(BENCH, [("excitation.speed", "ramp"), ("excitation.end_shaft_hz", 0.0)])
    assert "end_shaft_hz" in msg


@pytest.mark.parametrize(
    "key, value",
    [
        ("controller.mu", -1.0),
        ("controller.mu", 0.0),
        ("controller.taps", 0),
        ("controller.taps", 2.5),
        ("controller.mu", "big"),
    ],
)
def test_controller_param_out_of_range_names_the_param(key, value):
    msg = _err(BENCH, [(key, value)])
    assert str(BENCH) in msg and key.split(".")[1] in msg


# ---- controllers ---------------------------------------------------------------------------------------
def test_unknown_controller_lists_the_valid_ones():
    msg = _err(BENCH, [("controller.name", "bogus")])
    assert str(BENCH) in msg and "bogus" in msg and "off" in msg
    for name in CONTROLLERS:
        assert name in msg


def test_param_not_valid_for_that_controller():
    # lam is an MPSMC parameter, not an FxLMS one
    msg = _err(BENCH, [("controller.lam", 10.0)])
    assert str(BENCH) in msg and "lam" in msg and "fxlms" in msg
    for f in fields(CONTROLLERS["fxlms"].Params):
        assert f.name in msg


def test_param_valid_for_another_controller_is_accepted_there(tmp_path):
    p = _write(
        tmp_path,
        '[plant]\nmodel = "models/bench_strut.xml"\nactuators = ["piezo"]\n'
        'error_sensors = ["foot_force:z"]\nmonitor_sensors = []\n'
        'excitation_channels = ["mesh_force"]\nexcitation_gains = [1.0]\n'
        '[controller]\nname = "mpsmc"\nlam = 10.0\n',
    )
    s = load_scene(p)
    assert s.controller.name == "mpsmc" and s.controller.params == {"lam": 10.0}


def test_off_takes_no_parameters():
    msg = _err(BENCH, [("controller.name", "off")])  # the bench file has taps and mu
    assert "off" in msg and "mu" in msg


def test_tuning_for_unknown_controller_lists_valid():
    msg = _err(BENCH, [("controller.tuning", {"bogus": {"mu": 1e-6}})])
    assert str(BENCH) in msg and "bogus" in msg
    for name in CONTROLLERS:
        assert name in msg


def test_tuning_with_unknown_key_lists_valid_keys():
    msg = _err(BENCH, [("controller.tuning", {"sm-lms1": {"gamma": 1.0}})])
    assert str(BENCH) in msg and "sm-lms1" in msg and "gamma" in msg
    for f in fields(CONTROLLERS["sm-lms1"].Params):
        assert f.name in msg


def test_tuning_value_out_of_range_names_it():
    msg = _err(BENCH, [("controller.tuning", {"lms": {"mu": -1.0}})])
    assert "lms" in msg and "mu" in msg


def test_tuning_in_file_is_checked(tmp_path):
    text = BENCH.read_text() + "\n[controller.tuning.nlms]\nlam = 3.0\n"
    p = _write(tmp_path, text)
    msg = _err(p, None)
    assert str(p) in msg and "nlms" in msg and "lam" in msg


# ---- overrides -------------------------------------------------------------------------------------------
def test_overrides_are_applied():
    s = load_scene(BENCH, [("sim.off_s", 0.1), ("controller.mu", 1e-6), ("sensing.delay_samples", 2)])
    assert s.sim.off_s == 0.1 and s.controller.params["mu"] == 1e-6 and s.sensing.delay_samples == 2
    base = load_scene(BENCH)
    assert s != base
    assert s.sim.on_s == base.sim.on_s  # everything else untouched


def test_override_of_unknown_section_or_malformed_key():
    for key in ("simulation.off_s", "off_s", "sim."):
        msg = _err(BENCH, [(key, 0.1)])
        assert str(BENCH) in msg and key in msg


def test_overrides_do_not_touch_the_caller_mapping():
    data = {"sim": {"off_s": 0.2}}
    before = copy.deepcopy(data)
    scene_from_mapping(data, "<x>", [("sim.off_s", 0.3), ("sensing.delay_samples", 0)])
    assert data == before


# ---- round trip ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.stem)
def test_to_dict_round_trips_to_an_equal_scene(path):
    """The resolved scene saved with every result must load back as the same scene."""
    s = load_scene(path)
    assert scene_from_mapping(s.to_dict(), s.path) == s


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.stem)
def test_to_dict_round_trip_without_the_path_entry(path):
    """Everything but the informational ``scene.path`` round-trips (frozen dataclass equality)."""
    s = load_scene(path)
    d = s.to_dict()
    d["scene"].pop("path", None)
    s2 = scene_from_mapping(d, s.path)
    assert s2 == s
    assert s2.to_dict() == s.to_dict()


def test_round_trip_keeps_overrides_and_tuning():
    s = load_scene(BENCH, [("controller.name", "sm-lms2"), ("controller.gain", 1.5), ("sim.seed", 17)])
    d = s.to_dict()
    d["scene"].pop("path", None)
    s2 = scene_from_mapping(d, s.path)
    assert s2 == s
    assert s2.controller.params["gain"] == 1.5 and s2.sim.seed == 17
    assert s2.controller.tuning == s.controller.tuning and s2.controller.tuning


# ---- with_controller -----------------------------------------------------------------------------------
def test_with_controller_keeps_valid_params_and_applies_tuning():
    s = load_scene(BENCH)
    assert s.controller.params == {"taps": 2, "mu": 3e-6}
    tuning = s.controller.tuning
    for name, cls in CONTROLLERS.items():
        w = s.with_controller(name)
        valid = {f.name for f in fields(cls.Params)}
        expect = {k: v for k, v in s.controller.params.items() if k in valid} | tuning.get(name, {})
        assert w.controller.name == name
        assert w.controller.params == expect, name
        assert set(w.controller.params) <= valid
        assert w.controller.tuning == tuning
        # everything but the controller is the same scene
        for f in fields(Scene):
            if f.name != "controller":
                assert getattr(w, f.name) == getattr(s, f.name)
    # the explicit cases of the bench file
    assert s.with_controller("mpsmc").controller.params == {"lam": 10.0}  # taps, mu dropped
    tuned = tomllib.loads((REPO / "scenes" / "bench_strut.toml").read_text())["controller"]["tuning"]["sm-lms1"]["mu"]
    assert s.with_controller("sm-lms1").controller.params == {"taps": 2, "mu": tuned}  # tuning wins
    assert s.with_controller("off").controller.params == {}


def test_with_controller_explicit_params_win_and_are_validated():
    s = load_scene(BENCH)
    w = s.with_controller("sm-lms1", mu=1e-7)
    assert w.controller.params["mu"] == 1e-7
    with pytest.raises(SceneError) as info:
        s.with_controller("fxlms", mu=-1.0)
    assert "mu" in str(info.value)
    with pytest.raises(SceneError):
        s.with_controller("fxlms", lam=1.0)


def test_with_controller_unknown_name_lists_valid():
    s = load_scene(BENCH)
    with pytest.raises(ValueError) as info:
        s.with_controller("bogus")
    for name in CONTROLLERS:
        assert name in str(info.value)


# ---- reference.all_lines and [variants.NAME] -------------------------------------------------------------
def _lines_oracle(teeth: int, harmonics: int, sideband_orders: int) -> set[float]:
    """Every line of a mesh with ``harmonics`` harmonics, each with sidebands ±1..``sideband_orders``."""
    return {float(k * teeth + p) for k in range(1, harmonics + 1) for p in range(-sideband_orders, sideband_orders + 1)}


def test_all_lines_references_every_mesh_line_as_a_shaft_order():
    """gearbox_mesh: 3 harmonics of 31 teeth, AM to the 1st order and FM 0.1 rad (its 2nd Bessel sideband,
    J2(0.1) = 1.2e-3 of J0, is the last above 1e-3): sidebands ±1 and ±2, 15 lines; realistic adds AM of the 2nd
    order and ±3 (21 lines).  The listed references stay first, in their order."""
    mesh = load_scene(REPO / "scenes" / "gearbox_mesh.toml", [("reference.all_lines", True)])
    assert mesh.reference_orders[:3] == (31.0, 62.0, 93.0)
    assert set(mesh.reference_orders) == _lines_oracle(31, 3, 2) and len(mesh.reference_orders) == 15
    real = load_scene(REPO / "scenes" / "gearbox_realistic.toml", [("reference.all_lines", True)])
    assert set(real.reference_orders) == _lines_oracle(31, 3, 3) and len(real.reference_orders) == 21
    plain = load_scene(REPO / "scenes" / "gearbox_mesh.toml")
    assert plain.reference_orders == (31.0, 62.0, 93.0)


def test_a_variant_runs_by_its_name_with_its_overrides():
    scene = load_scene(REPO / "scenes" / "gearbox_realistic.toml")
    assert [v.name for v in scene.variants] == ["fxlms-all"]
    v = scene.with_controller("fxlms-all")
    assert v.controller.name == "fxlms" and v.controller.params["mu"] == 0.002
    assert v.reference.all_lines and len(v.reference_orders) == 21
    assert v.plant == scene.plant and v.excitation == scene.excitation  # it shares the plant and the path
    routed = load_scene(REPO / "scenes" / "gearbox_realistic.toml", [("controller.mu", 0.001)], "fxlms-all")
    assert routed.controller.params["mu"] == 0.001  # the command line wins over the variant
    again = scene_from_mapping(v.to_dict())  # a saved scene.json keeps the variants
    assert again.variants == scene.variants


@pytest.mark.parametrize(
    "table, match",
    [
        ({"controller": "fxlms", "plant.mass_scale": 1.2}, "section one of reference, controller"),
        ({"controller": "nope"}, r"variants.x.controller = 'nope' is invalid"),
        ({"controller": "fxlms", "controller.nonsense": 1}, "unknown key controller.nonsense"),
        ({"controller": "fxlms", "reference.all_lines": 3}, "reference.all_lines = 3 must be true or false"),
    ],
)
def test_a_bad_variant_fails_at_load_naming_it(table, match):
    data = tomllib.loads((REPO / "scenes" / "gearbox_mesh.toml").read_text())
    data["variants"] = {"x": table}
    with pytest.raises(SceneError, match=match):
        scene_from_mapping(data, "s.toml")


def test_a_variant_may_not_take_a_controllers_name():
    data = tomllib.loads((REPO / "scenes" / "gearbox_mesh.toml").read_text())
    data["variants"] = {"fxlms": {"controller": "fxlms"}}
    with pytest.raises(SceneError, match="must not be a controller's"):
        scene_from_mapping(data, "s.toml")


@pytest.mark.parametrize(
    "sets, match",
    [
        ([("excitation.accessory_hz", [700.0])], r"excitation.accessory_n = \[\] is invalid; must be one amplitude"),
        ([("excitation.accessory_hz", [-5.0]), ("excitation.accessory_n", [1.0])], "accessory_hz = \\[-5.0\\]"),
        ([("excitation.accessory_hz", [700.0]), ("excitation.accessory_n", [-1.0])], "amplitudes >= 0 N"),
    ],
)
def test_bad_accessory_lines_are_one_line_errors_naming_the_key(sets, match):
    with pytest.raises(SceneError, match=match):
        load_scene(REPO / "scenes" / "gearbox_mesh.toml", sets)
