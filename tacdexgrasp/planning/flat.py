"""Edge pinches of thin flat objects: the pads' lower halves on the edges, the hand tilted.

A pinch from above needs the object's top `flat_pad_clearance` + half a pad +
`flat_top_margin` above the table (18 mm): a pad centre lower than that puts its edge on
the table. A thinner object (a tool, a phone, a lid lying flat) is pinched on its edges
with the pad centres at that lowest height, above the object's top, so the lower part of
each pad touches the edge; the palm may tilt further than for a pinch (`EDGE_MAX_TILT`)
so that the fingers come in at a slant over the far edge. The planned contacts sit at the
edge's middle height (`Candidate.contact_z`), where the force acts. Family "flat", kind
"edge". Lengths [m], angles [rad].
"""

from __future__ import annotations

from tacdexgrasp.leap_hand import PAD_SIZE
from tacdexgrasp.planning.candidates import Candidate, grasp_frames
from tacdexgrasp.planning.layouts import layouts
from tacdexgrasp.planning.object_estimate import ObjectEstimate
from tacdexgrasp.planning.options import PlannerOptions
from tacdexgrasp.planning.side_profile import side_profile

EDGE_MIN_TOP = 0.006
"""Thinnest object an edge pinch takes [m]: a pad's lower edge `flat_pad_clearance` up
must still overlap the object's edge by a millimetre."""

EDGE_MAX_TILT = 0.6
"""Largest roll/pitch of the palm for an edge pinch [rad] (a pinch: `max_tilt`)."""


def edge_candidates(est: ObjectEstimate, options: PlannerOptions) -> list[Candidate]:
    """Edge pinches (module doc), unscored: for an object whose top is at least EDGE_MIN_TOP
    and too low for a pinch from above; none when `options.families` leaves "flat" out."""
    top = float(est.extents[2])
    pad_z = options.flat_pad_clearance + PAD_SIZE / 2
    if "flat" not in options.families or top >= pad_z + options.flat_top_margin:
        return []
    if top < max(EDGE_MIN_TOP, options.flat_pad_clearance + 0.001):
        return []
    out = []
    for frame, is_turned in grasp_frames(est, options):
        local = frame.to_local(frame.points)
        profile = side_profile(local, 0.5 * top, float(frame.extents[0]))
        cache: dict = {}
        for lay in layouts(profile, options, frame.radius):
            out.append(
                Candidate(
                    kind="edge",
                    frame=frame,
                    turned=is_turned,
                    layout=lay,
                    height=pad_z,
                    tilt=0.0,
                    profile=profile,
                    scale=1.0,
                    rank=int(is_turned),
                    family="flat",
                    contact_z=0.5 * top,
                    max_tilt=EDGE_MAX_TILT,
                    curve_cache=cache,
                )
            )
    return out
