"""Wrist trajectories: approach, lift, transport, shaking and tracing letters in the air.

A trajectory maps time since its start [s] to a wrist pose (position [m], world-from-palm
rotation). It is hardware-neutral: the simulated mount and a real arm follow the same ones.
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Pose:
    """A wrist pose: position (3,) [m] and rotation (3, 3) world-from-palm."""

    position: np.ndarray
    rotation: np.ndarray


class Trajectory:
    """Base class: `pose(t)` for t in [0, duration] (held at the end)."""

    duration: float = 0.0

    def pose(self, t: float) -> Pose:
        raise NotImplementedError

    def position(self, t: float) -> np.ndarray:
        """[m] `pose(t).position`; a trajectory may compute it without the rotation."""
        return self.pose(t).position

    def sample(self, ts) -> tuple[np.ndarray, list[np.ndarray]] | None:
        """Poses at the increasing times `ts` [s] (a list), each exactly `pose(t)`: positions
        (k, 3) and k rotations (the same array object repeated while the rotation does not
        change); a follower may take them ahead of time. None (the default): the trajectory may keep
        state between calls or change from outside (one tracking a target set elsewhere), so
        the follower calls `pose(t)` at each time instead."""
        return None

    def _sample_poses(self, ts) -> tuple[np.ndarray, list[np.ndarray]]:
        """`sample` by calling `pose` at each time (for stateless trajectories)."""
        poses = [self.pose(t) for t in ts]
        return np.array([p.position for p in poses], float), [p.rotation for p in poses]

    def velocity(self, t: float, h: float = 1e-3) -> np.ndarray:
        """Linear velocity at t [m/s] (central difference)."""
        return (self.pose(t + h).position - self.pose(t - h).position) / (2 * h)

    def acceleration(self, t: float, h: float = 1e-3) -> np.ndarray:
        """Linear acceleration at t [m/s^2] (central difference)."""
        p0, p1, p2 = (self.pose(t + k * h).position for k in (-1, 0, 1))
        return (p0 - 2 * p1 + p2) / (h * h)


def rotation_exp(v: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector v [rad] (Rodrigues)."""
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.eye(3)
    k = v / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def rotation_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector [rad] of a rotation matrix (the shortest rotation, angle in [0, pi])."""
    cos = min(max((np.trace(R) - 1.0) / 2.0, -1.0), 1.0)
    angle = float(np.arccos(cos))
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-9:
        return 0.5 * axis
    if np.pi - angle < 1e-6:  # near a half turn: the axis from the symmetric part
        B = (R + np.eye(3)) / 2.0
        k = np.sqrt(np.maximum(np.diag(B), 0.0))
        i = int(np.argmax(k))
        k = B[i] / max(k[i], 1e-12)
        return angle * k / np.linalg.norm(k)
    return angle * axis / (2.0 * np.sin(angle))


def min_jerk(s: float) -> float:
    """Minimum-jerk profile: 0 at s = 0, 1 at s = 1, zero velocity and acceleration at both."""
    s = min(max(s, 0.0), 1.0)
    return min(max(s**3 * (10 - 15 * s + 6 * s * s), 0.0), 1.0)


def _min_jerk_exact(s: float) -> float:
    """min_jerk(s), the same operations with the clamps as comparisons (no min/max calls:
    `Waypoints.sample` takes it at every physics step)."""
    s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
    v = s**3 * (10 - 15 * s + 6 * s * s)
    return 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)




class Waypoints(Trajectory):
    """Min-jerk segments through poses; `durations[i]` [s] is the time from pose i to i+1."""

    def __init__(self, poses: list[Pose], durations: list[float]):
        if len(poses) < 2 or len(durations) != len(poses) - 1:
            raise ValueError("need at least two poses and one duration per segment")
        if any(not d > 0 for d in durations):
            raise ValueError(f"segment durations must be > 0 s, got {durations}")
        self.poses = poses
        self.times = np.concatenate(([0.0], np.cumsum(durations)))
        self._times = self.times.tolist()
        self.duration = float(self.times[-1])
        self._same_rotation = [
            bool(np.allclose(a.rotation, b.rotation))
            for a, b in zip(poses[:-1], poses[1:], strict=True)
        ]
        pairs = zip(poses[:-1], poses[1:], strict=True)
        self._relative = [rotation_log(a.rotation.T @ b.rotation) for a, b in pairs]
        """Per segment, the rotation vector [rad] from pose i to pose i+1 in pose i's frame."""
        self._starts = self._steps = None
        if all(np.asarray(p.position).dtype == np.float64 for p in poses):
            start = np.array([p.position for p in poses[:-1]], float)
            self._starts = start
            self._steps = np.array([p.position for p in poses[1:]], float) - start

    def pose(self, t: float) -> Pose:
        t = min(max(t, 0.0), self.duration)
        i = min(max(bisect_right(self._times, t) - 1, 0), len(self.poses) - 2)
        s = min_jerk((t - self._times[i]) / (self._times[i + 1] - self._times[i]))
        a, b = self.poses[i], self.poses[i + 1]
        position = a.position + s * (b.position - a.position)
        if self._same_rotation[i]:
            return Pose(position, a.rotation)
        return Pose(position, a.rotation @ rotation_exp(s * self._relative[i]))

    def position(self, t: float) -> np.ndarray:
        t = min(max(t, 0.0), self.duration)  # `pose`'s position, the same operations
        i = min(max(bisect_right(self._times, t) - 1, 0), len(self.poses) - 2)
        s = min_jerk((t - self._times[i]) / (self._times[i + 1] - self._times[i]))
        a, b = self.poses[i], self.poses[i + 1]
        return a.position + s * (b.position - a.position)

    def sample(self, ts) -> tuple[np.ndarray, list[np.ndarray]] | None:
        if self._starts is None:
            return self._sample_poses(ts)
        duration, times = self.duration, self._times
        segments = [self._segment(min(max(t, 0.0), duration)) for t in (ts[0], ts[-1])]
        if segments[0] != segments[1]:  # rare: a block across a waypoint
            segments = [self._segment(min(max(t, 0.0), duration)) for t in ts]
        else:
            segments = segments[:1] * len(ts)  # increasing times: all in that segment
        if segments[0] == segments[-1]:
            i = segments[0]
            t0, span = times[i], times[i + 1] - times[i]
            if 0.0 <= ts[0] and ts[-1] <= duration:  # increasing times: no clamp changes any
                s = [_min_jerk_exact((t - t0) / span) for t in ts]
            else:
                s = [_min_jerk_exact((min(max(t, 0.0), duration) - t0) / span) for t in ts]
            positions = self._starts[i] + np.array(s)[:, None] * self._steps[i]
            if self._same_rotation[i]:
                return positions, [self.poses[i].rotation] * len(ts)
            return positions, [
                self.poses[i].rotation @ rotation_exp(x * self._relative[i]) for x in s
            ]
        s = [
            min_jerk((min(max(t, 0.0), duration) - times[i]) / (times[i + 1] - times[i]))
            for t, i in zip(ts, segments, strict=True)
        ]
        if segments[0] == segments[-1]:
            i = segments[0]
            positions = self._starts[i] + np.array(s)[:, None] * self._steps[i]
        else:
            index = np.array(segments)
            positions = self._starts[index] + np.array(s)[:, None] * self._steps[index]
        rotations = [
            self.poses[i].rotation
            if self._same_rotation[i]
            else self.poses[i].rotation @ rotation_exp(x * self._relative[i])
            for x, i in zip(s, segments, strict=True)
        ]
        return positions, rotations

    def _segment(self, t: float) -> int:
        return min(max(bisect_right(self._times, t) - 1, 0), len(self.poses) - 2)


class Hold(Trajectory):
    """Stay at one pose for `duration` [s]."""

    def __init__(self, pose: Pose, duration: float):
        self._pose = pose
        self.duration = float(duration)

    def pose(self, t: float) -> Pose:
        return self._pose

    def sample(self, ts) -> tuple[np.ndarray, list[np.ndarray]]:
        k = len(ts)
        return np.repeat(self._pose.position[None, :], k, axis=0), [self._pose.rotation] * k


class Shake(Trajectory):
    """Sinusoidal shaking about a pose: amplitude [m] along unit `axis`, frequency [Hz].

    The amplitude ramps up and down over `ramp` [s] so that the motion starts and ends at rest.
    """

    def __init__(self, centre: Pose, amplitude: float, frequency: float, duration: float,
                 axis=(0.0, 0.0, 1.0), ramp: float = 0.3):  # fmt: skip
        self.centre = centre
        self.amplitude, self.frequency = float(amplitude), float(frequency)
        self.duration, self.ramp = float(duration), float(ramp)
        axis = np.asarray(axis, float)
        self.axis = axis / np.linalg.norm(axis)

    def pose(self, t: float) -> Pose:
        t = min(max(t, 0.0), self.duration)
        envelope = min_jerk(min(t, self.duration - t) / self.ramp) if self.ramp > 0 else 1.0
        offset = self.amplitude * envelope * np.sin(2 * np.pi * self.frequency * t)
        return Pose(self.centre.position + offset * self.axis, self.centre.rotation)

    def sample(self, ts) -> tuple[np.ndarray, list[np.ndarray]]:
        return self._sample_poses(ts)  # numpy's vectorised sin may differ in the last bit


class Sequence(Trajectory):
    """Trajectories one after another."""

    def __init__(self, parts: list[Trajectory]):
        if not parts:
            raise ValueError("a sequence needs at least one trajectory")
        self.parts = parts
        self.starts = np.concatenate(([0.0], np.cumsum([p.duration for p in parts])))
        self._starts = self.starts.tolist()
        self.duration = float(self.starts[-1])

    def pose(self, t: float) -> Pose:
        t = min(max(t, 0.0), self.duration)
        i = min(max(bisect_right(self._starts, t) - 1, 0), len(self.parts) - 1)
        return self.parts[i].pose(t - self._starts[i])

    def position(self, t: float) -> np.ndarray:
        t = min(max(t, 0.0), self.duration)
        i = min(max(bisect_right(self._starts, t) - 1, 0), len(self.parts) - 1)
        return self.parts[i].position(t - self._starts[i])

    def sample(self, ts) -> tuple[np.ndarray, list[np.ndarray]] | None:
        duration, starts = self.duration, self._starts
        local = [min(max(t, 0.0), duration) for t in ts]
        parts = [self._part(t) for t in (local[0], local[-1])]
        if parts[0] == parts[1]:  # increasing times: all in that part
            i = parts[0]
            return self.parts[i].sample([t - starts[i] for t in local])
        runs: dict[int, list[float]] = {}
        for t in local:
            i = self._part(t)
            runs.setdefault(i, []).append(t - starts[i])
        positions, rotations = [], []
        for i, times in runs.items():
            part = self.parts[i].sample(times)
            if part is None:
                return None
            positions.append(part[0])
            rotations.extend(part[1])
        return np.concatenate(positions), rotations

    def _part(self, t: float) -> int:
        return min(max(bisect_right(self._starts, t) - 1, 0), len(self.parts) - 1)


# Letter strokes in a unit box (x to the right, z up), traced as one polyline each.
LETTER_STROKES: dict[str, list[tuple[float, float]]] = {
    "A": [(0.0, 0.0), (0.5, 1.0), (1.0, 0.0), (0.75, 0.5), (0.25, 0.5)],
    "R": [(0.0, 0.0), (0.0, 1.0), (0.7, 1.0), (0.9, 0.85), (0.9, 0.65), (0.7, 0.5),
          (0.0, 0.5), (0.9, 0.0)],
}  # fmt: skip


def lift(start: Pose, height: float = 0.10, duration: float = 1.5) -> Waypoints:
    """Straight up by `height` [m]."""
    top = Pose(start.position + np.array([0.0, 0.0, height]), start.rotation)
    return Waypoints([start, top], [duration])


def approach(start: Pose, target: Pose, clearance: float = 0.08, duration: float = 2.0,
             direction=(0.0, 0.0, -1.0)):  # fmt: skip
    """Move `clearance` [m] back from the target against the unit world `direction` of the
    last leg (default down: above the target), then straight onto it. A direction that is
    not vertical (a lateral grasp, from the side) passes `clearance` above that point first,
    so the hand comes down beside the object and then in."""
    d = np.asarray(direction, float)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or abs(np.linalg.norm(d) - 1.0) > 1e-6:
        raise ValueError(f"approach direction must be a finite unit 3-vector, got {direction!r}")
    back = Pose(target.position - clearance * d, target.rotation)
    if d[2] <= -0.99:  # from above
        return Waypoints([start, back, target], [duration * 0.6, duration * 0.4])
    high = Pose(back.position + np.array([0.0, 0.0, clearance]), target.rotation)
    return Waypoints(
        [start, high, back, target], [duration * 0.45, duration * 0.2, duration * 0.35]
    )


def transport_path(start: Pose, distance: float = 0.15, duration: float = 5.0) -> Waypoints:
    """A gentle horizontal carry: out along +x, sideways along +y and back, ending at rest."""
    p = start.position
    pts = [p, p + [distance, 0, 0.02], p + [distance, distance * 0.6, 0.0], p + [0, 0, 0.02], p]
    poses = [Pose(np.asarray(q, float), start.rotation) for q in pts]
    return Waypoints(poses, [duration / 4] * 4)


def letters(start: Pose, text: str = "AR", size: float = 0.10, stroke_speed: float = 0.15,
            gap: float = 0.03) -> Waypoints:  # fmt: skip
    """Trace capital letters in the vertical x-z plane at `stroke_speed` [m/s] per segment."""
    poses = [start]
    origin = start.position.copy()
    for letter in text.upper():
        if letter not in LETTER_STROKES:
            raise ValueError(f"no strokes for letter {letter!r}; known: {''.join(LETTER_STROKES)}")
        for u, v in LETTER_STROKES[letter]:
            poses.append(Pose(origin + np.array([u * size, 0.0, v * size]), start.rotation))
        origin = origin + np.array([size + gap, 0.0, 0.0])
    poses.append(start)
    durations = [
        max(np.linalg.norm(b.position - a.position) / stroke_speed, 0.3)
        for a, b in zip(poses[:-1], poses[1:], strict=True)
    ]
    return Waypoints(poses, durations)


class Pausable(Trajectory):
    """A trajectory whose clock can be held: while paused it stays at the pose it reached,
    and after `resume` it goes on from there. Times are the follower's (seconds since it
    started following this trajectory)."""

    def __init__(self, inner: Trajectory):
        self.inner = inner
        self._offset = 0.0
        self._paused_at: float | None = None

    @property
    def paused(self) -> bool:
        return self._paused_at is not None

    def local_time(self, t: float) -> float:
        """How far along the inner trajectory [s] the follower's time t is."""
        return self._paused_at if self._paused_at is not None else t - self._offset

    def pause(self, t: float) -> None:
        """Hold the pose reached at follower time t [s]."""
        if self._paused_at is None:
            self._paused_at = t - self._offset

    def resume(self, t: float) -> None:
        """Go on from the held pose at follower time t [s]."""
        if self._paused_at is not None:
            self._offset = t - self._paused_at
            self._paused_at = None

    @property
    def duration(self) -> float:
        return float("inf") if self.paused else self.inner.duration + self._offset

    def pose(self, t: float) -> Pose:
        return self.inner.pose(self.local_time(t))

    def position(self, t: float) -> np.ndarray:
        return self.inner.position(self.local_time(t))

    def sample(self, ts) -> tuple[np.ndarray, list[np.ndarray]] | None:
        if self._paused_at is not None:
            return self.inner.sample([self._paused_at] * len(ts))
        return self.inner.sample([t - self._offset for t in ts])
