"""The XC330's gear friction as MuJoCo's own frictionloss against the present model.

The reference (`XC330Config.friction_model = "damping"`, the default) is a damping
static / hypot(qd, v_creep) written every physics step; the native variant
("frictionloss") is a dry-friction constraint row per joint, nothing per step in Python. A
position step, a load torque ramped up and down, and a fingertip pressed into a wall, on
both, with the tolerances each must meet (figures and costs: docs/speed.md).
"""

import mujoco
import numpy as np
import pytest

from tacdexgrasp.hand.leap_hand import JOINT_NAMES, N_JOINTS
from tacdexgrasp.sim.factory import make_sim_rig
from tacdexgrasp.sim.force_cap import TYPICAL_POSES, press_scene, press_target
from tacdexgrasp.sim.tactile import TactileConfig, TaxelSynthesizer
from tacdexgrasp.sim.variation import VariationRanges
from tacdexgrasp.sim.xc330 import PULSES_PER_RAD, ServoDraw, XC330Config, XC330Drive

REFERENCE = XC330Config()
NATIVE = XC330Config(friction_model="frictionloss")
UNIT = 1 / PULSES_PER_RAD
"""One encoder unit [rad] (0.088 deg)."""


def _rig(config):
    return make_sim_rig("realistic", None, servo=config, ranges=VariationRanges.nominal())


def _step_response(config, steps: int = 400) -> np.ndarray:
    """(steps, 16) true joint angles [rad] after a 0.3 rad goal step from a held pose."""
    rig = _rig(config)
    rig.hand.command(np.full(N_JOINTS, 0.2))
    rig.step(800)
    rig.hand.command(np.full(N_JOINTS, 0.5))
    out = np.empty((steps, N_JOINTS))
    for i in range(steps):
        rig.step(1)
        out[i] = rig.data.qpos[rig.hand._qadr]
    return out


def _load_response(config, peak: float = 0.1, n: int = 2000):
    """A load torque [N*m] on every joint ramped 0 -> peak -> -peak -> 0 over n steps while
    the servos hold 0.3 rad: (n,) torques and (n, 16) joint angles [rad]."""
    rig = _rig(config)
    rig.hand.command(np.full(N_JOINTS, 0.3))
    rig.step(800)
    ramp = np.concatenate([
        np.linspace(0, peak, n // 4), np.linspace(peak, -peak, n // 2),
        np.linspace(-peak, 0, n // 4),
    ])  # fmt: skip
    q = np.empty((n, N_JOINTS))
    for i, tau in enumerate(ramp):
        rig.data.qfrc_applied[rig.hand._vadr] = tau
        rig.step(1)
        q[i] = rig.data.qpos[rig.hand._qadr]
    return ramp, q


def _press(finger, pose, config, depth, settle: float = 1.0):
    """The pad's normal force [N] every 10 ms while XC330s press it `depth` [m] into a fixed
    block, and the pad normal's joint-space lever J^T n [m] of the finger's joints."""
    model, data, q, J, normal = press_scene(finger, pose, motors=config)
    drive = XC330Drive(model, config, ServoDraw.nominal(config))
    drive.reset(data)
    limits = model.jnt_range[[model.joint(n).id for n in JOINT_NAMES]]
    drive.set_goal(np.clip(press_target(finger, q, J, normal, depth), *limits.T))
    synth = TaxelSynthesizer(model, TactileConfig())
    forces = []
    for i in range(int(settle / model.opt.timestep)):
        drive.actuate()
        mujoco.mj_step(model, data)
        if i % 10 == 9:
            forces.append(synth.readings(model, data)[finger].normal_force)
    return np.array(forces), J.T @ normal


def test_the_reference_is_the_default_and_the_native_variant_is_frictionloss():
    assert XC330Config().friction_model == "damping"
    with pytest.raises(ValueError, match="friction_model"):
        XC330Config(friction_model="coulomb")
    for bad in ((0.0, 1.0), (0.02,), (0.02, float("nan"))):
        with pytest.raises(ValueError, match="friction_solref"):
            XC330Config(friction_solref=bad)
    ref, nat = _rig(REFERENCE), _rig(NATIVE)
    for rig in (ref, nat):
        rig.hand.command(np.full(N_JOINTS, 0.3))
        rig.step(300)
    vadr = ref.hand._vadr
    static = REFERENCE.static_friction
    # the reference writes its damping every step (far above the viscous one near rest) ...
    assert np.all(ref.model.dof_frictionloss[vadr] == 0.0)
    assert np.all(ref.model.dof_damping[vadr] > REFERENCE.viscous_friction)
    # ... the native one leaves the damping viscous and the static friction to MuJoCo
    assert np.allclose(nat.model.dof_frictionloss[vadr], static)
    assert np.allclose(nat.model.dof_damping[vadr], NATIVE.viscous_friction)
    assert np.allclose(nat.model.dof_solref[vadr], NATIVE.friction_solref)


def test_a_position_step_matches_the_reference():
    """Within 2 encoder units all through the 400 ms after the step, within 0.1 unit at its
    end (the friction deadband the error settles in is 7 units)."""
    ref, nat = _step_response(REFERENCE), _step_response(NATIVE)
    moved = ref[-1] - ref[0]
    assert np.all(moved > 0.1)  # every joint took the step
    assert np.max(np.abs(nat - ref)) <= 2 * UNIT
    assert np.max(np.abs(nat[-1] - ref[-1])) <= 0.1 * UNIT


def test_a_load_torque_deflects_the_joints_as_the_reference():
    """A +-0.1 N*m load ramp (0.5 s a quarter, about three of the P-D loop's kd / kp time
    constants): the deflection swing between the two peaks within 3% on every joint, the
    deflection at every instant within 0.5 deg (the reference creeps under a load below its
    static friction, frictionloss holds)."""
    ramp, ref = _load_response(REFERENCE)
    _, nat = _load_response(NATIVE)
    n = len(ramp)
    swing_ref = ref[n // 4] - ref[3 * n // 4]
    swing_nat = nat[n // 4] - nat[3 * n // 4]
    assert np.all(swing_ref > 20 * UNIT)  # the load moved every joint
    assert np.allclose(swing_nat, swing_ref, rtol=0.03)
    assert np.max(np.abs(nat - ref)) <= np.deg2rad(0.5)


@pytest.mark.parametrize("finger", list(TYPICAL_POSES))
def test_a_pad_pressed_into_a_wall_reaches_the_reference_force(finger):
    """Pressed deep (the motors stall at the goal current): the final pad force within 3%.
    Pressed shallow (the P term near the friction): the native force is at most the
    reference's and short of it by no more than the gear friction can hold at the pad,
    fs * |J^T n|_1 / |J^T n|^2: the reference's damping lets go of the whole friction once
    the joint stops, a dry friction keeps what it held when the finger came to rest."""
    pose = TYPICAL_POSES[finger][0]
    deep_ref, _ = _press(finger, pose, REFERENCE, 0.03)
    deep_nat, _ = _press(finger, pose, NATIVE, 0.03)
    assert deep_ref[-1] > 1.5
    assert deep_nat[-1] == pytest.approx(deep_ref[-1], rel=0.03)
    shallow_ref, lever = _press(finger, pose, REFERENCE, 0.003)
    shallow_nat, _ = _press(finger, pose, NATIVE, 0.003)
    held = REFERENCE.static_friction * np.abs(lever).sum() / (lever @ lever)
    assert shallow_ref[-1] > 0.05
    assert shallow_nat[-1] <= shallow_ref[-1] + 1e-3
    assert shallow_ref[-1] - shallow_nat[-1] <= held


def _lost_steps(config) -> int:
    """Steps of lost motion at index_pip after its torque reverses (motor torque, none at the
    link), ending on the other face."""
    rig = _rig(config)
    rig.hand.command(np.full(N_JOINTS, 0.3))
    rig.step(1500)
    drive, pip = rig.hand.drive, JOINT_NAMES.index("index_pip")
    assert drive.face[pip] == 1.0
    drive.set_goal(np.zeros(N_JOINTS))
    lost = 0
    for _ in range(200):
        rig.step(1)
        if drive.motor_torque[pip] < 0 and drive.link_torque[pip] == 0:
            lost += 1
        elif lost:
            break
    assert drive.face[pip] == -1.0
    return lost


def test_backlash_still_loses_motion_at_a_reversal_with_native_friction():
    """The backlash stays in Python with either friction model: after a torque reversal the
    motor crosses the gap before torque reaches the link, in as many steps within 30% (the
    tolerance of tests/test_realistic_rig.py's crossing time against its closed form; the
    face lets go a step or two apart, as the friction is held otherwise)."""
    ref, nat = _lost_steps(REFERENCE), _lost_steps(NATIVE)
    assert ref >= 3
    assert abs(nat - ref) <= 0.3 * ref
