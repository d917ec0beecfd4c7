"""The viewer: pure conversion functions, the simulation thread, the server in process, the websocket
protocol, and a real (headless Chromium) browser.

The browser test skips only when the ``chromium-headless-shell`` binary is absent (CI installs it with
``apt-get install -y chromium-headless-shell`` and ``pip install playwright``; never ``playwright install``).
"""

from __future__ import annotations

import asyncio
import shutil
import socket
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest

viser = pytest.importorskip("viser")

from mslms.testbed.scene import load_scene  # noqa: E402
from mslms.viz import convert as cv  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "scenes" / "gearbox_mesh.toml"
CHROMIUM = shutil.which("chromium-headless-shell") or (
    "/usr/lib/chromium/chromium-headless-shell" if Path("/usr/lib/chromium/chromium-headless-shell").exists() else None
)


def close(a, b, tol=1e-9):
    """Elementwise |a - b| <= tol (1 + |b|), and no NaN anywhere."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert np.all(np.isfinite(a)) and np.all(np.isfinite(b)), (a, b)
    assert np.all(np.abs(a - b) <= tol * (1 + np.abs(b))), (a, b)


def same_rotation(q1, q2, tol=1e-9):
    close(cv.quat_to_mat(q1), cv.quat_to_mat(q2), tol)


# ---- pure conversion -----------------------------------------------------------------------------------

ALL_TYPES_XML = """
<mujoco>
  <asset><mesh name="tet" vertex="0 0 0  1 0 0  0 1 0  0 0 1"/></asset>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1"/>
    <body name="b" pos="0.1 0.2 0.3" euler="0.3 0.2 0.1">
      <freejoint/>
      <geom name="box" type="box" size="0.1 0.2 0.3" pos="0.1 0 0"/>
      <geom name="cyl" type="cylinder" fromto="0 0 0 0.2 0.1 0.3" size="0.05"/>
      <geom name="cap" type="capsule" size="0.05 0.2" euler="0.5 0 0"/>
      <geom name="sph" type="sphere" size="0.07"/>
      <geom name="ell" type="ellipsoid" size="0.1 0.2 0.05"/>
      <geom name="msh" type="mesh" mesh="tet"/>
      <site name="s1" pos="0.3 0 0"/>
    </body>
    <site name="s0" pos="0 0 1"/>
  </worldbody>
  <tendon><spatial name="t"><site site="s0"/><site site="s1"/></spatial></tendon>
</mujoco>
"""


@pytest.fixture(scope="module")
def toy():
    m = mujoco.MjModel.from_xml_string(ALL_TYPES_XML)
    d = mujoco.MjData(m)
    d.qvel[:] = [0.3, -0.2, 0.1, 1.0, -2.0, 0.5]
    mujoco.mj_step(m, d, nstep=50)
    mujoco.mj_forward(m, d)
    return m, d


def test_every_geom_type_has_a_mesh_of_its_size(toy):
    m, _ = toy
    specs = cv.geom_specs(m)
    assert [s.name for s in specs] == [m.geom(i).name for i in range(m.ngeom)]
    assert {s.kind for s in specs} == {"plane", "box", "cylinder", "capsule", "sphere", "ellipsoid", "mesh"}
    for s in specs:
        v, f = cv.geom_mesh(s, m)
        assert v.ndim == 2 and v.shape[1] == 3 and f.shape[1] == 3 and f.max() < len(v)
        ext = v.max(axis=0) - v.min(axis=0)
        sx, sy, sz = s.size
        expect = {
            "box": (2 * sx, 2 * sy, 2 * sz),
            "cylinder": (2 * sx, 2 * sx, 2 * sy),
            "capsule": (2 * sx, 2 * sx, 2 * sy + 2 * sx),
            "sphere": (2 * sx,) * 3,
            "ellipsoid": (2 * sx, 2 * sy, 2 * sz),
            "plane": (2 * sx, 2 * sy, 1e-3),
        }.get(s.kind)
        if expect is not None:
            close(ext, expect, 2e-2)


def test_geom_and_site_poses_follow_mujoco(toy):
    m, d = toy
    specs = cv.geom_specs(m)
    pos, quat = cv.geom_world_poses(m, specs, d.xpos, d.xquat)
    close(pos, d.geom_xpos, 1e-9)
    close(cv.quat_to_mat(quat), d.geom_xmat.reshape(-1, 3, 3), 1e-9)
    (t,) = cv.tendon_specs(m)
    close(cv.tendon_endpoints(m, t, d.xpos, d.xquat), d.site_xpos[list(t.site_ids)], 1e-9)
    a, b = cv.tendon_segments(m, [t], d.xpos, d.xquat)
    c, q, length = cv.cylinders_between(a, b)
    close(length, [d.ten_length[0]], 1e-9)
    ends = c[0] + np.array([cv.quat_rotate(q[0], [0, 0, s * length[0] / 2]) for s in (-1, 1)])
    close(ends, [a[0], b[0]], 1e-9)
    c1, q1, l1 = cv.cylinder_between(a[0], b[0])
    close(c1, c[0]), close(l1, length[0]), same_rotation(q1, q[0])


def test_cylinder_between_any_direction():
    rng = np.random.default_rng(0)
    dirs = np.vstack([rng.standard_normal((50, 3)), [[0, 0, 1], [0, 0, -1], [1e-9, 0, -1]]])
    for d in dirs:
        p0 = rng.standard_normal(3)
        _, q, length = cv.cylinder_between(p0, p0 + d)
        close(cv.quat_rotate(q, [0, 0, length]), d, 1e-7)


def test_exaggeration_about_the_settled_pose():
    rng = np.random.default_rng(1)
    x0 = rng.standard_normal((3, 3))
    q0 = rng.standard_normal((3, 4))
    q0 /= np.linalg.norm(q0, axis=1, keepdims=True)
    axis = rng.standard_normal((3, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = np.array([1e-6, 2e-5, 3e-7])
    dq = np.concatenate([np.cos(angle / 2)[:, None], np.sin(angle / 2)[:, None] * axis], axis=1)
    x = x0 + 1e-6 * rng.standard_normal((3, 3))
    q = cv.quat_mul(q0, dq)
    p1, r1 = cv.exaggerate_poses(x, q, x0, q0, 1.0)
    close(p1, x), same_rotation(r1, q)
    for k in (10.0, 1e3, 1e5):
        pk, rk = cv.exaggerate_poses(x, q, x0, q0, k)
        close(pk - x0, k * (x - x0), 1e-9)
        want = np.concatenate([np.cos(k * angle / 2)[:, None], np.sin(k * angle / 2)[:, None] * axis], axis=1)
        same_rotation(rk, cv.quat_mul(q0, want), 1e-7)


def test_colormap_and_legend():
    c = cv.colormap([0.0, 0.5, 1.0, 2.0, np.nan, -1.0], 0.0, 1.0)
    assert c.dtype == np.uint8 and c.shape == (6, 3)
    assert tuple(c[0]) == (40, 60, 190) and tuple(c[2]) == (220, 40, 30)
    assert tuple(c[3]) == tuple(c[2]) and tuple(c[5]) == tuple(c[0]) and tuple(c[4]) == (128, 128, 128)
    assert cv.nice_ceiling(37.0) == 50.0 and cv.nice_ceiling(1.0) == 1.0 and cv.nice_ceiling(0.0) == 1.0
    html = cv.legend_html(0.0, 50.0, "strut force", {"strut0": 10.0})
    assert "linear-gradient" in html and "strut0: 10" in html and "50" in html


def test_sensor_sites_and_arrows():
    gm = mujoco.MjModel.from_xml_path(str(ROOT / "models" / "gearbox_struts.xml"))
    gd = mujoco.MjData(gm)
    mujoco.mj_forward(gm, gd)
    sites = [cv.sensor_site(gm, f"foot{i}_acc:z") for i in range(4)]
    assert all(a == 2 for _, a in sites)
    pts = cv.arrow_points(gm, sites, np.array([1.0, 2.0, 0.0, 0.5]), 0.1, gd.xpos, gd.xquat)
    close(pts[:, 0], gd.site_xpos[[s for s, _ in sites]])
    zaxes = gd.site_xmat[[s for s, _ in sites]].reshape(-1, 3, 3)[:, :, 2]
    close(pts[:, 1] - pts[:, 0], zaxes * np.array([0.1, 0.2, 0.0, 0.05])[:, None], 1e-9)


def test_panel_data():
    from types import SimpleNamespace

    from mslms.viz import panel_data as pd

    close(pd.peak_decimate(np.array([1.0, 5.0, 2.0, 0.0, 7.0]), 2), [5.0, 2.0, 7.0])
    assert pd.number_step(0.37) == pytest.approx(1e-3) and pd.number_step(0.0) == 0.001
    html = pd.atten_html([("mesh", 400.0), ("2x mesh", 800.0)], [12.0, np.nan])
    assert "mesh 400 Hz" in html and "+12.0 dB" in html and "…" in html
    assert pd.atten_html([], []) == "<i>no tone lines</i>"
    f = np.linspace(0.0, 2000.0, 2001)
    now = np.full(f.size, -200.0)
    now[500] = 0.0
    snap = SimpleNamespace(
        spec_f=f,
        spec_now_db=now,
        spec_off_db=np.full(f.size, np.nan),
        lines=[("mesh", 500.0)],
        trace=np.zeros((1, 2)),
        trace_t=np.zeros(1),
    )
    fk, now_db, off_db, marks = pd.spectrum_data(snap)
    assert fk[-1] <= 600.0 and np.all(np.isfinite(now_db)) and np.all(np.isfinite(off_db))
    assert now_db.max() == 0.0 and now_db.min() == -90.0 and off_db.max() == -90.0  # peak kept, 90 dB range
    assert marks[np.argmin(np.abs(fk - 500.0))] == 3.0 and np.sum(marks > -90.0) == 1
    assert pd.trace_data(snap) is None


# ---- port checks ---------------------------------------------------------------------------------------


def test_port_checks():
    from mslms.viz.app import PortInUseError, check_port

    free = check_port("127.0.0.1", 0)
    assert free > 0
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        busy = s.getsockname()[1]
        with pytest.raises(PortInUseError, match=f"port {busy}.*in use.*--port 0"):
            check_port("127.0.0.1", busy)


def test_view_command_parses():
    from mslms.cli import _cmd_view, build_parser

    parser = build_parser()
    a = parser.parse_args(["view", "scenes/x.toml", "--controller", "nlms", "--port", "0", "--set", "sim.seed=2"])
    assert (a.scene, a.controller, a.host, a.port, a.replay, a.set) == (
        "scenes/x.toml",
        "nlms",
        "127.0.0.1",
        0,
        None,
        ["sim.seed=2"],
    )
    assert a.func is _cmd_view
    a = parser.parse_args(["view", "--replay", "out/run"])
    assert a.scene is None and a.replay == "out/run" and a.port == 8080


# ---- the simulation thread and the server --------------------------------------------------------------


@pytest.fixture(scope="module")
def scene():
    return load_scene(SCENE, [("sim.settle_s", 0.2)])


@pytest.fixture(scope="module")
def ident(scene):
    from mslms.testbed.testbed import identify_scene

    return identify_scene(scene)


def test_live_commands_and_divergence(scene, ident):
    from mslms.viz.live import LiveSim

    sim = LiveSim(scene, controller="off", identification=ident)
    for _ in range(25):
        s = sim.step()
    assert s.controller == "off" and s.t_s == pytest.approx(0.25)
    close(s.strut_rms, s.strut_rms_off, 1e-9)  # no control: the plant equals its uncontrolled shadow
    assert np.all(s.strut_rms > 0) and np.all(s.foot_rms > 0)
    sim.command("controller", "nlms")
    sim.command("param", ("mu", 5.0))  # out of range (0, 2): rejected, nlms kept with its defaults
    s = sim.step()
    assert s.controller == "nlms" and "rejected" in s.message and s.params == {}
    sim.command("param", ("mu", 1.99))  # far too large for this plant: the watchdog trips
    sim.command("shaft_hz", 25.0)
    for _ in range(30):
        s = sim.step()
    assert s.shaft_hz == 25.0 and s.params == {"mu": 1.99}
    assert s.divergence is not None and "diverged" in s.divergence
    assert np.all(np.isfinite(s.xpos)) and s.t_s == pytest.approx(0.56)  # still simulating
    sim.command("reset")
    s = sim.step()
    assert s.t_s == pytest.approx(0.01) and s.divergence is None


def test_live_view_runs_the_phasor_filtered_reference(scene, ident):
    """A scene with the phasor form: the view's controllers are built without the switchable online
    identification (the phasor needs a fixed model), and the feet move as they do with the FIR form."""
    from dataclasses import replace

    from mslms.viz.live import LiveSim

    snaps = {}
    for form in ("fir", "phasor"):
        sim = LiveSim(
            replace(scene, controller=replace(scene.controller, reference_filter=form)),
            controller="fxlms",
            identification=ident,
        )
        assert (sim.ctrl.phasor_pairs > 0) == (form == "phasor") and sim.ctrl.online.on == (form == "fir")
        for _ in range(30):
            snaps[form] = sim.step()
    assert snaps["phasor"].divergence is None
    close(snaps["phasor"].foot_rms, snaps["fir"].foot_rms, 1e-3)  # measured: within 2e-5 after 0.3 s


def test_live_view_makes_the_scenes_plant_changes_once(ident):
    """[changes.NAME] in the view: made at their time to the plant and its shadow (the baseline stays the
    current plant's), reported, once (a reset keeps the changed plant and does not make it again)."""
    import mujoco

    from mslms.viz.live import LiveSim

    change = [("changes.deck.at_s", 0.05), ("changes.deck.what", "mass"), ("changes.deck.target", "deck")]
    sc = load_scene(SCENE, [("sim.settle_s", 0.2), *change, ("changes.deck.scale", 1.5)])
    sim = LiveSim(sc, controller="off", identification=ident)
    deck = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, "deck")
    m0 = float(sim.model.body_mass[deck])
    for _ in range(5):
        s = sim.step()
    assert float(sim.model.body_mass[deck]) == m0 and float(sim.shadow_plant.model.body_mass[deck]) == m0
    s = sim.step()  # the chunk from 0.05 s
    assert "plant change deck: mass of deck x1.5 at 0.05 s" in s.message
    assert float(sim.model.body_mass[deck]) == pytest.approx(1.5 * m0)
    assert float(sim.shadow_plant.model.body_mass[deck]) == pytest.approx(1.5 * m0)
    close(s.strut_rms, s.strut_rms_off, 1e-9)  # no control: the plant still equals its shadow
    sim.command("reset")
    for _ in range(8):
        s = sim.step()
    assert float(sim.model.body_mass[deck]) == pytest.approx(1.5 * m0)


def test_server_scene_poses_and_exaggeration(scene, ident):
    from mslms.viz.app import start_view

    with start_view(scene=scene, identification=ident, port=0) as h:
        v, src, m = h.viewer, h.source, h.source.model
        assert h.url == f"http://127.0.0.1:{h.port}" and h.server.get_port() == h.port
        assert set(v.nodes.geom_handles) == {m.geom(i).name for i in range(m.ngeom)}
        assert set(v.nodes.tendon_handles) == {m.tendon(i).name for i in range(m.ntendon)}
        assert {f"strut{i}" for i in range(4)} <= set(v.nodes.label_handles)
        time.sleep(0.5)
        src.command("paused", True)
        deadline = time.time() + 5
        while not src.snapshot().paused and time.time() < deadline:
            time.sleep(0.02)
        v.stop()  # draw by hand from here on
        snap = src.snapshot()
        gb = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "gearbox")
        # poses follow MjData (exaggeration 1): body frames are the data's, tendons end at the data's sites
        v.exaggeration = 1.0
        v.draw()
        close(v.nodes.body_handles[gb].position, src.plant.data.xpos[gb], 1e-6)
        same_rotation(v.nodes.body_handles[gb].wxyz, src.plant.data.xquat[gb], 1e-6)
        t0 = next(t for t in v.nodes.tendons if t.name == "strut0")
        seg = v.nodes.tendon_handles["strut0"][0]
        a, b = src.plant.data.site_xpos[list(t0.site_ids)]
        close(seg.position, 0.5 * (a + b), 1e-6)
        close(seg.scale[2], np.linalg.norm(b - a), 1e-6)
        # exaggeration about the settled pose
        v.exaggeration = 1e4
        v.draw()
        close(
            v.nodes.body_handles[gb].position - src.settled_xpos[gb], 1e4 * (snap.xpos[gb] - src.settled_xpos[gb]), 1e-5
        )
        assert np.linalg.norm(snap.xpos[gb] - src.settled_xpos[gb]) > 0
        assert v.frame_ms < 50


def _decode_server_frame(raw: bytes) -> list[dict]:
    import msgspec
    import zstandard

    n_inner = int.from_bytes(raw[:8], "little")
    n_comp = int.from_bytes(raw[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(raw[16 : 16 + n_comp], max_output_size=n_inner)
    return list(msgspec.msgpack.decode(inner)["messages"])


def test_protocol_dropdown_switches_controller(scene, ident):
    import msgspec
    import websockets

    from mslms.viz.app import PortInUseError, start_view

    with start_view(scene=scene, identification=ident, port=0) as h:
        with pytest.raises(PortInUseError, match="in use"):  # the same port again: an error, not a silent move
            start_view(scene=scene, identification=ident, port=h.port)

        async def client():
            uri = f"ws://127.0.0.1:{h.port}"
            async with websockets.connect(uri, subprotocols=[f"viser-v{viser.__version__}"], max_size=None) as ws:
                names, dropdown = set(), None
                deadline = time.time() + 15
                while time.time() < deadline and (dropdown is None or "/bodies/gearbox/gearbox_housing" not in names):
                    raw = await asyncio.wait_for(ws.recv(), timeout=10)
                    for msg in _decode_server_frame(raw):
                        if "name" in msg and isinstance(msg["name"], str):
                            names.add(msg["name"])
                        props = msg.get("props") or {}
                        if msg["type"] == "GuiDropdownMessage" and props.get("label") == "controller":
                            dropdown = msg
                assert dropdown is not None, "no controller dropdown received"
                assert {"/bodies/gearbox/gearbox_housing", "/tendons/strut0/0", "/tendons/membrane3/0"} <= names
                assert "nlms" in dropdown["props"]["options"]
                # a browser announces its camera first; viser registers the client (and runs GUI callbacks for
                # it) only from then on
                await ws.send(
                    msgspec.msgpack.encode(
                        {
                            "type": "ViewerCameraMessage",
                            "wxyz": [1.0, 0.0, 0.0, 0.0],
                            "position": [2.0, -2.0, 1.5],
                            "fov": 1.0,
                            "near": 0.01,
                            "far": 100.0,
                            "image_height": 600,
                            "image_width": 800,
                            "look_at": [0.0, 0.0, 0.4],
                            "up_direction": [0.0, 0.0, 1.0],
                        }
                    )
                )
                await ws.send(
                    msgspec.msgpack.encode(
                        {"type": "GuiUpdateMessage", "uuid": dropdown["uuid"], "updates": {"value": "nlms"}}
                    )
                )
                t_end = time.time() + 10
                while time.time() < t_end and h.source.snapshot().controller != "nlms":
                    await asyncio.sleep(0.05)

        asyncio.run(client())
        s = h.source.snapshot()
        assert s.controller == "nlms" and h.viewer.controller.value == "nlms"
        t1 = s.t_s
        time.sleep(0.3)
        assert h.source.snapshot().t_s > t1  # still running
        assert {hd.label for hd in h.viewer._param_handles} >= {"mu", "taps", "leakage"}
    with socket.socket() as s:  # the port is free again
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", h.port))


def test_replay(tmp_path, scene):
    from mslms.testbed.testbed import simulate
    from mslms.viz.app import start_view
    from mslms.viz.replay import ReplaySource

    short = load_scene(SCENE, [("sim.settle_s", 0.1), ("sim.off_s", 0.25), ("sim.on_s", 0.1)]).with_controller("off")
    simulate(short).save(tmp_path / "run")
    rp = ReplaySource(tmp_path / "run")
    r = rp.result
    k = r.n_samples
    s = rp.snapshot_at(k)
    n = round(0.05 * r.control_hz)
    close(s.strut_rms, np.sqrt(np.mean(r.monitor[k - n : k, 4:8] ** 2, axis=0)), 1e-12)
    close(s.foot_rms, np.sqrt(np.mean(r.error[k - n : k] ** 2, axis=0)), 1e-12)
    assert s.t_s == pytest.approx(r.duration_s) and not s.divergence
    close(s.xpos, rp.settled_xpos)  # poses stay at the settled pose
    with start_view(replay=tmp_path / "run", port=0) as h:
        h.source.command("paused", True)
        h.source.command("time", 0.3)
        time.sleep(0.4)
        assert h.source.snapshot().t_s == pytest.approx(0.3, abs=1e-3)
        assert h.viewer.time is not None and h.viewer.controller.disabled


# ---- a real browser ------------------------------------------------------------------------------------


@pytest.mark.skipif(
    CHROMIUM is None,
    reason="chromium-headless-shell not installed (apt-get install -y chromium-headless-shell; pip install playwright)",
)
@pytest.mark.slow
def test_browser_renders_scene_and_gui(tmp_path, scene, ident):
    from playwright.sync_api import sync_playwright

    from mslms.viz.app import start_view

    with start_view(scene=scene, identification=ident, port=0) as h, sync_playwright() as p:
        h.source.command("speed", 0.25)  # leave the (software-rendering) browser most of the two cores
        browser = p.chromium.launch(
            executable_path=CHROMIUM,
            headless=True,
            args=[
                "--use-gl=angle",
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",
                "--no-sandbox",
                "--ignore-gpu-blocklist",
            ],
        )
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(h.url)
            page.wait_for_selector("canvas", timeout=20000)
            page.get_by_text("controller", exact=False).first.wait_for(timeout=20000)
            page.wait_for_timeout(5000)
            # software WebGL (SwiftShader) on two cores: a screenshot of the animating scene took 29 s here with
            # the simulation running (the default limit is 30 s); paused, the page has no new poses to draw
            h.source.command("paused", True)
            page.wait_for_timeout(1000)
            shot = tmp_path / "viewer.png"
            page.screenshot(path=str(shot), timeout=120_000)  # one screenshot (each takes most of a minute here)
            box = page.locator("canvas").first.bounding_box()
            body = page.inner_text("body")
        finally:
            browser.close()
    from PIL import Image

    x0, y0 = round(box["x"]), round(box["y"])
    img = np.asarray(Image.open(shot).convert("RGB"), float)[
        y0 : y0 + round(box["height"]), x0 : x0 + round(box["width"])
    ]
    assert img.shape[0] > 100 and img.shape[1] > 100
    assert img.std(axis=(0, 1)).max() > 5.0, "canvas is blank"
    assert "controller" in body and "exaggeration" in body and "shaft speed" in body
    assert shot.exists() and shot.stat().st_size > 10_000


def test_choice_parameters_are_dropdowns_and_switch_the_predictor(scene, ident):
    from mslms.viz.app import start_view

    with start_view(scene=scene, identification=ident, port=0) as h:
        h.viewer.controller.value = "mpsm-lms"
        h.viewer._on_controller(None)
        handles = {hd.label: hd for hd in h.viewer._param_handles}
        choices = tuple(handles["predictor"].options)
        assert set(choices) >= {"hold", "ar"}
        tuned = scene.with_controller("mpsm-lms").controller.params.get("predictor", "hold")
        assert handles["predictor"].value == tuned  # the scene's value is shown
        other = next(c for c in choices if c != tuned)
        h.source.command("param", ("predictor", other))
        deadline = time.time() + 10
        while time.time() < deadline:
            ctrl = h.source.ctrl
            if ctrl is not None and ctrl.name == "mpsm-lms" and ctrl.params.predictor == other:
                break
            time.sleep(0.05)
        assert h.source.ctrl.params.predictor == other, h.source.message


def test_the_view_shows_a_stacks_loop_and_its_current(tmp_path):
    """gearbox_hysteresis: the live source's snapshot carries each stack's voltage and stroke over a shaft
    revolution and its current; the panel draws the selected stack's loop and its current against the 2 A
    limit; a replay of the run shows the same from its record."""
    from mslms.testbed.testbed import simulate
    from mslms.viz.app import start_view
    from mslms.viz.live import LiveSim
    from mslms.viz.panel_data import stack_html
    from mslms.viz.replay import ReplaySource

    hyst = load_scene(
        ROOT / "scenes" / "gearbox_hysteresis.toml", [("sim.settle_s", 0.1), ("identification.duration_s", 0.3)]
    )
    sim = LiveSim(hyst, controller="fxlms")
    assert sim.has_stacks
    for _ in range(12):
        s = sim.step()
    st = s.stack
    assert st is not None and st.voltage.shape == st.stroke.shape == (round(10000 / 30), 4)
    assert np.all(st.current_rms > 0) and np.all(st.current_peak <= 2.0 + 1e-9) and st.current_limit_a == 2.0
    assert np.ptp(st.voltage[:, 0]) > 1.0 and not np.allclose(st.voltage, st.stroke)  # a loop, not a line
    html = stack_html(st, 1, "piezo1")
    assert "<polyline" in html and "of the 2 A limit" in html and stack_html(None, 0, "x") == ""
    assert not LiveSim(load_scene(SCENE, [("sim.settle_s", 0.1)]), controller="off").has_stacks
    short = load_scene(
        ROOT / "scenes" / "gearbox_hysteresis.toml", [("sim.settle_s", 0.1), ("sim.off_s", 0.1), ("sim.on_s", 0.1)]
    ).with_controller("off")
    simulate(short).save(tmp_path / "run")
    rp = ReplaySource(tmp_path / "run")
    assert rp.has_stacks and rp.snapshot_at(rp.result.n_samples).stack.current_limit_a == 2.0
    with start_view(replay=tmp_path / "run", port=0) as h:
        time.sleep(0.3)
        assert h.viewer.panel.plots.stack is not None
        assert "stack loop" in h.viewer.panel.plots.stack.content or "<svg" in h.viewer.panel.plots.stack.content
