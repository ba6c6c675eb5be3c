"""The paper's evaluation, and a tool to rerun any cell of it: methods x objects x scenarios x K
seeds on a chosen rig and controller preset; Tables I and II (markdown, CSV: `tables`)
and plots (`plots`); the rows kept for a resume in `rows`.

Episodes run in parallel worker processes. Seeds vary the object's pose (yaw, a few mm) and
its mass and friction by a few percent (and, on the realistic rig, the rig's imperfections);
the controller parameters are the same for every method and object.

Both readings of the paper's F_max/G are reported (see tacdexgrasp.runtime.metrics):
F_max/G, the peak of the summed contact forces, and F_peak/G, the peak single-finger force,
each over the true weight; and success under ours (1 cm, 10 deg) and the public simulation
protocol's thresholds (5 cm, 15 deg).
"""

from __future__ import annotations

import multiprocessing as mp
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.registry import BENCH_ORDER, DEFAULT_METHOD, METHODS, PAPER_ORDER
from tacdexgrasp.evaluation.plots import plot_results
from tacdexgrasp.evaluation.rows import (
    EPISODES_FILE,
    append_row,
    episode_key,
    params_digest,
    read_rows,
    result_from_row,
    write_rows,
)
from tacdexgrasp.evaluation.tables import (
    EPISODE_CSV_FIELDS,
    METHOD_TITLES,
    TABLE_ONE_CSV_HEAD,
    TABLE_TWO_CSV_HEAD,
    _holdable_counts,
    family_counts,
    markdown,
    table_one,
    table_one_csv,
    table_two,
    table_two_csv,
    write_csv,
)
from tacdexgrasp.objects import PAPER_OBJECTS, get_object
from tacdexgrasp.runtime.metrics import EpisodeResult
from tacdexgrasp.runtime.scenarios import DISTURB_SCENARIOS, SCENARIOS
from tacdexgrasp.runtime.validation import (
    check_choice,
    one_line,
    resolve_objects,
    rig_kinds,
    split_names,
)

PAPER_SCENARIOS: tuple[str, ...] = ("transport",)
"""The scenario of the paper's Tables I and II."""

DEFAULT_RIG = "realistic"

FORCE_PLOT_OBJECTS = ("apple", "soft_toy", "bottle", "shampoo")
"""Objects whose TacDexGrasp force traces are plotted (like the paper's real-world figure)."""

_COST = {"deformable": 2.0, "elongated": 1.5}
"""Rough relative wall time of an episode by category (flex bodies cost most), for ordering."""


@dataclass(frozen=True)
class Selection:
    """What a bench runs: objects {name: built-in key or file}, methods, scenarios, seeds (K),
    rig kind, controller parameters (None = defaults) and the preset's label; servo: the rig's
    servo configuration when a goal current was given (None: the rig kind's own), with
    goal_current_ma [mA]."""

    objects: dict[str, str]
    methods: tuple[str, ...]
    scenarios: tuple[str, ...]
    seeds: int
    rig: str
    params: ControllerParams | None
    params_label: str
    servo: object = None
    goal_current_ma: float | None = None

    @property
    def is_paper(self) -> bool:
        """The paper's full table: its 12 objects, its five methods (and perhaps ours) and the
        transport scenario."""
        return (
            set(self.objects) == set(PAPER_OBJECTS)
            and set(PAPER_ORDER) <= set(self.methods)
            and self.scenarios == PAPER_SCENARIOS
        )


def select(
    objects: Iterable[str] | str = PAPER_OBJECTS,
    methods: Iterable[str] | str = BENCH_ORDER,
    scenarios: Iterable[str] | str = PAPER_SCENARIOS,
    seeds: int = 5,
    rig: str = DEFAULT_RIG,
    params: ControllerParams | str | Path | None = None,
    goal_current_ma: float | None = None,
) -> Selection:
    """Check a bench's choices; bad ones raise ValueError (FileNotFoundError for a missing
    preset) naming the field and the valid values. params: a ControllerParams, a preset file
    (.json or .toml, see ControllerParams.load) or None for the defaults. goal_current_ma: the
    servos' goal current [mA] for every method (`rigs.servo_at_current`; None: the rig's own)."""
    objs = resolve_objects(objects)
    meths = tuple(check_choice("methods", m, METHODS) for m in split_names("methods", methods))
    names = []
    for name in split_names("scenarios", scenarios):  # "disturb": the six directions
        names.extend(DISTURB_SCENARIOS if name == "disturb" else [name])
    scens = tuple(check_choice("scenarios", s, (*SCENARIOS, "disturb")) for s in names)
    check_choice("rig", rig, rig_kinds())
    if isinstance(seeds, bool) or not isinstance(seeds, (int, np.integer)) or seeds < 1:
        raise ValueError(f"seeds: must be an integer >= 1, got {seeds!r}")
    if params is None:
        label = "default"
    elif isinstance(params, ControllerParams):
        label = "custom"
    else:
        label = str(params)
        try:
            params = ControllerParams.load(params)
        except FileNotFoundError as exc:
            raise FileNotFoundError(f"params: {one_line(exc)}") from None
        except ValueError as exc:
            raise ValueError(f"params: {one_line(exc)}") from None
    from tacdexgrasp.runtime.rigs import servo_at_current

    servo = servo_at_current(rig, goal_current_ma)
    return Selection(objs, meths, scens, int(seeds), rig, params, label, servo, goal_current_ma)


@dataclass(frozen=True)
class Job:
    """One episode of the bench: object (built-in key or file), method, seed, scenario; it
    records to Rerun in `record_dir` when given; rig kind; params None = the defaults; servo:
    the rig's servo configuration (None: the rig kind's own)."""

    object: str
    method: str
    seed: int
    scenario: str = "transport"
    record_dir: str | None = None
    rig: str = DEFAULT_RIG
    params: ControllerParams | None = None
    servo: object = None


def run_job(job: Job) -> EpisodeResult:
    """Run one episode (in a worker process)."""
    from tacdexgrasp.episode import Episode
    from tacdexgrasp.evaluation.shared_approach import episode_config

    config = episode_config(job)
    if job.record_dir is None:
        return Episode(config).run()
    from tacdexgrasp.recording.recorder import Recorder

    recorder = Recorder.for_episode(config, directory=job.record_dir)
    result = Episode(config).run(on_tick=recorder)
    recorder.finish(result)
    return result


def run_group(jobs: list[Job]) -> list[EpisodeResult]:
    """Run jobs that share their start (`shared_approach.group_jobs`) in one worker: the
    approach once, then each method and scenario from it (`shared_approach`)."""
    from tacdexgrasp.evaluation.shared_approach import run_group as run_shared

    return run_shared(jobs, run_job)


def _progress(done: int, total: int, t0: float, stream=sys.stderr) -> None:
    width = 30
    filled = int(width * done / total)
    elapsed = time.perf_counter() - t0
    eta = elapsed / done * (total - done) if done else 0.0
    bar = "#" * filled + "-" * (width - filled)
    stream.write(f"\r[{bar}] {done}/{total} episodes  {elapsed:5.0f} s elapsed, ~{eta:4.0f} s left")
    stream.flush()
    if done == total:
        stream.write("\n")


def run_jobs(jobs: list[Job], workers: int, progress: bool = True,
             cost: Sequence[float] | None = None, on_done=None) -> list[EpisodeResult]:
    """Run jobs in up to `workers` processes (1, or a single job: in this process), keeping
    the job order in the results. Jobs that differ only in method and scenario run as one
    group in one worker (`run_group`: their approach once), a group split in two where there
    are fewer groups than workers. cost: relative run times; costly groups start first so
    that the last worker does not finish long after the others. on_done(i, result) is
    called for each job as its group finishes (the bench streams its rows with it)."""
    from tacdexgrasp.evaluation.shared_approach import group_jobs, split_groups

    t0 = time.perf_counter()
    results: list[EpisodeResult | None] = [None] * len(jobs)
    if not jobs:
        return []
    workers = max(1, min(int(workers), len(jobs)))
    groups = split_groups(group_jobs(jobs), workers)
    done = 0

    def finished(group, res) -> None:
        nonlocal done
        for i, r in zip(group, res, strict=True):
            results[i] = r
            if on_done is not None:
                on_done(i, r)
        done += len(group)
        if progress:
            _progress(done, len(jobs), t0)

    try:
        if workers == 1:
            for group in groups:
                finished(group, run_group([jobs[i] for i in group]))
            return results  # type: ignore[return-value]
        if cost is not None:
            groups.sort(key=lambda g: -sum(cost[i] for i in g))
        with mp.get_context("spawn").Pool(workers, initializer=ignore_sigint) as pool:
            items = [(group, [jobs[i] for i in group]) for group in groups]
            for group, res in pool.imap_unordered(_indexed, items):
                finished(group, res)
    except BaseException:
        if progress and 0 < done < len(jobs):
            sys.stderr.write("\n")  # the error or "interrupted" line starts on its own line
        raise
    return results  # type: ignore[return-value]


def ignore_sigint() -> None:
    """Worker processes leave Ctrl-C to the main process (it stops the pool), so that a
    Ctrl-C in a terminal prints no traceback per worker."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _indexed(item):
    group, jobs = item
    return group, run_group(jobs)


def run_bench(
    out: Path,
    seeds: int = 5,
    workers: int = 2,
    methods: Iterable[str] | str = BENCH_ORDER,
    objects: Iterable[str] | str = PAPER_OBJECTS,
    progress: bool = True,
    record_dir=None,
    scenarios: Iterable[str] | str = PAPER_SCENARIOS,
    rig: str = DEFAULT_RIG,
    params: ControllerParams | str | Path | None = None,
    extras: bool | None = None,
    goal_current_ma: float | None = None,
    fresh: bool = False,
) -> dict:
    """Run the evaluation, print and write the tables, save the plots; return a summary.

    objects: names or object files; methods, scenarios: names (lists or comma-separated);
    seeds: K per cell; rig: a rig kind; params: a preset file or ControllerParams (None =
    defaults); goal_current_ma: the servos' goal current [mA] (None: the rig's own). extras:
    also run the mass-step (cup) and shaking (bottle) episodes for the
    robustness plots; None runs them only for the paper's full table. Bad choices raise
    ValueError before any episode runs. Writes tables.md, table1.csv, table2.csv,
    episodes.csv, episodes.jsonl and the plots to `out`.

    Rows stream to out/episodes.jsonl as episodes finish; the episodes already there (the
    same scenario, seed, object, method, rig, parameters and goal current) are not run again
    unless `fresh`. An interruption (Ctrl-C, SIGTERM) writes the tables of what ran, then
    raises. Plots need the traces: only episodes run now are plotted.
    """
    sel = select(objects, methods, scenarios, seeds, rig, params, goal_current_ma)
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers: must be an integer >= 1, got {workers!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rec = str(record_dir) if record_dir is not None else None
    jobs = [
        Job(src, m, s, sc, rec, sel.rig, sel.params, sel.servo)
        for sc in sel.scenarios
        for m in sel.methods
        for src in sel.objects.values()
        for s in range(sel.seeds)
    ]
    categories = {src: get_object(src).category for src in sel.objects.values()}
    if extras is None:
        extras = sel.is_paper
    extra = []
    if extras:
        extra = [
            Job("cup", sel.methods[0], 0, "mass_steps", rec, sel.rig, sel.params, sel.servo),
            Job("bottle", sel.methods[0], 0, "shake", rec, sel.rig, sel.params, sel.servo),
        ]
    everything = jobs + extra
    names_of = {src: name for name, src in sel.objects.items()} | {"cup": "cup", "bottle": "bottle"}
    digest = params_digest(sel.params)

    def key(job: Job) -> tuple:
        return (job.scenario, job.seed, names_of[job.object], job.method, sel.rig, digest,
                sel.goal_current_ma)

    path = out / EPISODES_FILE
    saved = {} if fresh else {episode_key(r): r for r in read_rows(path)}
    results: list[EpisodeResult | None] = [None] * len(everything)
    rows: list[dict | None] = [None] * len(everything)
    for i, job in enumerate(everything):
        if key(job) in saved:
            rows[i] = saved[key(job)]
            results[i] = result_from_row(rows[i])
    resumed = sum(r is not None for r in results)
    write_rows(path, [r for r in rows if r is not None])  # drops a line cut by a kill
    if resumed and progress:
        print(f"bench: {resumed} of {len(everything)} episodes are in {path} already; running "
              f"the other {len(everything) - resumed} (--fresh runs all)", file=sys.stderr)
    todo = [i for i, r in enumerate(results) if r is None]

    def done(k: int, result: EpisodeResult) -> None:
        i = todo[k]
        job = everything[i]
        results[i] = result
        rows[i] = {"scenario": job.scenario, "seed": job.seed, **result.summary(),
                   "params_key": digest, "goal_current_ma": sel.goal_current_ma}
        append_row(path, rows[i])

    cost = [_COST.get(categories.get(everything[i].object, ""), 1.0) if i < len(jobs)
            else _COST["deformable"] for i in todo]
    t0 = time.perf_counter()
    try:
        run_jobs([everything[i] for i in todo], workers, progress, cost, on_done=done)
    except BaseException:  # Ctrl-C, SIGTERM, a worker's error: the tables of what ran
        if any(r is not None for r in results):
            _write_outputs(out, sel, everything, len(jobs), results, rows,
                           time.perf_counter() - t0, resumed, workers, interrupted=True)
        raise
    wall = time.perf_counter() - t0
    write_rows(path, rows)  # type: ignore[arg-type]  # in table order
    return _write_outputs(out, sel, everything, len(jobs), results, rows, wall, resumed,
                          max(1, min(workers, len(todo) or 1)))


def _write_outputs(out: Path, sel: Selection, everything: list[Job], n_main: int,
                   results: list, rows: list, wall: float, resumed: int, workers: int,
                   interrupted: bool = False) -> dict:
    """Tables, CSVs and plots of the episodes that have a result; print the tables; the
    summary. interrupted: some episodes did not run (the header says how many)."""
    have = [i for i, r in enumerate(results) if r is not None]
    jobs = [everything[i] for i in have if i < n_main]
    main = [results[i] for i in have if i < n_main]
    extra_runs = {everything[i].scenario: results[i] for i in have if i >= n_main}
    mass_run, shake_run = extra_runs.get("mass_steps"), extra_runs.get("shake")
    ran = [results[i] for i in have]
    names = list(sel.objects)
    tables = [_header(sel, ran, wall)]
    if interrupted:
        tables.append(f"**Interrupted: {len(ran)} of {len(everything)} episodes ran; the "
                      "tables hold those. Run the same bench with the same --out to finish.**")
    if resumed:
        tables.append(f"{resumed} episodes were read from {EPISODES_FILE} (an earlier run).")
    t1_csv, t2_csv = [TABLE_ONE_CSV_HEAD], [TABLE_TWO_CSV_HEAD]
    # Table II for every method: the improved (default) one and the paper's first
    first = [m for m in (DEFAULT_METHOD, "tacdexgrasp") if m in sel.methods]
    table2_methods = first + [m for m in sel.methods if m not in first]
    for sc in sel.scenarios:
        res = [r for r, j in zip(main, jobs, strict=True) if j.scenario == sc]
        tables.append(
            f"## Table I: F_max/G (F_peak/G) [F_max/floor] / success (public success), {sc}, "
            f"{sel.seeds} seeds per object\n\n{markdown(table_one(res, sel.methods))}"
        )
        t1_csv += table_one_csv(res, sel.methods, sc)
        for m in table2_methods:
            tables.append(
                f"## Table II: {METHOD_TITLES.get(m, m)} per object, {sc}\n\n"
                f"{markdown(table_two(res, m, names))}"
            )
            t2_csv += table_two_csv(res, m, sc, names)
    if ran:
        tables.append(_note(ran[0]))
    text = "\n\n".join(tables) + "\n"
    (out / "tables.md").write_text(text)
    write_csv(out / "table1.csv", t1_csv)
    write_csv(out / "table2.csv", t2_csv)
    episode_rows = [list(EPISODE_CSV_FIELDS)]
    for i in have:
        row = {**results[i].summary(), "scenario": everything[i].scenario,
               "seed": everything[i].seed}
        episode_rows.append([row.get(k, "") for k in EPISODE_CSV_FIELDS])
    write_csv(out / "episodes.csv", episode_rows)
    force_runs = {}
    transport = [r for r, j in zip(main, jobs, strict=True) if j.scenario == "transport"]
    for name in FORCE_PLOT_OBJECTS:
        picked = [r for r in transport if r.method == "tacdexgrasp" and r.object == name
                  and r.traces]
        if picked:
            force_runs[name] = picked[0]
    if mass_run is not None and not mass_run.traces:
        mass_run = None
    if shake_run is not None and not shake_run.traces:
        shake_run = None
    plots = plot_results(out, force_runs, mass_run, shake_run) if force_runs else []
    print(text)
    failures: dict[str, int] = {}
    for r, j in zip(main, jobs, strict=True):
        if not r.success:
            key = r.failure_reason.split(" at ")[0].split(" (")[0]
            cell = r.method if len(sel.scenarios) == 1 else f"{j.scenario}/{r.method}"
            key = f"{cell}: {key}"
            failures[key] = failures.get(key, 0) + 1
    return {
        "episodes": len(ran),
        "resumed": resumed,
        "wall_time_s": wall,
        "workers": workers,
        "rig": sel.rig,
        "params": sel.params_label,
        "goal_current_ma": sel.goal_current_ma,
        "objects": names,
        "methods": list(sel.methods),
        "scenarios": list(sel.scenarios),
        "seeds": sel.seeds,
        "tables": str(out / "tables.md"),
        "plots": [str(p) for p in plots],
        "failure_counts": failures,
        "holdable": dict(zip(("capacity_known", "holdable", "successes_holdable"),
                             _holdable_counts(main), strict=True)),
        "grasp_families": family_counts(main),
    }


def _header(sel: Selection, results: list[EpisodeResult], wall: float) -> str:
    objects = "the paper's 12" if set(sel.objects) == set(PAPER_OBJECTS) else ", ".join(sel.objects)
    reported = sorted({r.rig for r in results if r.rig})
    mismatch = ""
    if reported and reported != [sel.rig]:
        mismatch = f" (but the episodes report rig {', '.join(reported)})"
    current = "" if sel.goal_current_ma is None else f", goal current {sel.goal_current_ma:g} mA"
    return (
        f"# Bench on the {sel.rig} rig{mismatch}\n\n"
        f"Rig: {sel.rig}{current}; controller params: {sel.params_label}; "
        f"scenarios: {', '.join(sel.scenarios)}; seeds: {sel.seeds}; objects: {objects}; "
        f"methods: {', '.join(METHOD_TITLES.get(m, m) for m in sel.methods)}; "
        f"{len(results)} episodes in {wall:.0f} s."
    )


def _note(r: EpisodeResult) -> str:
    c, p = r.criteria, r.criteria_public
    return (
        "F_max/G: peak over time of the summed contact-force magnitudes between hand (fingers "
        "and palm) and object (simulator truth), over the true weight. F_peak/G: peak over time "
        "of the largest single finger's force (all contacts of that finger), over the true "
        "weight. F_max/floor: F_max over the least summed force with which the planned contacts "
        "could hold the object at its true friction (1 = no controller could use less). Success: "
        "lifted and transported for the scenario, never dropped, moving "
        f"< {c['max_slip'] * 100:.0f} cm and turning < {c['max_rotation_deg']:.0f} deg in the "
        f"hand; public: the same with < {p['max_slip'] * 100:.0f} cm and "
        f"< {p['max_rotation_deg']:.0f} deg (the public simulation protocol's thresholds)."
    )
