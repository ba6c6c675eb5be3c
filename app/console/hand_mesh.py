"""The hand as the console draws it: the URDF's own link geometry, with rounded edges and
colours an operator can read the fingers' posture from.

The LEAP hand's URDF (`tacdexgrasp/assets/leap_hand.urdf`) describes every link by a box
(its visual geometry, in metres); drawn as they are, near-black, the fingers merge into one
dark shape. `hand_urdf()` loads the URDF with yourdfpy and replaces each box by a rounded
box of the same extents and pose (`rounded_box`, a trimesh mesh with smooth normals, so the
viewer shades it), coloured by the link's role: the palm, the finger links, and the
fingertip pads (where the Tac3D sensors sit) in a colour of their own. Nothing is
downloaded; the kinematics are the URDF's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

PALM_RGB = (110, 118, 132)
LINK_RGB = (205, 208, 214)
PAD_RGB = (20, 150, 160)
"""Colours [0-255] of the palm, the finger links and the fingertip pads (teal: none of the
cone palette's green-yellow-red, nor an arrow colour)."""

ROUNDING = 0.35
"""Edge radius of a link as a fraction of its smallest half-extent."""

SAMPLES = 4
"""Grid lines across each rounded edge (more: smoother, more triangles)."""


def rounded_box(extents, radius: float | None = None, samples: int = SAMPLES) -> trimesh.Trimesh:
    """A box of `extents` (x, y, z) [m], centred at the origin, with edges and corners
    rounded to `radius` [m] (default ROUNDING of the smallest half-extent)."""
    half = np.asarray(extents, float) / 2.0
    if radius is None:
        radius = ROUNDING * float(half.min())
    r = float(np.clip(radius, 1e-6, half.min() * 0.999))
    # per axis: grid values across the rounded band at each end, none across the flat part
    axis_values = [
        np.concatenate([np.linspace(-h, -h + r, samples), np.linspace(h - r, h, samples)])
        for h in half
    ]
    vertices, faces = [], []
    for axis in range(3):
        u_axis, v_axis = [a for a in range(3) if a != axis]
        for sign in (-1.0, 1.0):
            uu, vv = np.meshgrid(axis_values[u_axis], axis_values[v_axis], indexing="ij")
            q = np.zeros(uu.shape + (3,))
            q[..., axis] = sign * half[axis]
            q[..., u_axis], q[..., v_axis] = uu, vv
            core = np.clip(q, -(half - r), half - r)
            d = q - core
            n = np.linalg.norm(d, axis=-1, keepdims=True)
            p = core + r * d / np.maximum(n, 1e-12)
            nu, nv = uu.shape
            base = sum(len(v) for v in vertices)
            vertices.append(p.reshape(-1, 3))
            idx = base + np.arange(nu * nv).reshape(nu, nv)
            a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
            c, d_ = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
            faces.append(np.stack([a, b, c], 1))
            faces.append(np.stack([a, c, d_], 1))
    points, tris = np.concatenate(vertices), np.concatenate(faces)
    # the shape is convex around the origin: turn every triangle to face outwards
    corners = points[tris]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    inward = np.einsum("ij,ij->i", normal, corners.mean(axis=1)) < 0
    tris[inward] = tris[inward][:, ::-1]
    mesh = trimesh.Trimesh(points, tris, process=True)  # merges the faces' shared edges
    mesh.update_faces(mesh.nondegenerate_faces())
    return mesh


def link_rgb(link: str) -> tuple[int, int, int]:
    """The colour of a link by its role (palm, pad, or another finger link)."""
    if link == "palm":
        return PALM_RGB
    if link.endswith("_pad"):
        return PAD_RGB
    return LINK_RGB


def hand_urdf(urdf_path: Path):
    """The URDF loaded with yourdfpy, each link's box replaced by a coloured rounded box (for
    `viser.extras.ViserUrdf`)."""
    import yourdfpy

    urdf = yourdfpy.URDF.load(urdf_path, build_scene_graph=True, load_meshes=True)
    scene = urdf.scene
    parents = scene.graph.transforms.parents
    for name, geometry in list(scene.geometry.items()):
        extents = np.asarray(geometry.extents, float)
        offset = geometry.bounds.mean(axis=0)
        mesh = rounded_box(extents)
        mesh.apply_translation(offset)
        rgba = np.array([*link_rgb(parents.get(name, "")), 255], np.uint8)
        mesh.visual = trimesh.visual.ColorVisuals(
            mesh, vertex_colors=np.tile(rgba, (len(mesh.vertices), 1))
        )
        scene.geometry[name] = mesh
    return urdf
