"""A UR arm over ur-rtde carrying the hand (implements hardware.Wrist).

A follower thread runs `servo_rate_hz` cycles a second: it takes the trajectory's pose now,
clips the palm position into the workspace box, moves the command toward it by at most
`max_speed` / `max_rate` per cycle, and sends that command with servoL. The wrist stays
`busy` until the trajectory has ended and the command has caught up with its end pose, so an
episode never closes the hand while the arm is still moving. `commanded_pose()` is the
limited command; `state()` the measured TCP pose and speed (acceleration: filtered
differences of the speed), all through the config's transforms: world from robot base
(`base`) and TCP from palm (`palm`).

E-stop (`stop()`): the follower stops sending, the arm decelerates with servoStop (stopL where
the interface has no servoStop) at `acceleration`, and nothing moves until `rearm()`. A fault
(`fault`): the interface raising or disconnecting, or the measured pose more than
`TRACKING_LIMIT` from the command (a protective stop, a collision); the arm then stops too.

ur-rtde is the optional `ur` extra (`pip install -e ".[ur]"`); `connect` imports it. The tests
use an object with the same methods (`ur_standin`).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import numpy as np

from tacdexgrasp.backends.rate_meter import RateMeter
from tacdexgrasp.backends.rig_config import ArmConfig
from tacdexgrasp.backends.rotations import matrix_to_rotvec, rotvec_to_matrix
from tacdexgrasp.core.trajectories import Hold, Pose, Trajectory, Waypoints
from tacdexgrasp.core.types import WristState

log = logging.getLogger("tacdexgrasp.core.hardware.arm")

TRACKING_LIMIT = 0.05
"""Largest distance [m] between the measured and the commanded palm position."""

ARRIVED = (1e-4, 1e-3)
"""Position [m] and angle [rad] within which the command has reached the trajectory's end."""

ACCEL_FILTER = 0.05
"""Time constant [s] of the acceleration estimate's low-pass filter."""


class ArmError(RuntimeError):
    """The arm cannot be reached or stopped following; the message says why."""


def connect(config: ArmConfig):
    """(control, receive) ur-rtde interfaces to the arm at `config.host` (ArmError if not)."""
    try:
        import rtde_control
        import rtde_receive
    except ImportError:
        raise ArmError(
            "ur-rtde is not installed; install the ur extra: pip install -e '.[ur]'"
        ) from None
    try:
        receive = rtde_receive.RTDEReceiveInterface(config.host)
        control = rtde_control.RTDEControlInterface(config.host)
    except Exception as exc:  # ur-rtde raises RuntimeError on connection failures
        raise ArmError(f"cannot reach the UR arm at {config.host}: {exc}") from None
    return control, receive


def _matrix(vec) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rotvec_to_matrix(vec[3:6])
    T[:3, 3] = vec[:3]
    return T


def _vector(T: np.ndarray) -> list[float]:
    return [*map(float, T[:3, 3]), *map(float, matrix_to_rotvec(T[:3, :3]))]


def limit_step(current: Pose, goal: Pose, max_step: float, max_turn: float) -> Pose:
    """`current` moved toward `goal` by at most `max_step` [m] and `max_turn` [rad]."""
    dp = goal.position - current.position
    distance = float(np.linalg.norm(dp))
    if distance > max_step:
        dp = dp * (max_step / distance)
    position = current.position + dp
    turn = matrix_to_rotvec(current.rotation.T @ goal.rotation)
    angle = float(np.linalg.norm(turn))
    if angle > max_turn:
        turn *= max_turn / angle
    rotation = current.rotation @ rotvec_to_matrix(turn)
    return Pose(np.array(position, float), rotation)


class URWrist:
    """The UR arm (see the module doc). control, receive: ur-rtde interfaces or stand-ins."""

    def __init__(
        self, config: ArmConfig, control, receive, clock: Callable[[], float] = time.monotonic
    ):
        self.config = config
        self.control, self.receive = control, receive
        self._clock = clock
        self._base, self._palm = config.base.matrix, config.palm.matrix
        self._lo, self._hi = np.array(config.workspace_min), np.array(config.workspace_max)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.fault: str | None = None
        self.stopped = False
        self.clipped = 0
        self.servo = RateMeter(clock=clock)
        self._last_v: tuple[float, np.ndarray] | None = None
        self._accel = np.zeros(3)
        start = self._measured_pose()
        self._cmd = start
        self._trajectory: Trajectory = Hold(start, 0.0)
        self._t0 = clock()
        self._arrived = True

    # -- frames -------------------------------------------------------------------------------
    def _measured_pose(self) -> Pose:
        T = self._base @ _matrix(self.receive.getActualTCPPose()) @ self._palm
        return Pose(T[:3, 3].copy(), T[:3, :3].copy())

    def _tcp_target(self, pose: Pose) -> list[float]:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = pose.rotation, pose.position
        return _vector(np.linalg.inv(self._base) @ T @ np.linalg.inv(self._palm))

    # -- life cycle ---------------------------------------------------------------------------
    def start(self) -> URWrist:
        self._thread = threading.Thread(target=self._run, name="ur-follower", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._halt()
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    # -- hardware.Wrist -------------------------------------------------------------------------
    def state(self) -> WristState:
        """Measured palm pose, velocity [m/s], acceleration [m/s^2] and angular velocity."""
        pose = self._measured_pose()
        speed = np.asarray(self.receive.getActualTCPSpeed(), float)
        R_base = self._base[:3, :3]
        v, w = R_base @ speed[:3], R_base @ speed[3:6]
        now = self._clock()
        with self._lock:
            if self._last_v is not None and now - self._last_v[0] > 1e-3:
                dt = now - self._last_v[0]
                raw = (v - self._last_v[1]) / dt
                self._accel += (raw - self._accel) * min(dt / ACCEL_FILTER, 1.0)
            if self._last_v is None or now - self._last_v[0] > 1e-3:
                self._last_v = (now, v)
            accel = self._accel.copy()
        return WristState(now, pose.position, pose.rotation, v, accel, w)

    def follow(self, trajectory: Trajectory) -> None:
        """Follow `trajectory` from now (the first pose is reached at the speed limits)."""
        with self._lock:
            self._trajectory = trajectory
            self._t0 = self._clock()
            self._arrived = False

    def command_pose(self, position, rotation) -> None:
        start = self.commanded_pose()
        goal = Pose(np.asarray(position, float), np.asarray(rotation, float))
        distance = float(np.linalg.norm(goal.position - start.position))
        turn = matrix_to_rotvec(start.rotation.T @ goal.rotation)
        angle = float(np.linalg.norm(turn))
        c = self.config
        duration = max(1.875 * distance / c.max_speed, 1.875 * angle / c.max_rate, 0.05)
        self.follow(Waypoints([start, goal], [duration]))

    def commanded_pose(self) -> Pose:
        with self._lock:
            return Pose(self._cmd.position.copy(), self._cmd.rotation.copy())

    @property
    def trajectory(self) -> Trajectory:
        return self._trajectory

    @property
    def busy(self) -> bool:
        with self._lock:
            return not self._arrived

    # -- E-stop ------------------------------------------------------------------------------
    def stop(self) -> None:
        """Stop the arm and hold it until `rearm()`."""
        self.stopped = True
        self._halt()
        with self._lock:
            held = self._measured_pose()
            self._cmd = held
            self._trajectory, self._t0, self._arrived = Hold(held, 0.0), self._clock(), True

    def rearm(self) -> None:
        if self.fault is not None:
            raise ArmError(f"the arm cannot be re-armed after a fault: {self.fault}")
        self.stopped = False

    def _halt(self) -> None:
        try:
            halt = getattr(self.control, "servoStop", None)
            if halt is not None:
                halt(self.config.acceleration)
            else:
                self.control.stopL(self.config.acceleration)
        except Exception as exc:  # a dead connection: nothing more to do
            log.error("stopping the arm failed: %s", exc)

    def rates(self) -> dict:
        return {"type": "ur", "servo_hz": self.servo.rate(), "clipped": self.clipped}

    # -- the follower ---------------------------------------------------------------------------
    def _run(self) -> None:
        period = 1.0 / self.config.servo_rate_hz
        next_t = time.monotonic()
        last = self._clock()
        while not self._stop.is_set():
            next_t = max(next_t + period, time.monotonic())
            now = self._clock()
            elapsed, last = min(max(now - last, 0.0), 2 * period), now
            if not self.stopped and self.fault is None:
                try:
                    self._cycle(elapsed)
                except Exception as exc:  # the interface raised: the connection is gone
                    self._on_fault(f"the UR arm stopped answering: {exc}")
            self._stop.wait(max(next_t - time.monotonic(), 0.0))

    def _cycle(self, dt: float) -> None:
        """One servo command; `dt` [s] of rig time since the last cycle sets the step limits."""
        c = self.config
        with self._lock:
            if self._arrived:
                return
            t = self._clock() - self._t0
            goal = self._trajectory.pose(min(t, self._trajectory.duration))
            inside = np.clip(goal.position, self._lo, self._hi)
            if np.any(inside != goal.position):
                self.clipped += 1
                goal = Pose(inside, goal.rotation)
            cmd = limit_step(self._cmd, goal, c.max_speed * dt, c.max_rate * dt)
            self._cmd = cmd
            ended = t >= self._trajectory.duration
            turn = matrix_to_rotvec(cmd.rotation.T @ goal.rotation)
            close = np.linalg.norm(cmd.position - goal.position) <= ARRIVED[0]
            self._arrived = bool(ended and close and np.linalg.norm(turn) <= ARRIVED[1])
        connected = getattr(self.receive, "isConnected", None)
        if connected is not None and not connected():
            self._on_fault(f"the UR arm at {c.host} disconnected")
            return
        period = 1.0 / c.servo_rate_hz
        self.control.servoL(
            self._tcp_target(cmd), c.max_speed, c.acceleration, period, c.lookahead_time, c.gain
        )
        self.servo.tick()
        error = float(np.linalg.norm(self._measured_pose().position - cmd.position))
        if error > TRACKING_LIMIT:
            self._on_fault(
                f"the UR arm is {error * 100:.1f} cm from its command (protective stop or "
                "collision?)"
            )

    def _on_fault(self, reason: str) -> None:
        self.fault = reason
        log.error("arm fault: %s", reason)
        self._halt()
