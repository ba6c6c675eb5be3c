"""Contact state: one fingertip contact expressed in the world frame."""

from __future__ import annotations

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
