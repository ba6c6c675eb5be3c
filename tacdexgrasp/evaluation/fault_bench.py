"""The fault bench (`tacdexgrasp bench --faults`): episodes with one injected fault each
(`tacdexgrasp.evaluation.faults`), on rigid objects with the default method, and per fault the
success rate, what the episode did (held, set down, dropped), what the controller reported, and
whether any non-finite command ever reached the servos (it must be never).

Each fault runs on every object and seed; a pad fault given without a finger runs once per
finger. `none` (no fault) is the baseline. Writes faults.md, faults.csv and
fault_episodes.jsonl to the output folder (fault_episodes.partial.jsonl while it runs, one
row appended per finished episode; a rerun on the same folder runs only what is missing).
"""

from __future__ import annotations

import csv
import multiprocessing as mp
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.evaluation.faults import FAULTS, PAD_FAULTS, FaultSpec

RIGID_OBJECTS = ("apple", "tissue", "oreo_box", "white_box")
"""The paper's rigid objects: the fault bench's default."""

BASELINE = "none"


def expand_faults(names=None) -> list[str]:
    """Fault labels to run: `names` ('NAME' or 'NAME:finger'; None or empty: every fault), a
    pad fault without a finger once per finger; the baseline first. ValueError on a bad
    name."""
    out = [BASELINE]
    for text in names or FAULTS:
        name, _, finger = str(text).partition(":")
        if name == BASELINE:
            continue
        if name in PAD_FAULTS and not finger:
            out += [FaultSpec(name, f).label for f in FINGERS]
        else:
            out.append(FaultSpec(name, finger).label)
    return list(dict.fromkeys(out))


@dataclass(frozen=True)
class FaultJob:
    """One episode of the fault bench."""

    object: str
    fault: str
    seed: int
    rig: str
    method: str
    scenario: str = "transport"
    onset: float | None = None


def outcome(result) -> str:
    """'held' (lifted and carried to the end, under the public thresholds), 'set down',
    'dropped' or 'failed' (anything else: not grasped, slipped too far, ...)."""
    if result.set_down:
        return "set down"
    if result.failure_reason.startswith("dropped"):
        return "dropped"
    if result.success_public:
        return "held"
    return "failed"


def run_fault_job(job: FaultJob) -> dict:
    """Run one episode (in a worker process); its row (JSON-ready)."""
    from tacdexgrasp.episode import episode_config
    from tacdexgrasp.evaluation.faults import parse_faults, run_with_faults

    config = episode_config(job.object, job.method, job.scenario, job.seed, job.rig)
    specs = () if job.fault == BASELINE else parse_faults([job.fault], job.onset)
    t0 = time.perf_counter()
    result, report = run_with_faults(config, specs)
    return {
        "fault": job.fault,
        "object": job.object,
        "source": job.object,
        "scenario": job.scenario,
        "onset": job.onset,
        "seed": job.seed,
        "rig": job.rig,
        "method": job.method,
        "success": bool(result.success),
        "success_public": bool(result.success_public),
        "outcome": outcome(result),
        "failure_reason": result.failure_reason,
        "max_slip": float(result.max_slip),
        "armed": bool(report["armed"]),
        "reported": all(report["reported"].values()) if specs else None,
        "reported_kinds": report["reported_kinds"],
        "faults": result.faults,
        "nonfinite_commands": int(report["nonfinite_commands"]),
        "wall_s": time.perf_counter() - t0,
    }


def _run_all(jobs: list[FaultJob], workers: int, progress: bool, on_done=None) -> None:
    """Run `jobs`; on_done(i, row) for each as it finishes (in finishing order)."""
    if not jobs:
        return
    from tacdexgrasp.evaluation.bench import ignore_sigint

    t0 = time.perf_counter()
    workers = max(1, min(int(workers), len(jobs)))

    def show(done: int) -> None:
        if progress:
            elapsed = time.perf_counter() - t0
            sys.stderr.write(f"\r{done}/{len(jobs)} fault episodes  {elapsed:5.0f} s")
            sys.stderr.flush()

    try:
        if workers == 1:
            for i, job in enumerate(jobs):
                on_done(i, run_fault_job(job))
                show(i + 1)
        else:
            with mp.get_context("spawn").Pool(workers, initializer=ignore_sigint) as pool:
                items = list(enumerate(jobs))
                for done, (i, row) in enumerate(pool.imap_unordered(_indexed, items), 1):
                    on_done(i, row)
                    show(done)
    finally:
        if progress:
            sys.stderr.write("\n")


def job_key(job: FaultJob) -> tuple:
    """What identifies a fault-bench episode (its row holds the same, `row_key`)."""
    return (job.fault, job.object, job.seed, job.rig, job.method, job.scenario, job.onset)


def row_key(row: dict) -> tuple:
    return (row.get("fault"), row.get("source", row.get("object")), row.get("seed"),
            row.get("rig"), row.get("method"), row.get("scenario", "transport"),
            row.get("onset"))


def _indexed(item):
    i, job = item
    return i, run_fault_job(job)


def table(rows: list[dict], faults: list[str]) -> list[list[str]]:
    """Per fault: episodes, success (ours / public), held, set down, dropped, failed (not
    dropped: not grasped, slipped too far, ...; held + set down + dropped + failed = the
    episodes), reported, what was reported (kind x episodes), non-finite commands that
    reached the servos."""
    head = ["Fault", "Episodes", "Success", "Public", "Held", "Set down", "Dropped",
            "Failed (not dropped)", "Reported", "What the controller reported",
            "Non-finite commands"]
    out = [head]
    for fault in faults:
        sel = [r for r in rows if r["fault"] == fault]
        if not sel:
            continue
        n = len(sel)
        outcomes = Counter(r["outcome"] for r in sel)
        kinds = Counter(k for r in sel for k in r["reported_kinds"])
        said = ", ".join(f"{k} {c}/{n}" for k, c in sorted(kinds.items())) or "nothing"
        reported = "-" if fault == BASELINE else f"{sum(bool(r['reported']) for r in sel)}/{n}"
        out.append([
            fault, str(n),
            f"{sum(r['success'] for r in sel)}/{n}",
            f"{sum(r['success_public'] for r in sel)}/{n}",
            f"{outcomes['held']}/{n}", f"{outcomes['set down']}/{n}", f"{outcomes['dropped']}/{n}",
            f"{outcomes['failed']}/{n}", reported, said,
            str(sum(r["nonfinite_commands"] for r in sel)),
        ])
    return out


PARTIAL_FILE = "fault_episodes.partial.jsonl"
"""Rows appended as episodes finish; kept when the bench is interrupted, read on a rerun."""

ROWS_FILE = "fault_episodes.jsonl"


def _write_table(out: Path, rows: list[dict], labels, total: int, names, rig, method,
                 scenario, seeds, onset, wall: float, resumed: int) -> str:
    """Write faults.md and faults.csv for `rows` (of `total` episodes); the markdown."""
    from tacdexgrasp.evaluation.tables import markdown

    rows_table = table(rows, labels)
    cut = "" if len(rows) == total else (
        f"**Interrupted: {len(rows)} of {total} episodes ran; the table holds those. Run the "
        "same bench with the same --out to finish.**\n\n"
    )
    again = f" ({resumed} read from an earlier run)" if resumed else ""
    text = (
        f"# Fault bench on the {rig} rig\n\n{cut}Method: {method}; scenario: {scenario}; "
        f"objects: {', '.join(names)}; seeds: {seeds}; faults from "
        f"{'their default onset' if onset is None else f'{onset:g} s'} after the transport "
        f"starts; {len(rows)} episodes{again} in {wall:.0f} s.\n\n{markdown(rows_table)}\n\n"
        "Success: ours (1 cm, 10 deg); Public: the public protocol's (5 cm, 15 deg). Held: "
        "carried to the end under the public thresholds; Set down: lowered to the table and "
        "released after losing its sensing; Failed (not dropped): neither held, set down nor "
        "dropped (not grasped, or slid or turned too far in the hand); the four add up to "
        "the episodes. Reported: the injected fault is in the "
        "episode's faults; Non-finite commands: joint commands with NaN or Inf that reached "
        "the hand (must be 0).\n"
    )
    (out / "faults.md").write_text(text)
    with (out / "faults.csv").open("w", newline="") as fh:
        csv.writer(fh).writerows(rows_table)
    return text


def run_fault_bench(out, faults=None, objects=RIGID_OBJECTS, seeds: int = 1, workers: int = 2,
                    rig: str = "realistic", method: str | None = None,
                    scenario: str = "transport", onset: float | None = None,
                    progress: bool = True, fresh: bool = False) -> dict:
    """Run the fault bench (see module doc); print and write its table; return a summary.
    faults: labels (None: every fault, pad faults on every finger); objects: names; seeds:
    per object and fault; onset: [s] after the transport starts (None: each fault's own).
    Rows stream to fault_episodes.partial.jsonl; the episodes already in the folder (that
    file, or fault_episodes.jsonl) are not run again unless `fresh`; an interruption writes
    the table of what ran and leaves the partial file for the rerun."""
    from tacdexgrasp.control.registry import DEFAULT_METHOD, METHODS
    from tacdexgrasp.evaluation.rows import append_row, read_rows, write_rows
    from tacdexgrasp.runtime.validation import resolve_objects

    method = method or DEFAULT_METHOD
    if method not in METHODS:
        raise ValueError(f"methods: unknown name {method!r}; valid: {', '.join(METHODS)}")
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ValueError(f"seeds: must be an integer >= 1, got {seeds!r}")
    labels = expand_faults(faults)
    names = resolve_objects(objects)
    jobs = [FaultJob(src, f, s, rig, method, scenario, onset)
            for f in labels for src in names.values() for s in range(seeds)]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    partial, final = out / PARTIAL_FILE, out / ROWS_FILE
    saved = {}
    if not fresh:  # an earlier run's rows (finished, or cut short) count
        saved = {row_key(r): r for f in (final, partial) for r in read_rows(f)}
    rows: list[dict | None] = [saved.get(job_key(j)) for j in jobs]
    resumed = sum(r is not None for r in rows)
    write_rows(partial, [r for r in rows if r is not None])  # drops a line cut by a kill
    if resumed and progress:
        print(f"fault bench: {resumed} of {len(jobs)} episodes are in {out} already; running "
              f"the other {len(jobs) - resumed} (--fresh runs all)", file=sys.stderr)
    todo = [i for i, r in enumerate(rows) if r is None]

    def done(k: int, row: dict) -> None:
        rows[todo[k]] = row
        append_row(partial, row)

    t0 = time.perf_counter()
    try:
        _run_all([jobs[i] for i in todo], workers, progress, done)
    except BaseException:  # Ctrl-C, SIGTERM: the table of what ran; the partial file stays
        _write_table(out, [r for r in rows if r is not None], labels, len(jobs), names, rig,
                     method, scenario, seeds, onset, time.perf_counter() - t0, resumed)
        raise
    wall = time.perf_counter() - t0
    rows_done = [r for r in rows if r is not None]
    text = _write_table(out, rows_done, labels, len(jobs), names, rig, method, scenario,
                        seeds, onset, wall, resumed)
    write_rows(final, rows_done)
    partial.unlink(missing_ok=True)
    rows = rows_done
    print(text)
    return {
        "episodes": len(rows),
        "resumed": resumed,
        "wall_time_s": wall,
        "rig": rig,
        "method": method,
        "objects": list(names),
        "faults": labels,
        "seeds": seeds,
        "nonfinite_commands": sum(r["nonfinite_commands"] for r in rows),
        "table": str(out / "faults.md"),
    }
