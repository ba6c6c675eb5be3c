"""What defines one episode (`EpisodeConfig`), and the one builder of it from a front end's
options (`episode_config`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.registry import DEFAULT_METHOD
from tacdexgrasp.control.sensor_health import SensorHealthParams
from tacdexgrasp.planning.grasp_file import GraspTarget
from tacdexgrasp.planning.grasp_planner import GraspPlan, PlannerOptions
from tacdexgrasp.runtime.metrics import SuccessCriteria

if TYPE_CHECKING:
    from tacdexgrasp.objects import ObjectSpec
    from tacdexgrasp.sim.servo import ServoConfig
    from tacdexgrasp.sim.tactile import TactileConfig
    from tacdexgrasp.sim.xc330 import XC330Config


@dataclass(frozen=True)
class EpisodeConfig:
    """Everything that defines one episode.

    object: built-in name, object file path, or ObjectSpec. seed: varies the object pose
    (yaw, position by a few mm) and, with `vary_object`, its mass and friction by a few %.
    rig: which rig to build (`tacdexgrasp.runtime.rigs.build_rig`). force_scale: the disturbance
    scenarios push with this many times the object's weight. servo, tactile: override the
    rig's servo and tactile configuration (None: the rig kind's own). health: the sensor
    checks' thresholds (`control.sensor_health`).
    """

    object: str | ObjectSpec = "white_box"
    method: str = "tacdexgrasp"
    scenario: str = "transport"
    seed: int = 0
    vary_object: bool = False
    rig: str = "realistic"
    force_scale: float = 1.0
    params: ControllerParams = field(default_factory=ControllerParams)
    servo: ServoConfig | XC330Config | None = None
    tactile: TactileConfig | None = None
    planner: PlannerOptions = field(default_factory=PlannerOptions)
    criteria: SuccessCriteria = field(default_factory=SuccessCriteria)
    external_grasp: GraspPlan | GraspTarget | None = None
    health: SensorHealthParams = field(default_factory=SensorHealthParams)


def episode_config(
    object: str | ObjectSpec = "white_box",
    method: str = DEFAULT_METHOD,
    scenario: str = "transport",
    seed: int = 0,
    rig: str = "realistic",
    *,
    params: ControllerParams | None = None,
    servo: ServoConfig | XC330Config | None = None,
    force_scale: float = 1.0,
    external_grasp: GraspPlan | GraspTarget | None = None,
) -> EpisodeConfig:
    """The EpisodeConfig of a front end's options, built alike by the CLI's run, the console,
    the bench (and its shared starts), the fault bench and perf: a seed above 0 also varies
    the object (`vary_object`); params None: the defaults; servo None: the rig kind's own
    (`rigs.servo_at_current` gives the one of a goal current)."""
    return EpisodeConfig(
        object=object,
        method=method,
        scenario=scenario,
        seed=int(seed),
        vary_object=int(seed) > 0,
        rig=rig,
        force_scale=force_scale,
        params=params if params is not None else ControllerParams(),
        servo=servo,
        external_grasp=external_grasp,
    )
