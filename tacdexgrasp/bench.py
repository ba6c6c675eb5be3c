"""The paper's evaluation, and a tool to rerun any cell of it: methods x objects x scenarios x K
seeds on a chosen rig and controller preset; Tables I and II (markdown, CSV) and plots.

Episodes run in parallel worker processes. Seeds vary the object's pose (yaw, a few mm) and
its mass and friction by a few percent (and, on the realistic rig, the rig's imperfections);
the controller parameters are the same for every method and object.

Both readings of the paper's F_max/G are reported (see tacdexgrasp.metrics):
F_max/G, the peak of the summed contact forces, and F_peak/G, the peak single-finger force,
each over the true weight; and success under ours (1 cm, 10 deg) and the public simulation
protocol's thresholds (5 cm, 15 deg).
"""

from __future__ import annotations

import csv
import json
import multiprocessing as mp
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.registry import BENCH_ORDER, DEFAULT_METHOD, METHODS, PAPER_ORDER
from tacdexgrasp.metrics import EpisodeResult
from tacdexgrasp.scenarios import DISTURB_SCENARIOS, SCENARIOS
from tacdexgrasp.sim.objects import BUILTIN_OBJECTS, CATEGORIES, PAPER_OBJECTS, get_object

METHOD_TITLES = {
    "robust": "TacDexGrasp-R (improved)",
    "cop": "COP",
    "bodex": "BODex",
    "no-pid": "w/o PID",
    "no-socp": "w/o SOCP",
    "tacdexgrasp": "TacDexGrasp",
}

PAPER_SCENARIOS: tuple[str, ...] = ("transport",)
"""The scenario of the paper's Tables I and II."""

DEFAULT_RIG = "realistic"

FORCE_PLOT_OBJECTS = ("apple", "soft_toy", "bottle", "shampoo")
"""Objects whose TacDexGrasp force traces are plotted (like the paper's real-world figure)."""

_COST = {"deformable": 2.0, "elongated": 1.5}
"""Rough relative wall time of an episode by category (flex bodies cost most), for ordering."""


def rig_kinds() -> tuple[str, ...]:
    """The valid rig kinds (tacdexgrasp.rigs.SIM_RIG_KINDS)."""
    from tacdexgrasp.rigs import SIM_RIG_KINDS

    return tuple(SIM_RIG_KINDS)


def check_choice(field: str, value: str, valid: Iterable[str]) -> str:
    """`value` if it is one of `valid`, else ValueError naming the field and the valid values."""
    valid = tuple(valid)
    if value not in valid:
        raise ValueError(f"{field}: unknown name {value!r}; valid: {', '.join(valid)}")
    return value


def _names(field: str, values: Iterable[str] | str) -> list[str]:
    """Names from a list and/or comma-separated strings, in order, without repeats."""
    if isinstance(values, str):
        values = [values]
    out: list[str] = []
    for value in values:
        for name in str(value).split(","):
            name = name.strip()
            if name and name not in out:
                out.append(name)
    if not out:
        raise ValueError(f"{field}: give at least one name")
    return out


def _one_line(exc: Exception) -> str:
    return " ".join(str(exc).split())


def resolve_objects(objects: Iterable[str] | str) -> dict[str, str]:
    """Object names or files -> {object name: what a Job loads (built-in key or file path)}.

    Raises ValueError naming `objects` and the valid names for an unknown one.
    """
    out: dict[str, str] = {}
    for item in _names("objects", objects):
        try:
            spec = get_object(item)
        except (ValueError, FileNotFoundError) as exc:
            raise ValueError(f"objects: {_one_line(exc)}") from None
        if spec is BUILTIN_OBJECTS.get(spec.name):
            source = spec.name
        else:
            source = str(Path(item).expanduser().resolve())
        if spec.name in out and out[spec.name] != source:
            raise ValueError(f"objects: two objects are named {spec.name!r} ({item!r})")
        out[spec.name] = source
    return out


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
    servos' goal current [mA] for every method (`rigs.with_goal_current`; None: the rig's own)."""
    objs = resolve_objects(objects)
    meths = tuple(check_choice("methods", m, METHODS) for m in _names("methods", methods))
    names = []
    for name in _names("scenarios", scenarios):  # "disturb": the six directions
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
            raise FileNotFoundError(f"params: {_one_line(exc)}") from None
        except ValueError as exc:
            raise ValueError(f"params: {_one_line(exc)}") from None
    from tacdexgrasp.rigs import with_goal_current

    servo, params = with_goal_current(rig, goal_current_ma, params)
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
    from tacdexgrasp.shared_approach import episode_config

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
    from tacdexgrasp.shared_approach import run_group as run_shared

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
             cost: Sequence[float] | None = None) -> list[EpisodeResult]:
    """Run jobs in up to `workers` processes (1, or a single job: in this process), keeping
    the job order in the results. Jobs that differ only in method and scenario run as one
    group in one worker (`run_group`: their approach once), a group split in two where there
    are fewer groups than workers. cost: relative run times; costly groups start first so
    that the last worker does not finish long after the others."""
    from tacdexgrasp.shared_approach import group_jobs, split_groups

    t0 = time.perf_counter()
    results: list[EpisodeResult | None] = [None] * len(jobs)
    workers = max(1, min(int(workers), len(jobs)))
    groups = split_groups(group_jobs(jobs), workers)
    done = 0
    if workers == 1:
        for group in groups:
            for i, res in zip(group, run_group([jobs[i] for i in group]), strict=True):
                results[i] = res
            done += len(group)
            if progress:
                _progress(done, len(jobs), t0)
        return results  # type: ignore[return-value]
    if cost is not None:
        groups.sort(key=lambda g: -sum(cost[i] for i in g))
    with mp.get_context("spawn").Pool(workers) as pool:
        items = [(group, [jobs[i] for i in group]) for group in groups]
        for group, res in pool.imap_unordered(_indexed, items):
            for i, r in zip(group, res, strict=True):
                results[i] = r
            done += len(group)
            if progress:
                _progress(done, len(jobs), t0)
    return results  # type: ignore[return-value]


def _indexed(item):
    group, jobs = item
    return group, run_group(jobs)


def _display_name(name: str) -> str:
    spec = BUILTIN_OBJECTS.get(name)
    return spec.display_name if spec is not None else name


def _stats(results: list[EpisodeResult]) -> dict[str, float]:
    """Means of both F/G readings and both success rates (NaN without results)."""
    if not results:
        nan = float("nan")
        return {"n": 0, "f_max": nan, "f_peak": nan, "success": nan, "success_public": nan}
    return {
        "n": len(results),
        "f_max": float(np.mean([r.f_max_over_g for r in results])),
        "f_peak": float(np.mean([r.f_peak_contact_over_g for r in results])),
        "success": float(np.mean([r.success for r in results])),
        "success_public": float(np.mean([r.success_public for r in results])),
    }


def _categories(results: list[EpisodeResult]) -> list[str]:
    present = {r.category for r in results}
    return [c for c in CATEGORIES if c in present] + sorted(present - set(CATEGORIES))


def table_one(results: list[EpisodeResult], methods) -> list[list[str]]:
    """Rows: categories present and total; columns: methods; cells
    'F_max/G (F_peak/G) / success % (public success %)'."""
    rows = [["Object"] + [METHOD_TITLES.get(m, m) for m in methods]]
    for cat in (*_categories(results), "total"):
        row = [cat.capitalize()]
        for m in methods:
            sel = [r for r in results if r.method == m and (cat == "total" or r.category == cat)]
            st = _stats(sel)
            row.append(
                f"{st['f_max']:.2f} ({st['f_peak']:.2f}) / "
                f"{st['success'] * 100:.0f}% ({st['success_public'] * 100:.0f}%)"
            )
        rows.append(row)
    return rows


def table_one_csv(results: list[EpisodeResult], methods, scenario: str) -> list[list]:
    """Table I as numbers: one row per category (and total) and method."""
    rows: list[list] = []
    for cat in (*_categories(results), "total"):
        for m in methods:
            sel = [r for r in results if r.method == m and (cat == "total" or r.category == cat)]
            st = _stats(sel)
            rows.append([scenario, cat, m, st["n"], f"{st['f_max']:.4f}", f"{st['f_peak']:.4f}",
                         f"{st['success']:.4f}", f"{st['success_public']:.4f}"])
    return rows


TABLE_ONE_CSV_HEAD = ["scenario", "category", "method", "episodes", "f_max_over_g",
                      "f_peak_contact_over_g", "success_rate", "success_public_rate"]


def _objects_in(results: list[EpisodeResult], objects: Sequence[str] | None) -> list[str]:
    present = list(dict.fromkeys(r.object for r in results))
    order = list(objects) if objects is not None else list(PAPER_OBJECTS)
    return [o for o in order if o in present] + [o for o in present if o not in order]


def table_two(results: list[EpisodeResult], method: str = "tacdexgrasp",
              objects: Sequence[str] | None = None) -> list[list[str]]:
    """Per object for one method: G~/G, mu~/mu, F_max/G, F_peak/G (means), successes under
    ours and the public thresholds, and the smallest grip capacity of the object's planned
    grasps over its weight (`EpisodeResult.grip_capacity_over_g`: below 1 no controller holds
    it with that grasp). objects: the row order (default the paper's)."""
    rows = [["Category", "Object", "G~/G", "mu~/mu", "F_max/G", "F_peak/G", "Success (#/K)",
             "Public (#/K)", "Capacity/G (min)"]]
    for name in _objects_in([r for r in results if r.method == method], objects):
        sel = [r for r in results if r.method == method and r.object == name]
        rows.append([
            sel[0].category,
            _display_name(name),
            f"{np.nanmean([r.g_est_over_g for r in sel]):.2f}",
            f"{np.nanmean([r.mu_est_over_mu for r in sel]):.2f}",
            f"{np.mean([r.f_max_over_g for r in sel]):.2f}",
            f"{np.mean([r.f_peak_contact_over_g for r in sel]):.2f}",
            f"{sum(r.success for r in sel)}/{len(sel)}",
            f"{sum(r.success_public for r in sel)}/{len(sel)}",
            _least([r.grip_capacity_over_g for r in sel], "{:.2f}"),
        ])
    return rows


def _least(values, fmt: str, none: str = "-") -> str:
    """The smallest finite value, formatted; `none` when there is none."""
    finite = [v for v in values if np.isfinite(v)]
    return fmt.format(min(finite)) if finite else none


TABLE_TWO_CSV_HEAD = ["scenario", "method", "category", "object", "g_est_over_g",
                      "mu_est_over_mu", "f_max_over_g", "f_peak_contact_over_g", "successes",
                      "successes_public", "episodes", "grip_capacity_over_g_min"]


def table_two_csv(results: list[EpisodeResult], method: str, scenario: str,
                  objects: Sequence[str] | None = None) -> list[list]:
    """Table II as numbers: one row per object for `method`."""
    rows: list[list] = []
    for name in _objects_in([r for r in results if r.method == method], objects):
        sel = [r for r in results if r.method == method and r.object == name]
        rows.append([
            scenario, method, sel[0].category, name,
            f"{np.nanmean([r.g_est_over_g for r in sel]):.4f}",
            f"{np.nanmean([r.mu_est_over_mu for r in sel]):.4f}",
            f"{np.mean([r.f_max_over_g for r in sel]):.4f}",
            f"{np.mean([r.f_peak_contact_over_g for r in sel]):.4f}",
            sum(r.success for r in sel), sum(r.success_public for r in sel), len(sel),
            _least([r.grip_capacity_over_g for r in sel], "{:.4f}", none=""),
        ])
    return rows


EPISODE_CSV_FIELDS = ("scenario", "seed", "object", "category", "method", "rig", "success",
                      "success_public", "f_max_over_g", "f_peak_contact_over_g", "g_est_over_g",
                      "mu_est_over_mu", "max_slip", "max_rotation_deg", "lifted", "mass",
                      "friction", "failure_reason", "failure_reason_public",
                      "grip_capacity_over_g")
"""Columns of episodes.csv: one row per episode (max_slip [m], max_rotation_deg [deg],
mass [kg])."""


def markdown(rows: list[list[str]]) -> str:
    """A markdown table; the first row is the header."""
    head, *body = rows
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return "\n".join(lines)


def write_csv(path: Path, rows: list[list]) -> None:
    """Write rows (the first one the header) to a CSV file."""
    with path.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)


def force_tracking_title(name: str, res: EpisodeResult) -> str:
    """A force-tracking panel's title: the object, the method that ran it, the outcome."""
    return f"{_display_name(name)} with {res.method} ({'ok' if res.success else 'fail'})"


def plot_results(
    out: Path, force_runs: dict[str, EpisodeResult], mass_run, shake_run
) -> list[Path]:
    """Force tracking, mass adaptation and shaking plots as PNG files."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, axes = plt.subplots(1, len(force_runs), figsize=(4 * len(force_runs), 3.2), squeeze=False)
    for ax, (name, res) in zip(axes[0], force_runs.items(), strict=True):
        tr = res.traces
        t = tr["time"] - tr["time"][0]
        for k, finger in enumerate(tr["fingers"]):
            line = ax.plot(t, tr["target_normal"][:, k], "--", lw=1, label=f"{finger} target")
            color = line[0].get_color()
            ax.plot(t, tr["measured_normal"][:, k], "-", lw=1, color=color,
                    label=f"{finger} measured")
        ax.set_title(force_tracking_title(name, res), fontsize=9)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("normal force [N]")
    axes[0][0].legend(fontsize=6, ncol=2)
    methods = sorted({res.method for res in force_runs.values()})
    fig.suptitle(
        f"Normal force tracking with {', '.join(methods)}: target (dashed) vs measured",
        fontsize=10,
    )
    fig.tight_layout()
    paths.append(out / "force_tracking.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    robustness = (
        (mass_run, "Mass adaptation (cup, two 30 g steps)", "mass_adaptation.png"),
        (shake_run, "Rapid shaking (bottle)", "shaking.png"),
    )
    for res, title, fname in robustness:
        if res is None:
            continue
        tr = res.traces
        t = tr["time"] - tr["time"][0]
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        a1.plot(t, tr["mass_est"] * 9.81, label="G~ estimate")
        a1.plot(t, tr["mass_true"] * 9.81, "k--", label="true weight")
        a1.set_ylabel("weight [N]")
        a1.legend(fontsize=8)
        a1.set_title(title)
        for k, finger in enumerate(tr["fingers"]):
            a2.plot(t, tr["target_normal"][:, k], lw=1, label=f"{finger} target")
        a2.set_ylabel("target normal force [N]")
        a2.set_xlabel("time [s]")
        ax3 = a2.twinx()
        ax3.plot(t, tr["wrist_z"], color="0.6", lw=0.8)
        ax3.set_ylabel("wrist z [m]", color="0.5")
        a2.legend(fontsize=7, ncol=4)
        fig.tight_layout()
        paths.append(out / fname)
        fig.savefig(paths[-1], dpi=120)
        plt.close(fig)
    return paths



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
) -> dict:
    """Run the evaluation, print and write the tables, save the plots; return a summary.

    objects: names or object files; methods, scenarios: names (lists or comma-separated);
    seeds: K per cell; rig: a rig kind; params: a preset file or ControllerParams (None =
    defaults); goal_current_ma: the servos' goal current [mA] (None: the rig's own). extras:
    also run the mass-step (cup) and shaking (bottle) episodes for the
    robustness plots; None runs them only for the paper's full table. Bad choices raise
    ValueError before any episode runs. Writes tables.md, table1.csv, table2.csv,
    episodes.csv, episodes.jsonl and the plots to `out`.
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
    cost = [_COST.get(categories[j.object], 1.0) for j in jobs]
    if extras is None:
        extras = sel.is_paper
    extra = []
    if extras:
        extra = [
            Job("cup", sel.methods[0], 0, "mass_steps", rec, sel.rig, sel.params, sel.servo),
            Job("bottle", sel.methods[0], 0, "shake", rec, sel.rig, sel.params, sel.servo),
        ]
    t0 = time.perf_counter()
    results = run_jobs(jobs + extra, workers, progress, cost + [_COST["deformable"]] * len(extra))
    wall = time.perf_counter() - t0
    main = results[: len(jobs)]
    mass_run, shake_run = results[len(jobs) :] if extra else (None, None)
    names = list(sel.objects)
    tables = [_header(sel, results, wall)]
    t1_csv, t2_csv = [TABLE_ONE_CSV_HEAD], [TABLE_TWO_CSV_HEAD]
    # Table II for the paper's method and the improved (default) one, where they ran
    table2_methods = [m for m in (DEFAULT_METHOD, "tacdexgrasp") if m in sel.methods]
    table2_methods = table2_methods or list(sel.methods)
    for sc in sel.scenarios:
        res = [r for r, j in zip(main, jobs, strict=True) if j.scenario == sc]
        tables.append(
            f"## Table I: F_max/G (F_peak/G) / success (public success), {sc}, "
            f"{sel.seeds} seeds per object\n\n{markdown(table_one(res, sel.methods))}"
        )
        t1_csv += table_one_csv(res, sel.methods, sc)
        for m in table2_methods:
            tables.append(
                f"## Table II: {METHOD_TITLES.get(m, m)} per object, {sc}\n\n"
                f"{markdown(table_two(res, m, names))}"
            )
            t2_csv += table_two_csv(res, m, sc, names)
    tables.append(_note(main[0]))
    text = "\n\n".join(tables) + "\n"
    (out / "tables.md").write_text(text)
    write_csv(out / "table1.csv", t1_csv)
    write_csv(out / "table2.csv", t2_csv)
    episode_rows = [list(EPISODE_CSV_FIELDS)]
    for r, j in zip(results, jobs + extra, strict=True):
        row = {**r.summary(), "scenario": j.scenario, "seed": j.seed}
        episode_rows.append([row.get(k, "") for k in EPISODE_CSV_FIELDS])
    write_csv(out / "episodes.csv", episode_rows)
    with (out / "episodes.jsonl").open("w") as fh:
        for r, j in zip(results, jobs + extra, strict=True):
            row = {"scenario": j.scenario, "seed": j.seed, **r.summary()}
            fh.write(json.dumps(row, default=float) + "\n")
    force_runs = {}
    transport = [r for r, j in zip(main, jobs, strict=True) if j.scenario == "transport"]
    for name in FORCE_PLOT_OBJECTS:
        picked = [r for r in transport if r.method == "tacdexgrasp" and r.object == name]
        if picked:
            force_runs[name] = picked[0]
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
        "episodes": len(results),
        "wall_time_s": wall,
        "workers": max(1, min(workers, len(results))),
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
        "weight. Success: lifted and transported for the scenario, never dropped, moving "
        f"< {c['max_slip'] * 100:.0f} cm and turning < {c['max_rotation_deg']:.0f} deg in the "
        f"hand; public: the same with < {p['max_slip'] * 100:.0f} cm and "
        f"< {p['max_rotation_deg']:.0f} deg (the public simulation protocol's thresholds)."
    )
