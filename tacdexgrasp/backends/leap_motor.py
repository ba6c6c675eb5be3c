"""LEAP hand motor units <-> the URDF's joint angles, as the LEAP software converts them.

The LEAP API's simulated (URDF) angle 0 is the flat hand; its real motor angle is the
simulated angle + pi (the motors sit mid-range at the flat hand). Positions count 4096 a
turn (2*pi/4096 rad per unit), velocities 0.229 rpm per unit, currents 1.34 mA per unit.

    motor_rad = joint_rad + pi + offset[i]        units = round(motor_rad * 4096 / (2*pi))

`offset[i]` [rad] (the rig config's `hand.offsets`, 0 for a hand assembled as the LEAP
instructions say) is what a joint's motor reads, beyond joint + pi, when the joint is at a
known angle: measure it by posing the hand flat (joints at 0) with torque off and reading
`present position * 2*pi/4096 - pi` per motor.
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET

import numpy as np

from tacdexgrasp.hand.leap_hand import JOINT_NAMES, URDF_PATH

RAD_PER_UNIT = 2 * math.pi / 4096
"""Position register unit [rad]."""

RAD_S_PER_UNIT = 0.229 * 2 * math.pi / 60
"""Velocity register unit (0.229 rpm) [rad/s]."""

AMP_PER_UNIT = 1.34e-3
"""Current register unit (1.34 mA) [A]."""

MOTOR_ZERO = math.pi
"""Motor angle at joint angle 0 [rad] (the LEAP API's sim-to-real shift)."""


def joint_to_units(q: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Goal-position register values (int64) of joint angles q [rad]."""
    motor = np.asarray(q, float) + MOTOR_ZERO + np.asarray(offsets, float)
    return np.rint(motor / RAD_PER_UNIT).astype(np.int64)


def units_to_joint(units: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Joint angles [rad] of present-position register values."""
    return np.asarray(units, float) * RAD_PER_UNIT - MOTOR_ZERO - np.asarray(offsets, float)


def current_to_units(amps: float) -> int:
    """Goal-current register value of a current [A]."""
    return int(round(amps / AMP_PER_UNIT))


@functools.cache
def urdf_joint_limits() -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) (16,) joint limits [rad] of the LEAP URDF, in JOINT_NAMES order."""
    limits = {}
    for joint in ET.parse(URDF_PATH).getroot().iter("joint"):
        limit = joint.find("limit")
        if limit is not None and joint.get("name") in JOINT_NAMES:
            limits[joint.get("name")] = (float(limit.get("lower")), float(limit.get("upper")))
    missing = [n for n in JOINT_NAMES if n not in limits]
    if missing:
        raise ValueError(f"the URDF {URDF_PATH} has no limits for joints {', '.join(missing)}")
    lower = np.array([limits[n][0] for n in JOINT_NAMES])
    upper = np.array([limits[n][1] for n in JOINT_NAMES])
    return lower, upper
