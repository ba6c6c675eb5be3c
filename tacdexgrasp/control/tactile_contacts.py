"""From a tactile frame and the hand's kinematics to world-frame contacts and Jacobians."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from tacdexgrasp.control.contact import Contact, tangent_basis
from tacdexgrasp.control.exact_ops import all_finite as _all_finite
from tacdexgrasp.control.once import once
from tacdexgrasp.core.types import FINGERS, PadReading, TactileFrame, WristState
from tacdexgrasp.hand.kinematics import HandKinematics, _skew_t


@dataclass(frozen=True)
class ContactSet:
    """The fingers in contact at one tick.

    contacts: one Contact per finger in contact, in FINGERS order.
    jacobians: (m, 3, 16) world-frame Jacobians of each contact point [m/rad].
    rejected: fingers whose reading was unusable (non-finite), with the reason.
    pad_values: per finger in contact, (the PadReading it was built from, its taxel sum (3,)
        [N] or None where not computed, its centre of pressure (2,) [m] or None), so that
        the blocks reading the same pads this tick (the slip detector) need not compute
        them again (`pad_sums`).
    """

    contacts: tuple[Contact, ...]
    jacobians: np.ndarray
    rejected: dict[str, str]
    pad_values: dict[str, tuple] = field(default_factory=dict, repr=False, compare=False)

    def pad_sums(self, finger: str, reading: PadReading):
        """(taxel sum (3,) [N], centre of pressure (2,) [m] or None) of `reading`, `finger`'s
        pad: the values computed when the contacts were built if they came from this very
        reading, else computed now (the same operations, so the same numbers)."""
        cached = self.pad_values.get(finger)
        if cached is not None and cached[0] is reading:
            _, total, cop = cached
            return (reading.taxel_sum if total is None else total), cop
        return reading.taxel_sum, reading.center_of_pressure()

    @property
    def fingers(self) -> tuple[str, ...]:
        return tuple(c.finger for c in self.contacts)

    def __len__(self) -> int:
        return len(self.contacts)

    # The contacts as arrays, computed once per tick for every block that reads them.

    @once
    def bases(self) -> np.ndarray:
        """(m, 3, 3) world-from-local matrices [n d c] (each contact's `basis`)."""
        return np.array([c.basis for c in self.contacts], dtype=float).reshape(-1, 3, 3)

    @once
    def normals(self) -> np.ndarray:
        """(m, 3) unit inward normals, world."""
        return np.array([c.normal for c in self.contacts], dtype=float).reshape(-1, 3)

    @once
    def forces_world(self) -> np.ndarray:
        """(m, 3) [N] measured world forces the fingers apply to the object."""
        return np.array([c.force_world for c in self.contacts], dtype=float).reshape(-1, 3)

    @once
    def finite(self) -> bool:
        """Whether every basis and measured force is finite (the estimators' screening)."""
        return _all_finite(self.bases) and _all_finite(self.forces_world)

    @once
    def forces_local(self) -> np.ndarray:
        """(m, 3) [N] the measured forces in each contact's frame, (f_n, f_d, f_c) = B^T f."""
        return np.einsum("kji,kj->ki", self.bases, self.forces_world)


def contacts_from_frame(
    frame: TactileFrame,
    kin: HandKinematics,
    wrist: WristState,
    threshold: float = 0.05,
) -> ContactSet:
    """Contacts whose sensed normal force exceeds `threshold` [N].

    `kin` must already be updated at the measured joint angles. Readings with non-finite
    values are rejected (listed in `rejected`), never passed on.
    """
    contacts, jacobians, rejected, pad_values = [], [], {}, {}
    R_wp, p_wp = wrist.rotation, wrist.position
    kin._require_update()
    model, data, frames, v_index = kin.model, kin.data, kin._pad_frames, kin._v_index
    for finger in FINGERS:
        reading = frame.pads.get(finger)
        if reading is None:
            continue
        total = None
        resultant = reading.resultant_force
        if resultant is None:
            resultant = total = reading.taxel_sum
        if not _finite(resultant):
            rejected[finger] = "non-finite taxel forces"
            continue
        if float(-resultant[2]) < threshold:  # reading.normal_force
            continue
        fid = frames[finger]
        M = data.oMf[fid]  # kin.pad_pose(finger): C-ordered copies, as there (the matrix
        R_ps, p_ps = M.rotation.copy(), M.translation.copy()  # products' bits depend on it)
        cop = reading.center_of_pressure()
        pad_values[finger] = (reading, total, cop)
        point = np.zeros(3)
        if cop is not None:
            point[:2] = cop
        point_palm = R_ps @ point + p_ps  # PadPose.to_palm
        normal_sensor = reading.normal
        if normal_sensor is None or not _finite(normal_sensor):
            normal_sensor = _Z
        R_ws = R_wp @ R_ps
        normal = R_ws @ normal_sensor
        normal /= math.sqrt(normal.dot(normal))  # np.linalg.norm, exactly
        d, c = tangent_basis(normal)
        force = -(R_ws @ resultant)  # the finger's force on the object
        contacts.append(Contact(finger, R_wp @ point_palm + p_wp, normal, d, c, force))
        # kin.point_jacobian(finger, point_palm), the same operations
        J6 = pin.getFrameJacobian(model, data, fid, _LOCAL_WORLD_ALIGNED)
        Jv = J6[:3] + _skew_t(point_palm - p_ps) @ J6[3:]
        jacobians.append(R_wp @ Jv[:, v_index])
    J = np.array(jacobians) if jacobians else np.zeros((0, 3, 16))
    return ContactSet(tuple(contacts), J, rejected, pad_values)


_LOCAL_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_Z = np.array([0.0, 0.0, 1.0])
_Z.flags.writeable = False


def _finite(value) -> bool:
    """Whether every value of an array (or array-like) is finite."""
    if type(value) is not np.ndarray:
        value = np.asarray(value, float)
    return np.count_nonzero(np.isfinite(value)) == value.size
