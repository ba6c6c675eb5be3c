"""Run a sweep on Ray: one task per episode, the rows appended as tasks finish, resumable.

Each episode is one `ray.remote` task (num_cpus=1) that calls `evaluation.bench.run_job`,
the episode `tacdexgrasp run` and the bench run. An exception inside the episode becomes a
row with `error` set (and a worker that dies, a row naming Ray's error); the sweep goes on.
At most `workers` tasks are in flight at once, each new one submitted as one finishes, so a
sweep of any size holds only `workers` tasks in Ray and an interruption loses at most the
episodes in flight.

Ray runs locally by default (`ray.init(num_cpus=workers)`, no dashboard) or on an existing
cluster (`address`, e.g. "auto" or "ray://head:10001"); there every node needs this
project installed (`pip install -e ".[sweep]"`) and the object files at the same paths.
When Ray is already initialised in this process, the sweep uses that instance and leaves it
running.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path

from tacdexgrasp.sweep.results import ResultsFile, SweepSetupError, episode_row, row_key
from tacdexgrasp.sweep.spec import SweepSpec, Task

_COST = {"deformable": 2.0, "elongated": 1.5}
"""Relative wall time of an episode by category (as the bench orders its jobs): costly
episodes start first, so that the last worker does not finish long after the others."""

INSTALL_HINT = "pip install -e \".[sweep]\" (Ray and pyarrow)"


def import_ray():
    """Ray, or SweepSetupError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise SweepSetupError(f"Ray is not installed; sweeps need the sweep extra: "
                              f"{INSTALL_HINT}") from None
    return ray


def run_task(task: Task) -> dict:
    """One episode in a Ray worker: its row (with `error` set when the episode raised)."""
    from tacdexgrasp.evaluation.bench import run_job

    t0, c0 = time.perf_counter(), time.process_time()
    result, error = None, None
    try:
        result = run_job(task.job())
    except Exception as exc:  # the episode's failure is a row, never the sweep's
        error = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return episode_row(task, result, error, wall, cpu, os.getpid(), socket.gethostname())


def warm_up() -> int:
    """Import the episode's modules in a worker (the perf script's warm-up); its pid."""
    import tacdexgrasp.episode  # noqa: F401

    time.sleep(0.5)  # hold the worker so that the next warm-up lands on another
    return os.getpid()


_REMOTE: dict[str, object] = {}


def remote(ray, fn):
    """`fn` as a Ray task of one CPU, never retried (a crash is reported, not repeated)."""
    if fn.__name__ not in _REMOTE:
        _REMOTE[fn.__name__] = ray.remote(num_cpus=1, max_retries=0)(fn)
    return _REMOTE[fn.__name__]


LEAN_RAY_CONFIG = {
    "RAY_enable_metrics_collection": "0",
    "RAY_event_stats": "0",
    "RAY_task_events_report_interval_ms": "0",
    "RAY_enable_timeline": "0",
}
"""Ray system settings (environment variables, read when Ray starts) for a local instance:
no metrics collection, event statistics, task-event reports or timeline, which nothing in a
sweep reads (there is no dashboard). On this 2-core machine they cut the CPU time of Ray's
own processes during a 2-worker run by about a third (2.7 -> 1.7 CPU-s per 20 worker-s,
from the processes' CPU times; docs/sweep.md). A value already in the environment wins."""


def start_ray(workers: int | None = None, address: str | None = None) -> bool:
    """Start (or join) Ray unless it is initialised already; True when this call did.

    Ray's driver installs its own SIGTERM handler (an immediate exit); the caller's is put
    back, so that SIGTERM still ends a sweep cleanly (the rows flushed)."""
    ray = import_ray()
    if ray.is_initialized():
        return False
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no network at run time
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGTERM) if main_thread else None
    import logging

    try:
        if address:
            ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
        else:
            for key, value in LEAN_RAY_CONFIG.items():
                os.environ.setdefault(key, value)
            ray.init(num_cpus=int(workers or os.cpu_count() or 1), include_dashboard=False,
                     log_to_driver=False, logging_level=logging.WARNING)
    except Exception as exc:
        where = f"the Ray cluster at {address}" if address else "a local Ray instance"
        raise SweepSetupError(f"could not start {where}: {' '.join(str(exc).split())}") \
            from None
    finally:
        if main_thread and previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return True


class _SigtermWatch:
    """While inside, note a SIGTERM before the process's own handler runs: Ray's blocking
    calls turn whatever that handler raises into a plain KeyboardInterrupt, and `replay`
    raises the handler's own exception again (the CLI's: exit status 143, not 130)."""

    def __init__(self):
        self.seen = False
        self.previous = None

    def _handler(self, signum, frame):
        self.seen = True
        if callable(self.previous):
            self.previous(signum, frame)
        raise KeyboardInterrupt("SIGTERM")

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.getsignal(signal.SIGTERM)
            signal.signal(signal.SIGTERM, self._handler)
        return self

    def __exit__(self, *exc):
        if self.previous is not None:
            signal.signal(signal.SIGTERM, self.previous)

    def replay(self) -> None:
        if self.seen and callable(self.previous):
            self.previous(signal.SIGTERM, None)


def _cost(spec: SweepSpec) -> dict[str, float]:
    from tacdexgrasp.objects import get_object

    return {name: _COST.get(get_object(src).category, 1.0) for name, src in spec.objects.items()}


def pending_tasks(spec: SweepSpec, store: ResultsFile, retry_errors: bool = False) -> list[Task]:
    """The sweep's episodes not yet in `store` (with retry_errors, errors count as not yet),
    costly ones first."""
    done = {row_key(r) for r in store.rows if not (retry_errors and r.get("error"))}
    tasks = [t for t in spec.tasks() if t.key not in done]
    cost = _cost(spec)
    tasks.sort(key=lambda t: -cost[t.object])  # stable: the file's order within a cost
    return tasks


class Progress:
    """A one-line progress bar with an ETA on `stream`."""

    def __init__(self, total: int, resumed: int, stream=None, enabled: bool = True):
        stream = sys.stderr if stream is None else stream
        self.total, self.resumed, self.stream, self.enabled = total, resumed, stream, enabled
        self.t0 = time.perf_counter()
        self._last = -math.inf
        self._ran = 0
        try:
            self.tty = bool(enabled and stream.isatty())
        except (AttributeError, ValueError):
            self.tty = False

    def update(self, ran: int, errors: int, final: bool = False) -> None:
        """Redraw (a terminal: at most twice a second; a log: one line per finished episode,
        at most every 10 s)."""
        now = time.perf_counter()
        if not self.enabled:
            return
        if not final:
            if self.tty and now - self._last < 0.5:
                return
            if not self.tty and (ran == self._ran or now - self._last < 10.0):
                return
        self._last, self._ran = now, ran
        done = self.resumed + ran
        width = 30
        filled = int(width * done / self.total) if self.total else width
        elapsed = now - self.t0
        left = self.total - done
        eta = f"~{elapsed / ran * left:4.0f} s left" if ran else "ETA after the first episode"
        extra = f" ({self.resumed} resumed)" if self.resumed else ""
        errs = f", {errors} errors" if errors else ""
        bar = "#" * filled + "-" * (width - filled)
        self.stream.write(f"{chr(13) if self.tty else ''}[{bar}] {done}/{self.total} episodes"
                          f"{extra}{errs}  {elapsed:5.0f} s elapsed, {eta}")
        if final or not self.tty:
            self.stream.write("\n")
        self.stream.flush()


def run_sweep(spec: SweepSpec, out, workers: int | None = None, address: str | None = None,
              max_episodes: int | None = None, retry_errors: bool = False,
              progress: bool = True, stream=None) -> dict:
    """Run the episodes of `spec` not yet in `out/results.parquet`; return a summary.

    workers: episodes at once (default: the machine's cores, or the cluster's CPUs).
    address: an existing Ray cluster (None: a local instance). max_episodes: stop after this
    many episodes (the rest run on a rerun). retry_errors: rerun the episodes whose rows
    hold an error (their old rows are replaced).
    """
    for name, value in (("workers", workers), ("max_episodes", max_episodes)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                  or value < (1 if name == "workers" else 0)):
            raise ValueError(f"{name}: must be an integer >= {1 if name == 'workers' else 0}, "
                             f"got {value!r}")
    from tacdexgrasp.sweep.results import import_pyarrow

    import_pyarrow()
    ray = import_ray()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    store = ResultsFile(out, spec.meta())
    tasks = pending_tasks(spec, store, retry_errors)
    total = spec.n_episodes
    resumed = total - len(tasks)
    if max_episodes is not None:
        tasks = tasks[:max_episodes]
    if retry_errors:  # the old rows of the errors about to run again
        store.drop({t.key for t in tasks})
    summary = {"results": str(store.path), "episodes": total, "resumed": resumed,
               "ran": 0, "errors": 0, "left": total - resumed, "workers": workers,
               "elapsed_s": 0.0, "ray_init_s": 0.0, "episode_wall_s": 0.0,
               "episodes_per_s": 0.0, "ray_overhead": float("nan")}
    if not tasks:
        store.flush()
        return summary
    t_init = time.perf_counter()
    started = start_ray(workers, address)
    summary["ray_init_s"] = time.perf_counter() - t_init
    try:
        capacity = max(1, int(ray.cluster_resources().get("CPU", 1)))
        workers = min(workers or capacity, capacity, len(tasks))
        summary["workers"] = workers
        run = remote(ray, run_task)
        bar = Progress(total, resumed, stream, progress)
        queue = iter(tasks)
        inflight: dict = {}
        ran = errors = 0
        wall_sum = 0.0

        def submit() -> None:
            task = next(queue, None)
            if task is not None:
                inflight[run.remote(task)] = task

        t0 = time.perf_counter()
        watch = _SigtermWatch()
        try:
            watch.__enter__()
            for _ in range(workers):
                submit()
            while inflight:
                ready, _ = ray.wait(list(inflight), num_returns=1, timeout=1.0)
                for ref in ready:
                    task = inflight.pop(ref)
                    submit()
                    try:
                        row = ray.get(ref)
                    except Exception as exc:  # the worker died, or Ray lost the task
                        msg = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
                        row = episode_row(task, None, msg[:2000], 0.0, 0.0, -1, "")
                    store.add(row)
                    ran += 1
                    errors += bool(row.get("error"))
                    wall_sum += row.get("wall_s") or 0.0
                store.maybe_flush()
                bar.update(ran, errors)
        except BaseException:
            for ref in inflight:
                try:
                    ray.cancel(ref, force=True)
                except Exception:
                    pass
            watch.__exit__()
            watch.replay()  # a SIGTERM: the process's own handler's exception
            raise
        finally:
            watch.__exit__()
            store.flush()
            elapsed = time.perf_counter() - t0
            summary.update(ran=ran, errors=errors, left=total - resumed - ran,
                           elapsed_s=elapsed, episode_wall_s=wall_sum,
                           episodes_per_s=ran / elapsed if elapsed > 0 else 0.0,
                           ray_overhead=1.0 - wall_sum / (workers * elapsed)
                           if elapsed > 0 else float("nan"))
            try:
                bar.update(ran, errors, final=True)
            except Exception:  # a closed stream: the rows are safe, the summary stands
                pass
    finally:
        if started:
            ray.shutdown()
    return summary
