"""The prediction stage on the simulated rig: a single-view segmented cloud, then a plan.

The camera stands in for the paper's Azure Kinect with Segment Anything: it sees the scene
from one fixed viewpoint and keeps the pixels that hit the object. The planner works from
that cloud alone.
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.kinematics import HandKinematics
from tacdexgrasp.perception.depth_camera import DepthCamera
from tacdexgrasp.planning.grasp_planner import (
    GraspPlan,
    GraspPlanningError,
    PlannerOptions,
    plan_grasp,
)
from tacdexgrasp.sim.rig import SimRig

CAMERA_POSITION = (0.28, -0.24, 0.36)
"""Where the scene camera is mounted [m]."""

CAMERA_LOOK_AT = (0.0, 0.0, 0.03)


def scene_camera(noise_std: float = 0.001, seed: int = 0) -> DepthCamera:
    """The rig's fixed depth camera (1 mm depth noise by default)."""
    return DepthCamera(
        CAMERA_POSITION, CAMERA_LOOK_AT, width=160, height=120, fovy_deg=45.0,
        noise_std=noise_std, seed=seed,
    )  # fmt: skip


def predict_grasp(rig: SimRig, kin: HandKinematics, options: PlannerOptions) -> GraspPlan:
    """Capture the object's cloud on `rig` and plan a grasp; GraspPlanningError if none."""
    cloud = scene_camera().capture(rig.model, rig.data)
    if len(cloud.points) < 20:
        raise GraspPlanningError(
            "empty_cloud", f"the camera sees only {len(cloud.points)} object points", {}
        )
    return plan_grasp(np.asarray(cloud.points), kin, options)
