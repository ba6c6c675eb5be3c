"""Friction learned from below by a press: before the lift the improved method's wrist presses
down on the object the table holds, the pads slide at their friction, and mu~ keeps what they
showed (`robust.friction_press`, `robust_estimator`, `episode.transport`); the allocation plans
with `robust.plan_share` of what it added. Off by default (docs/reflex.md: the robustness
tests lose with it); PRESS switches it on as measured."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from test_methods import WRIST, frame, observe

from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.registry import COMPOSITIONS
from tacdexgrasp.control.robust_estimator import RobustEstimator
from tacdexgrasp.episode import Episode, episode_config


def _moving(wrist, k: int, speed: float):
    """The wrist at frame k moving vertically at `speed` [m/s] (30 Hz frames)."""
    return replace(wrist, position=wrist.position + np.array([0.0, 0.0, speed * k / 30]))


PRESS = {"friction_press": 0.0015, "inertia_window": 15}
"""The press as docs/reflex.md measured it (with the inertial load)."""


def _estimator(**changes) -> RobustEstimator:
    p = ControllerParams().with_changes(mu_window=5, friction_probe=False,
                                        **{**PRESS, **changes})
    return RobustEstimator(p.estimator, p.robust)


def _feed(est: RobustEstimator, speed: float, ratio: float, frames: int, start: int) -> None:
    for k in range(frames):
        obs = observe(frame(start + k, fn=1.0, ft=(ratio, 0.0)))
        est.observe(replace(obs, wrist=_moving(WRIST, start + k if speed else 0, speed)))


def test_what_the_pads_showed_in_the_press_outlives_the_window():
    """Ratios of 0.7 while the wrist goes down, then a light hold (0.1): the window of 5
    forgets the press, mu~ keeps it (times mu_safety); without the press switch, or when the
    wrist went up instead, mu~ falls back to its floor."""
    pressed, plain, lifted = (_estimator(), _estimator(friction_press=0.0), _estimator())
    for est, speed in ((pressed, -0.004), (plain, -0.004), (lifted, 0.004)):
        _feed(est, speed, 0.7, 10, 1)
        _feed(est, 0.0, 0.1, 20, 11)
    r = pressed.robust
    assert pressed.pressed == pytest.approx(0.7, rel=0.05)
    assert pressed.mu == pytest.approx(r.mu_safety * pressed.pressed)
    assert plain.pressed == 0.0 and plain.mu == r.mu_floor
    assert lifted.pressed == 0.0 and lifted.mu == r.mu_floor
    pressed.reset()
    assert pressed.pressed == 0.0 and pressed.mu == pressed.params.mu_init


def test_only_the_improved_method_presses_and_not_by_default():
    assert ControllerParams().robust.friction_press == 0.0
    assert COMPOSITIONS["robust"].presses_friction
    assert not any(c.presses_friction for name, c in COMPOSITIONS.items() if name != "robust")


def _lift_hold(**changes):
    params = ControllerParams().with_changes(**{**PRESS, **changes})
    ep = Episode(episode_config("bottle", "robust", "lift_hold", 0, params=params))
    records = []
    result = ep.run(on_tick=records.append)
    return result, records


def test_the_press_brings_mu_near_the_truth_from_below_and_the_bottle_is_held():
    """The bottle (true mu 0.78): its hold alone leaves mu~ at 0.64 of the truth; the press
    brings it within 0.8-1.0 of it. The wrist goes down by the press's depth (the table holds
    the bottle: it does not move down) before the lift, and the bottle is held."""
    depth = PRESS["friction_press"]
    pressed, rec = _lift_hold()
    plain, rec_plain = _lift_hold(friction_press=0.0)
    assert pressed.success and plain.success
    assert 0.8 <= pressed.mu_est_over_mu <= 1.0
    assert plain.mu_est_over_mu < 0.8
    start = next(i for i, r in enumerate(rec) if r.stage == "transport")
    z0 = rec[start - 1].wrist_target[2]
    lowest = min(r.wrist_target[2] for r in rec[start:])
    assert lowest == pytest.approx(z0 - depth, abs=1e-6)
    assert any("presses" in e for e in rec[start].events)
    table = rec[start - 1].object_position[2]
    assert min(r.object_position[2] for r in rec[start:start + 25]) > table - 0.5e-3
    assert not any("presses" in e for r in rec_plain for e in r.events)
