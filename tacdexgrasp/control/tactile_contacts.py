"""From a tactile frame and the hand's kinematics to world-frame contacts and Jacobians."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from tacdexgrasp.control.contact import Contact, contact_frames
from tacdexgrasp.control.exact_ops import all_finite as _all_finite
from tacdexgrasp.control.once import once
from tacdexgrasp.control.pad_fields import PadFields
from tacdexgrasp.core.types import FINGERS, PadReading, TactileFrame, WristState
from tacdexgrasp.hand.kinematics import HandKinematics


@dataclass(frozen=True)
class ContactSet:
    """The fingers in contact at one tick.

    contacts: one Contact per finger in contact, in FINGERS order.
    jacobians: (m, 3, 16) world-frame Jacobians of each contact point [m/rad].
    rejected: fingers whose reading was unusable (non-finite), with the reason.
    pad_values: per finger whose pad was read this frame, (the PadReading, the `PadFields`
        computed from the frame's readings, the pad's row in them), so that the blocks
        reading the same pads this tick (the slip detector) need not compute their taxel
        sums and centres of pressure again (`pad_sums`, `pad_fields`).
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
            _, fields, row = cached
            return fields.sums[row], fields.cop(row)
        return reading.taxel_sum, reading.center_of_pressure()

    def pad_fields(self, readings: list[PadReading]) -> tuple[PadFields, list[int]]:
        """(fields, rows): the `PadFields` holding `readings` (each its own finger's) and
        each one's row in them; those computed when the contacts were built if every
        reading is the one they came from, else computed now (the same numbers)."""
        cached = [self.pad_values.get(r.finger) for r in readings]
        if cached and all(c is not None and c[0] is r
                          for c, r in zip(cached, readings, strict=True)):
            fields = cached[0][1]
            if all(c[1] is fields for c in cached):
                return fields, [c[2] for c in cached]
        return PadFields.of(readings), list(range(len(readings)))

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
    def positions(self) -> np.ndarray:
        """(m, 3) [m] the contacts' positions (centres of pressure), world."""
        return np.array([c.position for c in self.contacts], dtype=float).reshape(-1, 3)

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

    The pads are computed together (`PadFields`, then `_contact_arrays`): every value is
    the one the per-pad formulas give, with the same operations per pad.
    """
    kin._require_update()
    readings = [r for f in FINGERS if (r := frame.pads.get(f)) is not None]
    if not readings:
        return ContactSet((), np.zeros((0, 3, 16)), {}, {})
    fields = PadFields.of(readings)
    pad_values = {r.finger: (r, fields, k) for k, r in enumerate(readings)}
    resultants = fields.sums  # each reading's resultant: the sensor's own, else its taxel sum
    if any(r.resultant_force is not None for r in readings):
        resultants = np.array([fields.sums[k] if r.resultant_force is None else r.resultant_force
                               for k, r in enumerate(readings)], dtype=float).reshape(-1, 3)
    rejected, used = {}, []
    for k, (reading, (fx, fy, fz)) in enumerate(zip(readings, resultants.tolist(), strict=True)):
        if not (math.isfinite(fx) and math.isfinite(fy) and math.isfinite(fz)):
            rejected[reading.finger] = "non-finite taxel forces"
        elif -fz >= threshold:  # reading.normal_force
            used.append(k)
    if not used:
        return ContactSet((), np.zeros((0, 3, 16)), rejected, pad_values)
    picked = [readings[k] for k in used]
    every = len(used) == len(readings)
    arrays = _contact_arrays(kin, wrist, picked, resultants if every else resultants[used],
                             fields.cops if every else fields.cops[used])
    position, normal, d, c, force, bases, J = arrays
    contacts = tuple(
        Contact(r.finger, position[i], normal[i], d[i], c[i], force[i])
        for i, r in enumerate(picked)
    )
    for contact, basis in zip(contacts, bases, strict=True):
        contact.__dict__["basis"] = basis  # its `once` value, the same [n d c] columns
    cset = ContactSet(contacts, J, rejected, pad_values)
    cset.__dict__["bases"] = bases  # the `once` values the blocks read, already stacked
    cset.__dict__["normals"] = normal
    cset.__dict__["positions"] = position
    cset.__dict__["forces_world"] = force
    return cset


def _contact_arrays(kin: HandKinematics, wrist: WristState, readings, resultants, cops):
    """World-frame contact arrays of k pads: (positions (k, 3) [m], normals (k, 3), tangents
    d, c (k, 3), forces on the object (k, 3) [N], bases (k, 3, 3) [n d c], Jacobians
    (k, 3, 16) [m/rad]), from their readings, sensor-frame resultants (k, 3) [N] and centres
    of pressure (k, 2) [m] (zeros, the pad's origin, where a pad has none).

    Per pad these are `kin.pad_pose`, `PadPose.to_palm`, the normal's norm, `tangent_basis` and
    `kin.point_jacobian` (its translational rows at the point, LOCAL_WORLD_ALIGNED), each
    matrix product done per pad by the stacked matmul (the same BLAS call per pad, on
    C-ordered copies as pad_pose makes them: the products' bits depend on the layout)."""
    model, data, frames = kin.model, kin.data, kin._pad_frames
    R_wp, p_wp = wrist.rotation, wrist.position
    k = len(readings)
    poses = np.array([data.oMf[frames[r.finger]].homogeneous for r in readings])  # (k, 4, 4)
    R_ps = np.ascontiguousarray(poses[:, :3, :3])  # (k, 3, 3) palm-from-sensor, C-ordered
    p_ps = poses[:, :3, 3]  # (k, 3) [m]
    point = np.zeros((k, 3))  # contact point in the sensor frame [m]
    point[:, :2] = cops  # zeros where a pad has none
    point_palm = (R_ps @ point[:, :, None])[:, :, 0] + p_ps
    normal_sensor = np.array([_Z if r.normal is None else r.normal for r in readings], float)
    unusable = [i for i, n in enumerate(normal_sensor.tolist()) if not all(map(math.isfinite, n))]
    if unusable:
        normal_sensor[unusable] = _Z  # a non-finite normal: the pad's own z
    R_ws = R_wp @ R_ps
    normal, d, c = contact_frames((R_ws @ normal_sensor[:, :, None])[:, :, 0])
    force = -(R_ws @ resultants[:, :, None])[:, :, 0]  # the fingers' forces on the object
    position = (R_wp @ point_palm[:, :, None])[:, :, 0] + p_wp
    bases = np.empty((k, 3, 3))  # [n d c] columns, as Contact.basis
    bases[:, :, 0], bases[:, :, 1], bases[:, :, 2] = normal, d, c
    J6 = np.array([pin.getFrameJacobian(model, data, frames[r.finger], _LOCAL_WORLD_ALIGNED)
                   for r in readings])  # (k, 6, nv)
    skew_t = np.array([  # S with S @ w = w x r, r the point's offset from the pad frame [m]
        value for x, y, z in (point_palm - p_ps).tolist()  # (hand.kinematics._skew_t)
        for value in (0.0, z, -y, -z, 0.0, x, y, -x, 0.0)
    ]).reshape(k, 3, 3)
    Jv = J6[:, :3] + skew_t @ J6[:, 3:]
    J = R_wp @ Jv[:, :, kin._v_index]
    return position, normal, d, c, force, bases, J


_LOCAL_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_Z = np.array([0.0, 0.0, 1.0])
_Z.flags.writeable = False

