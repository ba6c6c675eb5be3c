"""The batched contact builder gives the per-pad formulas' very bits (issue 27 item 3).

`contacts_from_frame` computes the four pads in one array pass (`control.pad_fields`,
`tactile_contacts._contact_arrays`, `contact.contact_frames`); the reference here is the
per-pad builder it replaced, written with the public per-pad API (`PadReading.taxel_sum`,
`center_of_pressure`, `HandKinematics.pad_pose`, `point_jacobian`, `tangent_basis`).
"""

from __future__ import annotations

import numpy as np
import pytest

from tacdexgrasp.control.contact import contact_frames, tangent_basis
from tacdexgrasp.control.pad_fields import PadFields
from tacdexgrasp.control.tactile_contacts import contacts_from_frame
from tacdexgrasp.core.types import FINGERS, PadReading, TactileFrame, WristState
from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.perf.tick_bench import grasp_q
from tacdexgrasp.sim.tactile import TactileConfig


def _reference(frame, kin, wrist, threshold=0.05):
    """The per-pad builder: (finger, position, normal, d, c, force, J) per contact."""
    out = []
    for finger in FINGERS:
        reading = frame.pads.get(finger)
        if reading is None:
            continue
        resultant = reading.resultant
        if not np.isfinite(resultant).all() or float(-resultant[2]) < threshold:
            continue
        pose = kin.pad_pose(finger)
        cop = reading.center_of_pressure()
        point = np.zeros(3)
        if cop is not None:
            point[:2] = cop
        point_palm = pose.to_palm(point)
        normal_sensor = reading.normal
        if normal_sensor is None or not np.isfinite(normal_sensor).all():
            normal_sensor = np.array([0.0, 0.0, 1.0])
        R_ws = wrist.rotation @ pose.rotation
        normal = R_ws @ normal_sensor
        normal = normal / np.linalg.norm(normal)
        d, c = tangent_basis(normal)
        force = -(R_ws @ resultant)
        position = wrist.rotation @ point_palm + wrist.position
        J = wrist.rotation @ kin.point_jacobian(finger, point_palm)
        out.append((finger, position, normal, d, c, force, J))
    return out


def _frames(n: int, seed: int = 3):
    rng = np.random.default_rng(seed)
    positions = TactileConfig().taxel_positions()
    rows, cols = positions.shape[:2]
    for k in range(n):
        pads = {}
        for i, f in enumerate(FINGERS):
            if k % 7 == i:
                continue  # a dropout
            taxels = rng.normal(0.0, 0.01, (rows, cols, 3))
            r0, c0 = rng.integers(0, rows - 3), rng.integers(0, cols - 3)
            taxels[r0:r0 + 3, c0:c0 + 3, 2] -= rng.uniform(0.0, 0.3)
            taxels[r0:r0 + 3, c0:c0 + 3, :2] += rng.normal(0.0, 0.05, 2)
            normal = rng.normal(size=3) + [0.0, 0.0, 3.0]
            if k % 5 == 2:
                normal = np.array([0.95, 0.1, 0.3])  # the tangents' other helper axis
            resultant = None
            if k % 4 == 1:
                resultant = taxels.reshape(-1, 3).sum(axis=0) * 1.03  # a Tac3D resultant
            if k % 11 == 3 and f == "ring":
                taxels[0, 0, 2] = np.nan
            pads[f] = PadReading(f, taxels, positions, normal / np.linalg.norm(normal),
                                 resultant)
        yield TactileFrame(k / 30.0, k, pads)


@pytest.mark.parametrize("seed", [0, 1])
def test_contacts_are_the_per_pad_builders_bits(seed):
    kin = HandKinematics()
    rng = np.random.default_rng(seed)
    q = grasp_q()
    for frame in _frames(60, seed):
        kin.update(q + rng.normal(0.0, 0.05, 16))
        angle = rng.uniform(-1.0, 1.0)
        R = np.array([[np.cos(angle), -np.sin(angle), 0.0], [np.sin(angle), np.cos(angle), 0.0],
                      [0.0, 0.0, 1.0]])
        wrist = WristState(0.0, rng.normal(0.0, 0.1, 3), R)
        cset = contacts_from_frame(frame, kin, wrist)
        ref = _reference(frame, kin, wrist)
        assert cset.fingers == tuple(r[0] for r in ref)
        for i, (contact, (_, position, normal, d, c, force, J)) in enumerate(
                zip(cset.contacts, ref, strict=True)):
            for got, want in ((contact.position, position), (contact.normal, normal),
                              (contact.d, d), (contact.c, c), (contact.force_world, force),
                              (cset.jacobians[i], J)):
                assert got.tobytes() == want.tobytes()
            basis = np.column_stack((normal, d, c))
            assert contact.basis.tobytes() == basis.tobytes()
            assert cset.bases[i].tobytes() == basis.tobytes()
        assert np.array_equal(cset.normals, np.array([r[2] for r in ref]).reshape(-1, 3))


def test_pad_fields_are_each_readings_own_values():
    rng = np.random.default_rng(5)
    positions = TactileConfig().taxel_positions()
    readings = []
    for i, f in enumerate(FINGERS):
        taxels = rng.normal(0.0, 0.05, (*positions.shape[:2], 3))
        if i == 2:
            taxels[..., 2] = np.abs(taxels[..., 2])  # no press: no centre of pressure
        readings.append(PadReading(f, taxels, positions))
    fields = PadFields.of(readings)
    assert fields.taxels is not None
    for k, r in enumerate(readings):
        assert fields.sums[k].tobytes() == r.taxel_sum.tobytes()
        cop = r.center_of_pressure()
        assert (fields.cop(k) is None) == (cop is None)
        if cop is not None:
            assert fields.cop(k).tobytes() == cop.tobytes()
    assert fields.cop(2) is None
    press = np.array([0.7, 1.3, 0.05, 2.0])
    shear = fields.shear([0, 1, 2, 3], press)
    for k, r in enumerate(readings):
        assert shear[k].tobytes() == (r.taxel_forces[..., :2] / press[k]).tobytes()
    assert fields.shear([3, 1], press[[3, 1]])[0].tobytes() == shear[3].tobytes()
    # pads of different grids, or float32 taxels, are computed one by one, to the same values
    small = PadReading("ring", readings[3].taxel_forces[:5], positions[:5])
    mixed = PadFields.of([readings[0], small])
    assert mixed.taxels is None
    assert mixed.sums[1].tobytes() == small.taxel_sum.tobytes()
    assert mixed.cop(1).tobytes() == small.center_of_pressure().tobytes()


def test_contact_frames_are_the_normalised_normal_and_tangent_basis_of_each_row():
    rng = np.random.default_rng(2)
    directions = rng.normal(size=(300, 3)) * rng.uniform(0.1, 3.0, (300, 1))
    directions[::3, 0] += 3.0  # |n_x| >= 0.9: the y helper
    directions[1::7] = [0.0, 0.0, -2.0]
    normals, d, c = contact_frames(directions)
    for k, v in enumerate(directions):
        n = v / np.linalg.norm(v)
        dk, ck = tangent_basis(n)
        assert normals[k].tobytes() == n.tobytes()
        assert d[k].tobytes() == dk.tobytes() and c[k].tobytes() == ck.tobytes()
