"""What the recording draws besides the TickRecord fields (`mapping`): the static scene and
styles (built once per process), and per block of ticks the link frames, contact normals,
force arrows, friction cones (as line strips), normal force components and stage index."""

from __future__ import annotations

import functools

import numpy as np
import rerun as rr

from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.hand.leap_hand import URDF_PATH
from tacdexgrasp.recording import layout as L
from tacdexgrasp.recording.encoding import _col_major
from tacdexgrasp.recording.link_poses import _quat_xyzw, _urdf_visuals


@functools.cache
def _static_chunks(stage_names: tuple[str, ...]) -> list:
    """The static scene and styles as Rerun chunks, built once per process."""
    chunks = []
    for entity, archetype in _static_archetypes(stage_names):
        columns = [
            rr.ComponentColumn(b.component_descriptor(), b, lengths=[len(b.as_arrow_array())])
            for b in archetype.as_component_batches()
        ]
        chunks.append(rr.chunk.Chunk.from_columns(entity, [], columns))
    return chunks


def _static_archetypes(stage_names: tuple[str, ...]) -> list:
    """(entity, archetype) of the static scene and styles."""
    out = [
        (L.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP),
        (L.WORLD, rr.AnnotationContext([
            rr.AnnotationInfo(id=k, label=f, color=L.FINGER_COLORS[f])
            for k, f in enumerate(FINGERS)
        ])),
        (L.TABLE, rr.Boxes3D(centers=[[0.0, 0.0, -0.01]], half_sizes=[[0.4, 0.4, 0.01]],
                             colors=[(150, 120, 90, 255)], fill_mode="solid")),
    ]  # fmt: skip
    for link, visuals in _urdf_visuals(URDF_PATH).items():
        boxes = [v for v in visuals if v[0] == "box"]
        if boxes:
            out.append((f"{L.link_path(link)}/visual", rr.Boxes3D(
                centers=[b[2] for b in boxes], half_sizes=[np.asarray(b[1]) / 2 for b in boxes],
                quaternions=[rr.Quaternion(xyzw=_quat_xyzw(b[3])) for b in boxes],
                colors=[tuple(int(255 * c) for c in b[4]) for b in boxes], fill_mode="solid",
            )))  # fmt: skip
    out += [(entity, rr.SeriesLines(names=names)) for entity, names in L.SERIES_NAMES.items()]
    out += [
        (L.STAGE, rr.StateConfiguration(values=list(stage_names))),
        (L.CONTACTS, rr.Points3D.from_fields(radii=0.002)),
        (L.NORMALS, rr.Arrows3D.from_fields(radii=0.0005)),
        (L.ARROWS_MEASURED, rr.Arrows3D.from_fields(radii=0.0015)),
        (L.ARROWS_TARGET, rr.Arrows3D.from_fields(radii=0.0008)),
        (L.CONES, rr.LineStrips3D.from_fields(radii=0.0003)),
        (L.WRIST_TARGET, rr.Points3D.from_fields(radii=0.004, colors=[(255, 0, 255)])),
    ]
    return out


def draw_block(block, links, link_every: int) -> None:
    """Add to `block` (an `encoding.Block` of TickRecord fields, plus "stage_index") what is
    drawn from the fields but never read back; link frames every `link_every` ticks, from q
    through `links` (a `link_poses._LinkPoses`)."""
    enc, b, n = block.enc, block.buffers, block.n
    rows = np.flatnonzero((b["tick"].astype(np.int64) % link_every) == 0)
    link_counts = np.zeros(n, np.int32)
    link_counts[rows] = 1
    if len(rows):
        pos, rot = links.compute(b["q"][rows])
        for j, link in enumerate(links.links):
            entity = L.link_path(link)
            for component, values in (
                ("Transform3D:translation", pos[:, j]),
                ("Transform3D:mat3x3", _col_major(rot[:, j])),
            ):
                block.add(entity, component, enc.vectors(component, values, link_counts))
    # Arrows and cones, at the fingers in contact.
    mask = b["in_contact"] > 0.5
    counts = mask.sum(axis=1).astype(np.int32)
    fid = np.nonzero(mask)[1]
    p, nrm = b["contact_points"][mask], b["normals"][mask]
    tmask = mask & (b["has_target"] > 0.5)
    tcounts = tmask.sum(axis=1).astype(np.int32)
    arrows = (
        (L.NORMALS, p, nrm * L.NORMAL_LENGTH, fid, counts),
        (L.ARROWS_MEASURED, p, b["measured_forces"][mask] * L.ARROW_SCALE, fid, counts),
        (
            L.ARROWS_TARGET,
            b["contact_points"][tmask],
            b["target_forces"][tmask] * L.ARROW_SCALE,
            np.nonzero(tmask)[1],
            tcounts,
        ),
    )
    for entity, tips, vectors, ids, c in arrows:  # each arrow ends at its contact point
        block.add(entity, "Arrows3D:origins", enc.vectors("Arrows3D:origins", tips - vectors, c))
        block.add(entity, "Arrows3D:vectors", enc.vectors("Arrows3D:vectors", vectors, c))
        block.add(entity, "Arrows3D:class_ids", enc.class_ids("Arrows3D:class_ids", ids, c))
    mu = np.repeat(b["mu_est"], counts)
    points, strip_lengths = _cones(p, nrm, np.where(np.isfinite(mu), mu, 0.0))
    block.add(L.CONES, "LineStrips3D:strips", enc.strips(points, strip_lengths, counts * 5))
    block.add(
        L.CONES,
        "LineStrips3D:class_ids",
        enc.class_ids("LineStrips3D:class_ids", np.repeat(fid, 5), counts * 5),
    )
    # Derived series.
    normal_t = np.einsum("nij,nij->ni", b["target_forces"], b["normals"])
    normal_m = np.einsum("nij,nij->ni", b["measured_forces"], b["normals"])
    for k, f in enumerate(FINGERS):
        block.scalars(L.force_normal(f))[:] = np.stack([normal_t[:, k], normal_m[:, k]], 1)
    block.scalars(L.STAGE_INDEX)[:, 0] = b["stage_index"]


def _cones(
    points: np.ndarray, normals: np.ndarray, mu: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Friction cones as line strips: per contact its rim and 4 generators (5 strips).

    Apex at the contact, axis -n (out of the object), half-angle atan(mu) [rad].
    Returns points (m * (SEG + 1 + 8), 3) and the strip lengths (m * 5,).
    """
    m, seg = len(points), L.CONE_SEGMENTS
    lengths = np.tile(np.array([seg + 1, 2, 2, 2, 2], np.int32), m)
    if m == 0:
        return np.zeros((0, 3)), lengths
    n = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    a = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    h, r = L.CONE_HEIGHT, L.CONE_HEIGHT * mu
    center = points - n * h
    ang = np.linspace(0.0, 2 * np.pi, seg + 1)
    rim = center[:, None] + r[:, None, None] * (
        np.cos(ang)[None, :, None] * t1[:, None] + np.sin(ang)[None, :, None] * t2[:, None]
    )
    quarter = rim[:, [0, seg // 4, seg // 2, 3 * seg // 4]]
    gens = np.stack([np.repeat(points[:, None], 4, axis=1), quarter], axis=2)  # (m, 4, 2, 3)
    out = np.concatenate([rim, gens.reshape(m, 8, 3)], axis=1)
    return out.reshape(-1, 3), lengths
