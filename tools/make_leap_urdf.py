"""Write tacdexgrasp/assets/leap_hand.urdf, the hand's single description file.

The joint tree (origins, axes, limits) and masses come from the public LEAP Hand facts in
shared/reference/leap_hand.md. Link geometry is primitive: boxes laid out along each finger
at q = 0 in the palm frame, converted into each link's frame, plus a 20 x 20 mm Tac3D-style
pad on a fixed child link of every fingertip (its frame is the sensor frame: z out of the pad).

Run:  python tools/make_leap_urdf.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

PI = np.pi
OUT = Path(__file__).resolve().parents[1] / "tacdexgrasp" / "assets" / "leap_hand.urdf"

EFFORT = 0.95  # [N*m] URDF effort limit
VELOCITY = 8.48  # [rad/s]
PAD_SIZE = 0.020  # [m] sensing area edge
PAD_THICKNESS = 0.006  # [m]
PAD_MASS = 0.005  # [kg]

# (joint name, parent, child, origin xyz, origin rpy, (lower, upper))
FINGER_MCP_ORIGIN = {"index": 0.02306, "middle": -0.02239, "ring": -0.06784}
FINGER_Y_CENTRE = {"index": 0.0077, "middle": 0.0077 - 0.04545, "ring": 0.0077 - 0.0909}


def finger_chain(f: str):
    return [
        (
            f"{f}_mcp_flex",
            "palm",
            f"{f}_mcp",
            (-0.00710, FINGER_MCP_ORIGIN[f], -0.01872),
            (PI / 2, PI / 2, 0),
            (-0.314, 2.23),
        ),
        (
            f"{f}_mcp_abd",
            f"{f}_mcp",
            f"{f}_proximal",
            (-0.0122, 0.0381, 0.0145),
            (-PI / 2, 0, PI / 2),
            (-1.047, 1.047),
        ),
        (
            f"{f}_pip",
            f"{f}_proximal",
            f"{f}_middle",
            (0.015, 0.0143, -0.013),
            (PI / 2, -PI / 2, 0),
            (-0.506, 1.885),
        ),
        (f"{f}_dip", f"{f}_middle", f"{f}_tip", (0, -0.0361, 0.0002), (0, 0, 0), (-0.366, 2.042)),
    ]


THUMB_CHAIN = [
    (
        "thumb_base",
        "palm",
        "thumb_base_link",
        (-0.06940, -0.00124, -0.02162),
        (0, PI / 2, 0),
        (-0.349, 2.094),
    ),
    (
        "thumb_mcp",
        "thumb_base_link",
        "thumb_proximal",
        (0, 0.0143, -0.013),
        (PI / 2, -PI / 2, 0),
        (-0.47, 2.443),
    ),
    (
        "thumb_pip",
        "thumb_proximal",
        "thumb_middle",
        (0, 0.0145, -0.017),
        (-PI / 2, 0, 0),
        (-1.20, 1.90),
    ),
    ("thumb_dip", "thumb_middle", "thumb_tip", (0, 0.0466, 0.0002), (0, 0, PI), (-1.34, 1.88)),
]

MASSES = {"finger": (0.044, 0.032, 0.037, 0.016), "thumb": (0.032, 0.003, 0.038, 0.049)}


def finger_boxes(f: str):
    """Boxes (link, lo corner, hi corner) in the palm frame at q = 0 [m]."""
    y = FINGER_Y_CENTRE[f]
    z = -0.0195
    pad_face = z - 0.010
    return [
        (f"{f}_mcp", (-0.010, y - 0.010, pad_face + 0.003), (0.030, y + 0.010, z + 0.011)),
        (f"{f}_proximal", (0.030, y - 0.009, pad_face + 0.004), (0.046, y + 0.009, z + 0.009)),
        (f"{f}_middle", (0.046, y - 0.009, pad_face + 0.005), (0.083, y + 0.009, z + 0.008)),
        (f"{f}_tip", (0.084, y - 0.009, pad_face + PAD_THICKNESS), (0.146, y + 0.009, z + 0.008)),
    ]


THUMB_X = -0.0824
THUMB_Z = -0.0219
THUMB_PAD_PLANE = THUMB_X + 0.010  # pad surface, facing palm +x at q = 0
THUMB_BOXES = [
    ("thumb_base_link", (-0.088, -0.004, -0.032), (-0.064, 0.013, -0.012)),
    (
        "thumb_proximal",
        (THUMB_X - 0.008, 0.013, THUMB_Z - 0.009),
        (THUMB_X + 0.007, 0.031, THUMB_Z + 0.009),
    ),
    (
        "thumb_middle",
        (THUMB_X - 0.008, 0.031, THUMB_Z - 0.009),
        (THUMB_X + 0.005, 0.077, THUMB_Z + 0.009),
    ),
    (
        "thumb_tip",
        (THUMB_X - 0.008, 0.078, THUMB_Z - 0.009),
        (THUMB_PAD_PLANE - PAD_THICKNESS, 0.152, THUMB_Z + 0.009),
    ),
]

PALM_BOX = ((-0.100, -0.095, -0.030), (-0.008, 0.030, 0.012))
PALM_MASS = 0.237

# Pad surface centre and sensor axes in the tip link frame (see leap_hand.md):
# normal (sensor z) = tip -x, sensor x = along the finger (tip -y), sensor y = tip z.
PAD_ORIGIN = {"finger": (-0.010, -0.055, 0.015), "thumb": (-0.010, -0.067, -0.015)}
PAD_ROTATION = np.column_stack(([0, -1, 0], [0, 0, 1], [-1, 0, 0])).astype(float)


def transform(xyz, rpy) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
    T[:3, 3] = xyz
    return T


def fmt(v) -> str:
    return " ".join(f"{x:.6g}" for x in v)


def box_inertia(mass: float, size) -> tuple[float, float, float]:
    a, b, c = size
    return (mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12, mass * (a * a + b * b) / 12)


def link_xml(name: str, mass: float, boxes_local, rgba: str) -> str:
    """A link with boxes given in its own frame as (centre, size); inertia of their union."""
    centre = np.mean([c for c, _ in boxes_local], axis=0)
    volumes = np.array([np.prod(s) for _, s in boxes_local])
    inertia = np.zeros(3)
    for (c, s), v in zip(boxes_local, volumes, strict=True):
        m = mass * v / volumes.sum()
        inertia += np.array(box_inertia(m, s)) + m * (np.sum((c - centre) ** 2) - (c - centre) ** 2)
    geo = ""
    for c, s in boxes_local:
        box = f'<geometry><box size="{fmt(s)}"/></geometry>'
        geo += (
            f'    <visual><origin xyz="{fmt(c)}" rpy="0 0 0"/>{box}'
            f'<material name="{name}_mat"><color rgba="{rgba}"/></material></visual>\n'
            f'    <collision><origin xyz="{fmt(c)}" rpy="0 0 0"/>{box}</collision>\n'
        )
    return (
        f'  <link name="{name}">\n'
        f'    <inertial><origin xyz="{fmt(centre)}" rpy="0 0 0"/><mass value="{mass}"/>'
        f'<inertia ixx="{inertia[0]:.4e}" ixy="0" ixz="0" iyy="{inertia[1]:.4e}" iyz="0" '
        f'izz="{inertia[2]:.4e}"/></inertial>\n{geo}  </link>\n'
    )


def palm_box_to_link(T_palm_link: np.ndarray, lo, hi):
    """Convert an axis-aligned palm-frame box into the link frame (rotations are signed
    permutations at q = 0, so the box stays axis-aligned)."""
    lo, hi = np.asarray(lo), np.asarray(hi)
    inv = np.linalg.inv(T_palm_link)
    centre = inv[:3, :3] @ ((lo + hi) / 2) + inv[:3, 3]
    size = np.abs(inv[:3, :3] @ (hi - lo))
    return centre, size


def main() -> None:
    parts = ['<?xml version="1.0"?>\n<robot name="leap_hand_tac3d">\n']
    lo, hi = map(np.asarray, PALM_BOX)
    parts.append(link_xml("palm", PALM_MASS, [((lo + hi) / 2, hi - lo)], "0.2 0.2 0.22 1"))
    joints = []
    chains = [(f, finger_chain(f), finger_boxes(f), "finger") for f in ("index", "middle", "ring")]
    chains.append(("thumb", THUMB_CHAIN, THUMB_BOXES, "thumb"))
    for finger, chain, boxes, kind in chains:
        T = np.eye(4)
        for (jname, parent, child, xyz, rpy, (low, up)), mass in zip(
            chain, MASSES[kind], strict=True
        ):
            T = T @ transform(xyz, rpy)
            local = [palm_box_to_link(T, b_lo, b_hi) for link, b_lo, b_hi in boxes if link == child]
            parts.append(link_xml(child, mass, local, "0.12 0.12 0.12 1"))
            joints.append(
                f'  <joint name="{jname}" type="revolute">\n'
                f'    <parent link="{parent}"/><child link="{child}"/>\n'
                f'    <origin xyz="{fmt(xyz)}" rpy="{fmt(rpy)}"/><axis xyz="0 0 -1"/>\n'
                f'    <limit lower="{low}" upper="{up}" effort="{EFFORT}" velocity="{VELOCITY}"/>\n'
                "  </joint>\n"
            )
        tip = chain[-1][2]
        pad = f"{finger}_pad"
        pad_rpy = Rotation.from_matrix(PAD_ROTATION).as_euler("xyz")
        size = (PAD_SIZE, PAD_SIZE, PAD_THICKNESS)
        parts.append(
            link_xml(pad, PAD_MASS, [((0, 0, -PAD_THICKNESS / 2), size)], "0.85 0.55 0.15 1")
        )
        joints.append(
            f'  <joint name="{pad}_mount" type="fixed">\n'
            f'    <parent link="{tip}"/><child link="{pad}"/>\n'
            f'    <origin xyz="{fmt(PAD_ORIGIN[kind])}" rpy="{fmt(pad_rpy)}"/>\n'
            "  </joint>\n"
        )
    parts.extend(joints)
    parts.append("</robot>\n")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("".join(parts))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
