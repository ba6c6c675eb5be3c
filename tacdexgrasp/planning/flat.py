"""Edge pinches of thin flat objects: the pads' lower halves on the edges, the hand tilted.

A pinch from above needs the object's top `flat_pad_clearance` + half a pad +
`flat_top_margin` above the table (18 mm): a pad centre lower than that puts its edge on
the table. A thinner object (a tool, a phone, a lid lying flat) is pinched on its edges
with the pads as low as the fingertips allow (their lowest point `table_clearance` +
`EDGE_GAP` up), their centres above the object's top, so each pad touches the edge with
its lower half; the hand may also lean (`EDGE_TILTS`, the palm up to `EDGE_MAX_TILT`) so
that the faces look up at the edges. The planned contacts sit in the middle of the overlap
of pad and edge (`Candidate.contact_z`), the pad centres out from it along the face, with
horizontal normals: the capacity is not credited with the lean (the gel's rim faces down).
Family "flat", kind "edge". Lengths [m], angles [rad].
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.leap_hand import PAD_SIZE
from tacdexgrasp.planning.candidates import Candidate, fingertip_reach, grasp_frames
from tacdexgrasp.planning.layouts import layouts
from tacdexgrasp.planning.object_estimate import ObjectEstimate
from tacdexgrasp.planning.options import PlannerOptions
from tacdexgrasp.planning.side_profile import side_profile

EDGE_MIN_TOP = 0.006
"""Thinnest object an edge pinch takes [m]: a pad's lower edge, `table_clearance` +
`EDGE_GAP` up, must still overlap the object's edge by a few millimetres."""

EDGE_MAX_TILT = 0.6
"""Largest roll/pitch of the palm for an edge pinch [rad] (a pinch: `max_tilt`)."""

EDGE_TILTS = (0.0, float(np.radians(10.0)))
"""Tilts of the pads' inward normals above the horizontal [rad]. A pad centred above the
object's top touches the edge with its lower half, where the simulated gel dome's surface
faces down and out (about 6 deg at 3 mm below its centre, 13 deg at 6 mm): leaning the pad
back makes up part of that, at the cost of a higher pad centre (its back reaches down)."""

EDGE_GAP = 0.003
"""Extra height [m] of the tilted fingertip's lowest point above `table_clearance`."""


def edge_candidates(est: ObjectEstimate, options: PlannerOptions) -> list[Candidate]:
    """Edge pinches (module doc), unscored: for an object whose top is at least EDGE_MIN_TOP
    and too low for a pinch from above; none when `options.families` leaves "flat" out."""
    top = float(est.extents[2])
    pinch_z = options.flat_pad_clearance + PAD_SIZE / 2
    if "flat" not in options.families or top >= pinch_z + options.flat_top_margin:
        return []
    if top < EDGE_MIN_TOP:
        return []
    out = []
    for frame, is_turned in grasp_frames(est, options):
        local = frame.to_local(frame.points)
        profile = side_profile(local, 0.5 * top, float(frame.extents[0]))
        cache: dict = {}
        hw = float(profile.hw.max())
        for tilt in EDGE_TILTS:
            end, depth = fingertip_reach()
            pad_z = options.table_clearance + EDGE_GAP + end * np.cos(tilt) + depth * np.sin(tilt)
            if pad_z - PAD_SIZE / 2 * np.cos(tilt) > top - 0.001:
                continue  # the pad's lower edge would not reach the object
            # the pad centre out from the edge so that its tilted face passes through it
            contact = 0.5 * (top + pad_z - PAD_SIZE / 2 * np.cos(tilt))
            scale = 1.0 + (pad_z - contact) * np.tan(tilt) / max(hw, 1e-3)
            for lay in layouts(profile, options, frame.radius):
                out.append(
                    Candidate(
                        kind="edge",
                        frame=frame,
                        turned=is_turned,
                        layout=lay,
                        height=pad_z,
                        tilt=tilt,
                        profile=profile,
                        scale=float(scale),
                        rank=int(is_turned),
                        family="flat",
                        contact_z=float(contact),
                        max_tilt=EDGE_MAX_TILT,
                        curve_cache=cache,
                    )
                )
    return out
