"""The simulated ground truth's Python path for a few contacts (`SimGroundTruth.part_forces`,
`touches_table`) against its numpy path: the same forces, bit for bit, and the same answer,
through grasps of a rigid and a deformable object."""

from __future__ import annotations

import numpy as np
import pytest

from tacdexgrasp.episode import Episode
from tacdexgrasp.evaluation.bench import Job
from tacdexgrasp.evaluation.shared_approach import episode_config
from tacdexgrasp.sim import truth as truth_module


@pytest.mark.parametrize("obj", ["bottle", "soft_toy"])
def test_the_few_contacts_path_is_the_numpy_path(obj, monkeypatch):
    episode = Episode(episode_config(Job(obj, "robust", 0, "transport", rig="ideal")))
    truth = episode.truth
    compared = {"few": 0, "touching": 0, "many": 0}

    def check(record):
        data = episode.rig.data
        few = truth._few_object_contacts(episode.rig.model, data)
        forces, table = truth.part_forces(), truth.touches_table()
        with monkeypatch.context() as m:
            m.setattr(truth, "_few_object_contacts", lambda model, data: None)
            assert forces.tobytes() == truth.part_forces().tobytes()
            assert table == truth.touches_table()
        if few is not None:
            compared["few"] += 1
            compared["touching"] += bool(forces.sum() > 0)
        elif data.ncon > truth_module._FEW_CONTACTS:
            compared["many"] += 1

    episode.run_approach(check)
    episode.run_grasp(check)
    for _ in range(60):
        check(episode.tick())
    if obj == "bottle":  # the rigid object goes through the Python path, in contact
        assert compared["few"] > 50 and compared["touching"] > 20
    assert np.isfinite(truth.part_forces()).all()
