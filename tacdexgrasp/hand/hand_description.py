"""The hand's URDF read once: every link's visual and collision shapes in its link frame.

`hand_links()` parses `leap_hand.URDF_PATH` (or another URDF) the first time it is asked and
returns the same immutable tuple afterwards. The planner's collision points
(`planning.collision`) and the recorder's link visuals (`recording.link_poses`) both come
from it. Pinocchio (`kinematics.py`) and MuJoCo (`sim/scene.py`) load the file through their
own parsers. Only box, cylinder and sphere geometry is read (the LEAP URDF has no meshes).
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from tacdexgrasp.hand.leap_hand import URDF_PATH

SHAPE_KINDS: tuple[str, ...] = ("box", "cylinder", "sphere")
"""URDF geometry elements that are read; others are skipped."""


@dataclass(frozen=True)
class Shape:
    """One box, cylinder or sphere of a link, placed in the link frame.

    kind: one of SHAPE_KINDS; size: box (x, y, z) full extents, cylinder (radius, length),
    sphere (radius,) [m]; xyz: origin of the shape in the link frame [m]; rpy: its URDF
    roll, pitch, yaw (extrinsic X, Y, Z) [rad]; rgba: the material colour (0-1), None when
    the element names none (always None for collisions).
    """

    kind: str
    size: tuple[float, ...]
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    rgba: tuple[float, ...] | None = None


@dataclass(frozen=True)
class HandLink:
    """A URDF link: its name and shapes, in the file's order."""

    name: str
    visuals: tuple[Shape, ...]
    collisions: tuple[Shape, ...]


def hand_links(urdf_path: str | Path = URDF_PATH) -> tuple[HandLink, ...]:
    """Every link of the URDF in file order; parsed once per file, then cached."""
    return _parse(Path(urdf_path).resolve())


@functools.cache
def _parse(path: Path) -> tuple[HandLink, ...]:
    links = []
    for link in ET.parse(path).getroot().iter("link"):
        links.append(
            HandLink(
                link.get("name"),
                tuple(s for e in link.iter("visual") if (s := _shape(e)) is not None),
                tuple(s for e in link.iter("collision") if (s := _shape(e)) is not None),
            )
        )
    return tuple(links)


def _numbers(text: str) -> tuple[float, ...]:
    return tuple(float(v) for v in text.split())


def _shape(element: ET.Element) -> Shape | None:
    """The first box/cylinder/sphere of a <visual> or <collision>; None when it has none."""
    geometry = element.find("geometry")
    if geometry is None:
        return None
    for kind in SHAPE_KINDS:
        g = geometry.find(kind)
        if g is None:
            continue
        if kind == "box":
            size = _numbers(g.get("size"))
        elif kind == "cylinder":
            size = (float(g.get("radius")), float(g.get("length")))
        else:
            size = (float(g.get("radius")),)
        origin = element.find("origin")
        xyz = _numbers(origin.get("xyz", "0 0 0")) if origin is not None else (0.0, 0.0, 0.0)
        rpy = _numbers(origin.get("rpy", "0 0 0")) if origin is not None else (0.0, 0.0, 0.0)
        color = element.find("material/color")
        rgba = _numbers(color.get("rgba")) if color is not None else None
        return Shape(kind, size, xyz, rpy, rgba)
    return None
