"""The console's single loop: it owns the session (and with it the Episode), drains the
command queue between ticks, paces the simulation to real time x speed and hands a ViewFrame
to the views about 30 times a second.

Nothing else touches the episode. GUI callbacks call `submit()` from their threads; the loop
thread applies what they queued (`dispatch.py`, through `actions.py` on the `ConsoleSession`)
and reports the outcome through `on_notice`, errors included. The loop reads the rig only
through Episode methods (its time, the wrist's trajectory and commanded pose, the object's
surface).

The E-stop is out of band (`request_estop()`, any thread): the loop checks it before every
command and every tick. Slow work (preset files, building an episode, grasp planning) runs as
jobs off the loop thread (`jobs.py`); every command applied on the loop thread is short.
While recording, each tick goes to the `ConsoleRecorder` (its own thread) without waiting.
"""

from __future__ import annotations

import logging
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from app.console import commands as c
from app.console.dispatch import Dispatcher
from app.console.frame import LoopStatus, ViewFrame
from app.console.geometry import sample_trajectory
from app.console.jobs import JobRequest
from app.console.notices import MessageBoard, Notice
from app.console.pacing import Pacing, Rates
from app.console.session import ConsoleSession
from app.console.status import loop_status
from tacdexgrasp.episode import Episode, EpisodeConfig
from tacdexgrasp.runtime.tick_record import TickRecord

log = logging.getLogger("tacdexgrasp.console")


class ConsoleLoop:
    """Owner of the session (see module doc).

    on_frame(ViewFrame): called on the loop thread on a `render_hz` schedule and right after
    commands were applied. on_notice(Notice): outcomes of commands (errors included).
    speed: simulated seconds per wall second (0 = as fast as possible). paused: start paused.
    hold_for_viewer: do not run the simulation until `viewer_connected()` is called (the
    console calls it when the first browser connects). presets: the presets folder.
    recorder: a `recording.ConsoleRecorder` (None: recording is not available).
    """

    def __init__(
        self,
        config: EpisodeConfig,
        speed: float = 1.0,
        on_frame: Callable[[ViewFrame], None] | None = None,
        on_notice: Callable[[Notice], None] | None = None,
        render_hz: float = 30.0,
        paused: bool = False,
        hold_for_viewer: bool = False,
        presets="presets",
        recorder=None,
    ):
        self.on_frame = on_frame
        self.on_notice = on_notice
        self.render_hz = float(render_hz)
        self.pace = Pacing(speed, paused, hold_for_viewer)
        self.board = MessageBoard()
        self.rates = Rates()
        self.frames = 0
        self.periodic_frames = 0  # frames drawn on the render_hz schedule (not for commands)
        self.draw_times: deque[float] = deque(maxlen=600)  # on_frame durations [s]
        self.tick_times: deque[float] = deque(maxlen=600)  # episode.tick durations [s]
        self.last_frame: ViewFrame | None = None
        self._wake = threading.Event()
        self._new_records: deque[TickRecord] = deque(maxlen=1000)
        self._path_source = None
        self._path: np.ndarray | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        build = ConsoleSession.build_episode(config)
        self.session = ConsoleSession(build, self.pace, presets, recorder)
        self._episode_id = self.session.episode_id
        self.commands = Dispatcher(self.session, self._notify, self._wake)
        self.jobs = self.commands.jobs
        self.latencies = self.commands.latencies  # command trips (dispatch.Latency)
        self.estop_latency = self.commands.estop_latency  # request -> latched [s]

    @property
    def episode(self) -> Episode:
        """The session's episode (replaced by Reset and Rebuild)."""
        return self.session.episode

    # -- called from any thread ----------------------------------------------------------------
    def submit(self, command: c.Command, client_id: int | None = None) -> c.Queued:
        """Queue a command for the loop (applied before the next tick); returns the envelope.
        An EStop does not queue: it goes out of band (`request_estop`)."""
        return self.commands.submit(command, client_id)

    def request_estop(self, client_id: int | None = None) -> None:
        """Latch the E-stop at the loop's next check (before any further command or tick)."""
        self.commands.request_estop(client_id)

    def wait_applied(self, item: c.Queued, timeout: float = 5.0) -> bool:
        """Block until the loop thread has applied `item` (True) or `timeout` [s] passed."""
        return self.commands.wait_applied(item, timeout)

    @property
    def applied_seq(self) -> int:
        """Number of the last command the loop has applied (or refused)."""
        return self.commands.applied_seq

    @property
    def estop_latched(self) -> bool:
        return self.session.estop_latched

    def viewer_connected(self) -> None:
        """Someone is watching: start the simulation if it was held for a viewer."""
        self.pace.release(self.episode.time)
        self._wake.set()

    def wake(self) -> None:
        """Make the loop look at its state now (e.g. after a control-lock change)."""
        self._wake.set()

    # -- on the loop thread --------------------------------------------------------------------
    def check_estop(self) -> bool:
        """Latch a requested E-stop now; True if one was latched."""
        return self.commands.check_estop()

    def drain(self) -> int:
        """Apply every queued command (`Dispatcher.drain`); returns how many."""
        return self.commands.drain()

    def start_job(self, name, work, done, client_id=None, exclusive=False, timeout=10.0):
        """Run `work()` off the loop thread; `done(result) -> message` runs here later."""
        return self.commands.start_job(JobRequest(name, work, done, exclusive, timeout), client_id)

    def settle(self, timeout: float = 10.0) -> bool:
        """Drain until no job runs (tests and tools; on the loop's own thread only)."""
        end = time.perf_counter() + timeout
        while True:
            self.drain()
            if not self.jobs.running:
                return True
            if time.perf_counter() > end:
                return False
            self._wake.wait(0.005)
            self._wake.clear()

    def _notify(self, notice: Notice) -> None:
        self.board.post(notice.text, notice.is_error or notice.alert, self.episode.stage.value)
        if self.on_notice is not None:
            try:
                self.on_notice(notice)
            except Exception:
                log.exception("console notice callback failed")

    def _follow_episode(self) -> None:
        """Forget what belonged to the previous episode once the session installed a new one."""
        if self._episode_id == self.session.episode_id:
            return
        self._episode_id = self.session.episode_id
        self._new_records.clear()
        self.rates.new_episode()
        self._path_source = self._path = None

    def tick(self) -> TickRecord | None:
        """One controller tick; an exception pauses the loop and is shown to the operator."""
        self.check_estop()
        if self.jobs.exclusive is not None:
            return None
        self._follow_episode()
        t0 = time.perf_counter()
        try:
            record = self.episode.tick()
        except Exception as exc:
            log.error("episode tick failed:\n%s", traceback.format_exc())
            self.pace.paused = True
            self._notify(Notice(f"tick failed, loop paused: {exc!r}", True))
            return None
        now = time.perf_counter()
        self.tick_times.append(now - t0)
        self._new_records.append(record)
        self.rates.tick(now, record.time)
        self.session.record(record)
        return record

    def render(self) -> ViewFrame:
        """Build the frame, hand it to the views, and account the shown commands."""
        self._follow_episode()
        if self.jobs.exclusive is not None and self.last_frame is not None:
            frame = replace(self.last_frame, status=self.status(), records=())
        else:
            frame = self.build_frame(tuple(self._new_records))
            self._new_records.clear()
        if self.on_frame is not None:
            t0 = time.perf_counter()
            try:
                self.on_frame(frame)
                self.draw_times.append(time.perf_counter() - t0)
            except Exception as exc:
                log.error("console frame failed:\n%s", traceback.format_exc())
                self._notify(Notice(f"drawing failed: {exc!r}", True))
        now = time.perf_counter()
        self.rates.render(now)
        self.frames += 1
        self.last_frame = frame
        self.commands.shown(now)
        return frame

    def step_once(self, tick: bool = True) -> ViewFrame:
        """Drain, tick once (regardless of pacing and pause), render. For tests and tools."""
        self.drain()
        if tick:
            self.tick()
        return self.render()

    # -- frames --------------------------------------------------------------------------------
    def status(self) -> LoopStatus:
        busy = self.jobs.exclusive
        message = self.board.shown(self.episode.stage.value)
        return loop_status(self.session, self.rates, message, busy.name if busy else None)

    def build_frame(self, records: tuple[TickRecord, ...] = ()) -> ViewFrame:
        session = self.session
        ep = session.episode
        vertices = None
        geometry = session.object_geometry
        if geometry is not None and geometry.deformable:
            surface = ep.object_surface()
            vertices = surface[0] if surface is not None else None
        source = ep.wrist_trajectory
        if source is not self._path_source:
            self._path_source = source
            self._path = sample_trajectory(source) if source is not None else None
        goal = session.teleop_goal
        if goal is None:
            pose = ep.commanded_wrist_pose()
            goal = (pose.position, pose.rotation)
        return ViewFrame(
            ep.last_record,
            self.status(),
            vertices,
            self._path,
            goal,
            session.episode_id,
            geometry,
            records,
        )

    # -- running -------------------------------------------------------------------------------
    def _tick_due(self, now: float) -> float:
        return self.pace.due(now, self.episode.time, blocked=self.jobs.exclusive is not None)

    def run(self, stop: threading.Event | None = None) -> None:
        """Loop until `stop` is set (or `stop()` is called)."""
        stop = stop or self._stop
        self.pace.anchor(self.episode.time)
        period = 1.0 / self.render_hz
        next_render = time.perf_counter()
        while not stop.is_set() and not self._stop.is_set():
            if self.check_estop():
                self.render()
            if self.drain():
                self.render()
            if self._tick_due(time.perf_counter()) <= 0:
                self.pace.took_tick()
                self.tick()
            now = time.perf_counter()
            if now >= next_render:
                self.render()
                self.periodic_frames += 1
                # fixed deadlines keep the average at render_hz; after a stall, start afresh
                next_render = max(next_render + period, now)
            now = time.perf_counter()
            wait = min(self._tick_due(now), next_render - now)
            if wait > 0:
                self._wake.wait(min(wait, 0.1))
                self._wake.clear()

    def start(self) -> threading.Thread:
        """Run the loop on a daemon thread."""
        self._stop.clear()
        self._thread = threading.Thread(target=self.run, name="console-loop", daemon=True)
        self._thread.start()
        return self._thread

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the loop thread and end a recording (its outcome: the episode so far)."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        self.session.close()
