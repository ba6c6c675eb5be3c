"""Recording from the console: every episode run while recording goes to its own .rrd file.

`ConsoleRecorder` wraps `tacdexgrasp.recording.Recorder` on a thread of its own: the loop
hands it each TickRecord (and, for a deformable object, the surface's vertices) without
waiting; opening files, encoding and flushing happen on the recording thread. The files go
to the recordings folder chosen at start-up (`--recordings`), named by the Recorder
('YYYYmmdd-HHMMSS_<object>_<method>.rrd'). The operator's commands, parameter changes and
disturbances are in the ticks' events (`Episode.note_event`). If the recording thread falls
`max_pending` ticks behind (a stalled disk), further ticks are dropped and counted, never
waited for.
"""

from __future__ import annotations

import logging
import os
import queue
import threading
import time
from pathlib import Path

log = logging.getLogger("tacdexgrasp.console")

SIZE_PERIOD = 0.5
"""How often the recording thread reads the file's size [s]."""

FILE_FLUSH_INTERVAL = 1.0
"""[s] block interval of a recording without a live viewer: what a kill loses at most (about
30 ticks); the blocks a live viewer needs four times a second would make a long session's
file tens of thousands of chunks, slow to compact at its end (`recording.compact`)."""


class ConsoleRecorder:
    """Recordings of the console's episodes (see module doc).

    folder: the recordings folder; live: None, "web" or "spawn" (a live Rerun viewer on
    127.0.0.1, see `Recorder`); recorder_options: passed to `Recorder.for_episode`, on top of
    `recorder.COMPACT` (float16 taxels, link frames at about 6 Hz) and, without a live
    viewer, a block a second (`FILE_FLUSH_INTERVAL`).
    """

    def __init__(
        self,
        folder="recordings",
        live: str | None = None,
        max_pending: int = 3000,
        **recorder_options,
    ):
        self.folder = Path(folder)
        self.live = live
        self.max_pending = int(max_pending)
        self.options = recorder_options
        self.active = False  # set and read on the loop thread
        self.path: Path | None = None
        self.size_bytes = 0
        self.ticks = 0
        self.dropped = 0
        self.error = ""
        self.viewer_url: str | None = None
        self.files: list[Path] = []
        self._ops: queue.SimpleQueue = queue.SimpleQueue()
        self._pending = 0
        self._mutex = threading.Lock()
        self._idle = threading.Event()
        self._idle.set()
        self._thread = threading.Thread(target=self._run, name="console-recorder", daemon=True)
        self._thread.start()

    # -- the loop thread ------------------------------------------------------------------------
    def start(self, config) -> None:
        """Begin a recording of an episode of `config` (an EpisodeConfig)."""
        if self.active:
            return
        self.active = True
        self.error = ""
        self._put(("start", config))

    def feed(self, record, vertices=None, faces=None) -> None:
        """One tick, and the deformable object's surface then (vertices (k, 3) [m], world;
        faces (l, 3)), or None. Never blocks."""
        if not self.active:
            return
        with self._mutex:
            if self._pending >= self.max_pending:
                self.dropped += 1
                return
            self._pending += 1
        self._put(("tick", record, vertices, faces))

    def stop(self, result=None) -> None:
        """End the current recording; `result` (EpisodeResult) is written as its outcome."""
        if not self.active:
            return
        self.active = False
        self._put(("stop", result))

    def close(self, timeout: float = 10.0) -> None:
        """Stop, let the thread write what it holds, and end it."""
        self.stop()
        self._put(("quit",))
        self._thread.join(timeout)

    def wait_idle(self, timeout: float = 10.0) -> bool:
        """Block until the recording thread has handled everything queued (tests)."""
        end = time.perf_counter() + timeout
        while not (self._idle.is_set() and self._ops.empty()):
            if time.perf_counter() > end:
                return False
            time.sleep(0.005)
        return True

    @property
    def name(self) -> str:
        return self.path.name if self.path is not None else ""

    def _put(self, op: tuple) -> None:
        self._idle.clear()
        self._ops.put(op)

    # -- the recording thread -------------------------------------------------------------------
    def _run(self) -> None:
        recorder = None
        next_size = 0.0
        while True:
            if self._ops.empty():
                self._idle.set()
            op = self._ops.get()
            self._idle.clear()
            kind = op[0]
            try:
                if kind == "tick":
                    with self._mutex:
                        self._pending -= 1
                    if recorder is not None:
                        record, vertices, faces = op[1:]
                        recorder(record)
                        if vertices is not None:
                            recorder.log_surface(record, vertices, faces)
                        self.ticks += 1
                elif kind == "start":
                    recorder = self._open(op[1])
                elif kind in ("stop", "quit"):
                    if recorder is not None:
                        self._finish(recorder, op[1] if kind == "stop" else None)
                        recorder = None
                    if kind == "quit":
                        self._idle.set()
                        return
            except Exception as exc:  # shown in the status line; the console goes on
                log.exception("console recording failed")
                self.error = f"recording failed: {exc}"
                if recorder is not None:
                    try:
                        recorder.close()
                    except Exception:
                        log.exception("closing the recording failed")
                recorder = None
            now = time.monotonic()
            if recorder is not None and now >= next_size:
                self._size(recorder.path)
                next_size = now + SIZE_PERIOD

    def _open(self, config):
        from tacdexgrasp.recording.recorder import COMPACT, Recorder

        options = {**COMPACT, **self.options}  # compact unless told otherwise
        if self.live is None:
            options.setdefault("flush_interval", FILE_FLUSH_INTERVAL)
        recorder = Recorder.for_episode(config, directory=self.folder, live=self.live, **options)
        self.path = recorder.path
        self.files.append(recorder.path)
        self.viewer_url = recorder.viewer_url
        self.ticks, self.size_bytes = 0, 0
        return recorder

    def _finish(self, recorder, result) -> None:
        recorder.finish(result)
        recorder.stop_viewer()
        self._size(recorder.path)

    def _size(self, path: Path) -> None:
        try:
            self.size_bytes = os.stat(path).st_size
        except OSError:
            pass
