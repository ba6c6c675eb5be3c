"""Bench episodes that share their start: one approach, forked for each method and scenario.

Episodes of one object, seed, rig, servo configuration and parameter set differ only from the
closing on: the settle, the grasp prediction and the approach run before any method acts (an
Episode builds its method but first calls it when the closing begins) and before any scenario
applies; and methods with the same closing block (all but BODex) also close the hand alike.
`run_group` runs one job's episode and forks the process where each other job's own part
begins: after the approach (`Episode.run_approach`) for a job that closes otherwise, after
the closing (`Episode.run_grasp`) for one that closes alike. The child goes on with the job's
method and scenario (`Episode.switch_method`, `Episode.finish`) and sends its result back
through a pipe; the parent finishes its own job. A forked child starts from exactly the state
that part left, so each result is bit for bit the one `bench.run_job` gives on its own
(tests/test_shared_approach.py); the approach, the planning and most closings are paid once
per group instead of once per method.

Jobs run one by one instead where there is no fork (other systems), where they record (a
recording starts with the episode), and for a job whose child fails (it is then run again in
this process, costing time, never numbers).
"""

from __future__ import annotations

import gc
import os
import pickle

from tacdexgrasp.control.registry import COMPOSITIONS
from tacdexgrasp.episode import Episode, EpisodeConfig
from tacdexgrasp.episode import episode_config as config_of_options
from tacdexgrasp.runtime.metrics import EpisodeResult


def episode_config(job) -> EpisodeConfig:
    """The EpisodeConfig of a bench job (`bench.Job`), as `bench.run_job` builds it."""
    return config_of_options(
        job.object, job.method, job.scenario, job.seed, job.rig, params=job.params,
        servo=job.servo,
    )


def start_key(job) -> tuple:
    """What an episode's start depends on: jobs with equal keys share their approach."""
    return (job.object, job.seed, job.rig, job.params, job.servo, job.record_dir)


def group_jobs(jobs) -> list[list[int]]:
    """Indices of `jobs` in groups of equal `start_key`, in first-seen order; a job that
    records is a group of its own."""
    groups: list[list[int]] = []
    keys: list[tuple] = []
    for i, job in enumerate(jobs):
        key = start_key(job)
        if job.record_dir is None and key in keys:
            groups[keys.index(key)].append(i)
        else:
            keys.append(key)
            groups.append([i])
    return groups


def split_groups(groups: list[list[int]], workers: int) -> list[list[int]]:
    """`groups` with the largest split in halves until there are at least `workers` of them
    (or each holds one job): with fewer groups than workers, sharing would leave one idle."""
    groups = [list(g) for g in groups]
    while len(groups) < workers and any(len(g) > 1 for g in groups):
        big = max(groups, key=len)
        groups.remove(big)
        groups += [big[: len(big) // 2], big[len(big) // 2 :]]
    return groups


def run_group(jobs, run_one) -> list[EpisodeResult]:
    """Results of jobs that share one start (`group_jobs`), in order; run_one(job) runs a job
    on its own (`bench.run_job`), where a group cannot share.

    The job to lead is one whose closing most of the others share; the others fork where
    their own part begins: after the closing if they close the hand as the lead does, else
    after the approach."""
    jobs = list(jobs)
    if len(jobs) == 1 or not hasattr(os, "fork") or jobs[0].record_dir is not None:
        return [run_one(job) for job in jobs]
    closings = [COMPOSITIONS[job.method].closing for job in jobs]
    lead = max(range(len(jobs)), key=lambda i: sum(c is closings[i] for c in closings))
    after_grasp = [i != lead and closings[i] is closings[lead] for i in range(len(jobs))]
    episode = Episode(episode_config(jobs[lead]))
    results: list[EpisodeResult | None] = [None] * len(jobs)
    if episode.run_approach():
        _fork_each(episode, jobs, results, [i != lead and not a for i, a in enumerate(after_grasp)])
        if episode.run_grasp():
            _fork_each(episode, jobs, results, after_grasp)
    results[lead] = episode.finish()
    return [r if r is not None else run_one(job) for r, job in zip(results, jobs, strict=True)]


def _fork_each(episode: Episode, jobs, results: list, which: list[bool]) -> None:
    """results[i] = jobs[i] finished from `episode` in a forked child, where which[i]."""
    gc.freeze()  # the objects at the forks: no collection writes to them, no page copied
    try:
        for i, job in enumerate(jobs):
            if which[i]:
                results[i] = _forked(episode, job)
    finally:
        gc.unfreeze()


def _forked(episode: Episode, job) -> EpisodeResult | None:
    """`job`'s result, finished from `episode` in a forked child; None if the child failed."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: finish the job, send the result, leave without cleanup
        status = 1
        try:
            os.close(read)
            episode.switch_method(job.method, job.scenario)
            data = pickle.dumps(episode.finish(), protocol=pickle.HIGHEST_PROTOCOL)
            with os.fdopen(write, "wb") as pipe:
                pipe.write(data)
            status = 0
        finally:
            os._exit(status)
    os.close(write)
    with os.fdopen(read, "rb") as pipe:
        data = pipe.read()
    _, status = os.waitpid(pid, 0)
    if status != 0 or not data:
        return None
    try:
        return pickle.loads(data)
    except Exception:  # a truncated or foreign message: run the job again
        return None
