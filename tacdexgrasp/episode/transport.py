"""The transport stage: its start (`transport`: for a method that `presses_friction`, the
wrist first presses down on the object the table holds, then follows the scenario), the gate of
the lift (a method that gates the lift holds the wrist after the gentle first centimetre until
its grip is ready) and the centre-of-mass probe during the lift with its regrasps
(`com_regrasp.ComStage`, which calls back `lift_start_pose`, `open_hand` and
`begin_closing`). The scenario's disturbances are `episode.disturbances`.

`TransportStage` is a part of `Episode` (`episode.runner`), written apart: it uses the
Episode's rig, method, plan, metrics and transport trajectory.
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.control.method import Observation, TickReport
from tacdexgrasp.core.trajectories import Pausable, Pose, Waypoints
from tacdexgrasp.episode.com_regrasp import ComStage
from tacdexgrasp.episode.stages import GRASP_STAGE_TIMEOUT, Stage
from tacdexgrasp.planning.grasp_planner import GraspPlan
from tacdexgrasp.runtime.scenarios import GENTLE_HEIGHT, GENTLE_TIME

PRESS_SPEED = GENTLE_HEIGHT / GENTLE_TIME
"""[m/s] of the press down: the gentle lift's speed (4 mm/s), slow enough for the 30 Hz
frames to see the pads' ratios level off where they slide."""

PRESS_ROOM = 0.75
"""The press goes at most this share of the planner's `table_clearance` down (the lowest hand
point stays that far above the table in a planned grasp: 2 mm, so 1.5 mm at most)."""

PRESS_HOLD = 0.2
"""[s] the wrist stays at the bottom of the press before the lift (six frames: the ratios'
average settles at the sliding value)."""


class TransportStage:
    """The transport stage of `Episode` (module doc)."""

    def transport(self) -> None:
        """Transport stage: the wrist follows the scenario while the method holds the object;
        first, for a method that presses for friction, the press (`_press_depth`)."""
        self._require("transport")
        depth = self._press_depth()
        if depth <= 0.0:
            self._begin_lift()
            return
        here = self.rig.wrist.commanded_pose()
        pressed = Pose(here.position - np.array([0.0, 0.0, depth]), here.rotation)
        self.rig.wrist.follow(Waypoints([here, pressed, pressed],
                                        [depth / PRESS_SPEED, PRESS_HOLD]))
        self._pressing = True
        self.note_event(f"the wrist presses {depth * 1000:.1f} mm down before the lift "
                        "(the pads slide at their friction)")
        self._set_stage(Stage.TRANSPORT)

    def _press_depth(self) -> float:
        """[m] how far the wrist presses down before this lift: `robust.friction_press` for a
        method that presses (`Composition.presses_friction`), at most PRESS_ROOM of the
        planner's table clearance, on the first grasp only (a regrasp's lift starts at once:
        the probe's time budget), else 0."""
        if not self.method.composition.presses_friction:
            return 0.0
        if self.com is not None and self.com.regrasps > 0:
            return 0.0
        # never deeper than 3/4 of the room the planner leaves under the hand's lowest point
        room = PRESS_ROOM * float(self.config.planner.table_clearance)
        return min(float(self.config.params.robust.friction_press), room)

    def _press_step(self, obs: Observation) -> TickReport:
        """One tick of the press: the method holds the object; the lift begins at its end."""
        report = self.method.transport_step(obs)
        if not self.rig.wrist.busy:
            self._pressing = False
            self._begin_lift()
        return report

    def _begin_lift(self) -> None:
        """The lift and the scenario's motion from where the wrist is."""
        start = self.rig.wrist.commanded_pose()
        self._trajectory = Pausable(self.scenario.trajectory(start))
        self.rig.wrist.follow(self._trajectory)
        self._transport_t0 = self.rig.time
        self._gate_open = not self.method.composition.gates_lift
        self._gate_since: float | None = None
        self.disturbances.schedule(self.scenario.events)
        self.metrics.start_transport(self.rig.time)
        self._start_com_probe()
        self._set_stage(Stage.TRANSPORT)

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
            self.metrics.com_time_added = self.com.time_added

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

    def begin_closing(self, plan: GraspPlan, start: float = 0.0) -> None:
        """Close again with `plan` from its pregrasp, the wrist at its grasp (a regrasp); the
        lift follows the closing at once. start: the share of dq_grasp the fingers are
        already closed (the regrasp's move pre-closed them; `ContactClosing.start_at`)."""
        self.plan = plan
        self.safety.frozen.clear()
        self._measure_capacity(plan)
        self.metrics.grasp_family = plan.family
        self.method.begin(plan.q_pregrasp, plan.dq_grasp, plan.fingers)
        if start > 0:
            self.method.closing.start_at(start)
        self.metrics.start_grasp(self.rig.time)
        self._grasp_limit = self.rig.time + GRASP_STAGE_TIMEOUT
        self._set_stage(Stage.CLOSING)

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
