"""What an object is: `ObjectSpec` (shape, size, mass, friction, softness) and its checks.

Building it into a MuJoCo scene is `sim.object_builder.add_object`, reading its state
`sim.object_state`; nothing here needs the simulator (the checks read the simulation's
friction floor and physics step from `tacdexgrasp.core.physics_settings`).

Object frame: origin at the centre of the shape's bounding box, x along the object's length
(cylinders and capsules lie on the table along x unless `axis="z"`), z up when resting.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tacdexgrasp.core import physics_settings as physics
from tacdexgrasp.core.types import GRAVITY
from tacdexgrasp.objects.mesh_file import mesh_props, mesh_scale

CATEGORIES: tuple[str, ...] = ("rigid", "deformable", "elongated")
"""The paper's object groups."""

SHAPES: tuple[str, ...] = ("box", "sphere", "cylinder", "capsule", "mesh")
"""Supported shapes."""

DEFORMABLE_SHAPES: tuple[str, ...] = ("box", "sphere")
"""Shapes a deformable (flex) object can take."""

AXES: tuple[str, ...] = ("x", "z")
"""Axis of a cylinder or capsule in the object frame: "x" lying, "z" standing."""

SIZE_RANGE = (0.005, 0.5)
"""Valid range of every size entry [m]; for a mesh, of each scaled bounding-box extent."""

MESH_SCALE_RANGE = (1e-4, 1e3)
"""Valid range of a mesh object's scale factors (its file's units to metres)."""

MASS_RANGE = (0.001, 2.0)
"""Valid object mass range [kg]."""

FRICTION_RANGE = (physics.HAND_FRICTION, 2.0)
"""Valid sliding friction range. The lower end is physics_settings.HAND_FRICTION: MuJoCo uses the
larger coefficient of the two geoms in contact, so a lower object value would not apply."""

STIFFNESS_RANGE = (1.0e3, 1.0e5)
"""Valid Young's modulus range for deformables [Pa]; see also the two checks below."""

FLEX_STABILITY_LIMIT = 1.0
"""Bound on E * L / m_node * timestep^2 (L the largest extent [m], m_node = mass / 8 [kg]).
The flex elasticity is integrated explicitly; measured instability sets in at 1.6-1.9."""

FLEX_SAG_LIMIT = 0.1
"""Bound on the strain from the object's own weight, m g / (E * footprint area); softer
bodies collapse on the table."""


@dataclass(frozen=True)
class ObjectSpec:
    """A graspable object.

    name: snake_case key; display_name: human-readable name (defaults from name).
    category: one of CATEGORIES. shape: one of SHAPES.
    size: box (x, y, z) full extents [m]; sphere (radius,) [m]; cylinder/capsule
        (radius, length) [m], length end to end along `axis`; mesh (scale,) or
        (sx, sy, sz) applied to the file's vertices (in metres).
    mass [kg]; friction: sliding coefficient; com_offset (3,) [m] in the object frame.
    deformable: a soft (flex) body; stiffness: its Young's modulus [Pa].
    mesh_path: mesh file for shape "mesh"; color: rgba in [0, 1].
    axis: "x" (lying, default) or "z" (standing) for cylinders and capsules.
    """

    name: str
    category: str
    shape: str
    size: tuple[float, ...]
    mass: float
    friction: float
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    deformable: bool = False
    stiffness: float | None = None
    mesh_path: str | None = None
    color: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)
    display_name: str = ""
    axis: str = "x"

    def __post_init__(self) -> None:
        _set = object.__setattr__
        if not isinstance(self.name, str) or not re.fullmatch(r"[a-z][a-z0-9_]*", self.name):
            raise ValueError(
                f"object field 'name' must be a snake_case key (a-z, 0-9, _), got {self.name!r}"
            )
        if not isinstance(self.display_name, str):
            raise ValueError(
                f"object field 'display_name' must be a string, got {self.display_name!r}"
            )
        if not self.display_name:
            _set(self, "display_name", self.name.replace("_", " ").title())
        _check_choice("category", self.category, CATEGORIES)
        _check_choice("shape", self.shape, SHAPES)
        _check_choice("axis", self.axis, AXES)
        _set(self, "size", _float_tuple("size", self.size))
        _set(self, "com_offset", _float_tuple("com_offset", self.com_offset, 3))
        _set(self, "color", _float_tuple("color", self.color, 4))
        _set(self, "mass", _float("mass", self.mass, MASS_RANGE, "kg"))
        _set(self, "friction", _float("friction", self.friction, FRICTION_RANGE, ""))
        if not isinstance(self.deformable, bool):
            raise ValueError(
                f"object field 'deformable' must be true or false, got {self.deformable!r}"
            )
        if self.mesh_path is not None and not isinstance(self.mesh_path, str | Path):
            raise ValueError(
                f"object field 'mesh_path' must be a file path, got {self.mesh_path!r}"
            )
        if self.shape == "mesh":
            if not self.mesh_path:
                raise ValueError("object field 'mesh_path' is required for shape 'mesh'")
            _set(self, "mesh_path", str(self.mesh_path))
        self._check_size()
        if any(not 0.0 <= c <= 1.0 for c in self.color):
            raise ValueError(f"object field 'color' must be 4 values in [0, 1], got {self.color}")
        half = 0.5 * np.asarray(self.extents)
        if np.any(np.abs(self.com_offset) > half):
            raise ValueError(
                f"object field 'com_offset' {self.com_offset} [m] must lie inside the object's "
                f"bounding box, |offset| <= {tuple(round(float(h), 4) for h in half)}"
            )
        if self.category == "deformable" and not self.deformable:
            raise ValueError("object field 'deformable' must be true for category 'deformable'")
        if self.deformable:
            if self.shape not in DEFORMABLE_SHAPES:
                raise ValueError(
                    f"object field 'shape' is {self.shape!r} but a deformable object must be "
                    f"one of: {', '.join(DEFORMABLE_SHAPES)}"
                )
            if self.stiffness is None:
                raise ValueError(
                    "object field 'stiffness' (Young's modulus [Pa]) is required for a "
                    f"deformable object; valid range {STIFFNESS_RANGE[0]:g}-"
                    f"{STIFFNESS_RANGE[1]:g} Pa"
                )
            _set(self, "stiffness", _float("stiffness", self.stiffness, STIFFNESS_RANGE, "Pa"))
            self._check_flex_stiffness()
        elif self.stiffness is not None:
            _set(self, "stiffness", _float("stiffness", self.stiffness, (0.0, math.inf), "Pa"))

    def _check_size(self) -> None:
        expected = {
            "box": ((3,), "3 full extents (x, y, z) [m]"),
            "sphere": ((1,), "1 value (radius,) [m]"),
            "cylinder": ((2,), "2 values (radius, length) [m]"),
            "capsule": ((2,), "2 values (radius, length) [m]"),
            "mesh": ((1, 3), "1 scale or 3 scales (sx, sy, sz)"),
        }[self.shape]
        if len(self.size) not in expected[0]:
            raise ValueError(
                f"object field 'size' for shape {self.shape!r} must be {expected[1]}, "
                f"got {self.size}"
            )
        lo, hi = SIZE_RANGE if self.shape != "mesh" else MESH_SCALE_RANGE
        if any(not lo <= s <= hi for s in self.size):
            raise ValueError(
                f"object field 'size' entries must be in [{lo:g}, {hi:g}], got {self.size}"
            )
        if self.shape == "mesh":
            # the primitives' check, on the scaled mesh's bounding box (reads the file)
            ext = mesh_props(self.mesh_path, mesh_scale(self.size)).extents
            lo, hi = SIZE_RANGE
            if any(not lo <= e <= hi for e in ext):
                raise ValueError(
                    f"object field 'size' {self.size} scales the mesh in {self.mesh_path!r} to "
                    f"extents {tuple(round(float(e), 4) for e in ext)} m; each must be in "
                    f"[{lo:g}, {hi:g}] m, as for the other shapes (the mesh is in metres)"
                )
        if self.shape == "capsule" and self.size[1] < 2 * self.size[0]:
            raise ValueError(
                f"object field 'size' for a capsule needs length >= 2 * radius, got {self.size}"
            )

    def _check_flex_stiffness(self) -> None:
        ext = self.extents
        e_max = FLEX_STABILITY_LIMIT * (self.mass / 8) / (max(ext) * physics.TIMESTEP**2)
        e_min = self.mass * GRAVITY / (FLEX_SAG_LIMIT * ext[0] * ext[1])
        if self.stiffness > e_max:
            raise ValueError(
                f"object field 'stiffness' {self.stiffness:g} Pa is too stiff for a "
                f"{self.mass * 1e3:g} g flex of {max(ext):g} m at a {physics.TIMESTEP:g} s step "
                f"(explicitly integrated, it would explode); valid up to {e_max:.3g} Pa"
            )
        if self.stiffness < e_min:
            raise ValueError(
                f"object field 'stiffness' {self.stiffness:g} Pa is too soft to carry its own "
                f"weight ({self.mass * 1e3:g} g); valid from {e_min:.3g} Pa"
            )

    @property
    def extents(self) -> tuple[float, float, float]:
        """Full bounding-box extents in the object frame [m] (a mesh is read from its file)."""
        s = self.size
        if self.shape == "box":
            return (s[0], s[1], s[2])
        if self.shape == "sphere":
            return (2 * s[0],) * 3
        if self.shape in ("cylinder", "capsule"):
            d = 2 * s[0]
            return (s[1], d, d) if self.axis == "x" else (d, d, s[1])
        ext = mesh_props(self.mesh_path, mesh_scale(s)).extents
        return (float(ext[0]), float(ext[1]), float(ext[2]))

    @property
    def height(self) -> float:
        """Height when resting on the table [m]."""
        return self.extents[2]

    @property
    def grasp_width(self) -> float:
        """Width across the grasp, along the object y axis [m]."""
        return self.extents[1]


def _check_choice(field: str, value: Any, valid: tuple[str, ...]) -> None:
    if value not in valid:
        raise ValueError(f"object field {field!r} is {value!r}; valid values: {', '.join(valid)}")


def _float(field: str, value: Any, bounds: tuple[float, float], unit: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"object field {field!r} must be a number, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(x) or not bounds[0] <= x <= bounds[1]:
        u = f" {unit}" if unit else ""
        raise ValueError(
            f"object field {field!r} is {value!r}; valid range {bounds[0]:g}-{bounds[1]:g}{u}"
        )
    return x


def _float_tuple(field: str, value: Any, n: int | None = None) -> tuple[float, ...]:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = (value,)
    if not isinstance(value, (list, tuple, np.ndarray)) or any(
        isinstance(v, (bool, str)) for v in value
    ):
        raise ValueError(f"object field {field!r} must be a list of numbers, got {value!r}")
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(
            f"object field {field!r} must be a list of numbers, got {value!r}"
        ) from None
    if n is not None and len(out) != n:
        raise ValueError(f"object field {field!r} must have {n} numbers, got {len(out)}")
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"object field {field!r} must be finite, got {out}")
    return out
