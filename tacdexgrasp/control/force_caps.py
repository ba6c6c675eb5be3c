"""A fingertip's normal-force cap: the most its finger pushes along a contact normal with
its servos at their torque limit.

With the finger's joint torques tau = J^T f and f = f_n n, the joint that reaches the
limit first bounds f_n <= torque / max_j |(J^T n)_j| over the finger's joints j. One thumb
opposes three fingers and carries their summed squeeze: asked beyond its cap, it gives way.
The improved method's allocator bounds each contact's normal target by it.
"""

from __future__ import annotations

import math

import numpy as np

from tacdexgrasp.leap_hand import FINGER_JOINTS

_COLUMNS = {finger: np.array(joints) for finger, joints in FINGER_JOINTS.items()}
"""Each finger's joint columns of a (3, 16) hand Jacobian."""


def normal_force_cap(jacobian, normal, finger: str, torque: float, ceiling: float) -> float:
    """[N] the cap on the normal force of `finger`'s contact with the (3, 16) point Jacobian
    `jacobian` [m/rad] and unit inward `normal` (same frame), for a joint torque limit
    `torque` [N*m]; at most `ceiling` [N] (also where the normal loads no joint)."""
    lever = float(np.abs(jacobian[:, _COLUMNS[finger]].T @ normal).max())
    if math.isfinite(lever) and lever > 0.0:
        return min(ceiling, torque / lever)
    return ceiling
