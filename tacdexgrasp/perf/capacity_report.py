"""Grip capacity of each object's planned grasp: could any controller hold it with this hand?

For each object and seed the episode's rig is built as the bench builds it (the seed's
drawn mass, friction and pose; realistic rig by default), the grasp is planned from the
camera as in an episode, and `planning.grip_capacity` gives the heaviest weight the planned
contacts hold with each finger's normal-force cap at the servos' nominal torque limit (the
configured goal current; the seed's +-10% per servo not included) and the object's true
friction:

- `force`: the weight alone (what the controllers' allocation balances);
- `moment`: also the moment about the true centre of mass (rigid objects; an object held
  off its centre of mass turns in a grasp that cannot supply it);
- `plan`: what the improved method plans with: its caps (cap_fraction of its own
  `joint_torque_cap`) and 0.9 of the true mu, force only; it asks for (1 + load_margin) =
  1.2 times the weight.

Each as capacity / weight: below 1 no controller lifts the object with that grasp. With
`--pushes`, also the six-direction test's load (the weight and a push of the weight along
each direction, `scenarios.DISTURB_DIRECTIONS`): the capacity along it over its size, moment
included where known (+z leaves no load). Uses the simulation's truth (mass, friction, centre
of mass): an analysis, not a controller input.

    tacdexgrasp perf capacity [--objects O ...] [--seeds 1] [--rig realistic]
        [--goal-current MA] [--pushes] [--json]
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.core.types import GRAVITY
from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.planning.grip_capacity import grip_capacity, planned_caps


def capacity_row(
    obj: str, seed: int, rig: str = "realistic", goal_current_ma=None, pushes: bool = False
) -> dict:
    """One object and seed (module doc): its plan, caps [N], the three capacity ratios and,
    with `pushes`, one ratio per push direction."""
    from tacdexgrasp.episode import Episode, episode_config
    from tacdexgrasp.runtime.rigs import servo_at_current

    servo = servo_at_current(rig, goal_current_ma)
    episode = Episode(episode_config(obj, "robust", seed=seed, rig=rig, servo=servo))
    params = episode.config.params  # the caps set from the rig's torque limit
    episode.rig.wait(0.3)
    truth = episode.truth
    mass, mu = truth.object_mass(), truth.object_friction()
    row = {"object": obj, "seed": seed, "mass": mass, "mu": mu}
    plan = episode.predict()
    if plan is None:
        return {**row, "plan": episode.failure}
    torque = episode.rig.servo.torque_cap
    points, normals, caps = planned_caps(plan, HandKinematics(), torque)
    fingers = [c.finger for c in plan.contacts]
    weight = mass * GRAVITY
    com = truth.object_com()
    moment = grip_capacity(points, normals, caps, mu, com) / weight if com is not None else None
    margin = params.allocator.friction_margin
    own = params.robust.cap_fraction * params.robust.joint_torque_cap / torque  # caps ~ torque
    planned = grip_capacity(points, normals, own * caps, margin * mu)
    out = {}
    if pushes:
        from tacdexgrasp.runtime.scenarios import DISTURB_DIRECTIONS

        for name, d in DISTURB_DIRECTIONS.items():
            load = np.array([0.0, 0.0, 1.0]) - np.asarray(d, float)
            size = float(np.linalg.norm(load))
            if size < 1e-9:
                out[name] = None
                continue
            held = grip_capacity(points, normals, caps, mu, com, direction=load)
            out[name] = held / (weight * size)
    return {
        **row,
        **({"pushes": out} if pushes else {}),
        "plan": plan.summary(),
        "family": plan.family,
        "caps": dict(zip(fingers, caps.round(3).tolist(), strict=True)),
        "force": grip_capacity(points, normals, caps, mu) / weight,
        "moment": moment,
        "plan_view": planned / weight,
        "needed": 1.0 + params.robust.load_margin,
    }


def run_capacity_report(objects, seeds: int = 1, rig: str = "realistic", goal_current_ma=None,
                        pushes: bool = False, verbose: bool = True) -> dict:  # fmt: skip
    """Rows for every object and seed; prints a header, then one line and its verdict each
    when `verbose`."""
    rows = []
    if verbose:
        print(HEADER, flush=True)
    for obj in objects:
        for seed in range(seeds):
            row = capacity_row(obj, seed, rig, goal_current_ma, pushes)
            rows.append(row)
            if verbose:
                print(format_row(row), flush=True)
                print(f"{'':>22s}-> {verdict(row)}", flush=True)
    totals = tally(rows)
    if verbose:
        families = ", ".join(f"{f} {n}" for f, n in totals["families"].items())
        print(f"holdable (capacity >= 1.2, moment included): {totals['holdable']}/"
              f"{len(rows)}; grasp families: {families}", flush=True)
    return {"rows": rows, **totals}


def tally(rows: list[dict]) -> dict:
    """{holdable: rows whose capacity (moment included where known) reaches 1.2, families:
    rows per grasp family ("none": no plan)}."""
    families: dict[str, int] = {}
    held = 0
    for row in rows:
        key = row.get("family", "none")
        families[key] = families.get(key, 0) + 1
        if "force" in row:
            cap = row["force"] if row["moment"] is None else min(row["force"], row["moment"])
            held += cap >= 1.2
    return {"holdable": held, "families": families}


HEADER = (
    "Grip capacity of each object's planned grasp, in object weights (below 1: no controller\n"
    "lifts it with this grasp; the improved method plans for 1.2 x the weight):\n"
    "  force: the weight alone; moment: also the moment about the centre of mass; plan: with\n"
    "  the improved method's own caps and 0.9 of mu; caps: each finger's normal-force cap [N]\n"
    f"{'object':>20s} seed mass [g], mu, then force / moment / plan (needed), caps, the plan"
)
"""What `perf capacity` prints before its rows."""


def verdict(row: dict) -> str:
    """One line: can this object be held with its planned grasp, and by whom."""
    if "force" not in row:
        return f"no grasp planned: {row['plan']}"
    held = row["force"] if row["moment"] is None else min(row["force"], row["moment"])
    if held < 1.0:
        what = "the weight" if row["moment"] is None or row["force"] < 1.0 else "the moment"
        return (
            f"cannot be held: the planned contacts carry {held:.2f} x the weight at most "
            f"({what} is beyond the fingers' caps), whatever the controller"
        )
    if row["plan_view"] < row["needed"]:
        return (
            f"cannot be held by the improved method as planned: it asks for "
            f"{row['needed']:.1f} x the weight, its own caps give {row['plan_view']:.2f} "
            f"(the hardware allows {held:.2f})"
        )
    return (
        f"can be held: {held:.2f} x the weight within the caps, the improved method's own "
        f"view {row['plan_view']:.2f} >= the {row['needed']:.1f} it needs"
    )


def format_row(row: dict) -> str:
    """One line: object, mass [g], mu, the ratios (x weight), the caps [N] and the plan."""
    name, mass = row["object"][-20:], row["mass"] * 1000
    head = f"{name:>20s} s{row['seed']} {mass:4.0f} g mu {row['mu']:.2f}"
    if "force" not in row:
        return f"{head}  {row['plan']}"
    moment = "   -" if row["moment"] is None else f"{row['moment']:4.2f}"
    caps = " ".join(f"{f[:2]} {c:.2f}" for f, c in row["caps"].items())
    pushes = ""
    if "pushes" in row:
        cells = [f"{d} {'-' if r is None else f'{r:.2f}'}" for d, r in row["pushes"].items()]
        pushes = "  pushes " + " ".join(cells)
    return (
        f"{head}  force {row['force']:4.2f} moment {moment} plan {row['plan_view']:4.2f}"
        f" (needs {row['needed']:.1f}){pushes}  caps [N] {caps}  {row['plan']}"
    )


def main(argv=None) -> int:
    import argparse

    from tacdexgrasp.core import strict_json
    from tacdexgrasp.perf.plan_bench import bench_objects

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=None)
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--rig", default="realistic")
    parser.add_argument("--goal-current", type=float, default=None)
    parser.add_argument("--pushes", action="store_true")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    objects = args.objects or bench_objects()
    result = run_capacity_report(
        objects, args.seeds, args.rig, args.goal_current, args.pushes, not args.json
    )
    if args.json:
        print(strict_json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
