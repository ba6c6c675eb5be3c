"""The grasp planner's settings (`PlannerOptions`) and the error it raises when no grasp is
acceptable (`GraspPlanningError`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FINGER_ORDER: tuple[str, ...] = ("index", "middle", "ring")
"""Non-thumb fingers in palm +y to -y order."""

FAMILY_NAMES: tuple[str, ...] = ("top", "flat", "lateral")
"""Grasp families (`families`): from above, a flat object's low or edge pinch, beside."""

REASONS: tuple[str, ...] = (
    "bad_cloud",
    "empty_cloud",
    "too_small",
    "too_wide",
    "ik_residual",
    "collision",
)
"""Values of GraspPlanningError.reason."""


class GraspPlanningError(RuntimeError):
    """No acceptable grasp: `reason` is one of REASONS; `details` holds the numbers."""

    def __init__(self, reason: str, message: str, details: dict | None = None):
        super().__init__(f"{reason}: {message}")
        self.reason = reason
        self.details = dict(details or {})


@dataclass(frozen=True)
class PlannerOptions:
    """Settings of `plan_grasp` (lengths [m], angles [rad], masses [kg]). One set for all
    objects.

    off_center: shift of the grasp along the long axis (+ along ObjectEstimate.axes[:, 0])
        from the cloud's centre; None: centred (the force score's torque about the centroid
        prefers it). It is clamped so the pads stay on the full-width part.
    standoff: pregrasp distance of each pad from its contact along the normal.
    table_z: table-top height; min_pad_clearance: lowest pad edge above the table for a
        pinch of an object tall enough; flat_pad_clearance: the same for a flat object
        that is too low for it; top_margin: lowest pad centre below the object's top
        (flat_top_margin for a flat object).
    min_width, max_width: narrow extents the hand may grasp (the kinematics reach wider,
        with the thumb bent far back, but such grasps are not sound).
    max_residual: largest pad-to-contact distance at the grasp; max_normal_error: largest
        angle between a pad's z and the inward normal.
    max_tilt: largest roll/pitch of the palm away from facing straight down.
    fingers: force these non-thumb fingers (e.g. ("index", "middle")); None: every layout
        that fits.
    collision_margin: how far a hand point must stay outside the cloud's hull at the
        pregrasp; grasp_penetration: how deep a non-pad link point may sit inside it at the
        grasp (the hull is an estimate); approach_height: height of the checked descent;
        self_margin: how close links of different fingers may come (negative: the boxes may
        overlap by that much; the pad boxes bound rounded gel domes, whose corners adjacent
        pads on a round object meet); table_clearance: lowest hand point, pads included,
        above the table at the grasp and the pregrasp.
    envelope_tilts: tilts of the contact normals above the horizontal tried for contacts
        below the widest section (curved profiles only); pinch_heights: most pinch heights
        tried per grasp direction.
    nominal_mass: the weight the force score holds (the planner does not know the mass);
        load_margin: extra vertical load as a fraction of the weight; com_uncertainty: the
        centre of mass may lie this fraction of the long extent off the centroid along the
        long axis; lateral_margin: horizontal push as a fraction of the weight.
    max_evaluations: most candidates solved (IK and checks) before the best one that passed
        is taken; score_tolerance: a passed candidate is taken at once when no unsolved one
        scores better by more than this fraction; preference_step: a pinch above the
        widest section's middle, or across the long axis, must score better by this
        fraction per step (each height higher, the turn) to be tried first.
    families: grasp families tried (`families.FAMILIES`: "top" from above, "flat" a low or
        edge pinch of a flat object, "lateral" beside a standing object); the planner keeps
        each family's best and picks among them by estimated capacity (`families`).
    family_margin: a family other than "top" is chosen only when its estimated capacity is
        at least this factor above the best "top" plan's (the pinch from above is the most
        tried; another family must clearly carry more).
    torque_limit: the servos' joint torque limit [N*m] for the capacity estimate's
        normal-force caps; None: the full hand's at `leap_hand.FULL_HAND_CURRENT` (the
        Episode sets it from the rig it drives).
    """

    off_center: float | None = None
    standoff: float = 0.012
    table_z: float = 0.0
    min_pad_clearance: float = 0.012
    top_margin: float = 0.008
    min_width: float = 0.008
    max_width: float = 0.12
    max_residual: float = 0.002
    max_normal_error: float = np.radians(25.0)
    max_tilt: float = 0.3
    fingers: tuple[str, ...] | None = None
    collision_margin: float = 0.002
    grasp_penetration: float = 0.002
    approach_height: float = 0.10
    self_margin: float = -0.001
    table_clearance: float = 0.002
    flat_pad_clearance: float = 0.005
    flat_top_margin: float = 0.003
    envelope_tilts: tuple[float, ...] = tuple(np.radians([10.0, 16.0, 22.0, 28.0, 34.0]))
    pinch_heights: int = 3
    nominal_mass: float = 0.10
    load_margin: float = 0.5
    com_uncertainty: float = 0.05
    lateral_margin: float = 0.3
    max_evaluations: int = 6
    score_tolerance: float = 0.05
    preference_step: float = 0.05
    families: tuple[str, ...] = ("top", "flat", "lateral")
    family_margin: float = 1.15
    torque_limit: float | None = None

    def __post_init__(self) -> None:
        for name in ("standoff", "min_width", "max_width", "max_residual", "max_tilt"):
            if not getattr(self, name) > 0:
                raise ValueError(f"PlannerOptions.{name} must be > 0, got {getattr(self, name)}")
        bad = [f for f in self.families if f not in FAMILY_NAMES]
        if bad or not self.families:
            raise ValueError(
                f"PlannerOptions.families must be some of {', '.join(FAMILY_NAMES)}, "
                f"got {self.families}"
            )
        if not self.family_margin >= 1.0:
            raise ValueError(f"PlannerOptions.family_margin must be >= 1, got {self.family_margin}")
        if self.torque_limit is not None and not (
            np.isfinite(self.torque_limit) and self.torque_limit > 0
        ):
            raise ValueError(
                f"PlannerOptions.torque_limit must be > 0 N*m, got {self.torque_limit}"
            )
        if self.fingers is not None:
            bad = [f for f in self.fingers if f not in FINGER_ORDER]
            if bad or not 1 <= len(self.fingers) <= 3:
                raise ValueError(
                    f"PlannerOptions.fingers must be 1-3 of {', '.join(FINGER_ORDER)}, "
                    f"got {self.fingers}"
                )
