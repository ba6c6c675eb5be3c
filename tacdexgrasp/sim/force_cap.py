"""Measure how hard a fingertip can press: the servo torque cap seen at the pad.

A fixed block is placed against the pad in a given pose; the finger is then commanded into
it along the pad normal (a linearised joint-space offset, J^+ n depth) and the sensed normal
force is read once it settles.
"""

from __future__ import annotations

import mujoco
import numpy as np

from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS, JOINT_NAMES
from tacdexgrasp.sim.scene import build_scene
from tacdexgrasp.sim.servo import ServoConfig
from tacdexgrasp.sim.tactile import TactileConfig, TaxelSynthesizer
from tacdexgrasp.sim.xc330 import ServoDraw, XC330Config, XC330Drive, xc330_actuators

TYPICAL_POSES: dict[str, list[tuple[float, float, float, float]]] = {
    "index": [(0.0, 0.7, 0.6, 0.5), (0.0, 0.9, 0.4, 0.3), (0.1, 0.5, 0.8, 0.6)],
    "thumb": [(1.2, 0.6, 0.3, 0.3), (1.0, 0.8, 0.2, 0.4), (1.4, 0.4, 0.4, 0.2)],
}
"""Finger joint angles [rad] (that finger's joints in LEAP order) of grasp-like poses."""


def press_scene(finger: str, pose, servo: ServoConfig | None = None, friction: float = 0.0,
                block_offset=(0.0, 0.0), motors: XC330Config | None = None):  # fmt: skip
    """A hand with `finger` in `pose` touching a fixed block aligned with its pad.

    block_offset shifts the block in the pad plane [m]; motors: XC330 torque motors instead
    of position servos (drive them with XC330Drive). Returns (model, data, q, J, normal)
    with the pad-normal direction and the finger's pad Jacobian (palm = world rotation).
    """
    kin = HandKinematics()
    q = np.zeros(len(JOINT_NAMES))
    joints = list(FINGER_JOINTS[finger])
    q[joints] = pose
    kin.update(q)
    pad = kin.pad_pose(finger)
    wrist = np.array([0.0, 0.0, 0.3])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, pad.rotation.reshape(9))
    shift = pad.rotation[:, 0] * block_offset[0] + pad.rotation[:, 1] * block_offset[1]

    def add_block(spec):
        centre = wrist + pad.position + pad.rotation[:, 2] * 0.0101 + shift
        block = spec.worldbody.add_body(name="block", pos=centre, quat=quat)
        block.add_geom(
            name="block", type=mujoco.mjtGeom.mjGEOM_BOX, size=(0.03, 0.03, 0.01),
            friction=(friction, 0.005, 0.0001),
        )  # fmt: skip

    spec = build_scene(servo or ServoConfig(), wrist, np.eye(3), add_block)
    if motors is not None:
        xc330_actuators(spec, motors)
    model = spec.compile()
    data = mujoco.MjData(model)
    qadr = [model.joint(n).qposadr[0] for n in JOINT_NAMES]
    data.qpos[qadr] = q
    data.ctrl[:] = q
    mujoco.mj_forward(model, data)
    J = kin.point_jacobian(finger, pad.position)[:, joints]
    return model, data, q, J, pad.rotation[:, 2]


def press_target(finger: str, q, J, normal, depth: float) -> np.ndarray:
    """Joint targets that push the pad `depth` [m] along `normal` (linearised)."""
    target = np.array(q, float)
    target[list(FINGER_JOINTS[finger])] += np.linalg.pinv(J) @ (normal * depth)
    return target


def fingertip_force_cap(
    finger: str, pose, servo: ServoConfig | None = None, depth: float = 0.03, settle: float = 1.5
) -> float:
    """Normal force [N] the pad reaches when commanded `depth` [m] into the block."""
    model, data, q, J, normal = press_scene(finger, pose, servo)
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    data.ctrl[:] = np.clip(press_target(finger, q, J, normal, depth), lo, hi)
    for _ in range(int(settle / model.opt.timestep)):
        mujoco.mj_step(model, data)
    reading = TaxelSynthesizer(model, TactileConfig()).readings(model, data)[finger]
    return reading.normal_force


def xc330_fingertip_force_cap(
    finger: str, pose, config: XC330Config | None = None, depth: float = 0.03, settle: float = 1.5
) -> tuple[float, XC330Drive]:
    """Normal force [N] the pad reaches on nominal XC330s commanded `depth` [m] into the
    block, and the drive (its motor torques at the end)."""
    config = config or XC330Config()
    model, data, q, J, normal = press_scene(finger, pose, motors=config)
    drive = XC330Drive(model, config, ServoDraw.nominal(config))
    drive.reset(data)
    limits = model.jnt_range[[model.joint(n).id for n in JOINT_NAMES]]
    drive.set_goal(np.clip(press_target(finger, q, J, normal, depth), *limits.T))
    for _ in range(int(settle / model.opt.timestep)):
        drive.actuate()
        mujoco.mj_step(model, data)
    reading = TaxelSynthesizer(model, TactileConfig()).readings(model, data)[finger]
    return reading.normal_force, drive
