"""Grasp families and the choice among them by estimated grip capacity.

FAMILIES: "top" (a pinch or an enveloping grasp from above, `candidates`), "flat" (a flat
object's low pinch from above, or an edge pinch of one thinner than a pad, `flat`) and
"lateral" (the hand beside a standing object, `lateral`). Within a family the planner
searches by force score, as before; each family's best plan then gets its estimated
capacity: `planning.grip_capacity` for its planned contacts with each finger's normal-force
cap at the grasp posture at `PlannerOptions.torque_limit`, the controller's starting cone
(friction_margin * mu_init, the planner knows no friction) and the moment about the
estimated centre of mass (`candidates.com_reference`: the cloud's centroid, or the probe's
estimate through `off_center`). It is a weight [N]: the heaviest object the plan holds
under those assumptions; no truth enters it. The plan with the largest capacity is taken,
a family other than "top" only when it carries `family_margin` times more than the best
"top" plan (one rule for every object). Lengths [m], forces [N].
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.hand.leap_hand import FULL_HAND_CURRENT, joint_torque_limit
from tacdexgrasp.planning.candidates import (
    Candidate,
    com_reference,
    enumerate_candidates,
    problem,
    score_candidates,
)
from tacdexgrasp.planning.flat import edge_candidates
from tacdexgrasp.planning.force_score import nominal_friction
from tacdexgrasp.planning.grip_capacity import grip_capacity, planned_caps
from tacdexgrasp.planning.ik import IKProblem
from tacdexgrasp.planning.lateral import lateral_candidates, lateral_problem
from tacdexgrasp.planning.object_estimate import ObjectEstimate
from tacdexgrasp.planning.options import FAMILY_NAMES, GraspPlanningError, PlannerOptions

FAMILIES: tuple[str, ...] = FAMILY_NAMES
"""The grasp families, in the order of preference on a tie."""


def family_candidates(
    est: ObjectEstimate, options: PlannerOptions
) -> tuple[list[Candidate], list[GraspPlanningError]]:
    """Every candidate of the families in `options.families`, with its force score, and the
    errors of the grasp directions that gave none."""
    out, errors = enumerate_candidates(est, options)
    out = [c for c in out if c.family in options.families]
    extra = lateral_candidates(est, options) + edge_candidates(est, options)
    out += score_candidates(est, extra, options, build=family_problem)
    return out, errors


def family_problem(
    candidate: Candidate, k: float, posture: np.ndarray | None, options: PlannerOptions
) -> IKProblem:
    """The IK problem of any family's candidate (`lateral.lateral_problem` for a lateral
    one, else `candidates.problem`)."""
    if candidate.family == "lateral":
        return lateral_problem(candidate, k, posture, options)
    return problem(candidate, k, posture, options)


def torque_limit(options: PlannerOptions) -> float:
    """The joint torque [N*m] the capacity estimate assumes (`PlannerOptions.torque_limit`,
    else the full hand's)."""
    if options.torque_limit is not None:
        return float(options.torque_limit)
    return joint_torque_limit(FULL_HAND_CURRENT)


def estimated_capacity(plan, kin: HandKinematics, options: PlannerOptions) -> float:
    """A plan's estimated capacity [N] (module doc); `kin` is updated in place."""
    points, normals, caps = planned_caps(plan, kin, torque_limit(options))
    com = com_reference(plan.estimate, options)
    return grip_capacity(points, normals, caps, nominal_friction(), com)


def choose(plans: dict, options: PlannerOptions):
    """The plan to take from {family: plan with its capacity}: the largest capacity, a
    family other than "top" only beyond `family_margin` times the best "top" plan's."""

    def key(item):
        family, plan = item
        cap = plan.capacity if np.isfinite(plan.capacity) else 0.0
        factor = 1.0 if family == "top" or "top" not in plans else 1.0 / options.family_margin
        return (cap * factor, -FAMILIES.index(family))

    return max(plans.items(), key=key)[1]
