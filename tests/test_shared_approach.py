"""Bench episodes that share their approach (tacdexgrasp.shared_approach).

A group of jobs that differ in method and scenario gives, bit for bit, the results each job
gives on its own (short episodes on the realistic rig, two methods x two scenarios, one with
a disturbance); jobs are grouped only by what their start depends on; a child that fails
costs a rerun, never numbers; and the method can only be switched where nothing of it ran.
"""

from __future__ import annotations

import json
import os

import pytest

from tacdexgrasp.bench import Job, run_job
from tacdexgrasp.episode import Episode, StageError
from tacdexgrasp.perf.episode_bench import _digest
from tacdexgrasp.shared_approach import episode_config, group_jobs, run_group

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")


def _same(a, b) -> bool:
    return (json.dumps(a.summary()) == json.dumps(b.summary())  # NaN estimates compare equal
            and _digest(a.traces) == _digest(b.traces) and len(a.traces["time"]) > 0)


def test_a_shared_approach_gives_each_jobs_own_result_bit_for_bit():
    jobs = [Job("white_box", m, 1, sc) for sc in ("disturb-y", "lift_hold")
            for m in ("robust", "bodex")]
    alone = [run_job(job) for job in jobs]
    shared = run_group(jobs, run_job)
    assert [r.method for r in shared] == ["robust", "bodex", "robust", "bodex"]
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


def test_a_failing_child_costs_a_rerun_not_numbers(monkeypatch):
    jobs = [Job("white_box", m, 0, "disturb+z") for m in ("robust", "cop")]
    expected = [run_job(job) for job in jobs]

    def broken(self, method, scenario):
        raise RuntimeError("the child fails")

    monkeypatch.setattr(Episode, "switch_method", broken)  # the forked child inherits it
    reruns = []

    def run_one(job):
        reruns.append(job.method)
        return run_job(job)

    shared = run_group(jobs, run_one)
    assert reruns == ["cop"]  # the first job finished in this process, the other rerun
    assert all(_same(a, b) for a, b in zip(expected, shared, strict=True))


def test_the_method_switches_only_where_none_of_it_has_run():
    episode = Episode(episode_config(Job("white_box", "robust", 0, "lift_hold")))
    with pytest.raises(StageError, match="only right after run_approach"):
        episode.switch_method("bodex", "lift_hold")
    assert episode.run_approach()
    episode.switch_method("bodex", "push")
    assert episode.method.name == "bodex" and episode.scenario.name == "push"
    episode.tick()
    with pytest.raises(StageError):
        episode.switch_method("cop", "push")
