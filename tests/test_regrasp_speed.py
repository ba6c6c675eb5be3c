"""The regrasp's speed: the open hand's checked move to the new grasp (`regrasp_path`), the
closing that starts part of the way (`ContactClosing.start_at`), and the time the probe and
its regrasps add to an episode, within `ComProbeParams.time_budget`."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tacdexgrasp.control.closing import ContactClosing
from tacdexgrasp.episode import regrasp_path
from tacdexgrasp.episode.regrasp_path import ACCEL, path_clear, plan_move, segment_time
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS
from tacdexgrasp.planning.collision import HandPoints, ObjectHull

MOUNT_MAX_SPEED = 0.3
"""[m/s] the simulated mount's speed limit (`SimWrist.max_speed`)."""


def test_a_closing_started_part_way_keeps_its_reach_step_and_budget():
    lower, upper = np.full(16, -3.0), np.full(16, 3.0)
    q_pre, dq = np.zeros(16), np.full(16, 0.2)
    fingers = ("thumb", "index")

    def closing():
        return ContactClosing(q_pre, dq, fingers, n1=20, overshoot=1.0, lower=lower, upper=upper)

    full, part = closing(), closing()
    part.start_at(0.7)
    idx = list(FINGER_JOINTS["thumb"])
    assert np.allclose(part.target()[idx], 0.7 * 0.2)
    assert np.allclose(part.target()[list(FINGER_JOINTS["middle"])], 0.0)  # not a grasp finger
    n_full = n_part = 0
    while not full.done:
        full.step(set())
        n_full += 1
    while not part.done:
        step = part.step(set())
        n_part += 1
    assert n_full == 40 and n_part == 40 - 14  # the steps to 0.7 count as taken
    assert np.allclose(step, full.target())  # the same reach: (1 + overshoot) dq_grasp
    one = closing()
    one.start_at(0.5)
    before = one.target()[idx].copy()
    one.step(set())
    assert np.allclose(one.target()[idx] - before, 0.2 / 20)  # the same step
    with pytest.raises(ValueError, match="progress"):
        closing().start_at(1.0)
    late = closing()
    late.step(set())
    with pytest.raises(RuntimeError, match="first step"):
        late.start_at(0.5)


def test_segment_time_keeps_speed_and_acceleration():
    for d in (0.002, 0.012, 0.03, 0.06, 0.12):
        t = segment_time(d)
        assert d / t <= regrasp_path.SPEED + 1e-12
        assert 5.77 * d / t**2 <= ACCEL + 1e-9
        assert t >= regrasp_path.MIN_SEGMENT
        assert 1.875 * d / t <= MOUNT_MAX_SPEED  # the min-jerk peak within the mount's limit


@pytest.fixture(scope="module")
def shampoo_plans():
    """The shampoo's cloud, its centred plan and one shifted 30 mm along its long axis."""
    from tacdexgrasp.episode import Episode, EpisodeConfig
    from tacdexgrasp.planning.grasp_planner import plan_grasp

    ep = Episode(EpisodeConfig(object="shampoo", method="robust", seed=0, vary_object=True))
    first = ep.predict()
    options = ep._planner_options()
    shifted = plan_grasp(ep._cloud, ep.kin, replace(options, off_center=0.03))
    return ep, first, shifted, options


def test_the_move_to_a_shifted_grasp_is_clear_of_the_hull(shampoo_plans):
    ep, first, shifted, options = shampoo_plans
    hand = HandPoints(ep.kin)
    move = plan_move(hand, ep._cloud, first.wrist, shifted.wrist, shifted.q_pregrasp,
                     shifted.dq_grasp, options)
    assert move.way in ("slide", "hop")
    assert move.preclose in (*regrasp_path.PRECLOSE, 0.0)
    assert np.allclose(move.q, shifted.q_pregrasp + move.preclose * shifted.dq_grasp)
    lower, upper = ep.rig.hand.lower, ep.rig.hand.upper
    assert np.all(move.q >= lower - 1e-9) and np.all(move.q <= upper + 1e-9)
    path = move.path
    assert np.allclose(path.pose(0.0).position, first.wrist.position)
    assert np.allclose(path.pose(path.duration).position, shifted.wrist.position)
    hull = ObjectHull(ep._cloud, options.table_z)
    assert path_clear(hand, hull, move.q, path, options)
    # the check can refuse: the grasp posture puts the pads on the hull
    grasp = shifted.q_pregrasp + shifted.dq_grasp
    assert not path_clear(hand, hull, grasp, path, options)
    # the wrist within the mount's speed limit all along
    ts = np.linspace(0.0, path.duration, 200)
    speed = max(float(np.linalg.norm(path.velocity(t))) for t in ts)
    assert speed <= MOUNT_MAX_SPEED


def test_a_posture_that_clears_nothing_falls_back_to_the_pregrasp_hop(shampoo_plans):
    """With only a posture that closes the fingers onto the object on offer, the move keeps
    the fingers at the pregrasp (checked) or, if even that is not clear, says so."""
    ep, first, shifted, options = shampoo_plans
    move = plan_move(HandPoints(ep.kin), ep._cloud, first.wrist, shifted.wrist,
                     shifted.q_pregrasp, shifted.dq_grasp, options, preclose=(1.0,))
    assert move.preclose == 0.0 and np.allclose(move.q, shifted.q_pregrasp)


def _run_shampoo(budget: float | None = None):
    """The shampoo (seed 0, robust), with the probe's time budget changed when given;
    (episode, result, the hand's targets and the wrist's commanded poses while regrasping,
    the events)."""
    from tacdexgrasp.episode import Episode, EpisodeConfig, transport
    from tacdexgrasp.episode.com_probe import ComProbeParams
    from tacdexgrasp.episode.com_regrasp import ComStage

    class Budgeted(ComStage):
        def __init__(self, episode, cloud, params=None):
            super().__init__(episode, cloud, replace(ComProbeParams(), time_budget=budget))

    ep = Episode(EpisodeConfig(object="shampoo", method="robust", seed=0, vary_object=True))
    targets, poses, events = [], [], []

    def on_tick(rec):
        events.extend(rec.events)
        if ep.stage.value == "regrasp":
            targets.append(np.array(ep.rig.hand.target))
            poses.append((ep.rig.time, ep.rig.wrist.commanded_pose().position.copy()))

    original = transport.ComStage
    if budget is not None:
        transport.ComStage = Budgeted
    try:
        res = ep.run(on_tick)
    finally:
        transport.ComStage = original
    return ep, res, targets, poses, events


def test_the_regrasp_stays_in_its_limits_and_its_time_is_reported():
    ep, res, targets, poses, _ = _run_shampoo()
    com = ep.com
    assert res.regrasps >= 1 and com.regrasps == res.regrasps
    added = com.lift_starts[-1] - com.lift_starts[0]
    assert res.com_time_added == pytest.approx(added) and added == com.time_added
    assert 0.0 < added <= com.params.time_budget
    phases = [p for p, _ in com.phase_log]
    assert phases[:4] == ["down", "open", "move", "closing"]
    t_phase = dict(reversed([(p, t) for p, t in com.phase_log]))  # each phase's first start
    assert t_phase["move"] - t_phase["open"] <= 0.2 + 0.05  # OPEN_TIME at most, and a frame
    lower, upper = ep.rig.hand.lower, ep.rig.hand.upper
    for q in targets:
        assert np.all(q >= lower - 1e-9) and np.all(q <= upper + 1e-9)
    for (t0, p0), (t1, p1) in zip(poses[:-1], poses[1:], strict=True):
        assert np.linalg.norm(p1 - p0) <= MOUNT_MAX_SPEED * (t1 - t0) + 1e-6
    # the regrasp that used to take 2.6-3.1 s from the verdict to the closing's end
    assert com.regrasp_time < 2.0


def test_a_regrasp_that_would_pass_the_budget_is_not_begun():
    ep, res, targets, _, events = _run_shampoo(budget=1.0)
    assert res.regrasps == 0 and not targets and res.com_time_added == 0.0
    assert any("past the 1.0 s budget" in e for e in events)


def test_a_regrasp_closing_is_ended_at_the_budget(monkeypatch):
    """A budget that leaves the regrasp's closing less than its own step budget: the regrasp
    is begun (its closing can reach MIN_REACH, lowered here to 1.3 dq_grasp to widen the
    window) and its closing ends before the budget does, the pads in contact. The budget is
    set 0.06 s (two frames) short of where the shampoo's regrasp (seed 0) ends without one."""
    from tacdexgrasp.episode import com_regrasp

    monkeypatch.setattr(com_regrasp, "MIN_REACH", 1.3)
    _, free, _, _, _ = _run_shampoo()
    budget = free.com_time_added - 0.06
    assert free.regrasps >= 1 and budget > 2.0
    ep, res, targets, _, events = _run_shampoo(budget=budget)
    assert res.regrasps == 1 and targets
    assert any("closing ends at the time budget" in e for e in events)
    assert 0.0 < res.com_time_added <= budget
    assert not res.failure_reason.startswith("no finger sensed")
