"""MuJoCo -> viser conversion: pure functions, no server (tested on their own).

Everything the viewer draws is derived from the compiled model and body poses:

* :func:`geom_specs` lists every geom (type, size, local pose in its body, colour) and :func:`geom_mesh`
  builds its triangle mesh once (box, cylinder, capsule, sphere, ellipsoid, plane, mesh; viser has no
  capsule primitive, so every geom is a trimesh mesh drawn with ``add_mesh_simple``).
* Poses are computed from the body frames (``xpos``, ``xquat``): a geom's world pose is its body pose
  composed with the geom's local pose (``geom_pos``, ``geom_quat``), a site's likewise.  So a displacement
  exaggeration applied to the body poses (:func:`exaggerate_poses`, about the settled pose) moves geoms,
  sites, strut end points and arrows consistently.
* Spatial tendons (struts, membrane links) become unit cylinders placed between their end sites
  (:func:`cylinder_between`, scaled (r, r, length)).
* :func:`colormap` maps a value to an RGB colour (a blue-cyan-green-yellow-red ramp);
  :func:`legend_html` draws the matching colour bar.

Quaternions are (w, x, y, z) as in MuJoCo and viser.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

# ---- quaternions (w, x, y, z) -----------------------------------------------------------------------------


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a b of (..., 4) arrays."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, float), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    q = np.array(q, float)
    q[..., 1:] *= -1.0
    return q


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4)."""
    q = np.asarray(q, float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by q (..., 4)."""
    return np.einsum("...ij,...j->...i", quat_to_mat(q), np.asarray(v, float))


def quat_pow(q: np.ndarray, k: float) -> np.ndarray:
    """q^k for unit quaternions (..., 4): the same axis, k times the angle (shortest arc)."""
    q = np.array(q, float)
    q = np.where(q[..., :1] < 0, -q, q)  # shortest arc
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1)
    half = np.arctan2(s, q[..., 0])  # half angle in [0, pi/2]
    new_half = np.clip(k * half, -np.pi, np.pi)
    with np.errstate(invalid="ignore", divide="ignore"):
        axis = np.where(s[..., None] > 1e-300, v / np.where(s > 1e-300, s, 1.0)[..., None], 0.0)
    out = np.concatenate([np.cos(new_half)[..., None], np.sin(new_half)[..., None] * axis], axis=-1)
    # tiny rotations: first order, exact for k = 1
    small = s < 1e-12
    if np.any(small):
        lin = np.concatenate([np.ones_like(s)[..., None], k * v], axis=-1)
        lin /= np.linalg.norm(lin, axis=-1, keepdims=True)
        out = np.where(small[..., None], lin, out)
    return out


def z_to_dir_quat(d: np.ndarray) -> np.ndarray:
    """The shortest rotation taking +z to the direction d (3,)."""
    d = np.asarray(d, float)
    n = np.linalg.norm(d)
    if not n > 0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    d = d / n
    c = d[2]  # cos angle between z and d
    if c < -1.0 + 1e-12:
        return np.array([0.0, 1.0, 0.0, 0.0])  # half turn about x
    axis = np.array([-d[1], d[0], 0.0])  # z x d
    q = np.array([1.0 + c, *axis])
    return q / np.linalg.norm(q)


# ---- exaggeration ----------------------------------------------------------------------------------------


def exaggerate_poses(
    xpos: np.ndarray, xquat: np.ndarray, xpos0: np.ndarray, xquat0: np.ndarray, factor: float
) -> tuple[np.ndarray, np.ndarray]:
    """Body poses with their displacement from the settled poses (xpos0, xquat0) times ``factor``.

    Translation: p0 + factor (p - p0).  Rotation: q0 (q0* q)^factor (the rotation about the same axis by
    ``factor`` times the angle, clipped to a full turn).  ``factor = 1`` returns the poses themselves.
    """
    xpos, xquat = np.asarray(xpos, float), np.asarray(xquat, float)
    xpos0, xquat0 = np.asarray(xpos0, float), np.asarray(xquat0, float)
    if factor == 1.0:
        return xpos.copy(), xquat.copy()
    pos = xpos0 + factor * (xpos - xpos0)
    delta = quat_mul(quat_conj(xquat0), xquat)
    quat = quat_mul(xquat0, quat_pow(delta, factor))
    return pos, quat


def compose(body_pos: np.ndarray, body_quat: np.ndarray, local_pos: np.ndarray, local_quat: np.ndarray):
    """World pose of frames given in their body frame: (pos (n, 3), quat (n, 4))."""
    return body_pos + quat_rotate(body_quat, local_pos), quat_mul(body_quat, local_quat)


# ---- geoms -----------------------------------------------------------------------------------------------

GEOM_KINDS = {
    int(mujoco.mjtGeom.mjGEOM_PLANE): "plane",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_MESH): "mesh",
}


@dataclass(frozen=True)
class GeomSpec:
    """One geom: its id, name (``geom{i}`` when unnamed), kind, size, body, local pose and colour."""

    id: int
    name: str
    kind: str
    size: tuple[float, float, float]
    body: int
    pos: tuple[float, float, float]  # in the body frame
    quat: tuple[float, float, float, float]
    rgba: tuple[float, float, float, float]
    mesh_id: int = -1


def geom_specs(model: mujoco.MjModel) -> list[GeomSpec]:
    """Every drawable geom of the compiled model (unknown types such as height fields raise ValueError)."""
    out = []
    for i in range(model.ngeom):
        t = int(model.geom_type[i])
        if t not in GEOM_KINDS:
            raise ValueError(
                f"geom {i} ({model.geom(i).name or 'unnamed'}): type {mujoco.mjtGeom(t).name} "
                "is not supported by the viewer"
            )
        rgba = model.geom_rgba[i]
        if model.geom_matid[i] >= 0 and np.allclose(rgba, [0.5, 0.5, 0.5, 1.0]):
            rgba = model.mat_rgba[model.geom_matid[i]]
        out.append(
            GeomSpec(
                id=i,
                name=model.geom(i).name or f"geom{i}",
                kind=GEOM_KINDS[t],
                size=tuple(float(s) for s in model.geom_size[i]),
                body=int(model.geom_bodyid[i]),
                pos=tuple(float(x) for x in model.geom_pos[i]),
                quat=tuple(float(x) for x in model.geom_quat[i]),
                rgba=tuple(float(x) for x in rgba),
                mesh_id=int(model.geom_dataid[i]) if t == mujoco.mjtGeom.mjGEOM_MESH else -1,
            )
        )
    return out


def geom_mesh(spec: GeomSpec, model: mujoco.MjModel | None = None, plane_half_size: float = 2.0):
    """Vertices (n, 3) float32 and faces (m, 3) uint32 of the geom in its own frame (MuJoCo's sizes are
    half sizes; a cylinder/capsule runs along the local z axis)."""
    import trimesh

    sx, sy, sz = spec.size
    if spec.kind == "box":
        tm = trimesh.creation.box(extents=(2 * sx, 2 * sy, 2 * sz))
    elif spec.kind == "cylinder":
        tm = trimesh.creation.cylinder(radius=sx, height=2 * sy, sections=32)
    elif spec.kind == "capsule":
        tm = trimesh.creation.capsule(height=2 * sy, radius=sx, count=(16, 16))
    elif spec.kind == "sphere":
        tm = trimesh.creation.icosphere(subdivisions=3, radius=sx)
    elif spec.kind == "ellipsoid":
        tm = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
        tm.apply_scale((sx, sy, sz))
    elif spec.kind == "plane":
        hx = sx if sx > 0 else plane_half_size
        hy = sy if sy > 0 else plane_half_size
        tm = trimesh.creation.box(extents=(2 * hx, 2 * hy, 1e-3))
        tm.apply_translation((0, 0, -5e-4))
    elif spec.kind == "mesh":
        if model is None or spec.mesh_id < 0:
            raise ValueError(f"geom {spec.name}: a mesh geom needs the model")
        m = spec.mesh_id
        va, vn = model.mesh_vertadr[m], model.mesh_vertnum[m]
        fa, fn = model.mesh_faceadr[m], model.mesh_facenum[m]
        return (
            np.asarray(model.mesh_vert[va : va + vn], np.float32),
            np.asarray(model.mesh_face[fa : fa + fn], np.uint32),
        )
    else:  # pragma: no cover - geom_specs filters the kinds
        raise ValueError(spec.kind)
    return np.asarray(tm.vertices, np.float32), np.asarray(tm.faces, np.uint32)


def geom_world_poses(model: mujoco.MjModel, specs: list[GeomSpec], xpos: np.ndarray, xquat: np.ndarray):
    """World (pos (n, 3), quat (n, 4)) of ``specs`` from body poses."""
    body = np.array([s.body for s in specs], int)
    lp = np.array([s.pos for s in specs], float).reshape(-1, 3)
    lq = np.array([s.quat for s in specs], float).reshape(-1, 4)
    return compose(xpos[body], xquat[body], lp, lq)


def site_world_poses(model: mujoco.MjModel, site_ids, xpos: np.ndarray, xquat: np.ndarray):
    """World (pos (n, 3), quat (n, 4)) of sites from body poses."""
    ids = np.asarray(site_ids, int)
    body = model.site_bodyid[ids]
    return compose(xpos[body], xquat[body], model.site_pos[ids], model.site_quat[ids])


# ---- tendons ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TendonSpec:
    """A spatial tendon drawn as cylinders between its consecutive path sites."""

    id: int
    name: str
    site_ids: tuple[int, ...]
    radius: float
    rgba: tuple[float, float, float, float]


def tendon_specs(model: mujoco.MjModel) -> list[TendonSpec]:
    """Every tendon whose path is made of sites (MuJoCo spatial tendons without wrapping geoms)."""
    out = []
    site = int(mujoco.mjtWrap.mjWRAP_SITE)
    for t in range(model.ntendon):
        a, n = int(model.tendon_adr[t]), int(model.tendon_num[t])
        types = model.wrap_type[a : a + n]
        sites = tuple(int(model.wrap_objid[a + j]) for j in range(n) if int(types[j]) == site)
        if len(sites) < 2:
            continue
        out.append(
            TendonSpec(
                id=t,
                name=model.tendon(t).name or f"tendon{t}",
                site_ids=sites,
                radius=max(float(model.tendon_width[t]), 1e-3),
                rgba=tuple(float(x) for x in model.tendon_rgba[t]),
            )
        )
    return out


def tendon_endpoints(model: mujoco.MjModel, spec: TendonSpec, xpos: np.ndarray, xquat: np.ndarray) -> np.ndarray:
    """Path points (k, 3) of a tendon from body poses (k = number of sites)."""
    pos, _ = site_world_poses(model, spec.site_ids, xpos, xquat)
    return pos


def cylinder_between(p0: np.ndarray, p1: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(centre, wxyz, length) placing a unit cylinder (radius 1, height 1 along z, centred) from p0 to p1."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    return 0.5 * (p0 + p1), z_to_dir_quat(d), float(np.linalg.norm(d))


def cylinders_between(p0: np.ndarray, p1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised :func:`cylinder_between` over (n, 3) end points: centres (n, 3), wxyz (n, 4), lengths (n,)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    length = np.linalg.norm(d, axis=-1)
    u = d / np.where(length > 0, length, 1.0)[:, None]
    q = np.stack([1.0 + u[:, 2], -u[:, 1], u[:, 0], np.zeros(len(u))], axis=-1)
    flip = u[:, 2] < -1.0 + 1e-12
    q[flip] = (0.0, 1.0, 0.0, 0.0)
    q[length == 0] = (1.0, 0.0, 0.0, 0.0)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return 0.5 * (p0 + p1), q, length


def tendon_segments(model: mujoco.MjModel, specs: list[TendonSpec], xpos: np.ndarray, xquat: np.ndarray):
    """All tendon segments at once: (start sites, end sites) world points, each (n_segments, 3), in the order
    of ``specs`` and their sites."""
    a = [s for t in specs for s in t.site_ids[:-1]]
    b = [s for t in specs for s in t.site_ids[1:]]
    pos, _ = site_world_poses(model, a + b, xpos, xquat)
    return pos[: len(a)], pos[len(a) :]


def unit_cylinder_mesh(sections: int = 24):
    import trimesh

    tm = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=sections)
    return np.asarray(tm.vertices, np.float32), np.asarray(tm.faces, np.uint32)


# ---- sensors ---------------------------------------------------------------------------------------------


def sensor_site(model: mujoco.MjModel, spec: str) -> tuple[int, int]:
    """(site id, axis 0/1/2) of a site sensor named ``name`` or ``name:x|y|z`` (axis 2 when none)."""
    name, _, axis = spec.partition(":")
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
    if i < 0:
        raise ValueError(f"no sensor {name!r}")
    if int(model.sensor_objtype[i]) != int(mujoco.mjtObj.mjOBJ_SITE):
        raise ValueError(f"sensor {name!r} is not attached to a site")
    return int(model.sensor_objid[i]), {"x": 0, "y": 1, "z": 2}.get(axis or "z", 2)


def arrow_points(
    model: mujoco.MjModel,
    sites: list[tuple[int, int]],
    values: np.ndarray,
    scale_m: float,
    xpos: np.ndarray,
    xquat: np.ndarray,
    min_length_m: float = 0.0,
) -> np.ndarray:
    """(n, 2, 3) start/end points: arrows from each site along its sensing axis, length scale_m * value."""
    ids = [s for s, _ in sites]
    pos, quat = site_world_poses(model, ids, xpos, xquat)
    axes = quat_to_mat(quat)[np.arange(len(ids)), :, [a for _, a in sites]]  # (n, 3): column `axis`
    length = np.maximum(np.nan_to_num(np.asarray(values, float) * scale_m), min_length_m)
    return np.stack([pos, pos + axes * length[:, None]], axis=1)


# ---- colours ---------------------------------------------------------------------------------------------

_STOPS = np.array(
    [
        [0.00, 40, 60, 190],
        [0.25, 30, 170, 230],
        [0.50, 60, 200, 90],
        [0.75, 245, 205, 40],
        [1.00, 220, 40, 30],
    ]
)


def colormap(values, vmin: float, vmax: float) -> np.ndarray:
    """RGB uint8 (n, 3) of values on the ramp from vmin (blue) to vmax (red); NaN is grey."""
    v = np.atleast_1d(np.asarray(values, float))
    span = vmax - vmin if vmax > vmin else 1.0
    t = np.clip((v - vmin) / span, 0.0, 1.0)
    rgb = np.stack([np.interp(t, _STOPS[:, 0], _STOPS[:, c]) for c in (1, 2, 3)], axis=-1)
    rgb[~np.isfinite(v)] = 128
    return np.round(rgb).astype(np.uint8)


def nice_ceiling(x: float) -> float:
    """The smallest of 1, 2, 2.5, 5 times a power of ten that is >= x (x <= 0: 1)."""
    if not np.isfinite(x) or x <= 0:
        return 1.0
    e = 10.0 ** np.floor(np.log10(x))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if m * e >= x * (1 - 1e-12):
            return float(m * e)
    return float(10 * e)


def legend_html(vmin: float, vmax: float, label: str, values: dict[str, float] | None = None) -> str:
    """A horizontal colour bar from vmin to vmax with ``label`` and optional per-item numbers."""
    stops = ", ".join(f"rgb({int(r)},{int(g)},{int(b)}) {100 * t:.0f}%" for t, r, g, b in _STOPS)
    rows = ""
    if values:
        cells = []
        for k, v in values.items():
            r, g, b = colormap([v], vmin, vmax)[0]
            cells.append(
                f'<span style="display:inline-block;margin-right:8px">'
                f'<span style="display:inline-block;width:10px;height:10px;background:rgb({r},{g},{b});'
                f'margin-right:3px"></span>{k}: {v:.4g}</span>'
            )
        rows = f'<div style="font-size:0.8em;margin-top:4px">{"".join(cells)}</div>'
    return (
        f'<div style="font-size:0.85em">{label}'
        f'<div style="height:12px;border-radius:3px;background:linear-gradient(to right, {stops})"></div>'
        f'<div style="display:flex;justify-content:space-between;font-size:0.8em">'
        f"<span>{vmin:.3g}</span><span>{0.5 * (vmin + vmax):.3g}</span><span>{vmax:.3g}</span></div>"
        f"{rows}</div>"
    )


def rgb255(rgba) -> tuple[int, int, int]:
    return tuple(round(255 * float(np.clip(c, 0, 1))) for c in rgba[:3])
