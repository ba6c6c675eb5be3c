"""The open hand's path from one grasp to the next in a regrasp, and how far the fingers may
already be closed on it, checked against the object's estimate (its cloud's convex hull down
to the table, the planner's `collision.ObjectHull`) with the planner's margins.

Two ways over, tried in this order: a straight slide at the grasp height (a hand that keeps
its yaw moves along the object's side: nothing is in the way of the open fingers there on a
prism or a lying cylinder), then a hop `HOP` high; on each, the fingers closed part of the way
from the new plan's pregrasp towards its grasp (`PRECLOSE`, most first), then at the pregrasp.
The first (way, posture) that is clear is taken; when none is, the hop with the fingers at the
pregrasp, unchecked (the regrasp as it was before any check). The closing then starts from
that posture (`ContactClosing.start_at`): fewer free-space steps before the pads touch.

A path is clear when the hand at that posture, sampled every `STEP` along it (and at its
ends), keeps `collision_margin` from the hull and `table_clearance` above the table
(`PlannerOptions`), and the fingers keep `self_margin` apart. The opening posture the hand
leaves the old grasp in (the old plan's pregrasp) is the planner's, checked there.

Timing (min-jerk segments): each segment lasts long enough for both its mean speed to stay
within `SPEED` and its peak acceleration (5.77 d / T^2 for a min-jerk move of d in T) within
`ACCEL`, and at least `MIN_SEGMENT`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tacdexgrasp.core.trajectories import Pose, Waypoints
from tacdexgrasp.planning.collision import HandPoints, ObjectHull
from tacdexgrasp.planning.options import PlannerOptions

HOP = 0.012
"""[m] how high above the grasp height the open hand hops when it cannot slide (the pads then
pass over what a slide would meet at their height; the planner's approach is checked from
above)."""

SPEED = 0.15
"""[m/s] mean speed of a segment of the move: its min-jerk peak, 1.875 times this
(0.28 m/s), stays within the simulated mount's 0.3 m/s (`SimWrist.max_speed`); a real arm's
`ArmConfig.max_speed` clips it further."""

ACCEL = 3.0
"""[m/s^2] peak acceleration of a segment of the move (an open hand carrying nothing; the
12 mm rise of a hop at 0.15 s, the old hop's floor, is at this)."""

MIN_SEGMENT = 0.15
"""[s] shortest segment of the move."""

STEP = 0.003
"""[m] spacing of the poses checked along a path (the hull's voxel grid is 3 mm)."""

PRECLOSE = (0.7, 0.5, 0.3)
"""Shares of dq_grasp the fingers may already be closed on the way, most first: at 0.7 the
pads are 30% of the planner's standoff (12 mm: 3.6 mm) from their planned contacts, beyond the
collision margin (2 mm) that the check asks for every hand point anyway."""


def segment_time(distance: float) -> float:
    """[s] of a min-jerk segment over `distance` [m] within SPEED and ACCEL (module doc)."""
    d = abs(float(distance))
    return max(d / SPEED, float(np.sqrt(5.77 * d / ACCEL)), MIN_SEGMENT)


@dataclass(frozen=True)
class RegraspPath:
    """The move to the new grasp: the wrist's path, the hand's posture on it (16,) [rad],
    the share `preclose` of dq_grasp that posture is closed (0: the pregrasp) and the way
    (`slide`, `hop`, or `hop (unchecked)` when no posture was clear)."""

    path: Waypoints
    q: np.ndarray
    preclose: float
    way: str


def slide(here: Pose, target: Pose) -> Waypoints:
    """Straight from here to the target (one min-jerk segment)."""
    d = float(np.linalg.norm(target.position - here.position))
    return Waypoints([here, target], [segment_time(d)])


def hop(here: Pose, target: Pose) -> Waypoints:
    """Up `HOP`, across, and down onto the target."""
    up = np.array([0.0, 0.0, HOP])
    a, b = Pose(here.position + up, here.rotation), Pose(target.position + up, target.rotation)
    across = float(np.linalg.norm(b.position - a.position))
    t_hop = segment_time(HOP)
    return Waypoints([here, a, b, target], [t_hop, segment_time(across), t_hop])


def path_clear(
    hand: HandPoints, hull: ObjectHull, q: np.ndarray, path: Waypoints, options: PlannerOptions
) -> bool:
    """Whether the hand at posture q [rad] keeps the planner's margins (module doc) at the
    poses along `path` spaced `STEP` apart."""
    if hand.self_distance(q) < options.self_margin:
        return False
    points = hand.points(q)  # palm frame
    length = sum(
        float(np.linalg.norm(b.position - a.position))
        for a, b in zip(path.poses[:-1], path.poses[1:], strict=True)
    )
    times = np.linspace(0.0, path.duration, max(int(np.ceil(length / STEP)) + 1, 2))
    for t in times:
        pose = path.pose(float(t))
        world = points @ pose.rotation.T + pose.position
        if world[:, 2].min() - options.table_z < options.table_clearance:
            return False
        if hull.signed_distance(world).min() < options.collision_margin:
            return False
    return True


def plan_move(
    hand: HandPoints,
    cloud: np.ndarray,
    here: Pose,
    target: Pose,
    q_pregrasp: np.ndarray,
    dq_grasp: np.ndarray,
    options: PlannerOptions,
    preclose: tuple[float, ...] = PRECLOSE,
) -> RegraspPath:
    """The first clear (way, posture) of the module doc for a hand at `here` going to the new
    grasp's wrist pose `target` with the new plan's q_pregrasp and dq_grasp [rad]; the cloud
    (N, 3) [m] is the object's, the one the plans came from."""
    hull = ObjectHull(np.asarray(cloud, float), options.table_z)
    q_pre, dq = np.asarray(q_pregrasp, float), np.asarray(dq_grasp, float)
    for way, make in (("slide", slide), ("hop", hop)):
        path = make(here, target)
        for k in preclose:
            q = q_pre + k * dq
            if path_clear(hand, hull, q, path, options):
                return RegraspPath(path, q, float(k), way)
        if path_clear(hand, hull, q_pre, path, options):
            return RegraspPath(path, q_pre.copy(), 0.0, way)
    return RegraspPath(hop(here, target), q_pre.copy(), 0.0, "hop (unchecked)")
