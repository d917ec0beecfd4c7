"""The model's viser scene nodes and their per-frame poses.

:class:`SceneNodes` adds, once, a frame per body carrying geoms (the geom meshes sit in it at their fixed local
pose), a unit cylinder per tendon segment (scaled and placed between its end sites), a label per strut and one
arrow per foot sensor; :meth:`SceneNodes.update` then moves and recolours them from a source snapshot.  The
geometry itself comes from the pure conversions of :mod:`.convert`.
"""

from __future__ import annotations

import numpy as np

from . import convert as cv

LABEL_LIFT = np.array([0.0, 0.0, 0.04])  # strut labels float just above the strut, not inside it
ARROW_MIN_LENGTH_M = 1e-3  # a zero-length arrow would give viser a degenerate mesh


def rescale_colour_max(current: float, strut_rms, strut_rms_off) -> float:
    """The top of the strut colour scale for one snapshot.

    Parameters
    ----------
    current : float
        The top in use (N).
    strut_rms, strut_rms_off : array_like
        Strut force RMS with control on and in the uncontrolled shadow (N); NaN where unknown.

    Returns
    -------
    float
        A round value above the largest force; ``current`` unless it is exceeded or more than three times too
        large, so the colours do not flicker with every small change.
    """
    rms = np.asarray(strut_rms, float)
    ref = np.nanmax(np.concatenate([rms, np.asarray(strut_rms_off, float)])) if rms.size else 1.0
    target = cv.nice_ceiling(ref if np.isfinite(ref) else 1.0)
    return target if target > current or target < 0.3 * current else current


class SceneNodes:
    """The viser nodes of one compiled model, drawn from a source's snapshots.

    Parameters
    ----------
    server : viser.ViserServer
        Server whose scene receives the nodes.
    source : LiveSim or ReplaySource
        Gives the model, the settled pose (the nodes start there; exaggeration is about it), the strut tendon
        ids and the plant's error sensor names (the foot arrows).
    arrow_scale_m : float
        Initial arrow length (m) per m/s^2 of foot acceleration RMS.

    Attributes
    ----------
    geoms, tendons : list
        The :func:`.convert.geom_specs` and :func:`.convert.tendon_specs` of the model.
    body_handles : dict
        Body id -> frame node.
    geom_handles : dict
        Geom name -> mesh node (a child of its body's frame).
    tendon_handles : dict
        Tendon name -> one cylinder node per segment.
    label_handles : dict
        Strut tendon name -> label node.
    strut_index : dict
        Tendon id -> index of that strut in the snapshot's ``strut_rms``.
    arrows : viser node or None
        The foot acceleration arrows; None when an error sensor is not a site accelerometer axis.
    colour_max : float
        Top of the strut colour scale (N), kept by :meth:`update`.
    """

    def __init__(self, server, source, arrow_scale_m: float = 2.0):
        self.server = server
        self.source = source
        self.model = source.model
        self.colour_max = 1.0
        self._sent: dict = {}  # node -> the pose last sent (viser keeps it for clients that connect later)
        self._add_stage()
        self._add_bodies()
        self._add_tendons()
        self._add_arrows(arrow_scale_m)

    # ---- building ----------------------------------------------------------------------------------------
    def _add_stage(self) -> None:
        sc = self.server.scene
        sc.set_up_direction("+z")
        try:
            self.server.initial_camera.position = (2.2, -2.2, 1.6)
            self.server.initial_camera.look_at = (0.0, 0.0, 0.45)
        except AttributeError:  # pragma: no cover - older viser
            pass
        sc.add_grid("/grid", width=4.0, height=4.0, position=(0.0, 0.0, -0.06), cell_size=0.1)

    def _body_name(self, b: int) -> str:
        return self.model.body(b).name or f"body{b}"

    def _add_bodies(self) -> None:
        sc, m = self.server.scene, self.model
        self.geoms = cv.geom_specs(m)
        # only bodies carrying geoms need a frame: geoms then move with their body and never need updating
        self.bodies = sorted({g.body for g in self.geoms})
        x0, q0 = self.source.settled_xpos, self.source.settled_xquat
        self.body_handles = {
            b: sc.add_frame(f"/bodies/{self._body_name(b)}", show_axes=False, position=x0[b], wxyz=q0[b])
            for b in self.bodies
        }
        self.geom_handles = {}
        for g in self.geoms:
            v, f = cv.geom_mesh(g, m)
            alpha = g.rgba[3]
            self.geom_handles[g.name] = sc.add_mesh_simple(
                f"/bodies/{self._body_name(g.body)}/{g.name}",
                v,
                f,
                color=cv.rgb255(g.rgba),
                opacity=None if alpha >= 1 else alpha,
                position=g.pos,
                wxyz=g.quat,
                flat_shading=g.kind == "box",
            )

    def _add_tendons(self) -> None:
        sc, m, src = self.server.scene, self.model, self.source
        self.tendons = cv.tendon_specs(m)
        strut_ids = set(src.struts)
        self.strut_index = {t.id: src.struts.index(t.id) for t in self.tendons if t.id in strut_ids}
        uv, uf = cv.unit_cylinder_mesh()
        self.tendon_handles: dict[str, list] = {}
        self.label_handles: dict[str, object] = {}
        # index of each tendon's first segment in the flat arrays of cv.tendon_segments (where its label goes)
        self._first_seg: dict[str, int] = {}
        k = 0
        for t in self.tendons:
            self._first_seg[t.name] = k
            k += len(t.site_ids) - 1
            pts = cv.tendon_endpoints(m, t, src.settled_xpos, src.settled_xquat)
            hs = []
            for j in range(len(pts) - 1):
                c, q, length = cv.cylinder_between(pts[j], pts[j + 1])
                hs.append(
                    sc.add_mesh_simple(
                        f"/tendons/{t.name}/{j}",
                        uv,
                        uf,
                        color=cv.rgb255(t.rgba),
                        position=c,
                        wxyz=q,
                        scale=(t.radius, t.radius, length),
                    )
                )
            self.tendon_handles[t.name] = hs
            if t.id in self.strut_index:
                mid = 0.5 * (pts[0] + pts[-1])
                self.label_handles[t.name] = sc.add_label(
                    f"/labels/{t.name}", t.name, position=mid + LABEL_LIFT, font_screen_scale=0.8
                )

    def _add_arrows(self, scale_m: float) -> None:
        m, src = self.model, self.source
        self.foot_sites = []
        for spec in src.plant.error_names:
            try:
                self.foot_sites.append(cv.sensor_site(m, spec))
            except ValueError:  # arrows only when every error sensor is a site accelerometer axis
                self.foot_sites = []
                break
        self.arrows = None
        if self.foot_sites:
            pts = cv.arrow_points(
                m,
                self.foot_sites,
                np.zeros(len(self.foot_sites)),
                scale_m,
                src.settled_xpos,
                src.settled_xquat,
                min_length_m=ARROW_MIN_LENGTH_M,
            )
            self.arrows = self.server.scene.add_arrows(
                "/foot_acc",
                pts.astype(np.float32),
                (230, 60, 200),
                shaft_radius=0.028,
                head_radius=0.05,
                head_length=0.05,
            )  # wider than the strut it runs along, so it stays visible

    # ---- drawing -----------------------------------------------------------------------------------------
    def poses(self, snap, factor: float):
        """Exaggerated poses of one snapshot.

        Parameters
        ----------
        snap : Snapshot
            Gives the body poses ``xpos``, ``xquat``.
        factor : float
            Exaggeration of the displacement from the settled pose (1: the true pose).

        Returns
        -------
        xpos, xquat : ndarray
            Body positions (nbody, 3) and orientations (nbody, 4, wxyz).
        (centres, wxyz, lengths) : tuple of ndarray
            The tendon segments' cylinders, in the order of :attr:`tendons` and their sites.
        """
        src = self.source
        xpos, xquat = cv.exaggerate_poses(snap.xpos, snap.xquat, src.settled_xpos, src.settled_xquat, factor)
        a, b = cv.tendon_segments(self.model, self.tendons, xpos, xquat)
        return xpos, xquat, cv.cylinders_between(a, b)

    def strut_values(self, snap) -> dict[str, float]:
        """Strut tendon name -> force RMS (N) of ``snap``, for the legend."""
        return {
            t.name: float(snap.strut_rms[i])
            for t in self.tendons
            if (i := self.strut_index.get(t.id)) is not None and i < len(snap.strut_rms)
        }

    def update(self, snap, factor: float, arrow_scale_m: float, labels: bool = True) -> None:
        """Move, recolour and relabel every node from one snapshot, in one atomic server update.

        Parameters
        ----------
        snap : Snapshot
            The source's latest state.
        factor : float
            Exaggeration of the displacement from the settled pose.
        arrow_scale_m : float
            Arrow length (m) per m/s^2 of foot acceleration RMS.
        labels : bool
            Also rewrite the strut labels (their text changes every frame; the caller sends it at a lower rate).
        """
        xpos, xquat, (cen, wxyz, length) = self.poses(snap, factor)
        rms = np.asarray(snap.strut_rms, float)
        self.colour_max = rescale_colour_max(self.colour_max, rms, snap.strut_rms_off)
        colours = cv.colormap(rms, 0.0, self.colour_max)
        arrows = None
        if self.arrows is not None:
            arrows = cv.arrow_points(
                self.model, self.foot_sites, snap.foot_rms, arrow_scale_m, xpos, xquat, min_length_m=ARROW_MIN_LENGTH_M
            ).astype(np.float32)
        # everything computed first: the atomic block only assigns, so clients never see half a frame for long
        # (each assignment is a message to every client: a node that did not move is not sent again)
        sent = self._sent
        with self.server.atomic():
            for b, h in self.body_handles.items():
                if _changed(sent, ("b", b), xpos[b], xquat[b]):
                    h.position, h.wxyz = xpos[b], xquat[b]
            k = 0
            for t in self.tendons:
                i = self.strut_index.get(t.id)
                for h in self.tendon_handles[t.name]:
                    scale = (t.radius, t.radius, float(length[k]))
                    if _changed(sent, ("t", k), cen[k], wxyz[k], scale):
                        h.position, h.wxyz, h.scale = cen[k], wxyz[k], scale
                    if i is not None and i < len(colours):
                        col = tuple(int(x) for x in colours[i])
                        if col != tuple(h.color):  # each assignment is a message to every client
                            h.color = col
                    if labels and i is not None and t.name in self.label_handles and k == self._first_seg[t.name]:
                        lab = self.label_handles[t.name]
                        lab.position = cen[k] + LABEL_LIFT
                        v = rms[i] if i < rms.size else float("nan")
                        lab.text = f"{t.name}: {v:.0f} N"
                    k += 1
            if arrows is not None:
                self.arrows.points = arrows


def _changed(sent: dict, key, *values) -> bool:
    """True (and remembered) when ``values`` differ from what was last sent for ``key``."""
    now = tuple(np.asarray(v, float).tobytes() for v in values)
    if sent.get(key) == now:
        return False
    sent[key] = now
    return True
