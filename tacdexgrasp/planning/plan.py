"""What the planner returns: `GraspPlan` and the `PlannedContact` of each pad."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tacdexgrasp.core.trajectories import Pose
from tacdexgrasp.planning.force_score import ForceScore
from tacdexgrasp.planning.object_estimate import ObjectEstimate

KINDS: tuple[str, ...] = ("pinch", "envelope", "edge", "lateral")
"""Candidate kinds: `pinch` (horizontal normals at the widest section or above it, from the
top, also low on a flat object), `envelope` (contacts below the widest section of a curved
profile, normals tilted up), `edge` (a thin flat object's edges, the pads above its top:
`flat`), `lateral` (the hand beside a standing object: `lateral`)."""

DOWN = (0.0, 0.0, -1.0)
"""The approach direction of a grasp from above (world)."""


@dataclass(frozen=True)
class PlannedContact:
    """Where a pad is to touch: point (3,) on the estimated surface and the inward normal
    (3,) (from the pad into the object), world [m]."""

    finger: str
    point: np.ndarray
    normal: np.ndarray


@dataclass(frozen=True)
class GraspPlan:
    """A planned grasp (Algorithm 1: q_pregrasp and dq_grasp).

    wrist: palm pose in the world for the pregrasp and the grasp (the wrist does not move
    in between). q_pregrasp, dq_grasp: (16,) [rad], LEAP order; the grasp is their sum.
    fingers: pads used (thumb first); contacts: one PlannedContact per used pad.
    residual: largest pad-to-contact distance at the grasp [m]; normal_error: largest
    angle between a pad's z and its inward normal [rad]; opposition: -n_thumb . mean
    finger normal (1 = directly opposed); off_center: grasp shift along the long axis [m];
    grasp_height: mean contact height above the table [m]; planning_time [s].
    kind: one of KINDS; tilt: the contact normals' angle above the horizontal [rad];
    turned: the grasp closes along the object's long axis (a short object grasped across
    its length); force: the force score at the planned contacts; evaluated: candidates
    solved (IK and checks) before this one was chosen.
    family: the grasp family (`families.FAMILIES`); capacity: its estimated grip capacity
    [N] (`families.estimated_capacity`; NaN when not computed, e.g. a grasp file);
    approach: (3,) unit world direction of the wrist's last approach leg onto the
    pregrasp (down for a grasp from above, horizontal for a lateral one); alternatives:
    the best plan of each other family that passed (for display; their own alternatives
    empty).
    """

    wrist: Pose
    q_pregrasp: np.ndarray
    dq_grasp: np.ndarray
    fingers: tuple[str, ...]
    contacts: tuple[PlannedContact, ...]
    residual: float
    normal_error: float
    opposition: float
    off_center: float
    grasp_height: float
    estimate: ObjectEstimate
    planning_time: float
    pregrasp_clearance: float = field(default=0.0)
    """Smallest distance of a pad from its contact at the pregrasp [m]."""
    kind: str = "pinch"
    tilt: float = 0.0
    turned: bool = False
    force: ForceScore | None = None
    evaluated: int = 0
    family: str = "top"
    capacity: float = float("nan")
    approach: tuple[float, float, float] = DOWN
    alternatives: tuple = ()

    @property
    def q_grasp(self) -> np.ndarray:
        """Joint angles at the grasp (pads at the surface) [rad]."""
        return self.q_pregrasp + self.dq_grasp

    def contact(self, finger: str) -> PlannedContact:
        """The planned contact of `finger`; ValueError lists the used fingers."""
        for c in self.contacts:
            if c.finger == finger:
                return c
        raise ValueError(f"finger {finger!r} is not in this grasp; used: {', '.join(self.fingers)}")

    def summary(self) -> str:
        """One line: family, kind, fingers, height [mm], tilt [deg], force score, capacity."""
        force = "" if self.force is None else f" peak/G {self.force.ratio:.2f}"
        turned = " turned" if self.turned else ""
        cap = f", capacity {self.capacity:.2f} N" if np.isfinite(self.capacity) else ""
        return (
            f"{self.family}: {self.kind}{turned} {'+'.join(self.fingers)} at "
            f"{self.grasp_height * 1000:.0f} mm, tilt {np.degrees(self.tilt):.0f} deg{force}{cap}"
        )
