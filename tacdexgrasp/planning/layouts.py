"""Finger layouts along the object's side: which fingers oppose the thumb, and where.

The thumb sits on one side of the narrow axis, opposite the middle of the fingers; 2 or 3
fingers sit on the other side, spread along the long axis at the hand's finger spacing
(closer on short objects), all on the full-width part of the side profile. Lengths [m],
object coordinates of `ObjectEstimate.to_local`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tacdexgrasp.hand.leap_hand import PAD_SIZE
from tacdexgrasp.planning.options import FINGER_ORDER, PlannerOptions
from tacdexgrasp.planning.side_profile import SideProfile

FINGER_SPACING = 0.0455
"""Natural pad spacing along palm y [m]."""

MIN_SPACING = 0.024
"""Closest pad spacing along the long axis [m] (pads 20 mm wide)."""

MIN_ROUND_SPACING = 0.030
"""Closest pad spacing on a round section [m]: the pads, tangent to it, turn toward each
other, and their backs meet at 24 mm on a 35 mm radius."""


@dataclass(frozen=True)
class Layout:
    """Used non-thumb fingers, their long-axis targets [m] (before choosing the yaw sign)
    and the grasp's shift along the long axis [m]."""

    fingers: tuple[str, ...]
    s_targets: dict[str, float]
    off_center: float


THREE_FINGER_SPACING = 0.95 * FINGER_SPACING
"""Closest spacing of three fingers along a flat side [m]. Closer (the outer fingers turned
in, 30 mm) scored a little better but made the controller's grip run away on light objects
(sponge, thin card box: F_max/G 15-17 in simulation)."""

OVERHANG = 0.01
"""How far two pads together may reach past the ends of the side's full-width part [m]."""

WRAP_SPACING = 0.7
"""Spacing of three fingers wrapped around a round section, as a fraction of its radius (the
outer pads sit about 45 deg around the circle from the middle one)."""


def layouts(profile: SideProfile, options: PlannerOptions, radius: float = 0.0) -> list[Layout]:
    """Every layout that fits the profile: `options.fingers` if set, else three fingers
    (when the full-width part holds them THREE_FINGER_SPACING apart, or wrapped around a
    round section) and two (one on a side narrower than two pads). radius: of a round
    section [m] (0: not round)."""
    if options.fingers is not None:
        fingers = tuple(f for f in FINGER_ORDER if f in options.fingers)
        return [layout(profile, options, fingers, radius)]
    lo, hi = _full_width_span(profile)
    room = hi - lo
    out = []
    if room >= 2 * THREE_FINGER_SPACING or WRAP_SPACING * radius >= MIN_SPACING:
        out.append(layout(profile, options, FINGER_ORDER, radius))
    if radius > 0 or room + OVERHANG >= MIN_SPACING:
        out.append(layout(profile, options, FINGER_ORDER[:2], radius))
    else:  # a side narrower than two pads: one finger opposes the thumb
        out.append(layout(profile, options, FINGER_ORDER[:1], radius))
    return out


def layout(
    profile: SideProfile, options: PlannerOptions, fingers: tuple[str, ...], radius: float = 0.0
) -> Layout:
    """`fingers` spread along the full-width part, centred `options.off_center` (clamped; the
    pads close up to MIN_SPACING first to reach it, `_reaching_spacing`);
    on a round section of `radius` [m] two pads sit at least MIN_ROUND_SPACING apart and
    three wrap around it at WRAP_SPACING times the radius."""
    s_lo, s_hi = _full_width_span(profile)
    room = s_hi - s_lo
    n = len(fingers)
    least = MIN_ROUND_SPACING if radius > 0 else MIN_SPACING
    if radius > 0 and n > 2:
        s_lo, s_hi = -radius, radius  # around the circle: any s inside it
        spacing = min(FINGER_SPACING, WRAP_SPACING * radius)
    else:
        spacing = FINGER_SPACING if n == 1 else min(FINGER_SPACING, max(room / (n - 1), least))
    wanted = 0.0 if options.off_center is None else float(options.off_center)
    if options.off_center is not None and n > 1 and not (radius > 0 and n > 2):
        spacing = _reaching_spacing(spacing, least, n, wanted, s_lo, s_hi)
    span = spacing * (n - 1)
    lo, hi = s_lo + span / 2, s_hi - span / 2
    off = float(np.clip(wanted, lo, hi)) if hi >= lo else 0.5 * (s_lo + s_hi)
    positions = {f: off + spacing * ((n - 1) / 2 - i) for i, f in enumerate(fingers)}
    return Layout(fingers, positions, off)


def _reaching_spacing(
    spacing: float, least: float, n: int, wanted: float, s_lo: float, s_hi: float
) -> float:
    """The pad spacing [m] that lets `n` pads centred at `wanted` stay within [s_lo, s_hi]:
    `spacing`, closed up as far as `least` when the pads at it would reach past the span (a
    grasp shifted over a centre of mass far from the middle; with the thumb opposite the
    fingers' middle, closing them up is what lets the thumb get there)."""
    room = min(wanted - s_lo, s_hi - wanted)
    if room <= 0:
        return spacing
    return float(min(spacing, max(least, 2.0 * room / (n - 1))))


def _full_width_span(profile: SideProfile) -> tuple[float, float]:
    """(lo, hi) long-axis range [m] where a pad centre keeps the pad on the part of the side
    within 6 mm of the widest."""
    full = profile.hw >= profile.hw.max() - 0.006
    s_full = profile.s[full]
    margin = 0.5 * PAD_SIZE
    s_lo, s_hi = float(s_full.min()) + margin, float(s_full.max()) - margin
    if s_hi < s_lo:
        s_lo = s_hi = 0.5 * (s_lo + s_hi)
    return s_lo, s_hi
