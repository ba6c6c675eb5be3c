"""Command-line options of `tacdexgrasp console` and the episode they describe."""

from __future__ import annotations

import argparse

from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.registry import METHODS
from tacdexgrasp.episode import EpisodeConfig
from tacdexgrasp.scenarios import SCENARIOS


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the console's options to `parser` (the lead's `tacdexgrasp console`)."""
    parser.add_argument("--host", default="127.0.0.1", help="address to serve on")
    parser.add_argument("--port", type=int, default=8080, help="port (0 picks a free one)")
    parser.add_argument("--object", default="white_box", help="built-in name or object file")
    parser.add_argument("--method", default="tacdexgrasp", choices=list(METHODS))
    parser.add_argument("--scenario", default="transport", choices=list(SCENARIOS))
    parser.add_argument("--seed", type=int, default=0, help="varies the object pose and, > 0, "
                        "its mass and friction")  # fmt: skip
    parser.add_argument("--params", help="controller preset file (.json or .toml)")
    parser.add_argument(
        "--speed", type=float, default=1.0,
        help="simulated seconds per wall second (0 = as fast as possible)",
    )  # fmt: skip
    return parser


def config_from_args(args: argparse.Namespace) -> EpisodeConfig:
    """The episode the options describe (raises ValueError / FileNotFoundError on bad ones)."""
    params = ControllerParams.load(args.params) if getattr(args, "params", None) else None
    seed = int(getattr(args, "seed", 0))
    return EpisodeConfig(
        object=getattr(args, "object", "white_box"),
        method=getattr(args, "method", "tacdexgrasp"),
        scenario=getattr(args, "scenario", "transport"),
        seed=seed,
        vary_object=seed > 0,
        params=params or ControllerParams(),
    )
