"""The unseen-object set in tests/unseen_objects: every file loads, and the set stays inside
the ranges it was made for (20-250 g, friction 0.4-1.1) and away from the paper's objects."""

from pathlib import Path

import numpy as np
import pytest

from tacdexgrasp.objects import BUILTIN_OBJECTS, PAPER_OBJECTS, get_object, load_object_file

UNSEEN = Path(__file__).resolve().parent / "unseen_objects"
FILES = sorted(UNSEEN.glob("*.toml"))


def test_the_set_has_every_kind():
    specs = [load_object_file(p) for p in FILES]
    assert 8 <= len(specs) <= 12
    assert len({s.name for s in specs}) == len(specs)
    kinds = {
        "flat": any(s.extents[2] < 0.03 and s.extents[1] > 0.04 for s in specs),
        "thin": any(s.extents[1] < 0.02 for s in specs),
        "long, mass off centre": any(
            s.extents[0] > 0.2 and abs(s.com_offset[0]) > 0.03 for s in specs
        ),
        "round": any(s.shape == "sphere" and not s.deformable for s in specs),
        "soft": any(s.deformable for s in specs),
        "standing": any(s.axis == "z" and s.extents[2] > s.extents[0] for s in specs),
    }
    assert all(kinds.values()), kinds


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_unseen_object_loads_within_the_ranges(path):
    spec = get_object(str(path))
    assert spec.name == path.stem
    assert 0.020 <= spec.mass <= 0.250
    assert 0.4 <= spec.friction <= 1.1
    # Away from the paper's objects: no paper object of the same shape within 5 mm in every
    # extent.
    for name in PAPER_OBJECTS:
        paper = BUILTIN_OBJECTS[name]
        if paper.shape == spec.shape:
            gap = np.abs(np.sort(paper.extents) - np.sort(spec.extents)).max()
            assert gap > 0.005, (spec.name, name)
