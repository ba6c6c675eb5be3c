"""Test scene shared by the object and physics tests: a table, an object, and optionally two
box pads on slide joints squeezing it across its y axis (force actuators: ctrl = inward force
[N] per pad), all with the project's shared physics settings."""

import mujoco

from tacdexgrasp.objects import ObjectSpec
from tacdexgrasp.sim import physics
from tacdexgrasp.sim.object_builder import add_object
from tacdexgrasp.sim.object_state import ObjectHandle

PAD_HALF = (0.01, 0.0025, 0.01)
"""Pad half sizes [m]: 20 mm along x and z, 5 mm thick along y (the squeeze axis)."""


def table_scene(
    obj: ObjectSpec,
    position=(0.0, 0.0, 0.0),
    yaw: float = 0.0,
    pads: bool = False,
    pad_x: float = 0.0,
    gap: float = 0.001,
    noslip_iterations: int | None = None,
):
    """(model, data, ObjectHandle) of the scene; pads start `gap` [m] off the object."""
    spec = mujoco.MjSpec()
    physics.apply_options(spec)
    if noslip_iterations is not None:
        spec.option.noslip_iterations = noslip_iterations
    spec.worldbody.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.3, 0.3, 0.02],
        pos=[0, 0, -0.02],
        friction=[physics.HAND_FRICTION, 0.005, 0.0001],
        condim=physics.CONTACT_CONDIM,
    )
    add_object(spec, obj, position, yaw)
    if pads:
        w, h = obj.extents[1], obj.height
        for s in (1, -1):
            body = spec.worldbody.add_body(
                name=f"pad{s}", pos=[pad_x, s * (w / 2 + PAD_HALF[1] + gap), h / 2]
            )
            joint = body.add_joint(
                name=f"slide{s}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, -s, 0]
            )
            joint.damping[0] = 1.0
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=list(PAD_HALF),
                mass=0.02,
                friction=[physics.HAND_FRICTION, 0.005, 0.0001],
                condim=physics.CONTACT_CONDIM,
            )
            act = spec.add_actuator(name=f"squeeze{s}", target=f"slide{s}")
            act.trntype = mujoco.mjtTrn.mjTRN_JOINT
            act.gainprm[0] = 1.0  # ctrl = pad force [N], pushing inward
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data, ObjectHandle(model, data, obj)
