"""The UR wrist over a stand-in with ur-rtde's methods: it follows trajectories within its
speed and workspace limits, stays busy until it has caught up, and stops on the E-stop;
without an arm, the fixed wrist."""

from __future__ import annotations

import time

import numpy as np
import pytest

from tacdexgrasp.backends.fixed_wrist import FixedWrist
from tacdexgrasp.backends.rig_config import ArmConfig, Mount
from tacdexgrasp.backends.rotations import matrix_to_rotvec, rotvec_to_matrix
from tacdexgrasp.backends.ur_arm import ArmError, URWrist, limit_step
from tacdexgrasp.core.trajectories import Hold, Pose, Waypoints
from tacdexgrasp.emulators.ur_standin import RTDEStandIn

START = np.array([0.1, 0.0, 0.3])


def make_arm(**fields) -> tuple[URWrist, RTDEStandIn]:
    values = dict(type="ur", host="stand-in", max_speed=0.2, max_rate=1.0, servo_rate_hz=100.0)
    values.update(fields)
    standin = RTDEStandIn(pose=(*START, 0.0, 0.0, 0.0), tau=0.01)
    return URWrist(ArmConfig(**values), standin, standin).start(), standin


def servo_targets(standin: RTDEStandIn) -> np.ndarray:
    return np.array([args[0] for name, args in standin.calls if name == "servoL"])


def wait_idle(arm: URWrist, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while arm.busy and time.monotonic() < end:
        time.sleep(0.01)
    return not arm.busy


def test_rotation_vectors():
    rng = np.random.default_rng(0)
    for _ in range(200):
        v = rng.normal(size=3)
        v *= rng.uniform(0.0, np.pi) / np.linalg.norm(v)
        R = rotvec_to_matrix(v)
        assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
        assert np.allclose(rotvec_to_matrix(matrix_to_rotvec(R)), R, atol=1e-9)
    goal = Pose(np.ones(3), rotvec_to_matrix([0.0, 0.0, 1.0]))
    step = limit_step(Pose(np.zeros(3), np.eye(3)), goal, 0.01, 0.1)
    assert np.linalg.norm(step.position) == pytest.approx(0.01)
    assert np.linalg.norm(matrix_to_rotvec(step.rotation)) == pytest.approx(0.1)


def test_the_arm_follows_within_its_speed_limit_and_stays_busy_until_there():
    arm, standin = make_arm()
    try:
        goal = Pose(START + [0.0, 0.1, 0.0], rotvec_to_matrix([0.0, 0.0, 0.2]))
        arm.follow(Waypoints([arm.commanded_pose(), goal], [0.1]))  # asks 1 m/s
        time.sleep(0.2)
        assert arm.busy  # the trajectory is over, the arm is not there yet
        assert wait_idle(arm, 3.0)
        targets = servo_targets(standin)
        steps = np.linalg.norm(np.diff(targets[:, :3], axis=0), axis=1)
        assert steps.max() <= 0.2 / 100 * 2 + 1e-9  # max_speed per (measured) cycle
        assert np.allclose(targets[-1][:3], goal.position, atol=1e-4)
        assert np.allclose(rotvec_to_matrix(targets[-1][3:]), goal.rotation, atol=1e-3)
        time.sleep(0.1)  # the arm settles on its last target
        state = arm.state()
        assert np.allclose(state.position, goal.position, atol=1e-3)
        assert np.allclose(arm.commanded_pose().position, goal.position, atol=1e-4)
    finally:
        arm.close()


def test_the_workspace_box_clips_the_palm():
    arm, standin = make_arm(max_speed=1.0, workspace_max=(0.6, 0.6, 0.35))
    try:
        arm.command_pose(START + [0.0, 0.0, 0.2], np.eye(3))
        assert wait_idle(arm, 3.0)
        assert servo_targets(standin)[:, 2].max() <= 0.35 + 1e-9 and arm.clipped > 0
    finally:
        arm.close()


def test_the_estop_stops_the_arm_until_rearmed():
    arm, standin = make_arm()
    try:
        arm.command_pose(START + [0.2, 0.0, 0.0], np.eye(3))
        time.sleep(0.1)
        arm.stop()
        assert ("servoStop", (0.5,)) in standin.calls
        n = len(servo_targets(standin))
        time.sleep(0.1)
        assert len(servo_targets(standin)) == n and not arm.busy
        held = arm.commanded_pose().position
        assert held[0] < START[0] + 0.2 - 0.05  # it stopped on the way
        arm.rearm()
        arm.command_pose(START, np.eye(3))
        assert wait_idle(arm, 3.0) and len(servo_targets(standin)) > n
    finally:
        arm.close()


def test_a_lost_connection_is_a_fault_that_stops_the_arm():
    arm, standin = make_arm()
    try:
        arm.command_pose(START + [0.1, 0.0, 0.0], np.eye(3))
        time.sleep(0.05)
        standin.fail()
        end = time.monotonic() + 2.0
        while arm.fault is None and time.monotonic() < end:
            time.sleep(0.01)
        assert arm.fault is not None and "UR arm" in arm.fault
        assert "stopped answering" in arm.fault or "disconnected" in arm.fault
        with pytest.raises(ArmError, match="after a fault"):
            arm.rearm()
    finally:
        arm.close()


def test_the_fixed_wrist_reports_its_pose_and_keeps_the_episode_timing():
    clock = [0.0]
    wrist = FixedWrist(Mount((0.0, 0.1, 0.3), (0.0, 0.0, np.pi / 2)), lambda: clock[0])
    state = wrist.state()
    assert np.allclose(state.position, [0.0, 0.1, 0.3]) and np.allclose(state.velocity, 0.0)
    assert np.allclose(state.rotation @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    wrist.follow(Hold(Pose(np.zeros(3), np.eye(3)), 2.0))
    assert wrist.busy and np.allclose(wrist.commanded_pose().position, [0.0, 0.1, 0.3])
    clock[0] = 2.5
    assert not wrist.busy
