"""Read and disturb the simulated object in a compiled scene (rigid body or flex).

`ObjectHandle` finds what `object_builder.add_object` inserted (the body "object", or the
flex "object" and its node bodies) and offers one API for both: pose, velocity, mass,
contact membership, run-time mass and friction changes, external forces, a display mesh.
"""

from __future__ import annotations

import mujoco
import numpy as np

from tacdexgrasp.objects import ObjectSpec
from tacdexgrasp.sim import physics
from tacdexgrasp.sim.object_builder import (
    OBJECT_BASE_NAME,
    OBJECT_NAME,
    mesh_geometry,
    trilinear_weights,
)


def _kabsch(ref: np.ndarray, cur: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Rotation R (3, 3) minimising sum w |R ref_i - cur_i|^2 (both centred)."""
    h = (ref * w[:, None]).T @ cur
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    return vt.T @ np.diag([1.0, 1.0, d]) @ u.T


class ObjectHandle:
    """Access to the scene's object: ids and rest configuration; all state lives in
    (model, data). Keeps a reference to the model it was created from (node masses for
    `apply_force`); pass that same model to the methods.

    Frames: positions [m] and velocities in the world frame; rotations map object-frame
    vectors to world. For a flex the pose is the centroid of its corner nodes and the best-fit
    (Kabsch) rotation of the nodes against their rest configuration.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, spec: ObjectSpec) -> None:
        self.spec = spec
        self._model = model
        self.is_flex = bool(spec.deformable)
        if self.is_flex:
            fid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_FLEX, OBJECT_NAME)
            if fid < 0:
                raise ValueError(f"the model has no flex named {OBJECT_NAME!r} for {spec.name!r}")
            self.flex_id = fid
            adr, num = model.flex_nodeadr[fid], model.flex_nodenum[fid]
            self.node_bodies = np.array(model.flex_nodebodyid[adr : adr + num])
            self.base_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BASE_NAME)
            # Rest node positions in the object (base) frame, centred.
            ref = np.array(model.body_pos[self.node_bodies])
            self._ref_center = ref.mean(axis=0)
            self._ref = ref - self._ref_center
            self._half = np.abs(self._ref).max(axis=0)
            self._node_dofs = np.array(
                [model.jnt_dofadr[model.body_jntadr[b]] for b in self.node_bodies]
            )
            self.body_id = -1
        else:
            bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBJECT_NAME)
            if bid < 0:
                raise ValueError(f"the model has no body named {OBJECT_NAME!r} for {spec.name!r}")
            self.body_id = bid
            self.geom_ids = np.flatnonzero(model.geom_bodyid == bid)
            jnt = model.body_jntadr[bid]
            if jnt < 0 or model.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
                raise ValueError(f"body {OBJECT_NAME!r} has no freejoint")
            self._dof = model.jnt_dofadr[jnt]
            self.flex_id = -1
        self._mesh_local: tuple[np.ndarray, np.ndarray] | None = None

    # --- state -----------------------------------------------------------------------------

    def pose(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,) [m], rotation (3, 3)) of the object frame in the world."""
        if not self.is_flex:
            return data.xpos[self.body_id].copy(), data.xmat[self.body_id].reshape(3, 3).copy()
        x = data.xpos[self.node_bodies]
        c = x.mean(axis=0)
        rot = _kabsch(self._ref, x - c, np.ones(len(x)))
        # The base frame's rest offset (zero when nodes are centred on it).
        return c - rot @ self._ref_center, rot

    def com(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """World position of the centre of mass (3,) [m]."""
        if not self.is_flex:
            return data.xipos[self.body_id].copy()
        m = model.body_mass[self.node_bodies]
        return (m[:, None] * data.xipos[self.node_bodies]).sum(axis=0) / m.sum()

    def velocity(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """(linear (3,) [m/s] of the pose position, angular (3,) [rad/s]), world frame."""
        if not self.is_flex:
            q = data.qvel[self._dof : self._dof + 6]
            rot = data.xmat[self.body_id].reshape(3, 3)
            return q[:3].copy(), rot @ q[3:]
        rb = data.xmat[self.base_body].reshape(3, 3)
        v = np.stack([rb @ data.qvel[d : d + 3] for d in self._node_dofs])
        x = data.xpos[self.node_bodies]
        r = x - x.mean(axis=0)
        vc = v.mean(axis=0)
        # Least squares: v_i - vc = w x r_i = -[r_i]x w.
        a = np.concatenate([-_skew(ri) for ri in r])
        w = np.linalg.lstsq(a, (v - vc).ravel(), rcond=None)[0]
        return vc, w

    def mass(self, model: mujoco.MjModel) -> float:
        """Total object mass in the model [kg] (includes `add_mass`)."""
        if self.is_flex:
            return float(model.body_mass[self.node_bodies].sum())
        return float(model.body_mass[self.body_id])

    def is_object_contact(self, model: mujoco.MjModel, contact) -> bool:
        """True when a contact (an element of data.contact) involves the object."""
        if self.is_flex:
            return bool(contact.flex[0] == self.flex_id or contact.flex[1] == self.flex_id)
        return any(g >= 0 and model.geom_bodyid[g] == self.body_id for g in contact.geom)

    def object_contacts(self, model: mujoco.MjModel, data: mujoco.MjData) -> list[int]:
        """Indices into data.contact of the contacts involving the object."""
        if data.ncon == 0:
            return []
        return np.flatnonzero(self.object_contact_mask(model, data)).tolist()

    def object_contact_mask(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """(ncon,) bool: which of data.contact involve the object (`is_object_contact` of
        each, at once)."""
        contacts = data.contact
        if self.is_flex:
            flex = contacts.flex
            return (flex[:, 0] == self.flex_id) | (flex[:, 1] == self.flex_id)
        geoms = contacts.geom
        valid = geoms >= 0
        bodies = model.geom_bodyid[np.where(valid, geoms, 0)]
        return np.logical_or.reduce((bodies == self.body_id) & valid, axis=1)

    # --- disturbances ----------------------------------------------------------------------

    def add_mass(
        self,
        model: mujoco.MjModel,
        dm: float,
        offset: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        """Add a point mass `dm` [kg] at `offset` [m] (object frame, from the frame origin),
        e.g. rice poured into the cup. Applied at run time to the model: body mass, centre of
        mass and inertia change consistently (parallel-axis theorem); for a flex the mass is
        spread over the corner nodes with trilinear weights. The model's constants that depend
        on mass (invweight0, subtree masses) are recomputed with a scratch MjData; the live
        MjData keeps its state. Negative dm removes mass (the total stays positive).
        """
        o = np.asarray(offset, dtype=float).reshape(3)
        if self.mass(model) + dm <= 0:
            raise ValueError(f"add_mass: dm={dm} kg would leave no mass")
        if self.is_flex:
            half = self._half
            w = trilinear_weights(o - self._ref_center, half)
            signs = np.sign(self._ref)
            for k, b in enumerate(self.node_bodies):
                i, j, l_ = ((signs[k] + 1) // 2).astype(int)
                new = model.body_mass[b] + dm * w[i, j, l_]
                if new <= 0:
                    raise ValueError("add_mass: a flex node would get non-positive mass")
                model.body_mass[b] = new
        else:
            b = self.body_id
            m0 = float(model.body_mass[b])
            c0 = np.array(model.body_ipos[b])
            ri = np.zeros(9)
            mujoco.mju_quat2Mat(ri, model.body_iquat[b])
            ri = ri.reshape(3, 3)
            i0 = ri @ np.diag(model.body_inertia[b]) @ ri.T
            m1 = m0 + dm
            c1 = (m0 * c0 + dm * o) / m1
            inertia = i0 + _point_inertia(m0, c0 - c1) + _point_inertia(dm, o - c1)
            evals, evecs = np.linalg.eigh(inertia)
            if np.linalg.det(evecs) < 0:
                evecs[:, 0] *= -1
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, evecs.ravel())
            model.body_mass[b] = m1
            model.body_ipos[b] = c1
            model.body_inertia[b] = np.maximum(evals, 1e-12)
            model.body_iquat[b] = quat
            model.body_sameframe[b] = mujoco.mjtSameFrame.mjSAMEFRAME_NONE
        mujoco.mj_setConst(model, mujoco.MjData(model))

    def apply_force(self, data: mujoco.MjData, force: np.ndarray, torque=None) -> None:
        """Set an external force (3,) [N] (and optional torque (3,) [N m]) on the object, world
        frame, at its centre of mass, via xfrc_applied. It stays until changed: the caller
        times it and calls `clear_force`. For a flex the force is spread over the nodes in
        proportion to their mass (a uniform acceleration, no squeeze); a torque becomes
        node forces f_i = m_i (alpha x r_i) with alpha chosen to match it."""
        f = np.asarray(force, dtype=float).reshape(3)
        if not self.is_flex:
            data.xfrc_applied[self.body_id, :3] = f
            data.xfrc_applied[self.body_id, 3:] = 0.0 if torque is None else torque
            return
        if torque is None and not f.any():  # the common case in a stepping loop
            data.xfrc_applied[self.node_bodies] = 0.0
            return
        m = np.array(self._model.body_mass[self.node_bodies])
        forces = (m / m.sum())[:, None] * f
        if torque is not None:
            x = data.xipos[self.node_bodies]
            r = x - (m[:, None] * x).sum(axis=0) / m.sum()
            inertia = sum(_point_inertia(mi, ri) for mi, ri in zip(m, r, strict=True))
            alpha = np.linalg.solve(inertia, np.asarray(torque, dtype=float))
            forces += m[:, None] * np.cross(alpha, r)
        data.xfrc_applied[self.node_bodies, :3] = forces
        data.xfrc_applied[self.node_bodies, 3:] = 0.0

    def clear_force(self, data: mujoco.MjData) -> None:
        """Remove any force set by `apply_force`."""
        if self.is_flex:
            data.xfrc_applied[self.node_bodies] = 0.0
        else:
            data.xfrc_applied[self.body_id] = 0.0

    def set_friction(self, model: mujoco.MjModel, mu: float) -> None:
        """Set the object's sliding friction for the run (all its geoms or its flex).

        MuJoCo uses the larger coefficient of the two surfaces in contact, so values below
        physics.HAND_FRICTION cannot take effect and are refused.
        """
        if not physics.HAND_FRICTION <= mu <= 2.0:
            raise ValueError(
                f"friction {mu} out of range; valid {physics.HAND_FRICTION:g}-2 (the hand and "
                "table friction is the floor: MuJoCo takes the larger of the two)"
            )
        if self.is_flex:
            model.flex_friction[self.flex_id, 0] = mu
        else:
            model.geom_friction[self.geom_ids, 0] = mu

    def friction(self, model: mujoco.MjModel) -> float:
        """The object's current sliding friction coefficient."""
        if self.is_flex:
            return float(model.flex_friction[self.flex_id, 0])
        return float(model.geom_friction[self.geom_ids[0], 0])

    # --- display ---------------------------------------------------------------------------

    def surface_mesh(
        self, model: mujoco.MjModel, data: mujoco.MjData
    ) -> tuple[np.ndarray, np.ndarray]:
        """(vertices (N, 3) [m] world, faces (M, 3) int) of the object's surface now."""
        if self.is_flex:
            f = self.flex_id
            vadr, vnum = model.flex_vertadr[f], model.flex_vertnum[f]
            sadr, snum = model.flex_shelldataadr[f], model.flex_shellnum[f]
            verts = np.array(data.flexvert_xpos[vadr : vadr + vnum])
            faces = np.array(model.flex_shell[sadr : sadr + 3 * snum]).reshape(-1, 3)
            return verts, faces
        if self._mesh_local is None:
            self._mesh_local = _local_mesh(self.spec)
        v, faces = self._mesh_local
        pos, rot = self.pose(data)
        return v @ rot.T + pos, faces.copy()


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _point_inertia(m: float, r: np.ndarray) -> np.ndarray:
    """Inertia [kg m^2] of a point mass m at r about the origin."""
    r = np.asarray(r, dtype=float)
    return m * (float(r @ r) * np.eye(3) - np.outer(r, r))


def _local_mesh(obj: ObjectSpec) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh of a rigid object's shape in its object frame."""
    import trimesh

    s = obj.size
    if obj.shape == "box":
        mesh = trimesh.creation.box(extents=s)
    elif obj.shape == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=s[0])
    elif obj.shape in ("cylinder", "capsule"):
        r, length = s
        if obj.shape == "cylinder":
            mesh = trimesh.creation.cylinder(radius=r, height=length, sections=32)
        else:
            mesh = trimesh.creation.capsule(height=length - 2 * r, radius=r, count=[16, 16])
        if obj.axis == "x":
            mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    else:
        return mesh_geometry(obj)
    return np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int64)
