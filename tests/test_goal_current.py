"""The servos' current limit: one fact from the rig to the controller.

Every rig, simulated or real, reports its joints' torque at its configured current
(`hardware.Hand.torque_limit`); the Episode sets the controller's force caps from it, whatever
the parameters say. The default is the full LEAP hand's 550 mA; `--goal-current 350` models
the LEAP Hand lite. A bad current is refused before anything runs, with the valid range.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.cli import main
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.episode import Episode, EpisodeConfig
from tacdexgrasp.evaluation.bench import Job, select
from tacdexgrasp.hand.leap_hand import FULL_HAND_CURRENT, LITE_HAND_CURRENT, joint_torque_limit
from tacdexgrasp.runtime.rigs import servo_at_current
from tacdexgrasp.sim.servo import ServoConfig
from tacdexgrasp.sim.xc330 import XC330Config

XC330_N_M_PER_A = 0.93 / 1.80  # e-manual: 0.93 N*m stall torque at 1.80 A


def test_the_rigs_default_to_the_full_hand_and_the_caps_follow_the_rig():
    assert FULL_HAND_CURRENT == 0.55 and LITE_HAND_CURRENT == 0.35
    realistic = Episode(EpisodeConfig(object="white_box", method="robust"))
    full = 0.55 * XC330_N_M_PER_A
    assert realistic.rig.hand.torque_limit == pytest.approx(full)
    assert realistic.method.params.get("joint_torque_cap") == pytest.approx(full)
    ideal = Episode(EpisodeConfig(object="white_box", method="robust", rig="ideal"))
    assert ideal.rig.hand.torque_limit == pytest.approx(ideal.rig.servo.torque_cap)
    assert ideal.method.params.get("joint_torque_cap") == pytest.approx(ideal.rig.servo.torque_cap)


def test_parameters_cannot_claim_another_strength_than_the_rigs():
    stale = ControllerParams().with_changes(joint_torque_cap=0.5, beta1=0.3)
    lite = servo_at_current("realistic", 350)
    episode = Episode(EpisodeConfig(object="white_box", method="robust", params=stale,
                                    servo=lite))
    assert episode.method.params.get("joint_torque_cap") == pytest.approx(
        joint_torque_limit(LITE_HAND_CURRENT))
    assert episode.method.params.get("beta1") == 0.3  # the rest of a preset is kept
    episode.update_params(stale.with_changes(beta1=0.4))  # a console retune keeps it too
    assert episode.method.params.get("joint_torque_cap") == pytest.approx(0.35 * XC330_N_M_PER_A)
    assert episode.method.params.get("beta1") == 0.4


def test_a_goal_current_sets_the_servos():
    servo = servo_at_current("realistic", 350)
    assert isinstance(servo, XC330Config) and servo.goal_current == pytest.approx(0.35)
    assert servo.torque_cap == pytest.approx(0.35 * XC330_N_M_PER_A)
    ideal = servo_at_current("ideal", 300)
    assert isinstance(ideal, ServoConfig) and ideal.current_limit == pytest.approx(0.3)
    assert servo_at_current("realistic", None) is None


def test_the_rig_of_a_bench_job_runs_its_servos_at_that_current():
    sel = select(["white_box"], ["robust", "bodex"], ["transport"], 1, "realistic", None, 350)
    job = Job("white_box", "bodex", 0, rig=sel.rig, params=sel.params, servo=sel.servo)
    episode = Episode(EpisodeConfig(object=job.object, method=job.method, rig=job.rig,
                                    servo=job.servo, params=job.params))
    cap = episode.rig.hand.drive._tau_max  # (16,) [N*m], each servo's drawn constants
    default = Episode(EpisodeConfig(object="white_box", method="bodex")).rig.hand.drive
    assert np.allclose(cap / default._tau_max, 350 / 550)  # the same seed's servos
    assert episode.method.params.get("joint_torque_cap") == pytest.approx(0.35 * 0.93 / 1.8)


@pytest.mark.parametrize("value", [0, -1, 551, float("nan")])
def test_a_current_outside_the_hands_limit_is_refused_with_the_range(value, capsys):
    assert main(["run", "--goal-current", str(value)]) == 2
    err = capsys.readouterr().err
    assert "--goal-current" in err and "(0, 550] mA" in err
    with pytest.raises(ValueError, match=r"goal-current: .*\(0, 550\] mA"):
        select(["white_box"], ["robust"], ["transport"], 1, "realistic", None, value)


def test_a_real_rig_and_the_fault_bench_refuse_it(tmp_path, capsys):
    with pytest.raises(ValueError, match="rig file"):
        servo_at_current(str(tmp_path / "rig.toml"), 400)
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
