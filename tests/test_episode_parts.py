"""The Episode's parts on their own, without a rig: the disturbances (`episode.disturbances`)
and the public names of the `tacdexgrasp.episode` package."""

from __future__ import annotations

import numpy as np
import pytest

from tacdexgrasp.core.types import GRAVITY
from tacdexgrasp.episode import Stage, StageError
from tacdexgrasp.episode.disturbances import Disturbances
from tacdexgrasp.runtime.scenarios import Event


class _Truth:
    """The part of `hardware.GroundTruth` the disturbances use."""

    def __init__(self, mass: float):
        self.mass = mass
        self.pushes: list[tuple[list[float], float]] = []

    def object_mass(self) -> float:
        return self.mass

    def add_mass(self, dm: float) -> None:
        self.mass += dm

    def push(self, force, duration: float) -> None:
        self.pushes.append((np.asarray(force, float).tolist(), duration))


class _Metrics:
    def __init__(self):
        self.masses: list[float] = []

    def mass_changed(self, mass: float) -> None:
        self.masses.append(mass)


def _disturbances(mass=0.1, truth=True):
    notes: list[str] = []
    t = _Truth(mass) if truth else None
    return Disturbances(t, _Metrics(), notes.append), t, notes


def test_events_run_in_time_order_when_due_and_push_weight_scales_with_the_true_weight():
    d, truth, notes = _disturbances(mass=0.2)
    d.schedule([Event(2.0, "push", (0.0, 0.5, 0.0), 0.3),
                Event(1.0, "push_weight", (1.0, 0.0, 0.0), 2.0),
                Event(0.5, "add_mass", 0.05)])
    d.run_due(0.4, force_scale=1.5)
    assert truth.pushes == [] and truth.mass == pytest.approx(0.2)
    d.run_due(1.0, force_scale=1.5)  # the mass first (0.5 s), then the push at 0.25 kg
    assert truth.mass == pytest.approx(0.25)
    assert truth.pushes == [([pytest.approx(1.5 * 0.25 * GRAVITY), 0.0, 0.0], 2.0)]
    assert [e.time for e in d.pending] == [2.0]
    d.run_due(5.0, force_scale=1.5)
    assert truth.pushes[-1] == ([0.0, 0.5, 0.0], 0.3) and not d.pending
    assert notes[0].startswith("added 50 g") and len(notes) == 3


def test_a_pour_adds_its_mass_at_its_rate_and_then_stops():
    d, truth, notes = _disturbances(mass=0.01)
    d.pour(0.03, 0.6)
    assert notes == ["pouring 30 g over 0.6 s"]
    for _ in range(3):
        d.run_pours(0.1)  # 5 g per 0.1 s
    assert truth.mass == pytest.approx(0.025)
    for _ in range(10):
        d.run_pours(0.1)
    assert truth.mass == pytest.approx(0.04) and d.pours == []
    with pytest.raises(ValueError, match="mass > 0 kg"):
        d.pour(0.0, 1.0)


def test_without_ground_truth_a_disturbance_is_a_stage_error_that_says_so():
    d, _, notes = _disturbances(truth=False)
    for act in (lambda: d.add_mass(0.01), lambda: d.push((0, 0, 1.0), 0.1),
                lambda: d.pour(0.01, 1.0)):
        with pytest.raises(StageError, match="no simulator"):
            act()
    assert notes == []


def test_the_package_keeps_the_names_other_modules_import():
    import tacdexgrasp.episode as episode

    for name in ("Episode", "EpisodeConfig", "episode_config", "Stage", "StageError", "LEGAL",
                 "HOLDING", "ENGAGED", "GRASP_STAGE_TIMEOUT", "OPEN_WAIT", "Retrace"):
        assert hasattr(episode, name), name
    assert Stage.SETDOWN in episode.ENGAGED and Stage.DONE in episode.HOLDING
