"""CPU time of the observation and the tick's bookkeeping, part by part (issue 27).

Runs one bench episode (`evaluation.bench.Job`, realistic rig by default) and reports, per
controller tick, the CPU time (`time.process_time_ns`) of

- in the episode, with a timer around each part (about 1 us a timer on this machine, the
  same in every tree), the least of `--runs` runs (other processes only ever add): the
  observation (`Episode.observe`) and its parts (the sensor health
  check, the wrist state, the kinematics, the contacts), the tick record, the metrics and
  the ground truth they read;
- replayed: the frames the episode's health check saw, through a new `SensorHealth` (the
  same checks), and the contact builder's inputs (joint angles, frame, wrist) through
  `HandKinematics.update` and `contacts_from_frame`, each `--repeat` times, the least
  (no timers inside, the caches warm: the code's own cost).

Only public entry points are used, so that the same file measures an older tree:

    PYTHONPATH=/path/to/tree python3 tools/observe_parts.py [--object bottle] [--seed 0]
        [--rig realistic] [--runs 3] [--repeat 9] [--json]
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict

PARTS = ("observe", "health", "wrist_state", "kinematics", "contacts", "record", "metrics",
         "truth")  # fmt: skip


def _timed(ns: dict, calls: dict, name: str, fn):
    clock = time.process_time_ns

    def timed(*args, **kwargs):
        t0 = clock()
        try:
            return fn(*args, **kwargs)
        finally:
            ns[name] += clock() - t0
            calls[name] += 1

    return timed


def run(obj: str = "bottle", seed: int = 0, rig: str = "realistic", repeat: int = 9,
        runs: int = 3) -> dict:  # fmt: skip
    """{"episode": us per tick of each part (the least of `runs` episodes), "replay": us per
    call (the least of `repeat`), "ticks": n}."""
    best = None
    for _ in range(max(int(runs), 1)):
        out = _run_once(obj, seed, rig, repeat)
        if best is None:
            best = out
            continue
        for key in ("episode", "replay"):
            best[key] = {k: min(v, out[key][k]) for k, v in best[key].items()}
    return best


def _run_once(obj: str, seed: int, rig: str, repeat: int) -> dict:
    import tacdexgrasp.episode.runner as runner
    from tacdexgrasp.control.sensor_health import SensorHealth
    from tacdexgrasp.episode import Episode
    from tacdexgrasp.evaluation.bench import Job
    from tacdexgrasp.evaluation.shared_approach import episode_config
    from tacdexgrasp.hand.kinematics import HandKinematics

    config = episode_config(Job(obj, "robust", seed, "transport", rig=rig))
    ns: dict[str, int] = defaultdict(int)
    calls: dict[str, int] = defaultdict(int)
    checks, builds = [], []
    episode = Episode(config)
    health_check = episode.health.check

    def check(frame, *args, **kwargs):
        checks.append((frame, args, kwargs))
        return health_check(frame, *args, **kwargs)

    build = runner.contacts_from_frame

    def contacts(frame, kin, wrist, threshold):
        builds.append((frame, kin._q.copy(), wrist, threshold))
        return build(frame, kin, wrist, threshold)

    episode.health.check = _timed(ns, calls, "health", check)
    episode.rig.wrist.state = _timed(ns, calls, "wrist_state", episode.rig.wrist.state)
    episode.kin.update = _timed(ns, calls, "kinematics", episode.kin.update)
    episode.observe = _timed(ns, calls, "observe", episode.observe)
    episode._record = _timed(ns, calls, "record", episode._record)
    episode.metrics.update = _timed(ns, calls, "metrics", episode.metrics.update)
    truth = episode.truth
    truth.finger_forces = _timed(ns, calls, "truth", truth.finger_forces)
    truth.touches_table = _timed(ns, calls, "truth", truth.touches_table)
    runner.contacts_from_frame = _timed(ns, calls, "contacts", contacts)
    try:
        episode.run()
    finally:
        runner.contacts_from_frame = build
    ticks = episode.tick_count
    per_tick = {p: ns[p] / ticks / 1e3 for p in PARTS}
    per_tick["wrist_state_calls_per_tick"] = calls["wrist_state"] / ticks

    kin = HandKinematics()
    health_us, contacts_us = [], []
    for _ in range(max(int(repeat), 1)):
        health = SensorHealth(config.health)
        t0 = time.process_time_ns()
        for frame, args, kwargs in checks:
            health.check(frame, *args, **kwargs)
        health_us.append((time.process_time_ns() - t0) / len(checks) / 1e3)
        t0 = time.process_time_ns()
        for frame, q, wrist, threshold in builds:
            kin.update(q)
            build(frame, kin, wrist, threshold)
        contacts_us.append((time.process_time_ns() - t0) / max(len(builds), 1) / 1e3)
    replay = {"health_check": min(health_us), "kinematics_and_contacts": min(contacts_us)}
    return {"job": f"{rig}/robust/{obj}/{seed}", "ticks": ticks, "episode": per_tick,
            "replay": replay}  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--object", default="bottle")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rig", default="realistic")
    ap.add_argument("--repeat", type=int, default=9)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    out = run(a.object, a.seed, a.rig, a.repeat, a.runs)
    if a.json:
        print(json.dumps(out))
        return 0
    print(f"{out['job']}: {out['ticks']} ticks; CPU us per tick in the episode (timed):")
    for part, value in out["episode"].items():
        print(f"  {part:28s} {value:8.1f}")
    print("replayed, CPU us per call (the least):")
    for part, value in out["replay"].items():
        print(f"  {part:28s} {value:8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
