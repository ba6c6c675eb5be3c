"""Prediction stage: the virtual depth camera, the cloud-only grasp planner, grasp files.

Scenes use a camera at 160 x 120 px, 45 deg, about 0.45 m from the object (about 3 mm per
pixel there): the planner's accuracy follows the pixel footprint (the camera's default
96 x 72 px, 60 deg gives about 7 mm at that range).
"""

import json

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS, PAD_LINKS, PAD_SIZE, PAD_THICKNESS, URDF_PATH
from tacdexgrasp.perception.depth_camera import DepthCamera, segment_bodies
from tacdexgrasp.planning import (
    GraspPlanningError,
    PlannerOptions,
    plan_grasp,
)
from tacdexgrasp.planning.grasp_file import (
    GraspFileError,
    GraspTarget,
    grasp_from_dict,
    load_grasp,
    save_grasp,
)
from tacdexgrasp.sim.scene import build_scene
from tacdexgrasp.sim.servo import ServoConfig

pytestmark = pytest.mark.xdist_group("grasp_planner")  # module fixtures, tests in order

AWAY = (np.array([0.0, 0.35, 0.45]), np.eye(3))
"""Wrist pose that keeps the hand out of the camera's view [m]."""

CAMERA = dict(
    position=(0.25, -0.25, 0.35), look_at=(0.0, 0.0, 0.03), width=160, height=120, fovy_deg=45.0
)


@pytest.fixture(scope="module")
def kin():
    return HandKinematics()


# --- primitives with a known shape -------------------------------------------------------


def _yaw_quat(yaw):
    return [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]


def primitive_scene(kind, size, yaw=0.3, xy=(0.01, -0.01)):
    """A scene with one free primitive "object" resting on the table; (model, data).

    box size = full extents; sphere (r,); cylinder (r, length) lying along its x axis.
    """
    height = {"box": size[-1] / 2, "sphere": size[0], "cylinder": size[0]}[kind]

    def add(spec):
        body = spec.worldbody.add_body(
            name="object", pos=[xy[0], xy[1], height], quat=_yaw_quat(yaw)
        )
        body.add_freejoint()
        geom = dict(name="object_geom", friction=[0.8, 0.005, 0.0001])
        if kind == "box":
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[s / 2 for s in size], **geom)
        elif kind == "sphere":
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[size[0], 0, 0], **geom)
        else:
            lying = [np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0]
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=[size[0], size[1] / 2, 0],
                quat=lying,
                **geom,
            )

    model = build_scene(ServoConfig(), AWAY[0], AWAY[1], add).compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def sdf(kind, size, p_local):
    """Signed distance [m] of points (N, 3) in the object frame to a primitive's surface."""
    p = np.atleast_2d(p_local)
    if kind == "box":
        q = np.abs(p) - np.asarray(size) / 2
        return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
    if kind == "sphere":
        return np.linalg.norm(p, axis=1) - size[0]
    if kind in ("cylinder", "capsule"):
        r, length = size[0], size[1]
        axis = np.array(size[2] if len(size) > 2 else (1.0, 0.0, 0.0))
        a = p @ axis
        radial = np.linalg.norm(p - a[:, None] * axis, axis=1)
        if kind == "capsule":
            h = length / 2 - r
            a = np.clip(a, -h, h)
            return np.linalg.norm(p - a[:, None] * axis, axis=1) - r
        d = np.stack([radial - r, np.abs(a) - length / 2], axis=1)
        return np.minimum(d.max(axis=1), 0) + np.linalg.norm(np.maximum(d, 0), axis=1)
    raise ValueError(kind)


def object_pose(model, data):
    bid = model.body("object").id
    return data.xpos[bid].copy(), data.xmat[bid].reshape(3, 3).copy()


def pads_world(kin, plan, q):
    kin.update(q)
    out = {}
    for f in plan.fingers:
        pose = kin.pad_pose(f)
        out[f] = (
            plan.wrist.rotation @ pose.position + plan.wrist.position,
            plan.wrist.rotation @ pose.rotation[:, 2],
        )
    return out


def check_plan(kin, plan, surface_distance, tol=0.003):
    """The properties every plan must have; surface_distance(points (N, 3)) -> (N,) [m]."""
    assert plan.fingers[0] == "thumb" and len(plan.fingers) >= 3
    for q in (plan.q_pregrasp, plan.q_grasp):
        assert np.all(q >= kin.lower - 1e-9) and np.all(q <= kin.upper + 1e-9)
    grasp = pads_world(kin, plan, plan.q_grasp)
    d = surface_distance(np.array([p for p, _ in grasp.values()]))
    assert np.all(np.abs(d) < tol), dict(zip(plan.fingers, np.round(d * 1000, 1), strict=True))
    pre = pads_world(kin, plan, plan.q_pregrasp)
    d_pre = surface_distance(np.array([p for p, _ in pre.values()]))
    assert np.all(d_pre > 0.006), d_pre

    # The thumb opposes the fingers: the pad normals' horizontal parts point roughly apart
    # (a grasp below the widest section tilts them all up; a wrap turns them around).
    def horizontal(n):
        return np.array([n[0], n[1], 0.0]) / np.hypot(n[0], n[1])

    thumb_n = horizontal(grasp["thumb"][1])
    for f in plan.fingers[1:]:
        assert thumb_n @ horizontal(grasp[f][1]) < -0.5, f
    # Pads face the planned inward normals; the palm faces down.
    for c in plan.contacts:
        assert grasp[c.finger][1] @ c.normal > np.cos(np.radians(25))
    assert plan.wrist.rotation[:, 2] @ [0, 0, 1] > np.cos(0.35)
    assert plan.residual < 0.002 and plan.planning_time < 5.0


# --- camera ------------------------------------------------------------------------------


def test_camera_sees_only_the_object_on_its_surface():
    size = (0.1, 0.06, 0.07)
    model, data = primitive_scene("box", size)
    cam = DepthCamera(**CAMERA)
    cloud = cam.capture(model, data)
    assert len(cloud) > 300 and cloud.points.shape[1] == 3
    assert 0 < cloud.capture_time < 1.0
    pos, R = object_pose(model, data)
    d = sdf("box", size, (cloud.points - pos) @ R)
    assert np.abs(d).max() < 1e-5  # every point on the box: no table, no hand
    # The same segmentation through body ids.
    again = cam.capture(model, data, [model.body("object").id])
    assert np.allclose(again.points, cloud.points)
    # Depth noise moves points along the rays by about noise_std.
    noisy = DepthCamera(**CAMERA, noise_std=0.002, seed=1).capture(model, data)
    d = sdf("box", size, (noisy.points - pos) @ R)
    assert 0.001 < np.std(d) < 0.004


def test_camera_occlusion_and_segmentation_of_the_hand():
    size = (0.1, 0.06, 0.07)
    model, data = primitive_scene("box", size)
    cam = DepthCamera((0.0, 0.0, 0.6), (0.0, 0.0, 0.0), width=64, height=48, fovy_deg=40)
    free = len(cam.capture(model, data))
    # Put the hand between the camera and the object: fewer object pixels.
    mocap = model.body("wrist_target").mocapid[0]
    data.mocap_pos[mocap] = (0.05, 0.0, 0.3)
    data.qpos[model.joint("wrist_free").qposadr[0] : model.joint("wrist_free").qposadr[0] + 3] = (
        0.05,
        0.0,
        0.3,
    )
    mujoco.mj_forward(model, data)
    assert len(cam.capture(model, data)) < free
    hand = cam.capture(model, data, segment_bodies(model, [model.body("palm").id]))
    assert len(hand) > 0 and np.all(hand.points[:, 2] > 0.2)


def test_camera_sees_a_deformable_flex_object():
    rig_mod = pytest.importorskip("tacdexgrasp.sim.rig")
    from tacdexgrasp.core.trajectories import Pose

    rig = rig_mod.SimRig(obj="soft_toy", wrist_pose=Pose(*AWAY))
    cloud = DepthCamera(**CAMERA).capture(rig.model, rig.data)
    spec = rig.object_spec
    assert len(cloud) > 200
    half = np.asarray(spec.extents) / 2
    local = cloud.points - [0.0, 0.0, half[2]]
    assert np.abs(sdf("box", spec.extents, local)).max() < 0.003


# --- planning on primitives --------------------------------------------------------------

PRIMITIVES = {
    "box": ("box", (0.1, 0.06, 0.07)),
    "cylinder_lying": ("cylinder", (0.032, 0.16)),
    "sphere": ("sphere", (0.035,)),
}


@pytest.mark.parametrize("name", list(PRIMITIVES))
def test_plan_touches_primitive(kin, name):
    kind, size = PRIMITIVES[name]
    model, data = primitive_scene(kind, size)
    cloud = DepthCamera(**CAMERA).capture(model, data)
    plan = plan_grasp(cloud.points, kin)
    pos, R = object_pose(model, data)
    check_plan(kin, plan, lambda p: sdf(kind, size, (p - pos) @ R))


def test_elongated_cloud_is_grasped_at_its_centroid_or_where_asked(kin):
    size = (0.032, 0.22)
    model, data = primitive_scene("cylinder", size, yaw=-0.4)
    cloud = DepthCamera(**CAMERA).capture(model, data)
    pos, R = object_pose(model, data)
    axis = R[:, 0]
    plan = plan_grasp(cloud.points, kin)  # the torque about the centroid prefers the middle
    check_plan(kin, plan, lambda p: sdf("cylinder", size, (p - pos) @ R))
    fingers = [c.point for c in plan.contacts if c.finger != "thumb"]
    assert plan.off_center == 0.0
    assert abs((np.mean(fingers, axis=0) - pos) @ axis) < 0.008
    shifted = plan_grasp(cloud.points, kin, PlannerOptions(off_center=0.04))
    fingers = [c.point for c in shifted.contacts if c.finger != "thumb"]
    assert shifted.off_center == pytest.approx(0.04, abs=1e-6)
    assert abs((np.mean(fingers, axis=0) - pos) @ axis) == pytest.approx(0.04, abs=0.008)


def test_short_object_uses_two_fingers_and_no_offset(kin):
    size = (0.07, 0.05, 0.06)
    model, data = primitive_scene("box", size, yaw=1.0)
    plan = plan_grasp(DepthCamera(**CAMERA).capture(model, data).points, kin)
    assert plan.fingers == ("thumb", "index", "middle") and plan.off_center == 0.0
    pos, R = object_pose(model, data)
    check_plan(kin, plan, lambda p: sdf("box", size, (p - pos) @ R))


@pytest.mark.parametrize(
    "size, reason",
    [
        ((0.3, 0.2, 0.07), "too_wide"),
        ((0.015, 0.015, 0.013), "too_small"),
        ((0.1, 0.06, 0.005), "too_small"),  # 12 mm: an edge pinch (test_grasp_families)
        ((0.1, 0.005, 0.06), "too_small"),
    ],
)
def test_impossible_objects_raise(kin, size, reason):
    model, data = primitive_scene("box", size)
    cam = DepthCamera((0.3, -0.3, 0.4), (0.0, 0.0, 0.03), width=160, height=120, fovy_deg=60)
    cloud = cam.capture(model, data)
    with pytest.raises(GraspPlanningError) as info:
        plan_grasp(cloud.points, kin)
    assert info.value.reason == reason and "mm" in str(info.value)


def test_bad_clouds_raise(kin):
    with pytest.raises(GraspPlanningError) as info:
        plan_grasp(np.zeros((0, 3)), kin)
    assert info.value.reason == "empty_cloud"
    with pytest.raises(GraspPlanningError) as info:
        plan_grasp(np.zeros((50, 2)), kin)
    assert info.value.reason == "bad_cloud"


def test_out_of_reach_reports_the_ik_residual(kin):
    model, data = primitive_scene("box", (0.3, 0.3, 0.07))
    cam = DepthCamera((0.35, -0.35, 0.45), (0.0, 0.0, 0.03), width=96, height=72, fovy_deg=60)
    with pytest.raises(GraspPlanningError) as info:
        plan_grasp(cam.capture(model, data).points, kin, PlannerOptions(max_width=0.5))
    assert info.value.reason == "ik_residual" and info.value.details["residual"] > 0.002


# --- built-in objects --------------------------------------------------------------------


def _builtin_sdf(spec, pos, R):
    size = spec.size
    if spec.shape == "box":
        return lambda p: sdf("box", size, (p - pos) @ R)
    if spec.shape == "sphere":
        return lambda p: sdf("sphere", size, (p - pos) @ R)
    axis = (1.0, 0.0, 0.0) if spec.axis == "x" else (0.0, 0.0, 1.0)
    return lambda p: sdf(spec.shape, (size[0], size[1], axis), (p - pos) @ R)


@pytest.mark.parametrize("name", ["tissue", "bottle", "apple", "shampoo", "cup"])
def test_plan_touches_builtin_object(kin, name):
    rig_mod = pytest.importorskip("tacdexgrasp.sim.rig")
    from tacdexgrasp.core.trajectories import Pose

    rig = rig_mod.SimRig(obj=name, object_yaw=0.5, wrist_pose=Pose(*AWAY))
    cloud = DepthCamera(**CAMERA).capture(rig.model, rig.data)
    plan = plan_grasp(cloud, kin)
    pos, R = rig.object.pose(rig.data)
    check_plan(kin, plan, _builtin_sdf(rig.object_spec, pos, R))
    if name in ("bottle", "shampoo", "apple"):  # round sections: contacts below the widest
        assert plan.kind == "envelope" and plan.tilt > 0
        assert all(c.normal[2] > 0.1 for c in plan.contacts)


@pytest.mark.parametrize("name", ["tissue", "bottle"])
def test_pregrasp_then_squeeze_touches_three_pads(kin, name):
    rig_mod = pytest.importorskip("tacdexgrasp.sim.rig")
    from tacdexgrasp.core.trajectories import Pose
    from tacdexgrasp.sim.tactile import TactileConfig, TaxelSynthesizer

    camera_rig = rig_mod.SimRig(obj=name, wrist_pose=Pose(*AWAY))
    plan = plan_grasp(DepthCamera(**CAMERA).capture(camera_rig.model, camera_rig.data), kin)
    rig = rig_mod.SimRig(obj=name, wrist_pose=plan.wrist)
    rig.hand.set_configuration(plan.q_pregrasp)
    mujoco.mj_forward(rig.model, rig.data)
    synth = TaxelSynthesizer(rig.model, TactileConfig())
    assert all(r.normal_force < 0.01 for r in synth.readings(rig.model, rig.data).values())
    rig.hand.command(plan.q_pregrasp + 1.2 * plan.dq_grasp)
    rig.step_for(0.6)
    readings = synth.readings(rig.model, rig.data)
    touching = [f for f in plan.fingers if readings[f].normal_force > 0.05]
    assert len(touching) >= 3, {f: readings[f].normal_force for f in plan.fingers}


# --- the planner's parts -----------------------------------------------------------------


def test_urdf_is_parsed_once_for_planner_and_recorder(kin, monkeypatch):
    from tacdexgrasp.hand import hand_description
    from tacdexgrasp.planning.collision import HandPoints, link_box_points
    from tacdexgrasp.recording.link_poses import _urdf_visuals

    parsed = []
    parse = hand_description.ET.parse
    monkeypatch.setattr(hand_description.ET, "parse", lambda p: parsed.append(p) or parse(p))
    for cached in (hand_description._parse, link_box_points, _urdf_visuals):
        cached.cache_clear()
    HandPoints(kin)
    visuals = _urdf_visuals(URDF_PATH)
    assert hand_description.hand_links(str(URDF_PATH)) is hand_description.hand_links()
    assert len(parsed) == 1
    links = {link.name: link for link in hand_description.hand_links()}
    for pad in PAD_LINKS.values():
        (box,) = links[pad].collisions
        assert box.kind == "box" and box.size == (PAD_SIZE, PAD_SIZE, PAD_THICKNESS)
        assert visuals[pad][0][0] == "box" and len(visuals[pad][0][4]) == 4


def _box_cloud(size, centre, yaw, pitch=0.002):
    """Points on a box's top and its +x and -y faces (what a camera above x+, y- sees)."""
    a, b, h = size
    s = np.arange(-a / 2, a / 2 + 1e-9, pitch)
    u = np.arange(-b / 2, b / 2 + 1e-9, pitch)
    z = np.arange(0.0, h + 1e-9, pitch)
    top = np.array([(x, y, h) for x in s for y in u])
    face_x = np.array([(a / 2, y, zz) for y in u for zz in z])
    face_y = np.array([(x, -b / 2, zz) for x in s for zz in z])
    local = np.concatenate([top, face_x, face_y])
    c, sn = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
    return local @ R.T + centre, R


def test_object_estimate_recovers_a_box():
    from tacdexgrasp.planning.object_estimate import estimate_object

    size, centre = (0.12, 0.06, 0.08), np.array([0.02, -0.01, 0.0])
    cloud, R = _box_cloud(size, centre, yaw=0.4)
    est = estimate_object(cloud)
    assert np.allclose(est.centre, centre, atol=0.002)
    assert np.allclose(est.extents, size, atol=0.003) and est.radius == 0.0
    assert abs(est.axes[:, 0] @ R[:, 0]) > np.cos(np.radians(2))
    # The hidden faces are completed: points on the -x and +y sides too.
    local = est.to_local(est.points)
    assert local[:, 0].min() < -0.058 and local[:, 1].max() > 0.028
    with pytest.raises(GraspPlanningError, match="empty_cloud"):
        estimate_object(cloud[:5])


def test_side_curve_fits_a_circle_and_a_flat_side():
    from tacdexgrasp.planning.side_profile import SideCurve, SideProfile, grasp_heights

    r = 0.06
    s = np.arange(-0.04, 0.0401, 0.004)
    bulge = SideProfile(s, np.sqrt(r**2 - s**2), s, np.sqrt(r**2 - s**2))
    hw, slope, curvature = SideCurve.fit(bulge, -0.03, 0.03)(0.02)
    assert hw == pytest.approx(np.sqrt(r**2 - 0.02**2), abs=1e-6)
    assert slope == pytest.approx(-0.02 / hw, abs=1e-4) and curvature < 0
    flat = SideProfile(s, np.full_like(s, 0.03), s, np.full_like(s, 0.03))
    assert np.allclose(SideCurve.fit(flat, -0.016, 0.016).coef, [0.03**2, 0.0, 0.0])
    assert SideCurve.circle(r)(0.0)[0] == pytest.approx(r)
    with pytest.raises(GraspPlanningError, match="too_small"):
        grasp_heights(np.zeros((10, 3)), 0.012, PlannerOptions())
    # A flat object (too low for the usual pad clearance) is pinched as low as it goes first.
    low, middle = grasp_heights(np.zeros((10, 3)), 0.024, PlannerOptions())
    assert low == pytest.approx(0.5 * PAD_SIZE + PlannerOptions().flat_pad_clearance)
    assert low < middle <= 0.024 - PlannerOptions().flat_top_margin


def test_hull_signed_distance_and_hand_points(kin):
    from tacdexgrasp.planning.collision import HandPoints, ObjectHull, link_box_points

    g = np.linspace(-0.02, 0.02, 5)
    cube = np.array([(x, y, 0.04) for x in g for y in g])  # top face; the hull runs down to z=0
    hull = ObjectHull(cube, table_z=0.0)
    d = hull.signed_distance(np.array([[0.0, 0.0, 0.02], [0.0, 0.0, 0.05], [0.03, 0.0, 0.02]]))
    assert d == pytest.approx([-0.02, 0.01, 0.01], abs=1e-9)
    # Hand points follow the links; skipping a finger drops exactly its pad's points.
    hand = HandPoints(kin)
    q = np.zeros(16)
    q[list(FINGER_JOINTS["index"])] = [0.2, 0.8, 0.5, 0.3]
    points = hand.points(q)
    pad_box = link_box_points()[PAD_LINKS["index"]]
    pad = kin.pad_pose("index")  # hand.points left kin at q
    on_pad = pad_box @ pad.rotation.T + pad.position
    assert np.abs(on_pad[:, None, :] - points[None]).sum(axis=2).min(axis=1).max() < 1e-12
    without = hand.points(q, skip=("index",))
    assert len(points) - len(without) == len(pad_box)


def _ik_problem():
    from tacdexgrasp.planning.ik import IKProblem
    from tacdexgrasp.planning.object_estimate import ObjectEstimate
    from tacdexgrasp.planning.side_profile import SideCurve

    est = ObjectEstimate(np.zeros(3), np.eye(3), np.array([0.12, 0.06, 0.08]), np.zeros((1, 3)))
    pads = ("thumb", "index", "middle")
    curve = SideCurve(np.array([0.03**2, 0.0, -0.5]))
    R0 = np.column_stack([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    joints = np.array(sorted(j for f in pads for j in FINGER_JOINTS[f]))
    side = {"thumb": -1.0, "index": 1.0, "middle": 1.0}
    s_target = {"thumb": 0.0, "index": 0.02, "middle": -0.02}
    curves = dict.fromkeys(pads, curve)
    return IKProblem(est, curves, 0.04, pads, side, s_target, R0, np.zeros(16), joints)


def test_grasp_ik_jacobian_matches_finite_differences_and_solves(kin):
    from tacdexgrasp.planning.ik import PadKinematics, _grasp_residual, solve_grasp

    problem = _ik_problem()
    grasp = solve_grasp(problem, kin, tilt=0.3, margin=0.02)
    kin.update(grasp.q)
    for f in problem.pads:  # each pad on the side curve hw(s)^2 = 0.03^2 - 0.5 s^2
        p = grasp.t + grasp.R @ kin.pad_pose(f).position
        assert abs(abs(p[1]) - np.sqrt(0.03**2 - 0.5 * p[0] ** 2)) < 5e-4, f
    # The analytic Jacobian near the solution (away from the clamped ends of the curve).
    pk = PadKinematics(kin, problem.pads)
    rng = np.random.default_rng(0)
    w = pin.log3(problem.R0.T @ grasp.R)
    x = np.concatenate([grasp.t, w, grasp.q[problem.joints]]) + rng.normal(0, 0.01, 18)
    jac = _grasp_residual(x, problem, pk, True)
    eps = 1e-6
    rows = [
        _grasp_residual(x + eps * e, problem, pk, False)
        - _grasp_residual(x - eps * e, problem, pk, False)
        for e in np.eye(len(x))
    ]
    numeric = np.column_stack(rows) / (2 * eps)
    assert np.abs(jac - numeric).max() < 1e-6


def test_layouts_spread_fingers_by_length():
    from tacdexgrasp.planning.layouts import FINGER_SPACING, MIN_ROUND_SPACING, layouts
    from tacdexgrasp.planning.side_profile import SideProfile

    def fit(length, radius=0.0, **options):
        s = np.arange(-length / 2, length / 2 + 1e-9, 0.004)
        hw = np.full_like(s, 0.03)
        return layouts(SideProfile(s, hw, s, hw), PlannerOptions(**options), radius)

    three, two = fit(0.2)  # four- and three-finger opposition
    assert three.fingers == ("index", "middle", "ring") and three.off_center == 0.0
    assert three.s_targets["index"] - three.s_targets["middle"] == pytest.approx(FINGER_SPACING)
    assert two.fingers == ("index", "middle")
    (short,) = fit(0.08)
    assert short.fingers == ("index", "middle") and short.off_center == pytest.approx(0.0)
    (far,) = fit(0.2, off_center=0.5, fingers=("index", "middle", "ring"))
    assert far.off_center < 0.1 - 0.5 * PAD_SIZE - FINGER_SPACING + 1e-9
    assert fit(0.2, fingers=("ring",))[0].fingers == ("ring",)
    # A round section: two pads at least MIN_ROUND_SPACING apart, or three wrapped around it.
    wrap, pair = fit(0.07, radius=0.035)
    assert len(wrap.fingers) == 3 and wrap.s_targets["index"] < 0.035
    assert pair.s_targets["index"] - pair.s_targets["middle"] >= MIN_ROUND_SPACING - 1e-9


def test_old_import_path_reexports_the_package_names():
    from tacdexgrasp import planning
    from tacdexgrasp.planning import grasp_planner

    for name in grasp_planner.__all__:
        assert getattr(grasp_planner, name) is getattr(planning, name)


# --- grasp files -------------------------------------------------------------------------


def test_grasp_file_round_trip(kin, tmp_path):
    model, data = primitive_scene("box", (0.1, 0.06, 0.07))
    plan = plan_grasp(DepthCamera(**CAMERA).capture(model, data).points, kin)
    path = save_grasp(tmp_path / "grasp.json", plan, object_name="box")
    loaded = load_grasp(path)
    assert np.allclose(loaded.q_pregrasp, plan.q_pregrasp)
    assert np.allclose(loaded.dq_grasp, plan.dq_grasp)
    assert np.allclose(loaded.q_grasp(), plan.q_grasp)
    assert np.allclose(loaded.wrist.position, plan.wrist.position)
    assert np.allclose(loaded.wrist.rotation, plan.wrist.rotation, atol=1e-9)
    assert np.allclose(loaded.wrist_at(3.0).rotation, plan.wrist.rotation, atol=1e-9)
    assert loaded.object_name == "box" and loaded.fingers == plan.fingers
    raw = json.loads(path.read_text())
    assert len(raw["q_pregrasp"]) == 23 and len(raw["dq_grasp"]) == 23
    # Joints only (16 numbers) is valid too.
    joints = grasp_from_dict({"q_pregrasp": [0.0] * 12 + [1.0, 0, 0, 0], "dq_grasp": [0.1] * 16})
    assert joints.wrist is None and np.allclose(joints.q_grasp(2.0)[:12], 0.2)
    again = load_grasp(save_grasp(tmp_path / "joints.json", joints))
    assert again.wrist is None and np.allclose(again.dq_grasp, 0.1)
    # A wrist delta moves the wrist at eta.
    moved = grasp_from_dict(
        {
            "q_pregrasp": [0.1, 0.2, 0.3, 1, 0, 0, 0] + [0.0] * 16,
            "dq_grasp": [0.0, 0.0, -0.01, 0, 0, 0, 0] + [0.0] * 16,
        }
    )
    assert np.allclose(moved.wrist_at(2.0).position, [0.1, 0.2, 0.28])
    assert isinstance(GraspTarget.from_plan(plan), GraspTarget)


@pytest.mark.parametrize(
    "content, words",
    [
        ({"q_pregrasp": [0.0] * 15, "dq_grasp": [0.0] * 16}, ["'q_pregrasp'", "15", "16", "23"]),
        ({"dq_grasp": [0.0] * 16}, ["missing", "'q_pregrasp'"]),
        ({"q_pregrasp": [0.0] * 16, "dq_grasp": [0.0] * 16, "qq": 1}, ["'qq'", "valid fields"]),
        ({"q_pregrasp": [0.0] * 16, "dq_grasp": [0.0] * 23}, ["'dq_grasp'", "23"]),
        ({"q_pregrasp": ["a"] * 16, "dq_grasp": [0.0] * 16}, ["'q_pregrasp'", "numbers"]),
        ({"q_pregrasp": [3.2] * 16, "dq_grasp": [0.0] * 16}, ["index_mcp_abd", "real - pi"]),
        (
            {"q_pregrasp": [0, 0, 0, 0, 0, 0, 0] + [0.0] * 16, "dq_grasp": [0.0] * 16},
            ["quaternion"],
        ),
        (
            {"q_pregrasp": [0.0] * 16, "dq_grasp": [0.0] * 16, "joint_names": ["a"]},
            ["'joint_names'", "index_mcp_abd"],
        ),
    ],
)
def test_bad_grasp_files_name_the_field(tmp_path, content, words):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(content))
    with pytest.raises(GraspFileError) as info:
        load_grasp(path)
    message = str(info.value)
    assert "bad.json" in message
    for w in words:
        assert w in message, message


def test_unreadable_grasp_files(tmp_path):
    with pytest.raises(GraspFileError, match="does not exist"):
        load_grasp(tmp_path / "missing.json")
    (tmp_path / "x.json").write_text("{not json")
    with pytest.raises(GraspFileError, match="not valid JSON"):
        load_grasp(tmp_path / "x.json")
    (tmp_path / "y.json").write_text("[1, 2]")
    with pytest.raises(GraspFileError, match="JSON object"):
        load_grasp(tmp_path / "y.json")
