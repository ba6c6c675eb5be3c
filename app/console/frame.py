"""What the views draw each frame: one TickRecord plus what the record alone cannot say.

Live mode builds a `ViewFrame` from the loop after a tick; replay builds one from a recorded
TickRecord. The scene and the panels consume only ViewFrames, so both modes share them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.runtime.tick_record import TickRecord

if TYPE_CHECKING:
    from tacdexgrasp.episode import Episode

FORCE_STAGES = ("closing", "grasped", "transport", "done")
"""Stages in which the method's force targets are live (elsewhere they are stale)."""

OVERLAYS: dict[str, str] = {
    "hand": "Hand",
    "object": "Object",
    "table": "Table",
    "wrist_path": "Wrist path",
    "cones": "Friction cones",
    "taxels": "Taxel forces",
    "targets": "SOCP target forces",
    "measured": "Measured forces",
    "ghost": "Predicted grasp (ghost hand)",
    "teleop": "Teleop gizmo",
}
"""Overlay key -> label of its toggle; all shown by default."""

DEFAULT_RGBA = (0.8, 0.8, 0.8, 1.0)
"""Object colour (r, g, b, a in [0, 1]) when the rig does not describe the object."""


@dataclass(frozen=True)
class PlanPoses:
    """A predicted grasp, drawn as a ghost hand: palm pose (position (3,) [m], rotation
    (3, 3) world-from-palm), joints at the pregrasp and at the grasp (16,) [rad]; its grasp
    family and estimated capacity [N] (NaN: unknown); alternatives: the best grasp of each
    other family the planner solved, as (family, capacity [N], palm position (3,), palm
    rotation (3, 3), joints at the grasp (16,)), drawn as fainter ghosts."""

    wrist_position: np.ndarray
    wrist_rotation: np.ndarray
    q_pregrasp: np.ndarray
    q_grasp: np.ndarray
    family: str = ""
    capacity: float = float("nan")
    alternatives: tuple = ()


@dataclass(frozen=True)
class RecordingStatus:
    """The console's recording: on or off, the current file's name and size [bytes], ticks
    dropped because the disk fell behind, the last error, a live viewer's address."""

    active: bool = False
    name: str = ""
    size_bytes: int = 0
    dropped: int = 0
    error: str = ""
    viewer_url: str = ""
    folder: str = ""


@dataclass(frozen=True)
class LoopStatus:
    """The loop around the record: rates, time control, legality, settings.

    rtf: simulated / wall seconds over the last second; control_hz: ticks per wall second;
    render_hz: console frames per wall second; speed: requested rtf (0 = as fast as possible).
    legal: action -> allowed now. mode: "live" or "replay". stage_text: what the current stage
    means; recording: None when the console cannot record; plan: the predicted grasp while
    it is ahead; presets: preset file names in presets_folder.
    """

    rtf: float = 0.0
    control_hz: float = 0.0
    render_hz: float = 0.0
    speed: float = 1.0
    paused: bool = False
    estopped: bool = False
    legal: dict[str, bool] = field(default_factory=dict)
    object_name: str = ""
    method: str = ""
    scenario: str = ""
    seed: int = 0
    params: ControllerParams = field(default_factory=ControllerParams)
    params_version: int = 0
    params_origin: int | None = None
    message: str = ""
    message_is_error: bool = False
    overlays: dict[str, bool] = field(default_factory=lambda: dict.fromkeys(OVERLAYS, True))
    mode: str = "live"
    stage_text: str = ""
    recording: RecordingStatus | None = None
    plan: PlanPoses | None = None
    presets: tuple[str, ...] = ()
    presets_folder: str = ""
    rig_status: str = ""
    """The real rig's `status_line()` (measured rates, its fault); "" in simulation."""


@dataclass(frozen=True)
class ObjectGeometry:
    """The object's surface: vertices (N, 3) [m] in the object frame (rigid) or the world
    (deformable, re-sent each frame), faces (M, 3), rgba colour in [0, 1]."""

    vertices: np.ndarray
    faces: np.ndarray
    rgba: tuple[float, float, float, float]
    deformable: bool


def object_geometry(episode: Episode) -> ObjectGeometry | None:
    """The live episode's object as an ObjectGeometry, from the rig's ground truth (None for
    an empty table, or a rig that cannot say)."""
    spec = episode.object_spec
    deformable = bool(getattr(spec, "deformable", False))
    surface = episode.object_surface(in_object_frame=not deformable)
    if surface is None:
        return None
    rgba = tuple(getattr(spec, "color", DEFAULT_RGBA))
    return ObjectGeometry(surface[0], surface[1], rgba, deformable)


@dataclass(frozen=True)
class ViewFrame:
    """One frame for the views.

    object_vertices: (N, 3) [m] world vertices of a deformable object now (None: rigid, posed
    from the record). wrist_path: (M, 3) [m] the commanded wrist trajectory (or the recorded
    wrist targets in replay). wrist_goal: (position (3,), rotation (3, 3)) where the wrist is
    commanded to go, for the teleoperation gizmo. episode_id: changes when the episode (and
    with it object_geometry) is rebuilt. records: every tick since the previous frame (the
    last one is `record`), so that plots miss no tick when the loop runs faster than it draws.
    """

    record: TickRecord
    status: LoopStatus
    object_vertices: np.ndarray | None = None
    wrist_path: np.ndarray | None = None
    wrist_goal: tuple[np.ndarray, np.ndarray] | None = None
    episode_id: int = 0
    object_geometry: ObjectGeometry | None = None
    records: tuple[TickRecord, ...] = ()

    @property
    def targets_live(self) -> bool:
        return self.record.stage in FORCE_STAGES


def normal_forces(record: TickRecord) -> tuple[np.ndarray, np.ndarray]:
    """(measured, target) normal forces per finger [N]: force . inward normal (0 off contact)."""
    n = record.normals
    measured = np.where(record.in_contact, np.einsum("ij,ij->i", record.measured_forces, n), 0.0)
    # a target off contact has no measured normal: use its own direction
    tn = np.linalg.norm(record.target_forces, axis=1)
    target = np.where(record.in_contact, np.einsum("ij,ij->i", record.target_forces, n), tn)
    target = np.where(record.has_target, target, 0.0)
    return measured, target
