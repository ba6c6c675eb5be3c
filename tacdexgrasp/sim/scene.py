"""The MuJoCo scene: the LEAP hand from its URDF on a wrist mount, a table and an object.

The hand description is the project's URDF; what MuJoCo needs beyond it (servos, contact
settings, the wrist weld, sensors) is added here through MjSpec.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from tacdexgrasp.hand.leap_hand import (
    FINGER_JOINTS,
    JOINT_NAMES,
    PAD_LINKS,
    PAD_SIZE,
    PAD_THICKNESS,
    URDF_PATH,
)
from tacdexgrasp.sim import physics
from tacdexgrasp.sim.servo import ServoConfig

HAND_CONTYPE, HAND_CONAFFINITY = 1, 2
"""Hand geoms collide with the table and the object but not with each other."""

TABLE_TOP_Z = 0.0
"""Height of the table surface [m]."""

WRIST_WELD_TIMECONST = 0.004
"""Stiffness of the weld that makes the hand follow the wrist mount [s]."""

PAD_DOME = True
"""Model each pad's elastomer as a dome (an ellipsoid inside the URDF's pad box, radius of
curvature about 33 mm at the centre) rather than a flat box: a slightly tilted flat box
touches with one edge, 10 mm off centre, a dome still near its centre, as the real gel."""

PALM_SITE = "palm_site"
ACCEL_SENSOR = "palm_linacc"


def build_scene(
    servo: ServoConfig,
    wrist_position: np.ndarray,
    wrist_rotation: np.ndarray,
    add_object: Callable[[mujoco.MjSpec], None] | None = None,
) -> mujoco.MjSpec:
    """Scene spec with the hand at the given wrist pose [m], world-from-palm rotation (3, 3)."""
    spec = mujoco.MjSpec.from_file(str(URDF_PATH))
    spec.compiler.fusestatic = False
    spec.modelname = "tacdexgrasp_rig"
    physics.apply_options(spec)
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480

    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.asarray(wrist_rotation, float).reshape(9))
    palm = spec.body("palm")
    palm.pos = np.asarray(wrist_position, float)
    palm.quat = quat
    palm.add_freejoint(name="wrist_free")
    palm.add_site(name=PALM_SITE, pos=(0, 0, 0))
    for geom in spec.geoms:
        geom.contype, geom.conaffinity = HAND_CONTYPE, HAND_CONAFFINITY
        geom.friction = (physics.HAND_FRICTION, 0.005, 0.0001)
        geom.condim = physics.CONTACT_CONDIM
    for f, link in PAD_LINKS.items():
        pad = spec.body(link).geoms[0]
        pad.name = f"{f}_pad_geom"
        pad.rgba = (0.85, 0.55, 0.15, 1.0)
        if PAD_DOME:
            # the gel dome: an ellipsoid filling the pad box, its pole on the sensing surface
            half = PAD_SIZE / 2
            pad.type = mujoco.mjtGeom.mjGEOM_ELLIPSOID
            pad.size = (half, half, PAD_THICKNESS / 2)

    for name in JOINT_NAMES:
        joint = spec.joint(name)
        joint.armature = servo.armature
        joint.damping = (servo.damping, 0.0, 0.0)
    abduction = {JOINT_NAMES[FINGER_JOINTS[f][0]] for f in ("index", "middle", "ring")}
    for name in JOINT_NAMES:
        scale = servo.abduction_scale if name in abduction else 1.0
        act = spec.add_actuator(name=f"{name}_servo", target=name)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_position(kp=servo.kp * scale, kv=servo.kd * scale)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = (-servo.torque_cap, servo.torque_cap)
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint = spec.joint(name)
        act.ctrlrange = tuple(joint.range)

    target = spec.worldbody.add_body(name="wrist_target", mocap=True)
    target.pos = palm.pos
    target.quat = quat
    weld = spec.add_equality(name="wrist_weld", type=mujoco.mjtEq.mjEQ_WELD)
    weld.objtype = mujoco.mjtObj.mjOBJ_BODY
    weld.name1 = "palm"
    weld.name2 = "wrist_target"
    weld.solref = (WRIST_WELD_TIMECONST, 1.0)
    data = np.array(weld.data)
    data[:10] = 0.0  # anchor at the palm origin; relative pose taken from the initial pose
    weld.data = data
    spec.add_sensor(
        name=ACCEL_SENSOR,
        type=mujoco.mjtSensor.mjSENS_FRAMELINACC,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname=PALM_SITE,
    )

    table = spec.worldbody.add_body(name="table", pos=(0.0, 0.0, TABLE_TOP_Z - 0.02))
    table.add_geom(
        name="table_top",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=(0.35, 0.35, 0.02),
        friction=(physics.HAND_FRICTION, 0.005, 0.0001),
        rgba=(0.55, 0.45, 0.35, 1.0),
    )
    spec.worldbody.add_light(pos=(0, 0, 1.5), dir=(0, 0, -1))
    if add_object is not None:
        add_object(spec)
    return spec
