"""The simulated rig's disturbances and its hardware interfaces."""

import numpy as np
import pytest

from tacdexgrasp.core import hardware
from tacdexgrasp.core.trajectories import Pose
from tacdexgrasp.sim.rig import SimRig


def test_push_moves_the_object_for_its_duration_only():
    rig = SimRig("white_box")
    rig.step_for(0.2)
    p0 = rig.object.pose(rig.data)[0]
    rig.push([0.0, 2.0, 0.0], 0.1)
    rig.step_for(0.6)
    p1 = rig.object.pose(rig.data)[0]
    assert p1[1] - p0[1] > 0.005
    assert not rig.data.xfrc_applied.any()  # the push ended


def test_mass_and_friction_changes_and_bad_values():
    rig = SimRig("cup")
    rig.add_mass(0.03)
    assert rig.object_mass() == pytest.approx(0.04)
    rig.set_friction(0.9)
    assert rig.object.friction(rig.model) == pytest.approx(0.9)
    for bad in (-0.01, float("nan")):
        with pytest.raises(ValueError, match="added mass"):
            rig.add_mass(bad)
    with pytest.raises(ValueError, match="push force"):
        rig.push([np.nan, 0, 0], 0.1)
    with pytest.raises(ValueError, match="friction"):
        rig.set_friction(0.0)


def test_wrist_follows_commands_and_reports_motion():
    rig = SimRig(None)
    start = rig.wrist.state()
    rig.wrist.command_pose(start.position + [0.0, 0.0, 0.05], start.rotation)
    assert rig.wrist.busy
    rig.step_for(0.25)
    moving = rig.wrist.state()
    assert moving.velocity[2] > 0.01
    rig.step_for(1.0)
    assert not rig.wrist.busy
    assert rig.wrist.state().position[2] == pytest.approx(start.position[2] + 0.05, abs=0.002)


def test_rig_parts_implement_the_hardware_interfaces():
    rig = SimRig(None, wrist_pose=Pose(np.array([0.0, 0.0, 0.3]), np.eye(3)))
    rig.step_until_frame()
    for part, iface in ((rig.hand, hardware.Hand), (rig.sensors, hardware.TactileSensors),
                        (rig.wrist, hardware.Wrist)):
        for name in iface.__dict__:
            if not name.startswith("_"):
                assert hasattr(part, name), (type(part).__name__, name)
    frame = rig.sensors.latest()
    assert set(frame.pads) == {"thumb", "index", "middle", "ring"}
    assert frame.pads["index"].taxel_forces.shape == (10, 10, 3)
