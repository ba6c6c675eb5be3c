"""Value objects shared by the hardware layer and the controller.

Conventions: SI units, world z up, gravity (0, 0, -9.81).
Forces are those the finger applies to the object unless a name says otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

FINGERS: tuple[str, ...] = ("thumb", "index", "middle", "ring")
"""Finger names, in the order used by every array indexed by finger."""

GRAVITY = 9.81
"""Gravitational acceleration [m/s^2]."""


@dataclass(frozen=True)
class PadReading:
    """One fingertip sensor's frame, as a Tac3D sensor reports it.

    taxel_forces: (rows, cols, 3) [N], force of the object on each taxel in the sensor
        frame (z out of the pad, so a press gives negative z).
    taxel_positions: (rows, cols, 2) [m], taxel centres in the pad plane (sensor x, y).
    normal: (3,) unit contact normal in the sensor frame, pointing from the pad into the
        object (about +z for a flat press), or None when nothing touches the pad.
    resultant_force: (3,) [N] the resultant the sensor itself reports (Tac3D's
        3D_ResultantForce, calibrated apart from the taxels), or None when it reports none.
    """

    finger: str
    taxel_forces: np.ndarray
    taxel_positions: np.ndarray
    normal: np.ndarray | None = None
    resultant_force: np.ndarray | None = None

    @property
    def resultant(self) -> np.ndarray:
        """Resultant force in the sensor frame [N]: the sensor's `resultant_force` when it
        reports one, else the sum of the taxel forces."""
        if self.resultant_force is not None:
            return self.resultant_force
        return self.taxel_sum

    @property
    def taxel_sum(self) -> np.ndarray:
        """Sum of the taxel forces in the sensor frame [N]."""
        return self.taxel_forces.reshape(-1, 3).sum(axis=0)

    @property
    def normal_force(self) -> float:
        """Pressing force along the pad normal [N] (positive when pressed)."""
        return float(-self.resultant[2])

    def center_of_pressure(self, threshold: float = 1e-3) -> np.ndarray | None:
        """Centre of pressure in the pad plane [m], or None below `threshold` [N]."""
        press = np.maximum(-self.taxel_forces[..., 2], 0.0)  # np.clip(.., 0, None), cheaper
        total = press.sum()
        if total < threshold:
            return None
        return (press[..., None] * self.taxel_positions).reshape(-1, 2).sum(axis=0) / total


@dataclass(frozen=True)
class TactileFrame:
    """All four pads at one instant.

    stamp: [s] time at which the frame was sampled (hardware clock).
    sequence: frame counter; a repeated number means no new frame arrived.
    pads: readings keyed by finger name (a finger may be missing on dropout).
    """

    stamp: float
    sequence: int
    pads: dict[str, PadReading]


@dataclass(frozen=True)
class JointState:
    """Hand joint state in the LEAP order of `leap_hand.JOINT_NAMES`.

    q [rad], dq [rad/s], effort [N*m] (estimated from motor current).
    """

    stamp: float
    q: np.ndarray
    dq: np.ndarray
    effort: np.ndarray


@dataclass(frozen=True)
class WristState:
    """Measured pose and motion of the hand base (palm frame) in the world.

    position [m], rotation (3, 3) world-from-palm, linear velocity [m/s],
    linear acceleration [m/s^2] (without gravity), angular velocity [rad/s].
    """

    stamp: float
    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def transform(self) -> np.ndarray:
        """4x4 homogeneous world-from-palm transform."""
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.position
        return T
