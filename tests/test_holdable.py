"""Table II tells the hand's limits from the controller's: per method and object, how many
episodes had a holdable plan (grip capacity >= 1.2 of the weight, moment included) and how
many of those were held."""

from __future__ import annotations

import math
from dataclasses import replace

from tacdexgrasp.evaluation.tables import TABLE_TWO_CSV_HEAD, table_two, table_two_csv
from tacdexgrasp.runtime.metrics import HOLDABLE_CAPACITY, EpisodeResult


def result(obj: str, method: str, capacity: float, success: bool) -> EpisodeResult:
    return EpisodeResult(
        object=obj, category="rigid", method=method, success=success,
        failure_reason="" if success else "dropped", f_max_over_g=2.0,
        f_peak_contact_over_g=1.0, success_public=success, failure_reason_public="",
        g_est_over_g=1.0, mu_est_over_mu=1.0, max_slip=0.0, max_rotation_deg=0.0, lifted=True,
        criteria={}, criteria_public={}, mass=0.1, friction=0.5,
        grip_capacity_over_g=capacity,
    )


def test_holdable_is_the_capacity_against_its_threshold():
    assert HOLDABLE_CAPACITY == 1.2
    assert result("a", "robust", 1.2, True).holdable is True
    assert result("a", "robust", 1.19, True).holdable is False
    assert result("a", "robust", math.nan, True).holdable is None  # no truth, or a grasp file


def test_table_two_counts_holdable_episodes_and_their_successes_per_method():
    runs = [
        result("apple", "robust", 2.0, True),
        result("apple", "robust", 1.5, False),  # the controller's failure
        result("apple", "robust", 0.8, False),  # the hand's
        result("apple", "cop", 2.0, True),
        result("shampoo", "robust", 0.9, False),
        result("shampoo", "robust", math.nan, True),  # unknown: counted in neither
    ]
    rows = table_two(runs, "robust", ["apple", "shampoo"])
    head = rows[0]
    holdable, among = head.index("Holdable (#/K)"), head.index("Success if holdable")
    apple, shampoo = rows[1], rows[2]
    assert (apple[holdable], apple[among]) == ("2/3", "1/2")
    assert (shampoo[holdable], shampoo[among]) == ("0/1", "-")
    assert table_two(runs, "cop", ["apple"])[1][holdable:among + 1] == ["1/1", "1/1"]
    csv = table_two_csv(runs, "robust", "transport", ["apple", "shampoo"])
    cols = [TABLE_TWO_CSV_HEAD.index(c) for c in ("capacity_known", "holdable",
                                                  "successes_holdable")]
    assert [csv[0][c] for c in cols] == [3, 2, 1]
    assert [csv[1][c] for c in cols] == [1, 0, 0]


def test_a_method_without_estimates_shows_a_dash_not_nan():
    cop = replace(result("apple", "cop", 2.0, True), g_est_over_g=math.nan,
                  mu_est_over_mu=math.nan)  # COP estimates neither
    rows = table_two([cop, result("apple", "robust", 2.0, True)], "cop", ["apple"])
    head = rows[0]
    assert [rows[1][head.index(c)] for c in ("G~/G", "mu~/mu", "F_max/floor")] == ["-"] * 3
    assert table_two([cop], "cop", ["apple"])[1][head.index("F_max/G")] == "2.00"
    csv = table_two_csv([cop], "cop", "transport", ["apple"])[0]
    assert csv[TABLE_TWO_CSV_HEAD.index("mu_est_over_mu")] == ""
