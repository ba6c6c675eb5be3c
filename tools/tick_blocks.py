"""Where one controller tick's time goes: p50 [us] of each block of the tick bench.

Wraps the tick's blocks (the contact builder, the estimator and its parts, the allocator and
its parts, the tracker and its PID) with a timer and runs the tick bench's frames through a
method (`perf.tick_bench.run_ticks`). Each wrapper adds about a microsecond, and the parts of
a block are timed inside it, so a block's figure is a little more than the sum of its own.
Read the figures of two trees side by side, run one after the other on the same machine.

    PYTHONPATH=$PWD python3 tools/tick_blocks.py [--method robust] [--ticks 2000]
"""

from __future__ import annotations

import argparse
import functools
import sys
import time

import numpy as np

from tacdexgrasp.control import (
    allocation,
    cone_allocation,
    cone_program,
    estimators,
    external_load,
    force_pid,
    robust_allocation,
    robust_estimator,
    slip_detector,
    socp,
    trackers,
)
from tacdexgrasp.hand import kinematics
from tacdexgrasp.perf import tick_bench

BLOCKS = (
    (kinematics.HandKinematics, "update", "kinematics"),
    (tick_bench, "contacts_from_frame", "contacts"),
    (robust_estimator.RobustEstimator, "observe", "estimator (robust)"),
    (estimators.GraspEstimator, "observe", "estimator (paper's)"),
    (slip_detector.SlipDetector, "observe", "  slip detector"),
    (estimators.FrictionEstimator, "update", "  friction estimate"),
    (estimators.WeightEstimator, "update", "  weight estimate"),
    (external_load.ExternalLoad, "observe", "  external load"),
    (robust_estimator.RobustEstimator, "_reflex_estimate", "  reflex and probe"),
    (robust_allocation.RobustAllocation, "allocate", "allocator (robust)"),
    (cone_allocation.ConeAllocation, "allocate", "allocator (paper's)"),
    (robust_allocation.RobustAllocation, "_caps", "  force caps"),
    (robust_allocation.RobustAllocation, "_update_floors", "  grip floors"),
    (allocation.AllocationProblem, "from_contacts", "  AllocationProblem"),
    (cone_program.ConeProgramAllocator, "solve", "  solve"),
    (socp._Structure, "values", "    Clarabel data"),
    (allocation.AllocationSolution, "from_forces", "    AllocationSolution"),
    (trackers.PidTracker, "track", "tracker"),
    (force_pid.ForcePID, "step", "  force PID"),
)


def _wrap(owner, name: str, label: str, times: dict) -> None:
    """Replace owner.name by a timed call of it (a classmethod stays bound to its class: the
    tick calls it through the class)."""
    inner = getattr(owner, name)

    @functools.wraps(inner)
    def timed(*args, **kwargs):
        t0 = time.perf_counter()
        out = inner(*args, **kwargs)
        times.setdefault(label, []).append(time.perf_counter() - t0)
        return out

    setattr(owner, name, timed)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="robust", choices=tick_bench.TICK_METHODS)
    ap.add_argument("--ticks", type=int, default=2000)
    args = ap.parse_args(argv)
    times: dict[str, list[float]] = {}
    for owner, name, label in BLOCKS:
        _wrap(owner, name, label, times)
    frames = tick_bench.synthetic_frames(args.ticks)
    ticks, reports = tick_bench.run_ticks(args.method, frames)
    skip = tick_bench.WARMUP
    solve = np.median([r.solve_time_s for r in reports[skip:]]) * 1e6
    print(f"{args.method}: tick p50 {np.median(ticks[skip:]) * 1e6:.0f} us (timers included), "
          f"Clarabel update + solve p50 {solve:.0f} us")
    for _, _, label in BLOCKS:
        if label in times:
            print(f"{label:26s} {np.median(times[label][skip:]) * 1e6:7.1f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
