"""The simulated wrist's workspace: the box every commanded palm position must lie in.

The simulated table's top is the plane z = 0 (`sim.scene.TABLE_TOP_Z`), 0.8 m x 0.8 m about
the origin. Planned grasps put the palm 0.13-0.22 m above it (the fingers hang below the
palm) and the hand starts at (-0.30, 0, 0.30) m. The box keeps the palm at least
`WORKSPACE_MIN[2]` above the table and within reach of it; a real arm has its own box in the
rig file (`backends.rig_config`: workspace_min / workspace_max).
"""

from __future__ import annotations

import numpy as np

WORKSPACE_MIN = (-0.5, -0.5, 0.05)
"""[m] lowest palm position (x, y, z) in the world."""

WORKSPACE_MAX = (0.5, 0.5, 0.6)
"""[m] highest palm position (x, y, z) in the world."""

AXES = ("x", "y", "z")


def check_wrist_position(position, field: str = "wrist position") -> np.ndarray:
    """`position` (3,) [m] as an array if it lies in the box; else a ValueError naming
    `field`, the axis and the valid range."""
    p = np.asarray(position, float).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"{field} must be 3 finite numbers (x, y, z) [m], got {position!r}")
    for axis, value, lo, hi in zip(AXES, p, WORKSPACE_MIN, WORKSPACE_MAX, strict=True):
        if not lo <= value <= hi:
            raise ValueError(
                f"{field} {axis} = {value:g} m is outside the wrist's workspace: {axis} must "
                f"be in [{lo:g}, {hi:g}] m (the palm stays above the table)"
            )
    return p


def clip_wrist_position(position) -> tuple[np.ndarray, bool]:
    """`position` (3,) [m] moved into the box, and whether it had to move."""
    p = np.asarray(position, float).reshape(3)
    clipped = np.clip(p, WORKSPACE_MIN, WORKSPACE_MAX)
    return clipped, bool(np.any(clipped != p))


def describe() -> str:
    """The box in words, for messages."""
    box = zip(AXES, WORKSPACE_MIN, WORKSPACE_MAX, strict=True)
    return ", ".join(f"{a} in [{lo:g}, {hi:g}]" for a, lo, hi in box) + " m"
