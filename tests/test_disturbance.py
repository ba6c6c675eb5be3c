"""The six-direction disturbance test of the public simulation protocol."""

import pytest

from tacdexgrasp.evaluation.bench import select
from tacdexgrasp.runtime.scenarios import DISTURB_SCENARIOS, disturb_scenario, get_scenario


def test_disturb_names_the_six_directions():
    assert select(objects="white_box", scenarios="disturb").scenarios == DISTURB_SCENARIOS
    assert len(DISTURB_SCENARIOS) == 6
    for d in ("+x", "-x", "+y", "-y", "+z", "-z"):
        (event,) = get_scenario(disturb_scenario(d)).events
        assert event.kind == "push_weight" and event.duration == 2.0
    with pytest.raises(ValueError, match=r"valid: \+x, -x"):
        disturb_scenario("up")


def test_a_disturbance_pushes_with_the_objects_weight_times_the_scale():
    from tacdexgrasp.episode import Episode, EpisodeConfig

    ep = Episode(EpisodeConfig(object="white_box", scenario="disturb+y", force_scale=2.0,
                               rig="ideal"))
    pushes = []
    ep.push = lambda force, duration: pushes.append((force, duration))
    ep.run()
    ((force, duration),) = pushes
    weight = ep.truth.object_mass() * 9.81
    assert force == pytest.approx([0.0, 2.0 * weight, 0.0]) and duration == 2.0
