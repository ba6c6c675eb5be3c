"""Facts about the LEAP hand model: joint order, link names, the description file.

The URDF in assets/ (written by tools/make_leap_urdf.py) is the single description of the
hand: Pinocchio, the viewer and MuJoCo all load it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tacdexgrasp.core.types import FINGERS

URDF_PATH = Path(__file__).resolve().parent.parent / "assets" / "leap_hand.urdf"

JOINT_NAMES: tuple[str, ...] = (
    "index_mcp_abd", "index_mcp_flex", "index_pip", "index_dip",
    "middle_mcp_abd", "middle_mcp_flex", "middle_pip", "middle_dip",
    "ring_mcp_abd", "ring_mcp_flex", "ring_pip", "ring_dip",
    "thumb_base", "thumb_mcp", "thumb_pip", "thumb_dip",
)
"""The 16 joints in LEAP API motor order (motor id = index)."""

N_JOINTS = len(JOINT_NAMES)

XC330_TORQUE_CONSTANT = 0.93 / 1.80
"""Output torque per amp of the hand's Dynamixel XC330-M288-T at 5 V [N*m/A] (e-manual:
0.93 N*m stall torque at 1.80 A; measured at the horn, gear losses included)."""

FULL_HAND_CURRENT = 0.55
"""Current limit of the full 16-DoF LEAP hand, the paper's [A]: the LEAP maintainers'
recommendation for XC330-M288-T, and the largest the LEAP README allows."""

LITE_HAND_CURRENT = 0.35
"""Current limit of the LEAP Hand lite [A] (the LEAP API main script's 350 mA)."""


def joint_torque_limit(current: float) -> float:
    """Each joint's torque at the servos' current limit `current` [A] -> [N*m]."""
    return float(current) * XC330_TORQUE_CONSTANT

FINGER_JOINTS: dict[str, tuple[int, ...]] = {
    "index": (0, 1, 2, 3),
    "middle": (4, 5, 6, 7),
    "ring": (8, 9, 10, 11),
    "thumb": (12, 13, 14, 15),
}
"""Indices into JOINT_NAMES of each finger's joints."""

PAD_LINKS: dict[str, str] = {f: f"{f}_pad" for f in FINGERS}
"""Link whose frame is each fingertip's sensor frame (z out of the pad, origin at the
centre of the sensing surface)."""

TIP_LINKS: dict[str, str] = {f: f"{f}_tip" for f in FINGERS}

TIP_REFERENCE_POINTS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "index": ((0.0, -0.048, 0.015), (0.130, 0.008, -0.020)),
    "middle": ((0.0, -0.048, 0.015), (0.130, -0.038, -0.020)),
    "ring": ((0.0, -0.048, 0.015), (0.130, -0.083, -0.020)),
    "thumb": ((0.0, -0.06, -0.015), (-0.082, 0.137, -0.022)),
}
"""Stock fingertip 'tip head' point: (in the tip link, in the palm frame at q = 0) [m]."""

PAD_SIZE = 0.020
"""Edge of the square sensing area [m]."""

PAD_THICKNESS = 0.006
"""Thickness of the pad geometry [m]."""


def finger_mask(fingers) -> np.ndarray:
    """Boolean (16,) mask of the joints of the given fingers."""
    mask = np.zeros(N_JOINTS, dtype=bool)
    for f in fingers:
        if f not in FINGER_JOINTS:
            raise ValueError(f"unknown finger {f!r}; valid fingers: {', '.join(FINGERS)}")
        mask[list(FINGER_JOINTS[f])] = True
    return mask
