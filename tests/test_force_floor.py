"""The force floor program against closed forms, and an episode's F_max over its floor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tacdexgrasp.episode import Episode, EpisodeConfig
from tacdexgrasp.planning.force_floor import force_floor
from tacdexgrasp.planning.grip_capacity import CapacityError

PINCH = np.array([[0.0, -0.02, 0.0], [0.0, 0.02, 0.0]])
INWARD = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])


@pytest.mark.parametrize("mu", [0.3, 0.45, 1.0])
def test_a_horizontal_pinch_needs_sqrt_one_plus_one_over_mu_squared(mu):
    assert force_floor(PINCH, INWARD, mu, 2.0) / 2.0 == pytest.approx(
        math.sqrt(1 + 1 / mu**2), rel=1e-6)
    # the centre of mass on the pinch line adds no moment to balance
    centred = force_floor(PINCH, INWARD, mu, 2.0, com=np.zeros(3))
    assert centred == pytest.approx(force_floor(PINCH, INWARD, mu, 2.0), rel=1e-6)


def test_normals_tilted_up_lower_the_floor_to_the_cone_edge():
    tilt, mu = np.radians(30.0), 0.45
    up = np.array([[0.0, np.cos(tilt), np.sin(tilt)], [0.0, -np.cos(tilt), np.sin(tilt)]])
    # each force along its cone's upper edge, at tilt + atan(mu) above the horizontal
    expected = 1.0 / math.sin(tilt + math.atan(mu))
    assert force_floor(PINCH, up, mu, 1.0) == pytest.approx(expected, rel=1e-6)


def test_caps_and_moments_it_cannot_meet_give_nan():
    mu = 0.5  # each pad needs 1 / (2 mu) = 1 N of normal force for 1 N
    assert force_floor(PINCH, INWARD, mu, 1.0, caps=np.array([1.01, 1.01])) == pytest.approx(
        math.sqrt(5), rel=1e-5)
    assert math.isnan(force_floor(PINCH, INWARD, mu, 1.0, caps=np.array([0.9, 2.0])))
    # off the pinch line two point contacts cannot balance the weight's moment
    assert math.isnan(force_floor(PINCH, INWARD, mu, 1.0, com=np.array([0.03, 0.0, 0.0])))


@pytest.mark.parametrize("args", [
    (PINCH[:1], INWARD, 0.5, 1.0), (PINCH, INWARD, -0.1, 1.0), (PINCH, INWARD, 0.5, 0.0),
    (PINCH * np.nan, INWARD, 0.5, 1.0),
])
def test_bad_contacts_are_refused(args):
    with pytest.raises(CapacityError):
        force_floor(*args)


def test_an_episode_reports_f_max_over_its_floor():
    episode = Episode(EpisodeConfig(object="bottle", method="robust", scenario="lift_hold"))
    result = episode.run()
    assert 1.0 <= result.force_floor_over_g <= result.f_max_over_g  # no hold below its floor
    assert result.f_max_over_floor == pytest.approx(
        result.f_max_over_g / result.force_floor_over_g)
    mu = result.friction  # a pinch needs at most the horizontal pinch's floor
    assert result.force_floor_over_g <= math.sqrt(1 + 1 / mu**2) + 1e-6
