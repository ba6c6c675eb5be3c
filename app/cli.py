"""The `tacdexgrasp` command: console, headless runs, the paper's bench, benchmarks, replay.

tacdexgrasp console [--rig realistic|ideal]   # the operator console on the simulated hand
tacdexgrasp run --object bottle --method tacdexgrasp --rig realistic --json
tacdexgrasp run --rig-config rig.toml --grasp grasp.json   # on the real rig
tacdexgrasp run --object apple --fault dead_pad:index --json  # with a sensor fault injected
tacdexgrasp bench --seeds 5 --workers 2        # the paper's Tables I and II
tacdexgrasp bench --objects bottle --methods bodex --seeds 1 --params preset.json   # one cell
tacdexgrasp bench --faults [NAME[:finger] ...]   # the fault bench (rigid objects, 1 seed)
tacdexgrasp perf sim|socp|console|record|plan [--json]
tacdexgrasp perf capacity [--objects O ...] [--goal-current MA] [--pushes]   # can the hand hold it?
tacdexgrasp replay recordings/FILE.rrd
"""

from __future__ import annotations

import os
import signal
import sys


def _exit_at_once(signum, frame) -> None:
    """A signal while the command starts (imports, parsing): one line and the shell's exit
    status (130 SIGINT, 143 SIGTERM), at once: nothing has started that needs cleaning up,
    and an exception raised inside an import would become an ImportError traceback."""
    name = "SIGTERM" if signum == signal.SIGTERM else "SIGINT"
    _end_children()
    os.write(2, f"tacdexgrasp: interrupted ({name}) while starting\n".encode())
    os._exit(128 + signum)


def _end_children() -> None:
    """Kill the helper processes an import started (glfw's version check, under MuJoCo): left
    behind, one would print a BrokenPipeError traceback (Linux; elsewhere nothing)."""
    try:
        with open(f"/proc/self/task/{os.getpid()}/children") as fh:
            pids = [int(p) for p in fh.read().split()]
    except (OSError, ValueError):
        return
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass


_BEFORE: dict = {}
"""The handlers before this module installed `_exit_at_once` (when it runs as the command)."""


def _exit_at_once_on_signals() -> list:
    """Install `_exit_at_once` for SIGINT and SIGTERM (an ignored SIGINT stays ignored, as in
    a background job); the previous handlers, to restore (those from before this module's
    own start-up handlers, where it installed them)."""
    previous = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            if signal.getsignal(sig) is not signal.SIG_IGN:
                before = signal.signal(sig, _exit_at_once)
                previous.append((sig, _BEFORE.get(sig, before) if before is _exit_at_once
                                 else before))
        except ValueError:  # not the main thread: signals are the main thread's
            break
    return previous


_COMMAND = __name__ == "__main__" or os.path.basename(sys.argv[0]) == "tacdexgrasp"
if _COMMAND and "multiprocessing" not in sys.modules:  # not in a bench's worker process
    _BEFORE = dict(_exit_at_once_on_signals())  # before the imports below (seconds)

import argparse  # noqa: E402
import contextlib  # noqa: E402
import textwrap  # noqa: E402
from dataclasses import replace  # noqa: E402

from tacdexgrasp.core import strict_json  # noqa: E402


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C, so that every cleanup runs (a
    recording gets its last ticks, its outcome and its footer)."""


EXIT_INTERRUPTED = {"SIGINT": 130, "SIGTERM": 143}
"""Exit status after Ctrl-C or SIGTERM (128 + the signal's number, as a shell reports it)."""


def _print(result: dict, as_json: bool) -> None:
    if as_json:
        print(strict_json.dumps(result, indent=2))
        return
    for key, value in result.items():
        if isinstance(value, float):
            print(f"{key:>32}: {value:.4g}")
        else:
            print(f"{key:>32}: {value}")


PERF_BENCHES = {
    "sim": "simulation speed with the hand holding an object: simulated s per wall s, full "
    "loop and physics alone (--seconds)",
    "socp": "force allocation: SOCP solve times [ms] over --n solves, reused vs fresh solver "
    "and the pyramid QP, then one full controller tick [ms] of the improved method (robust) "
    "and of the paper's (tacdexgrasp)",
    "console": "the console without a browser: frame rate [Hz] and command-to-effect "
    "latency [ms] (--seconds)",
    "record": "recording overhead: wall and CPU time with and without a recorder, file size "
    "per simulated minute; then a console session's recording (--minutes): its size per "
    "simulated minute, and the time and peak memory to open it for replay and for whatif",
    "plan": "grasp planning time [ms] (p50 / p95 / max) on the built-in and unseen objects, "
    "3 seeds each",
    "capacity": "can the hand hold each object? grip capacity of its planned grasp in object "
    "weights, a verdict per object (--objects, --seeds, --rig, --goal-current, --pushes)",
}
"""`perf WHAT`: what each benchmark measures."""

PERF_HELP = "\n".join(
    textwrap.fill(text, 90, initial_indent=f"  {name + ':':<10} ", subsequent_indent=" " * 13)
    for name, text in PERF_BENCHES.items()
)


def cmd_perf(args: argparse.Namespace) -> int:
    if args.what == "socp":
        from tacdexgrasp.perf.socp_bench import run_socp_bench
        from tacdexgrasp.perf.tick_bench import run_tick_bench

        result = run_socp_bench(n_solves=args.n)
        result.update(run_tick_bench())
    elif args.what == "console":
        from app.console.perf import run_console_bench

        with contextlib.redirect_stdout(sys.stderr):  # viser's banner is not a figure
            result = run_console_bench(seconds=args.seconds)
    elif args.what == "record":
        from tacdexgrasp.recording.perf import run_record_bench
        from tacdexgrasp.recording.session_bench import run_session_bench

        result = run_record_bench()
        result.update(run_session_bench(minutes=args.minutes))
    elif args.what == "plan":
        from tacdexgrasp.perf.plan_bench import run_plan_bench

        result = run_plan_bench(seeds=3, verbose=False)
    elif args.what == "sim":
        from tacdexgrasp.perf.sim_bench import run_sim_bench

        result = run_sim_bench(seconds=args.seconds)
    elif args.what == "capacity":
        from tacdexgrasp.perf.capacity_report import run_capacity_report
        from tacdexgrasp.perf.plan_bench import bench_objects

        result = run_capacity_report(
            args.objects or bench_objects(), args.seeds, args.rig, args.goal_current,
            args.pushes, verbose=not args.json,
        )
        if args.json:
            print(strict_json.dumps(result))
        return 0
    _print(result, args.json)
    return 0


def _chain(*callbacks):
    """One on_tick callback calling each of `callbacks` that is not None, in order."""
    present = [c for c in callbacks if c is not None]
    if len(present) <= 1:
        return present[0] if present else None

    def on_tick(record) -> None:
        for callback in present:
            callback(record)

    return on_tick


def cmd_run(args: argparse.Namespace) -> int:
    from tacdexgrasp.control.params import ControllerParams
    from tacdexgrasp.episode import Episode, episode_config
    from tacdexgrasp.evaluation.faults import faulty_episode, parse_faults
    from tacdexgrasp.runtime.validation import check_choice, rig_kinds

    check_choice("--rig", args.rig, rig_kinds())
    params = ControllerParams.load(args.params) if args.params else ControllerParams()
    if args.record or args.live:
        from tacdexgrasp.recording.naming import recordings_folder

        recordings_folder(args.recordings)  # a file or a folder it may not write: refused now
    specs = parse_faults(args.fault or (), args.fault_onset)
    grasp = None
    if args.grasp:
        from tacdexgrasp.planning.grasp_file import load_grasp

        grasp = load_grasp(args.grasp)
    if grasp is not None and not args.rig_config:
        _check_grasp_workspace(grasp, args.grasp)  # a real arm has its own box (rig file)
    if args.rig_config and grasp is None:
        raise ValueError(
            "--rig-config needs --grasp: the real rig has no camera to plan a grasp from "
            "(a grasp file, see README)"
        )
    from tacdexgrasp.runtime.scenarios import disturb_scenario

    scenario = args.scenario
    if scenario == "disturb":
        scenario = disturb_scenario(args.force_direction)
    if not 0 < args.force_scale <= 5:
        raise ValueError(f"--force-scale must be in (0, 5] object weights, got {args.force_scale}")
    servo = _goal_current(args.rig_config or args.rig, args.goal_current)
    config = episode_config(
        args.object, args.method, scenario, args.seed, args.rig,
        params=params, servo=servo, force_scale=args.force_scale, external_grasp=grasp,
    )
    hardware = contextlib.nullcontext()
    if args.rig_config:
        from tacdexgrasp.backends.hardware_rig import RIG_ERRORS
        from tacdexgrasp.runtime.rigs import build_rig_from_config

        _one_line_rig_faults()
        try:
            hardware = build_rig_from_config(args.rig_config)  # closed when the run ends
        except RIG_ERRORS as exc:
            print(f"tacdexgrasp run: error: the rig did not start: {exc}", file=sys.stderr)
            return 2
    recorder = result = None
    with hardware as real_rig:
        if specs:
            episode, on_tick = faulty_episode(config, specs, rig=real_rig)
        else:
            episode, on_tick = Episode(config, rig=real_rig), None
        if real_rig is not None:  # the real rig's object, for the recording's name
            config = replace(config, object=episode.object_spec)
        try:
            if args.record or args.live:
                from tacdexgrasp.recording.recorder import Recorder

                recorder = Recorder.for_episode(config, directory=args.recordings, live=args.live)
            result = episode.run(on_tick=_chain(on_tick, recorder))
        except BaseException as exc:  # Ctrl-C, SIGTERM, an error: the outcome says which
            if recorder is not None:
                recorder.__exit__(type(exc), exc, exc.__traceback__)
            raise
        finally:
            if recorder is not None:
                print(f"recording: {recorder.finish(result)}", file=sys.stderr)
    if episode.rig_fault is not None:
        print(f"tacdexgrasp run: error: rig fault: {episode.rig_fault}", file=sys.stderr)
        return 2
    summary = result.summary()
    if args.json:
        _print(summary, True)
    else:
        from app.run_summary import run_summary_lines

        print("\n".join(run_summary_lines(summary, args.show_variation)))
    return 0 if result.success or not args.strict else 1


def _one_line_rig_faults() -> None:
    """The real rig logs its faults (`tacdexgrasp.core.hardware`); without a logging setup those
    records would reach stderr through logging's last-resort handler, beside the one line
    `run` prints with the fault's cause. A NullHandler keeps them off stderr (a configured
    logging still receives them)."""
    import logging

    logger = logging.getLogger("tacdexgrasp.core.hardware")
    if not any(isinstance(h, logging.NullHandler) for h in logger.handlers):
        logger.addHandler(logging.NullHandler())


def _goal_current(rig: str, milliamps):
    """The servo configuration for --goal-current (`rigs.servo_at_current`); its errors name
    the option."""
    from tacdexgrasp.runtime.rigs import servo_at_current

    try:
        return servo_at_current(rig, milliamps)
    except ValueError as exc:
        raise ValueError(f"--{exc}") from None


def _check_grasp_workspace(grasp, path) -> None:
    """The wrist poses of a grasp file lie in the simulated wrist's workspace box."""
    from tacdexgrasp.hand.workspace import check_wrist_position

    for eta, field in ((0.0, "'q_pregrasp'"), (1.0, "'q_pregrasp' + 'dq_grasp'")):
        pose = grasp.wrist_at(eta)
        if pose is not None:
            check_wrist_position(pose.position, f"grasp file {path}: field {field}: wrist")


def cmd_bench(args: argparse.Namespace) -> int:
    from tacdexgrasp.evaluation.bench import run_bench, select

    if args.faults is not None:
        if args.goal_current is not None:
            raise ValueError("--goal-current: not used by the fault bench (--faults)")
        if args.params is not None:
            raise ValueError("--params: not used by the fault bench (--faults), which runs "
                             "the default parameters")
        return cmd_fault_bench(args)
    args.seeds = 5 if args.seeds is None else args.seeds
    if args.objects is None:
        from tacdexgrasp.runtime.rigs import paper_object_names

        args.objects = list(paper_object_names())
    # check every choice before any episode starts (errors: one line, exit code 2)
    try:
        select(args.objects, args.methods, args.scenarios, args.seeds, args.rig, args.params,
               args.goal_current)
    except (ValueError, FileNotFoundError) as exc:
        raise type(exc)(f"--{exc}") from None  # the messages start with the field's name
    record_dir = args.recordings if args.record else None
    if record_dir is not None:
        from tacdexgrasp.recording.naming import recordings_folder

        recordings_folder(record_dir)  # a file or a folder it may not write: refused now
    # with --json, stdout carries only the JSON summary; the tables go to stderr
    tables_to = sys.stderr if args.json else sys.stdout
    with contextlib.redirect_stdout(tables_to):
        summary = run_bench(
            args.out,
            seeds=args.seeds,
            workers=args.workers,
            methods=args.methods,
            objects=args.objects,
            record_dir=record_dir,
            scenarios=args.scenarios,
            rig=args.rig,
            params=args.params,
            goal_current_ma=args.goal_current,
            fresh=args.fresh,
        )
    _print(summary, args.json)
    return 0


def cmd_fault_bench(args: argparse.Namespace) -> int:
    """`bench --faults`: rigid objects, the default method and 1 seed unless told."""
    from tacdexgrasp.control.registry import BENCH_ORDER, DEFAULT_METHOD
    from tacdexgrasp.evaluation.fault_bench import RIGID_OBJECTS, run_fault_bench

    methods = list(args.methods)
    if len(methods) > 1 and methods != list(BENCH_ORDER):
        raise ValueError("--methods: the fault bench runs one method")
    tables_to = sys.stderr if args.json else sys.stdout
    with contextlib.redirect_stdout(tables_to):
        summary = run_fault_bench(
            args.out,
            faults=args.faults,
            objects=args.objects or list(RIGID_OBJECTS),
            seeds=1 if args.seeds is None else args.seeds,
            workers=args.workers,
            rig=args.rig,
            method=methods[0] if methods != list(BENCH_ORDER) else DEFAULT_METHOD,
            onset=args.fault_onset,
            fresh=args.fresh,
        )
    _print(summary, args.json)
    return 0 if summary["nonfinite_commands"] == 0 else 1


def cmd_console(args: argparse.Namespace) -> int:
    from app.console import run_console
    from tacdexgrasp.runtime.validation import check_choice, rig_kinds

    check_choice("--rig", args.rig, rig_kinds())
    return run_console(args)


def cmd_replay(args: argparse.Namespace) -> int:
    from app.console import run_replay

    return run_replay(args.file, args)


def build_parser() -> argparse.ArgumentParser:
    from app.arg_types import SEED_MAX, OneLineParser, integer, number, port

    parser = OneLineParser(prog="tacdexgrasp", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    from app.console import add_arguments
    from tacdexgrasp.control.registry import BENCH_ORDER, DEFAULT_METHOD, METHODS
    from tacdexgrasp.evaluation.bench import DEFAULT_RIG, PAPER_SCENARIOS
    from tacdexgrasp.evaluation.faults import FAULTS
    from tacdexgrasp.runtime.scenarios import DISTURB_DIRECTIONS, SCENARIOS

    rig_help = "rig kind: realistic (the real hand's and sensors' imperfections, varied per "
    rig_help += "seed) or ideal (the nominal models, for debugging)"

    current_ma = number(0.0, 550.0, low_open=True, unit="mA")  # the LEAP hand's XC330 limit
    current_help = "the servos' goal current [mA] for every method, up to 550 (default 550, the "
    current_help += "full LEAP hand; 350 models the LEAP Hand lite); the controller's force caps "
    current_help += "follow the rig's torque at it"
    console = sub.add_parser("console", help="serve the operator console on the simulated hand")
    add_arguments(console)
    if not any("--rig" in a.option_strings for a in console._actions):
        console.add_argument("--rig", default=DEFAULT_RIG, help=rig_help)
    console.set_defaults(func=cmd_console)

    replay = sub.add_parser("replay", help="replay a recording (.rrd) in the console")
    replay.add_argument("file", help="a recording written by --record or the console")
    replay.add_argument("--host", default="127.0.0.1", help="address to serve on (127.0.0.1)")
    replay.add_argument("--port", type=port(), default=8080,
                        help="port: 1-65535, or 0 for any free one; a busy port is an error")
    replay.add_argument(
        "--presets",
        default="presets",
        help="folder in which the What-if panel looks preset names up (default: presets)",
    )
    replay.set_defaults(func=cmd_replay)

    run = sub.add_parser("run", help="run one episode headless and print its metrics")
    run.add_argument("--object", default="white_box", help="built-in name or object file")
    run.add_argument("--method", default=DEFAULT_METHOD, choices=list(METHODS),
                     help=f"the controller (default: {DEFAULT_METHOD})")
    run.add_argument("--scenario", default="transport", choices=[*SCENARIOS, "disturb"],
                     help="'disturb' pushes the object along --force-direction after the lift")
    run.add_argument("--force-direction", default="+x", choices=list(DISTURB_DIRECTIONS),
                     help="direction of the disturbance force (--scenario disturb); write "
                     "negative ones as --force-direction=-x")
    run.add_argument("--force-scale", type=number(0.0, 5.0, low_open=True), default=1.0,
                     help="the disturbance force in object weights (0 < scale <= 5)")
    run.add_argument("--seed", type=integer(0, SEED_MAX), default=0,
                     help=f"random seed 0-{SEED_MAX}: above 0 it also varies the object's mass, "
                     "friction and pose and the rig's imperfections (default 0)")
    run.add_argument("--params", help="controller preset file (.json or .toml)")
    run.add_argument("--rig", default=DEFAULT_RIG, help=rig_help)
    run.add_argument("--goal-current", type=current_ma, metavar="MA", help=current_help)
    run.add_argument("--grasp", help="grasp from an external planner (JSON, see README)")
    run.add_argument(
        "--rig-config", metavar="TOML",
        help="run on the real rig this file describes (needs --grasp; see README)",
    )
    run.add_argument(
        "--fault", action="append", metavar="NAME[:finger]",
        help="inject a fault (repeatable): " + ", ".join(FAULTS)
        + " (see tacdexgrasp.evaluation.faults)",
    )
    run.add_argument(
        "--fault-onset", type=number(0.0, 3600.0), metavar="S",
        help="faults start S s after the transport starts (default 5; solver_failure 0)",
    )
    run.add_argument("--json", action="store_true", help="print one JSON object")
    run.add_argument(
        "--show-variation", action="store_true",
        help="also print what the seed drew for the rig (servo gains, sensor offsets, ...)",
    )
    run.add_argument("--strict", action="store_true", help="exit 1 when the episode fails")
    run.add_argument("--record", action="store_true", help="record to Rerun (.rrd)")
    run.add_argument("--live", choices=["web", "spawn"], help="also stream to a Rerun viewer")
    run.add_argument("--recordings", default="recordings", help="folder for recordings")
    run.set_defaults(func=cmd_run)

    bench = sub.add_parser(
        "bench", help="reproduce the paper's Tables I and II, or rerun any cell of them"
    )
    bench.add_argument("--out", default="bench_out", help="folder for tables and plots")
    bench.add_argument(
        "--objects", nargs="+", default=None, metavar="OBJECT",
        help="built-in names or object files, space- or comma-separated (default: the paper's "
        "12; with --faults: the rigid ones)",
    )
    bench.add_argument(
        "--methods", nargs="+", default=list(BENCH_ORDER), metavar="METHOD",
        help=f"methods, in table order (default: {' '.join(BENCH_ORDER)})",
    )
    bench.add_argument(
        "--scenarios", nargs="+", default=list(PAPER_SCENARIOS), metavar="SCENARIO",
        help=f"scenarios (default: {' '.join(PAPER_SCENARIOS)}; valid: {', '.join(SCENARIOS)}; "
        "disturb: the six disturbance directions)",
    )
    bench.add_argument("--params", metavar="PRESET", help="controller preset (.json or .toml)")
    bench.add_argument("--rig", default=DEFAULT_RIG, help=rig_help)
    bench.add_argument("--goal-current", type=current_ma, metavar="MA", help=current_help)
    bench.add_argument(
        "--seeds", type=integer(1, 10_000), default=None,
        help="seeds per method and object, 1-10000 (default 5; with --faults 1)",
    )
    bench.add_argument(
        "--faults", nargs="*", metavar="NAME[:finger]",
        help="run the fault bench instead: these faults (none given: all of them, pad faults "
        "on every finger) on rigid objects with the default method; see "
        "tacdexgrasp.evaluation.faults",
    )
    bench.add_argument(
        "--fault-onset", type=number(0.0, 3600.0), metavar="S",
        help="with --faults: faults start S s after the transport starts (default 5; "
        "solver_failure 0)",
    )
    bench.add_argument("--workers", type=integer(1, 1024), default=2,
                       help="parallel worker processes (1-1024)")
    bench.add_argument("--fresh", action="store_true",
                       help="run every episode again (default: the rows already in --out "
                       "count, so an interrupted bench goes on where it stopped)")
    bench.add_argument("--json", action="store_true",
                       help="print the summary as one JSON object (the tables go to stderr)")
    bench.add_argument("--record", action="store_true", help="record every episode (.rrd)")
    bench.add_argument("--recordings", default="recordings", help="folder for recordings")
    bench.set_defaults(func=cmd_bench)

    perf = sub.add_parser(
        "perf", help="benchmarks that print their figures",
        description="Benchmarks that print their figures.\n\n" + PERF_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    perf.add_argument("what", choices=list(PERF_BENCHES), metavar="WHAT",
                      help="the benchmark: " + ", ".join(PERF_BENCHES) + " (see above)")
    perf.add_argument("--json", action="store_true", help="print one JSON object")
    perf.add_argument("--n", type=integer(1, 10_000_000), default=10_000,
                      help="solves for `perf socp`")
    perf.add_argument("--seconds", type=number(0.0, 3600.0, low_open=True), default=5.0,
                      help="time for `perf sim|console` [s]")
    perf.add_argument("--minutes", type=number(0.0, 60.0, low_open=True), default=9.0,
                      help="`perf record`: simulated minutes of the console session [min]")
    perf.add_argument("--objects", nargs="+", help="`perf capacity`: objects (default: all, "
                      "built-in and tests/unseen_objects)")
    perf.add_argument("--seeds", type=integer(1, 10_000), default=1,
                      help="`perf capacity`: seeds per object")
    perf.add_argument("--rig", default="realistic", help="`perf capacity`: simulated rig")
    perf.add_argument("--goal-current", type=current_ma, metavar="MA",
                      help="`perf capacity`: the servos' goal current [mA] (default the rig's)")
    perf.add_argument("--pushes", action="store_true",
                      help="`perf capacity`: also the six-direction test's loads")
    perf.set_defaults(func=cmd_perf)
    from app.hardware_cli import add_parsers as add_hardware_parsers

    add_hardware_parsers(sub)
    from app.whatif_cli import add_parser as add_whatif_parser

    add_whatif_parser(sub)  # tacdexgrasp whatif FILE.rrd --params PRESET [--json] [--out DIR]
    from app.sweep_cli import add_parser as add_sweep_parser

    add_sweep_parser(sub)  # tacdexgrasp sweep SWEEP.toml --workers N --out DIR | sweep report
    return parser


def _os_error(exc: OSError) -> str:
    """An OSError in one line: 'PATH: reason' where the system says which file."""
    if exc.strerror and exc.filename is not None:
        return f"{exc.filename}: {exc.strerror}"
    return str(exc)


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """While inside, SIGTERM raises `Terminated` in the main thread (and, in a forked worker
    process, still ends that process as before)."""
    pid = os.getpid()

    def handler(signum, frame):
        if os.getpid() != pid:  # a forked child that inherited the handler
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            os.kill(os.getpid(), signal.SIGTERM)
            return
        raise Terminated("SIGTERM")

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: list[str] | None = None) -> int:
    """Run one command; errors end in one line on stderr and exit status 2, Ctrl-C in 130
    and SIGTERM in 143 (after the same cleanup: recordings are closed with their footer).
    While the parser is built (it imports numpy, MuJoCo, ...) a signal ends the process at
    once with the same line and status."""
    previous = _exit_at_once_on_signals()  # building the parser imports numpy, MuJoCo, ...
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help, or a bad option (one line already written)
        return exc.code if isinstance(exc.code, int) else 2
    finally:
        for sig, handler in previous:
            signal.signal(sig, handler)
    where = f"tacdexgrasp {args.command}"
    try:
        with _sigterm_as_interrupt():
            return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as exc:
        print(f"{where}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # permissions, a file where a folder belongs, a full disk
        print(f"{where}: error: {_os_error(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        name = "SIGTERM" if isinstance(exc, Terminated) else "SIGINT"
        with _signals_ignored():  # a second Ctrl-C while the line is written: no traceback
            print(f"{where}: interrupted ({name})", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED[name]


@contextlib.contextmanager
def _signals_ignored():
    """SIGINT and SIGTERM ignored while inside (restored after; main thread only)."""
    try:
        previous = [(s, signal.signal(s, signal.SIG_IGN)) for s in (signal.SIGINT,
                                                                   signal.SIGTERM)]
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        for sig, handler in previous:
            signal.signal(sig, handler)


if __name__ == "__main__":
    sys.exit(main())
