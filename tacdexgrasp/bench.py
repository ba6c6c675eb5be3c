"""The paper's evaluation: every method x the 12 objects x K seeds, Tables I and II, plots.

Episodes run in parallel worker processes. Seeds vary the object's pose (yaw, a few mm) and
its mass and friction by a few percent; the controller parameters are the same for every
method and object.
"""

from __future__ import annotations

import csv
import json
import multiprocessing as mp
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tacdexgrasp.control.registry import PAPER_ORDER
from tacdexgrasp.episode import Episode, EpisodeConfig
from tacdexgrasp.metrics import EpisodeResult
from tacdexgrasp.sim.objects import BUILTIN_OBJECTS, CATEGORIES, PAPER_OBJECTS

METHOD_TITLES = {
    "cop": "COP", "bodex": "BODex", "no-pid": "w/o PID", "no-socp": "w/o SOCP",
    "tacdexgrasp": "TacDexGrasp",
}  # fmt: skip

FORCE_PLOT_OBJECTS = ("apple", "soft_toy", "bottle", "shampoo")
"""Objects whose TacDexGrasp force traces are plotted (like the paper's real-world figure)."""


@dataclass(frozen=True)
class Job:
    """One episode of the bench; `record_dir` records it to Rerun there."""

    object: str
    method: str
    seed: int
    scenario: str = "transport"
    record_dir: str | None = None


def run_job(job: Job) -> EpisodeResult:
    """Run one episode (in a worker process)."""
    config = EpisodeConfig(
        object=job.object, method=job.method, scenario=job.scenario, seed=job.seed,
        vary_object=job.seed > 0,
    )  # fmt: skip
    if job.record_dir is None:
        return Episode(config).run()
    from tacdexgrasp.recording.recorder import Recorder

    recorder = Recorder.for_episode(config, directory=job.record_dir)
    result = Episode(config).run(on_tick=recorder)
    recorder.finish(result)
    return result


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


def run_jobs(jobs: list[Job], workers: int, progress: bool = True) -> list[EpisodeResult]:
    """Run jobs in `workers` processes (1 = in this process), keeping the job order."""
    t0 = time.perf_counter()
    results: list[EpisodeResult | None] = [None] * len(jobs)
    if workers <= 1:
        for i, job in enumerate(jobs):
            results[i] = run_job(job)
            if progress:
                _progress(i + 1, len(jobs), t0)
    else:
        with mp.get_context("spawn").Pool(workers) as pool:
            for done, (i, res) in enumerate(
                pool.imap_unordered(_indexed, list(enumerate(jobs))), 1
            ):
                results[i] = res
                if progress:
                    _progress(done, len(jobs), t0)
    return results  # type: ignore[return-value]


def _indexed(item):
    i, job = item
    return i, run_job(job)


def _cell(results: list[EpisodeResult]) -> tuple[float, float]:
    f = float(np.mean([r.f_max_over_g for r in results])) if results else float("nan")
    s = float(np.mean([r.success for r in results])) if results else float("nan")
    return f, s


def table_one(results: list[EpisodeResult], methods) -> list[list[str]]:
    """Rows: category and total; columns: methods; cells 'F_max/G / success %'."""
    rows = [["Object"] + [METHOD_TITLES.get(m, m) for m in methods]]
    for cat in (*CATEGORIES, "total"):
        row = [cat.capitalize()]
        for m in methods:
            sel = [r for r in results if r.method == m and (cat == "total" or r.category == cat)]
            f, s = _cell(sel)
            row.append(f"{f:.2f} / {s * 100:.0f}%")
        rows.append(row)
    return rows


def table_two(results: list[EpisodeResult], method: str = "tacdexgrasp") -> list[list[str]]:
    """Per object for one method: G~/G, mu~/mu, F_max/G (means) and successes."""
    rows = [["Category", "Object", "G~/G", "mu~/mu", "F_max/G", "Success (#/K)"]]
    for name in PAPER_OBJECTS:
        sel = [r for r in results if r.method == method and r.object == name]
        if not sel:
            continue
        spec = BUILTIN_OBJECTS[name]
        rows.append([
            spec.category, spec.display_name,
            f"{np.nanmean([r.g_est_over_g for r in sel]):.2f}",
            f"{np.nanmean([r.mu_est_over_mu for r in sel]):.2f}",
            f"{np.mean([r.f_max_over_g for r in sel]):.2f}",
            f"{sum(r.success for r in sel)}/{len(sel)}",
        ])  # fmt: skip
    return rows


def markdown(rows: list[list[str]]) -> str:
    head, *body = rows
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return "\n".join(lines)


def write_csv(path: Path, rows: list[list[str]]) -> None:
    with path.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)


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
            ax.plot(t, tr["measured_normal"][:, k], "-", lw=1, color=line[0].get_color(),
                    label=f"{finger} measured")  # fmt: skip
        ax.set_title(f"{BUILTIN_OBJECTS[name].display_name} ({'ok' if res.success else 'fail'})")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("normal force [N]")
    axes[0][0].legend(fontsize=6, ncol=2)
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


def run_bench(out: Path, seeds: int = 5, workers: int = 2, methods=PAPER_ORDER,
              objects=PAPER_OBJECTS, progress: bool = True, record_dir=None) -> dict:  # fmt: skip
    """Run the evaluation, print and write the tables, save the plots; return a summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rec = str(record_dir) if record_dir is not None else None
    jobs = [Job(o, m, s, record_dir=rec) for m in methods for o in objects for s in range(seeds)]
    extra = [
        Job("cup", "tacdexgrasp", 0, "mass_steps", rec),
        Job("bottle", "tacdexgrasp", 0, "shake", rec),
    ]
    t0 = time.perf_counter()
    results = run_jobs(jobs + extra, workers, progress)
    wall = time.perf_counter() - t0
    main, (mass_run, shake_run) = results[: len(jobs)], results[len(jobs) :]
    t1 = table_one(main, methods)
    t2 = table_two(main)
    note = (
        "F_max/G: peak over time of the summed contact-force magnitudes between hand and "
        "object (simulator truth), over the true weight. Success: lifted and transported "
        f"for the scenario, never dropped, moving < {main[0].criteria['max_slip'] * 100:.0f} cm "
        f"and turning < {main[0].criteria['max_rotation_deg']:.0f} deg in the hand."
    )
    text = (
        f"## Table I: F_max/G / success ({seeds} seeds per object)\n\n{markdown(t1)}\n\n"
        f"## Table II: TacDexGrasp per object\n\n{markdown(t2)}\n\n{note}\n"
    )
    (out / "tables.md").write_text(text)
    write_csv(out / "table1.csv", t1)
    write_csv(out / "table2.csv", t2)
    with (out / "episodes.jsonl").open("w") as fh:
        for r in results:
            fh.write(json.dumps(r.summary(), default=float) + "\n")
    force_runs = {}
    for name in FORCE_PLOT_OBJECTS:
        sel = [r for r in main if r.method == "tacdexgrasp" and r.object == name]
        if sel:
            force_runs[name] = sel[0]
    plots = plot_results(out, force_runs, mass_run, shake_run) if force_runs else []
    print(text)
    failures: dict[str, int] = {}
    for r in main:
        if not r.success:
            key = r.failure_reason.split(" at ")[0].split(" (")[0]
            failures[f"{r.method}: {key}"] = failures.get(f"{r.method}: {key}", 0) + 1
    return {
        "episodes": len(results), "wall_time_s": wall, "workers": workers,
        "tables": str(out / "tables.md"), "plots": [str(p) for p in plots],
        "failure_counts": failures,
    }  # fmt: skip
