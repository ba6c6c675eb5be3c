"""The small hardware interfaces the controller drives.

The simulated rig implements them; a real LEAP hand (Dynamixel bus), Tac3D sensors (UDP)
and an arm (UR5e) can implement the same methods.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from tacdexgrasp.types import JointState, TactileFrame, WristState


class Hand(Protocol):
    """A 16-joint hand under position control, joints in `leap_hand.JOINT_NAMES` order."""

    lower: np.ndarray  # [rad]
    upper: np.ndarray  # [rad]

    def joint_state(self) -> JointState: ...

    def command(self, q_target: np.ndarray) -> bool:
        """Send joint targets [rad]; clipped to the limits. Non-finite targets are refused
        (the last safe target is held) and False is returned."""
        ...

    @property
    def target(self) -> np.ndarray:
        """The target being held [rad]."""
        ...


class TactileSensors(Protocol):
    """Four fingertip sensors delivering frames."""

    def latest(self) -> TactileFrame | None: ...


class Wrist(Protocol):
    """The arm that carries the hand."""

    def state(self) -> WristState: ...

    def command_pose(self, position: np.ndarray, rotation: np.ndarray) -> None:
        """Move to a pose (the arm's own interpolation and speed limits apply)."""
        ...
