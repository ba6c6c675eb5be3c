"""Object estimate of objects not symmetric along their length (a lying frustum, an egg),
from the simulated camera's cloud: the mirror completion must not invent a far end that the
camera, looking from above, would have seen (`object_estimate.ASYMMETRY_MARGIN`), and the
planned grasp must carry the weight (capacity from the simulation's truth, analysis only)."""

from __future__ import annotations

import numpy as np
import pytest

from tacdexgrasp.core.types import GRAVITY
from tacdexgrasp.episode import Episode, EpisodeConfig
from tacdexgrasp.planning.grip_capacity import plan_capacity
from tacdexgrasp.planning.object_estimate import estimate_object
from tacdexgrasp.runtime.prediction import capture_cloud

FRUSTUM = "tests/family_objects/frustum.toml"  # 120 mm long, 72 -> 40 mm across
EGG = "tests/family_objects/egg.toml"  # 110 mm long, 62 mm across, one end fuller
BOX = "oreo_box"  # symmetric: its estimate must not change


def _episode(obj: str, seed: int) -> Episode:
    ep = Episode(EpisodeConfig(object=obj, method="robust", seed=seed, vary_object=seed > 0))
    ep.rig.wait(0.3)
    return ep


def _estimate(ep: Episode):
    est = estimate_object(capture_cloud(ep.rig.camera))
    position, _ = ep.truth.object_pose()
    return est, position


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tapered_object_is_not_completed_to_twice_its_length(seed):
    est, position = _estimate(_episode(FRUSTUM, seed))
    # the mirror about the top's highest strip (its big end) made it 208-225 mm long and,
    # with the strip taken for the long axis (seed 0), 175 mm across
    assert 0.110 <= est.extents[0] <= 0.135
    assert 0.060 <= est.extents[1] <= 0.080
    # the footprint's centre within 10 mm of the mesh's middle (its origin), not at an end
    assert np.linalg.norm(est.centre[:2] - position[:2]) < 0.010


@pytest.mark.parametrize("seed", [0, 1])
def test_egg_centre_along_its_length_is_the_seen_span_middle(seed):
    est, position = _estimate(_episode(EGG, seed))
    # before: the mirror about the top's vertex gave 116-120 mm; the seen span is ~102 mm
    # (the narrow end's tip faces away from the camera)
    assert 0.095 <= est.extents[0] <= 0.112
    assert abs(est.extents[1] - 0.062) < 0.005
    assert np.linalg.norm(est.centre[:2] - position[:2]) < 0.008


def test_symmetric_box_keeps_the_mirror_about_its_top():
    est, position = _estimate(_episode(BOX, 1))
    assert abs(est.extents[0] - 0.121) < 0.004  # the mirror's length, as before
    assert np.linalg.norm(est.centre[:2] - position[:2]) < 0.003


def test_frustum_plan_is_holdable():
    ep = _episode(FRUSTUM, 1)
    plan = ep.predict()
    assert plan is not None
    truth = ep.truth
    weight = truth.object_mass() * GRAVITY
    capacity = plan_capacity(
        plan,
        ep.kin,
        ep.rig.hand.torque_limit,
        truth.object_friction(),
        weight,
        truth.object_com(),
    )
    # before: 0.59 x the weight (a grasp planned on a doubled, mis-centred object)
    assert capacity >= 1.2
