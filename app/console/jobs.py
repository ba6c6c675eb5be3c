"""Slow work off the console's loop thread: file reads and writes, building an episode, planning.

A command handler asks for one by returning a `JobRequest(name, work, done)`; the loop starts
it with `Jobs.start`: `work()` runs on a thread of its own; its result (or exception) comes
back to the loop as a `JobDone` command, and the loop calls `done(result)` between ticks. So
no command holds the loop (and with it the E-stop, the ticks and the view) for longer than a
few milliseconds.

An "exclusive" job uses the episode itself (grasp prediction): while it runs, the loop does
not tick, and it re-draws the last frame. A job that has not finished after `timeout` seconds
is reported once; a non-exclusive one is abandoned (its late result is ignored).
"""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass(frozen=True)
class JobRequest:
    """Slow work a command handler asks for: `work()` off the loop thread, then
    `done(result) -> message` back on it; exclusive: it holds the episode; timeout [s]."""

    name: str
    work: Callable[[], object]
    done: Callable[[object], str]
    exclusive: bool = False
    timeout: float = 10.0


@dataclass
class Job:
    """One job: its id, name (for messages), who asked, start [perf_counter s], what to do."""

    id: int
    name: str
    client_id: int | None
    started: float
    done: Callable[[object], str]
    exclusive: bool = False
    timeout: float = 10.0
    overdue: bool = False
    thread: threading.Thread | None = field(default=None, repr=False)


class Jobs:
    """The loop's running jobs (see module doc). `post(job_id, result, error)` hands a result
    back to the loop (it queues a JobDone command)."""

    def __init__(self, post: Callable[[int, object, BaseException | None], None]):
        self._post = post
        self._ids = itertools.count(1)
        self._mutex = threading.Lock()
        self.running: dict[int, Job] = {}

    def start(
        self,
        name: str,
        work: Callable[[], object],
        done: Callable[[object], str],
        client_id: int | None = None,
        exclusive: bool = False,
        timeout: float = 10.0,
    ) -> Job:
        """Run `work` on a new daemon thread; `done(result)` runs later on the loop thread."""
        job = Job(next(self._ids), name, client_id, time.perf_counter(), done, exclusive, timeout)

        def run() -> None:
            try:
                result = work()
            except BaseException as exc:  # handed to the loop, which shows it
                self._post(job.id, None, exc)
            else:
                self._post(job.id, result, None)

        job.thread = threading.Thread(target=run, name=f"console-job-{name}", daemon=True)
        with self._mutex:
            self.running[job.id] = job
        job.thread.start()
        return job

    def finish(self, job_id: int) -> Job | None:
        """The job whose result arrived (None when it was abandoned)."""
        with self._mutex:
            return self.running.pop(job_id, None)

    @property
    def exclusive(self) -> Job | None:
        """The running job that holds the episode, if any."""
        with self._mutex:
            return next((j for j in self.running.values() if j.exclusive), None)

    def check(self, now: float | None = None) -> list[Job]:
        """Jobs past their timeout, each reported once; non-exclusive ones are abandoned."""
        now = time.perf_counter() if now is None else now
        late = []
        with self._mutex:
            for job in list(self.running.values()):
                if not job.overdue and now - job.started > job.timeout:
                    job.overdue = True
                    late.append(job)
                    if not job.exclusive:
                        del self.running[job.id]
        return late

    def wait(self, timeout: float = 5.0) -> bool:
        """Block until no job runs (tests); False if some still ran after `timeout` [s]."""
        end = time.perf_counter() + timeout
        while True:
            with self._mutex:
                if not self.running:
                    return True
            if time.perf_counter() > end:
                return False
            time.sleep(0.002)
