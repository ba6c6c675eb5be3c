"""Plan a top-down fingertip grasp from a single-view segmented point cloud.

The prediction stage of Algorithm 1 without learned weights: `plan_grasp` turns the cloud
into a pregrasp (wrist pose and 16 joint angles) and the joint delta that closes the pads
onto the object. It sees only the cloud, never the object's true shape.

Steps:
1. Object estimate: horizontal principal axes (PCA of the xy points, refined to the
   minimum-area bounding rectangle), the centre from the top of the cloud (the top faces
   the camera, so both of its sides are seen), and a mirror completion of the hidden side:
   the objects are taken to be symmetric about the two vertical planes through their
   centre (boxes, lying or standing cylinders, capsules, spheres are).
2. Grasp height: the middle of the widest horizontal section, with the pad edge at least
   `min_pad_clearance` above the table. There the surface is vertical, so the contact
   normals are horizontal.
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
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares
from scipy.spatial import ConvexHull, QhullError

from tacdexgrasp.kinematics import HandKinematics
from tacdexgrasp.leap_hand import FINGER_JOINTS, N_JOINTS, PAD_LINKS, PAD_SIZE, URDF_PATH
from tacdexgrasp.trajectories import Pose
from tacdexgrasp.types import FINGERS

FINGER_ORDER: tuple[str, ...] = ("index", "middle", "ring")
"""Non-thumb fingers in palm +y to -y order."""

FINGER_SPACING = 0.0455
"""Natural pad spacing along palm y [m]."""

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
    table_z: table-top height; min_pad_clearance: lowest pad edge above the table.
    min_width, max_width: narrow extents the hand can grasp; min_height: lowest object top.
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
    min_width: float = 0.02
    max_width: float = 0.11
    min_height: float = 0.025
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
    the mirror-completed cloud in the world [m].
    """

    centre: np.ndarray
    axes: np.ndarray
    extents: np.ndarray
    points: np.ndarray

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
    xy = pts[:, :2]
    mean = xy.mean(axis=0)
    cov = np.cov((xy - mean).T)
    w, v = np.linalg.eigh(cov)
    angle = float(np.arctan2(v[1, 1], v[0, 1]))
    if w[1] > 1.2 * w[0]:  # a clear direction: refine to the tightest rectangle
        rect = _min_area_angle(xy)
        if rect is not None:
            angle = rect
    axes = _axes_from_angle(angle)
    local = (pts - np.array([0.0, 0.0, options.table_z])) @ axes
    top = local[:, 2].max()
    ridge = local[local[:, 2] >= top - 0.006]
    centre_su = 0.5 * (ridge[:, :2].min(axis=0) + ridge[:, :2].max(axis=0))
    # Mirror completion about the two vertical planes through the centre.
    rel = local - np.array([centre_su[0], centre_su[1], 0.0])
    mirrored = np.concatenate([rel * np.array(m) for m in ((1, 1, 1), (1, -1, 1), (-1, 1, 1),
                                                           (-1, -1, 1))])  # fmt: skip
    centre = np.array([0.0, 0.0, options.table_z]) + axes[:, :2] @ centre_su
    half = np.abs(mirrored[:, :2]).max(axis=0)
    extents = np.array([2 * half[0], 2 * half[1], top])
    if extents[1] > extents[0]:  # the mirror made the other axis the longer one: turn 90 deg
        axes = _axes_from_angle(angle + np.pi / 2)
        mirrored = mirrored[:, [1, 0, 2]]
        extents = extents[[1, 0, 2]]
    world = mirrored @ axes.T + centre
    return ObjectEstimate(centre, axes, extents, world)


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
    """Half width hw(s) [m] of the section at height h, from the centre plane."""

    s: np.ndarray
    hw: np.ndarray
    step: float

    def __call__(self, s: float) -> tuple[float, float]:
        """(hw, dhw/ds) at long-axis coordinate s [m]."""
        hw = float(np.interp(s, self.s, self.hw))
        d = self.step
        slope = (np.interp(s + d, self.s, self.hw) - np.interp(s - d, self.s, self.hw)) / (2 * d)
        return hw, float(slope)


def _slice_half_width(local: np.ndarray, z: float, band: float) -> np.ndarray:
    sel = np.abs(local[:, 2] - z) <= band
    return np.abs(local[sel, 1])


def _choose_height(local: np.ndarray, top: float, options: PlannerOptions) -> float:
    """Middle of the widest part of the height profile, inside the allowed band [m]."""
    lo = options.min_pad_clearance + PAD_SIZE / 2
    hi = top - 0.003
    if hi < lo:
        raise GraspPlanningError(
            "too_small",
            f"the object top is {top * 1000:.0f} mm above the table; a pad centre must sit at "
            f"least {lo * 1000:.0f} mm up, so the top must be above {(lo + 0.003) * 1000:.0f} mm",
            {"height": top},
        )
    zs = np.arange(lo, hi + 1e-9, 0.002) if hi > lo else np.array([lo])
    widths = np.array([np.max(_slice_half_width(local, z, 0.004), initial=0.0) for z in zs])
    if widths.max() <= 0:
        return 0.5 * (lo + hi)
    good = zs[widths >= widths.max() - 0.002]
    return float(0.5 * (good.min() + good.max()))


def _side_profile(local: np.ndarray, h: float, extent_s: float) -> _SideProfile:
    step = 0.004
    half = 0.5 * extent_s
    centres = np.arange(-half, half + 1e-9, step)
    for band in (0.005, 0.008, 0.012):
        sel = np.abs(local[:, 2] - h) <= band
        s, u = local[sel, 0], np.abs(local[sel, 1])
        hw = np.full(centres.shape, np.nan)
        idx = np.clip(np.round((s + half) / step).astype(int), 0, len(centres) - 1)
        for i in np.unique(idx):
            hw[i] = u[idx == i].max()
        ok = np.isfinite(hw)
        if ok.sum() >= 2:
            hw = np.interp(centres, centres[ok], hw[ok])
            return _SideProfile(centres, hw, step)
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
def _link_boxes(urdf_path: str) -> dict[str, list[tuple[np.ndarray, np.ndarray]]]:
    """Surface sample points of every link's collision boxes, in the link frame:
    {link: [(points (K, 3), ...)]}."""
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
        pads = set(PAD_LINKS.values())
        self._links = [
            (kin.model.getFrameId(name), np.concatenate(pts), name in pads)
            for name, pts in boxes.items()
            if kin.model.existFrame(name)
        ]

    def points(self, q: np.ndarray, pads: bool = True) -> np.ndarray:
        self.kin.update(q)
        out = []
        for fid, pts, is_pad in self._links:
            if is_pad and not pads:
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
        hull = ConvexHull(np.concatenate([points, floor]))
        self.eq = hull.equations

    def signed_distance(self, p: np.ndarray) -> np.ndarray:
        return (p @ self.eq[:, :3].T + self.eq[:, 3]).max(axis=1)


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
    profile: _SideProfile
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
    hw, slope = problem.profile(s)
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
        hw, slope = problem.profile(s)
        n = (slope * e_s - sigma * e_u) / np.hypot(1.0, slope)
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
            jac += [(sigma * e_u - slope * e_s) @ dp, e_z @ dp, problem.w_s * e_s @ dp]
            jac += list(problem.w_n * dz)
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
    """Plan a top-down pregrasp and grasp from a segmented cloud (N, 3) [m], world frame.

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
    height = _choose_height(local, top, options)
    profile = _side_profile(local, height, length)
    layout = _layout(est, profile, options)
    pads = ("thumb",) + layout.fingers
    joints = np.flatnonzero(
        np.isin(np.arange(N_JOINTS), sum((list(FINGER_JOINTS[f]) for f in pads), []))
    )
    hull = _Hull(est.points, options.table_z)
    hand = _HandPoints(kinematics)
    unused = [f for f in FINGER_ORDER if f not in layout.fingers]
    s_centroid = float(np.mean(list(layout.s_targets.values())))

    candidates: list[_Candidate] = []
    for k in (1.0, -1.0):
        x_p = k * est.axes[:, 1]
        z_p = est.axes[:, 2]
        R0 = np.column_stack([x_p, np.cross(z_p, x_p), z_p])
        # Palm +y runs along -k e_s: keep index at palm +y with its planned offset.
        s_target = {
            f: s_centroid - k * (layout.s_targets[f] - s_centroid) for f in layout.fingers
        }
        s_target["thumb"] = s_centroid
        side = {f: k for f in layout.fingers} | {"thumb": -k}
        for posture in UNUSED_POSTURES if unused else (None,):
            q_base = np.zeros(N_JOINTS)
            for f in unused:
                q_base[list(FINGER_JOINTS[f])] = posture
            problem = _Problem(
                est, profile, options.table_z + height, pads, side, s_target, R0, q_base, joints
            )
            candidates.append(
                _evaluate(problem, kinematics, hand, hull, layout, options, est, start)
            )
            if candidates[-1].plan is not None:
                break
    ok = [c for c in candidates if c.plan is not None]
    if not ok:
        reason, message, details = min(
            (c for c in candidates), key=lambda c: c.score
        ).failure  # type: ignore[misc]
        raise GraspPlanningError(reason, message, details)
    best = min(ok, key=lambda c: c.score).plan
    return _replace_time(best, time.perf_counter() - start)


def _replace_time(plan: GraspPlan, seconds: float) -> GraspPlan:
    from dataclasses import replace

    return replace(plan, planning_time=seconds)


def _evaluate(problem, kin, hand, hull, layout, options, est, start) -> _Candidate:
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
    failure = _collisions(hand, hull, q_grasp, q_pre, t, R, options)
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


def _collisions(hand, hull, q_grasp, q_pre, t, R, options) -> str | None:
    """None if the hand is clear, else what touches."""
    links = hand.points(q_grasp, pads=False) @ R.T + t
    depth = -hull.signed_distance(links).min()
    if depth > options.grasp_penetration:
        return f"a finger link sits {depth * 1000:.1f} mm inside the object at the grasp"
    low = links[:, 2].min() - options.table_z
    if low < 0.002:
        return f"the hand reaches {low * 1000:.1f} mm above the table at the grasp"
    pre = hand.points(q_pre, pads=True) @ R.T + t
    for dz in np.linspace(0.0, options.approach_height, 6):
        sd = hull.signed_distance(pre + np.array([0.0, 0.0, dz])).min()
        if sd < options.collision_margin:
            return (
                f"the pregrasp hand comes {sd * 1000:.1f} mm from the object "
                f"{dz * 1000:.0f} mm above the pregrasp (needs {options.collision_margin * 1000:.0f})"
            )
    if pre[:, 2].min() - options.table_z < 0.002:
        return "the pregrasp hand touches the table"
    return None


__all__ = [
    "FINGERS",
    "GraspPlan",
    "GraspPlanningError",
    "ObjectEstimate",
    "PlannedContact",
    "PlannerOptions",
    "estimate_object",
    "plan_grasp",
]
