"""Insert an `ObjectSpec` into a MuJoCo scene spec, resting on a table top.

Rigid objects become one body named "object" with a freejoint ("object_free") and one geom
("object_geom") carrying the object's friction, the shape's inertia and the centre of mass
shifted by `com_offset` (explicit inertial: the geom's own density is not used).

Deformable objects become a MuJoCo flex named "object" (dim 3, `dof="trilinear"`: eight
corner nodes that carry all the mass, a finer vertex grid for collision and display) under a
static frame body "object_base". The trilinear flex is corotational linear elastic (Young's
modulus `stiffness`), cheap and stable with the Euler integrator at 1 ms.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from tacdexgrasp.objects import ObjectSpec
from tacdexgrasp.objects.mesh_file import MeshProps, mesh_props, mesh_scale
from tacdexgrasp.sim import physics

OBJECT_NAME = "object"
"""Name of the rigid object's body and of the deformable object's flex."""

OBJECT_BASE_NAME = "object_base"
"""Static frame body that holds a deformable object's nodes (its rest pose)."""

TORSIONAL_FRICTION = 0.005
"""Torsional friction coefficient [m] (used only if condim >= 4)."""

ROLLING_FRICTION = 0.0001
"""Rolling friction coefficient [m] (used only if condim = 6)."""

FLEX_RADIUS = 0.001
"""Collision radius of the flex vertices and elements [m]; the outer surface is the spec's
size (the nodes sit this far inside it)."""

FLEX_COUNT = {"box": (3, 3, 3), "sphere": (6, 6, 6)}
"""Flex vertex grid per shape. Contacts scale with the vertices on a face: 3x3x3 keeps a
table-resting box at about 25 contacts. A sphere's count is even: with an odd one a single
vertex sits at its bottom pole and the ball balances on it, then tips onto a face by itself
(5x5x5: it rolled 7 mm about 1.5 s after the scene started, with nothing touching it); an even
one puts four vertices of a face at the bottom, and it rests."""

FLEX_POISSON = 0.3
"""Poisson ratio of the deformables."""

FLEX_DAMPING = 1.0e-3
"""Stiffness-proportional (Rayleigh) damping of the flex [s]. It is integrated explicitly,
so much larger values destabilise light, stiff bodies at 1 ms."""

FLEX_SOLREF = (0.005, 1.0)
"""Contact solref (time constant [s], damping ratio) on the flex side. The flex nodes are
light (a few grams), so MuJoCo's mass-scaled default (0.02 s) would let a 2.5 N pinch sink
pads several mm into the surface; this stiffer value (mixed with the other geom's) keeps
most of a pinch's dent elastic. Above 2 * timestep, so still stable."""


def add_object(
    world: mujoco.MjSpec,
    obj: ObjectSpec,
    position: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 0.0),
    yaw: float = 0.0,
) -> None:
    """Insert `obj` into `world` resting on a surface: its bottom at `position` [m] (x, y,
    table-top z), rotated by `yaw` [rad] about the world z axis.

    Raises ValueError if the scene already holds an object.
    """
    pos = np.asarray(position, dtype=float).reshape(3)
    for name in (OBJECT_NAME, OBJECT_BASE_NAME):
        if world.body(name) is not None:
            raise ValueError(f"the scene already has a body named {name!r}: one object per scene")
    quat = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    if obj.deformable:
        _add_flex(world, obj, pos, quat)
    else:
        _add_rigid(world, obj, pos, quat)


def _friction(mu: float) -> list[float]:
    return [mu, TORSIONAL_FRICTION, ROLLING_FRICTION]


def _axis_quat(obj: ObjectSpec) -> list[float]:
    """Orientation of a MuJoCo cylinder/capsule (local z axis) along the object's axis."""
    if obj.axis == "x":
        return [math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0]
    return [1.0, 0.0, 0.0, 0.0]


def shape_inertia(obj: ObjectSpec) -> np.ndarray:
    """Inertia (3, 3) [kg m^2] of the uniform-density shape about its centroid, object frame.

    The centre of mass of `obj` is the centroid shifted by com_offset; the builder keeps this
    central inertia about the shifted centre (a mass distribution slightly denser on one side).
    """
    m = obj.mass
    s = obj.size
    if obj.shape == "box":
        a, b, c = s
        diag = m / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
        return np.diag(diag)
    if obj.shape == "sphere":
        return np.eye(3) * 0.4 * m * s[0] ** 2
    if obj.shape == "mesh":
        return _mesh(obj).unit_inertia * m
    r, length = s
    if obj.shape == "cylinder":
        i_ax = 0.5 * m * r * r
        i_perp = m * (3 * r * r + length * length) / 12.0
    else:  # capsule: cylinder of length h and two hemispheres
        h = length - 2 * r
        v_cyl, v_sph = math.pi * r * r * h, 4.0 / 3.0 * math.pi * r**3
        mc, ms = m * v_cyl / (v_cyl + v_sph), m * v_sph / (v_cyl + v_sph)
        i_ax = mc * r * r / 2 + ms * 0.4 * r * r
        i_perp = mc * (h * h / 12 + r * r / 4) + ms * (0.4 * r * r + h * h / 4 + 3 * h * r / 8)
    diag = [i_ax, i_perp, i_perp] if obj.axis == "x" else [i_perp, i_perp, i_ax]
    return np.diag(diag)


def mesh_extents(obj: ObjectSpec) -> tuple[float, float, float]:
    """Full bounding-box extents [m] of a mesh object after scaling."""
    ext = _mesh(obj).extents
    return (float(ext[0]), float(ext[1]), float(ext[2]))


def mesh_geometry(obj: ObjectSpec) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (N, 3) [m], faces (M, 3)) of a mesh object in its object frame (scaled,
    centred on its bounding box)."""
    props = _mesh(obj)
    return np.array(props.vertices, dtype=float), np.array(props.faces, dtype=np.int64)


def shape_centroid(obj: ObjectSpec) -> np.ndarray:
    """Centroid (3,) [m] of the uniform-density shape in the object frame (0 but for meshes)."""
    if obj.shape == "mesh":
        return _mesh(obj).centroid.copy()
    return np.zeros(3)


def _mesh(obj: ObjectSpec) -> MeshProps:
    return mesh_props(obj.mesh_path, mesh_scale(obj.size))


def _add_rigid(world: mujoco.MjSpec, obj: ObjectSpec, pos: np.ndarray, quat: list[float]) -> None:
    extents = obj.extents
    body = world.worldbody.add_body(
        name=OBJECT_NAME, pos=[pos[0], pos[1], pos[2] + 0.5 * extents[2]], quat=quat
    )
    body.add_freejoint(name=f"{OBJECT_NAME}_free")
    geom = dict(
        name=f"{OBJECT_NAME}_geom",
        friction=_friction(obj.friction),
        condim=physics.CONTACT_CONDIM,
        rgba=list(obj.color),
        density=0.0,
    )
    if obj.shape == "box":
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.5 * s for s in obj.size], **geom)
    elif obj.shape == "sphere":
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[obj.size[0], 0, 0], **geom)
    elif obj.shape == "cylinder":
        r, length = obj.size
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[r, 0.5 * length, 0],
            quat=_axis_quat(obj), **geom,
        )  # fmt: skip
    elif obj.shape == "capsule":
        r, length = obj.size
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[r, 0.5 * length - r, 0],
            quat=_axis_quat(obj), **geom,
        )  # fmt: skip
    else:
        verts, faces = _mesh(obj).vertices, _mesh(obj).faces
        world.add_mesh(
            name=f"{OBJECT_NAME}_mesh",
            uservert=verts.ravel().tolist(),
            userface=faces.ravel().astype(int).tolist(),
        )
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"{OBJECT_NAME}_mesh", **geom)
    inertia = shape_inertia(obj)
    body.explicitinertial = True
    body.simple = False  # add_mass moves the inertial frame at run time
    body.mass = obj.mass
    body.ipos = shape_centroid(obj) + np.asarray(obj.com_offset)
    body.fullinertia = [
        inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]
    ]  # fmt: skip


def trilinear_weights(offset: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Weights (2, 2, 2), summing to 1, of eight box corners at +-half [m] whose weighted
    mean is `offset` [m] (index 0 = negative side on each axis)."""
    t = 0.5 + 0.5 * np.asarray(offset, dtype=float) / np.asarray(half, dtype=float)
    if np.any(t < 0) or np.any(t > 1):
        raise ValueError(f"offset {tuple(offset)} [m] lies outside the corners +-{tuple(half)}")
    wx, wy, wz = (np.array([1 - ti, ti]) for ti in t)
    return wx[:, None, None] * wy[None, :, None] * wz[None, None, :]


def _add_flex(world: mujoco.MjSpec, obj: ObjectSpec, pos: np.ndarray, quat: list[float]) -> None:
    extents = np.asarray(obj.extents)
    base = world.worldbody.add_body(
        name=OBJECT_BASE_NAME, pos=[pos[0], pos[1], pos[2] + 0.5 * extents[2]], quat=quat
    )
    count = FLEX_COUNT[obj.shape]
    inner = extents - 2 * FLEX_RADIUS
    spacing = inner / (np.asarray(count) - 1)
    flex = base.make_flex(
        OBJECT_NAME,
        type="box" if obj.shape == "box" else "ellipsoid",
        dim=3,
        dof="trilinear",
        count=list(count),
        spacing=spacing.tolist(),
        radius=FLEX_RADIUS,
        mass=obj.mass,
    )
    flex.young = obj.stiffness
    flex.poisson = FLEX_POISSON
    flex.damping = FLEX_DAMPING
    flex.friction = _friction(obj.friction)
    flex.condim = physics.CONTACT_CONDIM
    flex.solref = list(FLEX_SOLREF)
    flex.rgba = list(obj.color)
    flex.selfcollide = mujoco.mjtFlexSelf.mjFLEXSELF_NONE
    # The eight corner nodes carry the mass: trilinear weights put the COM at com_offset.
    weights = trilinear_weights(np.asarray(obj.com_offset), 0.5 * inner)
    for i in range(2):
        for j in range(2):
            for k in range(2):
                node = world.body(f"{OBJECT_NAME}_{i}_{j}_{k}")
                if node is None:
                    raise RuntimeError("MuJoCo's trilinear flex did not create the corner nodes")
                node.mass = obj.mass * float(weights[i, j, k])
