"""A long console session's recording: its size per simulated minute and the cost of opening
it again (`tacdexgrasp perf record`).

`run_session_bench` records one headless episode's ticks, writes them over and over (ticks
and times shifted on) for `minutes` of simulated time as the console writes them
(`recorder.COMPACT`, a block a second without a live viewer: `CONSOLE_BLOCK`), then opens
the file in a fresh process twice, as the replay does (the TickRecord entities, every
tick's TickRecord on call, one built) and as `whatif` does (`whatif.stream.load_stream`),
reporting each one's wall time and the process's peak memory (its imports included).
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CONSOLE_BLOCK = 30
"""[ticks] the console's block without a live viewer: app.console.recording's
FILE_FLUSH_INTERVAL (1 s) of ticks at about 30 Hz (with a live viewer: 8, a quarter second)."""

_OPEN = """
import json, sys, time
t0 = time.perf_counter()
what, path = sys.argv[1], sys.argv[2]
if what == "replay":
    from tacdexgrasp.recording import read_recording
    from tacdexgrasp.recording.mapping import READ_BACK
    records = read_recording(path, entities=READ_BACK).records()
    n = len(records); records[n // 2]
else:
    from tacdexgrasp.whatif.stream import load_stream
    n = len(load_stream(path).ticks)
s = time.perf_counter() - t0
hwm = next(line for line in open("/proc/self/status") if line.startswith("VmHWM"))
print(json.dumps({"s": s, "ticks": n, "peak_mb": int(hwm.split()[1]) / 1024}))
"""


def _open(what: str, path: Path) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", _OPEN, what, str(path)], capture_output=True, text=True,
        timeout=600, check=False,
    )
    if out.returncode != 0:
        raise RuntimeError(f"opening {path} for {what} failed: {out.stderr.strip()[-400:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def run_session_bench(
    minutes: float = 9.0, object: str = "white_box", directory=None, block: int = CONSOLE_BLOCK
) -> dict:
    """Figures of a `minutes` [simulated min] console recording written in blocks of `block`
    ticks (see module doc): ticks,
    session_sim_minutes, session_mb, session_mb_per_sim_minute, session_write_s (its
    writing and compaction, wall), open_replay_s / open_replay_peak_mb and open_whatif_s /
    open_whatif_peak_mb (a fresh process each; MB = 2**20 bytes of peak resident memory,
    VmHWM: Linux; getrusage's would carry over the parent's peak across exec)."""
    from tacdexgrasp.episode import Episode, episode_config
    from tacdexgrasp.recording.recorder import COMPACT, Recorder

    if not 0 < minutes <= 60:
        raise ValueError(f"minutes must be in (0, 60], got {minutes!r}")
    config = episode_config(object, "tacdexgrasp", "transport")
    ticks: list = []
    Episode(config).run(on_tick=ticks.append)
    period = ticks[-1].time - ticks[0].time + (ticks[-1].time - ticks[-2].time)
    tick_span = ticks[-1].tick - ticks[0].tick + 1
    with tempfile.TemporaryDirectory(prefix="tdg-session-bench-") as tmp:
        path = Path(directory or tmp) / "session.rrd"
        t0, n, k = time.perf_counter(), 0, 0
        with Recorder.for_episode(
            config, path=path, flush_every=block, flush_interval=1e9, **COMPACT
        ) as recorder:
            while k * period < minutes * 60.0:
                for r in ticks:
                    recorder(dataclasses.replace(r, time=r.time + k * period,
                                                 tick=r.tick + k * tick_span))
                    n += 1
                k += 1
            recorder.finish(None)
        write_s = time.perf_counter() - t0
        size = path.stat().st_size
        replay, whatif = _open("replay", path), _open("whatif", path)
    sim_minutes = k * period / 60.0
    return {
        "ticks": n,
        "session_sim_minutes": sim_minutes,
        "session_mb": size / 1e6,
        "session_mb_per_sim_minute": size / 1e6 / sim_minutes,
        "session_write_s": write_s,
        "open_replay_s": replay["s"],
        "open_replay_peak_mb": replay["peak_mb"],
        "open_whatif_s": whatif["s"],
        "open_whatif_peak_mb": whatif["peak_mb"],
    }
