"""Grasp families (`planning.families`): lateral grasps of standing objects, edge pinches of
flat ones, the choice among families by estimated capacity, and what reaches the Episode."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from tacdexgrasp.core.trajectories import approach
from tacdexgrasp.core.types import GRAVITY
from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.objects import ObjectSpec, get_object
from tacdexgrasp.planning import GraspPlanningError, PlannerOptions, plan_grasp
from tacdexgrasp.planning.families import FAMILIES, choose, estimated_capacity
from tacdexgrasp.planning.grasp_file import GraspTarget, load_grasp, save_grasp
from tacdexgrasp.planning.lateral import approach_for
from tacdexgrasp.runtime.rigs import build_rig

HERE = Path(__file__).resolve().parent
BOX = str(HERE / "family_objects" / "standing_box.toml")
CUP = str(HERE / "family_objects" / "standing_cup.toml")
CAN = str(HERE / "unseen_objects" / "standing_can.toml")
FLAT_BOX = str(HERE / "family_objects" / "flat_box.toml")


@pytest.fixture(scope="module")
def kin():
    return HandKinematics()


def cloud_of(obj, seed: int = 0) -> np.ndarray:
    """The ideal rig's segmented cloud of `obj` (name, file or ObjectSpec) at rest."""
    rig = build_rig("ideal", obj, seed)
    rig.wait(0.3)
    return np.asarray(rig.camera.capture_object_cloud())


def flat_box(height: float) -> ObjectSpec:
    return ObjectSpec("low_box", "rigid", "box", (0.14, 0.07, height), 0.08, 0.6)


@pytest.mark.parametrize("obj", [BOX, CAN])
def test_standing_object_gets_a_lateral_plan(kin, obj):
    plan = plan_grasp(cloud_of(obj), kin, PlannerOptions(families=("lateral",)))
    assert plan.family == "lateral" and plan.kind == "lateral"
    R = plan.wrist.rotation
    assert abs(R[2, 2]) < 0.3  # palm z close to horizontal: the hand beside the object
    assert plan.wrist.position[2] >= 0.05  # inside the wrist's box (`workspace`)
    assert abs(plan.approach[2]) < 1e-9 and np.linalg.norm(plan.approach) == pytest.approx(1)
    z = {c.finger: c.point[2] for c in plan.contacts}
    assert z["index"] < z["middle"] - 0.03  # stacked up the side, the index lowest
    thumb = plan.contact("thumb").normal
    assert all(thumb @ c.normal < -0.9 for c in plan.contacts if c.finger != "thumb")
    assert np.isfinite(plan.capacity) and plan.capacity > 0
    assert plan.capacity == pytest.approx(estimated_capacity(plan, kin, PlannerOptions()))


def test_lateral_capacity_holds_the_standing_box(kin):
    """The estimate (nominal friction, no truth) already carries 1.2 x the box's weight."""
    plan = plan_grasp(cloud_of(BOX), kin, PlannerOptions(families=("lateral",)))
    weight = get_object(BOX).mass * GRAVITY
    assert plan.capacity / weight >= 1.2


def test_no_lateral_grasp_puts_the_palm_below_the_wrist_box(kin):
    """The 100 mm cup is too low for two stacked pads with the palm 50 mm up."""
    with pytest.raises(GraspPlanningError, match="lateral") as info:
        plan_grasp(cloud_of(CUP), kin, PlannerOptions(families=("lateral",)))
    assert info.value.reason == "too_small"


def test_low_objects_use_the_flat_family(kin):
    low = plan_grasp(cloud_of(FLAT_BOX), kin)
    assert low.family == "flat" and low.kind == "pinch"
    # 15 mm: too low for a pinch from above (18 mm), an edge pinch with the pads' centres
    # below the top
    edge = plan_grasp(cloud_of(flat_box(0.015)), kin)
    assert edge.family == "flat" and edge.kind == "edge"
    assert edge.grasp_height < 0.015
    with pytest.raises(GraspPlanningError) as info:  # a 10 mm tool: no pad reaches its edge
        plan_grasp(cloud_of(flat_box(0.010)), kin)
    assert info.value.reason == "too_small"
    with pytest.raises(GraspPlanningError):
        plan_grasp(cloud_of(flat_box(0.015)), kin, PlannerOptions(families=("top",)))


def test_planner_chooses_by_capacity(kin):
    plan = plan_grasp(cloud_of(CAN), kin)
    assert {plan.family, *(a.family for a in plan.alternatives)} == {"top", "lateral"}
    options = PlannerOptions()
    best = {p.family: p.capacity for p in (plan, *plan.alternatives)}
    margin = {f: (1.0 if f == "top" else options.family_margin) for f in best}
    assert max(best, key=lambda f: best[f] / margin[f]) == plan.family
    # the rule itself, on made-up capacities
    fake = {f: SimpleNamespace(family=f, capacity=c) for f, c in
            (("top", 2.0), ("lateral", 2.2), ("flat", float("nan")))}  # fmt: skip
    assert choose(fake, options).family == "top"  # 10% more is within the 15% margin
    fake["lateral"].capacity = 2.4
    assert choose(fake, options).family == "lateral"
    assert choose({"lateral": fake["lateral"]}, options).family == "lateral"


def test_family_options_are_checked():
    with pytest.raises(ValueError, match="families"):
        PlannerOptions(families=("sideways",))
    with pytest.raises(ValueError, match="family_margin"):
        PlannerOptions(family_margin=0.5)
    with pytest.raises(ValueError, match="torque_limit"):
        PlannerOptions(torque_limit=float("nan"))
    assert set(PlannerOptions().families) == set(FAMILIES)


def test_approach_comes_in_sideways_for_a_lateral_grasp(kin):
    plan = plan_grasp(cloud_of(BOX), kin, PlannerOptions(families=("lateral",)))
    start = plan.wrist.__class__(np.array([-0.3, 0.0, 0.3]), np.eye(3))
    path = approach(start, plan.wrist, clearance=0.10, duration=2.0, direction=plan.approach)
    end = path.pose(path.duration).position
    before = path.pose(0.65 * path.duration).position  # the start of the last leg
    assert np.allclose(end, plan.wrist.position)
    leg = end - before
    assert abs(leg[2]) < 1e-9 and leg @ np.asarray(plan.approach) == pytest.approx(0.10)
    assert approach_for(plan.wrist.rotation) == pytest.approx(plan.approach)
    down = approach(start, plan.wrist, clearance=0.10)  # the default: straight down
    assert down.pose(0.6 * 2.0).position == pytest.approx(plan.wrist.position + [0, 0, 0.1])
    with pytest.raises(ValueError, match="unit"):
        approach(start, plan.wrist, direction=(0.0, 0.0, 2.0))


def test_grasp_files_keep_working(kin, tmp_path):
    plan = plan_grasp(cloud_of(BOX), kin, PlannerOptions(families=("lateral",)))
    path = save_grasp(tmp_path / "lateral.json", plan, "standing_box")
    loaded = load_grasp(path)
    assert isinstance(loaded, GraspTarget)
    assert np.allclose(loaded.q_pregrasp, plan.q_pregrasp)
    assert np.allclose(loaded.wrist.rotation, plan.wrist.rotation, atol=1e-9)
    # the Episode takes a file's approach from its palm: sideways here, down for a top grasp
    assert approach_for(loaded.wrist.rotation) == pytest.approx(plan.approach)
    top = plan_grasp(cloud_of("white_box"), kin)
    assert approach_for(GraspTarget.from_plan(top).wrist.rotation) == (0.0, 0.0, -1.0)


def test_lateral_episode_holds_the_standing_box():
    """A short episode: the hand comes in from the side, closes and carries the box."""
    from tacdexgrasp.episode import Episode, EpisodeConfig

    config = EpisodeConfig(
        object=BOX, method="robust", planner=PlannerOptions(families=("lateral",))
    )
    result = Episode(config).run()
    assert result.grasp_family == "lateral"
    assert result.success, result.failure_reason
    assert result.holdable
