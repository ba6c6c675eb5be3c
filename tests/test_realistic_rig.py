"""The realistic rig: the XC330 servo model against its facts, bus and sensor timing, the
per-episode variation, and the ideal rig unchanged."""

import numpy as np
import pytest
from ideal_reference import INPUTS, OBJECT, REFERENCE, SEED, fixed_command_run, start_pose

from tacdexgrasp.core import hardware
from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS, JOINT_NAMES
from tacdexgrasp.sim.bus import BusConfig
from tacdexgrasp.sim.factory import RIG_KINDS, default_tactile, make_sim_rig
from tacdexgrasp.sim.force_cap import TYPICAL_POSES, fingertip_force_cap, xc330_fingertip_force_cap
from tacdexgrasp.sim.servo import ServoConfig
from tacdexgrasp.sim.tac3d import Tac3DConfig, Tac3DStream
from tacdexgrasp.sim.variation import PadDraw, VariationRanges
from tacdexgrasp.sim.xc330 import CURRENT_UNIT, PULSES_PER_RAD, XC330Config

NOMINAL = VariationRanges.nominal()
PIP = JOINT_NAMES.index("index_pip")


def nominal_rig(obj=None, servo=None, bus=None, **kw):
    return make_sim_rig("realistic", obj, servo=servo, bus=bus, ranges=NOMINAL, **kw)


# the servo model against the facts it is built from --------------------------------------
@pytest.mark.parametrize("goal_current", [0.35, 0.55])
def test_stall_torque_is_the_goal_current_times_the_torque_constant(goal_current):
    cfg = XC330Config(goal_current=goal_current)
    rig = nominal_rig(servo=cfg)
    drive = rig.hand.drive
    drive.set_goal(np.full(16, 0.8))  # far from the start: every servo saturates
    rig.step(1)
    expected = goal_current * 0.93 / 1.80  # e-manual: 0.93 N*m at 1.80 A
    assert np.allclose(drive.motor_torque, expected, rtol=1e-3)
    reported = rig.hand._decode(0.0, rig.hand._sample()).effort  # as the bus reports it
    assert np.allclose(reported, expected, rtol=5e-3)
    # the registers: P 600 / 128 current units per position unit, 1.34 mA a unit
    kp = 600 / 128 * PULSES_PER_RAD * CURRENT_UNIT * 0.93 / 1.80
    assert rig.hand.nominal_joint_stiffness[PIP] == pytest.approx(kp)
    assert kp == pytest.approx(2.116, abs=1e-3)
    assert rig.hand.nominal_joint_stiffness[0] == pytest.approx(0.75 * kp)  # side servo


def test_fingertip_force_cap_follows_the_current_limit():
    """At the LEAP Hand lite's 350 mA (0.181 N*m) the pad force is about 0.181/0.275 of the
    ideal rig's 550 mA cap, less the gear friction; at the full hand's default 550 mA
    (0.284 N*m) it rises, though less than the torque (not every joint saturates); no motor
    passes its cap."""
    lite, full, ideal = [], [], []
    for finger, poses in TYPICAL_POSES.items():
        for pose in poses[:2]:
            joints = list(FINGER_JOINTS[finger])
            for amps, out in ((0.35, lite), (0.55, full)):
                config = XC330Config(goal_current=amps)
                force, drive = xc330_fingertip_force_cap(finger, pose, config)
                peak = np.max(np.abs(drive.motor_torque[joints]))
                if amps == 0.35:  # the lite's current saturates a joint of every finger
                    assert peak == pytest.approx(amps * 0.93 / 1.8)
                assert peak <= amps * 0.93 / 1.8 + 1e-9
                out.append(force)
            ideal.append(fingertip_force_cap(finger, pose))
    assert XC330Config().goal_current == 0.55  # the full hand by default
    ratio = np.array(lite) / np.array(ideal)
    assert np.all(ratio < 1.0)
    assert 0.5 < np.median(ratio) < 0.9
    assert 1.3 < np.median(lite) < 2.4
    gain = np.array(full) / np.array(lite)
    assert np.all(gain > 1.1) and 1.2 < np.median(gain) < 0.55 / 0.35


def test_backlash_is_lost_motion_at_a_torque_reversal():
    """After the motor torque reverses, the rotor crosses the whole gap before any torque
    reaches the joint, and the joint stays put meanwhile."""
    cfg = XC330Config()
    rig = nominal_rig(servo=cfg)
    rig.hand.command(np.full(16, 0.3))
    rig.step(1500)
    drive = rig.hand.drive
    assert drive.face[PIP] == 1.0  # closed by a positive torque, resting on face +1
    drive.set_goal(np.full(16, 0.0))  # reverse, straight into the servo
    q0 = rig.data.qpos[rig.hand._qadr][PIP]
    lost_steps, slack = 0, []
    for _ in range(200):
        rig.step(1)
        if drive.motor_torque[PIP] < 0 and drive.link_torque[PIP] == 0:
            lost_steps += 1
            slack.append(drive.slack[PIP])
        elif lost_steps:
            break
    assert drive.face[PIP] == -1.0
    # the deadband: the rotor went from +b/2 to -b/2 while the joint did not move
    assert slack[0] == pytest.approx(cfg.backlash / 2, abs=2e-3)
    assert drive.slack[PIP] == pytest.approx(-cfg.backlash / 2)
    assert abs(rig.data.qpos[rig.hand._qadr][PIP] - q0) < 0.25 * cfg.backlash
    # crossing time of the rotor (inertia = armature) under the saturated torque, less friction
    accel = (cfg.torque_cap - cfg.static_friction) / cfg.armature
    expected = np.sqrt(2 * cfg.backlash / accel) / rig.timestep
    assert lost_steps == pytest.approx(expected, rel=0.3)


def test_friction_and_gravity_leave_a_steady_error():
    """With I = 0 (the LEAP API) the loop corrects only errors whose P torque beats the static
    friction and the finger's weight (LEAP users report errors from the weight at 350 mA)."""
    cfg = XC330Config(backlash=0.0)
    rig = nominal_rig(servo=cfg)
    rig.hand.command(np.full(16, 0.3))
    rig.step(1500)
    error = np.abs(rig.hand.joint_state().q - 0.3)
    gravity = np.abs(rig.data.qfrc_bias[rig.hand._vadr])
    kp = cfg.joint_stiffness()
    assert cfg.static_friction / kp[PIP] * PULSES_PER_RAD == pytest.approx(7.2, abs=0.1)
    assert np.all(kp * error <= cfg.static_friction + gravity + kp * 1.5 / PULSES_PER_RAD)
    assert np.max(error) * PULSES_PER_RAD > 5  # a deadband of several encoder units


# bus and sensor timing ----------------------------------------------------------------------
def test_command_takes_effect_at_the_next_bus_cycle_plus_the_write_latency():
    bus = BusConfig(rate_hz=50.0, write_latency=0.004, read_latency=0.008)
    rig = nominal_rig(servo=XC330Config(backlash=0.0), bus=bus)
    rig.step(601)  # settled, just after the cycle at 0.6 s
    assert abs(rig.data.qvel[rig.hand._vadr][PIP]) < 5e-3  # the friction creep at most
    q_true = rig.data.qpos[rig.hand._qadr].copy()
    rig.hand.command(q_true + rig.hand.drive._offset + 0.3)
    t_command, moved_at, seen_at = rig.time, None, None
    while rig.time < 0.7:
        rig.step(1)
        if moved_at is None and abs(rig.data.qpos[rig.hand._qadr][PIP] - q_true[PIP]) > 1e-4:
            moved_at = rig.time
        state = rig.hand.joint_state()
        if seen_at is None and abs(state.q[PIP] - q_true[PIP]) > 2 / PULSES_PER_RAD:
            seen_at = rig.time
    effective = 0.62 + bus.write_latency  # the next cycle, then the write
    assert t_command == pytest.approx(0.601)
    assert effective <= moved_at <= effective + 0.005
    # the host sees it through a read: sampled at a cycle, delivered read_latency later
    assert seen_at >= moved_at + bus.read_latency - 1e-6
    stamp = rig.hand.joint_state().stamp  # the last read: sampled at a cycle start
    assert stamp == pytest.approx(round(stamp / bus.period) * bus.period)
    assert 0 < rig.time - stamp <= bus.period + bus.read_latency


def test_bus_config_must_fit_a_cycle():
    with pytest.raises(ValueError, match="one bus cycle"):
        BusConfig(rate_hz=200.0, write_latency=0.002, read_latency=0.004)
    assert BusConfig().read_latency + BusConfig().write_latency < BusConfig().period


def test_frame_intervals_match_the_recorded_quantiles():
    rig = nominal_rig()
    stream = rig.sensors
    intervals = np.array([stream.draw_interval() for _ in range(20000)])
    p5, p50, p95 = np.percentile(intervals, [5, 50, 95])
    assert p50 == pytest.approx(0.032, abs=0.001)
    assert p5 == pytest.approx(0.026, abs=0.001)
    assert p95 == pytest.approx(0.049, abs=0.0015)


def test_frames_arrive_after_one_frame_plus_transport():
    cfg = Tac3DConfig()
    rig = nominal_rig(tactile=cfg)
    stamps = []
    for _ in range(8):
        frame = rig.wait_for_frame()
        assert rig.time - frame.stamp == pytest.approx(cfg.latency, abs=rig.timestep + 1e-9)
        stamps.append(frame.stamp)
    assert cfg.latency == pytest.approx(0.032 + 0.002)
    assert len(set(np.round(np.diff(stamps), 3))) > 1  # jittered


def test_idle_noise_and_calibration_of_each_pad():
    rig = make_sim_rig("realistic", None, seed=4)
    pads = rig.variation.pads
    stream = Tac3DStream(rig.model, rig.tactile_config, pads, seed=4)
    for _ in range(600):  # idle frames, no contact
        stream._capture(rig.model, rig.data, rig.time)
    frames = [f for _, f in stream._in_flight]
    for k, finger in enumerate(FINGERS):
        sums = np.array([f.pads[finger].taxel_sum for f in frames])
        assert np.std(sums, axis=0) == pytest.approx(np.full(3, pads.resultant_noise[k]), rel=0.2)
        reading = frames[-1].pads[finger]
        expected = pads.calibration()[k] @ reading.taxel_sum
        assert np.allclose(reading.resultant, expected)
    assert np.all((0.5e-3 <= pads.resultant_noise) & (pads.resultant_noise <= 1.8e-3))


def test_resultant_differs_from_the_taxel_sum_when_pressed():
    pads = PadDraw(np.ones(4), np.full(4, 1e-3), np.full(4, 1 / 1.04), np.tile([0.04, 0.0], (4, 1)))
    taxel_sum = np.array([0.0, 0.0, -3.0])  # a 3 N press
    resultant = pads.calibration()[1] @ taxel_sum
    assert resultant[2] == pytest.approx(-3.0 / 1.04)
    assert resultant[0] == pytest.approx(0.12)  # 0.09-0.14 N recorded


def test_twenty_by_twenty_grid_is_available():
    rig = make_sim_rig("realistic", None, tactile=default_tactile("realistic", 20, 20))
    frame = rig.wait_for_frame()
    assert frame.pads["index"].taxel_forces.shape == (20, 20, 3)


# variation ------------------------------------------------------------------------------
def short_run(rig):
    rig.hand.command(np.full(16, 0.5))
    qs = []
    for _ in range(6):
        rig.step(50)
        qs.append(rig.hand.joint_state().q)
    frame = rig.wait_for_frame()
    return np.array(qs), np.stack([frame.pads[f].taxel_forces for f in FINGERS])


def test_same_seed_same_rig_different_seed_different_rig():
    a, b, c = (make_sim_rig("realistic", "bottle", seed=s) for s in (7, 7, 8))
    assert a.variation.to_dict() == b.variation.to_dict()
    qa, ta = short_run(a)
    qb, tb = short_run(b)
    assert np.array_equal(qa, qb) and np.array_equal(ta, tb)
    assert a.variation.to_dict() != c.variation.to_dict()
    assert a.object_mass() == b.object_mass() != c.object_mass()
    qc, _ = short_run(c)
    assert not np.array_equal(qa, qc)


def test_drawn_values_stay_in_their_ranges_and_are_recorded():
    ranges = VariationRanges()
    rig = make_sim_rig("realistic", "bottle", seed=11)
    v = rig.variation
    s = v.servos
    assert np.all(np.abs(s.zero_offset) <= ranges.zero_offset)
    k_t = s.torque_constant / XC330Config().torque_constant
    assert np.all((ranges.torque_constant[0] <= k_t) & (k_t <= ranges.torque_constant[1]))
    assert np.all((ranges.current_gain[0] <= s.current_gain) & (s.current_gain <= 1.1))
    assert rig.object_spec.mass == pytest.approx(v.object_mass)
    assert rig.object_mass() == pytest.approx(v.object_mass)
    assert rig.truth.object_friction() == pytest.approx(v.object_friction)
    d = v.to_dict()
    assert len(d["servos"]["zero_offset"]) == 16 and d["seed"] == 11
    # the controller's view is the encoder: the true joint differs by the zero offset
    rig.step(600)
    q_true = rig.data.qpos[rig.hand._qadr]
    q_seen = rig.hand.joint_state().q
    assert np.allclose(q_seen - q_true, s.zero_offset, atol=0.01)


def test_nominal_ranges_draw_nothing():
    v = nominal_rig("bottle").variation
    assert np.all(v.servos.zero_offset == 0) and np.all(v.servos.current_gain == 1)
    assert v.object_mass_scale == 1 and np.all(v.pads.crosstalk == 0)


# the factory and the ideal rig ------------------------------------------------------------
def test_factory_kinds_and_config_types():
    assert RIG_KINDS == ("realistic", "ideal")
    with pytest.raises(ValueError, match="realistic, ideal"):
        make_sim_rig("perfect")
    with pytest.raises(TypeError, match="XC330Config"):
        make_sim_rig("realistic", servo=ServoConfig())
    with pytest.raises(TypeError, match="ServoConfig"):
        make_sim_rig("ideal", servo=XC330Config())
    rig = make_sim_rig("realistic", "apple", seed=1)
    assert rig.kind == "realistic" and make_sim_rig("ideal").kind == "ideal"
    parts = ((rig.hand, hardware.Hand), (rig.sensors, hardware.TactileSensors))
    for part, iface in (*parts, (rig.wrist, hardware.Wrist)):
        for name in iface.__dict__:
            if not name.startswith("_"):
                assert hasattr(part, name), (type(part).__name__, name)
    for name in ("camera", "truth", "tactile_rate_hz", "wait_for_frame", "wait", "time"):
        assert hasattr(rig, name)


def test_ideal_nominal_stiffness_is_the_position_servo_gain():
    hand = make_sim_rig("ideal").hand
    expected = np.full(16, 2.0)
    expected[[0, 4, 8]] = 1.5
    assert np.array_equal(hand.nominal_joint_stiffness, expected)


def test_ideal_rig_reproduces_the_reference_exactly():
    ref = np.load(REFERENCE)
    rig = make_sim_rig("ideal", OBJECT, seed=SEED, wrist_pose=start_pose(ref))
    assert rig.variation is None
    out = fixed_command_run(rig, *(ref[k] for k in INPUTS))
    for key, value in out.items():
        # to rounding: another CPU's vector units (fused multiply-adds) give 1e-15 .. 1e-13
        # over the run; any change to the rig's model moves it by orders of magnitude more
        np.testing.assert_allclose(value, ref[key], rtol=0, atol=1e-9, err_msg=key)
