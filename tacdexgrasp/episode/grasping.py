"""The prediction and grasping stages' actions: `predict` (capture a cloud, plan a grasp),
`grasp` (the approach to the pregrasp; the closing follows in the tick) and the plan's grip
capacity and force floor measured from the simulation's truth for the metrics.

`GraspStages` is a part of `Episode` (`episode.runner`), written apart: it uses the Episode's
rig, plan, metrics and stage.
"""

from __future__ import annotations

from dataclasses import replace

from tacdexgrasp.core.trajectories import approach
from tacdexgrasp.core.types import GRAVITY
from tacdexgrasp.episode.stages import Stage
from tacdexgrasp.planning.force_floor import plan_force_floor
from tacdexgrasp.planning.grasp_planner import GraspPlan, GraspPlanningError, PlannerOptions
from tacdexgrasp.planning.grip_capacity import plan_capacity
from tacdexgrasp.planning.lateral import approach_for
from tacdexgrasp.planning.planner import plan_grasp
from tacdexgrasp.runtime.prediction import capture_cloud


class GraspStages:
    """The prediction and grasping stages of `Episode` (module doc)."""

    def predict(self) -> GraspPlan | None:
        """Prediction stage: capture a segmented point cloud and plan a grasp from it."""
        self._require("predict")
        try:
            self._cloud = capture_cloud(self.rig.camera)
            self.plan = plan_grasp(self._cloud, self.kin, self._planner_options())
        except GraspPlanningError as exc:
            self._fail(f"grasp planning failed: {exc}")
            return None
        self._set_stage(Stage.PREDICTED)
        return self.plan

    def _planner_options(self) -> PlannerOptions:
        """The configured planner options, the capacity estimate's torque limit set from the
        rig's own (`hardware.Hand.torque_limit`) unless configured."""
        options = self.config.planner
        if options.torque_limit is None:
            options = replace(options, torque_limit=float(self.rig.hand.torque_limit))
        return options

    def grasp(self) -> None:
        """Grasping stage: move to the pregrasp, then close the fingers onto the object."""
        self._require("grasp")
        plan = self.plan
        assert plan is not None
        self.safety.frozen.clear()
        self._measure_capacity(plan)
        planned = isinstance(plan, GraspPlan)  # else a grasp file's GraspTarget
        self.metrics.grasp_family = plan.family if planned else ""
        self.rig.hand.command(plan.q_pregrasp)
        start = self.rig.wrist.commanded_pose()
        target = plan.wrist if plan.wrist is not None else start  # joints-only grasp files
        # a lateral grasp comes in sideways; a grasp file's from its palm's rotation
        direction = plan.approach if planned else approach_for(target.rotation)
        self.rig.wrist.follow(
            approach(start, target, clearance=0.10, duration=2.0, direction=direction)
        )
        self._set_stage(Stage.APPROACH)

    def _measure_capacity(self, plan) -> None:
        """The plan's grip capacity and force floor from the simulation's truth, for the
        metrics (analysis figures: no controller sees them). Only for a planned grasp (a grasp
        file names no contacts) on a simulated rig."""
        if not isinstance(plan, GraspPlan) or self.truth is None:
            return
        if plan.wrist is None or not plan.contacts:
            return
        truth = self.truth
        weight = truth.object_mass() * GRAVITY
        mu, com = truth.object_friction(), truth.object_com()
        self.metrics.grip_capacity = plan_capacity(
            plan, self.kin, self.rig.hand.torque_limit, mu, weight, com
        )
        self.metrics.force_floor = plan_force_floor(
            plan, self.kin, self.rig.hand.torque_limit, mu, weight, com
        )
