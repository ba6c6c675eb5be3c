"""Servo force cap, NaN refusal, and tactile synthesis against the simulator's contacts."""

import mujoco
import numpy as np
import pytest

from tacdexgrasp.sim.force_cap import TYPICAL_POSES, fingertip_force_cap, press_scene, press_target
from tacdexgrasp.sim.rig import SimRig
from tacdexgrasp.sim.tactile import TactileConfig, TactileStream, TaxelSynthesizer


def test_fingertip_force_is_capped_near_2_5_newton():
    forces = [fingertip_force_cap(f, p) for f, poses in TYPICAL_POSES.items() for p in poses]
    assert max(forces) < 3.5
    assert 2.0 < float(np.median(forces)) < 3.0


def settle_press(finger, pose, depth, friction=0.8, offset=(0.0, 0.0), seconds=0.6):
    model, data, q, J, n = press_scene(finger, pose, friction=friction, block_offset=offset)
    data.ctrl[:] = press_target(finger, q, J, n, depth)
    for _ in range(int(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
    return model, data


def block_contact_force(model, data):
    """Sum over contacts with the block of the force on the block (world) [N]."""
    block = model.geom("block").id
    total = np.zeros(3)
    f6 = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        if block not in (c.geom[0], c.geom[1]):
            continue
        mujoco.mj_contactForce(model, data, i, f6)
        f = c.frame.reshape(3, 3).T @ f6[:3]
        total += f if c.geom[1] == block else -f
    return total


@pytest.mark.parametrize("grid", [(10, 10), (20, 20)])
def test_taxels_sum_to_contact_force(grid):
    model, data = settle_press("index", TYPICAL_POSES["index"][0], depth=0.004)
    synth = TaxelSynthesizer(model, TactileConfig(rows=grid[0], cols=grid[1]))
    reading = synth.readings(model, data)["index"]
    assert reading.taxel_forces.shape == (*grid, 3)
    R = data.xmat[model.body("index_pad").id].reshape(3, 3)
    sensed_on_object = -R @ reading.resultant
    truth = block_contact_force(model, data)
    assert np.linalg.norm(truth) > 0.3
    assert np.linalg.norm(sensed_on_object - truth) <= 0.01 * np.linalg.norm(truth)
    # a press reads as negative z in the sensor frame, normal points into the block
    assert reading.resultant[2] < 0
    assert reading.normal[2] > 0.9


def test_pressure_spreads_over_the_patch():
    model, data = settle_press("index", TYPICAL_POSES["index"][0], depth=0.004)
    reading = TaxelSynthesizer(model, TactileConfig()).readings(model, data)["index"]
    pressed = (-reading.taxel_forces[..., 2] > 1e-3).sum()
    assert pressed >= 10  # a face-on press loads many taxels, not one
    assert reading.center_of_pressure() is not None


def test_contact_off_the_pad_is_not_sensed():
    # the block only overlaps the fingertip beyond the pad's far edge
    model, data = settle_press(
        "index", TYPICAL_POSES["index"][0], depth=0.004, offset=(0.040, 0.0), seconds=0.3
    )
    reading = TaxelSynthesizer(model, TactileConfig()).readings(model, data)["index"]
    assert abs(reading.normal_force) < 1e-9


def test_stream_rate_latency_noise_and_dropout():
    model, data = settle_press("index", TYPICAL_POSES["index"][0], depth=0.003, seconds=0.1)
    cfg = TactileConfig(rate_hz=50.0, latency_frames=1, noise_std=0.01, dropout=0.3)
    stream = TactileStream(model, cfg, seed=3)
    stamps, seqs = [], []
    for _ in range(1000):
        mujoco.mj_step(model, data)
        if stream.due(data.time):
            stream.sample(model, data)
            frame = stream.latest()
            if frame is not None:
                stamps.append((data.time, frame.stamp))
                seqs.append(frame.sequence)
    delivered = len(set(seqs))
    assert 20 < delivered < 45  # about 49 sampled, 30% lost
    # latency: a delivered frame is at least one period old
    assert all(now - stamp >= 0.02 - 1e-6 for now, stamp in stamps)
    frame = stream.latest()
    assert np.std(frame.pads["middle"].taxel_forces) == pytest.approx(0.01, rel=0.2)


def test_nan_targets_are_refused_and_last_target_held(caplog):
    rig = SimRig(None)
    good = np.full(16, 0.3)
    assert rig.hand.command(good)
    bad = good.copy()
    bad[3] = np.nan
    assert not rig.hand.command(bad)
    assert np.allclose(rig.hand.target, np.clip(good, rig.hand.lower, rig.hand.upper))
    assert "refused" in caplog.text
    assert np.all(np.isfinite(rig.data.ctrl))
    assert not rig.hand.command(np.full(16, np.inf))
    with pytest.raises(ValueError, match="shape"):
        rig.hand.command(np.zeros(3))


def test_targets_beyond_limits_are_clipped():
    rig = SimRig(None)
    rig.hand.command(np.full(16, 10.0))
    assert np.all(rig.hand.target <= rig.hand.upper)
    rig.step(800)
    q = rig.hand.joint_state().q
    assert np.all(q <= rig.hand.upper + 0.02)
