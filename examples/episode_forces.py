"""Run one episode and plot its forces: per finger, the controller's target normal force
and the measured one, over the simulated time, with the stages marked.

    python3 examples/episode_forces.py [--object bottle] [--method robust]
        [--scenario lift_hold] [--seed 0] [--out episode_forces.png]

Uses the library only: an `EpisodeConfig` names the episode, `Episode.run` drives it on the
simulated rig, and each tick's `TickRecord` (world frame, SI units) arrives at `on_tick`.
"""

from __future__ import annotations

import argparse

import numpy as np

from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.episode import Episode, EpisodeConfig
from tacdexgrasp.runtime.tick_record import TickRecord


def normal_forces(record: TickRecord, forces: np.ndarray) -> np.ndarray:
    """(4,) [N] each finger's force along its contact normal (0 out of contact)."""
    along = np.einsum("ij,ij->i", forces, record.normals)
    return np.where(record.in_contact, along, 0.0)


def run(object_name: str, method: str, scenario: str, seed: int):
    """One episode; returns its result and the per-tick times [s], stages, target and
    measured normal forces (ticks, 4) [N]."""
    times, stages, targets, measured = [], [], [], []

    def on_tick(record: TickRecord) -> None:
        times.append(record.time)
        stages.append(record.stage)
        target = normal_forces(record, record.target_forces)
        targets.append(np.where(record.has_target, target, np.nan))
        measured.append(normal_forces(record, record.measured_forces))

    config = EpisodeConfig(object=object_name, method=method, scenario=scenario, seed=seed)
    result = Episode(config).run(on_tick=on_tick)
    return result, np.array(times), stages, np.array(targets), np.array(measured)


def plot(times, stages, targets, measured, title: str, out: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.5))
    for k, finger in enumerate(FINGERS):
        (line,) = ax.plot(times, measured[:, k], label=f"{finger} measured")
        ax.plot(times, targets[:, k], "--", color=line.get_color(), label=f"{finger} target")
    for k in range(1, len(stages)):
        if stages[k] != stages[k - 1]:
            ax.axvline(times[k], color="0.8", lw=0.8)
            ax.text(times[k], 0.0, f" {stages[k]}", rotation=90, va="bottom", fontsize=7)
    ax.set(xlabel="simulated time [s]", ylabel="normal force [N]", title=title)
    ax.legend(ncol=2, fontsize=7, loc="center left")
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--object", default="bottle")
    ap.add_argument("--method", default="robust")
    ap.add_argument("--scenario", default="lift_hold")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="episode_forces.png", help="the figure (PNG)")
    args = ap.parse_args(argv)
    result, times, stages, targets, measured = run(args.object, args.method, args.scenario,
                                                   args.seed)
    print(f"{args.object} / {args.method} / {args.scenario}: success {result.success}, "
          f"F_max/G {result.f_max_over_g:.2f}, {len(times)} ticks, {times[-1]:.1f} s")
    plot(times, stages, targets, measured, f"{args.object}, {args.method}", args.out)
    print(f"figure: {args.out}")


if __name__ == "__main__":
    main()
