"""Plan a top-down fingertip grasp from a single-view segmented point cloud.

The prediction stage of Algorithm 1 without learned weights: `plan_grasp` turns the cloud
into a pregrasp (wrist pose and 16 joint angles) and the joint delta that closes the pads
onto the object. It sees only the cloud, never the object's true shape.

Steps:
1. Object estimate: horizontal principal axes (PCA of the top cap's or of all xy points,
   refined to the minimum-area bounding rectangle); the centre from the top of the cloud
   (the top faces the camera, so both of its sides are seen: the vertex of a quadric fit
   where the top is curved, else the middle of the flat top, an edge no side face confirms
   moved out by half the sampling pitch) or, for a round footprint, a circle through the
   outline; then a mirror completion of the hidden side: objects are taken to be symmetric
   about the two vertical planes through their centre (boxes, lying or standing cylinders,
   capsules, spheres are), round and square ones also under a quarter turn.
2. Grasp height: the middle of the widest horizontal section, with the pad edge at least
   `min_pad_clearance` above the table (higher heights are tried next when the hand
   collides). There the surface is vertical, so the contact normals are horizontal; the
   side curve along the long axis is fitted around each pad (straight, or a conic bulge).
3. Layout: thumb on one side of the narrow axis, 2 or 3 fingers on the other, spread along
   the long axis at the hand's finger spacing (closer on short objects); elongated clouds
   are grasped `off_center` from their centre.
4. Inverse kinematics (scipy least_squares, analytic Jacobians from HandKinematics): wrist
   position, yaw and a small tilt plus the used fingers' joints, so that each pad centre
   lies on the side curve of the widest section with its sensor z along the inward normal.
   A second solve with the wrist fixed backs every pad `standoff` off along its normal: the
   pregrasp. dq_grasp is the difference.
5. Checks: residuals, joint limits, hand link points against the convex hull of the
   completed cloud (none inside at the pregrasp and on the way down to it; only pads at
   the grasp), and the table.

Frames: world z up, the table top at `table_z`; a wrist pose is the palm frame in the world.
Palm frame: fingers along +x, curling toward -z, spaced along y; the thumb opposes them
across x. A top-down grasp has palm z = world up.
"""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares
from scipy.spatial import ConvexHull, QhullError

from tacdexgrasp.kinematics import HandKinematics
from tacdexgrasp.leap_hand import FINGER_JOINTS, N_JOINTS, PAD_LINKS, PAD_SIZE, URDF_PATH
from tacdexgrasp.trajectories import Pose

FINGER_ORDER: tuple[str, ...] = ("index", "middle", "ring")
"""Non-thumb fingers in palm +y to -y order."""

FINGER_SPACING = 0.0455
"""Natural pad spacing along palm y [m]."""

ROUND_RATIO = 1.15
"""Footprints whose long/narrow extent ratio is below this are completed as 4-fold symmetric."""

CURVE_WINDOW = 0.016
"""Half length of the stretch of side profile fitted around each pad's target [m]."""

HEIGHT_STEP = 0.015
"""Step between the grasp heights tried on a tall object [m]."""

REASONS: tuple[str, ...] = (
    "bad_cloud", "empty_cloud", "too_small", "too_wide", "ik_residual", "collision",
)  # fmt: skip
"""Values of GraspPlanningError.reason."""

NOMINAL_FINGER = np.array([0.0, 0.9, 0.5, 0.3])
"""Start posture of a grasping finger (abd, flex, pip, dip) [rad]."""

NOMINAL_THUMB = np.array([1.4, 0.3, 0.2, 0.2])
"""Start posture of the thumb (base, mcp, pip, dip) [rad]."""

UNUSED_POSTURES: tuple[np.ndarray, ...] = (
    np.array([0.0, 1.6, 1.7, 1.2]),
    np.array([0.0, 0.0, 0.0, 0.0]),
    np.array([0.0, -0.25, 0.0, 0.0]),
)
"""Postures tried, in order, for a finger that does not grasp: curled in, straight, raised."""


class GraspPlanningError(RuntimeError):
    """No acceptable grasp: `reason` is one of REASONS; `details` holds the numbers."""

    def __init__(self, reason: str, message: str, details: dict | None = None):
        super().__init__(f"{reason}: {message}")
        self.reason = reason
        self.details = dict(details or {})


@dataclass(frozen=True)
class PlannerOptions:
    """Settings of `plan_grasp` (lengths [m], angles [rad]).

    off_center: shift of the grasp along the long axis (+ along ObjectEstimate.axes[:, 0])
        from the cloud's centre; None: `elongated_off_center` when the long extent exceeds
        `elongated_length`, else 0. It is clamped so the pads stay on the full-width part.
    standoff: pregrasp distance of each pad from its contact along the normal.
    table_z: table-top height; min_pad_clearance: lowest pad edge above the table;
    top_margin: lowest pad centre below the object's top.
    min_width, max_width: narrow extents the hand may grasp (the kinematics reach wider,
        with the thumb bent far back, but such grasps are not sound).
    max_residual: largest pad-to-contact distance at the grasp; max_normal_error: largest
        angle between a pad's z and the inward normal.
    max_tilt: largest roll/pitch of the palm away from facing straight down.
    fingers: force these non-thumb fingers (e.g. ("index", "middle")); None: by length.
    collision_margin: how far a hand point must stay outside the cloud's hull at the
        pregrasp; grasp_penetration: how deep a non-pad link point may sit inside it at the
        grasp (the hull is an estimate); approach_height: height of the checked descent.
    """

    off_center: float | None = None
    elongated_length: float = 0.15
    elongated_off_center: float = 0.04
    standoff: float = 0.012
    table_z: float = 0.0
    min_pad_clearance: float = 0.012
    top_margin: float = 0.008
    min_width: float = 0.02
    max_width: float = 0.12
    max_residual: float = 0.002
    max_normal_error: float = np.radians(25.0)
    max_tilt: float = 0.3
    fingers: tuple[str, ...] | None = None
    collision_margin: float = 0.002
    grasp_penetration: float = 0.002
    approach_height: float = 0.10

    def __post_init__(self) -> None:
        for name in ("standoff", "min_width", "max_width", "max_residual", "max_tilt"):
            if not getattr(self, name) > 0:
                raise ValueError(f"PlannerOptions.{name} must be > 0, got {getattr(self, name)}")
        if self.fingers is not None:
            bad = [f for f in self.fingers if f not in FINGER_ORDER]
            if bad or not 1 <= len(self.fingers) <= 3:
                raise ValueError(
                    f"PlannerOptions.fingers must be 1-3 of {', '.join(FINGER_ORDER)}, "
                    f"got {self.fingers}"
                )


@dataclass(frozen=True)
class ObjectEstimate:
    """What the cloud says about the object.

    centre: (3,) centre of the horizontal footprint, at table height [m]; axes: (3, 3)
    world columns (long, narrow, up); extents: (long, narrow, height) [m]; points: (N, 3)
    the mirror-completed cloud in the world [m]; radius: of a round footprint's widest
    circle [m], 0 when the footprint is not round.
    """

    centre: np.ndarray
    axes: np.ndarray
    extents: np.ndarray
    points: np.ndarray
    radius: float = 0.0

    def to_local(self, p: np.ndarray) -> np.ndarray:
        """World points (..., 3) -> (s, u, z) object coordinates [m]."""
        return (np.asarray(p) - self.centre) @ self.axes

    def to_world(self, local: np.ndarray) -> np.ndarray:
        """(s, u, z) object coordinates (..., 3) -> world points [m]."""
        return np.asarray(local) @ self.axes.T + self.centre


@dataclass(frozen=True)
class PlannedContact:
    """Where a pad is to touch: point (3,) on the estimated surface and the inward normal
    (3,) (from the pad into the object), world [m]."""

    finger: str
    point: np.ndarray
    normal: np.ndarray


@dataclass(frozen=True)
class GraspPlan:
    """A planned grasp (Algorithm 1: q_pregrasp and dq_grasp).

    wrist: palm pose in the world for the pregrasp and the grasp (the wrist does not move
    in between). q_pregrasp, dq_grasp: (16,) [rad], LEAP order; the grasp is their sum.
    fingers: pads used (thumb first); contacts: one PlannedContact per used pad.
    residual: largest pad-to-contact distance at the grasp [m]; normal_error: largest
    angle between a pad's z and its inward normal [rad]; opposition: -n_thumb . mean
    finger normal (1 = directly opposed); off_center: grasp shift along the long axis [m];
    grasp_height: contact height above the table [m]; planning_time [s].
    """

    wrist: Pose
    q_pregrasp: np.ndarray
    dq_grasp: np.ndarray
    fingers: tuple[str, ...]
    contacts: tuple[PlannedContact, ...]
    residual: float
    normal_error: float
    opposition: float
    off_center: float
    grasp_height: float
    estimate: ObjectEstimate
    planning_time: float
    pregrasp_clearance: float = field(default=0.0)
    """Smallest distance of a pad from its contact at the pregrasp [m]."""

    @property
    def q_grasp(self) -> np.ndarray:
        """Joint angles at the grasp (pads at the surface) [rad]."""
        return self.q_pregrasp + self.dq_grasp

    def contact(self, finger: str) -> PlannedContact:
        """The planned contact of `finger`; ValueError lists the used fingers."""
        for c in self.contacts:
            if c.finger == finger:
                return c
        raise ValueError(f"finger {finger!r} is not in this grasp; used: {', '.join(self.fingers)}")


# --- object estimate ---------------------------------------------------------------------


def _min_area_angle(xy: np.ndarray) -> float | None:
    """Direction [rad] of the long side of the minimum-area rectangle around xy points."""
    try:
        hull = ConvexHull(xy)
    except (QhullError, ValueError):
        return None
    pts = xy[hull.vertices]
    best, best_angle = np.inf, None
    edges = np.roll(pts, -1, axis=0) - pts
    for ex, ey in edges:
        a = np.arctan2(ey, ex)
        c, s = np.cos(a), np.sin(a)
        p = pts @ np.array([[c, -s], [s, c]])
        ext = p.max(axis=0) - p.min(axis=0)
        area = ext[0] * ext[1]
        if area < best:
            best = area
            best_angle = a if ext[0] >= ext[1] else a + np.pi / 2
    return best_angle


def _axes_from_angle(angle: float) -> np.ndarray:
    e_s = np.array([np.cos(angle), np.sin(angle), 0.0])
    if e_s[0] < -1e-9 or (abs(e_s[0]) <= 1e-9 and e_s[1] < 0):
        e_s = -e_s
    e_z = np.array([0.0, 0.0, 1.0])
    e_u = np.cross(e_z, e_s)
    return np.column_stack([e_s, e_u, e_z])


def estimate_object(cloud: np.ndarray, options: PlannerOptions | None = None) -> ObjectEstimate:
    """Axes, centre, extents and the mirror-completed cloud (see the module docstring)."""
    options = options or PlannerOptions()
    pts = _clean_cloud(cloud, options)
    pts = pts - np.array([0.0, 0.0, options.table_z])
    top = float(pts[:, 2].max())
    angle = _horizontal_angle(pts, top)
    axes = _axes_from_angle(angle)
    local = pts @ axes
    centre_su, curved = _top_centre(local, top)
    circle = _circle_fit(local, centre_su, top)
    radius = 0.0
    if circle is not None and circle.round:
        # A round footprint (sphere, standing cylinder): centre from a dome's vertex, else
        # from the circle through the outline; the sides seen only at a grazing angle are
        # completed from the ones seen face-on, a quarter turn away.
        if not curved.all():
            centre_su = circle.centre
        mirrored, extents = _mirror(local, centre_su, top)
        mirrored = np.concatenate([mirrored, mirrored[:, [1, 0, 2]]])
        radius = circle.radius if not curved.all() else 0.5 * float(extents[:2].max())
        extents[:2] = 2 * radius
    else:
        mirrored, extents = _mirror(local, centre_su, top)
        if extents[1] > extents[0]:  # the mirror made the other axis the longer: turn 90 deg
            angle += np.pi / 2
            axes = _axes_from_angle(angle)
            local = pts @ axes
            centre_su, _ = _top_centre(local, top)
            mirrored, extents = _mirror(local, centre_su, top)
        if extents[0] < ROUND_RATIO * extents[1]:  # square-ish: complete a quarter turn away
            mirrored = np.concatenate([mirrored, mirrored[:, [1, 0, 2]]])
            extents[:2] = extents[:2].max()
            radius = _completed_radius(mirrored)
    centre = np.array([0.0, 0.0, options.table_z]) + axes[:, :2] @ centre_su
    world = mirrored @ axes.T + centre
    return ObjectEstimate(centre, axes, extents, world, radius)


def _horizontal_angle(pts: np.ndarray, top: float) -> float:
    """Direction of the long horizontal axis [rad]: from the top cap when it is elongated
    (a box's top face, a lying cylinder's ridge: seen whole from any view above), else from
    all points; PCA refined to the minimum-area rectangle."""
    cap = pts[pts[:, 2] >= top - 0.005, :2]
    for xy, ratio in ((cap, 2.0), (pts[:, :2], 1.2)):
        if xy.shape[0] < 10:
            continue
        w, v = np.linalg.eigh(np.cov((xy - xy.mean(axis=0)).T))
        if w[1] > ratio * w[0]:
            rect = _min_area_angle(xy)
            return float(np.arctan2(v[1, 1], v[0, 1])) if rect is None else rect
    xy = pts[:, :2]
    w, v = np.linalg.eigh(np.cov((xy - xy.mean(axis=0)).T))
    return float(np.arctan2(v[1, 1], v[0, 1]))


def _mirror(local: np.ndarray, centre_su: np.ndarray, top: float):
    """Points mirrored about the two vertical planes through the centre (object frame,
    relative to the centre) and the extents (long, narrow, height) [m]."""
    rel = local - np.array([centre_su[0], centre_su[1], 0.0])
    signs = ((1, 1, 1), (1, -1, 1), (-1, 1, 1), (-1, -1, 1))
    mirrored = np.concatenate([rel * np.array(m) for m in signs])
    half = np.abs(rel[:, :2]).max(axis=0)
    return mirrored, np.array([2 * half[0], 2 * half[1], top])


def _completed_radius(rel: np.ndarray) -> float:
    """Radius [m] of a completed square-ish footprint if its outline is a circle (the
    outermost point of every 15 deg sector within 6% of the same distance), else 0."""
    r = np.linalg.norm(rel[:, :2], axis=1)
    k = np.floor((np.arctan2(rel[:, 1], rel[:, 0]) + np.pi) / np.radians(15.0)).astype(int)
    outline = np.array([r[k == i].max() for i in np.unique(k)])
    if outline.size < 20 or np.ptp(outline) > 0.06 * np.median(outline):
        return 0.0
    return float(np.median(outline))


@dataclass(frozen=True)
class _CircleFit:
    """Circle through the outline of the cloud's horizontal footprint (object frame)."""

    centre: np.ndarray
    radius: float
    rms: float
    coverage: float

    @property
    def round(self) -> bool:
        """Whether the footprint is a circle seen over a wide enough arc."""
        good_fit = self.rms < max(0.0015, 0.04 * self.radius)
        return good_fit and self.coverage >= np.radians(135) and 0.01 < self.radius < 0.1


def _circle_fit(local: np.ndarray, guess: np.ndarray, top: float) -> _CircleFit | None:
    """Algebraic circle fit through the outermost side point (below the top) of each 15 deg
    sector around the centre, iterated from `guess` [m]; None when too few sectors."""
    side = local[local[:, 2] < top - 0.003, :2]
    centre = np.asarray(guess, dtype=float)
    sector = np.radians(15.0)
    fit = None
    for _ in range(4):
        rel = side - centre
        r = np.linalg.norm(rel, axis=1)
        k = np.floor((np.arctan2(rel[:, 1], rel[:, 0]) + np.pi) / sector).astype(int)
        outline = []
        for i in np.unique(k):
            j = np.flatnonzero(k == i)
            outline.append(j[np.argmax(r[j])])
        if len(outline) < 6:
            return None
        pts = side[outline]
        A = np.column_stack([2 * pts, np.ones(len(pts))])
        for _ in range(4):  # drop outline points inside the circle (widest part unseen)
            sol = np.linalg.lstsq(A, (pts**2).sum(axis=1), rcond=None)[0]
            radius = np.sqrt(max(sol[2] + sol[:2] @ sol[:2], 0.0))
            dist = np.linalg.norm(pts - sol[:2], axis=1)
            inner = dist < radius - 0.001
            if inner.sum() == 0 or (~inner).sum() < 6:
                break
            pts, A = pts[~inner], A[~inner]
        dist = np.linalg.norm(pts - sol[:2], axis=1)
        coverage = len(np.unique(np.floor(
            (np.arctan2(*(pts - sol[:2]).T[::-1]) + np.pi) / sector))) * sector  # fmt: skip
        centre = sol[:2]
        rms = float(np.sqrt(np.mean((dist - radius) ** 2)))
        fit = _CircleFit(centre.copy(), float(radius), rms, float(coverage))
    return fit


def _top_centre(local: np.ndarray, top: float) -> tuple[np.ndarray, np.ndarray]:
    """(s, u) centre of the object's top [m]: the vertex of a quadric fitted to the top cap
    along a curved direction (unbiased by the sparser far side), else the middle of the
    flat top's points; and (2,) booleans: which axes used a vertex."""
    cap = local[local[:, 2] >= top - 0.006]
    flat = local[local[:, 2] >= top - 0.002]
    centre = _flat_top_centre(local, flat, top)
    curved = np.zeros(2, dtype=bool)
    if cap.shape[0] < 15:
        return centre, curved
    keep = np.ones(cap.shape[0], dtype=bool)
    for _ in range(3):  # drop side-face points below a box's edge
        s, u, z = cap[keep].T
        A = np.column_stack([np.ones_like(s), s, u, s * s, u * u])
        coef = np.linalg.lstsq(A, z, rcond=None)[0]
        s, u, z = cap.T
        res = z - np.column_stack([np.ones_like(s), s, u, s * s, u * u]) @ coef
        rms = np.sqrt(np.mean(res[keep] ** 2))
        keep = np.abs(res) <= max(2.5 * rms, 5e-4)
        if keep.sum() < 15:
            return centre, curved
    lo, hi = cap[keep, :2].min(axis=0), cap[keep, :2].max(axis=0)
    flat_lo, flat_hi = flat[:, :2].min(axis=0), flat[:, :2].max(axis=0)
    for axis in (0, 1):
        curvature, slope = coef[3 + axis], coef[1 + axis]
        if flat_hi[axis] - flat_lo[axis] >= 0.75 * (hi[axis] - lo[axis]):
            continue  # a flat top along this axis (its edge rows can fake a curvature)
        if hi[axis] - lo[axis] < 0.01:
            continue  # too few points across the cap to trust a curvature
        if curvature < -2.0:  # radius of curvature under 0.25 m
            vertex = -slope / (2 * curvature)
            # The vertex must sit among the topmost points.
            margin = 0.25 * (hi[axis] - lo[axis])
            if flat_lo[axis] - margin <= vertex <= flat_hi[axis] + margin:
                centre[axis] = vertex
                curved[axis] = True
    return centre, curved


def _flat_top_centre(local: np.ndarray, flat: np.ndarray, top: float) -> np.ndarray:
    """Middle (s, u) of a flat top's points [m]. An edge that no side-face point confirms is
    moved out by half the sampling pitch: the true edge lies between the last point seen
    and the next ray, which missed."""
    lo, hi = flat[:, :2].min(axis=0), flat[:, :2].max(axis=0)
    pitch = 0.0
    if flat.shape[0] >= 6:
        try:
            pitch = float(np.sqrt(ConvexHull(flat[:, :2]).volume / flat.shape[0]))
        except (QhullError, ValueError):
            pitch = 0.0
    side = local[local[:, 2] < top - 0.004, :2]
    for axis in (0, 1):
        if not np.any(side[:, axis] <= lo[axis] + 0.001):
            lo[axis] -= 0.5 * pitch
        if not np.any(side[:, axis] >= hi[axis] - 0.001):
            hi[axis] += 0.5 * pitch
    return 0.5 * (lo + hi)


def _clean_cloud(cloud, options: PlannerOptions) -> np.ndarray:
    pts = np.asarray(getattr(cloud, "points", cloud), dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise GraspPlanningError(
            "bad_cloud", f"the cloud must be an (N, 3) array of points [m], got {pts.shape}"
        )
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    pts = pts[pts[:, 2] > options.table_z + 1e-3]
    if pts.shape[0] < 10:
        raise GraspPlanningError(
            "empty_cloud",
            f"the cloud has {pts.shape[0]} usable points above the table; need at least 10",
            {"points": int(pts.shape[0])},
        )
    return pts


# --- the widest section and its side profile ---------------------------------------------


@dataclass(frozen=True)
class _SideProfile:
    """Half width [m] of the section at height h, from the centre plane, per 4 mm bin along
    the long axis: `hw` on the bin centres `s` (gaps interpolated), and the raw bin maxima
    (`s_points`, `hw_points`)."""

    s: np.ndarray
    hw: np.ndarray
    s_points: np.ndarray
    hw_points: np.ndarray


@dataclass(frozen=True)
class _SideCurve:
    """Smooth side curve near the pads: hw(s)^2 = a + b s + c s^2 (exact for flat sides,
    circles and ellipses), fitted to the profile's bin maxima."""

    coef: np.ndarray

    @staticmethod
    def fit(profile: _SideProfile, lo: float, hi: float) -> _SideCurve:
        """Fit the upper envelope of the bin maxima in [lo, hi] [m] (a bin whose edge was not
        seen holds only inner points): a straight side unless a bulge fits clearly better."""
        sel = (profile.s_points >= lo) & (profile.s_points <= hi)
        s, hw = profile.s_points[sel], profile.hw_points[sel]
        if s.size == 0:
            return _SideCurve(np.array([float(profile.hw.max()) ** 2, 0.0, 0.0]))
        flat = np.array([np.percentile(hw, 90) ** 2, 0.0, 0.0])
        if s.size < 5 or np.ptp(s) < 0.012:
            return _SideCurve(flat)
        rms_flat = np.sqrt(np.mean((hw - np.sqrt(flat[0])) ** 2))
        keep = np.ones(s.size, dtype=bool)
        for _ in range(3):
            A = np.column_stack([np.ones_like(s), s, s * s])
            coef = np.linalg.lstsq(A[keep], hw[keep] ** 2, rcond=None)[0]
            fitted = np.sqrt(np.clip(A @ coef, 0.0, None))
            keep = hw >= fitted - 0.0015
            if keep.sum() < 5:
                return _SideCurve(flat)
        if not -1.5 <= coef[2] < 0:  # a waist, or bent more sharply than a circle
            return _SideCurve(flat)
        ends = np.array([lo - 0.02, hi + 0.02])
        if np.any(coef[0] + coef[1] * ends + coef[2] * ends**2 < (0.5 * hw.max()) ** 2):
            return _SideCurve(flat)  # falls off within reach of the pad
        rms = np.sqrt(np.mean((hw[keep] - fitted[keep]) ** 2))
        if rms_flat > 8e-4 and rms < 0.5 * rms_flat and keep.mean() > 0.7:
            return _SideCurve(coef)
        return _SideCurve(flat)

    def __call__(self, s: float) -> tuple[float, float, float]:
        """(hw [m], dhw/ds, d2hw/ds2 [1/m]) at long-axis coordinate s [m]."""
        a, b, c = self.coef
        g = max(a + b * s + c * s * s, 1e-6)
        hw = np.sqrt(g)
        d1 = (b + 2 * c * s) / (2 * hw)
        d2 = (c - d1 * d1) / hw
        return float(hw), float(d1), float(d2)


def _slice_half_width(local: np.ndarray, z: float, band: float) -> np.ndarray:
    sel = np.abs(local[:, 2] - z) <= band
    return np.abs(local[sel, 1])


def _grasp_heights(local: np.ndarray, top: float, options: PlannerOptions) -> list[float]:
    """Pad-centre heights to try [m]: the middle of the widest part of the height profile,
    then higher ones on that part (a tall object may need the palm higher)."""
    lo = options.min_pad_clearance + PAD_SIZE / 2
    hi = top - options.top_margin
    if hi < lo:
        raise GraspPlanningError(
            "too_small",
            f"the object top is {top * 1000:.0f} mm above the table; a pad centre must sit at "
            f"least {lo * 1000:.0f} mm up and {options.top_margin * 1000:.0f} mm below the "
            f"top, so the top must be at least {(lo + options.top_margin) * 1000:.0f} mm up",
            {"height": top},
        )
    zs = np.arange(lo, hi + 1e-9, 0.002) if hi > lo else np.array([lo])
    widths = np.array([np.max(_slice_half_width(local, z, 0.004), initial=0.0) for z in zs])
    # Slices the camera did not see take the width of the nearest seen slice above (the
    # object is taken to stand straight under what is seen).
    for i in range(len(zs) - 2, -1, -1):
        if widths[i] <= 0:
            widths[i] = widths[i + 1]
    if widths[-1] <= 0:
        good = zs
    else:
        good = zs[widths >= widths.max() - 0.002]
    middle = 0.5 * (good.min() + good.max())
    higher = np.arange(good.max(), middle + 0.5 * HEIGHT_STEP, -HEIGHT_STEP)
    return [float(middle)] + [float(z) for z in higher[:4]]


def _side_profile(local: np.ndarray, h: float, extent_s: float) -> _SideProfile:
    step = 0.004
    half = 0.5 * extent_s
    centres = np.arange(-half, half + 1e-9, step)
    for band in (0.005, 0.008, 0.012):
        # Everything above the section: the camera may see a straight side only from above.
        sel = local[:, 2] >= h - band
        s, u = local[sel, 0], np.abs(local[sel, 1])
        hw = np.full(centres.shape, np.nan)
        s_max = np.full(centres.shape, np.nan)
        idx = np.clip(np.round((s + half) / step).astype(int), 0, len(centres) - 1)
        for i in np.unique(idx):
            j = np.flatnonzero(idx == i)
            k = j[np.argmax(u[j])]
            hw[i], s_max[i] = u[k], s[k]
        ok = np.isfinite(hw)
        if ok.sum() >= 2:
            return _SideProfile(centres, np.interp(centres, centres[ok], hw[ok]), s_max[ok], hw[ok])
    raise GraspPlanningError(
        "empty_cloud", f"no points of the cloud near the grasp height {h * 1000:.0f} mm"
    )


@dataclass(frozen=True)
class _Layout:
    fingers: tuple[str, ...]  # used non-thumb fingers
    s_targets: dict[str, float]
    off_center: float


def _layout(estimate: ObjectEstimate, profile: _SideProfile, options: PlannerOptions) -> _Layout:
    """Fingers and their long-axis targets (before choosing the yaw sign)."""
    length = float(estimate.extents[0])
    full = profile.hw >= profile.hw.max() - 0.006
    s_full = profile.s[full]
    margin = 0.5 * PAD_SIZE
    s_lo, s_hi = float(s_full.min()) + margin, float(s_full.max()) - margin
    if s_hi < s_lo:
        s_lo = s_hi = 0.5 * (s_lo + s_hi)
    room = s_hi - s_lo
    if options.fingers is not None:
        fingers = tuple(f for f in FINGER_ORDER if f in options.fingers)
    elif room >= 2 * FINGER_SPACING * 0.95:
        fingers = FINGER_ORDER
    else:
        fingers = FINGER_ORDER[:2]
    n = len(fingers)
    spacing = FINGER_SPACING if n == 1 else min(FINGER_SPACING, max(room / (n - 1), 0.024))
    span = spacing * (n - 1)
    if options.off_center is None:
        wanted = options.elongated_off_center if length > options.elongated_length else 0.0
    else:
        wanted = float(options.off_center)
    lo, hi = s_lo + span / 2, s_hi - span / 2
    off = float(np.clip(wanted, lo, hi)) if hi >= lo else 0.5 * (s_lo + s_hi)
    positions = {f: off + spacing * ((n - 1) / 2 - i) for i, f in enumerate(fingers)}
    return _Layout(fingers, positions, off)


# --- hand geometry for collision checks --------------------------------------------------


@lru_cache(maxsize=2)
def _link_boxes(urdf_path: str) -> dict[str, list[np.ndarray]]:
    """Surface sample points (8 mm grid) of every link's collision boxes, in the link frame:
    {link: [points (K, 3) per box]} [m]."""
    out: dict[str, list] = {}
    root = ET.parse(urdf_path).getroot()
    for link in root.findall("link"):
        for col in link.findall("collision"):
            box = col.find("geometry/box")
            if box is None:
                continue
            size = np.array([float(v) for v in box.get("size").split()])
            origin = col.find("origin")
            xyz = np.zeros(3)
            rpy = np.zeros(3)
            if origin is not None:
                xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
                rpy = np.array([float(v) for v in origin.get("rpy", "0 0 0").split()])
            axes = [np.linspace(-s / 2, s / 2, max(2, int(np.ceil(s / 0.008)) + 1)) for s in size]
            grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
            on_face = np.any(np.isclose(np.abs(grid), size / 2), axis=1)
            R = pin.rpy.rpyToMatrix(*rpy)
            out.setdefault(link.get("name"), []).append(grid[on_face] @ R.T + xyz)
    return out


class _HandPoints:
    """Sample points on the hand's collision boxes, in the palm frame at a configuration."""

    def __init__(self, kin: HandKinematics, urdf_path=URDF_PATH):
        self.kin = kin
        boxes = _link_boxes(str(urdf_path))
        self._links = [
            (kin.model.getFrameId(name), np.concatenate(pts))
            for name, pts in boxes.items()
            if kin.model.existFrame(name)
        ]

    def points(self, q: np.ndarray, skip: tuple[str, ...] = ()) -> np.ndarray:
        """(K, 3) palm-frame points at q [rad], leaving out the pads of fingers `skip`."""
        self.kin.update(q)
        skipped = {self.kin.model.getFrameId(PAD_LINKS[f]) for f in skip}
        out = []
        for fid, pts in self._links:
            if fid in skipped:
                continue
            M = self.kin.data.oMf[fid]
            out.append(pts @ M.rotation.T + M.translation)
        return np.concatenate(out)


class _Hull:
    """Convex hull of the completed cloud down to the table: signed distance (lower bound
    outside, depth inside as a negative number) [m]."""

    def __init__(self, points: np.ndarray, table_z: float):
        floor = points.copy()
        floor[:, 2] = table_z
        pts = np.concatenate([points, floor])
        # A 3 mm voxel grid keeps the hull small without moving its faces by much.
        _, first = np.unique(np.round(pts / 0.003).astype(np.int64), axis=0, return_index=True)
        try:
            hull = ConvexHull(pts[first])
        except (QhullError, ValueError) as exc:
            raise GraspPlanningError(
                "bad_cloud", f"the cloud spans no volume (its convex hull failed: {exc})"
            ) from None
        self.eq = hull.equations
        self.lo, self.hi = pts.min(axis=0), pts.max(axis=0)

    def signed_distance(self, p: np.ndarray, far: float = 0.02) -> np.ndarray:
        """Signed distance of points (N, 3) [m]; points over `far` outside the bounding box
        report that box distance."""
        out = np.maximum(self.lo - p, p - self.hi).max(axis=1)
        near = out < far
        if near.any():
            out[near] = (p[near] @ self.eq[:, :3].T + self.eq[:, 3]).max(axis=1)
        return out


# --- inverse kinematics ------------------------------------------------------------------


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class _PadKinematics:
    """Pad origins, z axes and their joint Jacobians (palm frame) at a configuration."""

    def __init__(self, kin: HandKinematics, pads: tuple[str, ...]):
        self.kin, self.pads = kin, pads
        self._q = None

    def at(self, q: np.ndarray):
        if self._q is None or not np.array_equal(q, self._q):
            self.kin.update(q)
            self._out = {}
            for f in self.pads:
                pose = self.kin.pad_pose(f)
                p, z = pose.position, pose.rotation[:, 2]
                Jp = self.kin.point_jacobian(f, p)
                Jz = self.kin.point_jacobian(f, p + z) - Jp
                self._out[f] = (p, z, Jp, Jz)
            self._q = q.copy()
        return self._out


@dataclass(frozen=True)
class _Problem:
    """One grasp IK problem: sides (+1 fingers, -1 thumb, along e_u), targets, weights."""

    estimate: ObjectEstimate
    curves: dict[str, _SideCurve]
    height: float
    pads: tuple[str, ...]
    side: dict[str, float]
    s_target: dict[str, float]
    R0: np.ndarray
    q_base: np.ndarray
    joints: np.ndarray
    w_s: float = 0.3
    w_n: float = 0.025
    w_q: float = 0.002
    w_tilt: float = 0.01


def _surface(problem: _Problem, finger: str, s: float):
    """(point (3,) world, inward normal (3,) world, dhw/ds) on the side curve at s."""
    est = problem.estimate
    sigma = problem.side[finger]
    hw, slope, _ = problem.curves[finger](s)
    point = est.to_world(np.array([s, sigma * hw, problem.height]))
    e_s, e_u = est.axes[:, 0], est.axes[:, 1]
    n = (slope * e_s - sigma * e_u) / np.hypot(1.0, slope)
    return point, n, slope


def _grasp_residual(x: np.ndarray, problem: _Problem, pk: _PadKinematics, want_jac: bool):
    est = problem.estimate
    t, w = x[:3], x[3:6]
    q = problem.q_base.copy()
    q[problem.joints] = x[6:]
    R = problem.R0 @ pin.exp3(w)
    Jr = pin.Jexp3(w)
    e_s, e_u, e_z = est.axes.T
    nj = len(problem.joints)
    rows, jac = [], []
    for f, (p, z, Jp, Jz) in pk.at(q).items():
        pw, zw = t + R @ p, R @ z
        s, u, zz = est.to_local(pw)
        sigma = problem.side[f]
        hw, slope, curvature = problem.curves[f](s)
        norm = np.hypot(1.0, slope)
        n = (slope * e_s - sigma * e_u) / norm
        rows += [sigma * u - hw, zz - problem.height, problem.w_s * (s - problem.s_target[f])]
        rows += list(problem.w_n * (zw - n))
        if want_jac:
            dp = np.zeros((3, 6 + nj))
            dp[:, :3] = np.eye(3)
            dp[:, 3:6] = -R @ _skew(p) @ Jr
            dp[:, 6:] = R @ Jp[:, problem.joints]
            dz = np.zeros((3, 6 + nj))
            dz[:, 3:6] = -R @ _skew(z) @ Jr
            dz[:, 6:] = R @ Jz[:, problem.joints]
            dn_ds = (e_s / norm - n * slope / norm**2) * curvature
            jac += [(sigma * e_u - slope * e_s) @ dp, e_z @ dp, problem.w_s * e_s @ dp]
            jac += list(problem.w_n * (dz - np.outer(dn_ds, e_s @ dp)))
    q_nom = _nominal(problem.pads)[problem.joints]
    rows += list(problem.w_q * (x[6:] - q_nom)) + list(problem.w_tilt * w)
    if not want_jac:
        return np.array(rows)
    reg = np.zeros((nj + 3, 6 + nj))
    reg[:nj, 6:] = problem.w_q * np.eye(nj)
    reg[nj:, 3:6] = problem.w_tilt * np.eye(3)
    return np.vstack([np.array(jac), reg])


def _nominal(pads: tuple[str, ...]) -> np.ndarray:
    q = np.zeros(N_JOINTS)
    for f in pads:
        q[list(FINGER_JOINTS[f])] = NOMINAL_THUMB if f == "thumb" else NOMINAL_FINGER
    return q


def _solve_grasp(problem: _Problem, kin: HandKinematics, tilt: float, margin: float):
    """Least-squares grasp IK from the nominal posture; returns (x, q, R, result)."""
    pk = _PadKinematics(kin, problem.pads)
    q0 = problem.q_base.copy()
    q0[problem.joints] = _nominal(problem.pads)[problem.joints]
    targets = []
    pads_palm = []
    for f, (p, _z, _Jp, _Jz) in pk.at(q0).items():
        targets.append(_surface(problem, f, problem.s_target[f])[0])
        pads_palm.append(problem.R0 @ p)
    t0 = np.mean(targets, axis=0) - np.mean(pads_palm, axis=0)
    x0 = np.concatenate([t0, np.zeros(3), q0[problem.joints]])
    lo_q = kin.lower[problem.joints] + margin
    hi_q = kin.upper[problem.joints] - margin
    lower = np.concatenate([np.full(3, -np.inf), [-tilt, -tilt, -0.7], lo_q])
    upper = np.concatenate([np.full(3, np.inf), [tilt, tilt, 0.7], hi_q])
    x0 = np.clip(x0, lower + 1e-9, upper - 1e-9)
    result = least_squares(
        lambda x: _grasp_residual(x, problem, pk, False),
        x0,
        jac=lambda x: _grasp_residual(x, problem, pk, True),
        bounds=(lower, upper),
        method="trf",
        xtol=1e-10,
        ftol=1e-10,
        gtol=1e-10,
        max_nfev=150,
    )
    x = result.x
    q = problem.q_base.copy()
    q[problem.joints] = x[6:]
    return x, q, problem.R0 @ pin.exp3(x[3:6]), result


def _solve_pregrasp(kin, pads, joints, q_grasp, t, R, targets, normals, w_n, margin):
    """Joints (wrist fixed) that put each pad at its target with its z along the normal."""
    pk = _PadKinematics(kin, pads)

    def fun(xq, want_jac):
        q = q_grasp.copy()
        q[joints] = xq
        rows, jac = [], []
        for f, (p, z, Jp, Jz) in pk.at(q).items():
            rows += list(t + R @ p - targets[f]) + list(w_n * (R @ z - normals[f]))
            if want_jac:
                jac += list(R @ Jp[:, joints]) + list(w_n * R @ Jz[:, joints])
        rows += list(0.002 * (xq - q_grasp[joints]))
        if not want_jac:
            return np.array(rows)
        return np.vstack([np.array(jac), 0.002 * np.eye(len(joints))])

    lo, hi = kin.lower[joints] + margin, kin.upper[joints] - margin
    x0 = np.clip(q_grasp[joints], lo + 1e-9, hi - 1e-9)
    result = least_squares(
        lambda x: fun(x, False), x0, jac=lambda x: fun(x, True), bounds=(lo, hi),
        method="trf", xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=100,
    )  # fmt: skip
    q = q_grasp.copy()
    q[joints] = result.x
    return q


# --- the planner -------------------------------------------------------------------------


@dataclass(frozen=True)
class _Candidate:
    plan: GraspPlan | None
    score: float
    failure: tuple[str, str, dict] | None


def plan_grasp(
    cloud: np.ndarray, kinematics: HandKinematics, options: PlannerOptions | None = None
) -> GraspPlan:
    """Plan a top-down pregrasp and grasp from a segmented cloud (N, 3) [m], world frame
    (a `perception.PointCloud` is accepted too).

    `kinematics` is updated in place (its last configuration is left undefined). Raises
    GraspPlanningError (reason in REASONS) when no acceptable grasp exists.
    """
    start = time.perf_counter()
    options = options or PlannerOptions()
    est = estimate_object(cloud, options)
    length, width, top = (float(v) for v in est.extents)
    top -= options.table_z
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
    local = est.to_local(est.points)
    hull = _Hull(est.points, options.table_z)
    hand = _HandPoints(kinematics)
    candidates: list[_Candidate] = []
    for height in _grasp_heights(local, top, options):
        candidates += _plan_at_height(local, height, est, kinematics, hand, hull, options, start)
        ok = [c for c in candidates if c.plan is not None]
        if ok:
            best = min(ok, key=lambda c: c.score).plan
            return replace(best, planning_time=time.perf_counter() - start)
    reason, message, details = min(candidates, key=lambda c: c.score).failure
    raise GraspPlanningError(reason, message, details)


def _plan_at_height(local, height, est, kin, hand, hull, options, start) -> list[_Candidate]:
    """Candidates at one grasp height: both yaws (thumb on either side), each unused-finger
    posture in turn, until one passes."""
    profile = _side_profile(local, height, float(est.extents[0]))
    layout = _layout(est, profile, options)
    pads = ("thumb",) + layout.fingers
    joints = np.array(sorted(j for f in pads for j in FINGER_JOINTS[f]))
    unused = [f for f in FINGER_ORDER if f not in layout.fingers]
    s_centroid = float(np.mean(list(layout.s_targets.values())))
    candidates: list[_Candidate] = []
    for k in (1.0, -1.0):
        x_p = k * est.axes[:, 1]
        z_p = est.axes[:, 2]
        R0 = np.column_stack([x_p, np.cross(z_p, x_p), z_p])
        # Palm +y runs along -k e_s: index keeps the palm +y end of the row.
        s_target = {f: s_centroid - k * (layout.s_targets[f] - s_centroid) for f in layout.fingers}
        s_target["thumb"] = s_centroid
        if est.radius > 0:  # a round section: the circle itself
            circle = _SideCurve(np.array([est.radius**2, 0.0, -1.0]))
            curves = dict.fromkeys(s_target, circle)
        else:
            curves = {
                f: _SideCurve.fit(profile, s - CURVE_WINDOW, s + CURVE_WINDOW)
                for f, s in s_target.items()
            }
        side = {f: k for f in layout.fingers} | {"thumb": -k}
        for posture in UNUSED_POSTURES if unused else (None,):
            q_base = np.zeros(N_JOINTS)
            for f in unused:
                q_base[list(FINGER_JOINTS[f])] = posture
            problem = _Problem(
                est, curves, options.table_z + height, pads, side, s_target, R0, q_base, joints
            )
            candidates.append(_evaluate(problem, kin, hand, hull, layout, options, est, start))
            if candidates[-1].plan is not None:
                return candidates
    return candidates


def _evaluate(problem, kin, hand, hull, layout, options, est, start) -> _Candidate:
    """Solve one problem, then check residuals, the pregrasp and collisions."""
    margin = 0.02
    x, q_grasp, R, result = _solve_grasp(problem, kin, options.max_tilt, margin)
    t = x[:3]
    pk = _PadKinematics(kin, problem.pads)
    contacts, pos_err, ang_err = [], [], []
    targets, normals = {}, {}
    for f, (p, z, _Jp, _Jz) in pk.at(q_grasp).items():
        pw, zw = t + R @ p, R @ z
        s = float(est.to_local(pw)[0])
        point, n, _ = _surface(problem, f, s)
        contacts.append(PlannedContact(f, point, n))
        pos_err.append(float(np.linalg.norm(pw - point)))
        ang_err.append(float(np.arccos(np.clip(zw @ n, -1.0, 1.0))))
        targets[f] = point - options.standoff * n
        normals[f] = n
    residual, normal_error = max(pos_err), max(ang_err)
    score = residual + 0.01 * normal_error
    details = {"residual": residual, "normal_error": normal_error, "cost": float(result.cost)}
    if residual > options.max_residual or normal_error > options.max_normal_error:
        return _Candidate(
            None,
            score + 1.0,
            (
                "ik_residual",
                f"the pads reach the planned contacts only within {residual * 1000:.1f} mm "
                f"and {np.degrees(normal_error):.0f} deg (limits "
                f"{options.max_residual * 1000:.1f} mm, "
                f"{np.degrees(options.max_normal_error):.0f} deg); object "
                f"{est.extents[1] * 1000:.0f} mm wide, {est.extents[0] * 1000:.0f} mm long",
                details,
            ),
        )
    q_pre = _solve_pregrasp(
        kin, problem.pads, problem.joints, q_grasp, t, R, targets, normals, problem.w_n, 0.005
    )
    # Pregrasp clearance: each pad's distance from its contact.
    clear = []
    for f, (p, _z, _Jp, _Jz) in pk.at(q_pre).items():
        c = next(c for c in contacts if c.finger == f)
        clear.append(float(-(t + R @ p - c.point) @ c.normal))
    if min(clear) < 0.5 * options.standoff:
        return _Candidate(
            None,
            score + 0.5,
            (
                "ik_residual",
                f"the pregrasp backs a pad off only {min(clear) * 1000:.1f} mm "
                f"(wanted {options.standoff * 1000:.0f} mm)",
                details,
            ),
        )
    failure = _collisions(hand, hull, problem.pads, q_grasp, q_pre, t, R, options)
    if failure is not None:
        return _Candidate(None, score + 0.5, ("collision", failure, details))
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
        off_center=layout.off_center,
        grasp_height=problem.height - options.table_z,
        estimate=est,
        planning_time=time.perf_counter() - start,
        pregrasp_clearance=min(clear),
    )
    return _Candidate(plan, score, None)


def _collisions(hand, hull, fingers, q_grasp, q_pre, t, R, options) -> str | None:
    """None if the hand is clear of the object's hull and the table, else what touches:
    at the grasp only the used pads may touch; at the pregrasp and on the way straight
    down to it nothing comes within `collision_margin`."""
    links = hand.points(q_grasp, skip=fingers) @ R.T + t
    depth = -hull.signed_distance(links).min()
    if depth > options.grasp_penetration:
        return f"a hand link sits {depth * 1000:.1f} mm inside the object at the grasp"
    low = links[:, 2].min() - options.table_z
    if low < 0.002:
        return f"the hand reaches {low * 1000:.1f} mm above the table at the grasp"
    pre = hand.points(q_pre) @ R.T + t
    for dz in np.linspace(0.0, options.approach_height, 6):
        sd = hull.signed_distance(pre + np.array([0.0, 0.0, dz])).min()
        if sd < options.collision_margin:
            return (
                f"the pregrasp hand comes {sd * 1000:.1f} mm from the object {dz * 1000:.0f} mm "
                f"above the pregrasp (needs {options.collision_margin * 1000:.0f} mm)"
            )
    if pre[:, 2].min() - options.table_z < 0.002:
        return "the pregrasp hand touches the table"
    return None


__all__ = [
    "GraspPlan",
    "GraspPlanningError",
    "ObjectEstimate",
    "PlannedContact",
    "PlannerOptions",
    "estimate_object",
    "plan_grasp",
]
