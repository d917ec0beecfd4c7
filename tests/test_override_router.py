"""One override router for every command (:func:`mslms.testbed.scene.scene_from_mapping`): each key the scene's
``[controller]`` section accepts, and each parameter of the controller that runs, reaches the resolved scene
whichever command parses the ``--set``, with ``--controller`` and with the scene's own controller; a bad key
exits 2 with one line naming the key and the valid ones.

Nothing simulates: each command goes through ``mslms.cli.main`` and is stopped where it hands its resolved
scene to the library (the run, the comparison, the identification, the measurement, the design, the viewer,
the sweep's execution).
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import pytest

from mslms.cli import main
from mslms.control import CONTROLLERS
from mslms.testbed.scene import CONTROLLER_KEYS, ControllerSection, is_controller_parameter, load_scene

REPO = Path(__file__).resolve().parents[1]
BENCH = str(REPO / "scenes" / "bench_strut.toml")
COMMANDS = ("run", "compare", "transmissibility", "identify", "design", "view", "sweep")
#: the controller each command is given by name (``design`` takes MPSMC-family controllers only; ``identify``
#: identifies the path, whichever controller runs, and takes none)
NAMED = {"design": "mpsm-lms", "identify": None} | {c: "fxlms" for c in COMMANDS if c not in ("design", "identify")}
#: keys whose test value is valid only with another key set too (the online identification's own rule)
COMPANIONS = {"online_refit_weights": {"online_refit": True}, "online_normalise_step": {"online_refit": True}}


class _Stop(Exception):
    """Raised where a command hands its scene over; not a ValueError, so ``main`` lets it through."""

    def __init__(self, scene):
        super().__init__("stopped before any simulation")
        self.scene = scene


@pytest.fixture
def stops(monkeypatch):
    """Each command stopped at its first step after the scene is resolved, with the scene it would run."""
    import mslms.study.runner
    import mslms.testbed.design
    import mslms.testbed.transmissibility
    import mslms.viz.app
    from mslms.testbed.testbed import Testbed

    def stop(scene):
        raise _Stop(scene)

    monkeypatch.setattr(Testbed, "run", lambda self, **kw: stop(self.scene))
    monkeypatch.setattr(Testbed, "identify_and_linearize", lambda self: stop(self.scene))
    # compare: the base scene and, per name, the scene it runs (what Testbed.compare builds first)
    monkeypatch.setattr(
        Testbed,
        "compare",
        lambda self, names, **kw: stop({None: self.scene} | {n: self.with_controller(n).scene for n in names}),
    )
    monkeypatch.setattr(mslms.testbed.transmissibility, "measure", lambda scene, **kw: stop(scene))
    monkeypatch.setattr(mslms.testbed.design, "design_scene", lambda scene, **kw: stop(scene))
    monkeypatch.setattr(mslms.viz.app, "run_view", lambda *a, **kw: stop(kw["scene"]))
    validate = mslms.study.runner.validate
    monkeypatch.setattr(mslms.study.runner, "validate", lambda *a: stop(validate(*a)[0]))


def _argv(command: str, controller: str | None, sets: dict, out: Path) -> list[str]:
    """``mslms COMMAND BENCH ...`` with ``controller`` chosen (None: the scene's own) and ``sets`` as --set."""
    argv = [command, BENCH] + ([] if command == "view" else ["--out", str(out)])  # the viewer writes nothing
    for k, v in sets.items():
        argv += ["--set", f"{k}={_toml(v)}"]
    if command == "compare":
        argv += ["--controllers", controller or "off"]
    elif command == "sweep":
        argv += ["--controllers", controller] if controller else ["--grid", "sim.seed=0"]
    elif controller is not None:
        argv += ["--controller", controller]
    elif command == "design":  # the bench's own controller is fxlms, which has no MPSMC feedback to design
        argv = [*argv[:2], "--set", "controller.name=mpsm-lms", *argv[2:]]  # first: a key under test wins
    if command == "view":
        argv += ["--port", "0"]
    return argv


def _toml(v) -> str:
    return ("true" if v else "false") if isinstance(v, bool) else repr(v) if isinstance(v, str) else str(v)


def _resolved(command: str, controller: str | None, sets: dict, out: Path):
    """The scene ``command`` would run with ``controller`` (for ``compare``: the run of that name)."""
    with pytest.raises(_Stop) as stopped:
        main(_argv(command, controller, sets, out))
    scene = stopped.value.scene
    return scene[controller] if command == "compare" else scene


def _section_value(key: str):
    """A valid value of ``controller.KEY`` that is not its default, from the section's own definition."""
    default = getattr(ControllerSection(), key)
    if key == "name":
        return "mpsm-lms"  # takes the bench's taps and mu, and `design` accepts it
    if key in ControllerSection.CHOICES:
        return next(c for c in ControllerSection.CHOICES[key] if c != default)
    if isinstance(default, bool):
        return not default
    if isinstance(default, int):
        return default + 1
    if isinstance(default, float):
        return 2.0 * default if default else 1.0
    raise AssertionError(f"controller.{key} ({type(default).__name__}): give this test a value for it")


def _param_value(spec: dict):
    """A valid value of a controller parameter that is not its default, from its spec (range, choices)."""
    d = spec["default"]
    if "choices" in spec:
        return next(c for c in spec["choices"] if c != d)
    if isinstance(d, bool):
        return not d
    if isinstance(d, int):
        return d + 1
    v = 2.0 * d if d else (0.5 * spec["high"] if spec["high"] else 1.0)
    return (d + spec["high"]) / 2 if spec["high"] is not None and v >= spec["high"] else v


def _params(name: str) -> list[tuple[str, object]]:
    """The parameters of controller ``name`` that are not section keys, each with a test value."""
    return [(s["name"], _param_value(s)) for s in CONTROLLERS[name].Params.specs() if s["name"] not in CONTROLLER_KEYS]


def test_the_section_keys_come_from_the_section():
    assert set(CONTROLLER_KEYS) == {f.name for f in fields(ControllerSection)} - {"params", "tuning"}
    assert {"online_path", "online_refit_work", "limit_v", "reference_filter"} <= set(CONTROLLER_KEYS)
    assert not any(is_controller_parameter(f"controller.{k}") for k in CONTROLLER_KEYS)
    assert is_controller_parameter("controller.mu") and not is_controller_parameter("controller.tuning.nlms.mu")
    assert not is_controller_parameter("sim.mu") and not is_controller_parameter("controller.tuning")
    for key in CONTROLLER_KEYS:  # every test value is valid on its own (with its companions)
        load_scene(BENCH, [(f"controller.{key}", _section_value(key)), *_companions(key)])


def _companions(key: str) -> list[tuple[str, object]]:
    return [(f"controller.{k}", v) for k, v in COMPANIONS.get(key, {}).items()]


@pytest.mark.parametrize("key", CONTROLLER_KEYS)
@pytest.mark.parametrize("named", [False, True], ids=["scene_controller", "named_controller"])
@pytest.mark.parametrize("command", COMMANDS)
def test_every_section_key_lands_in_the_resolved_scene(command, named, key, stops, tmp_path):
    if named and NAMED[command] is None:
        pytest.skip(f"{command} takes no --controller")
    controller = NAMED[command] if named else None
    value = _section_value(key)
    sets = {f"controller.{key}": value} | {f"controller.{k}": v for k, v in COMPANIONS.get(key, {}).items()}
    scene = _resolved(command, controller, sets, tmp_path / "out")
    if key == "name" and controller is not None:
        assert scene.controller.name == controller  # the controller named on the command line wins
    else:
        assert getattr(scene.controller, key) == value
        assert scene.to_dict()["controller"][key] == value
    if controller is not None:
        assert scene.controller.name == controller


@pytest.mark.parametrize("controller", ["fxlms", "mpsm-lms"])
@pytest.mark.parametrize("command", COMMANDS)
def test_every_parameter_of_the_controller_lands_in_the_resolved_scene(command, controller, stops, tmp_path):
    if command == "design" and controller == "fxlms":
        pytest.skip("design takes MPSMC-family controllers only")
    if command == "identify" and controller != "fxlms":
        pytest.skip("identify takes no --controller: the scene's own (fxlms) only")
    params = _params(controller)
    assert params
    CONTROLLERS[controller].Params(**dict(params))  # the test values are valid
    if command == "compare":  # compare runs the scene's controller's parameters, the others' tuning tables
        prefix = "controller." if controller == "fxlms" else f"controller.tuning.{controller}."
    else:
        prefix = "controller."
    given = None if command == "identify" else controller
    scene = _resolved(command, given, {prefix + k: v for k, v in params}, tmp_path / "out")
    assert scene.controller.name == controller
    for k, v in params:
        assert scene.controller.params[k] == v, k


@pytest.mark.parametrize("command", ["run", "compare", "design", "view", "sweep", "transmissibility", "identify"])
def test_the_online_path_example_is_accepted_by_every_command(command, stops, tmp_path):
    """``mslms run scenes/bench_strut.toml --controller fxlms --set controller.online_path=cleaned`` (it once
    exited 2 while ``mslms sweep`` took the key)."""
    controller = NAMED[command]
    sets = {"controller.online_path": "cleaned"}
    scene = _resolved(command, controller, sets, tmp_path / "out")
    assert scene.controller.online_path == "cleaned"
    assert scene.controller.name == (controller or "fxlms")
    assert scene.controller.params == load_scene(BENCH, [], controller).controller.params


@pytest.mark.parametrize("command", COMMANDS)
def test_an_unknown_key_exits_2_with_one_line_naming_it_and_the_valid_keys(command, stops, tmp_path, capsys):
    controller = None if command == "compare" else NAMED[command]  # compare: the scene's controller's keys
    rc = main(_argv(command, controller, {"controller.bogus": 1}, tmp_path / "out"))
    cap = capsys.readouterr()
    assert rc == 2
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mslms: error: "), cap.err
    assert "Traceback" not in cap.err + cap.out
    line = lines[0]
    assert "controller.bogus = 1" in line
    valid = [k.strip() for k in line.partition("; valid: ")[2].split(",")]
    expected = controller or ("mpsm-lms" if command == "design" else "fxlms")
    assert f"for controller {expected!r}" in line
    assert set(CONTROLLER_KEYS) <= set(valid) and {k for k, _ in _params(expected)} <= set(valid)
    assert len(valid) == len(set(valid))  # each valid key once (reference_filter is a section key and a parameter)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", COMMANDS)
def test_a_bad_section_value_exits_2_with_one_line_naming_key_value_and_choices(command, stops, tmp_path, capsys):
    controller = NAMED[command]
    rc = main(_argv(command, controller, {"controller.online_path": "sometimes"}, tmp_path / "out"))
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "\n" not in err and "Traceback" not in err
    assert "controller.online_path = 'sometimes'" in err and "off or eriksson or cleaned" in err


def test_a_named_controller_s_parameter_beats_its_tuning_table(stops, tmp_path):
    """``--controller mpsm-lms --set controller.lam=X``: X, not the scene's ``[controller.tuning.mpsm-lms]``
    lam, in every command that takes --controller (transmissibility once re-applied the tuning table)."""
    tuned = load_scene(BENCH, [], "mpsm-lms").controller.params["lam"]
    for command in ("run", "transmissibility", "design", "view", "sweep"):
        scene = _resolved(command, "mpsm-lms", {"controller.lam": 7.5}, tmp_path / command)
        assert scene.controller.params["lam"] == 7.5 != tuned, command
