"""Contact state: one fingertip contact expressed in the world frame."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tacdexgrasp.control.once import once


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a0, a1, a2 = a.tolist() if isinstance(a, np.ndarray) else a
    b0, b1, b2 = b.tolist() if isinstance(b, np.ndarray) else b
    # the same products and differences in Python floats (IEEE doubles, as numpy's)
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


_X = (1.0, 0.0, 0.0)
_Y = (0.0, 1.0, 0.0)


def tangent_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangents (d, c) with normal = d x c, for a unit `normal`."""
    n = np.asarray(normal, dtype=float)
    helper = _X if abs(float(n[0])) < 0.9 else _Y
    d = _cross(helper, n)
    d /= np.sqrt(d @ d)
    return d, _cross(n, d)


def contact_frames(directions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit normals n and tangents (d, c), each (k, 3), of k normal directions (k, 3): per
    row n = v / |v| (as `v / np.linalg.norm(v)`) and `tangent_basis(n)`, with the same
    products, sums, roots and divisions in Python floats (IEEE doubles, as numpy's: the same
    bits; for a few rows cheaper than numpy's calls)."""
    ns, ds, cs = [], [], []
    for v0, v1, v2 in directions.tolist():
        size = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        n0, n1, n2 = v0 / size, v1 / size, v2 / size
        h0, h1 = (1.0, 0.0) if abs(n0) < 0.9 else (0.0, 1.0)  # the helper axis _X or _Y
        d0, d1, d2 = h1 * n2 - 0.0 * n1, 0.0 * n0 - h0 * n2, h0 * n1 - h1 * n0  # helper x n
        size = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        d0, d1, d2 = d0 / size, d1 / size, d2 / size
        ns.append((n0, n1, n2))
        ds.append((d0, d1, d2))
        cs.append((n1 * d2 - n2 * d1, n2 * d0 - n0 * d2, n0 * d1 - n1 * d0))  # n x d
    return tuple(np.array(rows).reshape(-1, 3) for rows in (ns, ds, cs))


@dataclass(frozen=True)
class Contact:
    """A fingertip contact.

    finger: finger name (see types.FINGERS).
    position: (3,) [m] centre of pressure in the world.
    normal: (3,) unit inward normal (from the finger into the object), world.
    d, c: (3,) unit tangents with normal = d x c, world.
    force_world: (3,) [N] measured force the finger applies to the object, world.
    """

    finger: str
    position: np.ndarray
    normal: np.ndarray
    d: np.ndarray
    c: np.ndarray
    force_world: np.ndarray

    @once
    def basis(self) -> np.ndarray:
        """(3, 3) world-from-local matrix [n d c] (the paper's J_i^T)."""
        basis = np.empty((3, 3))  # np.column_stack((n, d, c)), without its overhead
        basis[:, 0], basis[:, 1], basis[:, 2] = self.normal, self.d, self.c
        return basis

    @once
    def force_local(self) -> np.ndarray:
        """Measured force as (f_n, f_d, f_c) [N]."""
        return self.basis.T @ self.force_world

    @property
    def tangential_magnitude(self) -> float:
        """|f_t| [N]."""
        f = self.force_local
        return float(np.hypot(f[1], f[2]))

    @classmethod
    def from_normal(cls, finger: str, position, normal, force_world) -> Contact:
        """Build a contact with a tangent basis chosen from the normal."""
        n = np.asarray(normal, dtype=float)
        n = n / np.linalg.norm(n)
        d, c = tangent_basis(n)
        return cls(finger, np.asarray(position, float), n, d, c, np.asarray(force_world, float))
