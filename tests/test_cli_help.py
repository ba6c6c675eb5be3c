"""Every `tacdexgrasp` subcommand and option says what it is for in `--help`; `run` prints a
readable summary without --json."""

from __future__ import annotations

import argparse

from app.cli import build_parser


def _parsers(parser: argparse.ArgumentParser, name: str = "tacdexgrasp"):
    """(command line, parser) of the parser and of every subparser below it."""
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for sub, child in action.choices.items():
                assert helps.get(sub), f"{name} {sub}: the subcommand has no help text"
                yield from _parsers(child, f"{name} {sub}")


def undescribed() -> list[str]:
    """Each option or positional argument, in any (sub)command, without a help text."""
    missing = []
    for name, parser in _parsers(build_parser()):
        for action in parser._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            if not action.help or action.help == argparse.SUPPRESS:
                what = "/".join(action.option_strings) or action.dest
                missing.append(f"{name} {what}")
    return missing


def test_every_option_and_subcommand_has_a_help_text():
    assert undescribed() == []


def test_perf_help_describes_each_benchmark():
    perf = dict(_parsers(build_parser()))["tacdexgrasp perf"]
    text = perf.format_help()
    for what in ("sim", "socp", "console", "record", "plan", "capacity"):
        assert f"{what}:" in text, (what, text)


def test_run_prints_a_short_summary_with_units():
    from app.run_summary import run_summary_lines

    summary = {
        "object": "bottle", "category": "elongated", "method": "robust", "success": False,
        "failure_reason": "dropped", "f_max_over_g": 1.92, "f_peak_contact_over_g": 0.96,
        "success_public": True, "failure_reason_public": "", "g_est_over_g": 1.04,
        "mu_est_over_mu": 0.71, "max_slip": 0.0123, "max_rotation_deg": 2.0, "lifted": True,
        "criteria": {"max_slip": 0.01, "max_rotation_deg": 10.0},
        "criteria_public": {"max_slip": 0.05, "max_rotation_deg": 15.0}, "mass": 0.1012,
        "friction": 0.78, "rig": "realistic",
        "rig_variation": {"seed": 3, "servos": {"gain": [1.0159508, 0.96]}, "mass": 0.1},
        "faults": [{"kind": "dead_pad", "finger": "index", "time": 5.5}], "set_down": False,
        "grip_capacity_over_g": 0.8,
    }
    lines = run_summary_lines(summary)
    text = "\n".join(lines)
    assert len(lines) <= 8 and max(len(line) for line in lines) <= 120, text
    head = "bottle (elongated) with robust on the realistic rig, seed 3: FAILED: dropped"
    assert lines[0] == head
    assert "slip 12.3 mm (limit 10 mm)" in text and "true mass 101 g" in text
    assert "no controller holds it" in text and "dead_pad (index) at 5.50 s" in text
    assert "1.0159508" not in text and "gain" not in text  # the variation only on request
    shown = "\n".join(run_summary_lines(summary, show_variation=True))
    assert "servos.gain: [1.016, 0.96]" in shown and "mass: 0.1" in shown


def test_the_force_tracking_plot_names_its_method():
    from types import SimpleNamespace

    from tacdexgrasp.evaluation.plots import force_tracking_title

    title = force_tracking_title("bottle", SimpleNamespace(method="robust", success=True))
    assert "robust" in title and "ok" in title
