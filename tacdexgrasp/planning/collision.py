"""Collision checks of a planned hand against the object estimate and the table.

The hand is a set of points sampled on the URDF's collision boxes (from the shared
`hand_description`); the object is the convex hull of the mirror-completed cloud, extended
down to the table. At the grasp only the used pads may touch the hull; at the pregrasp and
on the way straight down to it every hand point keeps `collision_margin` from it. Every hand
point, pads included, stays `table_clearance` above the table, and no point of a finger's
distal links (middle, tip, pad) comes within `self_margin` of another finger's distal boxes
(the simulator lets fingers pass through each other; the real hand does not).
Lengths [m].
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.spatial import ConvexHull, QhullError

from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.hand.hand_description import hand_links
from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.hand.leap_hand import PAD_LINKS, URDF_PATH
from tacdexgrasp.planning.options import GraspPlanningError, PlannerOptions

SAMPLE_PITCH = 0.008
"""Largest spacing of the sample points on a collision box's faces [m]."""


@functools.cache
def link_box_points(urdf_path: str | Path = URDF_PATH) -> dict[str, np.ndarray]:
    """Sample points on the faces of every link's collision boxes, in the link frame:
    {link: (K, 3)} [m], links in URDF order (links without boxes left out)."""
    out: dict[str, list[np.ndarray]] = {}
    for link in hand_links(urdf_path):
        for box in link.collisions:
            if box.kind != "box":
                continue
            size = np.array(box.size)
            axes = [
                np.linspace(-s / 2, s / 2, max(2, int(np.ceil(s / SAMPLE_PITCH)) + 1)) for s in size
            ]
            grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
            on_face = np.any(np.isclose(np.abs(grid), size / 2), axis=1)
            R = pin.rpy.rpyToMatrix(*box.rpy)
            out.setdefault(link.name, []).append(grid[on_face] @ R.T + np.array(box.xyz))
    points = {name: np.concatenate(pts) for name, pts in out.items()}
    for pts in points.values():
        pts.setflags(write=False)  # shared through the cache
    return points


DISTAL_LINKS: tuple[str, ...] = ("middle", "tip", "pad")
"""Link suffixes of each finger checked against the other fingers."""


@functools.cache
def distal_boxes(urdf_path: str | Path = URDF_PATH) -> dict[str, list[tuple]]:
    """{finger: [(link, centre (3,), rotation (3, 3), half size (3,)), ...]} of each finger's
    distal collision boxes, in their link frames [m]."""
    out: dict[str, list[tuple]] = {f: [] for f in FINGERS}
    for link in hand_links(urdf_path):
        finger, _, part = link.name.partition("_")
        if finger not in out or part not in DISTAL_LINKS:
            continue
        for box in link.collisions:
            if box.kind == "box":
                R = pin.rpy.rpyToMatrix(*box.rpy)
                out[finger].append((link.name, np.array(box.xyz), R, np.array(box.size) / 2))
    return out


class HandPoints:
    """Sample points on the hand's collision boxes, in the palm frame at a configuration."""

    def __init__(self, kin: HandKinematics, urdf_path: str | Path = URDF_PATH):
        self.kin = kin
        self._links = [
            (kin.model.getFrameId(name), pts)
            for name, pts in link_box_points(urdf_path).items()
            if kin.model.existFrame(name)
        ]
        points = link_box_points(urdf_path)
        self._distal = {
            f: [(kin.model.getFrameId(link), c, R, h, points[link]) for link, c, R, h in boxes]
            for f, boxes in distal_boxes(urdf_path).items()
        }

    def self_distance(self, q: np.ndarray, fingers: tuple[str, ...] = FINGERS) -> float:
        """Least depth-signed gap [m] between the distal links of different fingers at q [rad]:
        how far a sample point of one finger stays outside another finger's boxes (negative:
        inside)."""
        self.kin.update(q)
        placed = {}
        for f in fingers:
            boxes, world = [], []
            for fid, c, R, half, pts in self._distal[f]:
                M = self.kin.data.oMf[fid]
                boxes.append((M.rotation @ c + M.translation, M.rotation @ R, half))
                world.append(pts @ M.rotation.T + M.translation)
            placed[f] = (boxes, np.concatenate(world))
        gap = np.inf
        for i, a in enumerate(fingers):
            for b in fingers[i + 1 :]:
                for pts, boxes in ((placed[a][1], placed[b][0]), (placed[b][1], placed[a][0])):
                    for centre, Rw, half in boxes:
                        local = np.abs((pts - centre) @ Rw) - half
                        gap = min(gap, float(local.max(axis=1).min()))
        return gap

    def points(self, q: np.ndarray, skip: tuple[str, ...] = ()) -> np.ndarray:
        """(K, 3) palm-frame points [m] at q [rad], leaving out the pads of fingers `skip`."""
        self.kin.update(q)
        skipped = {self.kin.model.getFrameId(PAD_LINKS[f]) for f in skip}
        out = []
        for fid, pts in self._links:
            if fid in skipped:
                continue
            M = self.kin.data.oMf[fid]
            out.append(pts @ M.rotation.T + M.translation)
        return np.concatenate(out)


class ObjectHull:
    """Convex hull of the completed cloud down to the table: signed distance (lower bound
    outside, depth inside as a negative number) [m].

    mirror_z: None extends the cloud straight down to the table (the object is taken to
    stand straight under what is seen); a height above the table [m] instead mirrors the
    part above it to below it (a round profile, as `vertical_profile` takes it)."""

    def __init__(self, points: np.ndarray, table_z: float, mirror_z: float | None = None):
        floor = points.copy()
        if mirror_z is None:
            floor[:, 2] = table_z
        else:
            z_w = table_z + mirror_z
            floor = floor[floor[:, 2] > z_w]
            floor[:, 2] = np.maximum(2 * z_w - floor[:, 2], table_z)
        pts = np.concatenate([points, floor])
        # A 3 mm voxel grid keeps the hull small without moving its faces by much.
        cells = np.round(pts / 0.003).astype(np.int64)
        cells -= cells.min(axis=0)
        span = cells.max(axis=0) + 1
        keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
        _, first = np.unique(keys, return_index=True)
        try:
            hull = ConvexHull(pts[first])
        except (QhullError, ValueError) as exc:
            raise GraspPlanningError(
                "bad_cloud", f"the cloud spans no volume (its convex hull failed: {exc})"
            ) from None
        self.eq = hull.equations
        self.lo, self.hi = pts.min(axis=0), pts.max(axis=0)

    def signed_distance(self, p: np.ndarray, far: float = 0.02) -> np.ndarray:
        """Signed distance of points (N, 3) [m]; points over `far` [m] outside the bounding
        box report that box distance."""
        out = np.maximum(self.lo - p, p - self.hi).max(axis=1)
        near = out < far
        if near.any():
            out[near] = (p[near] @ self.eq[:, :3].T + self.eq[:, 3]).max(axis=1)
        return out


def find_collision(
    hand: HandPoints,
    hull: ObjectHull,
    fingers: tuple[str, ...],
    q_grasp: np.ndarray,
    q_pre: np.ndarray,
    t: np.ndarray,
    R: np.ndarray,
    options: PlannerOptions,
) -> str | None:
    """None if the hand (palm at position t [m], rotation R in the world) is clear of the
    object's hull, the table and itself at the grasp q_grasp [rad] (`grasp_collision`) and
    at the pregrasp q_pre [rad] (`pregrasp_collision`), else what touches."""
    return grasp_collision(hand, hull, fingers, q_grasp, t, R, options) or pregrasp_collision(
        hand, hull, q_pre, t, R, options
    )


def grasp_collision(
    hand: HandPoints,
    hull: ObjectHull,
    fingers: tuple[str, ...],
    q_grasp: np.ndarray,
    t: np.ndarray,
    R: np.ndarray,
    options: PlannerOptions,
) -> str | None:
    """At the grasp q_grasp [rad]: only the pads of `fingers` may touch the hull (other links
    at most `grasp_penetration` deep), every point stays `table_clearance` above the table
    and the fingers `self_margin` apart. None if clear, else what touches."""
    links = hand.points(q_grasp, skip=fingers) @ R.T + t
    depth = -hull.signed_distance(links).min()
    if depth > options.grasp_penetration:
        return f"a hand link sits {depth * 1000:.1f} mm inside the object at the grasp"
    low = (hand.points(q_grasp) @ R.T + t)[:, 2].min() - options.table_z
    if low < options.table_clearance:
        return f"the hand reaches {low * 1000:.1f} mm above the table at the grasp"
    gap = hand.self_distance(q_grasp)
    if gap < options.self_margin:
        return f"two fingers come {gap * 1000:.1f} mm close at the grasp"
    return None


def pregrasp_collision(
    hand: HandPoints,
    hull: ObjectHull,
    q_pre: np.ndarray,
    t: np.ndarray,
    R: np.ndarray,
    options: PlannerOptions,
    approach=(0.0, 0.0, -1.0),
) -> str | None:
    """At the pregrasp q_pre [rad] and on the way to it along the unit world direction
    `approach` (default straight down) nothing comes within `collision_margin` of the hull;
    the hand stays `table_clearance` above the table and the fingers `self_margin` apart.
    None if clear, else what touches."""
    gap = hand.self_distance(q_pre)
    if gap < options.self_margin:
        return f"two fingers come {gap * 1000:.1f} mm close at the pregrasp"
    pre = hand.points(q_pre) @ R.T + t
    back = -np.asarray(approach, float)
    for dz in np.linspace(0.0, options.approach_height, 6):
        sd = hull.signed_distance(pre + dz * back).min()
        if sd < options.collision_margin:
            return (
                f"the pregrasp hand comes {sd * 1000:.1f} mm from the object {dz * 1000:.0f} mm "
                f"before the pregrasp (needs {options.collision_margin * 1000:.0f} mm)"
            )
    if pre[:, 2].min() - options.table_z < options.table_clearance:
        return "the pregrasp hand touches the table"
    return None
