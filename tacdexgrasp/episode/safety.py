"""What the Episode does about faults (all listed in `Episode.faults`, in each TickRecord's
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

from dataclasses import replace

import numpy as np

from tacdexgrasp.control.method import TickReport
from tacdexgrasp.control.sensor_health import SensorHealth
from tacdexgrasp.core.hardware import RigFault
from tacdexgrasp.core.trajectories import Pose, Trajectory, Waypoints
from tacdexgrasp.episode.stages import ENGAGED, HOLDING, OPEN_WAIT, Stage
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS
from tacdexgrasp.runtime.tick_record import TickRecord


class Retrace(Trajectory):
    """`inner` run backwards from its time `start` [s] to 0, at its own pace: the wrist goes
    back down the path it came up."""

    def __init__(self, inner: Trajectory, start: float):
        self.inner = inner
        self.start = max(float(start), 0.0)
        self.duration = self.start

    def pose(self, t: float) -> Pose:
        return self.inner.pose(self.start - min(max(t, 0.0), self.start))


class Safety:
    """The guards of one episode (module doc): frozen pads, the command guard, the solver's
    failures, the set-down and the rig's faults. `episode` is the Episode they guard (its
    rig, stage and metrics, and its package-private stage changes); `health` the sensor
    checks its frames go through."""

    def __init__(self, episode, health: SensorHealth):
        self.ep = episode
        self.health = health
        self.frozen: dict[str, np.ndarray] = {}
        """finger -> the joint command [rad] its faulty pad's finger holds."""
        self.last_good: float | None = None
        """[s] rig time of the last good new frame (None before the first)."""
        self.set_down: dict | None = None
        """While setting down: the reason, and the rig time the hand opened (None before)."""
        self.solver_since: float | None = None
        self.rig_fault: str | None = None
        """The rig's fault (`hardware.RigFault`) that ended the episode, or None."""

    def saw_frame(self, check, t: float) -> None:
        """After the health check of a frame at rig time `t` [s]: freeze the fingers of newly
        faulty pads and note a good new frame."""
        self.freeze_faulty(check.faulty)
        if check.good and check.new:
            self.last_good = t

    def freeze_faulty(self, faulty) -> None:
        """A finger whose pad is found faulty holds the joint command it has now."""
        ep = self.ep
        for finger in faulty:
            if finger not in self.frozen:
                idx = list(FINGER_JOINTS[finger])
                self.frozen[finger] = ep.rig.hand.target[idx]
                ep.note_event(f"{finger} pad out of use: {self.health.faulty[finger].text}")

    def guard(self, report: TickReport) -> TickReport:
        """The command to send: frozen fingers held, never a non-finite value."""
        rig = self.ep.rig
        q = np.array(report.q_target, float)
        for finger, q_frozen in self.frozen.items():
            q[list(FINGER_JOINTS[finger])] = q_frozen
        if not np.all(np.isfinite(q)):
            bad = int(np.sum(~np.isfinite(q)))
            self.health.report("command", "", rig.time, f"{bad} non-finite joint targets")
            q = rig.hand.target  # hold the last command
        else:
            self.health.clear("command")
        return replace(report, q_target=q)

    def note_solver(self, report: TickReport | None) -> TickReport | None:
        """Allocator failures are faults too (the method held its last targets); the report
        to act on (None once a set-down has begun)."""
        if report is None:
            return None
        ep = self.ep
        t = ep.rig.time
        if report.held and report.note.startswith("allocator"):
            self.health.report("solver", "", t, report.note)
            if self.solver_since is None:
                self.solver_since = t
            waited = t - self.solver_since
            if ep.stage in HOLDING and waited >= ep.config.health.solver_timeout:
                self.begin_set_down(f"the allocator failed for {waited:.2f} s")
                return None
        else:
            self.health.clear("solver")
            self.solver_since = None
        return report

    def without_good_frame(self) -> None:
        """No good frame: hold the last command; set the object down when none has come for
        `health.set_down_after` (only once a good frame has been seen)."""
        ep = self.ep
        check = ep.health_check
        if self.last_good is None or ep.stage not in ENGAGED | {Stage.APPROACH}:
            return
        waited = ep.rig.time - self.last_good
        if waited < ep.config.health.set_down_after:
            return
        why = check.stale if check is not None and check.stale else "too few healthy pads"
        self.begin_set_down(f"no good tactile frame for {waited:.2f} s ({why})")

    def begin_set_down(self, reason: str) -> None:
        """Lower the object to the table down the lift path, then open (see module doc)."""
        ep = self.ep
        t = ep.rig.time
        self.health.report("set_down", "", t, reason)
        ep.note_event(f"set down: {reason}")
        lift = ep._trajectory
        if ep.stage in (Stage.TRANSPORT, Stage.DONE) and lift is not None:
            start = lift.local_time(t - ep._transport_t0)
            start = min(start, lift.inner.duration)
            if ep.rig.wrist.trajectory is lift:
                path: Trajectory = Retrace(lift.inner, start)
            else:  # the operator moved the wrist: straight back to the grasp pose
                here = ep.rig.wrist.commanded_pose()
                down = lift.inner.pose(0.0)
                distance = float(np.linalg.norm(here.position - down.position))
                path = Waypoints([here, down], [max(distance / 0.03, 0.5)])
            ep.rig.wrist.follow(path)
            self.set_down = {"reason": reason, "opened": None}
            ep._set_stage(Stage.SETDOWN)
            return
        ep._open_and_hold()
        ep._fail(f"{reason}: the hand opened")

    def set_down_step(self) -> None:
        """While setting down: hold the grip until the wrist is down, then open, wait, fail."""
        ep = self.ep
        state = self.set_down
        t = ep.rig.time
        if state["opened"] is None:
            if ep.rig.wrist.busy:
                return
            on_table = ep.truth.touches_table() if ep.truth is not None else None
            ep.metrics.set_down(on_table)
            q_open = ep.plan.q_pregrasp if ep.plan is not None else np.zeros(16)
            self.frozen.clear()
            ep.rig.hand.command(q_open)
            ep.last_report = TickReport(ep.rig.hand.target)
            state["opened"] = t
            ep.note_event("set down: the hand opens")
        elif t - state["opened"] >= OPEN_WAIT:
            ep._fail(f"set down after {state['reason']}")

    def on_rig_fault(self, exc: RigFault) -> TickRecord:
        """The rig faulted (it has applied its own E-stop): latch, fail with the cause; the
        tick's record."""
        ep = self.ep
        if self.rig_fault is None:
            self.rig_fault = str(exc)
            self.health.report("rig", "", ep.rig.time, str(exc))
            ep._estop = True
            ep._fail(f"rig fault: {exc}")
            ep.note_event(f"rig fault: {exc}")
        if ep.last_record is not None and not ep._events:
            return ep.last_record
        record = ep._record(None, ep.last_report, 0.0)
        ep.last_record = record
        return record
