"""The hand description: reference points, Pinocchio and MuJoCo agreement, force cap."""

import mujoco
import numpy as np
import pytest

from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS, JOINT_NAMES, PAD_LINKS, TIP_REFERENCE_POINTS
from tacdexgrasp.sim.scene import build_scene
from tacdexgrasp.sim.servo import ServoConfig

pytestmark = pytest.mark.xdist_group("hand_model")  # module fixtures, tests in order


@pytest.fixture(scope="module")
def kin():
    return HandKinematics()


def test_tip_reference_points_at_zero(kin):
    kin.update(np.zeros(16))
    for finger, (local, palm) in TIP_REFERENCE_POINTS.items():
        frame = kin.model.getFrameId(f"{finger}_tip")
        point = kin.data.oMf[frame].act(np.array(local))
        assert np.linalg.norm(point - np.array(palm)) < 0.005, finger


def test_index_pad_centre_matches_tac3d_mount(kin):
    kin.update(np.zeros(16))
    assert np.linalg.norm(kin.pad_pose("index").position - [0.137, 0.008, -0.030]) < 0.003


def random_q(kin, rng):
    return rng.uniform(kin.lower, kin.upper)


def mujoco_hand(wrist_pos, wrist_rot):
    spec = build_scene(ServoConfig(), wrist_pos, wrist_rot)
    model = spec.compile()
    return model, mujoco.MjData(model)


def test_pinocchio_and_mujoco_agree(kin):
    rng = np.random.default_rng(0)
    wrist_pos = np.array([0.1, -0.2, 0.3])
    wrist_rot = mujoco_rot(rng)
    model, data = mujoco_hand(wrist_pos, wrist_rot)
    qadr = [model.joint(n).qposadr[0] for n in JOINT_NAMES]
    vadr = [model.joint(n).dofadr[0] for n in JOINT_NAMES]
    for _ in range(20):
        q = random_q(kin, rng)
        data.qpos[qadr] = q
        mujoco.mj_forward(model, data)
        kin.update(q)
        for finger in FINGERS:
            body = model.body(PAD_LINKS[finger]).id
            pose = kin.pad_pose(finger)
            p_world = wrist_rot @ pose.position + wrist_pos
            assert np.allclose(data.xpos[body], p_world, atol=1e-6)
            assert np.allclose(data.xmat[body].reshape(3, 3), wrist_rot @ pose.rotation, atol=1e-6)
            # Jacobian of a point on the sensing face, off the pad origin
            point_sensor = np.array([0.004, -0.003, 0.0])
            point_palm = pose.to_palm(point_sensor)
            jacp = np.zeros((3, model.nv))
            mujoco.mj_jac(model, data, jacp, None, wrist_rot @ point_palm + wrist_pos, body)
            J_mj = wrist_rot.T @ jacp[:, vadr]
            assert np.allclose(kin.point_jacobian(finger, point_palm), J_mj, atol=1e-6)


def mujoco_rot(rng):
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, quat)
    return R.reshape(3, 3)


def test_jacobian_matches_finite_differences(kin):
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = random_q(kin, rng)
        kin.update(q)
        for finger in FINGERS:
            pose = kin.pad_pose(finger)
            point_sensor = np.array([0.002, 0.005, 0.0])
            J = kin.point_jacobian(finger, pose.to_palm(point_sensor))
            J_fd = np.zeros_like(J)
            h = 1e-6
            for j in range(16):
                dq = np.zeros(16)
                dq[j] = h
                kin.update(q + dq)
                plus = kin.pad_pose(finger).to_palm(point_sensor)
                kin.update(q - dq)
                minus = kin.pad_pose(finger).to_palm(point_sensor)
                J_fd[:, j] = (plus - minus) / (2 * h)
            kin.update(q)
            assert np.allclose(J, J_fd, atol=1e-6), finger
            # only the finger's own joints move its pad
            others = np.setdiff1d(np.arange(16), FINGER_JOINTS[finger])
            assert np.allclose(J[:, others], 0.0)


def test_limits_and_masses_follow_the_reference(kin):
    assert kin.lower[FINGER_JOINTS["index"][1]] == pytest.approx(-0.314)
    assert kin.upper[FINGER_JOINTS["thumb"][1]] == pytest.approx(2.443)
    import pinocchio as pin

    total = sum(inertia.mass for inertia in kin.model.inertias)
    assert total == pytest.approx(0.75, abs=0.05)
    assert isinstance(kin.model, pin.Model)
