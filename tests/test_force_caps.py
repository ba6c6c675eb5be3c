"""The normal-force caps: torque / max_j |(J^T n)_j| over each finger's joints, at most the
ceiling; the same numbers as the numpy form they were first written in."""

from __future__ import annotations

import math

import numpy as np

from tacdexgrasp.control.force_caps import _FINGER_ROW, normal_force_caps
from tacdexgrasp.core.types import FINGERS


def _numpy_form(jacobians, normals, fingers, torque, ceiling):
    m = len(fingers)
    jt = np.ascontiguousarray(np.asarray(jacobians, float).transpose(0, 2, 1))
    loads = (jt @ np.asarray(normals, float)[:, :, None]).reshape(m, 4, 4)
    rows = loads[np.arange(m), [_FINGER_ROW[f] for f in fingers]]
    return np.array([
        min(ceiling, torque / lever) if math.isfinite(lever) and lever > 0.0 else ceiling
        for lever in np.abs(rows).max(axis=1, initial=0.0).tolist()
    ])


def test_caps_are_the_numpy_forms_numbers():
    rng = np.random.default_rng(7)
    for k in range(400):
        m = k % 4 + 1
        fingers = tuple(rng.permutation(FINGERS)[:m])
        J = rng.normal(0.0, 0.05, (m, 3, 16))
        n = rng.normal(size=(m, 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        if k % 9 == 1:
            J[0, :, 4 * _FINGER_ROW[fingers[0]]:4 * _FINGER_ROW[fingers[0]] + 4] = 0.0  # no lever
        if k % 13 == 2:
            J[-1, 1, 4 * _FINGER_ROW[fingers[-1]]] = (np.nan, np.inf, -np.inf)[k % 3]
        torque = rng.uniform(0.05, 0.5)
        got = normal_force_caps(J, n, fingers, torque, 4.0)
        want = _numpy_form(J, n, fingers, torque, 4.0)
        assert got.shape == (m,) and got.tobytes() == want.tobytes()


def test_a_finger_that_loads_no_joint_gets_the_ceiling():
    J = np.zeros((1, 3, 16))
    assert normal_force_caps(J, np.array([[0.0, 0.0, 1.0]]), ("index",), 0.3, 5.0)[0] == 5.0
    J[0, 2, 4 * _FINGER_ROW["index"]] = 0.03  # index's first joint: lever 0.03 m
    cap = normal_force_caps(J, np.array([[0.0, 0.0, 1.0]]), ("index",), 0.3, 50.0)[0]
    assert cap == 0.3 / 0.03
