"""Recording overhead: the same headless episode with and without a `Recorder`.

`run_record_bench` runs the episode alternately without and with recording (`repeats` times
each, so that drifts in machine speed hit both alike), and reports the median wall times,
their ratio and the file size per simulated minute. Wall times on a shared machine are noisy,
so it also reports CPU times: of the whole process (Rerun's writer threads included) and of
the loop's thread inside the recorder, which other processes barely disturb.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path


class _Stop(Exception):
    """Raised from on_tick to end an episode after `seconds` of simulated time."""


class _Clock:
    """Wall, process CPU and loop-thread CPU time [s] spent in a section, accumulated."""

    def __init__(self):
        self.wall = self.thread = 0.0

    def __enter__(self):
        self._t = (time.perf_counter(), time.thread_time())
        return self

    def __exit__(self, *exc):
        self.wall += time.perf_counter() - self._t[0]
        self.thread += time.thread_time() - self._t[1]


def _run_once(config, seconds: float | None, directory: Path | None) -> dict:
    from tacdexgrasp.episode import Episode
    from tacdexgrasp.recording.recorder import Recorder

    wall0, cpu0 = time.perf_counter(), time.process_time()
    episode = Episode(config)
    inside = _Clock()
    recorder = None
    if directory is not None:
        with inside:
            recorder = Recorder.for_episode(config, directory=directory)
    state = {"ticks": 0, "time": 0.0}

    def on_tick(record) -> None:
        state["ticks"] += 1
        state["time"] = record.time
        if recorder is not None:
            with inside:
                recorder(record)
        if seconds is not None and record.time >= seconds:
            raise _Stop

    result = None
    try:
        result = episode.run(on_tick=on_tick)
    except _Stop:
        pass
    size = 0
    if recorder is not None:
        with inside:
            path = recorder.finish(result)
        size = Path(path).stat().st_size
    return {
        "wall_s": time.perf_counter() - wall0,
        "cpu_s": time.process_time() - cpu0,
        "ticks": state["ticks"],
        "sim_time_s": state["time"],
        "bytes": size,
        "in_recorder_s": inside.wall,
        "in_recorder_cpu_s": inside.thread,
    }


def run_record_bench(
    object: str = "white_box",
    seconds: float | None = None,
    scenario: str = "transport",
    repeats: int = 3,
    directory=None,
) -> dict:
    """Wall time of a headless episode with and without recording, and the file size.

    object, scenario: the episode (method tacdexgrasp, seed 0). seconds: stop the episode
    at this simulation time [s] (None: run it to the end). repeats: runs of each kind,
    alternating. directory: where the recordings go (default: a temporary folder, removed).

    Returns (times [s], medians over the runs):
    plain_wall_s, recorded_wall_s, overhead_ratio (recorded / plain wall), overhead_percent,
    overhead_per_tick_ms;
    plain_cpu_s, recorded_cpu_s, cpu_overhead_percent: process CPU time, Rerun's threads
    included (steadier than wall time when other processes share the machine);
    recorder_s, recorder_cpu_s: wall and loop-thread CPU time spent inside the recorder
    (opening, every tick, finishing), recorder_percent = recorder_cpu_s / plain_cpu_s,
    recorder_per_tick_ms;
    ticks, sim_time_s, file_mb [MB, 1e6 bytes], mb_per_sim_minute [MB/min].
    """
    from tacdexgrasp.episode import episode_config

    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    config = episode_config(object, "tacdexgrasp", scenario)
    with tempfile.TemporaryDirectory(prefix="tdg-record-bench-") as tmp:
        out = Path(directory) if directory is not None else Path(tmp)
        _run_once(config, min(seconds, 0.5) if seconds else 0.5, out)  # warm-up (imports)
        plain, recorded = [], []
        for _ in range(repeats):
            plain.append(_run_once(config, seconds, None))
            recorded.append(_run_once(config, seconds, out))

    def median(runs, key):
        return statistics.median(r[key] for r in runs)

    p_wall, r_wall = median(plain, "wall_s"), median(recorded, "wall_s")
    p_cpu, r_cpu = median(plain, "cpu_s"), median(recorded, "cpu_s")
    inside_cpu = median(recorded, "in_recorder_cpu_s")
    last = recorded[-1]
    ticks = max(last["ticks"], 1)
    minutes = last["sim_time_s"] / 60.0
    mb = last["bytes"] / 1e6
    return {
        "object": object,
        "scenario": scenario,
        "repeats": repeats,
        "ticks": last["ticks"],
        "sim_time_s": last["sim_time_s"],
        "plain_wall_s": p_wall,
        "recorded_wall_s": r_wall,
        "overhead_ratio": r_wall / p_wall,
        "overhead_percent": 100.0 * (r_wall / p_wall - 1.0),
        "overhead_per_tick_ms": 1e3 * (r_wall - p_wall) / ticks,
        "plain_cpu_s": p_cpu,
        "recorded_cpu_s": r_cpu,
        "cpu_overhead_percent": 100.0 * (r_cpu / p_cpu - 1.0),
        "recorder_s": median(recorded, "in_recorder_s"),
        "recorder_cpu_s": inside_cpu,
        "recorder_percent": 100.0 * inside_cpu / p_cpu,
        "recorder_per_tick_ms": 1e3 * inside_cpu / ticks,
        "plain_runs_s": [r["wall_s"] for r in plain],
        "recorded_runs_s": [r["wall_s"] for r in recorded],
        "file_mb": mb,
        "mb_per_sim_minute": mb / minutes if minutes > 0 else float("nan"),
    }
