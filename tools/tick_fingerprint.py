"""Exact fingerprint of the controller tick's outputs, to check a speed-up changed nothing.

Runs the tick bench's synthetic frames (`perf.tick_bench`) and a varied stream (shear that
rises to slip, a pad whose centre of pressure moves, a finger that lifts off and comes back,
a pad without a normal) through each method in `perf.tick_bench.TICK_METHODS`, and saves
every tick's target forces [N], joint targets [rad] and estimates (`--save FILE.npz`), or
compares them with a saved file (`--compare FILE.npz`: the largest differences, and whether
every value is bit-identical; with `--tolerance TOL` whether every value is within TOL, in
its own unit, the flags identical, and the largest target force difference [N]).

    PYTHONPATH=$PWD python3 tools/tick_fingerprint.py --save /tmp/ticks_before.npz
    PYTHONPATH=$PWD python3 tools/tick_fingerprint.py --compare /tmp/ticks_before.npz
    PYTHONPATH=$PWD python3 tools/tick_fingerprint.py --compare /tmp/ticks_before.npz \
        --tolerance 1e-9
"""

from __future__ import annotations

import argparse
import sys
import zlib

import numpy as np

from tacdexgrasp.core.types import FINGERS, PadReading, TactileFrame
from tacdexgrasp.perf.tick_bench import TICK_METHODS, run_ticks, synthetic_frames
from tacdexgrasp.sim.tactile import TactileConfig


def varied_frames(n: int, seed: int = 1) -> list[TactileFrame]:
    """A stream with slip, a moving centre of pressure, lift-off and a missing normal."""
    rng = np.random.default_rng(seed)
    positions = TactileConfig().taxel_positions()
    rows, cols = positions.shape[:2]
    frames = []
    for k in range(n):
        pads = {}
        for i, f in enumerate(FINGERS):
            taxels = np.zeros((rows, cols, 3))
            fn = 0.9 + 0.3 * np.sin(0.07 * k + i)
            if f == "ring" and 150 <= k < 190:
                fn = 0.0  # lifts off
            shear = 0.05 + (0.6 * fn if 80 <= k < 110 and f == "index" else 0.0)
            r0 = 2 + (k // 40 + i) % (rows - 4)
            c0 = 2 + (k // 25 + 2 * i) % (cols - 4)
            taxels[r0:r0 + 2, c0:c0 + 3] = [shear / 6, 0.08 / 6, -fn / 6]
            taxels += rng.normal(0.0, 0.003, taxels.shape)
            normal = None if (f == "middle" and k % 50 == 7) else np.array([0.0, 0.05, 1.0])
            if normal is not None:
                normal = normal / np.linalg.norm(normal)
            pads[f] = PadReading(f, taxels, positions, normal)
        frames.append(TactileFrame(k / 30.0, k, pads))
    return frames


def fingerprint() -> dict[str, np.ndarray]:
    """Every method's outputs on both streams, as arrays (NaN where a finger had no target)."""
    out = {}
    streams = {"bench": synthetic_frames(600, 0), "varied": varied_frames(400)}
    for stream, frames in streams.items():
        for name in TICK_METHODS:
            _, reports = run_ticks(name, frames)
            key = f"{stream}/{name}"
            targets = np.full((len(reports), len(FINGERS), 3), np.nan)
            for t, r in enumerate(reports):
                for j, f in enumerate(FINGERS):
                    if f in r.target_forces:
                        targets[t, j] = r.target_forces[f]
            out[key + "/targets"] = targets
            out[key + "/q"] = np.array([r.q_target for r in reports])
            out[key + "/estimates"] = np.array(
                [[r.mu, r.mass, *r.gravity_support] for r in reports])
            out[key + "/flags"] = np.array(
                [[zlib.crc32(r.solver_status.encode()), r.held, r.ready,
                  sum(1 << FINGERS.index(f) for f in r.slipping)] for r in reports], float)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--save")
    group.add_argument("--compare")
    ap.add_argument("--tolerance", type=float, default=None,
                    help="with --compare: pass when every value differs by at most this much "
                         "(targets in N, joint targets in rad, estimates in their units) and "
                         "the flags are identical; the largest target difference is printed")
    args = ap.parse_args(argv)
    now = fingerprint()
    if args.save:
        np.savez(args.save, **now)
        print(f"saved {len(now)} arrays to {args.save}")
        return 0
    before = dict(np.load(args.compare))
    same, within, target_diff = True, True, 0.0
    for key in sorted(before):
        a, b = before[key], now[key]
        bits = a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
        diff = _max_diff(a, b)
        same &= bits
        if key.endswith("/targets"):
            target_diff = max(target_diff, diff)
        ok = bits if key.endswith("/flags") or args.tolerance is None else diff <= args.tolerance
        within &= ok
        print(f"{key:>28}: {'identical' if bits else 'DIFFERENT'}  max |diff| {diff:.3g}")
    print(f"largest target force difference {target_diff:.3g} N")
    if args.tolerance is None:
        print("all bit-identical" if same else "NOT bit-identical")
        return 0 if same else 1
    print("all bit-identical" if same else
          f"{'within' if within else 'NOT within'} tolerance {args.tolerance:g}")
    return 0 if within else 1


def _max_diff(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |a - b| over two arrays of one shape (inf for other shapes or where one is
    NaN and the other not; 0 where both are NaN)."""
    if a.shape != b.shape:
        return float("inf")
    if not np.array_equal(np.isnan(a), np.isnan(b)):
        return float("inf")
    d = np.where(a == b, 0.0, np.abs(a - b))[~np.isnan(a)]  # equal infinities: 0
    return float(d.max()) if d.size else 0.0


if __name__ == "__main__":
    sys.exit(main())
