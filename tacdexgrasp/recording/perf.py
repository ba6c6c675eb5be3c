"""Recording overhead: the same headless episode with and without a `Recorder`.

`run_record_bench` runs the episode alternately without and with recording (`repeats` times
each, so that drifts in machine speed hit both alike), and reports the median wall times,
their ratio and the file size per simulated minute.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path


class _Stop(Exception):
    """Raised from on_tick to end an episode after `seconds` of simulated time."""


def _run_once(config, seconds: float | None, directory: Path | None) -> dict:
    from tacdexgrasp.episode import Episode
    from tacdexgrasp.recording.recorder import Recorder

    t0 = time.perf_counter()
    episode = Episode(config)
    recorder = Recorder.for_episode(config, directory=directory) if directory else None
    state = {"ticks": 0, "time": 0.0, "in_recorder": time.perf_counter() - t0}

    def on_tick(record) -> None:
        state["ticks"] += 1
        state["time"] = record.time
        if recorder is not None:
            t = time.perf_counter()
            recorder(record)
            state["in_recorder"] += time.perf_counter() - t
        if seconds is not None and record.time >= seconds:
            raise _Stop

    result = None
    try:
        result = episode.run(on_tick=on_tick)
    except _Stop:
        pass
    size, in_recorder = 0, 0.0
    if recorder is not None:
        t = time.perf_counter()
        path = recorder.finish(result) if result is not None else recorder.path
        recorder.close()
        in_recorder = state["in_recorder"] + time.perf_counter() - t
        size = Path(path).stat().st_size
    return {
        "wall_s": time.perf_counter() - t0,
        "ticks": state["ticks"],
        "sim_time_s": state["time"],
        "bytes": size,
        "in_recorder_s": in_recorder,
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

    Returns plain_wall_s and recorded_wall_s (medians [s]), overhead_ratio (recorded / plain),
    overhead_percent, overhead_per_tick_ms; recorder_s (median time spent inside the
    recorder: opening, every tick, finishing [s]) and recorder_percent (of plain_wall_s),
    which is steadier than the difference of two noisy wall times; ticks, sim_time_s [s],
    file_mb [MB, 1e6 bytes] and mb_per_sim_minute [MB/min].
    """
    from tacdexgrasp.episode import EpisodeConfig

    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    config = EpisodeConfig(object=object, scenario=scenario)
    with tempfile.TemporaryDirectory(prefix="tdg-record-bench-") as tmp:
        out = Path(directory) if directory is not None else Path(tmp)
        _run_once(config, min(seconds, 0.5) if seconds else 0.5, out)  # warm-up (imports)
        plain, recorded = [], []
        for _ in range(repeats):
            plain.append(_run_once(config, seconds, None))
            recorded.append(_run_once(config, seconds, out))
    p = statistics.median(r["wall_s"] for r in plain)
    r = statistics.median(x["wall_s"] for x in recorded)
    inside = statistics.median(x["in_recorder_s"] for x in recorded)
    last = recorded[-1]
    minutes = last["sim_time_s"] / 60.0
    mb = last["bytes"] / 1e6
    ticks = max(last["ticks"], 1)
    return {
        "object": object,
        "scenario": scenario,
        "repeats": repeats,
        "ticks": last["ticks"],
        "sim_time_s": last["sim_time_s"],
        "plain_wall_s": p,
        "recorded_wall_s": r,
        "overhead_ratio": r / p,
        "overhead_percent": 100.0 * (r / p - 1.0),
        "overhead_per_tick_ms": 1e3 * (r - p) / ticks,
        "recorder_s": inside,
        "recorder_percent": 100.0 * inside / p,
        "recorder_per_tick_ms": 1e3 * inside / ticks,
        "plain_runs_s": [x["wall_s"] for x in plain],
        "recorded_runs_s": [x["wall_s"] for x in recorded],
        "file_mb": mb,
        "mb_per_sim_minute": mb / minutes if minutes > 0 else float("nan"),
    }
