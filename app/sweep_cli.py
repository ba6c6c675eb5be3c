"""`tacdexgrasp sweep`: parameter sweeps on Ray, and their report.

    tacdexgrasp sweep SWEEP.toml --workers 2 --out sweep_out     # run (or resume) a sweep
    tacdexgrasp sweep SWEEP.toml --address auto --out sweep_out  # on an existing Ray cluster
    tacdexgrasp sweep report sweep_out/results.parquet --out sweep_out/report

The sweep file is checked whole before Ray starts (a bad field: one line, exit status 2).
Rows go to DIR/results.parquet as episodes finish; a rerun with the same DIR runs only the
episodes not there yet. The report writes summary.md, pareto.png, pareto_<object>.png and
best_preset.json (a preset for --params and the console). Ray and pyarrow are the sweep
extra: pip install -e ".[sweep]". The file format: docs/sweep.md.
"""

from __future__ import annotations

import argparse
import sys

from tacdexgrasp.core import strict_json


def add_parser(sub) -> None:
    """Register the `sweep` subcommand on the CLI's subparsers."""
    from app.arg_types import integer
    from tacdexgrasp.sweep.spec import HARD_MAX_EPISODES, MAX_EPISODES, OBJECTIVES

    p = sub.add_parser(
        "sweep",
        help="parameter sweeps on Ray (Parquet results), and `sweep report` (Pareto plots, "
        "best preset)",
        description="Run a sweep file's episodes on Ray (`sweep SWEEP.toml`), or write the "
        "report of a results file (`sweep report RESULTS.parquet`). See docs/sweep.md.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__.split("\n\n", 1)[1],
    )
    p.add_argument("file", metavar="SWEEP.toml | report",
                   help="the sweep file, or `report` followed by a results file")
    p.add_argument("results", nargs="?", metavar="RESULTS.parquet",
                   help="with `report`: the results file (or the sweep's --out folder)")
    p.add_argument("--out", metavar="DIR",
                   help="sweep: folder of results.parquet (default sweep_out); report: folder "
                   "for the report (default: report/ beside the results file)")
    p.add_argument("--workers", type=integer(1, 4096), default=None,
                   help="episodes at once (default: this machine's cores; on a cluster, its CPUs)")
    p.add_argument("--address", metavar="ADDR",
                   help="an existing Ray cluster (e.g. auto, or ray://HOST:10001); default: a "
                   "local Ray instance")
    p.add_argument("--max-episodes", type=integer(0, HARD_MAX_EPISODES), metavar="K",
                   help=f"stop after K episodes (a rerun goes on with the rest); a sweep of more "
                   f"than {MAX_EPISODES} episodes runs only with K >= its size")
    p.add_argument("--retry-errors", action="store_true",
                   help="rerun the episodes whose rows hold an error")
    p.add_argument("--objective", choices=list(OBJECTIVES),
                   help="report: how the best preset is chosen (default: the sweep file's)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_sweep)


def _print(summary: dict, as_json: bool) -> None:
    if as_json:
        print(strict_json.dumps(summary, indent=2))
        return
    for key, value in summary.items():
        if isinstance(value, float):
            print(f"{key:>16}: {value:.4g}")
        elif isinstance(value, list):
            print(f"{key:>16}: " + "\n                  ".join(str(v) for v in value))
        else:
            print(f"{key:>16}: {value}")


def cmd_sweep(args: argparse.Namespace) -> int:
    if args.file == "report":
        return cmd_report(args)
    if args.results is not None:
        raise ValueError(f"unexpected argument {args.results!r}; run a sweep with "
                         "`sweep SWEEP.toml`, or report with `sweep report RESULTS.parquet`")
    from tacdexgrasp.sweep.spec import load_sweep

    spec = load_sweep(args.file, args.max_episodes)  # checked, and sized, before Ray starts
    for name in ("workers", "max_episodes"):
        value = getattr(args, name)
        lowest = 1 if name == "workers" else 0
        if value is not None and value < lowest:
            raise ValueError(f"--{name.replace('_', '-')}: must be >= {lowest}, got {value}")
    from tacdexgrasp.sweep.runner import import_ray

    import_ray()  # without the extra: how to install it, exit status 2
    from tacdexgrasp.sweep.runner import run_sweep

    out = args.out or "sweep_out"
    print(f"sweep: {spec.n_episodes} episodes ({len(spec.param_sets)} parameter sets x "
          f"{len(spec.objects)} objects x {len(spec.methods)} methods x {len(spec.scenarios)} "
          f"scenarios x {len(spec.rigs)} rigs x {len(spec.seeds)} seeds) -> {out}",
          file=sys.stderr)
    summary = run_sweep(spec, out, workers=args.workers, address=args.address,
                        max_episodes=args.max_episodes, retry_errors=args.retry_errors,
                        progress=not args.no_progress)
    summary["report"] = f"tacdexgrasp sweep report {summary['results']} --out {out}/report"
    _print(summary, args.json)
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from tacdexgrasp.sweep.report import write_report
    from tacdexgrasp.sweep.results import results_path

    if args.results is None:
        raise ValueError("sweep report: give the results file: tacdexgrasp sweep report "
                         "RESULTS.parquet --out DIR")
    path = results_path(args.results)
    out = Path(args.out) if args.out else path.parent / "report"
    summary = write_report(path, out, objective=args.objective)
    _print(summary, args.json)
    return 0
