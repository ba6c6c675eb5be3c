"""Wrist trajectories: the closed-form rotation interpolation of Waypoints."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from tacdexgrasp.core.trajectories import Pose, Waypoints, min_jerk, rotation_exp, rotation_log


@pytest.mark.parametrize("seed", range(5))
def test_waypoints_rotate_as_a_slerp(seed):
    rng = np.random.default_rng(seed)
    A, B = Rotation.random(2, random_state=seed).as_matrix()
    path = Waypoints([Pose(np.zeros(3), A), Pose(rng.normal(size=3), B)], [2.0])
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix([A, B]))
    for t in np.linspace(0.0, 2.0, 9):
        expected = slerp([min_jerk(t / 2.0)]).as_matrix()[0]
        np.testing.assert_allclose(path.pose(t).rotation, expected, atol=1e-9)


@pytest.mark.parametrize("angle", [0.0, 1e-10, 0.3, np.pi / 2, np.pi - 1e-7, np.pi])
def test_rotation_log_inverts_exp(angle):
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    R = rotation_exp(angle * axis)
    np.testing.assert_allclose(rotation_exp(rotation_log(R)), R, atol=1e-7)
    assert np.linalg.norm(rotation_log(R)) == pytest.approx(angle, abs=1e-7)


def test_a_paused_trajectory_holds_its_pose_and_goes_on_from_there():
    from tacdexgrasp.core.trajectories import Pausable

    inner = Waypoints([Pose(np.zeros(3), np.eye(3)), Pose(np.ones(3), np.eye(3))], [2.0])
    path = Pausable(inner)
    path.pause(0.5)
    assert path.paused and path.duration == float("inf")
    np.testing.assert_array_equal(path.pose(1.7).position, inner.pose(0.5).position)
    path.resume(1.7)
    np.testing.assert_allclose(path.pose(2.2).position, inner.pose(1.0).position)
    assert path.duration == pytest.approx(3.2) and path.local_time(2.2) == pytest.approx(1.0)


def _sampled_paths():
    from tacdexgrasp.core.trajectories import Hold, Pausable, Sequence, Shake, approach, lift

    A, B = Rotation.random(2, random_state=7).as_matrix()
    start, target = Pose(np.array([-0.3, 0.0, 0.3]), A), Pose(np.array([0.01, 0.02, 0.1]), B)
    paused = Pausable(lift(target, duration=1.0))
    paused.pause(0.4)
    resumed = Pausable(lift(target, duration=1.0))
    resumed.pause(0.2)
    resumed.resume(0.7)
    return {
        "approach (rotating)": approach(start, target, duration=1.5),
        "sequence": Sequence([lift(target, duration=0.5), Hold(target, 0.3), lift(target, 0.04)]),
        "paused": paused,
        "resumed": resumed,
        "hold": Hold(start, 0.0),
        "shake": Shake(target, 0.01, 2.0, 1.0),
    }


@pytest.mark.parametrize("name", list(_sampled_paths()))
def test_sample_is_pose_bit_for_bit(name):
    # as the simulated mount takes them: blocks of consecutive 1 ms steps, the times as the
    # physics clock accumulates them, past the end
    path = _sampled_paths()[name]
    t, times = 0.0, []
    for _ in range(2200):
        times.append(t)
        t += 1e-3
    for block in (1, 7, 33):
        for k in range(0, len(times), block):
            ts = times[k : k + block]
            positions, rotations = path.sample(ts)
            assert positions.shape == (len(ts), 3) and len(rotations) == len(ts)
            for j, t in enumerate(ts):
                pose = path.pose(t)
                assert np.array_equal(positions[j], pose.position), (name, t)
                assert np.array_equal(rotations[j], pose.rotation), (name, t)


@pytest.mark.parametrize("name", list(_sampled_paths()))
def test_position_is_the_pose_position_bit_for_bit(name):
    path = _sampled_paths()[name]
    for t in [-0.1, *np.linspace(0.0, 2.2, 331).tolist(), 5.0]:
        position = path.position(t)
        assert position.tobytes() == path.pose(t).position.tobytes(), (name, t)


def test_the_sim_wrist_state_and_commanded_position_are_the_data_s():
    from tacdexgrasp.core.trajectories import approach
    from tacdexgrasp.sim.rig import _GRAVITY_VECTOR, SimRig

    rig = SimRig("white_box")
    wrist = rig.wrist
    start = wrist.commanded_pose()
    target = Pose(start.position + np.array([0.02, -0.01, -0.03]), start.rotation @ rotation_exp(
        np.array([0.0, 0.0, 0.4])))
    wrist.follow(approach(start, target, duration=0.3))
    m = rig.model
    palm, v = m.body("palm").id, m.joint("wrist_free").dofadr[0]
    accel = wrist._accel
    for _ in range(4):
        rig.wait(0.05)
        d = rig.data
        s = wrist.state()
        R = d.xmat[palm].reshape(3, 3).copy()
        expected = (d.xpos[palm], R, d.qvel[v : v + 3],
                    d.sensordata[accel : accel + 3] - _GRAVITY_VECTOR, R @ d.qvel[v + 3 : v + 6])
        got = (s.position, s.rotation, s.velocity, s.acceleration, s.angular_velocity)
        for a, b in zip(got, expected, strict=True):
            assert a.tobytes() == np.asarray(b).tobytes()
        assert s.stamp == d.time
        for a, b in ((s.position, d.xpos), (s.rotation, d.xmat), (s.velocity, d.qvel)):
            assert not np.shares_memory(a, b)  # copies, not views
        pose = wrist.commanded_pose()
        assert wrist.commanded_position().tobytes() == pose.position.tobytes()
