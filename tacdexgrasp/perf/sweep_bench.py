"""How a sweep scales on Ray: episodes per second at 1 and 2 workers (or any counts), the
scaling efficiency and the fraction of time lost to Ray.

    python -m tacdexgrasp.perf.sweep_bench [--episodes 10] [--workers 1 2] [--repeat 3]
        [--object white_box] [--scenario transport] [--rig realistic] [--method robust]
        [--baseline] [--json] [--out FILE]

For each worker count it starts a local Ray instance of that many CPUs (`start_ray`, timed:
ray_init_s), runs one warm-up task per worker that imports the episode's modules (timed:
warmup_s; a one-time cost per worker, a few seconds in a sweep of any size), then the same
sweep of `--episodes` episodes (seeds 0 .. N-1 of one object, one method, one scenario, one
rig) through `run_sweep`, exactly as `tacdexgrasp sweep` runs it, Parquet rows included.

Figures per worker count: episodes_per_s = episodes / elapsed (from the first task's
submission to the last row, after the warm-up); ray_overhead = 1 - (sum of the episodes'
wall times inside their tasks) / (workers x elapsed): the share of the workers' time that
was not an episode (scheduling, transfers, the driver's round trip, the rows; and idle
workers at the tail when the episodes do not divide evenly); ray_overhead_cold also counts
the warm-up; ray_overhead_no_tail leaves out the tail (tail_idle_s: for each worker, the
time from its last episode's end to the sweep's last one, when no episode was left for it),
which is the episodes' uneven lengths, not Ray. Also the mean episode wall and CPU time
inside the tasks and the machine's load average before and after (the machine may be
shared: compare the CPU and the wall time per episode).

efficiency = episodes_per_s(2) / (2 x episodes_per_s(1)) for the first two counts, from the
medians over --repeat rounds (each round runs every count in turn), and per round.
flush_10k_s: how long one flush of a 10,000-row results file takes here (one new row
converted, the whole file rewritten). --baseline: the same episodes in the bench's process
pool without Ray, at each count, right after the Ray run (like against like on a shared
machine).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from tacdexgrasp.core import strict_json


def _loadavg() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


def measure(workers: int, episodes: int, object_: str, scenario: str, rig: str,
            method: str) -> dict:
    """One worker count: start Ray, warm the workers, run the sweep, shut Ray down."""
    import ray

    from tacdexgrasp.sweep.results import read_rows
    from tacdexgrasp.sweep.runner import remote, run_sweep, start_ray, warm_up
    from tacdexgrasp.sweep.spec import parse_sweep

    spec = parse_sweep({"objects": [object_], "methods": [method], "scenarios": [scenario],
                        "rigs": [rig], "seeds": episodes})
    load_before = _loadavg()
    t0 = time.perf_counter()
    started = start_ray(workers)
    init_s = time.perf_counter() - t0
    try:
        t1 = time.perf_counter()
        pids = ray.get([remote(ray, warm_up).remote() for _ in range(workers)])
        warmup_s = time.perf_counter() - t1
        with tempfile.TemporaryDirectory(prefix="tdg-sweep-bench-") as tmp:
            summary = run_sweep(spec, tmp, workers=workers, progress=False)
            rows, _ = read_rows(Path(tmp))
    finally:
        if started:
            ray.shutdown()
    n = summary["ran"]
    elapsed = summary["elapsed_s"]
    wall = summary["episode_wall_s"]
    # the tail: a worker whose last episode ended before the sweep's last one sat idle
    last: dict[int, float] = {}
    for r in rows:
        last[r["worker_pid"]] = max(last.get(r["worker_pid"], 0.0), r["finished_at"])
    end = max(last.values())
    tail = sum(end - t for t in last.values()) + (workers - len(last)) * elapsed
    return {
        "workers": workers,
        "episodes": n,
        "errors": summary["errors"],
        "ray_init_s": round(init_s, 2),
        "warmup_s": round(warmup_s, 2),
        "warm_workers": len(set(pids)),
        "elapsed_s": round(elapsed, 2),
        "episodes_per_s": n / elapsed,
        "episode_wall_mean_s": wall / n,
        "episode_cpu_mean_s": sum(r["cpu_s"] for r in rows) / n,
        "ray_overhead": summary["ray_overhead"],
        "ray_overhead_cold": 1.0 - wall / (workers * (elapsed + warmup_s)),
        "tail_idle_s": round(tail, 2),
        "ray_overhead_no_tail": 1.0 - wall / (workers * elapsed - tail),
        "worker_pids": len({r["worker_pid"] for r in rows}),
        "load_before": load_before,
        "load_after": _loadavg(),
    }


def measure_pool(workers: int, episodes: int, object_: str, scenario: str, rig: str,
                 method: str) -> dict:
    """The same episodes without Ray: the bench's process pool (`bench.run_jobs`)."""
    from tacdexgrasp.evaluation.bench import run_jobs
    from tacdexgrasp.sweep.spec import parse_sweep

    spec = parse_sweep({"objects": [object_], "methods": [method], "scenarios": [scenario],
                        "rigs": [rig], "seeds": episodes})
    jobs = [t.job() for t in spec.tasks()]
    load_before = _loadavg()
    t0 = time.perf_counter()
    run_jobs(jobs, workers, progress=False)
    elapsed = time.perf_counter() - t0
    return {"workers": workers, "episodes": len(jobs), "elapsed_s": round(elapsed, 2),
            "episodes_per_s": len(jobs) / elapsed, "load_before": load_before,
            "load_after": _loadavg()}


def flush_cost(rows: int = 10_000) -> float:
    """Seconds of one flush of a results file of `rows` rows after a new row (the runner's)."""
    from tacdexgrasp.runtime.metrics import EpisodeResult
    from tacdexgrasp.sweep.results import ResultsFile, episode_row
    from tacdexgrasp.sweep.spec import parse_sweep

    task = parse_sweep({"objects": ["tissue"], "seeds": [0]}).tasks()[0]
    result = EpisodeResult(
        object="tissue", category="rigid", method="robust", success=True, failure_reason="",
        f_max_over_g=2.0, f_peak_contact_over_g=1.0, success_public=True,
        failure_reason_public="", g_est_over_g=1.0, mu_est_over_mu=1.0, max_slip=0.001,
        max_rotation_deg=1.0, lifted=True, criteria={"max_slip": 0.01},
        criteria_public={"max_slip": 0.05}, mass=0.05, friction=0.5)
    row = episode_row(task, result, None, 10.0, 10.0, 1, "host")
    with tempfile.TemporaryDirectory(prefix="tdg-flush-") as tmp:
        store = ResultsFile(tmp)
        store.rows = [dict(row, seed=i) for i in range(rows)]
        store._dirty = True
        store.flush()  # converts every row once
        store.add(dict(row, seed=rows))
        t0 = time.perf_counter()
        store.flush()  # what each later flush costs: one new row converted, the file rewritten
        return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=10, help="episodes per worker count")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--object", default="white_box")
    ap.add_argument("--scenario", default="transport")
    ap.add_argument("--rig", default="realistic")
    ap.add_argument("--method", default="robust")
    ap.add_argument("--repeat", type=int, default=1,
                    help="rounds, each running every worker count in turn (the machine's load "
                    "changes: the medians compare like with like)")
    ap.add_argument("--baseline", action="store_true",
                    help="also run the same episodes without Ray, in the bench's process pool "
                    "(evaluation.bench.run_jobs; worker start-up included), after each Ray run")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--out", help="also write the JSON to this file")
    args = ap.parse_args(argv)
    runs, pool = [], []
    for k in range(args.repeat):
        for w in args.workers:
            print(f"sweep_bench: round {k + 1}/{args.repeat}: {args.episodes} episodes on {w} "
                  "worker(s) ...", file=sys.stderr)
            runs.append(measure(w, args.episodes, args.object, args.scenario, args.rig,
                                args.method))
            if args.baseline:
                print(f"sweep_bench: ... and without Ray (the bench's pool of {w})",
                      file=sys.stderr)
                pool.append(measure_pool(w, args.episodes, args.object, args.scenario,
                                         args.rig, args.method))
    out = {"object": args.object, "scenario": args.scenario, "rig": args.rig,
           "method": args.method, "cpus": os.cpu_count(), "runs": runs,
           "flush_10k_s": round(flush_cost(), 3)}
    medians = {}
    for w in args.workers:
        mine = [r for r in runs if r["workers"] == w]
        medians[w] = {key: statistics.median(r[key] for r in mine)
                      for key in ("episodes_per_s", "ray_overhead", "ray_overhead_cold",
                                  "episode_wall_mean_s", "episode_cpu_mean_s",
                                  "ray_overhead_no_tail")}
    out["median"] = medians
    if pool:
        out["pool"] = pool
        out["pool_median"] = {w: statistics.median(r["episodes_per_s"] for r in pool
                                                   if r["workers"] == w) for w in args.workers}
    if len(args.workers) >= 2:
        a, b = args.workers[:2]
        per_worker = [medians[w]["episodes_per_s"] / w for w in (a, b)]
        out["efficiency"] = per_worker[1] / per_worker[0]
        n = len(args.workers)
        out["efficiency_per_round"] = [
            (runs[i + 1]["episodes_per_s"] / b) / (runs[i]["episodes_per_s"] / a)
            for i in range(0, len(runs), n)]
    text = strict_json.dumps(out, indent=2)
    if args.out:
        Path(args.out).write_text(text + "\n")
    if args.json:
        print(text)
    else:
        for r in runs:
            print(f"workers {r['workers']}: {r['episodes_per_s']:.4f} episodes/s "
                  f"({r['episodes']} in {r['elapsed_s']:.1f} s), episode wall "
                  f"{r['episode_wall_mean_s']:.2f} s, CPU {r['episode_cpu_mean_s']:.2f} s, "
                  f"Ray overhead {r['ray_overhead']:.1%} (with warm-up "
                  f"{r['ray_overhead_cold']:.1%}; without the tail's "
                  f"{r['tail_idle_s']:.1f} idle worker-s {r['ray_overhead_no_tail']:.1%}), "
                  f"init {r['ray_init_s']:.1f} s, warm-up {r['warmup_s']:.1f} s, "
                  f"load {r['load_before']} -> {r['load_after']}")
        for w, m in medians.items():
            print(f"median, {w} worker(s): {m['episodes_per_s']:.4f} episodes/s, Ray overhead "
                  f"{m['ray_overhead']:.1%} (with warm-up {m['ray_overhead_cold']:.1%})")
        if "efficiency" in out:
            rounds = ", ".join(f"{e:.0%}" for e in out["efficiency_per_round"])
            print(f"scaling efficiency {args.workers[0]} -> {args.workers[1]} workers (medians): "
                  f"{out['efficiency']:.1%}; per round: {rounds}")
        if pool:
            pm = out["pool_median"]
            for r in pool:
                print(f"without Ray, pool of {r['workers']}: {r['episodes_per_s']:.4f} "
                      f"episodes/s ({r['episodes']} in {r['elapsed_s']:.1f} s), load "
                      f"{r['load_before']} -> {r['load_after']}")
            if len(args.workers) >= 2:
                a, b = args.workers[:2]
                print(f"without Ray, efficiency {a} -> {b} (medians): "
                      f"{(pm[b] / b) / (pm[a] / a):.1%}")
        print(f"one rewrite of a 10,000-row results file: {out['flush_10k_s']:.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
