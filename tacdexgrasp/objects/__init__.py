"""The objects an episode grasps, as domain types without the simulator.

- `spec.py` `ObjectSpec`: what an object is (shape, size, mass, friction, softness), checked
  against what the simulation can represent (`tacdexgrasp.core.physics_settings`);
- `catalogue.py` the built-in objects (the paper's twelve and the rice-pouring cup), object
  files (`get_object`, `load_object_file`) and the seeded variation (`vary`);
- `mesh_file.py` a custom object's mesh file, read once (trimesh).

Building an object into a MuJoCo scene stays in `sim/` (`sim.object_builder`).
"""

from tacdexgrasp.objects.catalogue import (
    BUILTIN_OBJECTS,
    FILE_FIELDS,
    PAPER_OBJECTS,
    get_object,
    load_object_file,
    vary,
)
from tacdexgrasp.objects.spec import (
    AXES,
    CATEGORIES,
    DEFORMABLE_SHAPES,
    FLEX_SAG_LIMIT,
    FLEX_STABILITY_LIMIT,
    FRICTION_RANGE,
    MASS_RANGE,
    MESH_SCALE_RANGE,
    SHAPES,
    SIZE_RANGE,
    STIFFNESS_RANGE,
    ObjectSpec,
)

__all__ = [
    "AXES",
    "BUILTIN_OBJECTS",
    "CATEGORIES",
    "DEFORMABLE_SHAPES",
    "FILE_FIELDS",
    "FLEX_SAG_LIMIT",
    "FLEX_STABILITY_LIMIT",
    "FRICTION_RANGE",
    "MASS_RANGE",
    "MESH_SCALE_RANGE",
    "PAPER_OBJECTS",
    "SHAPES",
    "SIZE_RANGE",
    "STIFFNESS_RANGE",
    "ObjectSpec",
    "get_object",
    "load_object_file",
    "vary",
]
