"""The methods behind one interface, on synthetic tactile frames (no physics)."""

import numpy as np
import pytest

from tacdexgrasp.control.allocation import AllocationError
from tacdexgrasp.control.method import Observation
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.registry import make_method
from tacdexgrasp.control.tactile_contacts import contacts_from_frame
from tacdexgrasp.core.types import FINGERS, JointState, PadReading, TactileFrame, WristState
from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS
from tacdexgrasp.perf.tick_bench import GRASP_Q
from tacdexgrasp.sim.tactile import TactileConfig

KIN = HandKinematics()
Q = np.zeros(16)
for _f, _v in GRASP_Q.items():
    Q[list(FINGER_JOINTS[_f])] = _v
POSITIONS = TactileConfig().taxel_positions()
WRIST = WristState(0.0, np.array([0.0, 0.0, 0.2]), np.eye(3))


def frame(k, fn=0.8, ft=(0.05, 0.1), cop=(4, 4), nan_finger=None):
    pads = {}
    for f in FINGERS:
        taxels = np.zeros((10, 10, 3))
        i, j = cop
        taxels[i : i + 2, j : j + 2] = [ft[0] / 4, ft[1] / 4, -fn / 4]
        if f == nan_finger:
            taxels[0, 0, 0] = np.nan
        pads[f] = PadReading(f, taxels, POSITIONS, np.array([0.0, 0.0, 1.0]))
    return TactileFrame(k / 30.0, k, pads)


def observe(fr):
    KIN.update(Q)
    contacts = contacts_from_frame(fr, KIN, WRIST)
    return Observation(fr, JointState(fr.stamp, Q, np.zeros(16), np.zeros(16)), WRIST, contacts)


def started(name, **changes):
    method = make_method(name, ControllerParams().with_changes(**changes), KIN.lower, KIN.upper)
    dq = np.zeros(16)
    for f in FINGERS:
        dq[list(FINGER_JOINTS[f])[1:]] = 0.1
    method.begin(Q, dq, FINGERS)
    return method


def test_unknown_method_lists_the_valid_names():
    with pytest.raises(ValueError, match="valid methods: robust, tacdexgrasp, cop, bodex"):
        make_method("magic", ControllerParams(), KIN.lower, KIN.upper)


def test_solver_failure_falls_back_to_the_last_good_targets(monkeypatch):
    method = started("tacdexgrasp")
    good = method.transport_step(observe(frame(1)))
    assert not good.held and set(good.target_forces) == set(FINGERS)

    def fail(problem):
        raise AllocationError("injected", problem, "NumericalError")

    monkeypatch.setattr(method.allocator.solver, "solve", fail)
    report = method.transport_step(observe(frame(2)))
    assert report.held and "allocator" in report.note
    for f in FINGERS:
        assert np.allclose(report.target_forces[f], good.target_forces[f])
    assert np.all(np.isfinite(report.q_target))


def test_a_solver_status_with_per_contact_caps_reaches_the_tick():
    """The improved method caps each contact on its own (gamma_up an array): a solve that
    stops short (Clarabel's iteration limit) holds the last targets and the tick names
    Clarabel's status and the caps, not a formatting error of the error path."""
    from tacdexgrasp.control.socp import SocpAllocator

    method = started("robust")
    good = method.transport_step(observe(frame(1)))
    assert not good.held and good.solver_status == "Solved"
    method.allocator.solver = SocpAllocator(settings={"max_iter": 1})
    report = method.transport_step(observe(frame(2)))
    assert report.held and report.solver_status == "MaxIterations"
    assert "Clarabel status MaxIterations" in report.note and "(max of 4)" in report.note
    assert set(report.target_forces) == set(good.target_forces)


def test_the_whatif_replay_steps_as_the_loop(monkeypatch):
    """The replay's step is the loop's (`allocate_or_hold`): the same targets, and on a
    failure the same held targets and status."""
    from tacdexgrasp.whatif.replay import BlockReplay

    method = started("tacdexgrasp")
    blocks = BlockReplay("tacdexgrasp", method.params)
    blocks.reset()

    def fail(problem):
        raise AllocationError("injected", problem, "NumericalError")

    for k in (1, 2, 3):
        if k == 3:
            monkeypatch.setattr(method.allocator.solver, "solve", fail)
            monkeypatch.setattr(blocks.allocator.solver, "solve", fail)
        obs = observe(frame(k, ft=(0.05 * k, 0.1)))
        report = method.transport_step(obs)
        _, targets, status, held = blocks.step(obs, 1.0 / 30.0)
        assert (status, held) == (report.solver_status, report.held)
        assert targets.keys() == report.target_forces.keys()
        for f, t in targets.items():
            np.testing.assert_array_equal(t, report.target_forces[f])
    assert held and status == "NumericalError"


def test_nan_readings_are_rejected_and_never_reach_the_targets():
    method = started("tacdexgrasp")
    obs = observe(frame(1, nan_finger="index"))
    assert "index" in obs.contacts.rejected and "index" not in obs.contacts.fingers
    report = method.transport_step(obs)
    assert np.all(np.isfinite(report.q_target))
    assert "index" not in report.target_forces


def test_no_contact_holds_the_command():
    method = started("tacdexgrasp")
    report = method.transport_step(observe(frame(1, fn=0.0, ft=(0.0, 0.0))))
    assert report.note == "no contact" and not report.target_forces
    assert np.all(np.isfinite(report.q_target))


def test_heuristic_split_without_socp():
    method = started("no-socp")
    report = method.transport_step(observe(frame(1)))
    G = np.linalg.norm(report.gravity_support)
    mu = report.mu
    fn = {f: np.linalg.norm(t) for f, t in report.target_forces.items()}
    assert fn["thumb"] == pytest.approx(min(2.0 * G / (2 * mu), 2.5))  # within gamma_up
    for f in ("index", "middle", "ring"):
        assert fn[f] == pytest.approx(2.0 * G / (2 * 3 * mu))


def test_cop_squeezes_on_slip_and_relaxes_when_stable():
    method = started("cop")
    grip, squeeze = method.allocator, method.params.slip_grip.squeeze
    method.transport_step(observe(frame(1, cop=(4, 4))))
    grip0 = grip.grip
    method.transport_step(observe(frame(2, cop=(6, 4))))  # the COP jumps 4 mm: slip
    assert grip.grip == pytest.approx(grip0 + squeeze)
    for k in range(3, 60):
        method.transport_step(observe(frame(k, cop=(6, 4))))
    assert grip.grip < grip0 + squeeze


def test_bodex_executes_the_squeeze_pose():
    method = started("bodex")
    target = None
    for k in range(ControllerParams().closing.n1 + 1):
        target = method.closing_step(observe(frame(k))).q_target
    assert method.closing_done
    squeeze = method.closing.q_squeeze
    assert np.allclose(target, squeeze)
    assert np.array_equal(method.transport_step(observe(frame(99))).q_target, squeeze)
    dq = np.zeros(16)
    for f in FINGERS:
        dq[list(FINGER_JOINTS[f])[1:]] = 0.1
    assert np.allclose(squeeze, np.clip(Q + 3.0 * dq, KIN.lower, KIN.upper))


def test_socp_targets_balance_the_estimated_weight():
    method = started("tacdexgrasp")
    report = method.transport_step(observe(frame(1)))
    total = sum(report.target_forces.values())
    # regularisation and the tactile lower bounds leave a small residual on this grasp
    assert total[2] == pytest.approx(report.gravity_support[2], rel=0.1)


def test_parameters_change_at_the_next_tick():
    method = started("tacdexgrasp")
    method.transport_step(observe(frame(1)))
    method.update_params(method.params.with_changes(gamma_up=1.0, mu_window=30))
    report = method.transport_step(observe(frame(2, fn=2.0, ft=(0.6, 0.6))))
    contacts = observe(frame(2)).contacts.contacts
    assert max(report.target_forces[c.finger] @ c.normal for c in contacts) <= 1.0 + 1e-6
    assert method.estimator.friction.window == 30
