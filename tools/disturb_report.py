"""The six-direction push test, told apart by what the hand could carry.

Reads a bench folder run with `--scenarios disturb` (its episodes.jsonl) and the grip capacity
of each episode's planned grasp under the same push (`perf.capacity_report --pushes --json`,
the same objects and seeds), and prints how many pushes were held: of all, and of those whose
push the planned contacts can carry (capacity under the push >= 1; a push up always can).

    python3 -m tacdexgrasp.perf.capacity_report --seeds 5 --pushes --json > cap.json
    python3 tools/disturb_report.py BENCH_OUT cap.json
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path


def carriable(capacity_rows: list[dict]) -> dict[tuple[str, int, str], bool]:
    """(object, seed, direction) -> whether the planned grasp carries that push (ratio >= 1)."""
    out = {}
    for row in capacity_rows:
        for direction, ratio in row["pushes"].items():
            out[row["object"], row["seed"], direction] = ratio is None or ratio >= 1.0
    return out


def report(episodes: list[dict], can_carry: dict[tuple[str, int, str], bool]) -> list[str]:
    """The summary lines: held / all and held / carriable, per direction and per object."""
    by_direction: dict[str, list[int]] = defaultdict(lambda: [0, 0, 0, 0])
    by_object: dict[str, list[int]] = defaultdict(lambda: [0, 0, 0, 0])
    total = [0, 0, 0, 0]
    for e in episodes:
        direction = e["scenario"].removeprefix("disturb")
        known = can_carry.get((e["object"], e["seed"], direction))
        carry = bool(known)
        for tally in (by_direction[direction], by_object[e["object"]], total):
            tally[0] += e["success"]
            tally[1] += 1
            tally[2] += e["success"] and carry
            tally[3] += carry

    def line(name: str, t: list[int]) -> str:
        return f"{name:14s} held {t[0]:3d}/{t[1]:3d}   carriable held {t[2]:3d}/{t[3]:3d}"

    lines = [line("all", total), ""]
    lines += [line(d, t) for d, t in sorted(by_direction.items())]
    lines.append("")
    lines += [line(o, t) for o, t in by_object.items()]
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bench", type=Path, help="a bench --out folder with disturb episodes")
    parser.add_argument("capacity", type=Path, help="capacity_report --pushes --json output")
    args = parser.parse_args()
    episodes = [json.loads(x) for x in (args.bench / "episodes.jsonl").read_text().splitlines()]
    episodes = [e for e in episodes if e["scenario"].startswith("disturb")]
    rows = json.loads(args.capacity.read_text())["rows"]
    print("\n".join(report(episodes, carriable(rows))))


if __name__ == "__main__":
    main()
