"""Read a recording and run a what-if on it: would a larger force penalty beta2 have asked
for less squeeze, and would its targets have stayed inside the friction cones?

    python3 examples/recording_whatif.py [recordings/FILE.rrd] [--set beta2=0.05 ...]
        [--dir recordings]

Without a file it first records a short episode (`Recorder` as `on_tick`, like
`tacdexgrasp run --record`) into `--dir`. It then reads the recording back
(`read_recording`: per-tick series by entity, the episode's properties) and replays the
recorded method's estimator and allocator with the changed parameters (`run_whatif`, open
loop: the recorded contacts do not respond to the new targets).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.episode import Episode, EpisodeConfig
from tacdexgrasp.recording import Recorder, layout, read_recording
from tacdexgrasp.whatif import run_whatif
from tacdexgrasp.whatif.report import summary_text


def record(directory: Path, object_name: str = "white_box") -> Path:
    """Record one short episode (lift and hold) into `directory`; returns the file."""
    config = EpisodeConfig(object=object_name, method="robust", scenario="lift_hold")
    with Recorder.for_episode(config, directory=directory) as recorder:
        result = Episode(config).run(on_tick=recorder)
        return recorder.finish(result)


def describe(path: Path) -> None:
    """Print what the recording holds: the episode, its outcome, peak forces per finger."""
    rec = read_recording(path)
    episode, outcome = rec.episode, rec.outcome or {}
    print(f"{path.name}: {len(rec)} ticks, {rec.duration:.1f} s, {episode.get('object')} / "
          f"{episode.get('method')}, success {outcome.get('success')}")
    for finger in FINGERS:
        _, target = rec.series(f"forces/target/{finger}")
        _, measured = rec.series(layout.force_measured(finger))
        print(f"  {finger:6s} peak |target| {np.linalg.norm(target, axis=1).max():.2f} N, "
              f"peak |measured| {np.linalg.norm(measured, axis=1).max():.2f} N")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("file", nargs="?", help="a recording (.rrd); none: record one first")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a parameter change (repeatable; default beta2=0.05)")
    ap.add_argument("--dir", default="recordings", help="where a new recording goes")
    args = ap.parse_args(argv)
    path = Path(args.file) if args.file else record(Path(args.dir))
    describe(path)
    result = run_whatif(path, "recorded", changes=args.set or ["beta2=0.05"])
    print(summary_text(result))
    c = result.comparison
    print(f"peak summed target force: {c.peak_recorded_n:.2f} N recorded -> "
          f"{c.peak_whatif_n:.2f} N what-if; targets outside a cone: {c.outside_whatif}")


if __name__ == "__main__":
    main()
