"""Grasps from an external planner (a learned model, BODex, Dexonomy) as JSON files.

A grasp file is one JSON object:

    {
      "format": "tacdexgrasp.grasp/1",            optional
      "q_pregrasp": [16 or 23 numbers],           required
      "dq_grasp": [16 or 23 numbers],             required
      "joint_names": [16 names],                  optional: must be the LEAP order below
      "object": "bottle",                         optional, free text
      "notes": "...",                             optional, free text
    }

q_pregrasp with 16 numbers: the joint angles [rad] in LEAP motor order
(`leap_hand.JOINT_NAMES`: index abd, flex, pip, dip; middle ...; ring ...; thumb base, mcp,
pip, dip), in the simulated convention (0 = the flat hand; a real motor reads sim + pi).
With 23 numbers (the paper's R^(3+4+J)): the wrist position (x, y, z) [m] and orientation
quaternion (w, x, y, z) of the palm frame in the world, then the 16 joints.

dq_grasp: the change from the pregrasp to the grasp in the same layout: 16 joint deltas
[rad], or 3 position deltas [m], 4 quaternion deltas and 16 joint deltas. As in BODex, a
scaled grasp is q_pregrasp + eta * dq_grasp element by element, the quaternion normalised
after adding. A 23-number dq_grasp needs a 23-number q_pregrasp; a 23-number q_pregrasp
with a 16-number dq_grasp keeps the wrist still.

Errors (GraspFileError, a ValueError) name the file, the bad field and the valid shapes.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from tacdexgrasp.core.trajectories import Pose
from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS, JOINT_NAMES, N_JOINTS

FORMAT = "tacdexgrasp.grasp/1"
"""Value of the optional "format" field."""

FIELDS: tuple[str, ...] = ("format", "q_pregrasp", "dq_grasp", "joint_names", "object", "notes")
"""Keys a grasp file may hold."""

WRIST_SIZE = 7
"""Numbers of a wrist pose in a vector: position (3) and quaternion wxyz (4)."""

NUMBER_BOUND = 10.0
"""Largest magnitude of any number in q_pregrasp and dq_grasp: a wrist within 10 m, a
quaternion's parts (normalised when used) and joint angles [rad] all lie far inside it, and
nothing overflows (a norm of 1e308 parts is inf)."""

LIMIT_TOLERANCE = 0.01
"""How far outside the joint limits [rad] a file's pregrasp and grasp may reach."""

_SHAPES = (
    f"{N_JOINTS} (joint angles in LEAP order) or {WRIST_SIZE + N_JOINTS} (wrist x y z [m], "
    f"quaternion w x y z, then the {N_JOINTS} joints)"
)


class GraspFileError(ValueError):
    """A grasp file (or dict) that cannot be used; the message names the field."""


@dataclass(frozen=True)
class GraspTarget:
    """A pregrasp and the move to the grasp, as an external planner gives them.

    q_pregrasp, dq_grasp: (16,) [rad], LEAP order. wrist: palm pose in the world at the
    pregrasp, or None when the file gave joints only. wrist_delta: (7,) position [m] and
    element-wise quaternion change to the grasp, or None (the wrist stays).
    object_name, notes: free text from the file.
    """

    q_pregrasp: np.ndarray
    dq_grasp: np.ndarray
    wrist: Pose | None = None
    wrist_delta: np.ndarray | None = None
    object_name: str | None = None
    notes: str | None = None

    def q_grasp(self, eta: float = 1.0) -> np.ndarray:
        """Joint targets q_pregrasp + eta * dq_grasp [rad] (eta = 1: the grasp)."""
        return self.q_pregrasp + eta * self.dq_grasp

    @property
    def fingers(self) -> tuple[str, ...]:
        """Fingers that close (a non-zero dq_grasp), in FINGERS order; all when none do."""
        moving = tuple(
            f for f in FINGERS if np.any(np.abs(self.dq_grasp[list(FINGER_JOINTS[f])]) > 1e-9)
        )
        return moving or FINGERS

    def wrist_at(self, eta: float = 1.0) -> Pose | None:
        """Wrist pose at q_pregrasp + eta * dq_grasp (None without a wrist pose)."""
        if self.wrist is None:
            return None
        if self.wrist_delta is None:
            return self.wrist
        quat = _rotation_to_quat(self.wrist.rotation) + eta * self.wrist_delta[3:]
        return Pose(self.wrist.position + eta * self.wrist_delta[:3], _quat_to_rotation(quat))

    @classmethod
    def from_plan(cls, plan, object_name: str | None = None) -> GraspTarget:
        """The target of a `planning.GraspPlan` (its wrist does not move)."""
        return cls(
            np.array(plan.q_pregrasp, float),
            np.array(plan.dq_grasp, float),
            Pose(np.array(plan.wrist.position, float), np.array(plan.wrist.rotation, float)),
            np.zeros(WRIST_SIZE),
            object_name,
        )


def _quat_to_rotation(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = np.asarray(quat, float) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _rotation_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a rotation matrix."""
    R = np.asarray(R, float)
    t = np.trace(R)
    if t > 0:
        s = 2.0 * math.sqrt(t + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + R[i, i] - R[j, j] - R[k, k], 1e-12))
        q = np.zeros(4)
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q = np.asarray(q, float)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


@lru_cache(maxsize=1)
def _joint_limits() -> tuple[np.ndarray, np.ndarray]:
    from tacdexgrasp.hand.kinematics import HandKinematics

    kin = HandKinematics()
    return kin.lower.copy(), kin.upper.copy()


def _vector(data: dict, key: str, where: str) -> np.ndarray:
    if key not in data:
        raise GraspFileError(f"{where}: missing field {key!r}; it must hold {_SHAPES} numbers")
    value = data[key]
    if not isinstance(value, (list, tuple)) or any(
        isinstance(v, bool) or not isinstance(v, (int, float)) for v in value
    ):
        raise GraspFileError(f"{where}: field {key!r} must be a list of {_SHAPES} numbers")
    vec = np.array(value, dtype=float)
    if vec.size not in (N_JOINTS, WRIST_SIZE + N_JOINTS):
        raise GraspFileError(
            f"{where}: field {key!r} has {vec.size} numbers; valid lengths: {_SHAPES}"
        )
    if not np.all(np.isfinite(vec)):
        raise GraspFileError(f"{where}: field {key!r} holds non-finite numbers")
    big = np.flatnonzero(np.abs(vec) > NUMBER_BOUND)
    if big.size:
        raise GraspFileError(
            f"{where}: field {key!r} number {int(big[0]) + 1} is {vec[big[0]]:g}; every number "
            f"must lie in [-{NUMBER_BOUND:g}, {NUMBER_BOUND:g}] (metres, quaternion parts, "
            "radians)"
        )
    return vec


def _check_limits(q: np.ndarray, label: str, where: str) -> None:
    lower, upper = _joint_limits()
    bad = np.flatnonzero((q < lower - LIMIT_TOLERANCE) | (q > upper + LIMIT_TOLERANCE))
    if bad.size == 0:
        return
    i = int(bad[0])
    hint = ""
    if np.all(q > 1.5):
        hint = " (these look like real-motor angles: the file wants sim angles = real - pi)"
    raise GraspFileError(
        f"{where}: {label} joint {i} ({JOINT_NAMES[i]}) is {q[i]:.3f} rad, outside its range "
        f"[{lower[i]:.3f}, {upper[i]:.3f}] rad{hint}"
    )


def grasp_from_dict(data: Any, where: str = "grasp") -> GraspTarget:
    """Validate a parsed grasp file (see the module docstring); `where` names it in errors."""
    if not isinstance(data, dict):
        raise GraspFileError(f"{where}: must be a JSON object with fields {', '.join(FIELDS)}")
    unknown = sorted(set(data) - set(FIELDS))
    if unknown:
        raise GraspFileError(
            f"{where}: unknown field(s) {', '.join(map(repr, unknown))}; "
            f"valid fields: {', '.join(FIELDS)}"
        )
    if "format" in data and data["format"] != FORMAT:
        raise GraspFileError(f"{where}: field 'format' is {data['format']!r}; expected {FORMAT!r}")
    if "joint_names" in data and (
        not isinstance(data["joint_names"], list) or data["joint_names"] != list(JOINT_NAMES)
    ):
        raise GraspFileError(
            f"{where}: field 'joint_names' must list the LEAP order {', '.join(JOINT_NAMES)}"
        )
    for key in ("object", "notes"):
        if key in data and not isinstance(data[key], str):
            raise GraspFileError(f"{where}: field {key!r} must be a string")
    pre = _vector(data, "q_pregrasp", where)
    delta = _vector(data, "dq_grasp", where)
    if delta.size > pre.size:
        raise GraspFileError(
            f"{where}: field 'dq_grasp' has a wrist part ({delta.size} numbers) but "
            f"'q_pregrasp' has none ({pre.size}); give both {WRIST_SIZE + N_JOINTS} numbers "
            f"or dq_grasp {N_JOINTS}"
        )
    wrist = wrist_delta = None
    if pre.size == WRIST_SIZE + N_JOINTS:
        quat = pre[3:WRIST_SIZE]
        if np.linalg.norm(quat) < 1e-6:
            raise GraspFileError(
                f"{where}: field 'q_pregrasp' numbers 4-7 (quaternion w x y z) are all zero"
            )
        wrist = Pose(pre[:3].copy(), _quat_to_rotation(quat))
        wrist_delta = delta[:WRIST_SIZE].copy() if delta.size > N_JOINTS else np.zeros(7)
        if np.linalg.norm(quat + wrist_delta[3:]) < 1e-6:
            raise GraspFileError(
                f"{where}: field 'dq_grasp' numbers 4-7 cancel the pregrasp quaternion"
            )
    q_pre, dq = pre[-N_JOINTS:].copy(), delta[-N_JOINTS:].copy()
    _check_limits(q_pre, "q_pregrasp", where)
    _check_limits(q_pre + dq, "q_pregrasp + dq_grasp", where)
    return GraspTarget(q_pre, dq, wrist, wrist_delta, data.get("object"), data.get("notes"))


def grasp_to_dict(grasp: GraspTarget) -> dict:
    """The JSON object of a grasp (23-number vectors when it has a wrist pose)."""
    q_pre, dq = list(map(float, grasp.q_pregrasp)), list(map(float, grasp.dq_grasp))
    if grasp.wrist is not None:
        head = list(map(float, grasp.wrist.position)) + list(
            map(float, _rotation_to_quat(grasp.wrist.rotation))
        )
        delta = grasp.wrist_delta if grasp.wrist_delta is not None else np.zeros(WRIST_SIZE)
        q_pre, dq = head + q_pre, list(map(float, delta)) + dq
    out: dict[str, Any] = {
        "format": FORMAT,
        "joint_names": list(JOINT_NAMES),
        "q_pregrasp": q_pre,
        "dq_grasp": dq,
    }
    if grasp.object_name is not None:
        out["object"] = grasp.object_name
    if grasp.notes is not None:
        out["notes"] = grasp.notes
    return out


def load_grasp(path: str | Path) -> GraspTarget:
    """Read and validate a grasp file; GraspFileError says what is wrong."""
    from tacdexgrasp.core.safe_load import read_document

    path = Path(path).expanduser()
    where = f"grasp file {str(path)!r}"
    if not path.is_file():
        raise GraspFileError(f"{where} is not a file" if path.exists() else
                             f"{where} does not exist")
    data = read_document(path, "grasp file", "JSON", error=GraspFileError, where=where)
    return grasp_from_dict(data, where)


def save_grasp(path: str | Path, grasp, object_name: str | None = None) -> Path:
    """Write a GraspTarget or a GraspPlan to `path` as JSON; returns the path."""
    if not isinstance(grasp, GraspTarget):
        grasp = GraspTarget.from_plan(grasp, object_name)
    path = Path(path).expanduser()
    path.write_text(json.dumps(grasp_to_dict(grasp), indent=2) + "\n")
    return path
