"""One function builds an EpisodeConfig from options (`episode.episode_config`): the CLI's
run, the console, the bench, the fault bench and perf give equal options equal configs."""

from __future__ import annotations

import argparse

import pytest

from app.console.options import config_from_args
from tacdexgrasp import episode as episode_module
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.episode import EpisodeConfig, episode_config
from tacdexgrasp.evaluation.bench import Job
from tacdexgrasp.evaluation.shared_approach import episode_config as bench_config
from tacdexgrasp.perf import episode_bench
from tacdexgrasp.runtime.rigs import servo_at_current


def test_a_seed_above_zero_varies_the_object_and_defaults_fill_the_rest():
    assert not episode_config("bottle", seed=0).vary_object
    config = episode_config("bottle", "robust", "lift_hold", 3, "ideal")
    assert config == EpisodeConfig(object="bottle", method="robust", scenario="lift_hold",
                                   seed=3, vary_object=True, rig="ideal",
                                   params=ControllerParams())


def test_the_console_and_the_bench_build_the_same_config():
    params = ControllerParams().with_changes(beta1=0.2)
    job = Job("apple", "tacdexgrasp", 2, "shake", rig="realistic", params=params)
    args = argparse.Namespace(object="apple", method="tacdexgrasp", scenario="shake", seed=2,
                              params=None, rig="realistic")
    console = config_from_args(args)
    assert bench_config(job) == episode_config("apple", "tacdexgrasp", "shake", 2,
                                               params=params)
    assert console == episode_config("apple", "tacdexgrasp", "shake", 2)


class _Built(Exception):
    pass


def test_perf_runs_the_benchs_config_with_its_servo(monkeypatch):
    """perf.episode_bench said it built configs "exactly as the bench does" but left out the
    servo: a goal current set on a job was lost."""
    servo = servo_at_current("realistic", 350)
    job = Job("white_box", "robust", 1, rig="realistic", servo=servo)
    seen = []

    def fake_episode(config):
        seen.append(config)
        raise _Built

    monkeypatch.setattr(episode_module, "Episode", fake_episode)
    with pytest.raises(_Built):
        episode_bench.run_episode(job)
    assert seen == [bench_config(job)] and seen[0].servo == servo
