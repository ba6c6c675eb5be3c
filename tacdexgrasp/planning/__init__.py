"""Grasp planning: the prediction stage of Algorithm 1 (pregrasp and grasp from a cloud).

`plan_grasp` turns a single-view segmented point cloud into a pregrasp (wrist pose and 16
joint angles) and the joint delta that closes the pads onto the object, choosing among
candidates of several kinds the one that needs the least force, in the grasp family that
carries the most. It uses no learned weights
and sees only the cloud, never the object's true shape or mass. One module per step:

1. `object_estimate`: horizontal axes, centre and extents, the hidden side completed by
   mirroring about the object's vertical symmetry planes.
2. `side_profile`: the pinch heights (the middle of the widest section, higher ones; one low
   height for a flat object) and the side curve of a section around each pad;
   `vertical_profile`: where contacts below the widest section of a round profile go.
3. `layouts`: which fingers oppose the thumb (three or two; wrapped around a round section).
4. `candidates`: pinches and enveloping grasps, across the narrow axis and (short objects)
   across the long one, each layout; `force_score` scores each by the least peak normal
   force that holds a nominal weight, its torque and a disturbance margin.
5. `ik`: wrist pose and joints that put each pad on its contact with its z along the inward
   normal, then the pregrasp that backs every pad off; `collision`: the hand's collision
   boxes (from the URDF, parsed once in `tacdexgrasp.hand.hand_description`) against the hull of
   the completed cloud, the table and the other fingers; `evaluate`: one candidate solved,
   checked and scored again.
6. `planner`: `plan_grasp`, best score first within each grasp family; `families`: the
   families (`top` from above, `flat`: a low object's pinch and `flat.edge_candidates`,
   `lateral`: `lateral.lateral_candidates`, the hand beside a standing object) and the
   choice among their best plans by estimated grip capacity; `plan`: the `GraspPlan` it
   returns (its `family`, `capacity`, `approach` direction and the other families'
   `alternatives`).

`options` holds `PlannerOptions` and `GraspPlanningError`; `grasp_file` reads and writes
grasps from other planners.

Frames: world z up, the table top at `table_z` [m]; a wrist pose is the palm frame in the
world. Palm frame: fingers along +x, curling toward -z, spaced along y; the thumb opposes
them across x. A top-down grasp has palm z = world up.
"""

from tacdexgrasp.planning.object_estimate import ObjectEstimate, estimate_object
from tacdexgrasp.planning.options import REASONS, GraspPlanningError, PlannerOptions
from tacdexgrasp.planning.plan import GraspPlan, PlannedContact
from tacdexgrasp.planning.planner import plan_grasp

__all__ = [
    "REASONS",
    "GraspPlan",
    "GraspPlanningError",
    "ObjectEstimate",
    "PlannedContact",
    "PlannerOptions",
    "estimate_object",
    "plan_grasp",
]
