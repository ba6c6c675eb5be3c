"""Numeric command-line options: finite and bounded, checked as argparse parses them, and a
parser whose errors are one line.

A bad value ends as `tacdexgrasp run: error: --seed: must be an integer >= 0 and
<= 4294967295, got '-1'` and exit status 2, before anything starts.
"""

from __future__ import annotations

import argparse
import math

SEED_MAX = 2**32 - 1
"""Largest seed (numpy's SeedSequence takes any non-negative integer; 32 bits are plenty)."""

PORT_HELP = "1-65535, or 0 for any free port; a busy port is an error"


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, `PROG: error: MESSAGE` (exit status 2),
    without the usage block (`--help` still shows it)."""

    def error(self, message: str):
        message = " ".join(message.split())
        if message.startswith("argument "):  # "argument --seed: ..." -> "--seed: ..."
            message = message[len("argument "):]
        self.exit(2, f"{self.prog}: error: {message}\n")


def integer(low: int, high: int):
    """An argparse type: an integer in [low, high]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or not low <= value <= high:
            raise argparse.ArgumentTypeError(
                f"must be an integer >= {low} and <= {high}, got {text!r}"
            )
        return value

    return parse


def number(low: float = -math.inf, high: float = math.inf, low_open: bool = False,
           unit: str = ""):
    """An argparse type: a finite number in [low, high] ((low, high] with `low_open`), in
    `unit` (for the message)."""
    bounds = f"{'(' if low_open else '['}{low:g}, {high:g}]" + (f" {unit}" if unit else "")
    what = "a finite number" if math.isinf(low) and math.isinf(high) else f"a number in {bounds}"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        ok = math.isfinite(value) and value <= high and (value > low if low_open else value >= low)
        if not ok:
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
        return value

    return parse


def port(allow_any: bool = True):
    """An argparse type: a TCP/UDP port in 1-65535 (and 0, any free port, with
    `allow_any`)."""
    low = 0 if allow_any else 1

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or not low <= value <= 65535:
            valid = "1-65535, or 0 for any free port" if allow_any else "1-65535"
            raise argparse.ArgumentTypeError(f"must be a port {valid}, got {text!r}")
        return value

    return parse
