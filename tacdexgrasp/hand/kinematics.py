"""Hand kinematics from the URDF through Pinocchio: pad poses and fingertip Jacobians.

Everything is expressed in the palm frame; joint vectors use the LEAP order of
`leap_hand.JOINT_NAMES`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.hand.leap_hand import JOINT_NAMES, N_JOINTS, PAD_LINKS, URDF_PATH


@dataclass(frozen=True)
class PadPose:
    """Sensor frame of one pad in the palm frame: rotation (3, 3) palm-from-sensor, origin [m]."""

    rotation: np.ndarray
    position: np.ndarray

    def to_palm(self, point_sensor: np.ndarray) -> np.ndarray:
        """A point in sensor coordinates [m] -> palm coordinates [m]."""
        return self.rotation @ point_sensor + self.position


class HandKinematics:
    """Forward kinematics and Jacobians of the LEAP hand (fixed palm)."""

    def __init__(self, urdf_path=URDF_PATH):
        self.model = pin.buildModelFromUrdf(str(urdf_path))
        self.data = self.model.createData()
        self._q_index = np.array(
            [self.model.idx_qs[self.model.getJointId(n)] for n in JOINT_NAMES], dtype=int
        )
        self._v_index = np.array(
            [self.model.idx_vs[self.model.getJointId(n)] for n in JOINT_NAMES], dtype=int
        )
        self._pad_frames = {f: self.model.getFrameId(PAD_LINKS[f]) for f in FINGERS}
        self.lower = self.model.lowerPositionLimit[self._q_index].copy()
        self.upper = self.model.upperPositionLimit[self._q_index].copy()
        self._q = None

    def to_pinocchio(self, q: np.ndarray) -> np.ndarray:
        """LEAP-order joint vector -> Pinocchio configuration."""
        q_pin = np.zeros(self.model.nq)
        q_pin[self._q_index] = q
        return q_pin

    def update(self, q: np.ndarray) -> None:
        """Compute kinematics and Jacobians at q [rad] (LEAP order) for the queries below."""
        q = np.asarray(q, dtype=float)
        if q.shape != (N_JOINTS,):
            raise ValueError(f"q must have shape ({N_JOINTS},), got {q.shape}")
        q_pin = self.to_pinocchio(q)
        pin.computeJointJacobians(self.model, self.data, q_pin)
        pin.updateFramePlacements(self.model, self.data)
        self._q = q.copy()

    def _require_update(self) -> None:
        if self._q is None:
            raise RuntimeError("call update(q) before querying kinematics")

    def pad_pose(self, finger: str) -> PadPose:
        """Sensor frame of `finger`'s pad in the palm frame at the last update."""
        self._require_update()
        M = self.data.oMf[self._pad_frames[finger]]
        return PadPose(M.rotation.copy(), M.translation.copy())

    def point_jacobian(self, finger: str, point_palm: np.ndarray) -> np.ndarray:
        """(3, 16) palm-frame Jacobian of a point rigidly attached to `finger`'s pad [m/rad]."""
        self._require_update()
        fid = self._pad_frames[finger]
        J6 = pin.getFrameJacobian(
            self.model, self.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        r = np.asarray(point_palm) - self.data.oMf[fid].translation
        Jv = J6[:3] + _skew_t(r) @ J6[3:]
        return Jv[:, self._v_index]


def _skew_t(r: np.ndarray) -> np.ndarray:
    """Matrix S with S @ w = w x r (velocity of an offset point from angular velocity w)."""
    x, y, z = r.tolist() if isinstance(r, np.ndarray) else r  # floats: the same values
    return np.array([[0.0, z, -y], [-z, 0.0, x], [y, -x, 0.0]])
