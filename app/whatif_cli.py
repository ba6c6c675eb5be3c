"""`tacdexgrasp whatif`: rerun the controller's estimator and allocator on a recording with
other parameters, and print what they would have asked for against what was recorded.

    tacdexgrasp whatif recordings/FILE.rrd --params soft.json --out whatif_out
    tacdexgrasp whatif recordings/FILE.rrd --set beta2=0.05 --json
    tacdexgrasp whatif recordings/FILE.rrd --params recorded --check   # the replay is faithful

The user sees the summary (peak summed force and friction-cone margin, recorded vs what-if,
and the replay's limits: open loop, tracker left out) and, with --out, the figures, a CSV
per tick and summary.json in that folder.
"""

from __future__ import annotations

import argparse
import math

from tacdexgrasp.core import strict_json


def add_parser(sub) -> None:
    """Register the `whatif` subcommand on the CLI's subparsers."""
    from tacdexgrasp.whatif.preset import RECORDED
    from tacdexgrasp.whatif.replay import REPLAYABLE

    p = sub.add_parser(
        "whatif",
        help="replay a recording's estimator and allocator with other parameters (open loop)",
        description="Replay a recording's estimator and allocator blocks with other "
        "parameters and compare what they ask for with what was recorded. Open loop: the "
        "recorded contacts do not respond; the tracker (force PID) is left out.",
    )
    p.add_argument("file", help="a recording (.rrd) of layout version 4 or later")
    p.add_argument(
        "--params", default=RECORDED, metavar="PRESET",
        help=f"the what-if's parameters: a preset file (.json/.toml), a preset name in --presets, "
        f"or {RECORDED!r} (the default: the recorded ones)",
    )
    p.add_argument(
        "--set", action="append", default=[], metavar="FIELD=VALUE",
        help="change one parameter on top of --params (repeatable), e.g. --set beta2=0.05",
    )
    p.add_argument("--presets", default="presets", help="folder of named presets (presets)")
    p.add_argument(
        "--method", choices=list(REPLAYABLE),
        help="replay another method's blocks (default: the recorded method)",
    )
    p.add_argument(
        "--check", action="store_true",
        help="also replay the recorded parameters and report how closely they reproduce the "
        "recorded targets",
    )
    p.add_argument("--out", metavar="DIR", help="write the figures, whatif.csv and summary.json")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_whatif)


def _clean(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def cmd_whatif(args: argparse.Namespace) -> int:
    """Run the what-if; 0 on success (errors are ValueErrors: the CLI prints them, exit 2)."""
    from tacdexgrasp.whatif import run_whatif
    from tacdexgrasp.whatif.plots import write_plots
    from tacdexgrasp.whatif.report import summary_text

    result = run_whatif(
        args.file, args.params, changes=args.set, presets=args.presets, method=args.method,
        check=args.check,
    )
    written = []
    if args.out:
        written = write_plots(result.stream, result.whatif, result.comparison, args.out)
    if args.json:
        out = result.comparison.to_dict()
        out["read_s"] = result.load_s
        out["faithfulness_n"] = _clean(result.faithfulness_n)
        out["files"] = [str(p) for p in written]
        print(strict_json.dumps(out, indent=2))
    else:
        print(summary_text(result))
        if written:
            print(f"  wrote: {', '.join(str(p) for p in written)}")
    return 0
