"""Lateral grasps of standing objects: the hand beside the object, fingers stacked up its
side and wrapped around it, the thumb opposite.

The palm stands upright beside the object (palm y down, palm z horizontal and pointing
away from it), so the fingers, spaced along palm y, touch the far side one above the
other, the index lowest (the hand reaches only 22 mm past it along palm +y, 103 mm the
other way), and curl in horizontal planes; the thumb touches the near side at their middle
height. The
grasp is the top pinch turned a quarter turn about the grasp axis: what the pinch spreads
along the long axis (the fingers) this one spreads along the height. The hand approaches
horizontally, along -palm z (`approach_direction`). Candidates are offered for objects
whose top is at least `LATERAL_MIN_TOP` above the table, across the narrow axis and (a
footprint short enough) across the long one; the planner ranks them with the others by
force score, then picks among families by capacity (`families`). Lengths [m], angles [rad].
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.hand.leap_hand import FINGER_JOINTS, N_JOINTS, PAD_SIZE
from tacdexgrasp.planning.candidates import Candidate, grasp_frames
from tacdexgrasp.planning.ik import IKProblem
from tacdexgrasp.planning.layouts import FINGER_SPACING, Layout
from tacdexgrasp.planning.object_estimate import ObjectEstimate
from tacdexgrasp.planning.options import FINGER_ORDER, PlannerOptions
from tacdexgrasp.planning.side_profile import side_profile

LATERAL_MIN_TOP = 0.105
"""Lowest object top above the table [m] for a lateral grasp: two pads one above the other
at the hand's spacing, the lower one at LATERAL_LOW, the upper one half a pad and
`top_margin` below the top."""

LATERAL_LOW = 0.045
"""Lowest pad centre of a lateral grasp above the table [m]. The palm's origin sits about
8 mm above the index pad (palm y down), and the wrist's box keeps it at least 50 mm above
the table (`workspace.WORKSPACE_MIN`); the hand itself reaches only 22 mm below the pad."""

LATERAL_SPACING = FINGER_SPACING
"""Vertical spacing of the stacked pads [m] (the hand's natural spacing)."""


def lateral_candidates(est: ObjectEstimate, options: PlannerOptions) -> list[Candidate]:
    """Lateral candidates (module doc), unscored; none for an object lower than
    LATERAL_MIN_TOP or when `options.families` leaves the family out."""
    top = float(est.extents[2])
    if top < LATERAL_MIN_TOP or "lateral" not in options.families:
        return []
    out = []
    hi = top - options.top_margin - 0.5 * PAD_SIZE
    for frame, is_turned in grasp_frames(est, options):
        local = frame.to_local(frame.points)
        length = float(frame.extents[0])
        for n in (3, 2):
            fingers = FINGER_ORDER[:n] if options.fingers is None else tuple(options.fingers)
            span = LATERAL_SPACING * (len(fingers) - 1)
            if hi - span < LATERAL_LOW:
                continue
            # The stack centred on the object's middle height, kept inside [LATERAL_LOW, hi].
            mid = float(np.clip(0.5 * top, LATERAL_LOW + 0.5 * span, hi - 0.5 * span))
            heights = {f: mid - span / 2 + LATERAL_SPACING * i for i, f in enumerate(fingers)}
            heights["thumb"] = mid
            profile = side_profile(local, mid, length)
            off = 0.0 if options.off_center is None else float(options.off_center)
            layout = Layout(fingers, dict.fromkeys(fingers, off), off)
            out.append(
                Candidate(
                    kind="lateral",
                    frame=frame,
                    turned=is_turned,
                    layout=layout,
                    height=mid,
                    tilt=0.0,
                    profile=profile,
                    scale=1.0,
                    rank=int(is_turned),
                    family="lateral",
                    heights=heights,
                )
            )
            if options.fingers is not None:
                break
    return out


def lateral_problem(
    candidate: Candidate, k: float, posture: np.ndarray | None, options: PlannerOptions
) -> IKProblem:
    """The IK problem of a lateral `candidate`: fingers on the +k side of the frame's narrow
    axis, thumb on -k, the palm upright on the -k e_s side; unused fingers at `posture`."""
    est, lay = candidate.frame, candidate.layout
    pads = candidate.pads
    joints = np.array(sorted(j for f in pads for j in FINGER_JOINTS[f]))
    e_s, e_u, e_z = est.axes.T
    x_p = k * e_u
    R0 = np.column_stack([x_p, -e_z, np.cross(x_p, -e_z)])
    s0 = float(lay.off_center)
    s_target = dict.fromkeys(pads, s0)
    curves = {f: candidate.curve(s0) for f in pads}
    side = {f: k for f in lay.fingers} | {"thumb": -k}
    q_base = np.zeros(N_JOINTS)
    if posture is not None:
        for f in candidate.unused:
            q_base[list(FINGER_JOINTS[f])] = posture
    heights = {f: options.table_z + candidate.heights[f] for f in pads}
    return IKProblem(
        est, curves, options.table_z + candidate.height, pads, side, s_target, R0, q_base,
        joints, heights=heights,
    )  # fmt: skip


def approach_direction(R: np.ndarray) -> np.ndarray:
    """(3,) unit direction of a lateral grasp's last approach leg: along -palm z, made
    horizontal."""
    d = -np.asarray(R, float)[:, 2].copy()
    d[2] = 0.0
    return d / max(float(np.linalg.norm(d)), 1e-12)


def approach_for(R: np.ndarray) -> tuple[float, float, float]:
    """The approach direction (3,) for a grasp known only by its palm rotation R (a grasp
    file): sideways (`approach_direction`) when palm z is within 60 deg of horizontal, else
    down."""
    if abs(float(np.asarray(R, float)[2, 2])) < 0.5:
        return tuple(float(a) for a in approach_direction(R))
    return (0.0, 0.0, -1.0)
