"""The centre-of-mass stage between grasp and lift (the improved method's): probe during the
gentle first centimetre of the lift, and, when the object pivots about the pads, set it down,
open the hand and grasp it again over the estimated centre of mass.

`ComStage` is owned by the Episode, which calls it on each transport tick (`on_lift`) and in
its `regrasp` stage (`regrasp_step`); the estimate itself is `com_probe`'s. Nothing here reads
the simulation's truth: the Episode hands the metrics each estimate and scores it there.

The regrasp, as a person would do it: the wrist goes straight back down to where the lift began
(`DOWN_SPEED`), the hand opens to its pregrasp until the pads have let go (`RELEASE_FRAMES`), the
wrist moves over the new grasp with the fingers already partly closed (`regrasp_path`: a slide
along the object or a short hop, checked against the cloud's hull, when the hand keeps its
yaw; else the approach from above), and the closing begins again with the new plan from that
posture; after it the lift starts over, probed again.

A regrasp begins only when it fits in what is left of `ComProbeParams.time_budget`, and its
closing is ended at the budget (`closing_due`). Phase times of one regrasp, median (realistic
rig, 10 seeds of the shampoo, the long handle and the offset bar; docs/com_probe.md): down
0.15 s, open 0.12 s (was 0.32), move 0.36 s (0.98), closing 0.87 s (1.28); 1.5 s in all
(2.8).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from tacdexgrasp.core.trajectories import Pose, Waypoints, approach
from tacdexgrasp.episode import regrasp_path
from tacdexgrasp.episode.com_probe import (
    ComProbeParams,
    ProbeReading,
    contact_tilt,
    grip_lever,
    resting_ends,
    solve_com,
)
from tacdexgrasp.episode.regrasp_path import RegraspPath
from tacdexgrasp.planning.collision import HandPoints
from tacdexgrasp.planning.grasp_planner import GraspPlan, GraspPlanningError, plan_grasp

if TYPE_CHECKING:
    from tacdexgrasp.control.method import Observation

DOWN_SPEED = 0.02
"""[m/s] mean speed of the wrist going back down to the grasp height before a regrasp. Kept
at 0.02: the probe fires 2-7 mm into the lift, so the descent takes 0.1-0.4 s; at 0.04 the
light end met the table fast enough to rock the object back into the opening thumb (the
offset bar, seed 0: pushed 4 mm and turned 2 deg, the regrasp then missed a finger and
misread the grip by 15 mm)."""

DOWN_MIN = 0.1
"""[s] shortest descent."""

OPEN_TIME = 0.2
"""[s] the most the hand is given to open before the wrist moves to the new grasp (was a fixed
0.3 s wait): the pads let go about 0.06 s after the open command, the move then waits
RELEASE_FRAMES more (0.09-0.18 s in all, 10 seeds of three objects); a pad that goes on
reading contact (a stuck finger, a pad fault) is waited for this long and no longer."""

MIN_REACH = 1.5
"""[share of dq_grasp] the least reach of a regrasp's closing cut short to fit the time budget
(`ComProbeParams.time_budget`): in the shampoo's closings (seed 0) the first pad touched at
1.2-1.65 and the last of four at 1.65-1.85 of commanded progress (the servos lag, and a pad
presses before it senses); a regrasp whose closing could not get this far within the budget
is not begun. A finger a cut closing leaves without contact goes on closing in the lift
(`ContactClosing.keep_closing`)."""

DEADLINE_FRAMES = 2
"""Frames before the end of the time budget at which a regrasp's closing is ended (the lift
then starts on that tick; frames come 25-55 ms apart at the nominal 30 Hz)."""

RELEASE_FRAMES = 2
"""Good frames in a row without any pad in contact after which the hand has let go and the
wrist may move (the pads' contacts end about 2 frames, 60 ms, after the open command; the
fingers go on opening during the move, whose first millimetres are slow)."""

SAME_YAW = np.radians(10.0)
"""The new grasp keeps the hand's yaw when its rotation is within this of the old one [rad]."""

SETTLED = 0.5
"""[s] before the end of the gentle lift over which a probe that lifted the object clear is
averaged."""


@dataclass(frozen=True)
class ComEstimate:
    """The estimate after a probe: s [m] along the cloud's long axis from its centre, offset
    [m] from the grip (the contacts' centroid at the probe) along that axis, weight [N] and
    whether the probes observed it (else it is `com_probe.weight_prior`'s), the reading."""

    s: float
    offset: float
    weight: float
    observed: bool
    reading: ProbeReading


class ComProbe:
    """One probe over one lift: feed it each transport tick (`step`)."""

    def __init__(self, plan: GraspPlan, params: ComProbeParams):
        est = plan.estimate
        self.params = params
        self.centre, self.e_s = est.centre, est.axes[:, 0]
        self.s_lo, self.s_hi = resting_ends(est.to_local(est.points), params.end_tolerance)
        self.ref: dict[str, np.ndarray] | None = None
        self.z0 = 0.0
        self.grip = 0.0
        self.samples: list[tuple[float, float, float]] = []  # (t, lever, F_z)

    def step(self, obs: Observation, t_lift: float, gate_time: float) -> ProbeReading | None:
        """A reading when the probe concludes on this tick: the object pivots (a tilt beyond
        the threshold), or the gentle lift has ended (`gate_time` [s] of lift time) with it
        lifted clear; None otherwise. t_lift: the lift's own time [s]."""
        wrist = obs.wrist
        R, w = wrist.rotation, wrist.position
        contacts = obs.contacts.contacts
        if len(contacts) < 2:
            return None
        hand = {c.finger: R.T @ (c.position - w) for c in contacts}
        points = np.array([c.position for c in contacts])
        if self.ref is None:
            self.ref, self.z0 = hand, float(w[2])
            self.grip = float((points.mean(axis=0) - self.centre) @ self.e_s)
            return None
        lever, fz = grip_lever(points, np.array([c.force_world for c in contacts]), self.e_s)
        if np.isfinite(lever):
            self.samples.append((t_lift, lever, fz))
        common = [f for f in hand if f in self.ref]
        tilt = contact_tilt(
            np.array([self.ref[f] for f in common]), np.array([hand[f] for f in common]),
            R.T @ self.e_s, R.T @ np.array([0.0, 0.0, 1.0]),
        )
        p = self.params
        risen = float(w[2]) - self.z0 >= p.min_rise
        window = [r for r in self.samples if r[0] >= t_lift - p.plateau_time]
        forces = np.array([r[2] for r in window])
        steady = (
            risen and len(window) >= 5 and float(forces.mean()) >= p.min_force
            and float(np.ptp(forces)) <= p.plateau * float(forces.mean())
        )
        if steady:
            lever_mean = float(np.mean([r[1] for r in window]))
            tilted = (  # a pivot's tilt comes with a moment towards the end that went down
                np.isfinite(tilt) and abs(tilt) >= p.tilt
                and -np.copysign(1.0, tilt) * lever_mean >= p.tilt_lever
            )
            if tilted or abs(lever_mean) >= p.lever:
                # the end that went down: the tilt's, else the side the moment points to
                heavy_hi = tilt < 0 if tilted else lever_mean > 0
                return ProbeReading(
                    self.grip, lever_mean, float(forces.mean()),
                    tilt if np.isfinite(tilt) else 0.0, True,
                    self.s_hi if heavy_hi else self.s_lo,
                )
        if t_lift >= gate_time:
            settled = [r for r in self.samples if r[0] >= gate_time - SETTLED] or self.samples
            if not settled or np.mean([r[2] for r in settled]) < p.min_force:
                return None
            return ProbeReading(
                self.grip, float(np.mean([r[1] for r in settled])),
                float(np.mean([r[2] for r in settled])), tilt if np.isfinite(tilt) else 0.0,
                False,
            )
        return None


class ComStage:
    """The probe and the regrasps of one episode (module doc).

    cloud: the object's cloud (N, 3) [m] the first plan came from (the regrasp plans from
    it, shifted `PlannerOptions.off_center` over the estimate); params: the probe's.
    """

    def __init__(self, episode, cloud: np.ndarray, params: ComProbeParams | None = None):
        self.episode = episode
        self.cloud = np.asarray(cloud, float)
        self.params = params or ComProbeParams()
        self.readings: list[ProbeReading] = []
        self.estimates: list[ComEstimate] = []
        self.regrasps = 0
        self.probe: ComProbe | None = None
        self.phase = ""
        self._since = 0.0
        self._new_plan: GraspPlan | None = None
        self._move: RegraspPath | None = None
        self._deadline: float | None = None  # [s] rig time by which a regrasp's closing ends
        self._free = 0  # good frames in a row without contact while opening
        self.moves: list[RegraspPath] = []
        """Each regrasp's move (way, the fingers' preclose), for the reports."""
        self.phase_log: list[tuple[str, float]] = []
        """(phase, rig time [s] it began) of every regrasp phase, for the reports."""
        self.lift_starts: list[float] = []
        """[s] rig time at which each probed lift began."""
        self.regrasp_time = 0.0
        """[s] rig time spent from the first regrasp's probe firing to the last closing's end."""
        self._fired_at: float | None = None

    @staticmethod
    def applies(plan, params: ComProbeParams) -> bool:
        """Whether a grasp is probed: a planned one (not a grasp file) of an object whose
        cloud is elongated (long extent at least `min_length` times the narrow one)."""
        if not isinstance(plan, GraspPlan) or plan.wrist is None:
            return False
        ext = plan.estimate.extents
        return bool(ext[0] >= params.min_length * ext[1])

    @property
    def estimate(self) -> ComEstimate | None:
        """The latest estimate (None before any probe concluded)."""
        return self.estimates[-1] if self.estimates else None

    @property
    def time_added(self) -> float:
        """[s] rig time the probe and regrasps added to the episode: from the first probed
        lift's start to the last lift's start (the final lift then runs as a lift that needed
        no regrasp would; 0 without a regrasp)."""
        return self.lift_starts[-1] - self.lift_starts[0] if self.lift_starts else 0.0

    def start_lift(self, plan: GraspPlan) -> None:
        """A lift begins from `plan`'s grasp: probe it."""
        self.probe = ComProbe(plan, self.params)
        self.lift_starts.append(self.episode.rig.time)
        self._deadline = None
        if self._fired_at is not None:  # the closing of a regrasp has ended
            self.regrasp_time = self.episode.rig.time - self._fired_at

    def on_lift(self, obs: Observation, t_lift: float, gate_time: float) -> bool:
        """One transport tick of the gentle lift; True when a regrasp has begun."""
        if self.probe is None:
            return False
        reading = self.probe.step(obs, t_lift, gate_time)
        if reading is None:
            return False
        self.probe = None
        self.readings.append(reading)
        s_c, weight, observed = solve_com(self.readings, self.params.alpha)
        self.estimates.append(ComEstimate(s_c, s_c - reading.grip, weight, observed, reading))
        if not reading.pivot or self.regrasps >= self.params.max_regrasps:
            return False
        return self._begin_regrasp(s_c, reading)

    def _begin_regrasp(self, s_c: float, reading: ProbeReading) -> bool:
        ep = self.episode
        options = replace(ep._planner_options(), off_center=float(s_c))
        try:
            plan = plan_grasp(self.cloud, ep.kin, options)
        except GraspPlanningError as exc:
            ep.note_event(f"centre of mass {s_c * 1000:+.0f} mm: no regrasp ({exc})")
            return False
        if abs(plan.off_center - reading.grip) < self.params.deadband:
            ep.note_event(
                f"centre of mass {s_c * 1000:+.0f} mm: the grasp cannot move nearer "
                f"(planned {plan.off_center * 1000:+.0f} mm)"
            )
            return False
        here = ep.rig.wrist.commanded_pose()
        down = ep.lift_start_pose()
        drop = float(np.linalg.norm(here.position - down.position))
        t_down = max(drop / DOWN_SPEED, DOWN_MIN)
        move = self._plan_move(down, plan)
        if not hasattr(ep.method.closing, "start_at"):
            ep.note_event("no regrasp: the method's closing cannot be bounded in time")
            return False
        fixed = t_down + OPEN_TIME + move.path.duration  # the most before the closing
        spent = ep.rig.time - self.lift_starts[0] if self.lift_starts else 0.0
        least = self._least_closing_steps(move.preclose)
        rate = float(ep.rig.tactile_rate_hz)
        left = int(np.floor((self.params.time_budget - spent - fixed) * rate)) - DEADLINE_FRAMES
        if left < least:
            ep.note_event(
                f"centre of mass {s_c * 1000:+.0f} mm: no regrasp (it would take at least "
                f"{fixed + least / rate:.2f} s after {spent:.2f} s, past the "
                f"{self.params.time_budget:.1f} s budget)"
            )
            return False
        self._new_plan, self._move = plan, move
        self.regrasps += 1
        if self._fired_at is None:
            self._fired_at = ep.rig.time
        ep.rig.wrist.follow(Waypoints([here, down], [t_down]))
        self._set_phase("down")
        ep.note_event(
            f"the object pivots (tilt {np.degrees(reading.tilt):+.1f} deg): centre of mass "
            f"estimated at {s_c * 1000:+.0f} mm, regrasp {self.regrasps} at "
            f"{plan.off_center * 1000:+.0f} mm"
        )
        return True

    def regrasp_step(self, obs: Observation):
        """One tick of the regrasp stage; returns the method's report while the hand still
        holds the object (going down), else None. Ends by handing the Episode the new plan
        (`Episode.begin_closing`)."""
        ep = self.episode
        t = ep.rig.time
        if self.phase == "down":
            if ep.rig.wrist.busy:
                return ep.method.transport_step(obs)
            ep.open_hand()
            self._set_phase("open")
            self._since, self._free = t, 0
            return None
        if self.phase == "open":
            self._free = self._free + 1 if len(obs.contacts.contacts) == 0 else 0
            if self._free < RELEASE_FRAMES and t - self._since < OPEN_TIME:
                return None
            move = self._move
            self.moves.append(move)
            ep.rig.hand.command(move.q)
            ep.rig.wrist.follow(move.path)
            self._set_phase("move")
            return None
        if self.phase == "move" and not ep.rig.wrist.busy:
            self._set_phase("")
            ep.begin_closing(self._new_plan, start=self._move.preclose)
            self._deadline = self.lift_starts[0] + self.params.time_budget - DEADLINE_FRAMES / (
                float(ep.rig.tactile_rate_hz))
        return None

    def _set_phase(self, phase: str) -> None:
        self.phase = phase
        self.phase_log.append((phase or "closing", self.episode.rig.time))

    def closing_due(self) -> bool:
        """Whether a regrasp's closing must end now to keep the time budget (it then ends as
        at the end of its step budget: the lift begins, a finger without contact goes on
        closing in it); False outside a regrasp's closing."""
        if self._deadline is None or self.episode.stage.value != "closing":
            return False
        if self.episode.rig.time < self._deadline:
            return False
        self.episode.note_event("the regrasp's closing ends at the time budget")
        self._deadline = None
        return True

    def _least_closing_steps(self, preclose: float) -> int:
        """The closing steps from `preclose` of dq_grasp to MIN_REACH (at most the rest of the
        closing's own budget): the least a regrasp's closing is given."""
        closing = self.episode.method.closing  # the probing method's ContactClosing
        n1 = int(closing.n1)
        budget = int(np.ceil(n1 * closing.max_progress)) - int(np.floor(preclose * n1))
        return min(int(np.ceil((MIN_REACH - preclose) * n1)), budget)

    def _plan_move(self, here: Pose, plan: GraspPlan) -> RegraspPath:
        """The open hand's path to the new grasp (`regrasp_path.plan_move`) when the hand
        keeps its yaw (within SAME_YAW), else the plan's approach (from above, or from the
        side for a lateral grasp) with the fingers at its pregrasp."""
        c = (np.trace(here.rotation.T @ plan.wrist.rotation) - 1.0) / 2.0
        closing = self.episode.method.closing
        preclose = regrasp_path.PRECLOSE if hasattr(closing, "start_at") else ()
        if np.arccos(np.clip(c, -1.0, 1.0)) > SAME_YAW:
            path = approach(here, plan.wrist, clearance=0.10, duration=2.0,
                            direction=plan.approach)
            return RegraspPath(path, plan.q_pregrasp.copy(), 0.0, "approach")
        ep = self.episode
        return regrasp_path.plan_move(
            HandPoints(ep.kin), self.cloud, here, plan.wrist, plan.q_pregrasp, plan.dq_grasp,
            ep._planner_options(), preclose,
        )
