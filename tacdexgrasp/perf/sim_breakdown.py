"""Where one bench episode's time goes: per physics step and per controller tick.

Runs one bench episode (`evaluation.bench.Job`, as `perf.episode_bench` runs it) with a
timer (`time.perf_counter_ns`, about 0.1 us a call) around each part: MuJoCo's `mj_step`,
the servo firmware step (`XC330Drive.actuate`), the bus events (`DynamixelBus.service`), the
wrist mount's poses (`SimWrist.mount_plan`), the tactile synthesis and frame
(`sensors.sample`, of it `taxel_forces`), the stepping loop's own Python
(`SimRig._run_blocks` less what it calls: the per-step loop, the bus-event checks, the
mount writes), and per tick the observation (sensor health, kinematics, contacts), the
controller (the stage logic: the method's tick), the tick record (`TickRecord.from_tick`),
the metrics and the truth they read; `outside` is the rest (the prediction, set-up and
result, the wrappers' own cost). The episode runs `repeat` times (the same numbers each
time); each part's figure is the least of the runs (other processes on a loaded machine
only ever add). Wall time, so read it on a quiet machine.

    python -m tacdexgrasp.perf.sim_breakdown [--object bottle] [--seed 0] [--rig realistic]
        [--repeat 3] [--friction-model damping|frictionloss] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict

import mujoco

PARTS = (
    ("mj_step", "step"),
    ("actuate", "step"),
    ("bus", "step"),
    ("mount", "step"),
    ("tactile_sample", "frame"),
    ("taxel_forces", "synthesis"),
    ("step_loop", "step"),
    ("observe", "tick"),
    ("controller", "tick"),
    ("guard_command", "tick"),
    ("record", "tick"),
    ("metrics", "tick"),
    ("truth", "tick"),
    ("tick_other", "tick"),
    ("outside", "episode"),
)
"""(part, per what): the rows of the breakdown."""


class _Timers:
    """Accumulated wall ns and call counts per part."""

    def __init__(self):
        self.ns: dict[str, int] = defaultdict(int)
        self.calls: dict[str, int] = defaultdict(int)

    def wrap(self, name: str, fn):
        ns, calls, clock = self.ns, self.calls, time.perf_counter_ns

        def timed(*args, **kwargs):
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                ns[name] += clock() - t0
                calls[name] += 1

        return timed


def _instrument(episode, timers: _Timers) -> None:
    """Put the timers on one episode's rig and loop (instance attributes: nothing else is
    touched but `mujoco.mj_step`, restored by the caller)."""
    rig = episode.rig
    hand = rig.hand
    drive = getattr(hand, "drive", None)
    if drive is not None:
        drive.actuate = timers.wrap("actuate", drive.actuate)
        hand.bus.service = timers.wrap("bus", hand.bus.service)
    wrist = rig.wrist
    wrist.mount_plan = timers.wrap("mount", wrist.mount_plan)
    sensors = rig.sensors
    sensors.sample = timers.wrap("tactile_sample", sensors.sample)
    sensors.synth.taxel_forces = timers.wrap("taxel_forces", sensors.synth.taxel_forces)
    rig._run_blocks = timers.wrap("run_blocks", rig._run_blocks)
    rig.wait_for_frame = timers.wrap("wait_for_frame", rig.wait_for_frame)
    episode.observe = timers.wrap("observe", episode.observe)
    episode._stage_logic = timers.wrap("controller", episode._stage_logic)
    episode.safety.guard = timers.wrap("guard", episode.safety.guard)
    hand.command = timers.wrap("command", hand.command)
    episode._record = timers.wrap("record", episode._record)
    episode.metrics.update = timers.wrap("metrics", episode.metrics.update)
    truth = episode.truth
    truth.finger_forces = timers.wrap("truth", truth.finger_forces)
    truth.touches_table = timers.wrap("truth", truth.touches_table)
    episode.tick = timers.wrap("tick", episode.tick)


def _counting_step(step, data, niter: list):
    """mj_step that also adds up the solver's iterations (of each call's last step)."""

    def counted(m, d, *args, **kwargs):
        step(m, d, *args, **kwargs)
        if d is data:
            niter[0] += int(d.solver_niter[0])
            niter[1] += 1

    return counted


def run_breakdown(obj: str = "bottle", seed: int = 0, rig: str = "realistic",
                  method: str = "robust", repeat: int = 3, servo=None) -> dict:  # fmt: skip
    """The breakdown of one bench episode [us per step, per frame, per tick, and s in all].
    servo: the rig's servo configuration (None: the rig kind's own)."""
    from tacdexgrasp.episode import Episode
    from tacdexgrasp.evaluation.bench import Job
    from tacdexgrasp.evaluation.shared_approach import episode_config

    config = episode_config(Job(obj, method, seed, "transport", rig=rig, servo=servo))
    niter = [0, 0]
    best: dict[str, int] | None = None
    counts: dict[str, int] = {}
    total_best = None
    original_step = mujoco.mj_step
    for _ in range(max(int(repeat), 1)):
        timers = _Timers()
        episode = Episode(config)
        _instrument(episode, timers)
        niter[:] = [0, 0]
        counted = _counting_step(original_step, episode.rig.data, niter)
        mujoco.mj_step = timers.wrap("mj_step", counted)
        try:
            t0 = time.perf_counter_ns()
            episode.run()
            total = time.perf_counter_ns() - t0
        finally:
            mujoco.mj_step = original_step
        ns = dict(timers.ns)
        steps = int(round(episode.rig.time / episode.rig.timestep))
        counts = dict(timers.calls, steps=steps, ticks=episode.tick_count)
        best = ns if best is None else {k: min(v, ns.get(k, v)) for k, v in best.items()}
        total_best = total if total_best is None else min(total_best, total)
    ns = defaultdict(int, best)
    # exclusive figures: each part less what it calls
    calls = ns["mj_step"] + ns["actuate"] + ns["bus"] + ns["tactile_sample"] + ns["mount"]
    loop = ns["run_blocks"] - calls
    parts_ns = {
        "mj_step": ns["mj_step"],
        "actuate": ns["actuate"],
        "bus": ns["bus"],
        "mount": ns["mount"],
        "tactile_sample": ns["tactile_sample"] - ns["taxel_forces"],
        "taxel_forces": ns["taxel_forces"],
        "step_loop": loop,
        "observe": ns["observe"],
        "controller": ns["controller"],
        "guard_command": ns["guard"] + ns["command"],
        "record": ns["record"],
        "metrics": ns["metrics"],  # the truth it is given is read before it
        "truth": ns["truth"],
    }
    tick_parts = ("observe", "controller", "guard_command", "record", "metrics", "truth")
    parts_ns["tick_other"] = (
        ns["tick"] - ns["wait_for_frame"] - sum(parts_ns[p] for p in tick_parts)
    )
    parts_ns["outside"] = total_best - sum(parts_ns.values())
    per = {
        "step": counts["steps"],
        "frame": counts.get("tactile_sample", 0),
        "tick": counts["ticks"],
        "episode": 1,
        "synthesis": counts.get("taxel_forces", 0),
    }
    rows = []
    for name, unit in PARTS:
        value = parts_ns[name]
        n = max(per[unit], 1)
        rows.append({"part": name, "per": unit, "us_each": value / n / 1e3,
                     "s_total": value / 1e9})  # fmt: skip
    return {
        "job": f"{rig}/{method}/{obj}/{seed}",
        "steps": counts["steps"],
        "ticks": counts["ticks"],
        "sensor_events": per["frame"],
        "wall_s": total_best / 1e9,
        "solver_iterations_mean": niter[0] / max(niter[1], 1),
        "rows": rows,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--object", default="bottle")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rig", default="realistic")
    ap.add_argument("--method", default="robust")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--friction-model", choices=["damping", "frictionloss"],
                    help="the realistic rig's XC330Config.friction_model (default its own)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    servo = None
    if args.friction_model:
        from tacdexgrasp.sim.xc330 import XC330Config

        servo = XC330Config(friction_model=args.friction_model)
    out = run_breakdown(args.object, args.seed, args.rig, args.method, args.repeat, servo)
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"{out['job']}: {out['steps']} physics steps, {out['ticks']} ticks, "
          f"{out['sensor_events']} sensor events, {out['wall_s']:.3f} s wall "
          f"(each part the least of the runs), solver iterations "
          f"{out['solver_iterations_mean']:.2f} a step")  # fmt: skip
    print(f"  {'part':<16}{'per':>7}{'us each':>10}{'s total':>9}{'share':>7}")
    for r in out["rows"]:
        share = r["s_total"] / out["wall_s"]
        print(f"  {r['part']:<16}{r['per']:>7}{r['us_each']:>10.2f}{r['s_total']:>9.3f}"
              f"{share:>7.1%}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
