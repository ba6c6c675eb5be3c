"""Ground truth of the simulated rig (implements hardware.GroundTruth).

Contact forces between the hand and the object are read from MuJoCo and grouped by the part
of the hand that applies them: each finger (all its links, pad included) and the palm.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.sim.object_state import ObjectHandle

HAND_PARTS = (*FINGERS, "palm")
"""The groups `finger_forces` reports, in this order."""

_FEW_CONTACTS = 24
"""Up to this many contacts `part_forces` and `touches_table` go through them in Python
(cheaper than numpy's calls for a few; the same contacts, the same sums in the same order)."""

_FINGER_BODY_PREFIX = {"thumb": "thumb_", "index": "index_", "middle": "middle_", "ring": "ring_"}


class SimGroundTruth:
    """True object state and hand-object forces of one SimRig, and object disturbances."""

    def __init__(self, rig) -> None:
        self._rig = rig
        model: mujoco.MjModel = rig.model
        self._obj: ObjectHandle = rig.object
        palm = model.body("palm").id
        self._part_of_geom: dict[int, int] = {}
        for g in range(model.ngeom):
            body = int(model.geom_bodyid[g])
            if model.body_rootid[body] != palm:
                continue
            name = model.body(body).name
            prefixes = [k for k, f in enumerate(FINGERS) if name.startswith(_FINGER_BODY_PREFIX[f])]
            self._part_of_geom[g] = prefixes[0] if prefixes else len(FINGERS)
        self._part_table = np.full(model.ngeom + 1, -1, dtype=np.intp)
        """Per geom id (and -1, a flex side, last): its HAND_PARTS index, -1 if none."""
        for g, part in self._part_of_geom.items():
            self._part_table[g] = part
        self._table = model.geom("table_top").id
        self._f = np.zeros(6)
        self._f3 = self._f[:3]  # its force part, a view
        self._part_of = dict(self._part_of_geom)  # geom id -> HAND_PARTS index, for lookups

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self._obj.pose(self._rig.data)

    def object_mass(self) -> float:
        return float(self._obj.mass(self._rig.model))

    def object_friction(self) -> float:
        return float(self._obj.friction(self._rig.model))

    def object_com(self) -> np.ndarray | None:
        """(3,) [m] the rigid object's centre of mass in the world; None for a flex."""
        if self._obj.is_flex:
            return None
        return np.array(self._rig.data.xipos[self._obj.body_id], float)

    def part_forces(self) -> np.ndarray:
        """(5,) [N] summed |contact force| on the object per hand part, in HAND_PARTS order."""
        model, data = self._rig.model, self._rig.data
        out = np.zeros(len(HAND_PARTS))
        if data.ncon == 0:
            return out
        f, v, contact_force, sqrt = self._f, self._f3, mujoco.mj_contactForce, math.sqrt
        few = self._few_object_contacts(model, data)
        if few is not None:  # in Python: the same contacts in the same order, the same sums
            table, sums = self._part_of, [0.0] * len(HAND_PARTS)
            for i, a, b in few:
                k = table.get(a, -1)
                k = k if k >= 0 else table.get(b, -1)
                if k >= 0:
                    contact_force(model, data, i, f)
                    sums[k] += sqrt(v.dot(v))  # np.linalg.norm, exactly
            return np.array(sums)
        geoms = data.contact.geom
        # the part of each contact: its first geom's, else its second's (-1: none; geom -1, a
        # flex side, indexes the table's last entry, none)
        parts = self._part_table[geoms]
        part = np.where(parts[:, 0] >= 0, parts[:, 0], parts[:, 1])
        mine = np.flatnonzero(self._obj.object_contact_mask(model, data) & (part >= 0))
        for i, k in zip(mine.tolist(), part[mine].tolist(), strict=True):
            contact_force(model, data, i, f)
            out[k] += sqrt(v.dot(v))  # np.linalg.norm, exactly
        return out

    def finger_forces(self) -> dict[str, float]:
        return dict(zip(HAND_PARTS, self.part_forces().tolist(), strict=True))

    def touches_table(self) -> bool:
        model, data = self._rig.model, self._rig.data
        if data.ncon == 0:
            return False
        few = self._few_object_contacts(model, data)
        if few is not None:
            t = self._table
            return any(a == t or b == t for _, a, b in few)
        geoms = data.contact.geom
        table = (geoms[:, 0] == self._table) | (geoms[:, 1] == self._table)
        return bool((table & self._obj.object_contact_mask(model, data)).any())

    def _few_object_contacts(self, model, data) -> list[tuple[int, int, int]] | None:
        """(index, geom 1, geom 2) of each contact with the rigid object, in data.contact's
        order (`ObjectHandle.object_contact_mask`'s test, in Python), when there are at most
        `_FEW_CONTACTS` contacts in all; None for more, or a flex object (numpy's turn)."""
        if self._obj.is_flex or data.ncon > _FEW_CONTACTS:
            return None
        body, bodies = self._obj.body_id, model.geom_bodyid
        return [(i, a, b) for i, (a, b) in enumerate(data.contact.geom.tolist())
                if (a >= 0 and bodies[a] == body) or (b >= 0 and bodies[b] == body)]

    def add_mass(self, dm: float) -> None:
        self._rig.add_mass(dm)

    def push(self, force, duration: float) -> None:
        self._rig.push(force, duration)

    def surface_mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """The object's current surface: world vertices (k, 3) [m] and faces (l, 3)."""
        return self._obj.surface_mesh(self._rig.model, self._rig.data)
