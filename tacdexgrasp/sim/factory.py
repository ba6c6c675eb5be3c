"""Build a simulated rig of a named kind: the one entry point for the app and the Episode.

`realistic` (the default): XC330 servos on a Dynamixel bus, Tac3D sensors, a per-episode
seeded variation (sim.realistic_rig). `ideal`: nominal position servos and sensors, exactly
the rig before the realistic one existed, kept for debugging.
"""

from __future__ import annotations

from tacdexgrasp.core.trajectories import Pose
from tacdexgrasp.objects import ObjectSpec
from tacdexgrasp.sim.bus import BusConfig
from tacdexgrasp.sim.realistic_rig import RealisticRig
from tacdexgrasp.sim.rig import DEFAULT_WRIST_POSE, SimRig
from tacdexgrasp.sim.scene import TABLE_TOP_Z
from tacdexgrasp.sim.servo import ServoConfig
from tacdexgrasp.sim.tac3d import Tac3DConfig
from tacdexgrasp.sim.tactile import TactileConfig
from tacdexgrasp.sim.variation import VariationRanges
from tacdexgrasp.sim.xc330 import MAX_GOAL_CURRENT, XC330Config

RIG_KINDS = ("realistic", "ideal")
"""Simulated rig kinds, the default first."""


def _check_kind(kind: str) -> None:
    if kind not in RIG_KINDS:
        raise ValueError(f"unknown rig kind {kind!r}; valid kinds: {', '.join(RIG_KINDS)}")


def default_tactile(kind: str = "realistic", rows: int = 10, cols: int = 10) -> TactileConfig:
    """The sensor configuration of a rig kind with a rows x cols grid (20 x 20: the real
    Tac3D's points)."""
    _check_kind(kind)
    cls = Tac3DConfig if kind == "realistic" else TactileConfig
    return cls(rows=rows, cols=cols)


def servo_with_goal_current(kind: str, milliamps: float | None):
    """The servo configuration of rig `kind` with the servos' goal current at `milliamps` [mA]
    (the LEAP hand's current limit, written at start-up; both kinds' own is the full hand's
    550 mA, `leap_hand.FULL_HAND_CURRENT`; 350 mA models the LEAP Hand lite); None: the kind's
    own configuration (returned as None). ValueError outside (0, 550] mA, the limit the LEAP
    hand's README allows."""
    _check_kind(kind)
    if milliamps is None:
        return None
    limit = MAX_GOAL_CURRENT * 1000.0
    if isinstance(milliamps, bool) or not isinstance(milliamps, (int, float)) or not (
        0.0 < milliamps <= limit
    ):
        raise ValueError(
            f"goal current must be in (0, {limit:g}] mA (the LEAP hand's limit), got {milliamps!r}"
        )
    amps = float(milliamps) / 1000.0
    if kind == "ideal":
        return ServoConfig(current_limit=amps)
    return XC330Config(goal_current=amps)


def make_sim_rig(
    kind: str = "realistic",
    obj: ObjectSpec | str | None = None,
    object_position=(0.0, 0.0, TABLE_TOP_Z),
    object_yaw: float = 0.0,
    seed: int = 0,
    servo: ServoConfig | XC330Config | None = None,
    tactile: TactileConfig | None = None,
    *,
    bus: BusConfig | None = None,
    ranges: VariationRanges | None = None,
    wrist_pose: Pose = DEFAULT_WRIST_POSE,
) -> SimRig:
    """A simulated rig of `kind` with `obj` resting at `object_position` [m], `object_yaw`.

    seed: the sensors' random draws and, for `realistic`, the rig's variation (same seed,
    same rig). servo: ServoConfig (ideal) or XC330Config (realistic); tactile: TactileConfig
    (ideal) or Tac3DConfig (realistic); None gives the kind's own. bus, ranges: the realistic
    rig's bus timing and variation ranges.
    """
    _check_kind(kind)
    if kind == "ideal":
        if servo is not None and not isinstance(servo, ServoConfig):
            raise TypeError(f"the ideal rig takes a ServoConfig, got {type(servo).__name__}")
        if isinstance(tactile, Tac3DConfig):
            raise TypeError("the ideal rig takes a TactileConfig, not a Tac3DConfig")
        if bus is not None or ranges is not None:
            raise TypeError("the ideal rig has no bus and draws no variation (bus, ranges)")
        return SimRig(
            obj, object_position, object_yaw, wrist_pose, servo=servo, tactile=tactile, seed=seed
        )
    if servo is not None and not isinstance(servo, XC330Config):
        raise TypeError(f"the realistic rig takes an XC330Config, got {type(servo).__name__}")
    if tactile is not None and not isinstance(tactile, Tac3DConfig):
        raise TypeError(
            "the realistic rig takes a Tac3DConfig (e.g. default_tactile('realistic', 20, 20)),"
            f" got {type(tactile).__name__}"
        )
    return RealisticRig(
        obj,
        object_position,
        object_yaw,
        wrist_pose,
        servo=servo,
        tactile=tactile,
        seed=seed,
        bus=bus,
        ranges=ranges,
    )
