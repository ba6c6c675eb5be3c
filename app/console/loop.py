"""The console's single loop: it owns the Episode, drains the command queue between ticks,
paces the simulation to real time x speed and hands a ViewFrame to the views about 30 times
a second.

Nothing else touches the episode. GUI callbacks call `submit()` from their threads; the loop
thread applies what they queued (see `actions.py`) and reports the outcome through
`on_notice`, errors included. The loop reads the rig only through Episode methods (its
time, the wrist's trajectory and commanded pose, the object's surface).

The E-stop is out of band: `request_estop()` (any thread) sets a flag that the loop checks
before every command and every tick, so no queued or running command can delay it. Slow
work (preset files, building an episode, grasp planning) runs as jobs off the loop thread
(`jobs.py`); every command applied on the loop thread is short. While recording, each tick
goes to the `ConsoleRecorder` (its own thread) without waiting.
"""

from __future__ import annotations

import itertools
import logging
import queue
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from app.console import actions
from app.console import commands as c
from app.console.frame import (
    OVERLAYS,
    LoopStatus,
    ObjectGeometry,
    RecordingStatus,
    ViewFrame,
    object_geometry,
)
from app.console.geometry import sample_trajectory
from app.console.jobs import Jobs
from app.console.presets import PresetStore
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.episode import Episode, EpisodeConfig
from tacdexgrasp.tick_record import TickRecord

log = logging.getLogger("tacdexgrasp.console")

MAX_LAG = 0.25
"""Wall seconds the simulation may fall behind before the pacing stops trying to catch up."""

MESSAGE_AGE = 20.0
"""[s] wall time after which an operator message (not an error) is no longer shown."""


@dataclass(frozen=True)
class Notice:
    """A message for the operator: to one client (client_id) or everyone (None)."""

    text: str
    is_error: bool = False
    client_id: int | None = None
    command: str = ""
    alert: bool = False  # not an error, but shown in red (the E-stop)


@dataclass(frozen=True)
class Latency:
    """One command's trip: submit -> applied by the loop -> first frame showing it [s]."""

    command: str
    applied: float
    shown: float


class ConsoleLoop:
    """Owner of the episode (see module doc).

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
        self.speed = float(speed)
        self.paused = bool(paused)
        self.held_for_viewer = bool(hold_for_viewer)
        self.released_at: float | None = None  # episode time [s] when the first viewer came
        self.pending_steps = 0
        self.overlays: dict[str, bool] = dict.fromkeys(OVERLAYS, True)
        self.teleop_goal: tuple[np.ndarray, np.ndarray] | None = None
        self.params_version = 0
        self.params_origin: int | None = None
        self.episode_id = 0
        self.message, self.message_is_error = "", False
        self._message_stage = ""
        self._message_wall = 0.0
        self.presets = PresetStore(presets)
        self.preset_names: list[str] = []
        self.recorder = recorder
        self.jobs = Jobs(self._post_job)
        self._estop_request = threading.Event()
        self._estop_clients: list[int | None] = []
        self._estop_pending = False  # latched during an exclusive job, applied right after it
        self.estop_latency: deque[float] = deque(maxlen=100)  # request -> latched [s]
        self._estop_requested_at = 0.0
        self.latencies: deque[Latency] = deque(maxlen=2000)
        self.frames = 0
        self.periodic_frames = 0  # frames drawn on the render_hz schedule (not for commands)
        self.draw_times: deque[float] = deque(maxlen=600)  # on_frame durations [s]
        self.tick_times: deque[float] = deque(maxlen=600)  # episode.tick durations [s]
        self.last_frame: ViewFrame | None = None
        self._queue: queue.SimpleQueue[c.Queued] = queue.SimpleQueue()
        self._deferred: list[c.Queued] = []  # commands that wait for an exclusive job
        self._wake = threading.Event()
        self._seq = itertools.count(1)
        self._applied_seq = 0
        self._unshown: list[c.Queued] = []
        self._tick_walls: deque[tuple[float, float]] = deque(maxlen=120)
        self._render_walls: deque[float] = deque(maxlen=120)
        self._last_render = -np.inf
        self._path_source = None
        self._path: np.ndarray | None = None
        self._new_records: deque[TickRecord] = deque(maxlen=1000)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.episode: Episode
        self.object_geometry: ObjectGeometry | None = None
        self.install(self.build_episode(config))

    # -- called from any thread ----------------------------------------------------------------
    def submit(self, command: c.Command, client_id: int | None = None) -> c.Queued:
        """Queue a command for the loop (applied before the next tick); returns the envelope.
        An EStop does not queue: it goes out of band (`request_estop`)."""
        if not isinstance(command, c.Command):
            raise TypeError(f"not a console command: {command!r}")
        item = c.Queued(command, client_id, next(self._seq), time.perf_counter())
        if isinstance(command, c.EStop):
            self.request_estop(client_id)
            self._applied_seq = max(self._applied_seq, item.seq)
            return item
        self._queue.put(item)
        self._wake.set()
        return item

    def request_estop(self, client_id: int | None = None) -> None:
        """Latch the E-stop at the loop's next check (before any further command or tick)."""
        self._estop_clients.append(client_id)
        if not self._estop_request.is_set():
            self._estop_requested_at = time.perf_counter()
        self._estop_request.set()
        self._wake.set()

    @property
    def estop_latched(self) -> bool:
        """The E-stop is latched: the episode is stopped, or it is stopped the moment the
        running exclusive job (grasp planning, which moves nothing) returns."""
        return self.episode.estopped or self._estop_pending

    def viewer_connected(self) -> None:
        """Someone is watching: start the simulation if it was held for a viewer."""
        if self.held_for_viewer:
            self.held_for_viewer = False
            self.released_at = self.episode.time
            self._anchor_next = True
        self._wake.set()

    def wake(self) -> None:
        """Make the loop look at its state now (e.g. after a control-lock change)."""
        self._wake.set()

    @property
    def applied_seq(self) -> int:
        """Number of the last command the loop has applied (or refused)."""
        return self._applied_seq

    # -- state the actions use -----------------------------------------------------------------
    @property
    def params(self) -> ControllerParams:
        return self.episode.config.params

    def set_params(self, params: ControllerParams, origin: int | None) -> None:
        """New controller parameters from the next tick on (estimates are kept)."""
        self.episode.update_params(params)
        self.params_version += 1
        self.params_origin = origin

    def set_paused(self, paused: bool) -> None:
        self.paused = bool(paused)
        if not self.paused:
            self.pending_steps = 0
        self._anchor()

    def set_speed(self, speed: float) -> None:
        self.speed = float(speed)
        self._anchor()

    @staticmethod
    def build_episode(config: EpisodeConfig) -> Episode:
        """A new episode, ticked once (any thread: it touches nothing of the loop's)."""
        episode = Episode(config)
        episode.tick()
        return episode

    def rebuild(self, config: EpisodeConfig) -> None:
        """Replace the episode now, on this thread (the new one is built first: a bad config
        keeps the old one). The Rebuild and Reset commands build it as a job instead."""
        self.install(self.build_episode(config))

    def install(self, episode: Episode) -> None:
        """Make `episode` the loop's episode (a recording goes on in a new file)."""
        old = getattr(self, "episode", None)
        recording = self.recorder is not None and self.recorder.active
        if recording and old is not None:
            self.recorder.stop(old.metrics.result())
        self.episode = episode
        self._new_records.clear()
        self._tick_walls.clear()  # rates must not mix two episodes' clocks
        self.object_geometry = object_geometry(episode)
        self.teleop_goal = None
        self.episode_id += 1
        self.params_version += 1
        self.params_origin = None
        self._path_source = None
        self._anchor()
        if recording:
            self.recorder.start(episode.config)
            self._record(episode.last_record)

    # -- recording -------------------------------------------------------------------------------
    def start_recording(self) -> str:
        """Record this episode and every later one (to the recorder's folder)."""
        if self.recorder is None:
            raise actions.Refused("recording is not available in this console")
        if self.recorder.active:
            raise actions.Refused("already recording")
        self.recorder.start(self.episode.config)
        self.episode.note_event("operator: record")
        return f"recording to {self.recorder.folder}/"

    def stop_recording(self) -> str:
        if self.recorder is None or not self.recorder.active:
            raise actions.Refused("not recording")
        self.recorder.stop(self.episode.metrics.result())
        return "recording stopped"

    def _record(self, record: TickRecord | None) -> None:
        rec = self.recorder
        if rec is None or not rec.active or record is None:
            return
        vertices = faces = None
        geometry = self.object_geometry
        if geometry is not None and geometry.deformable:
            surface = self.episode.object_surface()
            if surface is not None:
                vertices, faces = surface
        rec.feed(record, vertices, faces)

    # -- jobs ------------------------------------------------------------------------------------
    def start_job(self, name, work, done, client_id=None, exclusive=False, timeout=10.0):
        """Run `work()` off the loop thread; `done(result) -> message` runs here later."""
        return self.jobs.start(name, work, done, client_id, exclusive, timeout)

    def _post_job(self, job_id: int, result, error) -> None:
        self._queue.put(
            c.Queued(c.JobDone(job_id, result, error), None, next(self._seq), time.perf_counter())
        )
        self._wake.set()

    def _job_done(self, item: c.Queued) -> None:
        cmd = item.command
        job = self.jobs.finish(cmd.job)
        if job is None:  # abandoned after its timeout: already reported
            return
        try:
            if cmd.error is not None:
                raise cmd.error
            text = job.done(cmd.result)
        except Exception as exc:
            bug = _is_bug(exc)
            if bug:
                log.error("console job %s failed: %r", job.name, exc)
            verb = "failed" if bug else "refused"
            text = f"{job.name} {verb}: {exc}"
            self._notify(Notice(text, True, job.client_id, job.name))
        else:
            if text:
                self._notify(Notice(text, False, job.client_id, job.name))
            text = text or f"{job.name} done"
        if self._estop_pending and self.jobs.exclusive is None:
            self._estop_pending = False
            # the stop's message replaces the job's: it says how the job ended
            self._apply_estop(f"The {job.name} that was running ended first ({text}).")

    def _check_jobs(self) -> None:
        for job in self.jobs.check():
            what = "still running" if job.exclusive else "abandoned"
            text = f"{job.name}: no result after {job.timeout:g} s ({what})"
            self._notify(Notice(text, True, job.client_id, job.name))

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

    # -- the E-stop ------------------------------------------------------------------------------
    def check_estop(self) -> bool:
        """Latch a requested E-stop now (the loop calls this before every command and tick);
        True if one was latched."""
        if not self._estop_request.is_set():
            return False
        self._estop_request.clear()
        self.estop_latency.append(time.perf_counter() - self._estop_requested_at)
        self.pending_steps = 0
        if self.estop_latched:  # pressed again: it already holds
            self._estop_clients = []
            return True
        if self.jobs.exclusive is not None:
            self._estop_pending = True
            busy = self.jobs.exclusive.name
            text = (
                f"E-STOP latched during {busy}: the hand stops as soon as it returns "
                f"(the {busy} is not interrupted; the message says how it ended)"
            )
            self._notify(Notice(text, False, None, "EStop", alert=True))
            return True
        self._apply_estop()
        return True

    def _apply_estop(self, after: str = "") -> None:
        """Latch the E-stop now; `after`: what became of the job it waited for."""
        clients, self._estop_clients = self._estop_clients, []
        try:
            text = actions.apply(self, c.EStop(), clients[-1] if clients else None)
            text = f"{text} {after}" if after else text
        except Exception as exc:  # never swallowed: shown in red
            log.error("E-stop failed:\n%s", traceback.format_exc())
            self._notify(Notice(f"E-stop failed: {exc!r}", True, None, "EStop"))
            return
        self._notify(Notice(text, False, None, "EStop", alert=True))

    # -- the iteration -------------------------------------------------------------------------
    def drain(self) -> int:
        """Apply every queued command (the E-stop first, checked before each); returns how
        many. While an exclusive job holds the episode, commands wait for it (in order)."""
        items: list[c.Queued] = []
        while True:
            try:
                items.append(self._queue.get_nowait())
            except queue.Empty:
                break
        self.check_estop()
        done = [i for i in items if isinstance(i.command, c.JobDone)]
        for item in done:
            self.check_estop()
            self._job_done(item)
        items = self._deferred + [i for i in items if not isinstance(i.command, c.JobDone)]
        self._deferred = []
        # teleop drags arrive faster than ticks: only the newest pose of a batch matters
        last_teleop = max(
            (i for i, q in enumerate(items) if isinstance(q.command, c.TeleopPose)), default=-1
        )
        for i, item in enumerate(items):
            if self.jobs.exclusive is not None:
                self._deferred.append(item)
                continue
            self.check_estop()
            if isinstance(item.command, c.TeleopPose) and i != last_teleop:
                self._done(item, "")
                continue
            self._apply(item)
        self._check_jobs()
        return len(items) + len(done) - len(self._deferred)

    def _apply(self, item: c.Queued) -> None:
        name = type(item.command).__name__
        try:
            text = actions.apply(self, item.command, item.client_id)
        except Exception as exc:  # every failure goes to the operator, none is swallowed
            bug = _is_bug(exc)
            if bug:
                log.error("console command %s failed:\n%s", name, traceback.format_exc())
            text = f"{name} failed: {exc!r}" if bug else f"{name} refused: {exc}"
            self._notify(Notice(text, True, item.client_id, name))
        else:
            if text:
                self._notify(Notice(text, False, item.client_id, name, alert=name == "EStop"))
        self._done(item, name)

    def _done(self, item: c.Queued, name: str) -> None:
        self._applied_seq = max(self._applied_seq, item.seq)
        self._unshown.append(replace(item, applied=time.perf_counter()))

    def _notify(self, notice: Notice) -> None:
        self.message, self.message_is_error = notice.text, notice.is_error or notice.alert
        self._message_stage = self.episode.stage.value
        self._message_wall = time.perf_counter()
        if self.on_notice is not None:
            try:
                self.on_notice(notice)
            except Exception:
                log.exception("console notice callback failed")

    def shown_message(self) -> tuple[str, bool]:
        """The operator message still true now: a non-error message only while the stage it
        was given in lasts (and for at most MESSAGE_AGE s); errors for MESSAGE_AGE s."""
        if not self.message:
            return "", False
        age = time.perf_counter() - self._message_wall
        if age > MESSAGE_AGE:
            return "", False
        if not self.message_is_error and self._message_stage != self.episode.stage.value:
            return "", False
        return self.message, self.message_is_error

    def tick(self) -> TickRecord | None:
        """One controller tick; an exception pauses the loop and is shown to the operator."""
        self.check_estop()
        if self.jobs.exclusive is not None:
            return None
        t0 = time.perf_counter()
        try:
            record = self.episode.tick()
        except Exception as exc:
            log.error("episode tick failed:\n%s", traceback.format_exc())
            self.paused = True
            self._notify(Notice(f"tick failed, loop paused: {exc!r}", True))
            return None
        now = time.perf_counter()
        self.tick_times.append(now - t0)
        self._new_records.append(record)
        self._tick_walls.append((now, record.time))
        self._record(record)
        return record

    def render(self) -> ViewFrame:
        """Build the frame, hand it to the views, and account the shown commands."""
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
        self._last_render = now
        self._render_walls.append(now)
        self.frames += 1
        self.last_frame = frame
        for item in self._unshown:
            name = type(item.command).__name__
            self.latencies.append(
                Latency(name, item.applied - item.submitted, now - item.submitted)
            )
        self._unshown.clear()
        return frame

    def step_once(self, tick: bool = True) -> ViewFrame:
        """Drain, tick once (regardless of pacing and pause), render. For tests and tools."""
        self.drain()
        if tick:
            self.tick()
        return self.render()

    # -- frames --------------------------------------------------------------------------------
    def status(self) -> LoopStatus:
        ep = self.episode
        spec = ep.object_spec
        busy = self.jobs.exclusive
        legal = actions.legal_actions(self)
        if busy is not None:
            legal = dict.fromkeys(legal, False)
        message, is_error = self.shown_message()
        if busy is not None and not message:
            message, is_error = f"{busy.name}...", False
        if self.held_for_viewer:
            message = "waiting for a viewer: the simulation starts when one connects"
            is_error = False
        return LoopStatus(
            rtf=self._rate_sim(),
            control_hz=_rate(self._tick_walls),
            rig_status=ep.rig_status(),
            render_hz=_rate([(t, 0.0) for t in self._render_walls]),
            speed=self.speed,
            paused=self.paused,
            estopped=self.estop_latched,
            legal=legal,
            object_name=_object_label(ep.config.object, spec),
            method=ep.config.method,
            scenario=ep.config.scenario,
            seed=ep.config.seed,
            params=self.params,
            params_version=self.params_version,
            params_origin=self.params_origin,
            message=message,
            message_is_error=is_error,
            overlays=dict(self.overlays),
            stage_text=actions.stage_text(self),
            recording=self._recording_status(),
            plan=actions.plan_poses(self),
            presets=tuple(self.preset_names),
            presets_folder=str(self.presets.folder),
        )

    def _recording_status(self) -> RecordingStatus | None:
        rec = self.recorder
        if rec is None:
            return None
        return RecordingStatus(
            active=rec.active,
            name=rec.name,
            size_bytes=rec.size_bytes,
            dropped=rec.dropped,
            error=rec.error,
            viewer_url=rec.viewer_url or "",
            folder=str(rec.folder),
        )

    def build_frame(self, records: tuple[TickRecord, ...] = ()) -> ViewFrame:
        ep = self.episode
        record = ep.last_record
        vertices = None
        geometry = self.object_geometry
        if geometry is not None and geometry.deformable:
            surface = ep.object_surface()
            vertices = surface[0] if surface is not None else None
        source = ep.wrist_trajectory
        if source is not self._path_source:
            self._path_source = source
            self._path = sample_trajectory(source) if source is not None else None
        goal = self.teleop_goal
        if goal is None:
            pose = ep.commanded_wrist_pose()
            goal = (pose.position, pose.rotation)
        return ViewFrame(
            record,
            self.status(),
            vertices,
            self._path,
            goal,
            self.episode_id,
            self.object_geometry,
            records,
        )

    # -- running -------------------------------------------------------------------------------
    _anchor_next = False

    def _anchor(self) -> None:
        self._anchor_wall = time.perf_counter()
        self._anchor_sim = self.episode.time

    def _tick_due(self, now: float) -> float:
        """Seconds until the next tick is due (<= 0: now; inf: paused, held for a viewer or
        while an exclusive job holds the episode)."""
        if self.held_for_viewer or self.jobs.exclusive is not None:
            return np.inf
        if self._anchor_next:
            self._anchor_next = False
            self._anchor()
        if self.paused:
            return 0.0 if self.pending_steps > 0 else np.inf
        if self.speed <= 0:
            return 0.0
        due = self._anchor_wall + (self.episode.time - self._anchor_sim) / self.speed
        if now - due > MAX_LAG:
            self._anchor()
            return 0.0
        return due - now

    def run(self, stop: threading.Event | None = None) -> None:
        """Loop until `stop` is set (or `stop()` is called)."""
        stop = stop or self._stop
        self._anchor()
        period = 1.0 / self.render_hz
        next_render = time.perf_counter()
        while not stop.is_set() and not self._stop.is_set():
            if self.check_estop():
                self.render()
            if self.drain():
                self.render()
            if self._tick_due(time.perf_counter()) <= 0:
                if self.paused:
                    self.pending_steps -= 1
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
        if self.recorder is not None:
            if self.recorder.active:
                self.recorder.stop(self.episode.metrics.result())
            self.recorder.close()

    def wait_applied(self, item: c.Queued, timeout: float = 5.0) -> bool:
        """Block until the loop thread has applied `item` (True) or `timeout` [s] passed."""
        end = time.perf_counter() + timeout
        while self._applied_seq < item.seq:
            if time.perf_counter() > end:
                return False
            time.sleep(0.001)
        return True

    def _rate_sim(self) -> float:
        w = self._tick_walls
        if len(w) < 2:
            return 0.0
        recent = [x for x in w if x[0] >= w[-1][0] - 1.0]
        if len(recent) < 2 or recent[-1][0] <= recent[0][0]:
            return 0.0
        return (recent[-1][1] - recent[0][1]) / (recent[-1][0] - recent[0][0])


def _rate(samples) -> float:
    """Events per second over the last second of (wall, _) samples."""
    s = list(samples)
    if len(s) < 2:
        return 0.0
    recent = [x for x in s if x[0] >= s[-1][0] - 1.0]
    span = recent[-1][0] - recent[0][0]
    return (len(recent) - 1) / span if span > 0 else 0.0


def _is_bug(exc: Exception) -> bool:
    return not isinstance(
        exc, (actions.Refused, ValueError, FileNotFoundError, RuntimeError, OSError)
    )


def _object_label(obj, spec) -> str:
    """The name the operator chose (a built-in name or file path), else the spec's name."""
    return obj if isinstance(obj, str) else getattr(spec, "name", str(obj))
