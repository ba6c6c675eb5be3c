"""`plan_grasp`: from a segmented cloud to the grasp that needs the least force, in the
grasp family that carries the most (`families`).

Each family's candidates are searched on their own, as follows, and the best plan of each
family gets its estimated capacity; `families.choose` takes one (the others ride along in
`GraspPlan.alternatives`, for display).

The candidates (`candidates`) are scored by force before any IK, then solved and checked
(`evaluate`) best score first, with each posture of the unused fingers in turn (and, for a
grasp shifted off the centre, with the thumb on either side). A candidate that passes is
scored again at the contacts it reached; it is taken at once when no unsolved candidate
scores better by more than `score_tolerance`, else the search goes on, for at most
`max_evaluations` solves while one has passed (without one, until every candidate is
tried). When none passes, the error of the failure closest to passing is raised.
Lengths [m].
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.planning.candidates import UNUSED_POSTURES
from tacdexgrasp.planning.collision import HandPoints, ObjectHull
from tacdexgrasp.planning.evaluate import Outcome, evaluate
from tacdexgrasp.planning.families import (
    FAMILIES,
    choose,
    estimated_capacity,
    family_candidates,
    family_problem,
)
from tacdexgrasp.planning.lateral import LATERAL_MIN_TOP
from tacdexgrasp.planning.object_estimate import estimate_object
from tacdexgrasp.planning.options import GraspPlanningError, PlannerOptions
from tacdexgrasp.planning.plan import GraspPlan


def plan_grasp(
    cloud: np.ndarray, kinematics: HandKinematics, options: PlannerOptions | None = None
) -> GraspPlan:
    """Plan a pregrasp and grasp (from above, or beside a standing object: `families`)
    from a segmented cloud (N, 3) [m], world frame (a `perception.PointCloud` is accepted
    too).

    `kinematics` is updated in place (its last configuration is left undefined). Raises
    GraspPlanningError (reason in REASONS) when no acceptable grasp exists.
    """
    start = time.perf_counter()
    options = options or PlannerOptions()
    est = estimate_object(cloud, options)
    length, width = float(est.extents[0]), float(est.extents[1])
    if width > options.max_width:
        raise GraspPlanningError(
            "too_wide",
            f"the object is {width * 1000:.0f} mm across its narrow axis; the hand opens to "
            f"{options.max_width * 1000:.0f} mm",
            {"width": width, "length": length},
        )
    if width < options.min_width:
        raise GraspPlanningError(
            "too_small",
            f"the object is {width * 1000:.0f} mm across; the pads need at least "
            f"{options.min_width * 1000:.0f} mm",
            {"width": width, "length": length},
        )
    candidates, errors = family_candidates(est, options)
    if not candidates:
        if errors:
            raise errors[0]
        raise GraspPlanningError(
            "too_small",
            f"no grasp of the families {', '.join(options.families)} fits an object "
            f"{est.extents[2] * 1000:.0f} mm tall (a lateral grasp needs its top at least "
            f"{LATERAL_MIN_TOP * 1000:.0f} mm up)",
            {"height": float(est.extents[2])},
        )
    hulls: dict[float | None, ObjectHull] = {}
    hand = HandPoints(kinematics)
    plans, failures, solved = {}, [], 0
    for family in FAMILIES:
        group = sorted(
            (c for c in candidates if c.family == family), key=lambda c: c.order(options)
        )
        if not group:
            continue
        best, fails, n = _search(group, est, kinematics, hand, hulls, options)
        solved += n
        failures += fails
        if best is not None:
            plans[family] = replace(best, capacity=estimated_capacity(best, kinematics, options))
    feasible = {f: p for f, p in plans.items() if p.force.feasible and p.capacity > 0}
    if plans and not feasible and errors:
        raise errors[0]  # only plans that hold nothing, where a direction gave none
    plans = feasible or plans
    if plans:
        chosen = choose(plans, options)
        others = tuple(p for p in plans.values() if p is not chosen)
        return replace(
            chosen,
            planning_time=time.perf_counter() - start,
            evaluated=solved,
            alternatives=others,
        )
    reason, message, details = min(failures, key=lambda o: o.fail_score).failure
    if errors and all(c.kind == "edge" for c in candidates):
        # Too low for a pinch, and the edge pinch that was tried failed too: say the first.
        first = errors[0]
        raise GraspPlanningError(
            first.reason, f"{first.args[0].split(': ', 1)[-1]}; an edge pinch failed too "
            f"({reason}: {message})", first.details,
        )  # fmt: skip
    raise GraspPlanningError(reason, message, details)


def _search(candidates, est, kinematics, hand, hulls, options):
    """The search of one family's candidates, sorted best score first (module doc): (the
    best plan that passed or None, the failed outcomes, solves)."""
    passed: list[tuple[float, GraspPlan]] = []  # (sort key at the reached contacts, plan)
    failures: list[Outcome] = []
    solved = 0
    for i, cand in enumerate(candidates):
        if passed and solved >= options.max_evaluations:
            break
        if cand.mirror_z not in hulls:
            hulls[cand.mirror_z] = ObjectHull(est.points, options.table_z, cand.mirror_z)
        postures = UNUSED_POSTURES if cand.unused else (None,)
        # The completed cloud is symmetric under a half turn about its centre, which maps a
        # centred layout with the thumb on one side onto the one with the thumb on the other:
        # the second yaw is tried only for a grasp shifted along the long axis.
        signs = (1.0, -1.0) if abs(cand.layout.off_center) > 1e-3 else (1.0,)
        for k in signs:
            p = family_problem(cand, k, None, options)
            hull = hulls[cand.mirror_z]
            outcome = evaluate(p, cand, est, kinematics, hand, hull, options, postures)
            solved += 1
            if outcome.plan is not None:
                key = outcome.plan.force.ratio * cand.preference(options)
                passed.append((key, outcome.plan))
                break
            failures.append(outcome)
        rest = candidates[i + 1 :]
        if passed and (
            not rest
            or min(passed, key=lambda kp: kp[0])[0]
            <= rest[0].order(options) * (1.0 + options.score_tolerance)
        ):
            break
    best = min(passed, key=lambda kp: kp[0])[1] if passed else None
    return best, failures, solved
