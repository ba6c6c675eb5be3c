"""Algorithm 1 on a rig: predict, grasp, transport, as a tick-driven stage machine.

`Episode` owns the rig, the method and the stage. It drives only the hardware interfaces of
`tacdexgrasp.core.hardware` (hand, tactile sensors, wrist, camera); the simulator's ground truth
(`rig.truth`), when there is one, feeds the metrics and the record. Every `tick()` waits for
the next tactile frame and runs the current stage's logic once; the console calls it in its
loop, `run()` drives a whole headless episode and returns its metrics (`run_approach`,
`run_grasp`, `finish` and `switch_method` are its parts, where the bench's shared starts
fork: `shared_approach`).

Its concerns live beside it: the stages (`stages`), the guards against faults (`safety`),
the disturbances (`disturbances`), the prediction and grasping stages' actions (`grasping`),
the transport stage with its lift gate and centre-of-mass probe (`transport`), the operator's
actions (`operator`); the tick's record is `TickRecord.from_tick`.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from tacdexgrasp.control.method import Observation, TickReport
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.registry import make_method
from tacdexgrasp.control.sensor_health import SensorHealth
from tacdexgrasp.control.tactile_contacts import contacts_from_frame
from tacdexgrasp.core.hardware import Rig, RigFault
from tacdexgrasp.core.trajectories import Hold, Pose
from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.episode.com_regrasp import ComStage
from tacdexgrasp.episode.config import EpisodeConfig
from tacdexgrasp.episode.disturbances import Disturbances
from tacdexgrasp.episode.grasping import GraspStages
from tacdexgrasp.episode.operator import OperatorActions
from tacdexgrasp.episode.safety import Safety
from tacdexgrasp.episode.stages import ENGAGED, GRASP_STAGE_TIMEOUT, Stage, StageError
from tacdexgrasp.episode.transport import TransportStage
from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.planning.grasp_planner import GraspPlan
from tacdexgrasp.runtime.metrics import EpisodeResult, MetricsTracker
from tacdexgrasp.runtime.rigs import build_rig
from tacdexgrasp.runtime.scenarios import Scenario, get_scenario
from tacdexgrasp.runtime.tick_record import TickRecord

if TYPE_CHECKING:
    from tacdexgrasp.objects import ObjectSpec


class Episode(OperatorActions, GraspStages, TransportStage):
    """One grasp on a rig (see module doc; what it does about faults: `episode.safety`).

    rig: the rig to drive; None builds the one `config` names
    (`tacdexgrasp.runtime.rigs.build_rig`).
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
        self.disturbances = Disturbances(self.truth, self.metrics, self.note_event)
        self._trajectory = None
        self._pressing = False
        """The wrist presses down before the lift (`TransportStage.transport`)."""
        self._estop = False
        self.health = SensorHealth(config.health)
        self.metrics.faults = self.health.faults
        self.faults = self.health.faults
        """Every fault found so far (`sensor_health.Fault`), in the order found."""
        self.safety = Safety(self, self.health)
        self._cloud: np.ndarray | None = None  # the cloud the plan came from
        self.com: ComStage | None = None
        """The centre-of-mass probe and regrasps (`com_regrasp`), for a method that probes."""
        self._com_truth: float = float("nan")  # analysis only: the true offset at the probe
        self.health_check = None
        self._raw_frame = None
        self._closing: tuple[list, np.ndarray] | None = None  # (dq values, their direction)
        self._control_stage = ""  # the stage whose logic ran on this tick's frame
        self._params_json = json.dumps(config.params.to_dict())  # recorded when it changes
        if rig.estopped:  # a shared real rig left E-stopped: stay so
            self._estop = True
            self.stage = Stage.ESTOP

    @property
    def rig_fault(self) -> str | None:
        """The rig's fault (`hardware.RigFault`) that ended the episode, or None."""
        return self.safety.rig_fault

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
            closing = self._closing_direction(plan.dq_grasp)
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
        self.safety.saw_frame(check, self.rig.time)
        if check.usable is None or not check.good or not check.new:
            return None
        wrist = self.rig.wrist.state()
        self.kin.update(joints.q)
        threshold = self.config.params.contact_threshold
        contacts = contacts_from_frame(check.usable, self.kin, wrist, threshold)
        return Observation(check.usable, joints, wrist, contacts)

    def _closing_direction(self, dq_grasp) -> np.ndarray:
        """(16,) the sign of each joint's closing motion, 0 where it does not move (read-only;
        computed again only when the grasp's dq values change)."""
        dq = np.asarray(dq_grasp, float)
        values = dq.tolist()
        cached = self._closing
        if cached is not None and cached[0] == values:
            return cached[1]
        closing = np.where(np.abs(dq) > 1e-4, np.sign(dq), 0.0)
        closing.flags.writeable = False
        self._closing = (values, closing)
        return closing

    def tick(self) -> TickRecord:
        """Advance to the next tactile frame, check it, run the current stage once: observe,
        stage, guard, command, record (a rig fault ends it: `Safety.on_rig_fault`)."""
        t_before = self.rig.time
        try:
            self.rig.wait_for_frame()
        except RigFault as exc:
            return self.safety.on_rig_fault(exc)
        self.tick_count += 1
        if self.disturbances.pours:
            self.disturbances.run_pours(self.rig.time - t_before)
        self._control_stage = ""
        try:
            obs = self.observe()  # observe: None when there is no good new frame
            t0 = time.perf_counter()
            report = None
            if self.stage == Stage.SETDOWN:  # stage: the set-down runs without the method
                self.safety.set_down_step()
            elif obs is not None:
                self._control_stage = self.stage.value
                report = self.safety.note_solver(self._stage_logic(obs))
            else:
                self.safety.without_good_frame()
            tick_time = time.perf_counter() - t0
            if report is not None:  # guard, then command
                report = self.safety.guard(report)
                self.rig.hand.command(report.q_target)
                self.last_report = report
        except RigFault as exc:
            return self.safety.on_rig_fault(exc)
        record = self._record(obs, self.last_report, tick_time)  # record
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
            if self.method.closing_done or (self.com is not None and self.com.closing_due()):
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
        if stage == Stage.TRANSPORT and self._pressing:
            return self._press_step(obs)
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

    def _run_events(self) -> None:
        """The scenario's disturbances due at this point of the lift and motion."""
        t = self.rig.time - self._transport_t0
        elapsed = self._trajectory.local_time(t) - self.scenario.lift_time
        self.disturbances.run_due(elapsed, self.config.force_scale, self)

    def _record(self, obs: Observation | None, report: TickReport, tick_time: float) -> TickRecord:
        """This tick's record (`TickRecord.from_tick`), with the events noted since the last."""
        events, self._events = tuple(self._events), []
        params = self.config.params
        return TickRecord.from_tick(
            self.rig, self.truth, obs, report,
            tick=self.tick_count, stage=self.stage.value, method=self.method.name,
            tick_time=tick_time, raw_frame=self._raw_frame,
            mu_init=params.estimator.mu_init, gamma_up=params.allocator.gamma_up,
            events=events, faults=self.health.active(),
            control_stage=self._control_stage, controller_params=self._params_json,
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
