"""Algorithm 1 on a rig: predict, grasp, transport, as a tick-driven stage machine.

`Episode` owns the rig, the method and the stage. It drives only the hardware interfaces of
`tacdexgrasp.hardware` (hand, tactile sensors, wrist, camera); the simulator's ground truth
(`rig.truth`), when there is one, feeds the metrics and the record. Every `tick()` waits for
the next tactile frame and runs the current stage's logic once; the console calls it in its
loop, `run()` drives a whole headless episode and returns its metrics.

Faults, and what the Episode does about them (all listed in `faults`, in each TickRecord's
`faults` while active, and in the result's `faults`):

- Every frame goes through `control.sensor_health.SensorHealth` before the controller sees
  it. A faulty pad (dead, non-finite, dropped out, noisy) is out of use for the rest of the
  episode: its readings never reach the controller, its finger holds the joint command it
  had when the fault was found (it neither closes further nor lets go), and its last reading
  in contact stands in for it, so that the allocation and the weight estimate go on counting
  the load it carries; the other fingers hold the object as far as the allocation allows.
- A stale frame (or one with fewer than two healthy pads of the grasp, or one already acted
  on) is never acted on: the last joint command is held. If no good frame comes within
  `health.set_down_after` while the object is carried, the wrist retraces the lift path
  back down to the table at the scenario's own pace (stage `setdown`), the hand opens, and
  the episode fails with the reason ("set down after ..."); before the lift the hand just
  opens.
- The allocator failing (any exception; the method holds its last good targets) is the
  `solver` fault; failing for `health.solver_timeout` in a row while the object is held, it
  sets the object down the same way.
- A joint command with a non-finite value is never sent: the last one is held.
- A `RigFault` (a real rig's bus, sensor or arm stopped; `hardware.RigFault`) is caught in
  `tick()`: the rig has applied its E-stop, the Episode latches its own E-stop, fails with
  "rig fault: <cause>" and keeps it in `rig_fault`; `run()` then returns the result. Re-arm
  is refused after a fault (restart the rig).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import TYPE_CHECKING

import numpy as np

from tacdexgrasp.com_regrasp import ComStage
from tacdexgrasp.control.method import Observation, TickReport
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.registry import DEFAULT_METHOD, make_method
from tacdexgrasp.control.sensor_health import SensorHealth, SensorHealthParams
from tacdexgrasp.control.tactile_contacts import contacts_from_frame
from tacdexgrasp.hardware import Rig, RigFault
from tacdexgrasp.kinematics import HandKinematics
from tacdexgrasp.leap_hand import FINGER_JOINTS
from tacdexgrasp.metrics import EpisodeResult, MetricsTracker, SuccessCriteria
from tacdexgrasp.planning.force_floor import plan_force_floor
from tacdexgrasp.planning.grasp_file import GraspTarget
from tacdexgrasp.planning.grasp_planner import GraspPlan, GraspPlanningError, PlannerOptions
from tacdexgrasp.planning.grip_capacity import plan_capacity
from tacdexgrasp.planning.lateral import approach_for
from tacdexgrasp.planning.planner import plan_grasp
from tacdexgrasp.prediction import capture_cloud
from tacdexgrasp.rigs import build_rig
from tacdexgrasp.scenarios import Scenario, get_scenario
from tacdexgrasp.tick_record import TickRecord
from tacdexgrasp.trajectories import (
    Hold,
    Pausable,
    Pose,
    Shake,
    Trajectory,
    Waypoints,
    approach,
    letters,
)
from tacdexgrasp.types import FINGERS, GRAVITY
from tacdexgrasp.workspace import check_wrist_position

if TYPE_CHECKING:
    from tacdexgrasp.objects import ObjectSpec
    from tacdexgrasp.sim.servo import ServoConfig
    from tacdexgrasp.sim.tactile import TactileConfig
    from tacdexgrasp.sim.xc330 import XC330Config

NAN3 = np.full(3, np.nan)


class Stage(StrEnum):
    """Stages of an episode (Algorithm 1 plus the operator's release and E-stop)."""

    IDLE = "idle"
    PREDICTED = "predicted"
    APPROACH = "approach"
    CLOSING = "closing"
    GRASPED = "grasped"
    TRANSPORT = "transport"
    REGRASP = "regrasp"
    DONE = "done"
    RELEASE = "release"
    SETDOWN = "setdown"
    ESTOP = "estop"
    FAILED = "failed"


LEGAL: dict[str, frozenset[Stage]] = {
    "predict": frozenset({Stage.IDLE, Stage.PREDICTED, Stage.FAILED}),
    "grasp": frozenset({Stage.PREDICTED}),
    "transport": frozenset({Stage.GRASPED}),
    "release": frozenset({Stage.GRASPED, Stage.TRANSPORT, Stage.DONE}),
    "wrist": frozenset(Stage)
    - {Stage.APPROACH, Stage.CLOSING, Stage.SETDOWN, Stage.ESTOP, Stage.REGRASP},
    "calibrate": frozenset({Stage.IDLE, Stage.PREDICTED, Stage.RELEASE, Stage.FAILED}),
}
"""From which stages each operator action is allowed (never while the E-stop is latched).
"wrist" covers the operator's wrist motions (`shake`, `trace_letters`, `move_wrist`): not
while the hand approaches the pregrasp or closes, when the wrist must follow the grasp, nor
while it sets the object down after losing its sensing or to grasp it again (`regrasp`).
"calibrate" (re-zero a real rig's tactile sensors) only while no finger touches anything, and
only on a rig that can."""

HOLDING = frozenset({Stage.GRASPED, Stage.TRANSPORT, Stage.DONE})
"""Stages in which the hand holds the object."""

ENGAGED = HOLDING | {Stage.CLOSING, Stage.SETDOWN}
"""Stages in which the fingers close on or press the object (sensor_health's dead-pad test)."""

GRASP_STAGE_TIMEOUT = 30.0
"""[s] longest approach plus closing before the grasp counts as failed: the approach (at most
6 s) and the largest closing that the parameters allow (n1 <= 200 steps of at most 3 tactile
frames at 30 Hz: 20 s), with margin. It does not grow with n1, so no value can hang `run`."""

OPEN_WAIT = 0.5
"""After setting the object down, how long the open hand waits before the episode ends [s]."""


class Retrace(Trajectory):
    """`inner` run backwards from its time `start` [s] to 0, at its own pace: the wrist goes
    back down the path it came up."""

    def __init__(self, inner: Trajectory, start: float):
        self.inner = inner
        self.start = max(float(start), 0.0)
        self.duration = self.start

    def pose(self, t: float) -> Pose:
        return self.inner.pose(self.start - min(max(t, 0.0), self.start))


@dataclass(frozen=True)
class EpisodeConfig:
    """Everything that defines one episode.

    object: built-in name, object file path, or ObjectSpec. seed: varies the object pose
    (yaw, position by a few mm) and, with `vary_object`, its mass and friction by a few %.
    rig: which rig to build (`tacdexgrasp.rigs.build_rig`). force_scale: the disturbance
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


class StageError(RuntimeError):
    """An operator action that the current stage does not allow."""


class Episode:
    """One grasp on a rig (see module doc).

    rig: the rig to drive; None builds the one `config` names (`tacdexgrasp.rigs.build_rig`).
    """

    def __init__(self, config: EpisodeConfig, rig: Rig | None = None):
        if rig is None:
            rig = build_rig(
                config.rig,
                config.object,
                config.seed,
                config.vary_object,
                config.servo,
                config.tactile,
            )
        self.rig: Rig = rig
        self.config = replace(config, params=self._with_rig_limits(config.params))
        config = self.config
        self.truth = rig.truth
        self.object_spec: ObjectSpec = rig.object_spec
        self.kin = HandKinematics()
        self.method = make_method(config.method, config.params, rig.hand.lower, rig.hand.upper)
        self.scenario: Scenario = get_scenario(config.scenario)
        variation = rig.variation
        self.metrics = MetricsTracker(
            config.criteria, self.object_spec, rig=rig.kind,
            rig_variation=variation.to_dict() if variation is not None else None,
        )
        self.stage = Stage.IDLE
        self.plan: GraspPlan | None = config.external_grasp
        if self.plan is not None:
            self.stage = Stage.PREDICTED
        self.failure: str = ""
        self.tick_count = 0
        self._grasp_limit: float | None = None
        """[s] rig time by which the grasping stage must have finished (set by the approach)."""
        self._approach_end = self._grasp_end = -1
        """tick_count when `run_approach` / `run_grasp` returned (where `switch_method` may
        act)."""
        self.last_report = TickReport(self.rig.hand.target)
        self.last_record: TickRecord | None = None
        self._events: list[str] = []
        self._transport_t0 = 0.0
        self._pending_events: list = []
        self._pours: list[list[float]] = []
        self._trajectory = None
        self._estop = False
        self.health = SensorHealth(config.health)
        self.metrics.faults = self.health.faults
        self.faults = self.health.faults
        """Every fault found so far (`sensor_health.Fault`), in the order found."""
        self.rig_fault: str | None = None
        """The rig's fault (`hardware.RigFault`) that ended the episode, or None."""
        self._cloud: np.ndarray | None = None  # the cloud the plan came from
        self.com: ComStage | None = None
        """The centre-of-mass probe and regrasps (`com_regrasp`), for a method that probes."""
        self._com_truth: float = float("nan")  # analysis only: the true offset at the probe
        self.health_check = None
        self._raw_frame = None
        self._last_good: float | None = None
        self._frozen: dict[str, np.ndarray] = {}
        self._set_down: dict | None = None
        self._solver_since: float | None = None
        self._control_stage = ""  # the stage whose logic ran on this tick's frame
        self._params_json = json.dumps(config.params.to_dict())  # recorded when it changes
        if rig.estopped:  # a shared real rig left E-stopped: stay so
            self._estop = True
            self.stage = Stage.ESTOP

    # -- operator actions ---------------------------------------------------------------
    def _require(self, action: str, label: str | None = None) -> None:
        """Raise StageError unless `action` (a LEGAL key) is legal now; `label` names it."""
        label = label or action
        if self._estop:
            raise StageError(f"{label}: the E-stop is latched; re-arm first")
        if self.stage not in LEGAL[action]:
            allowed = ", ".join(s.value for s in Stage if s in LEGAL[action])
            raise StageError(
                f"{label} is not allowed in stage {self.stage.value!r} (only in {allowed})"
            )

    def can(self, action: str) -> bool:
        """Whether `action` (a LEGAL key: "predict", "grasp", "transport", "release", "wrist"
        or "calibrate") is legal now."""
        if action == "calibrate" and not self.rig.can_calibrate:
            return False
        return not self._estop and self.stage in LEGAL.get(action, frozenset())

    def predict(self) -> GraspPlan | None:
        """Prediction stage: capture a segmented point cloud and plan a grasp from it."""
        self._require("predict")
        try:
            self._cloud = capture_cloud(self.rig.camera)
            self.plan = plan_grasp(self._cloud, self.kin, self._planner_options())
        except GraspPlanningError as exc:
            self._fail(f"grasp planning failed: {exc}")
            return None
        self._set_stage(Stage.PREDICTED)
        return self.plan

    def _planner_options(self) -> PlannerOptions:
        """The configured planner options, the capacity estimate's torque limit set from the
        rig's own (`hardware.Hand.torque_limit`) unless configured."""
        options = self.config.planner
        if options.torque_limit is None:
            options = replace(options, torque_limit=float(self.rig.hand.torque_limit))
        return options

    def grasp(self) -> None:
        """Grasping stage: move to the pregrasp, then close the fingers onto the object."""
        self._require("grasp")
        plan = self.plan
        assert plan is not None
        self._frozen.clear()
        self._measure_capacity(plan)
        planned = isinstance(plan, GraspPlan)  # else a grasp file's GraspTarget
        self.metrics.grasp_family = plan.family if planned else ""
        self.rig.hand.command(plan.q_pregrasp)
        start = self.rig.wrist.commanded_pose()
        target = plan.wrist if plan.wrist is not None else start  # joints-only grasp files
        # a lateral grasp comes in sideways; a grasp file's from its palm's rotation
        direction = plan.approach if planned else approach_for(target.rotation)
        self.rig.wrist.follow(
            approach(start, target, clearance=0.10, duration=2.0, direction=direction)
        )
        self._set_stage(Stage.APPROACH)

    def _measure_capacity(self, plan) -> None:
        """The plan's grip capacity and force floor from the simulation's truth, for the
        metrics (analysis figures: no controller sees them). Only for a planned grasp (a grasp
        file names no contacts) on a simulated rig."""
        if not isinstance(plan, GraspPlan) or self.truth is None:
            return
        if plan.wrist is None or not plan.contacts:
            return
        truth = self.truth
        weight = truth.object_mass() * GRAVITY
        mu, com = truth.object_friction(), truth.object_com()
        self.metrics.grip_capacity = plan_capacity(
            plan, self.kin, self.rig.hand.torque_limit, mu, weight, com
        )
        self.metrics.force_floor = plan_force_floor(
            plan, self.kin, self.rig.hand.torque_limit, mu, weight, com
        )

    def transport(self) -> None:
        """Transport stage: the wrist follows the scenario while the method holds the object."""
        self._require("transport")
        start = self.rig.wrist.commanded_pose()
        self._trajectory = Pausable(self.scenario.trajectory(start))
        self.rig.wrist.follow(self._trajectory)
        self._transport_t0 = self.rig.time
        self._gate_open = not self.method.composition.gates_lift
        self._gate_since: float | None = None
        self._pending_events = sorted(self.scenario.events, key=lambda e: e.time)
        self.metrics.start_transport(self.rig.time)
        self._start_com_probe()
        self._set_stage(Stage.TRANSPORT)

    # -- the centre-of-mass stage (com_regrasp) ----------------------------------------
    def _start_com_probe(self) -> None:
        """Probe this lift for the centre of mass, for a method that does
        (`Composition.probes_com` and `robust.com_probe`) on an elongated planned grasp."""
        probes = self.method.composition.probes_com and self.config.params.robust.com_probe
        if self.com is None:
            if not probes or self._cloud is None:
                return
            self.com = ComStage(self, self._cloud)
        if ComStage.applies(self.plan, self.com.params):
            self.com.start_lift(self.plan)
            self._com_truth = float("nan")

    def _probe_com(self, obs: Observation) -> bool:
        """One tick of the probe during the lift; True when it has sent the episode back to
        grasp (stage `regrasp`)."""
        com = self.com
        if com is None or com.probe is None:
            return False
        t_lift = self._trajectory.local_time(self.rig.time - self._transport_t0)
        first = com.probe.ref is None
        fired = com.on_lift(obs, t_lift, self.scenario.gate_time)
        if first and com.probe is not None and com.probe.ref is not None:
            self._com_truth = self._true_com_offset(com.probe)
        if com.probe is None and com.estimate is not None:  # the probe concluded
            self.metrics.com_estimated(com.estimate.s, com.estimate.offset - self._com_truth,
                                       com.regrasps)
        if fired:
            self.metrics.regrasp(com.regrasps)
            self._set_stage(Stage.REGRASP)
        return fired

    def _true_com_offset(self, probe) -> float:
        """Analysis only (the metrics): the true centre of mass's offset [m] along the
        probe's long axis from the grip it starts from; NaN without the truth."""
        com = self.truth.object_com() if self.truth is not None else None
        if com is None:
            return float("nan")
        return float((com - probe.centre) @ probe.e_s) - probe.grip

    def lift_start_pose(self) -> Pose:
        """Where the wrist was when this lift began (the grasp pose)."""
        return self._trajectory.inner.pose(0.0)

    def open_hand(self) -> None:
        """Open the hand to the plan's pregrasp (the wrist keeps its motion)."""
        self.rig.hand.command(self.plan.q_pregrasp)
        self.last_report = TickReport(self.rig.hand.target)

    def begin_closing(self, plan: GraspPlan) -> None:
        """Close again with `plan` from its pregrasp, the wrist at its grasp (a regrasp); the
        lift follows the closing at once."""
        self.plan = plan
        self._frozen.clear()
        self._measure_capacity(plan)
        self.metrics.grasp_family = plan.family
        self.method.begin(plan.q_pregrasp, plan.dq_grasp, plan.fingers)
        self.metrics.start_grasp(self.rig.time)
        self._grasp_limit = self.rig.time + GRASP_STAGE_TIMEOUT
        self._set_stage(Stage.CLOSING)

    def release(self) -> None:
        """Open the hand to the pregrasp and hold the wrist where it is."""
        self._require("release")
        self._open_and_hold()
        self._set_stage(Stage.RELEASE)

    def estop(self) -> None:
        """Latching emergency stop: open the hand, hold the wrist, refuse actions until rearm;
        a rig with its own E-stop (`rig.estop()`, the real rig's hand policy and arm stop)
        applies it too."""
        self._estop = True
        try:
            self._open_and_hold()
        finally:
            self.rig.estop()
            self._set_stage(Stage.ESTOP)

    def rearm(self) -> None:
        """Clear the E-stop (and the rig's, `rig.rearm()`); the episode continues from idle.
        StageError when the rig refuses (after a rig fault)."""
        if not self._estop:
            return
        if self.rig_fault is not None:
            raise StageError(f"re-arm: the rig faulted ({self.rig_fault}); restart the rig")
        try:
            self.rig.rearm()
        except RigFault as exc:
            raise StageError(f"re-arm: {exc}") from None
        self._estop = False
        self._set_stage(Stage.IDLE)

    @property
    def estopped(self) -> bool:
        return self._estop

    def rig_status(self) -> str:
        """The rig's own status line (a real rig's measured rates and fault,
        `rig.status_line()`), "" for a rig without one."""
        return self.rig.status_line()

    @property
    def transport_started(self) -> float | None:
        """The rig time [s] at which the transport stage began (None before)."""
        return self._transport_t0 if self._trajectory is not None else None

    def _with_rig_limits(self, params: ControllerParams) -> ControllerParams:
        """`params` with the force caps' joint torque set from the rig driven (its hand's
        `torque_limit` at the configured current [N*m]): the one place the controller learns
        how strong its hand is; a value given in the parameters is replaced (None: the
        defaults)."""
        params = params if params is not None else ControllerParams()
        return params.with_changes(joint_torque_cap=float(self.rig.hand.torque_limit))

    def update_params(self, params: ControllerParams) -> None:
        """Use new controller parameters from the next tick on (estimates are kept; the joint
        torque limit stays the rig's)."""
        params = self._with_rig_limits(params)
        self.method.update_params(params)
        self.config = replace(self.config, params=params)
        self._params_json = json.dumps(params.to_dict())
        self.note_event("controller parameters changed")

    def _open_and_hold(self) -> None:
        q_open = self.plan.q_pregrasp if self.plan is not None else np.zeros(16)
        self.rig.hand.command(q_open)
        self.last_report = TickReport(self.rig.hand.target)  # no stale force targets
        state = self.rig.wrist.state()
        self.rig.wrist.follow(Hold(Pose(state.position, state.rotation), 0.0))

    def _set_stage(self, stage: Stage) -> None:
        if stage != self.stage:
            self._events.append(f"stage {self.stage.value} -> {stage.value}")
        self.stage = stage

    def _fail(self, reason: str) -> None:
        self.failure = reason
        self.last_report = TickReport(self.rig.hand.target)
        self.metrics.fail(reason)
        self._set_stage(Stage.FAILED)

    def note_event(self, text: str) -> None:
        """Log an operator command or disturbance with the next tick's record."""
        self._events.append(text)

    # -- disturbances -------------------------------------------------------------------
    def _require_truth(self, what: str):
        if self.truth is None:
            raise StageError(f"{what}: this rig cannot apply it (no simulator); do it by hand")
        return self.truth

    def add_mass(self, dm: float) -> None:
        """Add `dm` [kg] to the object at once (simulated rigs only)."""
        truth = self._require_truth("add mass")
        truth.add_mass(dm)
        self.metrics.mass_changed(truth.object_mass())
        self.note_event(f"added {dm * 1000:.0f} g (object now {truth.object_mass() * 1000:.0f} g)")

    def pour(self, dm: float, duration: float) -> None:
        """Add `dm` [kg] gradually over `duration` [s], as rice poured into the cup."""
        if not np.isfinite(dm) or dm <= 0 or not duration > 0:
            raise ValueError(
                f"pour needs a mass > 0 kg and a duration > 0 s, got {dm!r}, {duration!r}"
            )
        self._require_truth("pour")
        self._pours.append([float(dm), float(dm) / float(duration)])
        self.note_event(f"pouring {dm * 1000:.0f} g over {duration:.1f} s")

    def _run_pours(self, dt: float) -> None:
        for pour in self._pours:
            step = min(pour[0], pour[1] * dt)
            if step > 0:
                self.truth.add_mass(step)
                pour[0] -= step
        self._pours = [p for p in self._pours if p[0] > 1e-9]
        self.metrics.mass_changed(self.truth.object_mass())

    def push(self, force, duration: float) -> None:
        """Push the object with `force` (3,) [N] for `duration` [s] (simulated rigs only)."""
        self._require_truth("push").push(force, duration)
        self.note_event(f"push {np.round(force, 3).tolist()} N for {duration:.2f} s")

    # -- operator wrist motions ---------------------------------------------------------------
    # The console moves the wrist only through these (each is legal where can("wrist") is), and
    # reads the rig only through the accessors below them.
    def allowed(self) -> dict[str, bool]:
        """Every operator action (LEGAL's keys, "wrist" included) -> whether it is legal now."""
        return {action: self.can(action) for action in LEGAL}

    def shake(
        self,
        amplitude: float,
        frequency: float,
        duration: float,
        axis=(0.0, 0.0, 1.0),
    ) -> None:
        """Shake the wrist about its commanded pose: +-`amplitude` [m] along `axis` (3,) (world,
        any length) at `frequency` [Hz] for `duration` [s]; limits 0.1 m, 10 Hz, 30 s."""
        self._require("wrist", "shake")
        if not (0 < amplitude <= 0.1 and 0 < frequency <= 10 and 0 < duration <= 30):
            raise ValueError(
                "shake: amplitude (0, 0.1] m, frequency (0, 10] Hz, duration (0, 30] s"
            )
        axis = np.asarray(axis, float)
        if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-9:
            raise ValueError(f"shake: the axis must be 3 finite numbers, not all 0, got {axis!r}")
        wrist = self.rig.wrist
        wrist.follow(Shake(wrist.commanded_pose(), amplitude, frequency, duration, axis))
        text = f"shake +-{amplitude * 100:.1f} cm at {frequency:g} Hz for {duration:g} s"
        self.note_event(f"operator: {text}")

    def trace_letters(self, text: str, size: float = 0.08) -> None:
        """Trace capital letters `text` in the vertical x-z plane from the commanded wrist pose,
        each `size` [m] high (0.01 to 0.2 m)."""
        self._require("wrist", "trace letters")
        if not 0.01 <= size <= 0.2:
            raise ValueError(f"letter size must be 0.01..0.2 m, got {size}")
        wrist = self.rig.wrist
        wrist.follow(letters(wrist.commanded_pose(), text, size=size))
        self.note_event(f"operator: trace letters {text!r}")

    def move_wrist(self, position, rotation) -> None:
        """Move the wrist to `position` (3,) [m] and `rotation` (3, 3) world-from-hand, within
        the arm's own speed limits (teleoperation)."""
        self._require("wrist", "moving the wrist")
        p, R = np.asarray(position, float), np.asarray(rotation, float)
        finite = np.isfinite(p).all() and np.isfinite(R).all()
        if p.shape != (3,) or R.shape != (3, 3) or not finite:
            raise ValueError("move wrist: needs a finite position (3,) [m] and rotation (3, 3)")
        check_wrist_position(p, "move wrist: position")
        self.rig.wrist.command_pose(p, R)

    def calibrate_sensors(self) -> list[str]:
        """Re-zero a real rig's tactile sensors (the Tac3D's calibrate command); the fingers
        reached. Only with no finger touching anything (LEGAL["calibrate"]): a sensor
        re-zeroed under load would read the grip as no force. ValueError in simulation or
        before any frame; StageError in another stage."""
        if not self.rig.can_calibrate:
            raise ValueError(
                "the simulated pads have no zero drift; a real rig's Tac3D sensors re-zero "
                "on this command"
            )
        self._require("calibrate", "calibrate sensors")
        reached = self.rig.calibrate()
        if not reached:
            raise ValueError("no sensor has sent a frame yet, so none can be reached")
        self.note_event(f"operator: calibrate sensors ({', '.join(reached)})")
        return reached

    @property
    def wrist_trajectory(self) -> Trajectory | None:
        """The trajectory the wrist follows now (a Hold when idle)."""
        return self.rig.wrist.trajectory

    def commanded_wrist_pose(self) -> Pose:
        """Where the wrist is being told to be now: position [m] and rotation (3, 3)."""
        return self.rig.wrist.commanded_pose()

    @property
    def time(self) -> float:
        """The rig's clock [s]."""
        return self.rig.time

    def object_surface(self, in_object_frame: bool = False) -> tuple[np.ndarray, np.ndarray] | None:
        """The object's true surface now, from the simulator (None without ground truth):
        vertices (k, 3) [m] in the world, or in the object frame if `in_object_frame`, and
        triangle faces (l, 3) as vertex indices."""
        if self.truth is None:
            return None
        vertices, faces = self.truth.surface_mesh()
        if in_object_frame:
            p, R = self.truth.object_pose()
            vertices = (vertices - p) @ R
        return vertices, faces

    # -- the tick -----------------------------------------------------------------------
    def observe(self) -> Observation | None:
        """The newest frame checked by the sensor health block (`health_check` keeps the
        outcome), as the controller may see it: faulty pads removed; None when there is no
        good new frame (stale, none yet, too few healthy pads, or the frame already acted
        on)."""
        frame = self._raw_frame = self.rig.sensors.latest()
        joints = self.rig.hand.joint_state()
        plan = self.plan
        closing = fingers = None
        if plan is not None:
            dq = np.asarray(plan.dq_grasp, float)
            closing = np.where(np.abs(dq) > 1e-4, np.sign(dq), 0.0)
            fingers = tuple(plan.fingers)
        check = self.health.check(
            frame,
            self.rig.time,
            joints.q,
            joints.dq,
            self.rig.hand.target,
            closing,
            fingers if fingers else FINGERS,
            self.stage in ENGAGED,
        )
        self.health_check = check
        self._freeze_faulty(check.faulty)
        if check.good and check.new:
            self._last_good = self.rig.time
        if check.usable is None or not check.good or not check.new:
            return None
        wrist = self.rig.wrist.state()
        self.kin.update(joints.q)
        threshold = self.config.params.contact_threshold
        contacts = contacts_from_frame(check.usable, self.kin, wrist, threshold)
        return Observation(check.usable, joints, wrist, contacts)

    def _freeze_faulty(self, faulty) -> None:
        """A finger whose pad is found faulty holds the joint command it has now."""
        for finger in faulty:
            if finger not in self._frozen:
                idx = list(FINGER_JOINTS[finger])
                self._frozen[finger] = self.rig.hand.target[idx]
                self.note_event(f"{finger} pad out of use: {self.health.faulty[finger].text}")

    def _guard(self, report: TickReport) -> TickReport:
        """The command to send: frozen fingers held, never a non-finite value."""
        q = np.array(report.q_target, float)
        for finger, q_frozen in self._frozen.items():
            q[list(FINGER_JOINTS[finger])] = q_frozen
        if not np.all(np.isfinite(q)):
            bad = int(np.sum(~np.isfinite(q)))
            self.health.report("command", "", self.rig.time, f"{bad} non-finite joint targets")
            q = self.rig.hand.target  # hold the last command
        else:
            self.health.clear("command")
        return replace(report, q_target=q)

    def tick(self) -> TickRecord:
        """Advance to the next tactile frame, check it, run the current stage once."""
        t_before = self.rig.time
        try:
            self.rig.wait_for_frame()
        except RigFault as exc:
            return self._on_rig_fault(exc)
        self.tick_count += 1
        if self._pours:
            self._run_pours(self.rig.time - t_before)
        self._control_stage = ""
        try:
            obs = self.observe()
            t0 = time.perf_counter()
            report = None
            if self.stage == Stage.SETDOWN:
                self._set_down_step()
            elif obs is not None:
                self._control_stage = self.stage.value
                report = self._note_solver(self._stage_logic(obs))
            else:
                self._without_good_frame()
            tick_time = time.perf_counter() - t0
            if report is not None:
                report = self._guard(report)
                self.rig.hand.command(report.q_target)
                self.last_report = report
        except RigFault as exc:
            return self._on_rig_fault(exc)
        record = self._record(obs, self.last_report, tick_time)
        if self.truth is not None:
            self.metrics.update(
                record, self.truth.finger_forces(), self.truth.touches_table(), self.stage.value
            )
        self.last_record = record
        return record

    def _stage_logic(self, obs: Observation) -> TickReport | None:
        stage, rig = self.stage, self.rig
        if stage == Stage.APPROACH:
            if not rig.wrist.busy:
                plan = self.plan
                self.method.begin(plan.q_pregrasp, plan.dq_grasp, plan.fingers)
                self.metrics.start_grasp(rig.time)
                self._set_stage(Stage.CLOSING)
            return None
        if stage == Stage.CLOSING:
            report = self.method.closing_step(obs)
            if self.method.closing_done:
                if len(obs.contacts) == 0:
                    self._fail("no finger sensed the object after closing")
                else:
                    if self.truth is not None:
                        self.metrics.grasped(self.truth.object_pose(), obs.wrist)
                    self._set_stage(Stage.GRASPED)
                    if self.com is not None and self.com.regrasps > 0:
                        self.transport()  # a regrasp: the lift starts over at once
            return report
        if stage == Stage.REGRASP:
            return self.com.regrasp_step(obs)
        if stage in (Stage.GRASPED, Stage.TRANSPORT, Stage.DONE):
            if stage == Stage.TRANSPORT:
                self._run_events()
                if rig.time - self._transport_t0 >= self._trajectory.duration:
                    self.metrics.end_transport(rig.time)
                    self._set_stage(Stage.DONE)
            report = self.method.transport_step(obs)
            if stage == Stage.TRANSPORT and not self._probe_com(obs):
                self._gate_lift(report)
            return report
        return None

    # -- faults ---------------------------------------------------------------------------
    def _note_solver(self, report: TickReport | None) -> TickReport | None:
        """Allocator failures are faults too (the method held its last targets); the report
        to act on (None once a set-down has begun)."""
        if report is None:
            return None
        t = self.rig.time
        if report.held and report.note.startswith("allocator"):
            self.health.report("solver", "", t, report.note)
            if self._solver_since is None:
                self._solver_since = t
            waited = t - self._solver_since
            if self.stage in HOLDING and waited >= self.config.health.solver_timeout:
                self._begin_set_down(f"the allocator failed for {waited:.2f} s")
                return None
        else:
            self.health.clear("solver")
            self._solver_since = None
        return report

    def _without_good_frame(self) -> None:
        """No good frame: hold the last command; set the object down when none has come for
        `health.set_down_after` (only once a good frame has been seen)."""
        check = self.health_check
        if self._last_good is None or self.stage not in ENGAGED | {Stage.APPROACH}:
            return
        waited = self.rig.time - self._last_good
        if waited < self.config.health.set_down_after:
            return
        why = check.stale if check is not None and check.stale else "too few healthy pads"
        self._begin_set_down(f"no good tactile frame for {waited:.2f} s ({why})")

    def _begin_set_down(self, reason: str) -> None:
        """Lower the object to the table down the lift path, then open (see module doc)."""
        t = self.rig.time
        self.health.report("set_down", "", t, reason)
        self.note_event(f"set down: {reason}")
        if self.stage in (Stage.TRANSPORT, Stage.DONE) and self._trajectory is not None:
            start = self._trajectory.local_time(t - self._transport_t0)
            start = min(start, self._trajectory.inner.duration)
            if self.rig.wrist.trajectory is self._trajectory:
                path: Trajectory = Retrace(self._trajectory.inner, start)
            else:  # the operator moved the wrist: straight back to the grasp pose
                here = self.rig.wrist.commanded_pose()
                down = self._trajectory.inner.pose(0.0)
                distance = float(np.linalg.norm(here.position - down.position))
                path = Waypoints([here, down], [max(distance / 0.03, 0.5)])
            self.rig.wrist.follow(path)
            self._set_down = {"reason": reason, "opened": None}
            self._set_stage(Stage.SETDOWN)
            return
        self._open_and_hold()
        self._fail(f"{reason}: the hand opened")

    def _set_down_step(self) -> None:
        """While setting down: hold the grip until the wrist is down, then open, wait, fail."""
        state = self._set_down
        t = self.rig.time
        if state["opened"] is None:
            if self.rig.wrist.busy:
                return
            on_table = self.truth.touches_table() if self.truth is not None else None
            self.metrics.set_down(on_table)
            q_open = self.plan.q_pregrasp if self.plan is not None else np.zeros(16)
            self._frozen.clear()
            self.rig.hand.command(q_open)
            self.last_report = TickReport(self.rig.hand.target)
            state["opened"] = t
            self.note_event("set down: the hand opens")
        elif t - state["opened"] >= OPEN_WAIT:
            self._fail(f"set down after {state['reason']}")

    def _on_rig_fault(self, exc: RigFault) -> TickRecord:
        """The rig faulted (it has applied its own E-stop): latch, fail with the cause."""
        if self.rig_fault is None:
            self.rig_fault = str(exc)
            self.health.report("rig", "", self.rig.time, str(exc))
            self._estop = True
            self._fail(f"rig fault: {exc}")
            self.note_event(f"rig fault: {exc}")
        if self.last_record is not None and not self._events:
            return self.last_record
        record = self._record(None, self.last_report, 0.0)
        self.last_record = record
        return record

    def _gate_lift(self, report: TickReport) -> None:
        """For a method that gates the lift: hold the wrist at the end of the gentle first
        centimetre until the method's grip is ready (or gate_timeout has passed)."""
        if self._gate_open:
            return
        t = self.rig.time - self._transport_t0
        traj = self._trajectory
        if not traj.paused:
            if traj.local_time(t) >= self.scenario.gate_time and not report.ready:
                traj.pause(t)
                self._gate_since = t
                self.note_event("lift waits for the grip to settle")
            elif traj.local_time(t) >= self.scenario.gate_time:
                self._gate_open = True
            return
        waited = t - self._gate_since
        if report.ready or waited >= self.config.params.robust.gate_timeout:
            traj.resume(t)
            self._gate_open = True
            self.note_event(f"lift goes on after {waited:.2f} s")

    def _run_events(self) -> None:
        t = self.rig.time - self._transport_t0
        elapsed = self._trajectory.local_time(t) - self.scenario.lift_time
        while self._pending_events and self._pending_events[0].time <= elapsed:
            event = self._pending_events.pop(0)
            if event.kind == "add_mass" and event.duration > 0:
                self.pour(float(event.value), event.duration)
            elif event.kind == "add_mass":
                self.add_mass(float(event.value))
            elif event.kind == "push_weight":
                weight = self._require_truth("push").object_mass() * GRAVITY
                force = self.config.force_scale * weight * np.asarray(event.value, float)
                self.push(force, event.duration)
            elif event.kind == "push":
                self.push(np.asarray(event.value, float), event.duration)

    def _record(self, obs: Observation | None, report: TickReport, tick_time: float) -> TickRecord:
        rig = self.rig
        in_contact = np.zeros(4, bool)
        points, normals = np.zeros((4, 3)), np.zeros((4, 3))
        measured, targets = np.zeros((4, 3)), np.zeros((4, 3))
        has_target, at_limit = np.zeros(4, bool), np.zeros(4, bool)
        ratio, ratio_true = np.full(4, np.nan), np.full(4, np.nan)
        taxels = np.zeros((4, *rig.taxel_grid, 3))
        mu = report.mu if np.isfinite(report.mu) else self.config.params.estimator.mu_init
        mu_true = self.truth.object_friction() if self.truth else np.nan  # analysis only
        raw = self._raw_frame  # what the sensors sent, faulty pads too (non-finite as 0)
        if raw is not None:
            for k, f in enumerate(FINGERS):
                pad = raw.pads.get(f)
                if pad is not None and pad.taxel_forces.shape == taxels[k].shape:
                    taxels[k] = np.nan_to_num(pad.taxel_forces, nan=0.0, posinf=0.0, neginf=0.0)
        if obs is not None:
            for c in obs.contacts.contacts:
                k = FINGERS.index(c.finger)
                in_contact[k] = True
                points[k], normals[k], measured[k] = c.position, c.normal, c.force_world
                fn = c.force_local[0]
                ratio[k] = c.tangential_magnitude / (mu * fn) if fn > 1e-9 else np.nan
                ratio_true[k] = ratio[k] * mu / mu_true  # NaN without the truth
        for f, t in report.target_forces.items():
            k = FINGERS.index(f)
            targets[k], has_target[k] = t, True
            n = normals[k] if in_contact[k] else t / max(np.linalg.norm(t), 1e-9)
            at_limit[k] = float(t @ n) >= self.config.params.allocator.gamma_up - 0.02
        wrist = rig.wrist.state()
        truth = self.truth
        obj_p, obj_R = truth.object_pose() if truth else (NAN3, np.full((3, 3), np.nan))
        events, self._events = tuple(self._events), []
        return TickRecord(
            time=rig.time,
            tick=self.tick_count,
            stage=self.stage.value,
            method=self.method.name,
            q=rig.hand.joint_state().q,
            q_target=rig.hand.target,
            wrist_position=wrist.position,
            wrist_rotation=wrist.rotation,
            wrist_target=rig.wrist.commanded_pose().position,
            object_position=obj_p,
            object_rotation=obj_R,
            in_contact=in_contact,
            contact_points=points,
            normals=normals,
            measured_forces=measured,
            target_forces=targets,
            has_target=has_target,
            force_ratio=ratio,
            at_limit=at_limit,
            taxels=taxels,
            mu_est=report.mu,
            mass_est=report.mass,
            gravity_est=np.asarray(report.gravity_support, float),
            mu_true=truth.object_friction() if truth else np.nan,
            mass_true=truth.object_mass() if truth else np.nan,
            solver_status=report.solver_status,
            solve_time_s=report.solve_time_s,
            tick_time_s=tick_time,
            held=report.held,
            note=report.note,
            events=events,
            faults=self.health.active(),
            wrist_acceleration=(obs.wrist if obs is not None else wrist).acceleration,
            control_stage=self._control_stage if obs is not None else "",
            controller_params=self._params_json,
            force_ratio_true=ratio_true,
            slipping=np.array([f in report.slipping for f in FINGERS]),
        )

    # -- headless -------------------------------------------------------------------------
    def run(self, on_tick=None, settle_time: float = 0.3) -> EpisodeResult:
        """Run predict, grasp and transport to the end; return the metrics.

        on_tick: optional callback receiving each TickRecord (recorders, progress). A rig
        fault ends it early (`rig_fault`, the result's failure says why). The same as
        `run_approach` then `finish`.
        """
        self.run_approach(on_tick, settle_time)
        return self.finish(on_tick)

    def run_approach(self, on_tick=None, settle_time: float = 0.3) -> bool:
        """Settle, predict, and follow the approach up to the tick at which the closing
        begins (the method's `begin` has run; nothing else of the method has): the part of
        an episode that no method or scenario changes. True when the closing has begun."""
        try:
            self.rig.wait(settle_time)
        except RigFault as exc:
            self._emit(self._on_rig_fault(exc), on_tick)
            return False
        if self.plan is None:
            self.predict()
        if self.stage == Stage.PREDICTED:
            self.grasp()
        self._grasp_limit = self.rig.time + GRASP_STAGE_TIMEOUT
        while self.stage == Stage.APPROACH and self.rig.time < self._grasp_limit:
            self._emit(self.tick(), on_tick)
        self._approach_end = self.tick_count
        return self.stage == Stage.CLOSING

    def run_grasp(self, on_tick=None) -> bool:
        """Close the fingers from where `run_approach` left the episode, up to the tick at
        which the grasp is made (the transport not yet begun). True when it was made."""
        limit = self._grasp_limit
        if limit is None:  # run_approach was not called
            limit = self._grasp_limit = self.rig.time + GRASP_STAGE_TIMEOUT
        while self.stage in (Stage.APPROACH, Stage.CLOSING) and self.rig.time < limit:
            self._emit(self.tick(), on_tick)
        if self.stage in (Stage.APPROACH, Stage.CLOSING):
            self._fail(f"grasping stage did not finish (stage {self.stage.value})")
        self._grasp_end = self.tick_count
        return self.stage == Stage.GRASPED

    def finish(self, on_tick=None) -> EpisodeResult:
        """Close (`run_grasp`), transport and end the episode from where `run_approach` or
        `run_grasp` left it; return the metrics."""
        self.run_grasp(on_tick)
        if self.stage == Stage.GRASPED:
            self.transport()
            again = (Stage.TRANSPORT, Stage.SETDOWN, Stage.REGRASP, Stage.CLOSING)
            while self.stage in again:
                self._emit(self.tick(), on_tick)
                if self.metrics.dropped:
                    break
                if self.stage == Stage.CLOSING and self.rig.time >= self._grasp_limit:
                    self._fail("grasping stage did not finish (stage closing, regrasp)")
        return self.metrics.result()

    def switch_method(self, method: str, scenario: str) -> None:
        """Go on with another method and scenario, from one of the two ticks where what ran
        so far does not depend on them: where `run_approach` returned (the closing just
        begun: the new method begins with the plan, as the Episode would have begun it) or
        where `run_grasp` returned, for a method that closes the hand as this one does
        (`GraspMethod.shares_closing`: it takes over the finished closing). The scenario is
        used from the transport on."""
        at_closing = self.stage == Stage.CLOSING and self.tick_count == self._approach_end
        at_grasp = self.stage == Stage.GRASPED and self.tick_count == self._grasp_end
        if not (at_closing or at_grasp):
            raise StageError(
                "switch_method: only right after run_approach has begun the closing or "
                "run_grasp has made the grasp"
            )
        hand = self.rig.hand
        new = make_method(method, self.config.params, hand.lower, hand.upper)
        if at_grasp:
            if not new.shares_closing(self.method):
                raise StageError(f"switch_method: {method} closes the hand otherwise than "
                                 f"{self.method.name}; switch right after run_approach")
            new.take_closing(self.method)
        else:
            plan = self.plan
            new.begin(plan.q_pregrasp, plan.dq_grasp, plan.fingers)
        self.method = new
        self.config = replace(self.config, method=method, scenario=scenario)
        self.scenario = get_scenario(scenario)

    @staticmethod
    def _emit(record: TickRecord, on_tick) -> None:
        if on_tick is not None:
            on_tick(record)
