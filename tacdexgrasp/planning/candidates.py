"""Grasp candidates: every kind, direction, height and finger layout, scored before any IK.

For each grasp direction (across the narrow axis; also across the long axis when the object
is short enough for the hand to span it) the candidates are

- `pinch`: pads at the middle of the widest section and higher ones (a flat object: one
  low height), contact normals horizontal;
- `envelope`: on a curved vertical profile (`vertical_profile`), pads below the widest
  section at each of `options.envelope_tilts`, normals tilted up so that they carry part of
  the weight;

each with every finger layout that fits (thumb against three fingers, or against two:
four- and three-finger opposition). A candidate's planned contacts get their force score
(`force_score`) at once; `problem` turns a candidate, with a yaw sign (thumb on either
side) and a posture of the unused fingers, into its IK problem. Lengths [m], angles [rad].
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS, N_JOINTS, PAD_SIZE, URDF_PATH
from tacdexgrasp.planning.collision import distal_boxes
from tacdexgrasp.planning.force_score import ForceScore, load_cases, score_contacts
from tacdexgrasp.planning.ik import IKProblem, surface_point
from tacdexgrasp.planning.layouts import Layout, layouts
from tacdexgrasp.planning.object_estimate import ObjectEstimate
from tacdexgrasp.planning.options import FINGER_ORDER, GraspPlanningError, PlannerOptions
from tacdexgrasp.planning.side_profile import (
    CURVE_WINDOW,
    SideCurve,
    SideProfile,
    grasp_heights,
    side_profile,
)
from tacdexgrasp.planning.vertical_profile import vertical_profile

UNUSED_POSTURES: tuple[np.ndarray, ...] = (
    np.array([0.0, 1.6, 1.7, 1.2]),
    np.array([0.0, 0.0, 0.0, 0.0]),
    np.array([0.0, -0.25, 0.0, 0.0]),
)
"""Postures tried, in order, for a finger that does not grasp: curled in, straight, raised
(abd, flex, pip, dip) [rad]."""


TABLE_PREFILTER_MARGIN = 0.003
"""Extra height [m] `lowest_point` must leave above `table_clearance` for an envelope height
to be tried (the estimate takes the finger to point straight down; the IK turns it)."""


@dataclass(frozen=True)
class Candidate:
    """A grasp to try, before IK.

    kind: "pinch" or "envelope"; frame: the estimate whose axes give the grasp direction
    (thumb and fingers on either side of its narrow axis); turned: frame is the object's
    estimate turned a quarter turn (the grasp spans the long axis); layout: fingers and
    their long-axis targets; height: contact height above the table [m]; tilt: the contact
    normals' angle above the horizontal [rad]; profile: the side profile the side curves
    are fitted to; scale: half width at the contact over the profile's; score: the force
    score of the planned contacts (thumb on the -u side); mirror_z: for an envelope, the
    widest section's height above the table [m], about which the hidden lower part is
    taken to mirror the seen upper part (None for a pinch); rank: steps away from the
    preferred grasp (each pinch height above the widest section's middle, the turn).
    family: one of `families.FAMILIES`; heights: per-pad contact heights above the table
    [m] (a lateral grasp's stacked pads; None: `height` for all); max_tilt: the palm's
    roll/pitch bound [rad] (None: `PlannerOptions.max_tilt`).
    """

    kind: str
    frame: ObjectEstimate
    turned: bool
    layout: Layout
    height: float
    tilt: float
    profile: SideProfile
    scale: float
    score: ForceScore | None = None
    mirror_z: float | None = None
    rank: int = 0
    family: str = "top"
    heights: dict | None = None
    max_tilt: float | None = None
    curve_cache: dict = field(default_factory=dict, compare=False, repr=False)
    """Unscaled side curves of `profile` fitted so far, by long-axis target [m] (shared by
    the candidates on the same profile)."""

    def preference(self, options: PlannerOptions) -> float:
        """1 + `preference_step` per rank step: the factor on the score when sorting."""
        return 1.0 + options.preference_step * self.rank

    def order(self, options: PlannerOptions) -> float:
        """Sort key: the force score's ratio times the preference factor."""
        ratio = self.score.ratio if self.score is not None else np.inf
        return ratio * self.preference(options)

    def curve(self, s: float) -> SideCurve:
        """The side curve around long-axis coordinate s [m] at this candidate's section."""
        if self.frame.radius > 0:  # a round section: the circle itself
            return SideCurve.circle(self.frame.radius * self.scale)
        key = round(s, 6)
        if key not in self.curve_cache:
            self.curve_cache[key] = SideCurve.fit(self.profile, s - CURVE_WINDOW, s + CURVE_WINDOW)
        return self.curve_cache[key].scaled(self.scale)

    @property
    def pads(self) -> tuple[str, ...]:
        """Used pads, thumb first."""
        return ("thumb",) + self.layout.fingers

    @property
    def unused(self) -> tuple[str, ...]:
        """Non-thumb fingers that do not grasp."""
        return tuple(f for f in FINGER_ORDER if f not in self.layout.fingers)


def turned(est: ObjectEstimate) -> ObjectEstimate:
    """The estimate with its long and narrow axes swapped (a quarter turn about z)."""
    e_s, e_u, e_z = est.axes.T
    axes = np.column_stack([e_u, -e_s, e_z])
    extents = np.array([est.extents[1], est.extents[0], est.extents[2]])
    return ObjectEstimate(est.centre, axes, extents, est.points, est.radius)


def centroid(est: ObjectEstimate) -> np.ndarray:
    """The completed cloud's centroid (3,) [m]: the centre of its footprint at half its
    height (the completion is symmetric about the centre)."""
    return est.centre + est.axes[:, 2] * 0.5 * float(est.extents[2])


def com_reference(est: ObjectEstimate, options: PlannerOptions) -> np.ndarray:
    """Where the force score takes the weight to act (3,) [m]: the centroid, moved by
    `options.off_center` along the long axis (a grasp shifted over an estimated centre of
    mass is scored for the weight there)."""
    shift = 0.0 if options.off_center is None else float(options.off_center)
    return centroid(est) + shift * est.axes[:, 0]


def grasp_frames(est: ObjectEstimate, options: PlannerOptions) -> list[tuple[ObjectEstimate, bool]]:
    """(frame, turned) of each grasp direction: across the narrow axis, and across the long
    axis when it is no longer than `max_width` (not for a round footprint: the same)."""
    frames = [(est, False)]
    if est.radius == 0 and options.min_width <= est.extents[0] <= options.max_width:
        frames.append((turned(est), True))
    return frames


@functools.cache
def fingertip_reach(urdf_path: str | Path = URDF_PATH) -> tuple[float, float]:
    """(end, depth) [m] of the fingertips' distal boxes (tip and pad) in the pad frame: how
    far they reach beyond the pad centre along the pad's +x (toward the finger's end) and
    behind the sensing surface (-z); the largest over the fingers."""
    kin = HandKinematics(urdf_path)
    kin.update(np.zeros(N_JOINTS))
    end, depth = 0.0, 0.0
    for _finger, boxes in distal_boxes(urdf_path).items():
        pad_link = next(link for link, *_ in boxes if link.endswith("_pad"))
        pad = kin.data.oMf[kin.model.getFrameId(pad_link)]
        for link, centre, R, half in boxes:
            if not (link.endswith("_tip") or link.endswith("_pad")):
                continue
            M = pad.inverse() * kin.data.oMf[kin.model.getFrameId(link)]
            corners = np.array(list(itertools.product((-1.0, 1.0), repeat=3))) * half
            local = (corners @ R.T + centre) @ M.rotation.T + M.translation
            end, depth = max(end, local[:, 0].max()), max(depth, -local[:, 2].min())
    return float(end), float(depth)


def lowest_point(height: float, tilt: float) -> float:
    """Height above the table [m] of a fingertip's lowest point when its pad centre touches
    at `height` [m] with its normal tilted up by `tilt` [rad] and the finger pointing down
    (a pad frame's +x along the surface, downward)."""
    end, depth = fingertip_reach()
    return height - end * np.cos(tilt) - depth * np.sin(tilt)


def enumerate_candidates(
    est: ObjectEstimate, options: PlannerOptions
) -> tuple[list[Candidate], list[GraspPlanningError]]:
    """Every candidate with its force score, and the errors of the directions that gave none
    (e.g. too_small for an object too low to pinch)."""
    out: list[Candidate] = []
    errors: list[GraspPlanningError] = []
    for frame, is_turned in grasp_frames(est, options):
        try:
            out += _frame_candidates(frame, is_turned, options)
        except GraspPlanningError as exc:
            errors.append(exc)
    return score_candidates(est, out, options), errors


def score_candidates(
    est: ObjectEstimate, candidates: list[Candidate], options: PlannerOptions, build=None
) -> list[Candidate]:
    """`candidates` with their force scores at the planned contacts (thumb on the -u side),
    about the estimate's `com_reference`; `build(candidate, k, posture, options)` makes
    their IK problems (None: `problem`)."""
    build = problem if build is None else build
    scored = []
    length = float(est.extents[0])
    cases = load_cases(est.axes, length, options)
    for c in candidates:
        points, normals = planned_contacts(build(c, 1.0, None, options))
        score = score_contacts(
            points, normals, com_reference(est, options), est.axes, length, options, cases=cases
        )
        scored.append(replace(c, score=score, curve_cache=c.curve_cache))
    return scored


def _frame_candidates(frame: ObjectEstimate, is_turned: bool, options: PlannerOptions):
    """The pinch and envelope candidates of one grasp direction (family "flat" for an
    object too low for a pinch at `min_pad_clearance`, else "top")."""
    local = frame.to_local(frame.points)
    top = float(frame.extents[2])
    family = (
        "flat" if top < options.min_pad_clearance + PAD_SIZE / 2 + options.top_margin else "top"
    )
    length = float(frame.extents[0])
    out = []
    for rank, h in enumerate(grasp_heights(local, top, options)):
        profile = side_profile(local, h, length)
        cache: dict = {}  # side curves shared by the layouts at this section
        for lay in layouts(profile, options, frame.radius):
            kind = dict(kind="pinch", height=h, tilt=0.0, scale=1.0, rank=rank + int(is_turned))
            kind["family"] = family
            kind["curve_cache"] = cache
            out.append(
                Candidate(frame=frame, turned=is_turned, layout=lay, profile=profile, **kind)
            )
    vp = vertical_profile(local, top)
    if vp is None:
        return out
    profile = side_profile(local, vp.z_w, length)
    unscaled: dict = {}  # side curves of the widest section, shared by every tilt
    for tilt in options.envelope_tilts:
        z, scale = vp.contact_at(tilt)
        if lowest_point(z, tilt) < options.table_clearance + TABLE_PREFILTER_MARGIN:
            continue  # the fingertip would touch the table
        for lay in layouts(profile, options, frame.radius * scale):
            kind = dict(kind="envelope", height=z, tilt=tilt, scale=scale, mirror_z=vp.z_w)
            kind["family"] = family
            kind["curve_cache"] = unscaled
            out.append(
                Candidate(
                    frame=frame,
                    turned=is_turned,
                    layout=lay,
                    profile=profile,
                    rank=int(is_turned),
                    **kind,
                )
            )
    return out


def problem(
    candidate: Candidate, k: float, posture: np.ndarray | None, options: PlannerOptions
) -> IKProblem:
    """The IK problem of `candidate` with the fingers on the +k side of the frame's narrow
    axis (thumb on -k) and the unused fingers at `posture` (None: zeros); a lateral one's
    is `lateral.lateral_problem` (`families.family_problem` picks)."""
    est, lay = candidate.frame, candidate.layout
    pads = candidate.pads
    joints = np.array(sorted(j for f in pads for j in FINGER_JOINTS[f]))
    s_centroid = float(np.mean(list(lay.s_targets.values())))
    x_p = k * est.axes[:, 1]
    z_p = est.axes[:, 2]
    R0 = np.column_stack([x_p, np.cross(z_p, x_p), z_p])
    # Palm +y runs along -k e_s: index keeps the palm +y end of the row.
    s_target = {f: s_centroid - k * (lay.s_targets[f] - s_centroid) for f in lay.fingers}
    s_target["thumb"] = s_centroid
    curves = {f: candidate.curve(s) for f, s in s_target.items()}
    side = {f: k for f in lay.fingers} | {"thumb": -k}
    q_base = np.zeros(N_JOINTS)
    if posture is not None:
        for f in candidate.unused:
            q_base[list(FINGER_JOINTS[f])] = posture
    height = options.table_z + candidate.height
    tilts = dict.fromkeys(pads, candidate.tilt)
    return IKProblem(est, curves, height, pads, side, s_target, R0, q_base, joints, tilts=tilts)


def planned_contacts(p: IKProblem) -> tuple[np.ndarray, np.ndarray]:
    """(points (m, 3), inward normals (m, 3)) [m] of the problem's targets, pads in order."""
    pairs = [surface_point(p, f, p.s_target[f]) for f in p.pads]
    return np.array([a for a, _ in pairs]), np.array([b for _, b in pairs])
