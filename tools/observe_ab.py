"""The observation's parts, another tree's against this one's, in one episode (issue 27).

At every tick of a bench episode (realistic rig, robust method) the other tree's and this
tree's sensor health check, contact builder, wrist state, ground truth and tick record run
on the same inputs, each part's order alternating tick by tick (the second of a pair finds
the caches warm); CPU time (`time.process_time_ns`) per call. Only this tree's results drive
the episode. The other tree's modules are loaded from its files under other names (their
own imports resolve to this tree, so only these files' code differs; its tick record gets
its own `SimWrist.state` and `commanded_pose`):

    PYTHONPATH=$PWD python3 tools/observe_ab.py --main /path/to/main/checkout
        [--object bottle] [--seed 0]
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from collections import defaultdict


def _load(root: str, rel: str, name: str):
    spec = importlib.util.spec_from_file_location(name, f"{root}/tacdexgrasp/{rel}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


class _Proxy:
    """The rig, but for its wrist."""

    def __init__(self, rig, wrist):
        self._rig, self.wrist = rig, wrist

    def __getattr__(self, name):
        return getattr(self._rig, name)


class _Wrist:
    def __init__(self, state, pose, position=None):
        self.state, self.commanded_pose = state, pose
        if position is not None:
            self.commanded_position = position


def run(main_root: str, obj: str = "bottle", seed: int = 0) -> dict:
    """{part: (calls, other tree's CPU us per call, this tree's)} and the tick count."""
    import tacdexgrasp.episode.runner as runner
    from tacdexgrasp.control import tactile_contacts
    from tacdexgrasp.episode import Episode
    from tacdexgrasp.evaluation.bench import Job
    from tacdexgrasp.evaluation.shared_approach import episode_config
    from tacdexgrasp.runtime.tick_record import TickRecord

    old_sh = _load(main_root, "control/sensor_health.py", "_other_sensor_health")
    old_pf = _load(main_root, "control/pad_fields.py", "_other_pad_fields")
    old_tc = _load(main_root, "control/tactile_contacts.py", "_other_tactile_contacts")
    old_tc.PadFields = old_pf.PadFields
    old_tr = _load(main_root, "runtime/tick_record.py", "_other_tick_record")
    old_truth = _load(main_root, "sim/truth.py", "_other_truth")
    old_rig = _load(main_root, "sim/rig.py", "_other_rig")

    episode = Episode(episode_config(Job(obj, "robust", seed, "transport", rig="realistic")))
    cpu: dict[tuple[str, str], int] = defaultdict(int)
    calls: dict[str, int] = defaultdict(int)
    clock = time.process_time_ns

    def ab(part, other, this):
        order = (("other", other), ("this", this)) if calls[part] % 2 else (
            ("this", this), ("other", other))
        result = None
        for who, fn in order:
            t0 = clock()
            out = fn()
            cpu[(part, who)] += clock() - t0
            if who == "this":
                result = out
        calls[part] += 1
        return result

    health, other_health = episode.health, old_sh.SensorHealth(episode.config.health)
    check = health.check
    health.check = lambda frame, *a, **k: ab(
        "sensor health check", lambda: other_health.check(frame, *a, **k),
        lambda: check(frame, *a, **k))
    build = tactile_contacts.contacts_from_frame
    runner.contacts_from_frame = lambda frame, kin, wrist, threshold: ab(
        "contacts", lambda: old_tc.contacts_from_frame(frame, kin, wrist, threshold),
        lambda: build(frame, kin, wrist, threshold))
    truth, other_truth = episode.truth, old_truth.SimGroundTruth(episode.rig)
    forces, table = truth.finger_forces, truth.touches_table
    truth.finger_forces = lambda: ab("ground truth", other_truth.finger_forces, forces)
    truth.touches_table = lambda: ab("ground truth", other_truth.touches_table, table)
    wrist = episode.rig.wrist
    state = wrist.state

    def other_state():
        return old_rig.SimWrist.state(wrist)

    rig_other = _Proxy(episode.rig, _Wrist(other_state, wrist.commanded_pose))
    rig_this = _Proxy(episode.rig, _Wrist(state, wrist.commanded_pose, wrist.commanded_position))
    from_tick = TickRecord.from_tick

    class _Record:
        @staticmethod
        def from_tick(rig, *a, **k):
            return ab("tick record", lambda: old_tr.TickRecord.from_tick(rig_other, *a, **k),
                      lambda: from_tick(rig_this, *a, **k))

    runner.TickRecord = _Record
    wrist.state = lambda: ab("wrist state", other_state, state)
    try:
        episode.run()
    finally:
        runner.contacts_from_frame, runner.TickRecord = build, TickRecord
    parts = {p: (n, cpu[(p, "other")] / n / 1e3, cpu[(p, "this")] / n / 1e3)
             for p, n in calls.items()}  # fmt: skip
    return {"job": f"realistic/robust/{obj}/{seed}", "ticks": episode.tick_count,
            "parts": parts}  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--main", required=True, help="the other tree's root (a checkout)")
    ap.add_argument("--object", default="bottle")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    out = run(a.main, a.object, a.seed)
    print(f"{out['job']}: {out['ticks']} ticks; CPU us per call, other tree / this tree")
    for part, (n, other, this) in out["parts"].items():
        print(f"  {part:20s} {n:5d} calls  {other:7.1f} / {this:7.1f}  {this / other:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
