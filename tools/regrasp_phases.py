"""Where the time of the centre-of-mass probe and its regrasps goes, per episode.

Runs the improved method on the transport scenario (the bench's episodes) and prints, per
episode: success, regrasps, the time added (`EpisodeResult.com_time_added`) and, per regrasp,
P (the lift from its start to the probe's verdict), down, open, move and closing [s] from
`ComStage.phase_log`; then the median of each phase over all regrasps.

    PYTHONPATH=$PWD python3 tools/regrasp_phases.py shampoo \\
        tests/unseen_objects/long_handle.toml tests/unseen_objects/offset_bar.toml --seeds 5
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from tacdexgrasp.episode import Episode, com_regrasp, episode_config
from tacdexgrasp.episode.com_probe import ComProbeParams
from tacdexgrasp.objects import get_object

PHASES = ("P", "down", "open", "move", "closing")


def cycles(com) -> list[list[float]]:
    """Per regrasp, the durations [s] of PHASES, from the lift starts and the phase log."""
    out = []
    log = com.phase_log
    for i, (phase, t) in enumerate(log):
        if phase != "down" or i + 3 >= len(log):
            continue
        start = max(s for s in com.lift_starts if s <= t)
        end = min((s for s in com.lift_starts if s > log[i + 3][1]), default=float("nan"))
        times = [start, t, log[i + 1][1], log[i + 2][1], log[i + 3][1], end]
        out.append(list(np.diff(times)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("objects", nargs="+")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--max-regrasps", type=int, default=None,
                    help="ComProbeParams.max_regrasps for this run (default: the default)")
    args = ap.parse_args()
    if args.max_regrasps is not None:
        params = dataclasses.replace(ComProbeParams(), max_regrasps=args.max_regrasps)
        init = com_regrasp.ComStage.__init__

        def patched(self, episode, cloud, _params=None):
            init(self, episode, cloud, params)

        com_regrasp.ComStage.__init__ = patched
    every = []
    for name in args.objects:
        spec = get_object(name)
        for seed in range(args.seeds):
            ep = Episode(episode_config(spec, "robust", "transport", seed, "realistic"))
            res = ep.run()
            found = cycles(ep.com) if ep.com is not None else []
            every += found
            text = " | ".join(" ".join(f"{p} {d:.2f}" for p, d in zip(PHASES, c, strict=True))
                              for c in found)
            print(f"{spec.name} {seed} success {int(res.success)} regrasps {res.regrasps} "
                  f"added {res.com_time_added:.2f} s | {text}", flush=True)
    if every:
        med = np.nanmedian(np.array(every), axis=0)
        print("median over", len(every), "regrasps:",
              " ".join(f"{p} {m:.2f}" for p, m in zip(PHASES, med, strict=True)))


if __name__ == "__main__":
    main()
