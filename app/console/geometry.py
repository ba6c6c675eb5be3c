"""Pure numpy geometry for the 3D overlays: pad poses, taxel and force arrows, cones, colours.

Nothing here knows viser; `scene.py` assigns the arrays these functions return.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.hand.kinematics import HandKinematics

TAXEL_LENGTH = 0.008
"""Length of the most loaded taxel's arrow [m]: the taxel field shows the pressure's shape;
the finger arrows show its magnitude."""

TAXEL_FLOOR = 0.02
"""Taxel force [N] drawn at full length at least (so that noise on an idle pad stays short)."""

TAXEL_STUB = 0.0025
"""Length of the arrow drawn at an unloaded taxel, along the pad normal [m]."""

FORCE_SCALE = 0.03
"""Finger force arrow length per newton [m/N] (2.5 N, the hand's limit: 7.5 cm)."""

CONE_HEIGHT = 0.04
"""Height of the drawn friction cones [m] (large enough to read at the default zoom)."""

GREY = np.array([150, 150, 150], np.uint8)


def wxyz_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method, w >= 0)."""
    m = np.asarray(R, float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def matrix_from_wxyz(wxyz) -> np.ndarray:
    """Rotation matrix of a quaternion (w, x, y, z)."""
    w, x, y, z = np.asarray(wxyz, float)
    return Rotation.from_quat([x, y, z, w]).as_matrix()


def rotation_z_to(n: np.ndarray) -> np.ndarray:
    """A rotation taking +z onto the unit vector n."""
    n = np.asarray(n, float) / max(np.linalg.norm(n), 1e-12)
    z = np.array([0.0, 0.0, 1.0])
    v, c = np.cross(z, n), float(z @ n)
    if c < -1.0 + 1e-9:
        return np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def ratio_colors(ratio: np.ndarray) -> np.ndarray:
    """RGB uint8 per |f_t| / (mu~ f_n): green at 0, yellow at 0.7, red at 1 and beyond."""
    r = np.clip(np.nan_to_num(np.asarray(ratio, float), nan=0.0), 0.0, 1.0)
    green, yellow, red = np.array([40, 190, 80]), np.array([240, 200, 30]), np.array([230, 40, 40])
    a = np.clip(r / 0.7, 0.0, 1.0)[:, None]
    b = np.clip((r - 0.7) / 0.3, 0.0, 1.0)[:, None]
    rgb = np.where(r[:, None] <= 0.7, green + a * (yellow - green), yellow + b * (red - yellow))
    return rgb.astype(np.uint8)


ESTIMATE_CAP = 0.95
"""Without the truth, a ratio to the estimate mu~ is drawn at most this high (orange) unless
the method's slip detector fires: mu~ errs low on purpose, so a contact past it still holds."""


def cone_usage(force_ratio, force_ratio_true, slipping) -> np.ndarray:
    """(4,) the cone usage the cones and the finger table are coloured by: at the true mu
    where the simulation knows it; elsewhere at mu~, capped at ESTIMATE_CAP unless the
    method's own detector sees the pad slip (then 1: red, "slides")."""
    est = np.asarray(force_ratio, float)
    true = np.asarray(force_ratio_true, float)
    slips = np.asarray(slipping, bool)
    capped = np.where(slips, np.maximum(est, 1.0), np.minimum(est, ESTIMATE_CAP))
    return np.where(np.isfinite(true), true, capped)


def pad_poses_world(
    kin: HandKinematics, q: np.ndarray, wrist_position: np.ndarray, wrist_rotation: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World poses of the four sensor frames, FINGERS order: rotations (4, 3, 3), origins (4, 3)."""
    kin.update(np.asarray(q, float))
    R = np.empty((4, 3, 3))
    p = np.empty((4, 3))
    for k, f in enumerate(FINGERS):
        pad = kin.pad_pose(f)
        R[k] = wrist_rotation @ pad.rotation
        p[k] = wrist_rotation @ pad.position + wrist_position
    return R, p


def taxel_arrows(
    taxels: np.ndarray,
    pad_R: np.ndarray,
    pad_p: np.ndarray,
    taxel_xy: np.ndarray,
    length: float = TAXEL_LENGTH,
    floor: float = TAXEL_FLOOR,
    stub: float = TAXEL_STUB,
) -> tuple[np.ndarray, np.ndarray]:
    """Arrows (4 * rows * cols, 2, 3) of each taxel's force on the object, with colours.

    taxels: (4, rows, cols, 3) [N] object-on-taxel forces in the sensor frame; the arrow shows
    the finger's force on the object (the negative), from the taxel outward, `length` [m] for
    the most loaded taxel of the frame (or for `floor` [N] if none carries more). Unloaded
    taxels get a short grey stub along the pad normal so the 10 x 10 grid stays visible.
    """
    n_f, rows, cols, _ = taxels.shape
    local = np.zeros((rows * cols, 3))
    local[:, :2] = taxel_xy.reshape(-1, 2)
    tails = np.einsum("fij,nj->fni", pad_R, local) + pad_p[:, None, :]
    force = -np.einsum("fij,fnj->fni", pad_R, taxels.reshape(n_f, -1, 3))
    magnitude = np.linalg.norm(force, axis=-1)
    normal = pad_R[:, :, 2][:, None, :]
    peak = max(float(magnitude.max()), floor)
    scale = length / peak
    loaded = magnitude * scale > stub
    vec = np.where(loaded[..., None], force * scale, normal * stub)
    points = np.stack([tails, tails + vec], axis=2).reshape(-1, 2, 3)
    heat = np.clip(magnitude / peak, 0.0, 1.0).reshape(-1, 1)
    hot = (np.array([255, 140, 0]) * (0.4 + 0.6 * heat)).astype(np.uint8)
    colors = np.where(loaded.reshape(-1, 1), hot, GREY)
    return points.astype(np.float32), colors.astype(np.uint8)


def force_arrows(
    origins: np.ndarray, forces: np.ndarray, mask: np.ndarray, scale: float = FORCE_SCALE
) -> np.ndarray:
    """Arrows (m, 2, 3) from each masked origin along its force [N] times `scale` [m/N]."""
    o, f = origins[mask], forces[mask]
    return np.stack([o, o + f * scale], axis=1).astype(np.float32)


def cone_pose(
    point: np.ndarray, normal: np.ndarray, mu: float, height: float = CONE_HEIGHT
) -> tuple[np.ndarray, np.ndarray, tuple[float, float, float]]:
    """Pose and scale of the unit cone drawn as a friction cone of half-angle atan(mu).

    The unit cone has its apex at the origin and opens along +z (height 1, radius 1); the
    result puts the apex at the contact point and opens it along the inward normal.
    """
    radius = height * max(float(mu), 1e-3)
    wxyz = wxyz_from_matrix(rotation_z_to(normal))
    return np.asarray(point, float), wxyz, (radius, radius, height)


def unit_cone_mesh(segments: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """Open cone surface: apex at the origin, rim of radius 1 at z = 1."""
    angles = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    rim = np.stack([np.cos(angles), np.sin(angles), np.ones(segments)], axis=1)
    vertices = np.vstack([[0.0, 0.0, 0.0], rim]).astype(np.float32)
    idx = np.arange(segments)
    faces = np.stack([np.zeros(segments, int), 1 + idx, 1 + (idx + 1) % segments], axis=1)
    return vertices, faces.astype(np.uint32)


def polyline_segments(points: np.ndarray) -> np.ndarray:
    """(N, 3) polyline -> (N - 1, 2, 3) line segments (one degenerate segment if N < 2)."""
    pts = np.asarray(points, np.float32).reshape(-1, 3)
    if len(pts) < 2:
        pts = np.vstack([pts, pts]) if len(pts) else np.zeros((2, 3), np.float32)
    return np.stack([pts[:-1], pts[1:]], axis=1)


def sample_trajectory(trajectory, n: int = 120) -> np.ndarray:
    """(n, 3) wrist positions along a trajectory (tacdexgrasp.core.trajectories) [m]."""
    duration = float(getattr(trajectory, "duration", 0.0))
    ts = np.linspace(0.0, duration, n) if duration > 0 else np.zeros(2)
    return np.array([trajectory.pose(float(t)).position for t in ts])
