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

from tacdexgrasp.hand.leap_hand import FINGER_JOINTS


def normal_force_caps(jacobians, normals, fingers, torque: float, ceiling: float) -> np.ndarray:
    """(m,) [N] the normal-force cap of each of m contacts, from (m, 3, 16) point Jacobians
    [m/rad], (m, 3) unit inward normals (same frame) and their fingers, for a joint torque
    limit `torque` [N*m]: torque / max_j |(J^T n)_j| over the finger's joints, at most
    `ceiling` [N] (also where the normal loads no joint)."""
    m = len(fingers)
    jt = np.ascontiguousarray(np.asarray(jacobians, float).transpose(0, 2, 1))  # (m, 16, 3)
    loads = (jt @ np.asarray(normals, float)[:, :, None]).reshape(m, 16).tolist()  # J^T n
    caps = []
    for finger, load in zip(fingers, loads, strict=True):
        start = 4 * _FINGER_ROW[finger]
        row = load[start : start + 4]  # the finger's own joints
        # max |(J^T n)_j| (np.abs(row).max(initial=0.0); a non-finite row: no lever)
        lever = max(0.0, *map(abs, row)) if all(map(math.isfinite, row)) else math.nan
        caps.append(min(ceiling, torque / lever) if math.isfinite(lever) and lever > 0.0
                    else ceiling)
    return np.array(caps, dtype=float).reshape(m)


_FINGER_ROW = {finger: i for i, finger in enumerate(FINGER_JOINTS)}
"""Each finger's row of J^T n grouped (m, 4, 4) by finger: finger i has joints 4i..4i+3."""
if any(tuple(j) != tuple(range(4 * i, 4 * i + 4)) for i, j in enumerate(FINGER_JOINTS.values())):
    raise ImportError("normal_force_caps needs each finger's four joints in a contiguous block")
