"""Low edge pinches of flat objects: the pads as low as the fingertips allow.

A pinch from above puts a pad centre at least `flat_pad_clearance` + half a pad up and
`flat_top_margin` below the object's top, so it needs a top 18 mm up. A flatter object (a
lid, a case, a tablet lying flat) is pinched on its edges with the pads lower: each
fingertip's lowest point `table_clearance` + `EDGE_GAP` above the table, the pad centre
(the gel dome's pole, where it presses) still `EDGE_POLE_MARGIN` below the top. The palm
may lean further than for a pinch (`EDGE_MAX_TILT`). Lower than that the pad's pole is above the
top and it touches with its rim, which faces down and out: the simulated hand then does
not lift the object (a 10 mm tool, 0/3), so the planner reports it too small. Family
"flat", kind "edge". Lengths [m], angles [rad].
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.hand.leap_hand import PAD_SIZE
from tacdexgrasp.planning.candidates import Candidate, fingertip_reach, grasp_frames
from tacdexgrasp.planning.layouts import layouts
from tacdexgrasp.planning.object_estimate import ObjectEstimate
from tacdexgrasp.planning.options import PlannerOptions
from tacdexgrasp.planning.side_profile import side_profile

EDGE_MAX_TILT = 0.6
"""Largest roll/pitch of the palm for an edge pinch [rad] (a pinch: `max_tilt`)."""

EDGE_TILTS = (0.0,)
"""Tilts of the pads' inward normals above the horizontal [rad]. Only level pads: a pad
leaning back touches a vertical edge with its dome below the pole, where the normal is
horizontal again, so the lean would be credited with a lift it does not give."""

EDGE_GAP = 0.002
"""Extra height [m] of the fingertip's lowest point above `table_clearance`."""

EDGE_POLE_MARGIN = 0.003
"""How far below the estimated top a pad centre must stay [m] (the simulated camera's
mixed pixels at a box's top edges put the cloud's top 2-3 mm above the true one)."""


def edge_candidates(est: ObjectEstimate, options: PlannerOptions) -> list[Candidate]:
    """Edge pinches (module doc), unscored, for an object too low for a pinch from above;
    none when `options.families` leaves "flat" out."""
    top = float(est.extents[2])
    pinch_z = options.flat_pad_clearance + PAD_SIZE / 2
    if "flat" not in options.families or top >= pinch_z + options.flat_top_margin:
        return []
    end, depth = fingertip_reach()
    out = []
    for frame, is_turned in grasp_frames(est, options):
        local = frame.to_local(frame.points)
        for tilt in EDGE_TILTS:
            cache: dict = {}
            pad_z = options.table_clearance + EDGE_GAP + end * np.cos(tilt) + depth * np.sin(tilt)
            if pad_z > top - EDGE_POLE_MARGIN:
                continue
            profile = side_profile(local, pad_z, float(frame.extents[0]))
            for lay in layouts(profile, options, frame.radius):
                out.append(
                    Candidate(
                        kind="edge",
                        frame=frame,
                        turned=is_turned,
                        layout=lay,
                        height=float(pad_z),
                        tilt=tilt,
                        profile=profile,
                        scale=1.0,
                        rank=int(is_turned),
                        family="flat",
                        max_tilt=EDGE_MAX_TILT,
                        curve_cache=cache,
                    )
                )
    return out
