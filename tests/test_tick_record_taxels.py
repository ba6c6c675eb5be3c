"""A tick record's taxels: every pad's as the sensors sent it, non-finite values as 0, a
missing pad or one of another grid as zeros."""

import numpy as np

from tacdexgrasp.control.method import TickReport
from tacdexgrasp.core.types import FINGERS, PadReading, TactileFrame
from tacdexgrasp.runtime.tick_record import TickRecord
from tacdexgrasp.sim.factory import make_sim_rig


def _record(rig, frame):
    return TickRecord.from_tick(
        rig, rig.truth, None, TickReport(rig.hand.target), tick=1, stage="idle", method="m",
        tick_time=0.0, raw_frame=frame, mu_init=0.5, gamma_up=10.0, events=(), faults=(),
        control_stage="", controller_params="",
    )  # fmt: skip


def test_taxels_copied_with_non_finite_values_as_zero():
    rig = make_sim_rig("ideal", "bottle")
    rows, cols = rig.taxel_grid
    rng = np.random.default_rng(3)
    positions = np.zeros((rows, cols, 2))
    forces = {f: rng.normal(size=(rows, cols, 3)) for f in FINGERS}
    bad = forces[FINGERS[1]]
    bad[0, 0, 2], bad[1, 2, 0], bad[3, 3, 1] = np.nan, np.inf, -np.inf
    pads = {f: PadReading(f, forces[f].copy(), positions) for f in FINGERS[:3]}
    pads[FINGERS[2]] = PadReading(FINGERS[2], np.ones((rows + 1, cols, 3)), positions)
    frame = TactileFrame(0.0, 1, pads)
    taxels = _record(rig, frame).taxels
    assert np.isfinite(taxels).all()
    assert np.array_equal(taxels[0], forces[FINGERS[0]])
    expected = np.where(np.isfinite(bad), bad, 0.0)
    assert np.array_equal(taxels[1], expected)
    assert taxels[1][0, 0, 2] == 0.0 and taxels[1][1, 2, 0] == 0.0
    assert np.all(taxels[2] == 0.0)  # another grid: not taken
    assert np.all(taxels[3] == 0.0)  # missing
    assert np.isnan(frame.pads[FINGERS[1]].taxel_forces[0, 0, 2])  # the frame is untouched
    assert np.all(_record(rig, None).taxels == 0.0)
