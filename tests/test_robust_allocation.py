"""The improved method's allocator: per-finger force caps and the moment balance."""

import numpy as np
from test_methods import frame, observe

from tacdexgrasp.control.blocks import Estimate
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.robust_allocation import RobustAllocation
from tacdexgrasp.core.types import GRAVITY
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS


def _heavy(mass=1.0, mu=0.5):
    return Estimate(mu, mass, np.array([0.0, 0.0, mass * GRAVITY]), True)


def _normals(obs, allocation):
    return {c.finger: float(allocation.targets[c.finger] @ c.normal) for c in obs.contacts.contacts}


def test_no_finger_is_asked_beyond_what_its_servos_can_push():
    p = ControllerParams()
    obs = observe(frame(1))
    allocation = RobustAllocation(p.allocator, p.robust).allocate(obs, _heavy(), 1 / 30)
    normals = _normals(obs, allocation)
    for i, c in enumerate(obs.contacts.contacts):
        J = obs.contacts.jacobians[i][:, list(FINGER_JOINTS[c.finger])]
        cap = p.robust.cap_fraction * p.robust.joint_torque_cap / np.abs(J.T @ c.normal).max()
        assert normals[c.finger] <= min(cap, p.allocator.gamma_up) + 1e-6
    # a 1 kg load needs more than the caps: at least one finger is at its cap
    caps_free = ControllerParams().with_changes(joint_torque_cap=2.0, cap_fraction=1.0)
    free = RobustAllocation(caps_free.allocator, caps_free.robust).allocate(obs, _heavy(), 1 / 30)
    assert max(_normals(obs, free).values()) > max(normals.values()) + 0.1


def test_moment_balance_follows_the_measured_lever():
    p = ControllerParams().with_changes(moment_length=0.05)
    allocator = RobustAllocation(p.allocator, p.robust)
    obs = observe(frame(1))
    for _ in range(3):
        allocator.allocate(obs, _heavy(0.1), 1 / 30)
    assert len(allocator.levers) == 3
    lever = np.mean(allocator.levers, axis=0)
    # the lever is perpendicular to the measured net force and no longer than MAX_LEVER
    net = sum(c.force_world for c in obs.contacts.contacts)
    assert abs(lever @ net) < 1e-9 * max(1.0, np.linalg.norm(net))
    assert np.linalg.norm(lever) <= 0.15 + 1e-12
    off = ControllerParams().with_changes(moment_length=0.0)
    quiet = RobustAllocation(off.allocator, off.robust)
    quiet.allocate(obs, _heavy(0.1), 1 / 30)
    assert quiet.levers == []


def _without(fr, finger):
    """`fr` with `finger`'s pad reading nothing (its contact slid off the sensing face)."""
    pads = dict(fr.pads)
    old = pads[finger]
    pads[finger] = type(old)(finger, np.zeros_like(old.taxel_forces), old.taxel_positions, None)
    return type(fr)(fr.stamp, fr.sequence, pads)


def test_a_contact_back_after_a_one_frame_dropout_keeps_its_grip():
    # the index slips for a few ticks (its grip floor rises to its normal force), then its pad
    # reads nothing for one frame while the finger still presses, then it reads again: it
    # must come back with its grip, not as a new contact at 0 N (the white box, seed 2)
    p = ControllerParams()
    allocator = RobustAllocation(p.allocator, p.robust)
    est = _heavy(0.04)
    k = 1
    for _ in range(4):
        allocator.allocate(observe(frame(k)), est, 1 / 30)
        k += 1
    slipping = frame(k, ft=(0.5, 0.5))  # |f_t| / f_n at 0.88: beyond the cone at mu 0.5
    allocation = allocator.allocate(observe(slipping), est, 1 / 30)
    assert "index" in allocation.slipping
    before = _normals(observe(slipping), allocation)["index"]
    assert before > 0.5
    k += 1
    gone = observe(_without(frame(k), "index"))
    assert "index" not in gone.contacts.fingers
    allocator.allocate(gone, est, 1 / 30)
    k += 1
    back = observe(frame(k))
    after = _normals(back, allocator.allocate(back, est, 1 / 30))["index"]
    assert after >= 0.8 * before


def test_a_contact_gone_for_longer_than_the_memory_is_new_again():
    from tacdexgrasp.control.robust_allocation import CONTACT_MEMORY

    p = ControllerParams()
    allocator = RobustAllocation(p.allocator, p.robust)
    est = _heavy(0.04)
    allocator.allocate(observe(frame(1, ft=(0.5, 0.5))), est, 1 / 30)
    assert allocator.floor["index"] > 0.5
    for k in range(2, CONTACT_MEMORY + 3):
        allocator.allocate(observe(_without(frame(k), "index")), est, 1 / 30)
    assert "index" not in allocator.floor and "index" not in allocator.f_prev
