"""Simulated objects: the built-in table, custom files, building, resting, softness and the
disturbances (added mass, pushes, friction changes)."""

from __future__ import annotations

import dataclasses
import json

import mujoco
import numpy as np
import pytest
from pinch_scene import PAD_HALF, table_scene

from tacdexgrasp.objects import (
    BUILTIN_OBJECTS,
    PAPER_OBJECTS,
    ObjectSpec,
    get_object,
    load_object_file,
    vary,
)
from tacdexgrasp.sim.object_builder import add_object

G = 9.81
POSITION = (0.01, -0.02, 0.0)
YAW = 0.3
DEFORMABLES = [n for n, o in BUILTIN_OBJECTS.items() if o.deformable]


def _scene(obj: ObjectSpec, yaw: float = YAW, pads: bool = False):
    """Table (top at z = 0) with `obj` on it; optionally the two squeeze pads."""
    position = POSITION if not pads else (0, 0, 0)
    return table_scene(obj, position, yaw, pads=pads, gap=0.002)


def _bottom_z(model, data, handle) -> float:
    """Lowest point of the object's surface [m]."""
    verts, _ = handle.surface_mesh(model, data)
    radius = model.flex_radius[handle.flex_id] if handle.is_flex else 0.0
    return float(verts[:, 2].min() - radius)


def _table_normal_force(model, data, handle) -> float:
    """Sum of the normal forces of the object's contacts [N]."""
    total, f = 0.0, np.zeros(6)
    for i in handle.object_contacts(model, data):
        mujoco.mj_contactForce(model, data, i, f)
        total += f[0]
    return total


def _step(model, data, seconds: float) -> None:
    mujoco.mj_step(model, data, nstep=int(round(seconds / model.opt.timestep)))


# --- the object table --------------------------------------------------------------------


def test_builtin_table_matches_the_paper():
    assert len(PAPER_OBJECTS) == 12
    cats = {c: [n for n in PAPER_OBJECTS if BUILTIN_OBJECTS[n].category == c] for c in
            ("rigid", "deformable", "elongated")}
    assert cats == {
        "rigid": ["apple", "tissue", "oreo_box", "white_box"],
        "deformable": ["soft_toy", "half_tissue", "chips", "candy_pack"],
        "elongated": ["juice_pack", "bottle", "heavy_bottle", "shampoo"],
    }
    for name in PAPER_OBJECTS:
        o = BUILTIN_OBJECTS[name]
        assert 0.020 <= o.mass <= 0.200, name
        assert 0.4 <= o.friction <= 1.2, name
        assert 0.04 <= o.grasp_width <= 0.075, name
        assert 0.04 <= o.height <= 0.09, name
        assert o.deformable == (o.category == "deformable"), name
        assert o.display_name and name == name.lower().replace(" ", "_")
    for name in cats["elongated"]:
        assert 0.17 <= BUILTIN_OBJECTS[name].extents[0] <= 0.22, name
    heaviest = max(PAPER_OBJECTS, key=lambda n: BUILTIN_OBJECTS[n].mass)
    assert heaviest == "heavy_bottle"
    assert min(o.friction for o in BUILTIN_OBJECTS.values()) == pytest.approx(0.4)
    assert max(o.friction for o in BUILTIN_OBJECTS.values()) == pytest.approx(1.2)
    cup = BUILTIN_OBJECTS["cup"]
    assert cup.category == "rigid" and 0.005 <= cup.mass <= 0.02
    assert get_object("Oreo Box") is BUILTIN_OBJECTS["oreo_box"]


@pytest.mark.parametrize("name", list(BUILTIN_OBJECTS))
def test_builtin_rests_on_the_table(name):
    obj = BUILTIN_OBJECTS[name]
    model, data, handle = _scene(obj)
    assert handle.mass(model) == pytest.approx(obj.mass, rel=0.01)
    pos0, rot0 = handle.pose(data)
    assert pos0[:2] == pytest.approx(POSITION[:2], abs=1e-6)
    yaw = np.arctan2(rot0[1, 0], rot0[0, 0])
    assert yaw == pytest.approx(YAW, abs=1e-6)
    assert _bottom_z(model, data, handle) == pytest.approx(0.0, abs=1e-4)
    _step(model, data, 1.0)
    assert np.isfinite(data.qpos).all()
    pos, rot = handle.pose(data)
    vel, omega = handle.velocity(data)
    assert np.linalg.norm(pos[:2] - pos0[:2]) < 2e-3, "slid or rolled away"
    assert pos0[2] - pos[2] < 2e-3, "sank into the table"
    assert pos[2] - pos0[2] < 2e-3, "jumped"
    assert np.linalg.norm(vel) < 0.01 and np.linalg.norm(omega) < 0.1, "not at rest"
    assert _bottom_z(model, data, handle) > -2e-3
    assert np.degrees(np.arccos(np.clip(np.trace(rot0.T @ rot) / 2 - 0.5, -1, 1))) < 2.0
    # It rests on the table: the table carries its weight.
    assert _table_normal_force(model, data, handle) == pytest.approx(obj.mass * G, rel=0.03)


# --- softness ----------------------------------------------------------------------------


def _pinch_gap(obj: ObjectSpec, force: float = 2.0):
    """Distance between the pad faces [m] while squeezing at `force` [N] per pad, and the
    object's node-spread across the pads before, during and after the squeeze [m]."""
    model, data, handle = _scene(obj, yaw=0.0, pads=True)
    pad_p, pad_n = model.body("pad1").id, model.body("pad-1").id

    def spread():
        if not handle.is_flex:
            return obj.grasp_width
        y = data.xpos[handle.node_bodies, 1]
        side = handle._ref[:, 1] > 0
        return float(y[side].mean() - y[~side].mean())

    _step(model, data, 0.3)
    before = spread()
    while data.time < 1.3:
        data.ctrl[:] = force * min(1.0, (data.time - 0.3) / 0.3)
        mujoco.mj_step(model, data)
    gap = (data.xpos[pad_p, 1] - PAD_HALF[1]) - (data.xpos[pad_n, 1] + PAD_HALF[1])
    during = spread()
    data.ctrl[:] = -0.5  # pull the pads away
    _step(model, data, 0.7)
    assert np.isfinite(data.qpos).all()
    pos, _ = handle.pose(data)
    assert abs(pos[2] - 0.5 * obj.height) < 3e-3, "the object left the table"
    return gap, (before, during, spread())


SOFT_BALL = ObjectSpec(
    "soft_ball", "deformable", "sphere", (0.035,), 0.05, 0.8, deformable=True, stiffness=6e3
)


@pytest.mark.parametrize("name", [*DEFORMABLES, "soft_ball"])
def test_deformable_dents_under_a_pinch_and_recovers(name):
    soft = SOFT_BALL if name == "soft_ball" else BUILTIN_OBJECTS[name]
    rigid = dataclasses.replace(soft, category="rigid", deformable=False, stiffness=None)
    gap_soft, (before, during, after) = _pinch_gap(soft)
    gap_rigid, _ = _pinch_gap(rigid)
    assert gap_rigid - gap_soft > 1e-3, (
        f"{name}: pads close only {(gap_rigid - gap_soft) * 1e3:.2f} mm more than on a rigid box"
    )
    assert gap_soft > 0.5 * soft.grasp_width, "pads tunnelled into the flex"
    assert before - during > 1e-3, "the flex body itself did not compress"
    assert abs(after - before) < 0.3e-3, "did not recover its shape"


# --- custom objects ----------------------------------------------------------------------

TOML_BOX = """
name = "my_box"
display_name = "My Box"
category = "rigid"
shape = "box"
size = [0.08, 0.05, 0.06]
mass = 0.07
friction = 0.6
com_offset = [0.01, 0.0, 0.0]
color = [0.2, 0.3, 0.4, 1.0]
"""


def _check_compiles_and_rests(obj: ObjectSpec) -> None:
    model, data, handle = _scene(obj)
    assert handle.mass(model) == pytest.approx(obj.mass, rel=0.01)
    _step(model, data, 0.3)
    pos, _ = handle.pose(data)
    assert np.isfinite(pos).all() and abs(_bottom_z(model, data, handle)) < 2e-3


def test_custom_object_from_toml(tmp_path):
    path = tmp_path / "my_box.toml"
    path.write_text(TOML_BOX)
    obj = get_object(str(path))
    assert obj == load_object_file(path)
    assert (obj.name, obj.shape, obj.size, obj.mass) == ("my_box", "box", (0.08, 0.05, 0.06), 0.07)
    assert obj.com_offset == (0.01, 0.0, 0.0)
    _check_compiles_and_rests(obj)
    model, data, handle = _scene(obj, yaw=0.0)
    assert handle.com(model, data) - handle.pose(data)[0] == pytest.approx([0.01, 0, 0])


def test_custom_deformable_and_mesh_objects_from_json(tmp_path):
    import trimesh

    soft = {
        "name": "sponge", "category": "deformable", "shape": "box",
        "size": [0.08, 0.06, 0.05], "mass": 0.03, "friction": 0.9, "stiffness": 8000,
    }
    (tmp_path / "sponge.json").write_text(json.dumps(soft))
    obj = get_object(tmp_path / "sponge.json")
    assert obj.deformable and obj.stiffness == 8000
    _check_compiles_and_rests(obj)

    (tmp_path / "meshes").mkdir()
    trimesh.creation.cone(radius=0.03, height=0.06).export(tmp_path / "meshes" / "cone.stl")
    cone = {"name": "cone", "category": "rigid", "shape": "mesh", "size": [1.0],
            "mass": 0.05, "friction": 0.7, "mesh_path": "meshes/cone.stl"}
    (tmp_path / "cone.json").write_text(json.dumps(cone))
    obj = load_object_file(tmp_path / "cone.json")
    assert obj.mesh_path == str((tmp_path / "meshes" / "cone.stl").resolve())
    _check_compiles_and_rests(obj)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ('category = "squishy"', ["'category'", "rigid", "deformable", "elongated"]),
        ('shape = "torus"', ["'shape'", "box", "sphere", "cylinder", "capsule", "mesh"]),
        ("mass = 5.0", ["'mass'", "0.001-2 kg"]),
        ("mass = -0.1", ["'mass'", "valid range"]),
        ('mass = "heavy"', ["'mass'", "number"]),
        ("friction = 0.01", ["'friction'", "valid range"]),
        ("size = [0.08, 0.05]", ["'size'", "3 full extents"]),
        ("colour = [1, 0, 0, 1]", ["'colour'", "valid fields", "color"]),
        ('category = "deformable"', ["'stiffness'", "Pa"]),
        ("com_offset = [0.5, 0, 0]", ["'com_offset'", "inside"]),
    ],
)
def test_bad_file_names_the_field(tmp_path, text, words):
    key = text.split("=")[0].strip()
    lines = [ln for ln in TOML_BOX.strip().splitlines() if not ln.startswith(key + " ")]
    path = tmp_path / "bad.toml"
    path.write_text("\n".join([*lines, text]))
    with pytest.raises(ValueError) as err:
        load_object_file(path)
    for w in words:
        assert w in str(err.value), (w, str(err.value))
    assert "bad.toml" in str(err.value)


def test_bad_files_missing_fields_syntax_and_mesh(tmp_path):
    path = tmp_path / "a.json"
    path.write_text(json.dumps({"name": "x", "shape": "box"}))
    with pytest.raises(ValueError, match="missing field.*'category'.*'size'"):
        load_object_file(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="not valid json"):
        load_object_file(path)
    path.write_text(json.dumps({**json.loads('{"name": "m", "category": "rigid"}'),
                                "shape": "mesh", "size": [1], "mass": 0.1, "friction": 0.5,
                                "mesh_path": "nowhere.stl"}))
    with pytest.raises(ValueError, match="'mesh_path'.*does not exist"):
        load_object_file(path)
    with pytest.raises(ValueError, match="does not exist"):
        load_object_file(tmp_path / "missing.toml")


def _cone_file(tmp_path, size, **extra):
    import trimesh

    (tmp_path / "meshes").mkdir(exist_ok=True)
    trimesh.creation.cone(radius=0.03, height=0.06).export(tmp_path / "meshes" / "cone.stl")
    cone = {"name": "cone", "category": "rigid", "shape": "mesh", "size": size,
            "mass": 0.05, "friction": 0.7, "mesh_path": "meshes/cone.stl", **extra}
    path = tmp_path / "cone.json"
    path.write_text(json.dumps(cone))
    return path


@pytest.mark.parametrize("size", [[10.0], [1.0, 1.0, 0.05], [0.05]])
def test_mesh_extents_get_the_primitives_size_range(tmp_path, size):
    # the cone is 0.06 x 0.06 x 0.06 m: x10 is 0.6 m, x0.05 is 3 mm; both out of range
    with pytest.raises(ValueError) as err:
        load_object_file(_cone_file(tmp_path, size))
    msg = str(err.value)
    for word in ("cone.json", "'size'", "cone.stl", "extents", "[0.005, 0.5] m"):
        assert word in msg, (word, msg)


def test_mesh_com_offset_must_lie_in_its_bounding_box(tmp_path):
    with pytest.raises(ValueError, match="'com_offset'.*inside"):
        load_object_file(_cone_file(tmp_path, [1.0], com_offset=[0.04, 0.0, 0.0]))
    obj = load_object_file(_cone_file(tmp_path, [1.0], com_offset=[0.02, 0.0, 0.0]))
    assert obj.com_offset == (0.02, 0.0, 0.0)


@pytest.mark.parametrize(
    ("name", "content", "why"),
    [
        ("bad.obj", b"v 1 2\nf 1 2 3\n", "trimesh cannot read"),  # IndexError inside trimesh
        ("bad.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n",
         "trimesh cannot read"),  # KeyError
        ("bad.glb", b"glTF garbage", "trimesh cannot read"),  # NotImplementedError
        ("bad.foo", b"1 2 3", "trimesh cannot read"),  # no loader for the type
        ("bad.stl", b"solid broken\n facet normal 0 0\n", "no triangle mesh"),
    ],
)
def test_unreadable_mesh_is_a_value_error_naming_the_file(tmp_path, name, content, why):
    (tmp_path / name).write_bytes(content)
    obj = {"name": "bad", "category": "rigid", "shape": "mesh", "size": [1.0],
           "mass": 0.05, "friction": 0.7, "mesh_path": name}
    (tmp_path / "bad.json").write_text(json.dumps(obj))
    with pytest.raises(ValueError, match=why) as err:
        load_object_file(tmp_path / "bad.json")
    assert "bad.json" in str(err.value) and name in str(err.value)
    assert "\n" not in str(err.value)


def test_flat_mesh_is_a_value_error_naming_the_file(tmp_path):
    import trimesh

    flat = trimesh.Trimesh([[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0]], [[0, 1, 2]])
    flat.export(tmp_path / "flat.stl")
    with pytest.raises(ValueError, match="flat.stl"):
        ObjectSpec("flat", "rigid", "mesh", (1.0,), 0.05, 0.7, mesh_path=str(tmp_path / "flat.stl"))


def test_unknown_name_lists_valid_names():
    with pytest.raises(ValueError) as err:
        get_object("banana")
    msg = str(err.value)
    assert "banana" in msg
    for name in BUILTIN_OBJECTS:
        assert name in msg


def test_vary_scales_mass_and_friction_a_little():
    base = BUILTIN_OBJECTS["bottle"]
    a = vary(base, np.random.default_rng(1))
    b = vary(base, np.random.default_rng(1))
    c = vary(base, np.random.default_rng(2))
    assert a == b and a != c
    for v in (a, c):
        assert abs(v.mass / base.mass - 1) <= 0.03 and abs(v.friction / base.friction - 1) <= 0.03
        assert v.size == base.size and v.name == base.name


# --- disturbances ------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "offset"), [("cup", (0.0, 0.0, -0.03)), ("soft_toy", (0, 0, 0))])
def test_add_mass_raises_the_weight_the_table_carries(name, offset):
    obj = BUILTIN_OBJECTS[name]
    model, data, handle = _scene(obj)
    _step(model, data, 0.3)
    assert _table_normal_force(model, data, handle) == pytest.approx(obj.mass * G, rel=0.03)
    for dm in (0.05, 0.05):  # rice poured twice
        handle.add_mass(model, dm, offset)
        _step(model, data, 0.4)
    assert handle.mass(model) == pytest.approx(obj.mass + 0.1)
    assert _table_normal_force(model, data, handle) == pytest.approx((obj.mass + 0.1) * G, rel=0.03)
    pos, _ = handle.pose(data)
    com = handle.com(model, data)
    if not handle.is_flex:  # the added mass sits low in the cup: the COM moved down
        assert com[2] < pos[2] - 0.02


def test_add_mass_keeps_inertia_consistent():
    obj = BUILTIN_OBJECTS["cup"]
    model, data, handle = _scene(obj, yaw=0.0)
    b = handle.body_id
    handle.add_mass(model, 0.09, (0.0, 0.0, -0.04))
    # 10 g cup + 90 g point 4 cm below its centre: COM 3.6 cm below.
    assert model.body_ipos[b] == pytest.approx([0, 0, -0.036])
    r = 0.035
    i_perp = 0.01 * (3 * r * r + 0.085**2) / 12 + 0.01 * 0.036**2 + 0.09 * 0.004**2
    assert sorted(model.body_inertia[b]) == pytest.approx(
        sorted([i_perp, i_perp, 0.01 * r * r / 2])
    )


@pytest.mark.parametrize(("name", "force"), [("white_box", 0.5), ("soft_toy", 1.2)])
def test_apply_force_moves_the_object(name, force):
    obj = BUILTIN_OBJECTS[name]
    assert force > obj.friction * obj.mass * G  # beats friction on the table
    model, data, handle = _scene(obj, yaw=0.0)
    _step(model, data, 0.2)
    p0, _ = handle.pose(data)
    handle.apply_force(data, [force, 0.0, 0.0])
    _step(model, data, 0.3)
    handle.clear_force(data)
    p1, _ = handle.pose(data)
    assert p1[0] - p0[0] > 0.01
    assert abs(p1[1] - p0[1]) < 0.2 * (p1[0] - p0[0])
    assert not data.xfrc_applied.any()


@pytest.mark.parametrize("name", ["white_box", "soft_toy"])
def test_set_friction_changes_the_contact_friction(name):
    obj = BUILTIN_OBJECTS[name]
    push = 0.75 * obj.friction * obj.mass * G  # below the table's friction limit (no tipping)

    def slide(mu: float | None) -> float:
        model, data, handle = _scene(obj, yaw=0.0)
        if mu is not None:
            handle.set_friction(model, mu)
            assert handle.friction(model) == mu
        _step(model, data, 0.2)
        contacts = handle.object_contacts(model, data)
        assert contacts
        for i in contacts:
            expected = obj.friction if mu is None else mu
            assert data.contact[i].friction[0] == pytest.approx(expected)
        handle.apply_force(data, [push, 0.0, 0.0])
        _step(model, data, 0.25)  # a soft body may lurch and rock at first
        p0, _ = handle.pose(data)
        _step(model, data, 0.15)
        return handle.pose(data)[0][0] - p0[0]

    assert slide(None) < 5e-4, "slides although the push is below the friction limit"
    assert slide(0.5 * obj.friction) > 0.01, "does not slide with half the friction"
    model, _, handle = _scene(obj)
    with pytest.raises(ValueError, match="friction"):
        handle.set_friction(model, 0.05)


def test_contacts_and_surface_mesh():
    for name in ("heavy_bottle", "chips", "apple"):
        obj = BUILTIN_OBJECTS[name]
        model, data, handle = _scene(obj)
        _step(model, data, 0.05)
        assert data.ncon > 0
        assert all(handle.is_object_contact(model, data.contact[i]) for i in range(data.ncon))
        verts, faces = handle.surface_mesh(model, data)
        assert verts.ndim == 2 and verts.shape[1] == 3 and faces.shape[1] == 3
        assert faces.max() < len(verts)
        ext = verts.max(axis=0) - verts.min(axis=0)
        assert ext[2] == pytest.approx(obj.height, abs=3e-3)


def test_two_objects_in_one_scene_are_refused():
    spec = mujoco.MjSpec()
    add_object(spec, BUILTIN_OBJECTS["apple"], (0, 0, 0), 0.0)
    with pytest.raises(ValueError, match="one object per scene"):
        add_object(spec, BUILTIN_OBJECTS["soft_toy"], (0.2, 0, 0), 0.0)


@pytest.mark.parametrize("name", ["soft_toy", "half_tissue"])
def test_deformable_survives_a_hard_pinch(name):
    """5 N per pad, twice the LEAP fingertip cap: no explosion, no tunnelling."""
    obj = BUILTIN_OBJECTS[name]
    gap, _ = _pinch_gap(obj, force=5.0)
    assert 0.5 * obj.grasp_width < gap < obj.grasp_width
