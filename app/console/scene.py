"""The 3D view: hand, object, table, wrist path and the contact overlays.

Every scene node is created once (the object again only when the episode is rebuilt);
`update(frame)` assigns properties. Call it inside `server.atomic()` so a frame lands whole.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import viser
from viser.extras import ViserUrdf

from app.console import geometry as geo
from app.console.frame import ObjectGeometry, ViewFrame
from app.console.hand_mesh import hand_urdf
from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.hand.leap_hand import JOINT_NAMES, URDF_PATH
from tacdexgrasp.runtime.rigs import table_top_z, taxel_positions

TABLE_SIZE = (0.70, 0.70, 0.04)
"""The simulated table top [m] (sim.scene builds a 0.35 m half-size box, 2 cm thick)."""

Q_EPS = 1e-3
"""Joint change [rad] below which the hand's links are not re-posed (ViserUrdf.update_cfg
costs about 4 ms; a held grasp barely moves)."""

TARGET_RGB = (40, 120, 255)
MEASURED_RGB = (255, 60, 170)
PATH_RGB = (60, 170, 255)
GHOST_RGBA = {"pregrasp": (0.35, 0.60, 1.00, 0.22), "grasp": (0.20, 0.85, 0.55, 0.30)}
"""Colours of the ghost hands of a predicted grasp (r, g, b, opacity in [0, 1])."""

FAMILY_GHOST_RGBA = {
    "top": (0.95, 0.75, 0.20, 0.14),
    "flat": (0.95, 0.45, 0.85, 0.14),
    "lateral": (0.30, 0.90, 0.95, 0.14),
}
"""Colours of the fainter ghosts of the other grasp families' best plans (at their grasp),
each labelled with its family and estimated capacity (`planning.families`)."""


class SceneView:
    """Scene handles and their per-frame update (see module doc).

    taxel_xy: (rows, cols, 2) taxel centres in the pad plane [m] (None: those of the default
    rig, `tacdexgrasp.runtime.rigs.taxel_positions`). table_z: height of the table top [m]
    (None: the default rig's).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        taxel_xy: np.ndarray | None = None,
        urdf_path: Path = URDF_PATH,
        object_opacity: float = 0.45,
        table_z: float | None = None,
    ):
        self.server = server
        scene = server.scene
        self.object_opacity = object_opacity
        self.force_scale = geo.FORCE_SCALE  # [m/N] of the finger force arrows
        self.kin = HandKinematics()  # pad poses from q, for the taxel arrows
        self.taxel_xy = taxel_positions() if taxel_xy is None else np.asarray(taxel_xy, float)
        table_z = table_top_z() if table_z is None else float(table_z)
        scene.set_up_direction("+z")
        self.table = scene.add_box(
            "/table",
            color=(150, 120, 92),
            dimensions=TABLE_SIZE,
            position=(0.0, 0.0, table_z - TABLE_SIZE[2] / 2),
        )
        self.hand_frame = scene.add_frame("/hand", show_axes=False)
        # the URDF's link boxes, rounded and coloured by role (`hand_mesh.py`)
        self.urdf = ViserUrdf(server, hand_urdf(urdf_path), root_node_name="/hand")
        names = self.urdf.get_actuated_joint_names()
        self._urdf_order = np.array([JOINT_NAMES.index(n) for n in names])
        self._last_q: np.ndarray | None = None
        self.ghosts: dict[str, tuple[viser.FrameHandle, ViserUrdf]] = {}
        for name, rgba in GHOST_RGBA.items():
            root = f"/ghost/{name}"
            ghost_frame = scene.add_frame(root, show_axes=False, visible=False)
            ghost = ViserUrdf(
                server, hand_urdf(urdf_path), root_node_name=root, mesh_color_override=rgba
            )
            self.ghosts[name] = (ghost_frame, ghost)
        self.family_ghosts: dict[str, tuple[viser.FrameHandle, ViserUrdf, viser.LabelHandle]] = {}
        for name, rgba in FAMILY_GHOST_RGBA.items():
            root = f"/ghost/family_{name}"
            ghost_frame = scene.add_frame(root, show_axes=False, visible=False)
            ghost = ViserUrdf(
                server, hand_urdf(urdf_path), root_node_name=root, mesh_color_override=rgba
            )
            label = scene.add_label(f"/ghost_label/{name}", name, visible=False)
            self.family_ghosts[name] = (ghost_frame, ghost, label)
        self._ghost_plan = None
        self.object: viser.MeshHandle | None = None
        self.object_geometry: ObjectGeometry | None = None
        self._episode_id = -1
        self.path = scene.add_line_segments(
            "/wrist_path",
            geo.polyline_segments(np.zeros((2, 3))),
            PATH_RGB,
            thickness=2.0,
            thickness_units="screen",
        )
        cone_v, cone_f = geo.unit_cone_mesh()
        self.cones = [
            scene.add_mesh_simple(
                f"/cones/{f}",
                cone_v,
                cone_f,
                color=(40, 190, 80),
                opacity=0.7,
                side="double",
                cast_shadow=False,
                receive_shadow=False,
                visible=False,
            )
            for f in FINGERS
        ]
        n_taxels = 4 * self.taxel_xy.shape[0] * self.taxel_xy.shape[1]
        self.taxels = scene.add_arrows(
            "/taxels",
            np.zeros((n_taxels, 2, 3), np.float32),
            geo.GREY,
            shaft_radius=0.00025,
            head_radius=0.0006,
            head_length=0.0012,
        )
        self.targets = scene.add_arrows(
            "/forces/target",
            np.zeros((1, 2, 3), np.float32),
            TARGET_RGB,
            shaft_radius=0.0012,
            head_radius=0.003,
            head_length=0.005,
            visible=False,
        )
        self.measured = scene.add_arrows(
            "/forces/measured",
            np.zeros((1, 2, 3), np.float32),
            MEASURED_RGB,
            shaft_radius=0.0012,
            head_radius=0.003,
            head_length=0.005,
            visible=False,
        )

    # -- object ---------------------------------------------------------------------------------
    def set_object(self, geometry: ObjectGeometry | None) -> None:
        """(Re)create the object mesh: once per episode, never per frame."""
        if self.object is not None:
            self.object.remove()
            self.object = None
        self.object_geometry = geometry
        if geometry is None:
            return
        rgb = tuple(int(round(255 * x)) for x in geometry.rgba[:3])
        self.object = self.server.scene.add_mesh_simple(
            "/object",
            geometry.vertices.astype(np.float32),
            geometry.faces.astype(np.uint32),
            color=rgb,
            opacity=min(float(geometry.rgba[3]), self.object_opacity),
            flat_shading=False,
            side="double",
        )

    # -- per frame ------------------------------------------------------------------------------
    def update(self, frame: ViewFrame) -> None:
        """Assign this frame's poses, arrows, cones and colours."""
        r, show = frame.record, frame.status.overlays
        # hand: the measured wrist pose and the measured joints
        self.hand_frame.position = r.wrist_position
        self.hand_frame.wxyz = geo.wxyz_from_matrix(r.wrist_rotation)
        self.hand_frame.visible = show["hand"]
        if self._last_q is None or np.max(np.abs(self._last_q - r.q)) > Q_EPS:
            self.urdf.update_cfg(np.asarray(r.q)[self._urdf_order])
            self._last_q = np.array(r.q, copy=True)
        self.table.visible = show["table"]
        self._update_ghosts(frame.status.plan, show.get("ghost", True))
        # object (re-created only when the episode changed)
        if frame.episode_id != self._episode_id:
            self._episode_id = frame.episode_id
            self.set_object(frame.object_geometry)
        if self.object is not None:
            self.object.visible = show["object"]
            if frame.object_vertices is not None:
                self.object.vertices = frame.object_vertices.astype(np.float32)
            else:
                self.object.position = r.object_position
                self.object.wxyz = geo.wxyz_from_matrix(r.object_rotation)
        # wrist path
        if frame.wrist_path is not None:
            self.path.points = geo.polyline_segments(frame.wrist_path)
        self.path.visible = show["wrist_path"] and frame.wrist_path is not None
        # pads, taxels
        pad_R, pad_p = geo.pad_poses_world(self.kin, r.q, r.wrist_position, r.wrist_rotation)
        if show["taxels"]:
            points, colors = geo.taxel_arrows(r.taxels, pad_R, pad_p, self.taxel_xy)
            self.taxels.points = points
            self.taxels.colors = colors
        self.taxels.visible = show["taxels"]
        # friction cones at each contact (drawn at mu~), coloured by the cone usage at the true
        # mu where simulated, else at mu~ (red only where the slip detector fires)
        mu = r.mu_est if np.isfinite(r.mu_est) else frame.status.params.estimator.mu_init
        colors = geo.ratio_colors(geo.cone_usage(r.force_ratio, r.force_ratio_true, r.slipping))
        for k, cone in enumerate(self.cones):
            on = bool(show["cones"] and r.in_contact[k])
            if on:
                position, wxyz, scale = geo.cone_pose(r.contact_points[k], r.normals[k], mu)
                cone.position, cone.wxyz, cone.scale = position, wxyz, scale
                cone.color = tuple(int(x) for x in colors[k])
            cone.visible = on
        # finger forces: SOCP targets and measured
        origins = np.where(r.in_contact[:, None], r.contact_points, pad_p)
        target_mask = r.has_target & frame.targets_live
        scale = self.force_scale
        self._arrows(self.targets, origins, r.target_forces, target_mask, show["targets"], scale)
        self._arrows(
            self.measured, origins, r.measured_forces, r.in_contact, show["measured"], scale
        )

    def _update_ghosts(self, plan, shown: bool) -> None:
        """Pose the ghost hands at a predicted grasp (re-posed only when the plan changes)."""
        visible = plan is not None and shown
        key = None if plan is None else (plan.wrist_position.tobytes(), plan.q_grasp.tobytes())
        if plan is not None and key != self._ghost_plan:
            self._ghost_plan = key
            wxyz = geo.wxyz_from_matrix(plan.wrist_rotation)
            for name, q in (("pregrasp", plan.q_pregrasp), ("grasp", plan.q_grasp)):
                ghost_frame, ghost = self.ghosts[name]
                ghost_frame.position, ghost_frame.wxyz = plan.wrist_position, wxyz
                ghost.update_cfg(np.asarray(q)[self._urdf_order])
            for family, capacity, position, rotation, q in plan.alternatives:
                if family not in self.family_ghosts:
                    continue
                ghost_frame, ghost, label = self.family_ghosts[family]
                ghost_frame.position = position
                ghost_frame.wxyz = geo.wxyz_from_matrix(rotation)
                ghost.update_cfg(np.asarray(q)[self._urdf_order])
                label.position = position
                label.text = f"{family}: {capacity:.2f} N (not chosen)"
        shown_families = set() if not visible else {a[0] for a in plan.alternatives}
        for ghost_frame, _ in self.ghosts.values():
            ghost_frame.visible = visible
        for family, (ghost_frame, _, label) in self.family_ghosts.items():
            ghost_frame.visible = label.visible = family in shown_families

    @staticmethod
    def _arrows(handle, origins, forces, mask, shown: bool, scale: float) -> None:
        mask = np.asarray(mask, bool) & (np.linalg.norm(forces, axis=1) > 1e-4)
        if shown and mask.any():
            handle.points = geo.force_arrows(origins, forces, mask, scale)
        handle.visible = bool(shown and mask.any())
