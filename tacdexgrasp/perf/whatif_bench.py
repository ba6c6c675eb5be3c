"""What-if replay speed: read a 60 s recording (1,800 ticks at 30 Hz) and replay its blocks.

    python -m tacdexgrasp.perf.whatif_bench [--recording FILE.rrd] [--keep DIR] [--repeat 3]

Without --recording it first records one real episode on the simulated rig (white box,
lift and hold, then held on until 1,800 ticks; about a minute of simulation, so a minute or
two of wall time) into a temporary folder, or into --keep DIR to reuse it. It then prints,
best of --repeat runs: the time to read the observations [s]; to replay the recorded
method's estimator and allocator with the recorded parameters (both blocks stepped), with
beta2 raised (an allocator change: the recorded estimates stand in for the estimator) and
with the weight window lengthened (an estimator change: both blocks stepped) [s], each on a
freshly read stream (so each builds the replayed observations, as a first what-if does), and
that estimator change once more on the same stream (replay_again: a second what-if reuses
the observations), wall and CPU (process) time; microseconds per tick; and the faithfulness
of the recorded replay [N].
The target: the replay under 2 s (read plus replay is shown too). Wall times include
whatever else the machine runs; the CPU times show the replay's own cost (the parent's: a
forked estimator pass runs in another process).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from tacdexgrasp.core import strict_json

TICKS = 1800
"""Ticks of the benchmark recording (60 s at 30 Hz)."""


def record_long_episode(directory, method: str = "robust", ticks: int = TICKS) -> Path:
    """Record `ticks` ticks of one episode (grasp, lift and hold, then held on) to
    `directory`; returns the file."""
    from tacdexgrasp.episode import Episode, Stage, episode_config
    from tacdexgrasp.recording import Recorder

    config = episode_config("white_box", method, "lift_hold")
    episode = Episode(config)
    count = 0
    with Recorder.for_episode(config, directory=directory) as recorder:
        episode.rig.wait(0.3)
        episode.predict()
        episode.grasp()
        while count < ticks and episode.stage in (Stage.APPROACH, Stage.CLOSING):
            recorder(episode.tick())
            count += 1
        if episode.stage == Stage.GRASPED:
            episode.transport()
        while count < ticks and episode.stage in (Stage.TRANSPORT, Stage.DONE):
            recorder(episode.tick())
            count += 1
        return recorder.finish(episode.metrics.result())


def _timed(fn):
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w0, time.process_time() - c0


def run_whatif_bench(recording=None, keep=None, repeat: int = 3) -> dict:
    """The figures of the module doc, as a dict."""
    from tacdexgrasp.whatif.comparison import faithfulness
    from tacdexgrasp.whatif.replay import replay
    from tacdexgrasp.whatif.stream import load_stream

    tmp = None
    if recording is None:
        if keep is None:
            tmp = tempfile.TemporaryDirectory(prefix="tdg-whatif-bench-")
        folder = Path(keep or tmp.name)
        folder.mkdir(parents=True, exist_ok=True)
        existing = sorted(folder.glob("*_whatif_bench.rrd"))
        if existing:
            recording = existing[-1]
        else:
            made = record_long_episode(folder)
            recording = made.rename(made.with_name(made.stem + "_whatif_bench.rrd"))
    best: dict = {}
    for _ in range(max(int(repeat), 1)):
        stream, read_wall, read_cpu = _timed(lambda: load_stream(recording))
        params = stream.params[int(stream.stepped.argmax())]
        allocator = params.with_changes(beta2=min(params.get("beta2") * 10 + 0.1, 10.0))
        estimator = params.with_changes(weight_window=params.get("weight_window") + 5)
        # each replay on a freshly read stream: it builds the observations, as the first
        # what-if on a recording does; the last one is a second what-if on the same stream
        trace, rec_wall, rec_cpu = _timed(lambda s=stream: replay(s, reuse_estimates=False))
        fresh = load_stream(recording)
        _, wi_wall, wi_cpu = _timed(lambda s=fresh, p=allocator: replay(s, p))
        fresh = load_stream(recording)
        _, we_wall, we_cpu = _timed(lambda s=fresh, p=estimator: replay(s, p))
        _, again_wall, again_cpu = _timed(lambda s=fresh, p=estimator: replay(s, p))
        run = {
            "read_wall_s": read_wall, "read_cpu_s": read_cpu,
            "replay_recorded_wall_s": rec_wall, "replay_recorded_cpu_s": rec_cpu,
            "replay_whatif_wall_s": wi_wall, "replay_whatif_cpu_s": wi_cpu,
            "replay_estimator_change_wall_s": we_wall, "replay_estimator_change_cpu_s": we_cpu,
            "replay_again_wall_s": again_wall, "replay_again_cpu_s": again_cpu,
        }
        for key, value in run.items():
            best[key] = min(best.get(key, value), value)
    n, stepped = len(stream), int(stream.stepped.sum())
    result = {
        "recording": str(recording),
        "ticks": n,
        "transport_ticks": stepped,
        "duration_s": float(stream.times[-1] - stream.times[0]),
        **best,
        "read_plus_whatif_wall_s": best["read_wall_s"] + best["replay_whatif_wall_s"],
        "read_plus_whatif_cpu_s": best["read_cpu_s"] + best["replay_whatif_cpu_s"],
        "read_plus_estimator_change_wall_s": best["read_wall_s"]
        + best["replay_estimator_change_wall_s"],
        "whatif_us_per_tick_cpu": 1e6 * best["replay_whatif_cpu_s"] / max(n, 1),
        "estimator_change_us_per_tick_cpu": 1e6 * best["replay_estimator_change_cpu_s"]
        / max(n, 1),
        "faithfulness_n": faithfulness(stream, trace),
        "target_s": 2.0,
    }
    if tmp is not None:
        tmp.cleanup()
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recording", help="an existing recording to replay")
    parser.add_argument("--keep", metavar="DIR", help="record into DIR and reuse it next time")
    parser.add_argument("--repeat", type=int, default=3, help="runs; the best is reported")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    result = run_whatif_bench(args.recording, args.keep, args.repeat)
    if args.json:
        print(strict_json.dumps(result, indent=2))
    else:
        for key, value in result.items():
            print(f"{key:>28}: {value:.4g}" if isinstance(value, float) else f"{key:>28}: {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
