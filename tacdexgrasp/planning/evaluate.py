"""One candidate solved and checked: IK, the pregrasp, collisions, the force score again.

The grasp IK (`ik.solve_grasp`) must put every pad within `max_residual` of its contact and
`max_normal_error` of its normal. The pregrasp backs each pad off its contact: along the
normal for a pinch; horizontally outward for a contact below the widest section, by the
standoff plus how much wider the object is above it (so the descent clears the widest
section). Then the pregrasp clearance and the collision checks (`collision`); a candidate
that passes is scored again at the contacts the IK reached. Lengths [m], angles [rad].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tacdexgrasp.core.trajectories import Pose
from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS
from tacdexgrasp.hand.workspace import check_wrist_position
from tacdexgrasp.planning.candidates import Candidate, com_reference
from tacdexgrasp.planning.collision import (
    HandPoints,
    ObjectHull,
    grasp_collision,
    pregrasp_collision,
)
from tacdexgrasp.planning.force_score import score_contacts
from tacdexgrasp.planning.ik import (
    IKProblem,
    PadKinematics,
    solve_grasp,
    solve_pregrasp,
    surface_point,
)
from tacdexgrasp.planning.lateral import approach_direction as lateral_approach
from tacdexgrasp.planning.object_estimate import ObjectEstimate
from tacdexgrasp.planning.options import PlannerOptions
from tacdexgrasp.planning.plan import DOWN, GraspPlan, PlannedContact

GRASP_JOINT_MARGIN = 0.02
"""How far inside its limits each joint stays at the grasp [rad]."""

PREGRASP_JOINT_MARGIN = 0.005
"""How far inside its limits each joint stays at the pregrasp [rad]."""


@dataclass(frozen=True)
class Outcome:
    """A solved candidate: its plan (None when it failed), a failure score (lower: closer to
    passing) and the failure (reason, message, details) or None."""

    plan: GraspPlan | None
    fail_score: float
    failure: tuple[str, str, dict] | None


def evaluate(
    problem: IKProblem,
    candidate: Candidate,
    estimate: ObjectEstimate,
    kin: HandKinematics,
    hand: HandPoints,
    hull: ObjectHull,
    options: PlannerOptions,
    postures: tuple[np.ndarray | None, ...] = (None,),
) -> Outcome:
    """Solve `problem` (built from `candidate`), check it with the unused fingers at each of
    `postures` (abd, flex, pip, dip) [rad] in turn (None: as in the problem) until one is
    clear, and score the reached contacts about the centroid of `estimate` (the object's,
    not the candidate's turned frame), moved by `options.off_center` (`com_reference`)."""
    est = problem.estimate
    max_tilt = options.max_tilt if candidate.max_tilt is None else candidate.max_tilt
    grasp = solve_grasp(problem, kin, max_tilt, GRASP_JOINT_MARGIN)
    t, R, q_grasp = grasp.t, grasp.R, grasp.q
    pk = PadKinematics(kin, problem.pads)
    contacts, pos_err, ang_err = [], [], []
    targets, normals = {}, {}
    for f, (p, z, _Jp, _Jz) in pk.at(q_grasp).items():
        pw, zw = t + R @ p, R @ z
        s = float(est.to_local(pw)[0])
        point, n = surface_point(problem, f, s)
        contacts.append(PlannedContact(f, point, n))
        pos_err.append(float(np.linalg.norm(pw - point)))
        ang_err.append(float(np.arccos(np.clip(zw @ n, -1.0, 1.0))))
        targets[f] = point - _backoff(problem, candidate, f, s, n, options)
        normals[f] = n
    residual, normal_error = max(pos_err), max(ang_err)
    fail_score = residual + 0.01 * normal_error
    details = {"residual": residual, "normal_error": normal_error, "cost": grasp.cost}
    try:  # the wrist's box (the palm at least 5 cm above the table: a lateral grasp's limit)
        check_wrist_position(t - np.array([0.0, 0.0, options.table_z]), "planned palm position")
    except ValueError as exc:
        return Outcome(None, fail_score + 0.5, ("collision", str(exc), details))
    if residual > options.max_residual or normal_error > options.max_normal_error:
        message = (
            f"the pads reach the planned contacts only within {residual * 1000:.1f} mm "
            f"and {np.degrees(normal_error):.0f} deg (limits "
            f"{options.max_residual * 1000:.1f} mm, "
            f"{np.degrees(options.max_normal_error):.0f} deg); object "
            f"{estimate.extents[1] * 1000:.0f} mm wide, {estimate.extents[0] * 1000:.0f} mm long"
        )
        return Outcome(None, fail_score + 1.0, ("ik_residual", message, details))
    clear_postures, failures = [], []
    for posture in postures:  # the grasp first: a collision there needs no pregrasp
        q = _with_posture(q_grasp, candidate, posture)
        failure = grasp_collision(hand, hull, problem.pads, q, t, R, options)
        if failure is None:
            clear_postures.append(posture)
        else:
            failures.append(failure)
    if not clear_postures:
        return Outcome(None, fail_score + 0.5, ("collision", failures[0], details))
    q_pre = solve_pregrasp(problem, kin, grasp, targets, normals, PREGRASP_JOINT_MARGIN)
    clear = []  # pregrasp clearance: each pad's distance from its contact along the normal
    for f, (p, _z, _Jp, _Jz) in pk.at(q_pre).items():
        c = next(c for c in contacts if c.finger == f)
        clear.append(float(-(t + R @ p - c.point) @ c.normal))
    if min(clear) < 0.5 * options.standoff:
        message = (
            f"the pregrasp backs a pad off only {min(clear) * 1000:.1f} mm "
            f"(wanted {options.standoff * 1000:.0f} mm)"
        )
        return Outcome(None, fail_score + 0.5, ("ik_residual", message, details))
    approach = lateral_approach(R) if candidate.family == "lateral" else np.array(DOWN)
    for posture in clear_postures:
        q = _with_posture(q_pre, candidate, posture)
        failure = pregrasp_collision(hand, hull, q, t, R, options, approach)
        if failure is None:
            q_grasp = _with_posture(q_grasp, candidate, posture)
            q_pre = _with_posture(q_pre, candidate, posture)
            break
    if failure is not None:
        return Outcome(None, fail_score + 0.5, ("collision", failure, details))
    score = score_contacts(
        np.array([c.point for c in contacts]),
        np.array([c.normal for c in contacts]),
        com_reference(estimate, options),
        estimate.axes,
        float(estimate.extents[0]),
        options,
        with_controller=True,
    )
    thumb = next(c for c in contacts if c.finger == "thumb")
    mean_n = np.sum([c.normal for c in contacts if c.finger != "thumb"], axis=0)
    opposition = float(-thumb.normal @ mean_n / max(np.linalg.norm(mean_n), 1e-12))
    plan = GraspPlan(
        wrist=Pose(t.copy(), R.copy()),
        q_pregrasp=q_pre,
        dq_grasp=q_grasp - q_pre,
        fingers=problem.pads,
        contacts=tuple(contacts),
        residual=residual,
        normal_error=normal_error,
        opposition=opposition,
        off_center=candidate.layout.off_center,
        grasp_height=float(np.mean([c.point[2] for c in contacts])) - options.table_z,
        estimate=estimate,
        planning_time=0.0,  # plan_grasp sets the whole planning time
        pregrasp_clearance=min(clear),
        kind=candidate.kind,
        tilt=candidate.tilt,
        turned=candidate.turned,
        force=score,
        family=candidate.family,
        approach=tuple(float(a) for a in approach),
    )
    return Outcome(plan, fail_score, None)


def _backoff(
    problem: IKProblem,
    candidate: Candidate,
    finger: str,
    s: float,
    n: np.ndarray,
    options: PlannerOptions,
) -> np.ndarray:
    """(3,) [m] from the pregrasp pad target to the contact: `standoff` along the normal n
    for a horizontal normal; for a tilted one horizontally inward, by the standoff plus the
    widest section's extra half width at s."""
    if candidate.tilt == 0:
        return options.standoff * n
    if candidate.kind == "edge":  # straight out: backing off along n would go down
        horizontal = n - (n @ problem.estimate.axes[:, 2]) * problem.estimate.axes[:, 2]
        return options.standoff * horizontal / np.linalg.norm(horizontal)
    horizontal = n - (n @ problem.estimate.axes[:, 2]) * problem.estimate.axes[:, 2]
    horizontal /= np.linalg.norm(horizontal)
    hw = problem.curves[finger](s)[0]
    extra = hw * (1.0 / candidate.scale - 1.0)
    return (options.standoff + extra) * horizontal


def _with_posture(q: np.ndarray, candidate: Candidate, posture: np.ndarray | None) -> np.ndarray:
    """q (16,) [rad] with the candidate's unused fingers at `posture` (None: unchanged)."""
    out = q.copy()
    if posture is not None:
        for f in candidate.unused:
            out[list(FINGER_JOINTS[f])] = posture
    return out
