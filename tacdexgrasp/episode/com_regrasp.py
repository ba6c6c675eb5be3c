"""The centre-of-mass stage between grasp and lift (the improved method's): probe during the
gentle first centimetre of the lift, and, when the object pivots about the pads, set it down,
open the hand and grasp it again over the estimated centre of mass.

`ComStage` is owned by the Episode, which calls it on each transport tick (`on_lift`) and in
its `regrasp` stage (`regrasp_step`); the estimate itself is `com_probe`'s. Nothing here reads
the simulation's truth: the Episode hands the metrics each estimate and scores it there.

The regrasp, as a person would do it: the wrist goes straight back down to where the lift began
(`DOWN_SPEED`), the hand opens to its pregrasp, the wrist moves over the new grasp (a short hop
`HOP` high when the hand keeps its yaw, else the approach from above), and the closing begins
again with the new plan; after it the lift starts over, probed again.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from tacdexgrasp.core.trajectories import Pose, Waypoints, approach
from tacdexgrasp.episode.com_probe import (
    ComProbeParams,
    ProbeReading,
    contact_tilt,
    grip_lever,
    resting_ends,
    solve_com,
)
from tacdexgrasp.planning.grasp_planner import GraspPlan, GraspPlanningError, plan_grasp

if TYPE_CHECKING:
    from tacdexgrasp.control.method import Observation

DOWN_SPEED = 0.02
"""[m/s] of the wrist going back down to the grasp height before a regrasp."""

OPEN_TIME = 0.3
"""[s] the hand is given to open before the wrist moves to the new grasp."""

HOP = 0.012
"""[m] how high above the grasp height the open hand moves to the new grasp."""

HOP_SPEED = 0.08
"""[m/s] of that move."""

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

    def start_lift(self, plan: GraspPlan) -> None:
        """A lift begins from `plan`'s grasp: probe it."""
        self.probe = ComProbe(plan, self.params)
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
        self._new_plan = plan
        self.regrasps += 1
        if self._fired_at is None:
            self._fired_at = ep.rig.time
        here = ep.rig.wrist.commanded_pose()
        down = ep.lift_start_pose()
        drop = float(np.linalg.norm(here.position - down.position))
        ep.rig.wrist.follow(Waypoints([here, down], [max(drop / DOWN_SPEED, 0.1)]))
        self.phase = "down"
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
            self.phase, self._since = "open", t
            return None
        if self.phase == "open":
            if t - self._since < OPEN_TIME:
                return None
            plan = self._new_plan
            ep.rig.hand.command(plan.q_pregrasp)
            ep.rig.wrist.follow(_move(ep.rig.wrist.commanded_pose(), plan.wrist, plan.approach))
            self.phase = "move"
            return None
        if self.phase == "move" and not ep.rig.wrist.busy:
            self.phase = ""
            ep.begin_closing(self._new_plan)
        return None


def _move(here: Pose, target: Pose, direction=(0.0, 0.0, -1.0)):
    """The open hand's path to a new grasp: a low hop when the yaw is kept, else along the
    plan's approach `direction` (from above, or from the side for a lateral grasp)."""
    c = (np.trace(here.rotation.T @ target.rotation) - 1.0) / 2.0
    if np.arccos(np.clip(c, -1.0, 1.0)) > SAME_YAW:
        return approach(here, target, clearance=0.10, duration=2.0, direction=direction)
    up = np.array([0.0, 0.0, HOP])
    a, b = Pose(here.position + up, here.rotation), Pose(target.position + up, target.rotation)
    across = float(np.linalg.norm(b.position - a.position))
    t_hop = max(HOP / HOP_SPEED, 0.15)
    return Waypoints([here, a, b, target], [t_hop, max(across / HOP_SPEED, 0.2), t_hop])
