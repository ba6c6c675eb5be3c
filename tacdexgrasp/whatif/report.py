"""The what-if's summary as plain text (what `tacdexgrasp whatif` prints)."""

from __future__ import annotations

import math


def _n(value: float, unit: str = "N") -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.3f} {unit}"


def summary_text(result) -> str:
    """Lines: the recording, the parameters changed, peak summed force and cone margin,
    recorded vs what-if, and the limits (a `WhatIfResult`)."""
    c = result.comparison
    weight = c.weight_n
    ratio = (lambda f: f" ({f / weight:.2f} x weight)") if math.isfinite(weight) else (lambda f: "")
    lines = [
        f"what-if on {c.recording}: {c.ticks} ticks, {c.duration_s:.1f} s, "
        f"{c.compared} transport ticks compared",
        *([f"  notice: {c.incomplete}"] if c.incomplete else []),
        f"  method: {c.method_recorded}" + (
            f" (what-if: {c.method_whatif})" if c.method_whatif != c.method_recorded else ""
        ),
    ]
    if c.changed:
        changes = ", ".join(f"{k} {a} -> {b}" for k, (a, b) in c.changed.items())
        lines.append(f"  parameters changed: {changes}")
    else:
        lines.append("  parameters: as recorded")
    lines += [
        f"  weight: {_n(weight)}",
        f"  peak summed target force: recorded {_n(c.peak_recorded_n)}{ratio(c.peak_recorded_n)}"
        f" at {c.peak_recorded_at_s:.2f} s; what-if {_n(c.peak_whatif_n)}"
        f"{ratio(c.peak_whatif_n)} at {c.peak_whatif_at_s:.2f} s; change {_n(c.peak_change_n)}",
        f"  peak summed measured force (recorded): {_n(c.peak_measured_n)}",
        f"  least friction-cone margin (mu {c.cone_mu}): recorded {_n(c.margin_recorded_n)}, "
        f"what-if {_n(c.margin_whatif_n)}; change {_n(c.margin_change_n)}",
        f"  targets outside the recorded contact's cone: recorded {c.outside_recorded}, "
        f"what-if {c.outside_whatif}"
        + (f" (first at {c.first_outside_whatif_s:.2f} s)" if c.outside_whatif else ""),
        f"  largest change of a finger's target: {_n(c.max_target_change_n)}; what-if "
        f"allocator failures: {c.held_whatif}",
        f"  replay: {c.replay_s:.3f} s for {c.ticks} ticks (read {result.load_s:.3f} s)",
    ]
    if result.faithfulness_n is not None:
        lines.append(
            "  faithfulness: a replay with the recorded parameters reproduces the recorded "
            f"targets to {result.faithfulness_n:.3g} N"
        )
    lines += [f"  note: {note}" for note in c.notes]
    lines += [f"  limit: {limit}" for limit in c.limits]
    return "\n".join(lines)
