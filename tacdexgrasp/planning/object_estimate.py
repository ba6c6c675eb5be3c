"""Object estimate from a single-view segmented cloud: axes, centre, extents, completion.

Horizontal principal axes come from a PCA of the top cap's xy points (when the cap spans the
cloud along its own long direction, `CAP_SPAN`: not the highest strip of a sloped top) or of
all xy points, refined to the minimum-area bounding rectangle. The centre comes from the top
of the cloud (the top faces the camera, so both of its sides are seen): the vertex of a
quadric fit where the top is curved, else the middle of the flat top, an edge no side face
confirms moved out by half the sampling pitch; or, for a round footprint, a circle through
the outline. The hidden side is then completed by mirroring: objects are taken to be
symmetric about the two vertical planes through their centre (boxes, lying or standing
cylinders, capsules, spheres are), round and square ones also under a quarter turn. Along
the long axis the mirror is checked against what was seen: the camera above sees an object's
top to both of its ends, so when the mirror about the top's centre would put the object's
far end well beyond the seen span (`ASYMMETRY_MARGIN`: a tapered object, whose highest point
lies at its big end, or an egg-like one), the top's centre is not the object's; the centre
along that axis is then the seen span's middle and the cloud is mirrored across the long
axis only. Lengths [m], angles [rad].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from tacdexgrasp.planning.options import GraspPlanningError, PlannerOptions

ROUND_RATIO = 1.15
"""Footprints whose long/narrow extent ratio is below this are completed as 4-fold symmetric."""

ASYMMETRY_MARGIN = (0.010, 0.15)
"""(absolute [m], fraction of the seen span) by both of which the mirror's long extent must
exceed the cloud's seen span along the long axis for the object to be taken as not
symmetric along it. Measured on the simulated camera (seeds 0-2): boxes, bottles, bars
0-13 mm (under 8% of their span); the egg 12-14 mm (13%, 18 mm once its axis comes from
all points); a tapered frustum 80-100 mm; one half-tissue view whose top edge was missed
33 mm (a box estimated 134 mm long instead of 101)."""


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
    """(3, 3) world columns (long, narrow, up) for a long axis at `angle` [rad] from world
    x, the long axis turned to point along +x (or +y)."""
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
        mirrored, extents, centre_su = _check_long_mirror(local, centre_su, top, mirrored, extents)
        if extents[1] > extents[0]:  # the mirror made the other axis the longer: turn 90 deg
            angle += np.pi / 2
            axes = _axes_from_angle(angle)
            local = pts @ axes
            centre_su, _ = _top_centre(local, top)
            mirrored, extents = _mirror(local, centre_su, top)
            mirrored, extents, centre_su = _check_long_mirror(
                local, centre_su, top, mirrored, extents
            )
        if extents[0] < ROUND_RATIO * extents[1]:  # square-ish: complete a quarter turn away
            mirrored = np.concatenate([mirrored, mirrored[:, [1, 0, 2]]])
            extents[:2] = extents[:2].max()
            radius = _completed_radius(mirrored)
    centre = np.array([0.0, 0.0, options.table_z]) + axes[:, :2] @ centre_su
    world = mirrored @ axes.T + centre
    return ObjectEstimate(centre, axes, extents, world, radius)


def _horizontal_angle(pts: np.ndarray, top: float) -> float:
    """Direction of the long horizontal axis [rad]: from the top cap when it is elongated
    (a box's top face, a lying cylinder's ridge: seen whole from any view above) and spans
    the cloud along its direction (`_cap_spans_cloud`), else from all points; PCA refined to
    the minimum-area rectangle."""
    cap = pts[pts[:, 2] >= top - 0.005, :2]
    for xy, ratio in ((cap, 2.0), (pts[:, :2], 1.2)):
        if xy.shape[0] < 10:
            continue
        w, v = np.linalg.eigh(np.cov((xy - xy.mean(axis=0)).T))
        if xy is cap and not _cap_spans_cloud(cap, pts[:, :2], v[:, 1]):
            continue  # a sloped top's highest strip (a tapered object's big end): not its axis
        if w[1] > ratio * w[0]:
            rect = _min_area_angle(xy)
            return float(np.arctan2(v[1, 1], v[0, 1])) if rect is None else rect
    xy = pts[:, :2]
    w, v = np.linalg.eigh(np.cov((xy - xy.mean(axis=0)).T))
    return float(np.arctan2(v[1, 1], v[0, 1]))


CAP_SPAN = 0.6
"""Least fraction of the whole cloud's extent along the top cap's long direction that the cap
must span for its direction to be taken as the object's long axis."""


def _cap_spans_cloud(cap: np.ndarray, xy: np.ndarray, direction: np.ndarray) -> bool:
    """Whether the top cap's points (N, 2) span at least `CAP_SPAN` of all points' (M, 2)
    extent along `direction` (2,): a box's top or a lying cylinder's ridge does, the highest
    strip of a sloped top does not."""
    c, a = cap @ direction, xy @ direction
    return float(np.ptp(c)) >= CAP_SPAN * float(np.ptp(a))


def _mirror(local: np.ndarray, centre_su: np.ndarray, top: float):
    """Points mirrored about the two vertical planes through the centre (object frame,
    relative to the centre) and the extents (long, narrow, height) [m]."""
    rel = local - np.array([centre_su[0], centre_su[1], 0.0])
    signs = ((1, 1, 1), (1, -1, 1), (-1, 1, 1), (-1, -1, 1))
    mirrored = np.concatenate([rel * np.array(m) for m in signs])
    half = np.abs(rel[:, :2]).max(axis=0)
    return mirrored, np.array([2 * half[0], 2 * half[1], top])


def _check_long_mirror(local, centre_su, top, mirrored, extents):
    """(mirrored, extents, centre_su) unchanged when the seen span is not elongated (under
    `ROUND_RATIO` times the narrow extent: a ball's far side is hidden along both axes) or
    the mirror's long extent fits it (`ASYMMETRY_MARGIN`); else the centre's long
    coordinate moved to the seen span's middle and the points mirrored across the long axis
    only (module docstring)."""
    lo, hi = float(local[:, 0].min()), float(local[:, 0].max())
    span = hi - lo
    excess = float(extents[0]) - span
    if span < ROUND_RATIO * float(extents[1]):
        return mirrored, extents, centre_su  # not elongated: both axes partly hidden alike
    if excess <= max(ASYMMETRY_MARGIN[0], ASYMMETRY_MARGIN[1] * span):
        return mirrored, extents, centre_su
    centre_su = np.array([0.5 * (lo + hi), centre_su[1]])
    rel = local - np.array([centre_su[0], centre_su[1], 0.0])
    mirrored = np.concatenate([rel, rel * np.array([1.0, -1.0, 1.0])])
    half_u = float(np.abs(rel[:, 1]).max())
    return mirrored, np.array([span, 2 * half_u, top]), centre_su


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
        offset = pts - sol[:2]
        dist = np.linalg.norm(offset, axis=1)
        seen = np.unique(np.floor((np.arctan2(offset[:, 1], offset[:, 0]) + np.pi) / sector))
        coverage = len(seen) * sector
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
    """The cloud's finite points above the table, (N, 3) [m]; GraspPlanningError when it is
    not (N, 3) or fewer than 10 points are left."""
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
