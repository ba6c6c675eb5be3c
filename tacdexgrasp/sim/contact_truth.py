"""Ground truth from the simulator: the forces the whole hand applies to the object."""

from __future__ import annotations

import mujoco
import numpy as np

from tacdexgrasp.sim.object_state import ObjectHandle


class HandObjectForces:
    """Sum of |contact force| between any hand geom and the object [N] (pads and links)."""

    def __init__(self, model: mujoco.MjModel, obj: ObjectHandle):
        palm = model.body("palm").id
        self._hand_geoms = set(np.flatnonzero(model.body_rootid[model.geom_bodyid] == palm))
        self._obj = obj
        self._f = np.zeros(6)

    def total(self, model: mujoco.MjModel, data: mujoco.MjData) -> float:
        total = 0.0
        for i in self._obj.object_contacts(model, data):
            con = data.contact[i]
            if int(con.geom[0]) in self._hand_geoms or int(con.geom[1]) in self._hand_geoms:
                mujoco.mj_contactForce(model, data, i, self._f)
                total += float(np.linalg.norm(self._f[:3]))
        return total

    def touches_table(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        """Whether the object touches the table."""
        table = model.geom("table_top").id
        for i in self._obj.object_contacts(model, data):
            con = data.contact[i]
            if table in (int(con.geom[0]), int(con.geom[1])):
                return True
        return False
