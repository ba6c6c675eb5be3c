"""Bench episodes that share their approach (tacdexgrasp.evaluation.shared_approach).

A group of jobs that differ in method and scenario gives, bit for bit, the results each job
gives on its own (short disturbance episodes on the realistic rig: one job forked after the
approach, one after the closing); jobs are grouped only by what their start depends on; a
child that fails costs a rerun, never numbers; and the method can only be switched where
nothing of it ran.
"""

from __future__ import annotations

import json
import os

import pytest

from tacdexgrasp.episode import Episode, StageError
from tacdexgrasp.evaluation.bench import Job, run_job
from tacdexgrasp.evaluation.shared_approach import (
    episode_config,
    group_jobs,
    run_group,
    split_groups,
)
from tacdexgrasp.perf.episode_bench import _digest

pytestmark = [
    pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork"),
    pytest.mark.xdist_group("shared_approach"),  # module fixtures, tests in order
]


def _same(a, b) -> bool:
    return (json.dumps(a.summary()) == json.dumps(b.summary())  # NaN estimates compare equal
            and _digest(a.traces) == _digest(b.traces) and len(a.traces["time"]) > 0)


JOBS = [Job("white_box", "robust", 1, "disturb-y"), Job("white_box", "bodex", 1, "disturb-y"),
        Job("white_box", "robust", 1, "disturb+z")]


@pytest.fixture(scope="module")
def alone():
    """Each of JOBS run on its own."""
    return [run_job(job) for job in JOBS]


def test_a_shared_approach_gives_each_jobs_own_result_bit_for_bit(alone):
    shared = run_group(JOBS, run_job)
    assert [r.method for r in shared] == ["robust", "bodex", "robust"]
    for a, b in zip(alone, shared, strict=True):
        assert _same(a, b)
    assert alone[0].summary() != alone[2].summary()  # the scenarios really differ


def test_jobs_group_only_by_what_their_start_depends_on():
    jobs = [Job("apple", "robust", 0), Job("apple", "bodex", 0, "shake"),
            Job("apple", "robust", 1), Job("bottle", "robust", 0),
            Job("apple", "cop", 0, rig="ideal"), Job("apple", "cop", 0),
            Job("apple", "cop", 0, record_dir="rec"), Job("apple", "tacdexgrasp", 0,
                                                          record_dir="rec")]
    assert group_jobs(jobs) == [[0, 1, 5], [2], [3], [4], [6], [7]]


def test_fewer_groups_than_workers_are_split_so_that_none_idles():
    assert split_groups([[0, 1, 2, 3, 4, 5]], 2) == [[0, 1, 2], [3, 4, 5]]
    assert split_groups([[0, 1, 2], [3]], 3) == [[3], [0], [1, 2]]
    assert split_groups([[0], [1]], 4) == [[0], [1]]  # nothing left to split
    assert split_groups([[0, 1], [2, 3]], 2) == [[0, 1], [2, 3]]
    assert split_groups([], 2) == []


def test_a_failing_child_costs_a_rerun_not_numbers(alone, monkeypatch):
    def broken(self, method, scenario):
        raise RuntimeError("the child fails")

    monkeypatch.setattr(Episode, "switch_method", broken)  # the forked child inherits it
    reruns = []

    def run_one(job):
        reruns.append(job.method)
        return run_job(job)

    shared = run_group(JOBS[:2], run_one)
    assert reruns == ["bodex"]  # the first job finished in this process, the other rerun
    assert all(_same(a, b) for a, b in zip(alone, shared, strict=False))


def test_the_method_switches_only_where_none_of_it_has_run():
    episode = Episode(episode_config(Job("white_box", "robust", 0, "lift_hold")))
    with pytest.raises(StageError, match="only right after"):
        episode.switch_method("bodex", "lift_hold")
    assert episode.run_approach()
    episode.switch_method("cop", "push")
    assert episode.method.name == "cop" and episode.scenario.name == "push"
    assert episode.run_grasp()
    with pytest.raises(StageError, match="closes the hand otherwise"):
        episode.switch_method("bodex", "push")  # its squeeze closing did not run
    episode.switch_method("tacdexgrasp", "lift_hold")
    assert episode.method.closing_done  # it took over the finished closing
    episode.tick()
    with pytest.raises(StageError):
        episode.switch_method("robust", "push")
