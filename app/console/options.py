"""Command-line options of `tacdexgrasp console` and the episode they describe."""

from __future__ import annotations

import argparse

from app.arg_types import PORT_HELP, SEED_MAX, integer, number, port
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.registry import DEFAULT_METHOD, METHODS
from tacdexgrasp.episode import EpisodeConfig, episode_config
from tacdexgrasp.runtime.scenarios import SCENARIOS


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the console's options to `parser` (the lead's `tacdexgrasp console`)."""
    add = parser.add_argument
    add("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1)")
    add("--port", type=port(), default=8080, help=f"port: {PORT_HELP} (default 8080)")
    add(
        "--allow-origin", action="append", type=_origin, metavar="URL",
        help="also accept pages from this origin (http://name:port; repeatable): only for a "
        "deliberate remote set-up; by default only the console's own host:port may connect",
    )
    add("--object", default="white_box", help="built-in name or object file")
    add("--method", default=DEFAULT_METHOD, choices=list(METHODS), help="default: %(default)s")
    add("--scenario", default="transport", choices=list(SCENARIOS),
        help="what Transport does after the grasp (default: transport)")
    add("--seed", type=integer(0, SEED_MAX), default=0,
        help=f"0-{SEED_MAX}: varies the object pose; > 0 also mass and friction")
    add("--params", help="controller preset file (.json or .toml) to start with")
    add(
        "--speed", type=number(0.0, 100.0), default=1.0,
        help="simulated seconds per wall second, 0-100 (0 = as fast as possible)",
    )
    add(
        "--presets", default="presets", metavar="DIR",
        help="the only folder the console saves presets to and loads them from, by name "
        "(default: presets)",
    )
    add("--record", action="store_true", help="record every episode from the start (.rrd)")
    add("--recordings", default="recordings", metavar="DIR", help="folder for recordings")
    add(
        "--live", choices=["web", "spawn"],
        help="also stream recordings to a live Rerun viewer on 127.0.0.1",
    )
    add("--rig-config", metavar="TOML", help="drive the real rig this file describes (README)")
    return parser


def _origin(text: str) -> str:
    from app.console.origin import parse_origin

    try:
        return parse_origin(text)
    except ValueError as exc:
        why = str(exc).removeprefix(f"--allow-origin {text!r} ")
        raise argparse.ArgumentTypeError(why) from None


def config_from_args(args: argparse.Namespace) -> EpisodeConfig:
    """The episode the options describe (raises ValueError / FileNotFoundError on bad ones,
    before anything starts: the object is looked up here)."""
    from tacdexgrasp.runtime.rigs import resolve_object

    obj = getattr(args, "object", "white_box")
    resolve_object(obj)  # an unknown name or a bad file fails now, with the valid names
    params = ControllerParams.load(args.params) if getattr(args, "params", None) else None
    config = episode_config(
        obj,
        getattr(args, "method", DEFAULT_METHOD),
        getattr(args, "scenario", "transport"),
        int(getattr(args, "seed", 0)),
        params=params or ControllerParams(),
    )
    rig = getattr(args, "rig_config", None) or getattr(args, "rig", None)
    if getattr(args, "rig_config", None):  # the real rig starts now: what does not answer fails
        from tacdexgrasp.runtime.rigs import open_rig_config

        open_rig_config(args.rig_config)
    return config if rig is None else _with_rig(config, rig)


def _with_rig(config: EpisodeConfig, rig: str) -> EpisodeConfig:
    from dataclasses import replace

    return replace(config, rig=rig)


def recorder_from_args(args: argparse.Namespace):
    """The console's recorder: recordings go to --recordings (and --live, if given)."""
    from app.console.recording import ConsoleRecorder

    folder = getattr(args, "recordings", "recordings")
    return ConsoleRecorder(folder, live=getattr(args, "live", None))
