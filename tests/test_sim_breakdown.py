"""perf.sim_breakdown: the parts of one episode cover it, each counted where it runs."""

import pytest

from tacdexgrasp.perf.sim_breakdown import PARTS, run_breakdown


def test_the_parts_add_up_to_the_episode_and_are_counted_per_step_and_tick():
    out = run_breakdown("bottle", seed=0, repeat=1)
    rows = {r["part"]: r for r in out["rows"]}
    assert list(rows) == [p for p, _ in PARTS]
    assert out["steps"] > 10 * out["ticks"] > 0  # 1 kHz physics, ~30 Hz frames
    assert out["sensor_events"] >= out["ticks"]
    assert out["solver_iterations_mean"] >= 1.0
    for name, row in rows.items():
        if name != "outside":  # the rest may be any sign within the timers' own cost
            assert row["s_total"] >= 0.0, name
    assert sum(r["s_total"] for r in rows.values()) == pytest.approx(out["wall_s"], rel=1e-9)
    assert rows["mj_step"]["s_total"] > 0 and rows["actuate"]["s_total"] > 0
    per_step = rows["mj_step"]["us_each"] * out["steps"] / 1e6
    assert per_step == pytest.approx(rows["mj_step"]["s_total"])
