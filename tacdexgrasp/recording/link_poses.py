"""Palm-frame poses of the hand's links for recording: URDF visuals, Pinocchio forward
kinematics and the rotation helpers they need."""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from tacdexgrasp.hand.hand_description import hand_links
from tacdexgrasp.hand.leap_hand import URDF_PATH


def _rpy_matrix(rpy) -> np.ndarray:
    """URDF rpy (extrinsic X, Y, Z) -> rotation matrix."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Rotation matrix -> quaternion (x, y, z, w)."""
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1.0 + R[0, 0] - R[1, 1] - R[2, 2])) / 2, R[2, 1] - R[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] + R[1, 1] - R[2, 2])) / 2, R[0, 2] - R[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] - R[1, 1] + R[2, 2])) / 2, R[1, 0] - R[0, 1])
    return np.array([x, y, z, w])


@functools.cache
def _urdf_visuals(path: Path) -> dict[str, list[tuple[str, tuple, np.ndarray, np.ndarray, tuple]]]:
    """Per link: (shape, size, origin xyz, rotation, rgba) of each box/cylinder/sphere visual."""
    grey = (0.5, 0.5, 0.5, 1.0)
    return {
        link.name: [
            (v.kind, v.size, np.array(v.xyz), _rpy_matrix(v.rpy), v.rgba or grey)
            for v in link.visuals
        ]
        for link in hand_links(path)
    }


class _LinkPoses:
    """Palm-frame poses of the hand's links from q, through HandKinematics' Pinocchio model."""

    def __init__(self):
        import pinocchio as pin

        from tacdexgrasp.hand.kinematics import HandKinematics

        self._pin = pin
        self.kin = HandKinematics()
        model = self.kin.model
        self.visuals = _urdf_visuals(URDF_PATH)
        # The root link (the palm) is the palm frame itself: no transform to log.
        self.links = [n for n in self.visuals if model.existFrame(n) and n != "palm"]
        self._ids = [model.getFrameId(n) for n in self.links]

    def compute(self, q_block: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """q (n, 16) -> positions (n, links, 3), rotations (n, links, 3, 3) in the palm frame."""
        pin, model, data, ids = self._pin, self.kin.model, self.kin.data, self._ids
        H = np.empty((len(q_block), len(ids), 4, 4))
        for i, q in enumerate(q_block):
            pin.framesForwardKinematics(model, data, self.kin.to_pinocchio(q))
            frames = data.oMf
            H[i] = [frames[fid].homogeneous for fid in ids]
        return H[:, :, :3, 3], H[:, :, :3, :3]
