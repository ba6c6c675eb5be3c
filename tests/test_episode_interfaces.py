"""The Episode drives only the hardware interfaces: it runs on a rig without ground truth."""

import numpy as np

from tacdexgrasp.episode import Episode, EpisodeConfig, Stage, StageError
from tacdexgrasp.runtime.rigs import build_rig

RIG_MEMBERS = {"hand", "sensors", "wrist", "camera", "truth", "object_spec", "tactile_rate_hz",
               "taxel_grid", "time", "wait_for_frame", "wait",
               "kind", "variation", "can_calibrate", "estopped", "estop", "rearm", "calibrate",
               "status_line"}
"""What `tacdexgrasp.core.hardware.Rig` offers (its core and its optional capabilities)."""


def test_the_rig_members_are_the_protocols():
    from tacdexgrasp.core.hardware import Rig, RigCapabilities

    declared = set(Rig.__annotations__) | {
        name for name, value in vars(Rig).items()
        if not name.startswith("_") and (callable(value) or isinstance(value, property))
    }
    assert declared == RIG_MEMBERS
    offered = {n for n in dir(RigCapabilities) if not n.startswith("_")}
    assert offered == {"kind", "variation", "can_calibrate", "estopped", "estop", "rearm",
                       "calibrate", "status_line"}


class HardwareLikeRig:
    """A simulated rig seen only through the Rig protocol, with no simulator truth, as a
    real LEAP hand with Tac3D sensors would be. Anything else raises AttributeError."""

    def __init__(self, rig):
        self._rig = rig
        self.truth = None
        self.touched: set[str] = set()

    def __getattr__(self, name):
        if name not in RIG_MEMBERS:
            raise AttributeError(f"the Episode reached past the Rig interface: {name}")
        self.touched.add(name)
        return getattr(self._rig, name)


def test_an_episode_runs_on_the_hardware_interfaces_alone():
    config = EpisodeConfig(object="white_box", scenario="lift_hold", rig="ideal")
    sim = build_rig(config.rig, config.object, config.seed)
    rig = HardwareLikeRig(sim)
    ep = Episode(config, rig=rig)
    records = []
    ep.run(on_tick=records.append)
    assert ep.stage == Stage.DONE
    assert {"hand", "sensors", "wrist", "camera", "wait_for_frame"} <= rig.touched
    # without truth, the record leaves the object's state unknown instead of guessing it
    assert np.all(np.isnan(records[-1].object_position)) and np.isnan(records[-1].mass_true)
    # the grasp held: the simulator, unseen by the Episode, still has the object up
    assert sim.truth.object_pose()[0][2] > 0.05 and not sim.truth.touches_table()
    try:
        ep.add_mass(0.01)
    except StageError as exc:
        assert "by hand" in str(exc)
    else:
        raise AssertionError("a rig without a simulator cannot add mass")
