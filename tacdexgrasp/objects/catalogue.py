"""The object catalogue: the paper's twelve test objects and the rice-pouring cup, object
files (TOML or JSON with the fields of `ObjectSpec`), and the seeded variation of an object.
No simulator here."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from tacdexgrasp.core.safe_load import read_document
from tacdexgrasp.objects.spec import FRICTION_RANGE, ObjectSpec

FILE_FIELDS: tuple[str, ...] = (
    "name",
    "display_name",
    "category",
    "shape",
    "size",
    "mass",
    "friction",
    "com_offset",
    "deformable",
    "stiffness",
    "mesh_path",
    "color",
    "axis",
)
"""Keys an object file may contain."""

_REQUIRED_FILE_FIELDS = ("name", "category", "shape", "size", "mass", "friction")


# Plausible stand-ins for the paper's objects (Fig. 3 of the paper shows them; masses are in
# 20-200 g, friction 0.4-1.2). Widths across the grasp (y) 0.05-0.075 m, heights 0.04-0.09 m.
# fmt: off
_BUILTINS: tuple[ObjectSpec, ...] = (
    ObjectSpec(
        "apple", "rigid", "sphere", (0.036,), 0.140, 0.55,
        color=(0.80, 0.10, 0.12, 1.0), display_name="Apple",
    ),
    ObjectSpec(
        "tissue", "rigid", "box", (0.115, 0.065, 0.060), 0.065, 0.75,
        color=(0.92, 0.90, 0.80, 1.0), display_name="Tissue",
    ),
    ObjectSpec(
        "oreo_box", "rigid", "box", (0.120, 0.055, 0.075), 0.130, 0.50,
        color=(0.10, 0.20, 0.60, 1.0), display_name="Oreo Box",
    ),
    ObjectSpec(
        "white_box", "rigid", "box", (0.085, 0.060, 0.060), 0.045, 0.45,
        color=(0.97, 0.97, 0.97, 1.0), display_name="White Box",
    ),
    ObjectSpec(
        "soft_toy", "deformable", "box", (0.090, 0.070, 0.070), 0.050, 1.20,
        deformable=True, stiffness=5.0e3, color=(0.85, 0.60, 0.35, 1.0),
        display_name="Soft Toy",
    ),
    ObjectSpec(
        "half_tissue", "deformable", "box", (0.100, 0.060, 0.045), 0.030, 0.85,
        deformable=True, stiffness=6.0e3, color=(0.95, 0.95, 0.92, 1.0),
        display_name="Half Tissue",
    ),
    ObjectSpec(
        "chips", "deformable", "box", (0.130, 0.060, 0.090), 0.035, 0.60,
        deformable=True, stiffness=6.0e3, color=(0.95, 0.75, 0.10, 1.0),
        display_name="Chips",
    ),
    ObjectSpec(
        "candy_pack", "deformable", "box", (0.110, 0.055, 0.050), 0.080, 0.65,
        deformable=True, stiffness=8.0e3, color=(0.90, 0.30, 0.60, 1.0),
        display_name="Candy Pack",
    ),
    ObjectSpec(
        "juice_pack", "elongated", "box", (0.170, 0.060, 0.045), 0.120, 0.55,
        color=(0.20, 0.70, 0.30, 1.0), display_name="Juice Pack",
    ),
    ObjectSpec(
        "bottle", "elongated", "cylinder", (0.0325, 0.200), 0.100, 0.90,
        color=(0.55, 0.80, 0.95, 0.8), display_name="Bottle",
    ),
    ObjectSpec(
        "heavy_bottle", "elongated", "cylinder", (0.035, 0.210), 0.200, 0.75,
        color=(0.15, 0.45, 0.85, 0.9), display_name="Heavy Bottle",
    ),
    ObjectSpec(
        "shampoo", "elongated", "capsule", (0.030, 0.190), 0.180, 0.40,
        com_offset=(0.030, 0.0, -0.004), color=(0.60, 0.20, 0.80, 1.0),
        display_name="Shampoo",
    ),
    ObjectSpec(
        "cup", "rigid", "cylinder", (0.035, 0.085), 0.010, 0.60,
        axis="z", color=(0.98, 0.95, 0.88, 1.0), display_name="Paper Cup",
    ),
)
# fmt: on

BUILTIN_OBJECTS: Mapping[str, ObjectSpec] = {o.name: o for o in _BUILTINS}
"""Built-in objects by key: the paper's twelve plus "cup" for the rice-pouring test."""

PAPER_OBJECTS: tuple[str, ...] = tuple(o.name for o in _BUILTINS if o.name != "cup")
"""The twelve objects of the paper's experiments, in the paper's order."""


def get_object(name_or_path: str | Path) -> ObjectSpec:
    """A built-in object by key (or display name), or one loaded from a .toml/.json file.

    Raises ValueError listing the valid names when neither matches.
    """
    text = str(name_or_path)
    key = text.strip().lower().replace(" ", "_").replace("-", "_")
    if key in BUILTIN_OBJECTS:
        return BUILTIN_OBJECTS[key]
    path = Path(text).expanduser()
    if path.suffix.lower() in (".toml", ".json") or path.is_file():
        return load_object_file(path)
    raise ValueError(
        f"unknown object {text!r}; valid names: {', '.join(BUILTIN_OBJECTS)} "
        "(or a path to a .toml or .json object file)"
    )


def load_object_file(path: str | Path) -> ObjectSpec:
    """Load an object from a TOML or JSON file with the fields of `ObjectSpec`.

    Keys: FILE_FIELDS (size, com_offset and color as lists); a relative mesh_path is taken
    relative to the file. Errors name the file, the bad field and the valid values.
    """
    path = Path(path).expanduser()
    if not path.is_file():
        why = "is not a file" if path.exists() else "does not exist"
        raise ValueError(f"object file {str(path)!r} {why}")
    suffix = path.suffix.lower()
    if suffix not in (".toml", ".json"):
        raise ValueError(f"object file {str(path)!r} must end in .toml or .json")
    data = read_document(path, "object file", suffix[1:], where=f"object file {str(path)!r}")
    if not isinstance(data, dict):
        raise ValueError(f"object file {str(path)!r} must hold a table/object of fields")
    if set(data) == {"object"} and isinstance(data["object"], dict):
        data = data["object"]
    unknown = sorted(set(data) - set(FILE_FIELDS))
    if unknown:
        raise ValueError(
            f"object file {str(path)!r}: unknown field(s) {', '.join(map(repr, unknown))}; "
            f"valid fields: {', '.join(FILE_FIELDS)}"
        )
    missing = [k for k in _REQUIRED_FILE_FIELDS if k not in data]
    if missing:
        raise ValueError(
            f"object file {str(path)!r}: missing field(s) {', '.join(map(repr, missing))}; "
            f"required: {', '.join(_REQUIRED_FILE_FIELDS)}"
        )
    fields = dict(data)
    if fields.get("category") == "deformable":
        fields.setdefault("deformable", True)
    if fields.get("mesh_path") is not None and not isinstance(fields["mesh_path"], str):
        raise ValueError(
            f"object file {str(path)!r}: field 'mesh_path' must be a file path (a string), "
            f"got {fields['mesh_path']!r}"
        )
    if fields.get("mesh_path"):
        mesh = Path(fields["mesh_path"]).expanduser()
        if not mesh.is_absolute():
            mesh = path.parent / mesh
        if not mesh.is_file():
            raise ValueError(
                f"object file {str(path)!r}: field 'mesh_path' points to {str(mesh)!r}, "
                "which does not exist"
            )
        fields["mesh_path"] = str(mesh.resolve())
    try:
        return ObjectSpec(**fields)
    except ValueError as exc:
        raise ValueError(f"object file {str(path)!r}: {exc}") from None


def vary(spec: ObjectSpec, rng: np.random.Generator, rel: float = 0.03) -> ObjectSpec:
    """A copy with mass and friction each scaled by a uniform factor in [1 - rel, 1 + rel]."""
    if not 0.0 <= rel < 1.0:
        raise ValueError(f"rel must be in [0, 1), got {rel}")
    k_mass, k_mu = rng.uniform(1.0 - rel, 1.0 + rel, size=2)
    mu = float(np.clip(spec.friction * k_mu, *FRICTION_RANGE))
    return dataclasses.replace(spec, mass=spec.mass * float(k_mass), friction=mu)
