"""The console's command queue: GUI threads put commands in, the loop thread applies them.

`submit()` (any thread) queues a command; `drain()` (the loop thread, between ticks) applies
every queued one through `actions.apply` on the session, checking the E-stop before each,
and tells the operator each outcome (errors included) through `notify`. A handler that asks
for slow work gets a job (`jobs.py`); its result comes back through the same queue. While an
exclusive job holds the episode, commands wait for it, in order.

The E-stop is out of band: `request_estop()` (any thread) sets a flag that the loop checks
before every command and every tick, so no queued or running command can delay it.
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

from app.console import actions
from app.console import commands as c
from app.console.jobs import Job, JobRequest, Jobs
from app.console.notices import Notice, is_bug
from app.console.session import ConsoleSession

log = logging.getLogger("tacdexgrasp.console")


@dataclass(frozen=True)
class Latency:
    """One command's trip: submit -> applied by the loop -> first frame showing it [s]."""

    command: str
    applied: float
    shown: float


class Dispatcher:
    """See module doc. notify(Notice): where outcomes go; wake: set when there is work."""

    def __init__(
        self, session: ConsoleSession, notify: Callable[[Notice], None], wake: threading.Event
    ):
        self.session = session
        self.notify = notify
        self._wake = wake
        self.jobs = Jobs(self._post_job)
        self._queue: queue.SimpleQueue[c.Queued] = queue.SimpleQueue()
        self._deferred: list[c.Queued] = []  # commands that wait for an exclusive job
        self._seq = itertools.count(1)
        self._applied_seq = 0
        self._unshown: list[c.Queued] = []
        self.latencies: deque[Latency] = deque(maxlen=2000)
        self._estop_request = threading.Event()
        self._estop_clients: list[int | None] = []
        self._estop_requested_at = 0.0
        self.estop_latency: deque[float] = deque(maxlen=100)  # request -> latched [s]

    # -- called from any thread ----------------------------------------------------------------
    def submit(self, command: c.Command, client_id: int | None = None) -> c.Queued:
        """Queue a command (applied before the next tick); returns the envelope. An EStop does
        not queue: it goes out of band (`request_estop`)."""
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
    def applied_seq(self) -> int:
        """Number of the last command the loop has applied (or refused)."""
        return self._applied_seq

    def wait_applied(self, item: c.Queued, timeout: float = 5.0) -> bool:
        """Block until the loop thread has applied `item` (True) or `timeout` [s] passed."""
        end = time.perf_counter() + timeout
        while self._applied_seq < item.seq:
            if time.perf_counter() > end:
                return False
            time.sleep(0.001)
        return True

    # -- the E-stop (loop thread) --------------------------------------------------------------
    def check_estop(self) -> bool:
        """Latch a requested E-stop now (before every command and tick); True if one was."""
        if not self._estop_request.is_set():
            return False
        self._estop_request.clear()
        self.estop_latency.append(time.perf_counter() - self._estop_requested_at)
        session = self.session
        session.pace.pending_steps = 0
        if session.estop_latched:  # pressed again: it already holds
            self._estop_clients = []
            return True
        if self.jobs.exclusive is not None:
            session.estop_pending = True
            busy = self.jobs.exclusive.name
            text = (
                f"E-STOP latched during {busy}: the hand stops as soon as it returns "
                f"(the {busy} is not interrupted; the message says how it ended)"
            )
            self.notify(Notice(text, False, None, "EStop", alert=True))
            return True
        self._apply_estop()
        return True

    def _apply_estop(self, after: str = "") -> None:
        """Latch the E-stop now; `after`: what became of the job it waited for."""
        clients, self._estop_clients = self._estop_clients, []
        try:
            text = actions.apply(self.session, c.EStop(), clients[-1] if clients else None)
            text = f"{text} {after}" if after else text
        except Exception as exc:  # never swallowed: shown in red
            log.error("E-stop failed:\n%s", traceback.format_exc())
            self.notify(Notice(f"E-stop failed: {exc!r}", True, None, "EStop"))
            return
        self.notify(Notice(text, False, None, "EStop", alert=True))

    # -- jobs (loop thread) --------------------------------------------------------------------
    def start_job(self, request: JobRequest, client_id: int | None = None) -> Job:
        """Run `request.work()` off the loop thread; its `done` runs on it later."""
        r = request
        return self.jobs.start(r.name, r.work, r.done, client_id, r.exclusive, r.timeout)

    def _post_job(self, job_id: int, result, error) -> None:
        done = c.JobDone(job_id, result, error)
        self._queue.put(c.Queued(done, None, next(self._seq), time.perf_counter()))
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
            bug = is_bug(exc)
            if bug:
                log.error("console job %s failed: %r", job.name, exc)
            verb = "failed" if bug else "refused"
            text = f"{job.name} {verb}: {exc}"
            self.notify(Notice(text, True, job.client_id, job.name))
        else:
            if text:
                self.notify(Notice(text, False, job.client_id, job.name))
            text = text or f"{job.name} done"
        if self.session.estop_pending and self.jobs.exclusive is None:
            self.session.estop_pending = False
            # the stop's message replaces the job's: it says how the job ended
            self._apply_estop(f"The {job.name} that was running ended first ({text}).")

    def _check_jobs(self) -> None:
        for job in self.jobs.check():
            what = "still running" if job.exclusive else "abandoned"
            text = f"{job.name}: no result after {job.timeout:g} s ({what})"
            self.notify(Notice(text, True, job.client_id, job.name))

    # -- commands (loop thread) ----------------------------------------------------------------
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
                self._done(item)
                continue
            self._apply(item)
        self._check_jobs()
        return len(items) + len(done) - len(self._deferred)

    def _apply(self, item: c.Queued) -> None:
        name = type(item.command).__name__
        try:
            outcome = actions.apply(self.session, item.command, item.client_id)
            if isinstance(outcome, JobRequest):
                self.start_job(outcome, item.client_id)
                outcome = ""
        except Exception as exc:  # every failure goes to the operator, none is swallowed
            bug = is_bug(exc)
            if bug:
                log.error("console command %s failed:\n%s", name, traceback.format_exc())
            text = f"{name} failed: {exc!r}" if bug else f"{name} refused: {exc}"
            self.notify(Notice(text, True, item.client_id, name))
        else:
            if outcome:
                self.notify(Notice(outcome, False, item.client_id, name, alert=name == "EStop"))
        self._done(item)

    def _done(self, item: c.Queued) -> None:
        self._applied_seq = max(self._applied_seq, item.seq)
        self._unshown.append(replace(item, applied=time.perf_counter()))

    def shown(self, now: float) -> None:
        """A frame showing every applied command went out at `now`: account their trips."""
        for item in self._unshown:
            name = type(item.command).__name__
            self.latencies.append(
                Latency(name, item.applied - item.submitted, now - item.submitted)
            )
        self._unshown.clear()
