"""Planning time: `plan_grasp` on the built-in objects and the unseen-object set.

For each object (the built-in ones and every `tests/unseen_objects/*.toml`) and seed, the
ideal rig's camera captures the segmented cloud once (not timed); then `plan_grasp` is timed
on it. One untimed plan first fills the caches (URDF boxes, fingertip reach, solvers).
Prints one line per plan (kind, fingers, force score, time) and the p50 / p95 / max of the
wall time [ms], and the p50 / p95 of the process's CPU time [ms] (on a shared machine the
wall time also counts the other processes' turns).

    python -m tacdexgrasp.perf.plan_bench [--seeds 3] [--json]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from tacdexgrasp.core import strict_json

UNSEEN_DIR = Path(__file__).resolve().parents[2] / "tests" / "unseen_objects"
"""The unseen-object set (object files), when the source tree is at hand."""


def bench_objects() -> list[str]:
    """Built-in object names, then the unseen-object files."""
    from tacdexgrasp.objects import BUILTIN_OBJECTS

    unseen = sorted(str(p) for p in UNSEEN_DIR.glob("*.toml")) if UNSEEN_DIR.is_dir() else []
    return list(BUILTIN_OBJECTS) + unseen


def capture_clouds(objects: list[str], seeds: int) -> list[tuple[str, int, np.ndarray]]:
    """(object name, seed, cloud (N, 3) [m]) from the ideal rig's camera, object at rest."""
    from tacdexgrasp.runtime.rigs import build_rig

    out = []
    for obj in objects:
        for seed in range(seeds):
            rig = build_rig("ideal", obj, seed)
            rig.wait(0.3)
            out.append((Path(obj).stem, seed, np.asarray(rig.camera.capture_object_cloud())))
    return out


def run_plan_bench(seeds: int = 3, verbose: bool = True) -> dict:
    """Time `plan_grasp` on every object and seed; {p50_ms, p95_ms, max_ms, cpu_p50_ms,
    cpu_p95_ms, plans, failed}."""
    from tacdexgrasp.hand.kinematics import HandKinematics
    from tacdexgrasp.planning import GraspPlanningError, plan_grasp

    clouds = capture_clouds(bench_objects(), seeds)
    kin = HandKinematics()
    plan_grasp(clouds[0][2], kin)  # fill the caches
    times, cpu, failed = [], [], []
    for name, seed, cloud in clouds:
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            plan = plan_grasp(cloud, kin)
            line = f"{plan.summary()}, {plan.evaluated} solved"
        except GraspPlanningError as exc:
            failed.append(f"{name}/{seed}")
            line = f"FAILED {exc}"
        dt = time.perf_counter() - t0
        times.append(dt)
        cpu.append(time.process_time() - c0)
        if verbose:
            print(f"{name:>14} seed {seed}: {dt * 1000:6.0f} ms  {line}")
    t, c = np.array(times) * 1000, np.array(cpu) * 1000
    return {
        "p50_ms": float(np.percentile(t, 50)),
        "p95_ms": float(np.percentile(t, 95)),
        "max_ms": float(t.max()),
        "cpu_p50_ms": float(np.percentile(c, 50)),
        "cpu_p95_ms": float(np.percentile(c, 95)),
        "plans": len(t),
        "failed": failed,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="object poses per object")
    parser.add_argument("--json", action="store_true", help="print one JSON object at the end")
    args = parser.parse_args()
    result = run_plan_bench(args.seeds, verbose=not args.json)
    if args.json:
        print(strict_json.dumps(result, indent=2))
    else:
        print(
            f"planning time over {result['plans']} plans: p50 {result['p50_ms']:.0f} ms, "
            f"p95 {result['p95_ms']:.0f} ms, max {result['max_ms']:.0f} ms (CPU p50 "
            f"{result['cpu_p50_ms']:.0f} ms, p95 {result['cpu_p95_ms']:.0f} ms); "
            f"failed: {', '.join(result['failed']) or 'none'}"
        )


if __name__ == "__main__":
    main()
