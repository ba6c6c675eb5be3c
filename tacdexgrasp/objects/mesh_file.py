"""Mesh files of custom objects: read once with trimesh, scaled, centred, mass properties.

Both the object descriptions (`objects.spec`: a mesh object's extents and size checks) and the
scene builder (`sim.object_builder`: the mesh geom and its inertia) read meshes here, so that
neither imports the other. Every problem with a file (missing, unreadable, no triangles,
degenerate) is a ValueError naming the file.
"""

from __future__ import annotations

import contextlib
import warnings
from functools import lru_cache
from pathlib import Path
from typing import NamedTuple

import numpy as np


class MeshProps(NamedTuple):
    """A mesh scaled and centred on its bounding box (object frame, metres)."""

    vertices: np.ndarray
    """(N, 3) [m]."""
    extents: np.ndarray
    """(3,) full bounding-box extents [m]."""
    centroid: np.ndarray
    """(3,) centre of mass of the uniform solid [m]."""
    unit_inertia: np.ndarray
    """(3, 3) inertia about the centroid per kg of mass [m^2]."""
    faces: np.ndarray
    """(M, 3) vertex indices."""


def mesh_scale(size: tuple[float, ...]) -> tuple[float, float, float]:
    """Per-axis scale of a mesh object's `size`: (s,) scales all three axes."""
    return (size[0], size[0], size[0]) if len(size) == 1 else (size[0], size[1], size[2])


@lru_cache(maxsize=16)
def mesh_props(path: str | None, scale: tuple[float, float, float]) -> MeshProps:
    """The mesh in file `path` scaled by `scale`, centred on its bounding box. Mass
    properties come from the mesh if it is watertight, else from its convex hull.

    Raises ValueError naming the file if it is missing or trimesh cannot make a solid of it.
    """
    if path is None or not Path(path).is_file():
        raise ValueError(f"object field 'mesh_path' points to {path!r}, which does not exist")
    import trimesh

    try:
        with _quiet():
            mesh = trimesh.load(path, force="mesh")
    except Exception as exc:  # trimesh raises many kinds (format, parse, missing loader)
        raise ValueError(
            f"object field 'mesh_path': trimesh cannot read {path!r} ({_one_line(exc)})"
        ) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"object field 'mesh_path': {path!r} holds no triangle mesh")
    try:
        with _quiet():
            return _props(mesh, scale, path)
    except ValueError:
        raise
    except Exception as exc:  # e.g. Qhull on a flat or degenerate mesh
        raise ValueError(
            f"object field 'mesh_path': {path!r} is not a usable solid ({_one_line(exc)})"
        ) from None


@contextlib.contextmanager
def _quiet():
    """numpy's and trimesh's warnings off (a flat mesh divides by its zero volume): the error
    that follows says what is wrong, in one line."""
    import logging

    log = logging.getLogger("trimesh")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            yield
    finally:
        log.setLevel(level)


def _props(mesh, scale, path) -> MeshProps:
    """MeshProps of a loaded trimesh (see `mesh_props`)."""
    import trimesh

    verts = np.asarray(mesh.vertices, dtype=float) * np.asarray(scale)
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    verts = verts - 0.5 * (lo + hi)
    mesh = trimesh.Trimesh(verts, mesh.faces, process=True)
    solid = mesh if mesh.is_watertight and mesh.volume > 0 else mesh.convex_hull
    inertia = np.asarray(solid.moment_inertia) / solid.mass
    centroid = np.asarray(solid.center_mass)
    if not (np.all(np.isfinite(inertia)) and np.all(np.isfinite(centroid)) and solid.mass > 0):
        raise ValueError(f"object field 'mesh_path': {path!r} encloses no volume")
    return MeshProps(np.asarray(mesh.vertices), hi - lo, centroid, inertia, np.asarray(mesh.faces))


def _one_line(exc: Exception) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 200 else text[:197] + "..."
