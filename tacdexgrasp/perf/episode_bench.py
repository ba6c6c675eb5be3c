"""CPU cost of whole bench episodes, in one process, with a fingerprint of each result.

A fixed small set of bench episodes (`evaluation.bench.Job`, run as `run_job` runs them):
objects of each kind x seeds, one method, on the realistic and the ideal rig. It prints the
CPU seconds per episode (`time.process_time`, so another process on the machine costs this
one little), the simulated seconds per CPU second, and a fingerprint of every result
(success, F_max/G, max slip, the final object pose rounded to 1e-9, the tick count and a
digest of the per-tick traces), so that a speed-up can be checked for identical physics:
run it before and after a change and compare the fingerprint lines (`--fingerprints FILE`
writes them; `--compare FILE` checks them against a file written before).

    python -m tacdexgrasp.perf.episode_bench [--rigs realistic ideal] [--seeds 0 1]
        [--objects apple white_box soft_toy bottle] [--method robust] [--repeat N] [--profile]
        [--friction-model damping|frictionloss]
"""

from __future__ import annotations

import argparse
import cProfile
import hashlib
import io
import json
import pstats
import sys
import time
from functools import partial

import numpy as np

OBJECTS = ("apple", "white_box", "soft_toy", "bottle")
"""One rigid sphere, one rigid box, one deformable, one elongated object."""

SEEDS = (0, 1)
RIGS = ("realistic", "ideal")


def _digest(traces: dict) -> str:
    """A short digest of the per-tick numeric traces (exact bits)."""
    h = hashlib.sha256()
    for key in sorted(traces):
        value = traces[key]
        if isinstance(value, np.ndarray) and value.dtype.kind == "f":
            h.update(key.encode())
            h.update(np.ascontiguousarray(value).tobytes())
    return h.hexdigest()[:16]


def _rounded(values) -> list[float]:
    return [round(float(v), 9) + 0.0 for v in np.ravel(values)]


def _stamp(stamps: list, _record) -> None:
    stamps.append(time.process_time())


def run_episode(job, repeat: int = 1) -> tuple[dict, float, float]:
    """Run one bench job exactly as `bench.run_job` does (no recording); return its
    fingerprint, its CPU seconds and its simulated seconds.

    repeat > 1 runs it that many times (the same numbers each time) and takes, segment by
    segment (up to each tick), the least CPU time of the runs: the cost without what other
    processes on a loaded machine add (they only ever add)."""
    from tacdexgrasp.episode import Episode
    from tacdexgrasp.evaluation.shared_approach import episode_config

    config = episode_config(job)  # the bench's own config, its servo included
    best: list[float] | None = None
    fingerprint = None
    for _ in range(max(int(repeat), 1)):
        stamps = [time.process_time()]
        episode = Episode(config)
        result = episode.run(on_tick=partial(_stamp, stamps))
        stamps.append(time.process_time())
        segments = np.diff(stamps)
        same = best is not None and len(best) == len(segments)
        best = np.minimum(best, segments) if same else segments
        position, rotation = episode.truth.object_pose()
        fp = {
            "job": f"{job.rig}/{job.method}/{job.object}/{job.seed}",
            "success": bool(result.success),
            "f_max_over_g": round(result.f_max_over_g, 9),
            "max_slip": round(result.max_slip, 9),
            "position": _rounded(position),
            "rotation": _rounded(rotation),
            "ticks": episode.tick_count,
            "sim_time": round(episode.rig.time, 9),
            "traces": _digest(result.traces),
        }
        if fingerprint is not None and fp != fingerprint:
            raise RuntimeError(f"{fp['job']}: a repeated run gave another result")
        fingerprint = fp
    return fingerprint, float(np.sum(best)), float(episode.rig.time)


def run(objects=OBJECTS, seeds=SEEDS, rigs=RIGS, method: str = "robust",
        scenario: str = "transport", stream=sys.stdout, repeat: int = 1,
        servo=None) -> dict:  # fmt: skip
    """Run every (rig, object, seed) episode (`repeat` times each, see `run_episode`);
    print and return the costs and fingerprints. servo: the rigs' servo configuration
    (None: each rig kind's own)."""
    from tacdexgrasp.evaluation.bench import Job

    out: dict = {"rigs": {}, "fingerprints": []}
    for rig in rigs:
        cpu_total = sim_total = 0.0
        for obj in objects:
            for seed in seeds:
                job = Job(obj, method, seed, scenario, rig=rig, servo=servo)
                fp, cpu, sim = run_episode(job, repeat)
                cpu_total += cpu
                sim_total += sim
                out["fingerprints"].append(fp)
                print(f"  {fp['job']:<34} {cpu:6.2f} CPU-s  {sim:5.2f} sim-s  "
                      f"{json.dumps(fp)}", file=stream)  # fmt: skip
                stream.flush()
        n = len(objects) * len(seeds)
        out["rigs"][rig] = {
            "episodes": n,
            "cpu_s_per_episode": cpu_total / n,
            "sim_s_per_cpu_s": sim_total / cpu_total,
        }
        print(f"{rig}: {n} episodes, {cpu_total / n:.3f} CPU-s per episode, "
              f"{sim_total / cpu_total:.3f} sim-s per CPU-s", file=stream)  # fmt: skip
    return out


def compare(fingerprints: list[dict], reference: list[dict], tolerance: float = 0.0) -> list[str]:
    """Differences between two fingerprint lists (numbers equal to within `tolerance`)."""
    ref = {fp["job"]: fp for fp in reference}
    problems = []
    for fp in fingerprints:
        other = ref.get(fp["job"])
        if other is None:
            continue
        for key, value in fp.items():
            was = other.get(key)
            if key == "traces" and tolerance > 0:
                continue
            if isinstance(value, list):
                close = len(value) == len(was) and all(
                    abs(a - b) <= tolerance for a, b in zip(value, was, strict=True)
                )
            elif isinstance(value, float):
                close = abs(value - was) <= tolerance
            else:
                close = value == was
            if not close:
                problems.append(f"{fp['job']}: {key} {was!r} -> {value!r}")
    return problems


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", nargs="+", default=list(OBJECTS))
    ap.add_argument("--seeds", nargs="+", type=int, default=list(SEEDS))
    ap.add_argument("--rigs", nargs="+", default=list(RIGS))
    ap.add_argument("--method", default="robust")
    ap.add_argument("--scenario", default="transport")
    ap.add_argument("--repeat", type=int, default=1,
                    help="run each episode N times and count each segment's least CPU time "
                         "(steadier on a loaded machine)")  # fmt: skip
    ap.add_argument("--profile", action="store_true", help="cProfile top 25 by tottime")
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--fingerprints", help="write the fingerprints (JSON) here")
    ap.add_argument("--compare", help="check the fingerprints against this file")
    ap.add_argument("--tolerance", type=float, default=0.0,
                    help="numbers may differ by this much in --compare (the trace digest is "
                         "then skipped)")  # fmt: skip
    ap.add_argument("--friction-model", choices=["damping", "frictionloss"],
                    help="the realistic rig's XC330Config.friction_model (default its own)")
    args = ap.parse_args(argv)
    servo = None
    if args.friction_model:
        from tacdexgrasp.sim.xc330 import XC330Config

        servo = XC330Config(friction_model=args.friction_model)
    kwargs = dict(objects=args.objects, seeds=args.seeds, rigs=args.rigs, method=args.method,
                  scenario=args.scenario, repeat=args.repeat, servo=servo)  # fmt: skip
    if args.profile:
        profiler = cProfile.Profile()
        profiler.enable()
        out = run(**kwargs)
        profiler.disable()
        text = io.StringIO()
        pstats.Stats(profiler, stream=text).sort_stats("tottime").print_stats(args.top)
        print(text.getvalue())
    else:
        out = run(**kwargs)
    if args.fingerprints:
        with open(args.fingerprints, "w") as f:
            json.dump(out["fingerprints"], f, indent=1)
    status = 0
    if args.compare:
        with open(args.compare) as f:
            reference = json.load(f)
        problems = compare(out["fingerprints"], reference, args.tolerance)
        for line in problems:
            print("DIFFERS", line)
        print("fingerprints identical" if not problems else f"{len(problems)} differences")
        status = 1 if problems else 0
    return status


if __name__ == "__main__":
    sys.exit(main())
