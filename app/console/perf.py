"""`tacdexgrasp perf console`: how fast the console updates and how fast it answers.

Prints (as a dict) the console's frame rate with every overlay shown while the rig holds an
object in transport in real time, and the command-to-effect latency: in the process (queued
-> applied by the loop -> the first frame showing it handed to viser) and over the wire (a
headless viewer changes an overlay toggle -> the scene update arrives back at it). Targets:
>= 30 Hz, p95 <= 50 ms. No browser is needed (a browser's own drawing is not measured).

console_update_hz counts every frame (the 30 Hz schedule plus one right after each applied
command); scheduled_frames_hz the schedule alone; viewer_frames_hz the taxel-arrow updates that
reached the headless viewer (frames whose taxels did not change send none).
"""

from __future__ import annotations

import time

import numpy as np

from app.console import commands as c
from app.console.probe import HeadlessViewer
from app.console.server import Console, tune_interpreter
from tacdexgrasp.episode import EpisodeConfig, episode_config

WIRE_OVERLAY = "wrist_path"
"""The overlay the wire-latency probe toggles (its scene node is /wrist_path)."""


def _wait(predicate, timeout: float, what: str) -> None:
    end = time.perf_counter() + timeout
    while not predicate():
        if time.perf_counter() > end:
            raise TimeoutError(f"console bench: timed out waiting for {what}")
        time.sleep(0.01)


def _pct(values, q: float) -> float:
    return float(np.percentile(values, q) * 1e3) if len(values) else float("nan")


def run_console_bench(
    seconds: float = 5.0, config: EpisodeConfig | None = None, period: float = 0.15
) -> dict:
    """Measure for `seconds` of real-time transport; returns figures (rates [Hz], times [ms])."""
    tune_interpreter()
    config = config or episode_config(method="tacdexgrasp")
    console = Console(config, port=0, speed=0.0, verbose=False).start()
    viewer = HeadlessViewer(console.port)
    try:
        _wait(lambda: console.lock.holder is not None, 10.0, "the viewer to connect")
        me = console.lock.holder
        session = console.sessions()[me]
        loop = console.loop
        # setup at full speed: predict, grasp, start the transport
        for command in (c.Predict(), c.Grasp()):
            loop.wait_applied(console.submit(me, command))
        _wait(lambda: loop.episode.stage.value == "grasped", 30.0, "the grasp")
        loop.wait_applied(console.submit(me, c.Transport()))
        loop.wait_applied(console.submit(me, c.SetSpeed(1.0)))
        time.sleep(0.5)
        # measured window, real time, every overlay on
        frames0, ticks0, sim0 = loop.frames, loop.episode.tick_count, loop.episode.time
        periodic0 = loop.periodic_frames
        draw0 = len(loop.draw_times)
        lat0 = len(loop.latencies)
        viewer_t0 = time.perf_counter()
        wire: list[float] = []
        box = session.controls.overlays[WIRE_OVERLAY]
        start = time.perf_counter()
        visible = True
        while time.perf_counter() - start < seconds:
            visible = not visible
            sent = time.perf_counter()
            viewer.set_value(box, visible)
            got = viewer.wait_for(
                lambda m, v=visible: (
                    m.type == "SetSceneNodeVisibilityMessage"
                    and m.fields.get("name") == "/wrist_path"
                    and m.fields.get("visible") == v
                ),
                timeout=1.0,
                since=sent,
            )
            if got is not None:
                wire.append(got.time - sent)
            console.submit(me, c.SetParams.of(beta1=0.05 + 0.001 * (len(wire) % 2)))
            time.sleep(max(period - (time.perf_counter() - sent), 0.0))
        wall = time.perf_counter() - start
        frames = loop.frames - frames0
        periodic = loop.periodic_frames - periodic0
        ticks = loop.episode.tick_count - ticks0
        sim = loop.episode.time - sim0
        taxel_updates = [
            m
            for m in viewer.messages(since=viewer_t0)
            if m.type == "SceneNodeUpdateMessage"
            and m.fields.get("name") == "/taxels"
            and "points" in m.fields.get("updates", {})
        ]
        draws = list(loop.draw_times)[draw0:]
        latencies = list(loop.latencies)[lat0:]
        inproc = [x.shown for x in latencies if x.command == "SetParams"]
        applied = [x.applied for x in latencies if x.command == "SetParams"]
        loop.wait_applied(console.submit(me, c.SetOverlay(WIRE_OVERLAY, True)))
        result = {
            "seconds": wall,
            "stage": loop.episode.stage.value,
            "console_update_hz": frames / wall,
            "scheduled_frames_hz": periodic / wall,
            "viewer_frames_hz": len(taxel_updates) / wall,
            "control_hz": ticks / wall,
            "real_time_factor": sim / wall,
            "draw_ms_p50": _pct(draws, 50),
            "draw_ms_p95": _pct(draws, 95),
            "tick_ms_p50": _pct(list(loop.tick_times)[-ticks:], 50),
            "latency_applied_ms_p50": _pct(applied, 50),
            "latency_inprocess_ms_p50": _pct(inproc, 50),
            "latency_inprocess_ms_p95": _pct(inproc, 95),
            "latency_wire_ms_p50": _pct(wire, 50),
            "latency_wire_ms_p95": _pct(wire, 95),
            "latency_wire_ms_max": _pct(wire, 100),
            "latency_samples": len(wire),
        }
        # the schedule is 30 Hz exactly when the loop keeps up; 29.5 allows for window edges
        result["meets_30hz"] = result["scheduled_frames_hz"] >= 29.5
        result["meets_50ms_p95"] = (
            max(result["latency_wire_ms_p95"], result["latency_inprocess_ms_p95"]) <= 50.0
        )
        return result
    finally:
        viewer.close()
        console.stop()


if __name__ == "__main__":
    from tacdexgrasp.core import strict_json

    print(strict_json.dumps(run_console_bench(), indent=2))
