"""The realistic rig: the real LEAP hand's and Tac3D's imperfections, varied per episode.

Servos: XC330 firmware in current-based position control (sim.xc330) behind a Dynamixel bus
(sim.bus). Sensors: Tac3D timing, noise and calibration (sim.tac3d). Per episode, a seeded
draw (sim.variation) sets each servo's current gain, torque constant, zero offset, friction
and backlash, each pad's force scale, noise and calibration, and the object's mass and
friction; `rig.variation` records it. The physics (gravity, contacts, friction cones) is the
ideal rig's.
"""

from __future__ import annotations

from tacdexgrasp.core.trajectories import Pose
from tacdexgrasp.objects import ObjectSpec, get_object
from tacdexgrasp.sim.bus import BusConfig
from tacdexgrasp.sim.bus_hand import BusHand
from tacdexgrasp.sim.rig import DEFAULT_WRIST_POSE, SimRig
from tacdexgrasp.sim.scene import TABLE_TOP_Z, build_scene
from tacdexgrasp.sim.servo import ServoConfig
from tacdexgrasp.sim.tac3d import Tac3DConfig, Tac3DStream
from tacdexgrasp.sim.variation import RigVariation, VariationRanges, draw_variation
from tacdexgrasp.sim.xc330 import XC330Config, xc330_actuators


class RealisticRig(SimRig):
    """A SimRig with XC330 servos on a bus, Tac3D sensors and a drawn variation.

    servo: the nominal servo (XC330Config); tactile: the sensor (Tac3DConfig); bus: BusConfig;
    ranges: what is drawn (VariationRanges; `VariationRanges.nominal()` draws nothing). The
    object gets the drawn mass and friction (`object_spec` is the drawn object).
    """

    kind = "realistic"

    def __init__(
        self,
        obj: ObjectSpec | str | None = None,
        object_position=(0.0, 0.0, TABLE_TOP_Z),
        object_yaw: float = 0.0,
        wrist_pose: Pose = DEFAULT_WRIST_POSE,
        servo: XC330Config | None = None,
        tactile: Tac3DConfig | None = None,
        seed: int = 0,
        bus: BusConfig | None = None,
        ranges: VariationRanges | None = None,
    ):
        servo = servo or XC330Config()
        spec = get_object(obj) if isinstance(obj, str) else obj
        self.variation: RigVariation = draw_variation(
            ranges or VariationRanges(), seed, spec, servo
        )
        self.bus_config = bus or BusConfig()
        super().__init__(
            self.variation.apply_to_object(spec),
            object_position,
            object_yaw,
            wrist_pose,
            servo=servo,
            tactile=tactile or Tac3DConfig(),
            seed=seed,
        )

    def _build_spec(self, wrist_pose: Pose, place):
        spec = build_scene(ServoConfig(), wrist_pose.position, wrist_pose.rotation, place)
        xc330_actuators(spec, self.servo)
        return spec

    def _make_hand(self) -> BusHand:
        return BusHand(self, self.servo, self.variation.servos, self.bus_config)

    def _make_sensors(self, seed: int) -> Tac3DStream:
        return Tac3DStream(self.model, self.tactile_config, self.variation.pads, seed=seed)
