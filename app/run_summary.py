"""What `tacdexgrasp run` prints without --json: a few lines with units, read cold.

The episode's summary (`EpisodeResult.summary()`, the dict --json prints) becomes: the
outcome, the grip, the motion in the hand against the limits, the estimates against the
truth, the public protocol's reading, the faults and the rig. What the seed drew for the rig
(`rig_variation`, dozens of numbers) is printed only with --show-variation.
"""

from __future__ import annotations

import math


def _num(value, fmt: str = ".2f") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return format(value, fmt)


def run_summary_lines(s: dict, show_variation: bool = False) -> list[str]:
    """The lines for one episode's summary dict `s` (see module doc)."""
    outcome = "SUCCESS" if s["success"] else f"FAILED: {s['failure_reason'] or 'unknown'}"
    if s.get("set_down"):
        outcome += " (sensing lost: the object was set down, not dropped)"
    seed = s.get("rig_variation", {}).get("seed", "?")
    crit, public = s["criteria"], s["criteria_public"]
    capacity = s.get("grip_capacity_over_g")
    capacity = float("nan") if capacity is None else float(capacity)
    lines = [
        f"{s['object']} ({s['category']}) with {s['method']} on the {s['rig'] or '?'} rig, "
        f"seed {seed}: {outcome}",
        f"  grip      F_max/G {_num(s['f_max_over_g'])} (peak contact "
        f"{_num(s['f_peak_contact_over_g'])}); grasp capacity {_num(capacity)} x the weight"
        + (": no controller holds it" if capacity < 1.0 else "")
        + (f"; grasp family {s['grasp_family']}" if s.get("grasp_family") else ""),
        f"  in hand   slip {_num(s['max_slip'] * 1e3, '.1f')} mm (limit "
        f"{crit['max_slip'] * 1e3:.0f} mm), rotation {_num(s['max_rotation_deg'], '.1f')} deg "
        f"(limit {crit['max_rotation_deg']:.0f} deg); "
        + ("lifted" if s["lifted"] else "not lifted"),
        f"  estimates G~/G {_num(s['g_est_over_g'])}, mu~/mu {_num(s['mu_est_over_mu'])} "
        f"(true mass {s['mass'] * 1e3:.0f} g, friction {s['friction']:.2f})",
        f"  public    (slip < {public['max_slip'] * 1e3:.0f} mm, rotation < "
        f"{public['max_rotation_deg']:.0f} deg): "
        + ("success" if s["success_public"] else f"failed: {s['failure_reason_public']}"),
    ]
    faults = s.get("faults") or []
    if faults:
        named = ", ".join(
            f"{f.get('kind', '?')}"
            + (f" ({f['finger']})" if f.get("finger") else "")
            + (f" at {f['time']:.2f} s" if isinstance(f.get("time"), float) else "")
            for f in faults
        )
        lines.append(f"  faults    {len(faults)}: {named}")
    else:
        lines.append("  faults    none")
    variation = s.get("rig_variation") or {}
    if show_variation:
        lines.append("  rig variation drawn for this seed:")
        lines += [f"    {key}: {value}" for key, value in _flatten(variation)]
    elif variation:
        count = sum(1 for _ in _flatten(variation))
        lines.append(f"  rig       {count} values drawn for seed {seed} (--show-variation)")
    return lines


def _flatten(d: dict, prefix: str = ""):
    """(dotted key, value text) for each leaf of a nested dict; lists of numbers rounded to
    4 significant digits."""
    for key, value in d.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            yield from _flatten(value, name + ".")
        elif isinstance(value, (list, tuple)):
            yield name, "[" + ", ".join(_short(v) for v in value) + "]"
        else:
            yield name, _short(value)


def _short(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_short(v) for v in value) + "]"
    return str(value)
