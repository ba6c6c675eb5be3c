"""The wrist without an arm (implements hardware.Wrist): the operator places the hand.

It reports the fixed pose of the config (`[arm] type = "fixed"`, `pose`: world from palm, so
the controller knows where gravity points), at rest. A trajectory it is told to follow is
not moved along, but it keeps the wrist `busy` for the trajectory's duration, so that the
episode's stages keep their timing while the operator moves the hand (then the weight
estimate's acceleration correction sees no motion).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from tacdexgrasp.backends.rig_config import Mount
from tacdexgrasp.core.trajectories import Hold, Pose, Trajectory
from tacdexgrasp.core.types import WristState


class FixedWrist:
    """A wrist that stays at `pose` (see the module doc); `clock` gives the rig's time [s]."""

    def __init__(self, pose: Mount, clock: Callable[[], float] = time.monotonic):
        self._pose = Pose(pose.translation, pose.rotation)
        self._clock = clock
        self._trajectory: Trajectory = Hold(self._pose, 0.0)
        self._t0 = clock()
        self.fault: str | None = None

    def state(self) -> WristState:
        return WristState(self._clock(), self._pose.position.copy(), self._pose.rotation.copy())

    def follow(self, trajectory: Trajectory) -> None:
        self._trajectory = trajectory
        self._t0 = self._clock()

    def command_pose(self, position, rotation) -> None:
        """Nothing moves: the pose stays the configured one."""
        self.follow(Hold(self._pose, 0.0))

    def commanded_pose(self) -> Pose:
        return Pose(self._pose.position.copy(), self._pose.rotation.copy())

    @property
    def trajectory(self) -> Trajectory:
        return self._trajectory

    @property
    def busy(self) -> bool:
        return self._clock() - self._t0 < self._trajectory.duration

    def stop(self) -> None:
        """E-stop: forget the trajectory."""
        self.follow(Hold(self._pose, 0.0))

    def rearm(self) -> None:
        pass

    def rates(self) -> dict:
        return {"type": "fixed", "position": np.round(self._pose.position, 4).tolist()}

    def close(self) -> None:
        pass
