"""The servos' goal current as a setting (`--goal-current` on run and bench).

The realistic rig runs the LEAP API's 350 mA unless told otherwise; a configured current
reaches the servos of every method's rig and the improved method's force caps, and a bad one
is refused before anything runs, with the valid range.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.cli import main
from tacdexgrasp.bench import Job, select
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.episode import Episode, EpisodeConfig
from tacdexgrasp.rigs import with_goal_current
from tacdexgrasp.sim.servo import ServoConfig
from tacdexgrasp.sim.xc330 import XC330Config


def test_a_goal_current_sets_the_servos_and_the_improved_methods_caps():
    servo, params = with_goal_current("realistic", 550, None)
    assert isinstance(servo, XC330Config) and servo.goal_current == pytest.approx(0.55)
    assert params.get("joint_torque_cap") == pytest.approx(0.55 * 0.93 / 1.80)
    ideal, _ = with_goal_current("ideal", 300, ControllerParams())
    assert isinstance(ideal, ServoConfig) and ideal.current_limit == pytest.approx(0.3)
    preset = ControllerParams().with_changes(beta1=0.3)
    _, kept = with_goal_current("realistic", 400, preset)
    assert kept.get("beta1") == 0.3  # the rest of a preset is kept
    assert with_goal_current("realistic", None, preset) == (None, preset)


def test_the_rig_of_a_bench_job_runs_its_servos_at_that_current():
    sel = select(["white_box"], ["robust", "bodex"], ["transport"], 1, "realistic", None, 500)
    job = Job("white_box", "bodex", 0, rig=sel.rig, params=sel.params, servo=sel.servo)
    episode = Episode(EpisodeConfig(object=job.object, method=job.method, rig=job.rig,
                                    servo=job.servo, params=job.params))
    cap = episode.rig.hand.drive._tau_max  # (16,) [N*m], each servo's drawn constants
    default = Episode(EpisodeConfig(object="white_box", method="bodex")).rig.hand.drive
    assert np.allclose(cap / default._tau_max, 500 / 350)  # the same seed's servos
    assert episode.method.params.get("joint_torque_cap") == pytest.approx(0.5 * 0.93 / 1.8)


@pytest.mark.parametrize("value", [0, -1, 551, float("nan")])
def test_a_current_outside_the_hands_limit_is_refused_with_the_range(value, capsys):
    assert main(["run", "--goal-current", str(value)]) == 2
    err = capsys.readouterr().err
    assert "--goal-current" in err and "(0, 550] mA" in err
    with pytest.raises(ValueError, match=r"goal-current: .*\(0, 550\] mA"):
        select(["white_box"], ["robust"], ["transport"], 1, "realistic", None, value)


def test_a_real_rig_and_the_fault_bench_refuse_it(tmp_path, capsys):
    with pytest.raises(ValueError, match="rig file"):
        with_goal_current(str(tmp_path / "rig.toml"), 400, None)
    assert main(["bench", "--faults", "--goal-current", "400"]) == 2
    assert "not used by the fault bench" in capsys.readouterr().err


def test_the_bench_summary_names_the_current(tmp_path, capsys):
    code = main(["bench", "--objects", "white_box", "--methods", "robust", "--scenarios",
                 "lift_hold", "--seeds", "1", "--workers", "1", "--rig", "ideal",
                 "--goal-current", "450", "--out", str(tmp_path), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["goal_current_ma"] == 450
    assert "goal current 450 mA" in (tmp_path / "tables.md").read_text()
