"""The prediction stage: a single-view segmented cloud from the rig's camera, then a plan.

The planner works from that cloud alone (no object model, no learned weights).
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.core.hardware import DepthCamera
from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.planning import (
    GraspPlan,
    GraspPlanningError,
    PlannerOptions,
    plan_grasp,
)

MIN_CLOUD_POINTS = 20
"""Fewer object points than this and no grasp is planned."""


def predict_grasp(camera: DepthCamera, kin: HandKinematics, options: PlannerOptions) -> GraspPlan:
    """Capture the object's cloud with `camera` and plan a grasp; GraspPlanningError if none."""
    return plan_grasp(capture_cloud(camera), kin, options)


def capture_cloud(camera: DepthCamera) -> np.ndarray:
    """The object's segmented cloud (N, 3) [m] from `camera`; GraspPlanningError when it has
    fewer than MIN_CLOUD_POINTS points."""
    points = np.asarray(camera.capture_object_cloud())
    if len(points) < MIN_CLOUD_POINTS:
        raise GraspPlanningError(
            "empty_cloud", f"the camera sees only {len(points)} object points", {}
        )
    return points
