"""Current-limited position servos, after the LEAP hand's Dynamixel XC330 in mode 5.

A joint's torque is kp (q_target - q) - kd dq, clipped to the torque a current limit allows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tacdexgrasp.hand.leap_hand import N_JOINTS

SIDE_JOINT_IDS = (0, 4, 8)
"""Motor ids of the side (abduction) servos of index, middle and ring, which the LEAP API
runs at 0.75x gains."""


@dataclass(frozen=True)
class ServoConfig:
    """Servo gains and the current limit.

    kp [N*m/rad], kd [N*m*s/rad]; abduction joints use `abduction_scale` times both, as the
    LEAP API does. current_limit [A] times torque_per_amp [N*m/A] gives the torque cap.
    armature [kg*m^2] is the motor's reflected inertia; damping [N*m*s/rad] its friction.
    """

    kp: float = 2.0
    kd: float = 0.06
    abduction_scale: float = 0.75
    current_limit: float = 0.55
    torque_per_amp: float = 0.5
    armature: float = 2e-3
    damping: float = 0.02

    def __post_init__(self) -> None:
        for name in ("kp", "kd", "current_limit", "torque_per_amp", "armature"):
            value = getattr(self, name)
            if not value > 0:
                raise ValueError(f"ServoConfig.{name} must be > 0, got {value!r}")

    def joint_stiffness(self) -> np.ndarray:
        """(16,) position gain of each servo [N*m/rad] (kp, abduction_scale on the side)."""
        k = np.full(N_JOINTS, self.kp)
        k[list(SIDE_JOINT_IDS)] *= self.abduction_scale
        return k

    @property
    def torque_cap(self) -> float:
        """Largest joint torque the current limit allows [N*m]."""
        return self.current_limit * self.torque_per_amp
