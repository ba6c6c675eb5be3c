"""Teleoperation: a transform-controls gizmo on the wrist, one per browser.

Only the control holder sees it (client-scoped node). Dragging it queues TeleopPose commands;
the loop moves the wrist toward the pose within the mount's speed limits while the controller
keeps the grasp. When nobody drags, the gizmo follows the commanded wrist pose.
"""

from __future__ import annotations

import viser

from app.console import commands as c
from app.console.frame import ViewFrame
from app.console.geometry import wxyz_from_matrix

GIZMO_SCALE = 0.06
"""[m] size of the gizmo's handles: drawn over everything (no depth test), so a larger one
hides the fingers when the camera is close ("Look at the hand")."""


class TeleopGizmo:
    """The wrist gizmo of one client."""

    def __init__(self, client: viser.ClientHandle, console, scale: float = GIZMO_SCALE):
        self.client_id = client.client_id
        self.console = console
        self.dragging = False
        self.handle = client.scene.add_transform_controls(
            "/teleop", scale=scale, depth_test=False, line_width=3.0, visible=False,
        )
        self.handle.on_update(self._on_update)

    async def _on_update(self, event) -> None:
        if event.client is None:
            return
        try:
            if event.phase == "start":
                self.dragging = True
            elif event.phase == "end":
                self.dragging = False
            pose = event.target
            command = c.TeleopPose(
                tuple(float(x) for x in pose.position), tuple(float(x) for x in pose.wxyz)
            )
            self.console.submit(self.client_id, command)
        except Exception as exc:
            self.console.report_error(self.client_id, f"teleoperation: {exc}")

    def sync(self, frame: ViewFrame, holder: int | None) -> None:
        """Show the gizmo to the holder when wrist motions are allowed; follow the wrist."""
        st = frame.status
        shown = holder == self.client_id and st.overlays.get("teleop", True)
        shown = bool(shown and st.legal.get("wrist", False))
        if not self.dragging and frame.wrist_goal is not None:
            position, rotation = frame.wrist_goal
            self.handle.position = position
            self.handle.wxyz = wxyz_from_matrix(rotation)
        self.handle.visible = shown
