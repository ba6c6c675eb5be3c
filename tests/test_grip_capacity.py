"""The grip capacity program against closed-form cases, and the capacity report on the rig."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from tacdexgrasp.planning.grip_capacity import CapacityError, grip_capacity

PINCH = np.array([[0.0, -0.02, 0.0], [0.0, 0.02, 0.0]])
"""Two pads 4 cm apart on the y axis, pressing towards each other (normals below)."""
INWARD = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])


def test_a_horizontal_pinch_carries_twice_mu_times_the_weaker_cap():
    assert grip_capacity(PINCH, INWARD, np.array([1.0, 1.0]), 0.5) == pytest.approx(1.0, rel=1e-6)
    # the squeeze is one force through both pads: the weaker cap bounds it
    assert grip_capacity(PINCH, INWARD, np.array([0.6, 3.0]), 0.5) == pytest.approx(0.6, rel=1e-6)


def test_normals_tilted_up_carry_part_of_the_weight():
    tilt = np.radians(30.0)
    up = np.array([[0.0, np.cos(tilt), np.sin(tilt)], [0.0, -np.cos(tilt), np.sin(tilt)]])
    expected = 2 * (np.sin(tilt) + 0.5 * np.cos(tilt))
    assert grip_capacity(PINCH, up, np.array([1.0, 1.0]), 0.5) == pytest.approx(expected, rel=1e-6)


def test_the_moment_about_the_centre_of_mass():
    caps = np.array([1.0, 1.0])
    middle = grip_capacity(PINCH, INWARD, caps, 0.5, com=np.array([0.0, 0.0, -0.01]))
    assert middle == pytest.approx(1.0, rel=1e-6)
    # 1 cm towards the second pad: its arm is 1 cm, the first's 3 cm, so it carries 3/4 of
    # the weight within its mu N = 0.5 N: W = 2/3 N
    near = grip_capacity(PINCH, INWARD, caps, 0.5, com=np.array([0.0, 0.01, 0.0]))
    assert near == pytest.approx(2.0 / 3.0, rel=1e-6)
    # off the pinch line: two point contacts give no moment about the line joining them
    assert grip_capacity(PINCH, INWARD, caps, 0.5, com=np.array([0.03, 0.0, 0.0])) < 1e-6


def test_spread_fingers_hold_an_off_centre_mass_but_less_weight():
    # a thumb at x = 0 against two fingers at x = +-4 cm
    points = np.array([[0.0, -0.02, 0.0], [-0.04, 0.02, 0.0], [0.04, 0.02, 0.0]])
    normals = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, -1.0, 0.0]])
    caps = np.array([2.0, 1.0, 1.0])
    centred = grip_capacity(points, normals, caps, 0.5, com=np.zeros(3))
    off = grip_capacity(points, normals, caps, 0.5, com=np.array([0.02, 0.0, 0.0]))
    assert centred == pytest.approx(2.0, rel=1e-6)
    assert 0.2 < off < centred


def test_the_load_direction():
    caps = np.array([1.0, 2.0])
    sideways = grip_capacity(PINCH, INWARD, caps, 0.5, direction=(1.0, 0.0, 1.0))
    assert sideways == pytest.approx(1.0, rel=1e-6)  # any load in the tangent plane: 2 mu 1 N
    # along the pinch axis only the pad that pushes that way carries it, up to its cap
    assert grip_capacity(PINCH, INWARD, caps, 0.5, direction=(0, 1, 0)) == pytest.approx(1.0)
    assert grip_capacity(PINCH, INWARD, caps, 0.5, direction=(0, -1, 0)) == pytest.approx(2.0)


@pytest.mark.parametrize(
    "args, match",
    [
        ((PINCH, INWARD[:1], np.ones(2), 0.5), "normals"),
        ((PINCH, INWARD, np.array([1.0, -1.0]), 0.5), ">= 0"),
        ((PINCH, INWARD, np.ones(2), float("nan")), "finite"),
        ((PINCH * np.nan, INWARD, np.ones(2), 0.5), "finite"),
    ],
)
def test_bad_input_is_refused_with_what_is_valid(args, match):
    with pytest.raises(CapacityError, match=match):
        grip_capacity(*args)
    with pytest.raises(CapacityError, match="direction"):
        grip_capacity(PINCH, INWARD, np.ones(2), 0.5, direction=(0, 0, 0))


def test_the_report_on_the_realistic_rig():
    """The command prints one row per object; its ratios are ordered as their definitions
    require (the moment can only lower what the force alone allows; the improved method's
    own view, with its caps at 0.8 and 0.9 of mu, is below the hardware's)."""
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "tacdexgrasp.perf.capacity_report",
            "--objects",
            "bottle",
            "shampoo",
            "--pushes",
            "--json",
        ],  # fmt: skip
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    )
    rows = {r["object"]: r for r in json.loads(out.stdout)["rows"]}
    for row in rows.values():
        assert row["moment"] <= row["force"] + 1e-6
        assert row["plan_view"] < row["force"]
        assert row["pushes"]["+z"] is None
        assert all(r <= row["force"] * np.sqrt(2) for d, r in row["pushes"].items() if r)
        fingers = next(word for word in row["plan"].split() if "+" in word)
        assert set(row["caps"]) == set(fingers.split("+"))
    # the bottle is well within the full hand; the shampoo, 180 g at mu 0.35-0.4, held
    # 2.8 cm off its centre of mass, is not holdable (its moment below 1.2 of the weight)
    assert rows["bottle"]["moment"] > 2.0
    assert rows["shampoo"]["moment"] < 1.2 < rows["shampoo"]["force"]


def test_an_episode_reports_its_plans_capacity():
    """The episode measures the capacity of the grasp it plans, as the report does (same rig,
    seed, plan); a grasp that no controller can hold reads below 1 before any tick of it."""
    from tacdexgrasp.episode import Episode, EpisodeConfig
    from tacdexgrasp.perf.capacity_report import capacity_row

    episode = Episode(EpisodeConfig(object="bottle", seed=0, rig="realistic"))
    assert np.isnan(episode.metrics.result().grip_capacity_over_g)  # no plan yet
    episode.run_approach()
    measured = episode.metrics.result().grip_capacity_over_g
    assert measured == pytest.approx(capacity_row("bottle", 0)["moment"], rel=1e-6)
    assert "grip_capacity_over_g" in episode.metrics.result().summary()


def test_the_report_says_which_objects_cannot_be_held():
    """`perf capacity` prints a header and, under each row, a verdict a reader can act on."""
    from tacdexgrasp.perf.capacity_report import HEADER, verdict

    row = {"object": "shampoo", "plan": "pinch thumb+index", "needed": 1.2}
    shampoo = {**row, "force": 0.92, "moment": 0.51, "plan_view": 0.69}
    assert verdict(shampoo).startswith("cannot be held: ")
    assert "0.51 x the weight" in verdict(shampoo)
    tight = {**row, "force": 2.0, "moment": 1.5, "plan_view": 1.1}
    assert verdict(tight).startswith("cannot be held by the improved method")
    bottle = {**row, "force": 3.0, "moment": 2.5, "plan_view": 1.5}
    assert verdict(bottle).startswith("can be held: 2.50 x the weight")
    assert verdict({**row, "plan": "planning failed: no points"}).startswith("no grasp planned")
    assert "object weights" in HEADER and "1.2" in HEADER
