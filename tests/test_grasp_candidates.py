"""Grasp candidates of several kinds, their clearance checks and their force score.

Planning only (no episodes): clouds from the test camera on primitive scenes.
"""

import numpy as np
import pytest
from test_grasp_planner import CAMERA, check_plan, object_pose, primitive_scene, sdf

from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS
from tacdexgrasp.perception.depth_camera import DepthCamera
from tacdexgrasp.planning import PlannerOptions, plan_grasp
from tacdexgrasp.planning.collision import HandPoints, link_box_points
from tacdexgrasp.planning.force_score import nominal_friction, score_contacts

pytestmark = pytest.mark.xdist_group("grasp_candidates")  # module fixtures, tests in order

SCENES = {
    "flat_box": ("box", (0.14, 0.064, 0.018)),
    "thin_box": ("box", (0.105, 0.016, 0.07)),
    "sphere": ("sphere", (0.04,)),
    "lying_cylinder": ("cylinder", (0.033, 0.2)),
}


@pytest.fixture(scope="module")
def kin():
    return HandKinematics()


@pytest.fixture(scope="module")
def plans(kin):
    """{scene: (plan, surface distance function)} planned once for the module."""
    out = {}
    for name, (kind, size) in SCENES.items():
        model, data = primitive_scene(kind, size)
        plan = plan_grasp(DepthCamera(**CAMERA).capture(model, data).points, kin)
        pos, R = object_pose(model, data)
        out[name] = (
            plan,
            lambda p, kind=kind, size=size, pos=pos, R=R: sdf(kind, size, (p - pos) @ R),
        )
    return out


def test_flat_and_thin_objects_get_a_plan(kin, plans):
    flat, flat_sdf = plans["flat_box"]  # 18 mm high: the old planner said too_small
    check_plan(kin, flat, flat_sdf)
    assert flat.kind == "pinch" and flat.grasp_height < 0.018
    thin, thin_sdf = plans["thin_box"]  # 16 mm across: the old planner said too_small
    check_plan(kin, thin, thin_sdf)
    assert thin.planning_time > 0 and thin.evaluated >= 1


@pytest.mark.parametrize("name", list(SCENES))
def test_plans_clear_the_table_the_object_and_the_hand(kin, plans, name):
    plan, surface = plans[name]
    options = PlannerOptions()
    hand = HandPoints(kin)
    R, t = plan.wrist.rotation, plan.wrist.position
    for q in (plan.q_grasp, plan.q_pregrasp):
        everything = hand.points(q) @ R.T + t
        assert everything[:, 2].min() >= options.table_clearance - 1e-6
        assert hand.self_distance(q) >= options.self_margin - 1e-9
    # No link but the used pads touches the true object at the grasp; at the pregrasp
    # nothing does.
    others = hand.points(plan.q_grasp, skip=plan.fingers) @ R.T + t
    assert surface(others).min() > -options.grasp_penetration - 0.001
    assert surface(hand.points(plan.q_pregrasp) @ R.T + t).min() > 0.0


def test_self_distance_sees_fingers_pressed_together(kin):
    hand = HandPoints(kin)
    q = np.zeros(16)
    assert hand.self_distance(q) > 0.02  # fingers spread flat
    q[list(FINGER_JOINTS["index"])] = [-0.6, 0.0, 0.0, 0.0]  # index swung onto the middle
    q[list(FINGER_JOINTS["middle"])] = [0.6, 0.0, 0.0, 0.0]
    assert hand.self_distance(q) < 0.0
    assert len(link_box_points()) > 0


@pytest.mark.parametrize("name", ["sphere", "lying_cylinder"])
def test_round_objects_are_held_from_below_the_widest_section(plans, name):
    plan, _ = plans[name]
    widest = {"sphere": 0.04, "lying_cylinder": 0.033}[name]  # centre height [m]
    assert plan.kind == "envelope" and plan.tilt > np.radians(5)
    for c in plan.contacts:
        assert c.point[2] < widest - 0.003 and c.normal[2] > 0.1, c
    # Less force than any pinch at the widest section: the normals carry part of the weight.
    pinch = score_contacts(
        *_ring(widest, 0.0), np.array([0.0, 0.0, widest]), np.eye(3), 2 * widest, PlannerOptions()
    )
    assert plan.force.ratio < 0.8 * pinch.ratio


def _ring(radius, tilt, fingers=(0.02, -0.02)):
    """Thumb at s = 0 on -u, fingers at the given s on +u, on a circle of `radius` [m] lying
    along x, centred at height `radius`, normals tilted up by `tilt` [rad]."""
    c, s = np.cos(tilt), np.sin(tilt)
    z = radius * (1 - s)
    points = [[0.0, -radius * c, z]] + [[f, radius * c, z] for f in fingers]
    normals = [[0.0, c, s]] + [[0.0, -c, s]] * len(fingers)
    return np.array(points), np.array(normals)


def test_force_score_matches_the_horizontal_pinch_floor():
    # No margins: two opposed horizontal contacts need G / (2 mu') each (findings.md).
    options = PlannerOptions(load_margin=0.0, com_uncertainty=0.0, lateral_margin=0.0)
    points = np.array([[0.0, -0.03, 0.03], [0.0, 0.03, 0.03]])
    normals = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    score = score_contacts(points, normals, np.array([0, 0, 0.03]), np.eye(3), 0.1, options)
    assert score.ratio == pytest.approx(1.0 / (2 * nominal_friction()), rel=1e-3)
    assert nominal_friction() == pytest.approx(0.9 * 0.4)


def test_force_score_prefers_contacts_below_the_widest_section():
    options = PlannerOptions()
    centre = np.array([0.0, 0.0, 0.035])
    ratios = [
        score_contacts(*_ring(0.035, np.radians(t)), centre, np.eye(3), 0.2, options).ratio
        for t in (0, 10, 20, 30)
    ]
    assert all(a > b for a, b in zip(ratios, ratios[1:], strict=False)), ratios
    # Two contacts cannot hold a torque about the line through them: no balance.
    two = score_contacts(*_ring(0.035, 0.0, fingers=(0.0,)), centre, np.eye(3), 0.2, options)
    assert not two.feasible
    # The controller's own SOCP is reported for the nominal weight alone.
    score = score_contacts(*_ring(0.035, 0.3), centre, np.eye(3), 0.2, options, True)
    assert 0 < score.controller_peak < score.peak


def test_vertical_profile_finds_circles_not_boxes():
    from tacdexgrasp.planning.vertical_profile import vertical_profile

    a = np.linspace(0, 2 * np.pi, 180)
    s = np.linspace(-0.05, 0.05, 11)
    r = 0.03
    lying = np.array([(x, r * np.cos(t), r + r * np.sin(t)) for x in s for t in a])
    vp = vertical_profile(lying, 2 * r)
    assert vp is not None and vp.z_w == pytest.approx(r, abs=0.002)
    assert vp.a == pytest.approx(r, abs=0.002) and vp.b == pytest.approx(r, abs=0.003)
    z, scale = vp.contact_at(np.radians(30))
    assert z == pytest.approx(r * (1 - 0.5), abs=0.002) and scale == pytest.approx(0.866, 0.02)
    g = np.linspace(-0.03, 0.03, 13)
    box = np.array(
        [(x, y, zz) for x in g for y in (-0.03, 0.03) for zz in np.linspace(0, 0.06, 31)]
    )
    assert vertical_profile(box, 0.06) is None


def test_tilted_grasp_ik_jacobian_matches_finite_differences(kin):
    from dataclasses import replace

    import pinocchio as pin
    from test_grasp_planner import _ik_problem

    from tacdexgrasp.planning.ik import PadKinematics, _grasp_residual, solve_grasp

    base = _ik_problem()
    problem = replace(
        base,
        heights={"thumb": 0.03, "index": 0.032, "middle": 0.031},
        tilts={"thumb": 0.3, "index": 0.25, "middle": 0.35},
    )
    grasp = solve_grasp(problem, kin, tilt=0.3, margin=0.02)
    pk = PadKinematics(kin, problem.pads)
    rng = np.random.default_rng(1)
    w = pin.log3(problem.R0.T @ grasp.R)
    x = np.concatenate([grasp.t, w, grasp.q[problem.joints]]) + rng.normal(0, 0.01, 18)
    jac = _grasp_residual(x, problem, pk, True)
    eps = 1e-6
    numeric = np.column_stack(
        [
            _grasp_residual(x + eps * e, problem, pk, False)
            - _grasp_residual(x - eps * e, problem, pk, False)
            for e in np.eye(len(x))
        ]
    ) / (2 * eps)
    assert np.abs(jac - numeric).max() < 1e-6
