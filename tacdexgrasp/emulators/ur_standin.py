"""A stand-in for ur-rtde's RTDEControlInterface and RTDEReceiveInterface in one object (no
simulator of the UR controller is available): the methods the wrist uses, with the same
arguments.

Alone, it is a simple model of the arm: the TCP follows the last servoL or moveL target with
the time constant `tau` [s] (the real arm's lookahead smooths similarly), speedL drives a TCP
velocity, stopL and servoStop hold it where it is. Behind the emulated rig, `arm` (an
`ArmModel`: target in, actual pose and speed out) is the simulated wrist instead. Poses are
[x, y, z, rx, ry, rz] in the robot base frame (rotation vectors). Every call is logged in
`calls`; `fail()` makes every later call raise, as a lost RTDE connection does.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Protocol

import numpy as np

from tacdexgrasp.backends.rotations import matrix_to_rotvec, rotvec_to_matrix


class ArmModel(Protocol):
    """What moves behind the stand-in."""

    def set_target(self, pose: np.ndarray) -> None:
        """Track this TCP pose (6,) from now."""
        ...

    def actual(self) -> tuple[np.ndarray, np.ndarray]:
        """The TCP pose (6,) and speed (6,): [m/s] linear, [rad/s] angular."""
        ...


class FirstOrderArm:
    """The TCP follows its target with the time constant `tau` [s] (rig clock `clock`)."""

    def __init__(self, pose, tau: float = 0.02, clock=time.monotonic):
        self.pose = np.array(pose, float)
        self.target = self.pose.copy()
        self.velocity: np.ndarray | None = None
        self.tau = tau
        self._clock = clock
        self._t = clock()

    def _advance(self) -> np.ndarray:
        now = self._clock()
        dt, self._t = max(now - self._t, 0.0), now
        if self.velocity is not None:
            self.pose = self.pose + self.velocity * dt
            return self.velocity.copy()
        k = 1.0 - math.exp(-dt / self.tau)
        here = rotvec_to_matrix(self.pose[3:])
        turn = matrix_to_rotvec(here.T @ rotvec_to_matrix(self.target[3:]))
        position = self.pose[:3] + (self.target[:3] - self.pose[:3]) * k
        self.pose = np.concatenate([position, matrix_to_rotvec(here @ rotvec_to_matrix(k * turn))])
        linear = (self.target[:3] - self.pose[:3]) / self.tau
        return np.concatenate([linear, here @ turn / self.tau])

    def set_target(self, pose) -> None:
        self._advance()
        self.velocity = None
        self.target = np.array(pose, float)

    def set_velocity(self, velocity) -> None:
        self._advance()
        self.velocity = np.array(velocity, float)

    def actual(self):
        speed = self._advance()
        return self.pose.copy(), speed


class RTDEStandIn:
    """Control and receive interface stand-in (see the module doc)."""

    def __init__(
        self,
        pose=(0.0, 0.0, 0.3, 0.0, 0.0, 0.0),
        tau: float = 0.02,
        clock=time.monotonic,
        arm: ArmModel | None = None,
    ):
        self.arm = arm if arm is not None else FirstOrderArm(pose, tau, clock)
        self._lock = threading.Lock()
        self.calls: list[tuple[str, tuple]] = []
        self.failed = False
        self.connected = True

    def fail(self) -> None:
        """Every later call raises RuntimeError (a lost connection)."""
        self.failed = True
        self.connected = False

    def _log(self, name: str, args: tuple) -> None:
        if self.failed:
            raise RuntimeError("RTDE connection lost (stand-in)")
        self.calls.append((name, args))

    def _hold(self) -> None:
        self.arm.set_target(self.arm.actual()[0])

    # -- RTDEControlInterface ---------------------------------------------------------------
    def servoL(self, pose, speed, acceleration, time, lookahead_time, gain) -> bool:
        with self._lock:
            self._log("servoL", (list(pose), speed, acceleration, time, lookahead_time, gain))
            self.arm.set_target(np.array(pose, float))
        return True

    def moveL(self, pose, speed=0.25, acceleration=1.2, asynchronous=False) -> bool:
        with self._lock:
            self._log("moveL", (list(pose), speed, acceleration, asynchronous))
            self.arm.set_target(np.array(pose, float))
        return True

    def speedL(self, xd, acceleration=0.25, time=0.0) -> bool:
        with self._lock:
            self._log("speedL", (list(xd), acceleration, time))
            if not hasattr(self.arm, "set_velocity"):
                raise RuntimeError("speedL is not emulated for this arm model")
            self.arm.set_velocity(np.array(xd, float))
        return True

    def stopL(self, a=10.0, asynchronous=False) -> None:
        with self._lock:
            self._log("stopL", (a,))
            self._hold()

    def servoStop(self, a=10.0) -> None:
        with self._lock:
            self._log("servoStop", (a,))
            self._hold()

    # -- RTDEReceiveInterface ---------------------------------------------------------------
    def getActualTCPPose(self) -> list[float]:
        with self._lock:
            if self.failed:
                raise RuntimeError("RTDE connection lost (stand-in)")
            return list(map(float, self.arm.actual()[0]))

    def getActualTCPSpeed(self) -> list[float]:
        with self._lock:
            if self.failed:
                raise RuntimeError("RTDE connection lost (stand-in)")
            return list(map(float, self.arm.actual()[1]))

    def isConnected(self) -> bool:
        return self.connected


def pose_vector(position, rotation) -> list[float]:
    """A UR pose [x, y, z, rx, ry, rz] (rotation vector) of a position and rotation matrix."""
    return [*map(float, position), *map(float, matrix_to_rotvec(rotation))]
