"""Episode metrics: success, F_max/G, G~/G, mu~/mu, per-finger force traces, failure reason.

The paper defines F_max as "the peak contact force applied to the object", which reads two
ways; both are reported, from the simulator's ground truth sampled at every tactile frame of
the grasping and transport stages, each over the true weight G at that frame:

- `f_max_over_g`: the peak over time of the summed |contact force| between the hand (four
  fingers, all links, and the palm) and the object;
- `f_peak_contact_over_g`: the peak over time of the largest single finger's force (all
  contacts of that finger's links together; the palm is not a finger).

Without palm contact f_peak_contact_over_g <= f_max_over_g <= 4 f_peak_contact_over_g; a
palm that carries load can push f_max_over_g above the upper bound.

Success: the object is lifted and transported to the end of the scenario, never dropped,
moving less than `max_slip` and turning less than `max_rotation_deg` relative to the hand
after the grasping stage. `success` uses ours (SuccessCriteria(): 1 cm, 10 deg),
`success_public` the public simulation protocol's (PUBLIC_CRITERIA: 5 cm, 15 deg,
DexGraspBench).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

import numpy as np

from tacdexgrasp.core.types import FINGERS, GRAVITY, WristState
from tacdexgrasp.objects import ObjectSpec
from tacdexgrasp.runtime.tick_record import TickRecord


@dataclass(frozen=True)
class SuccessCriteria:
    """Thresholds of a successful episode: max_slip [m], max_rotation_deg [deg] relative to
    the hand; min_lift [m] above the table at the end; drop_distance [m] of relative motion
    taken as a drop."""

    max_slip: float = 0.01
    max_rotation_deg: float = 10.0
    min_lift: float = 0.03
    drop_distance: float = 0.03


PUBLIC_CRITERIA = SuccessCriteria(max_slip=0.05, max_rotation_deg=15.0, drop_distance=0.05)
"""The public simulation protocol's thresholds (DexGraspBench: moves < 5 cm, turns < 15 deg)."""

HAND_PARTS: tuple[str, ...] = (*FINGERS, "palm")
"""Keys of the `finger_forces` that MetricsTracker.update takes, in trace column order."""


HOLDABLE_CAPACITY = 1.2
"""A planned grasp is holdable when its grip capacity (moment included) is at least this
multiple of the weight: the improved method plans for 1.2 G~ (`robust.load_margin`), so below
it no controller's margin fits within the fingers' caps."""


@dataclass(frozen=True)
class EpisodeResult:
    """Metrics of one episode (see module doc).

    f_max_over_g, f_peak_contact_over_g: the two readings of F_max/G (module doc).
    success / failure_reason: under `criteria` (ours); success_public /
    failure_reason_public: under `criteria_public`. max_slip [m], max_rotation_deg [deg]:
    largest motion in the hand after grasping. mass [kg], friction: the true values at the end.
    rig: the rig kind ("realistic", "ideal"); rig_variation: what the seed drew for it.
    traces: per-tick arrays (time, stage, forces, estimates), not part of summary().
    faults: every fault the episode found, in order (dicts: kind, finger, time [s], detail,
    ticks; `control.sensor_health.Fault`). set_down: the episode lost its sensing and set the
    object down: the hand opened with the object on the table, never dropped.
    grip_capacity_over_g: the heaviest load the planned contacts could carry within the
    fingers' force caps at the true friction, with the moment about the true centre of mass
    (rigid objects), over the true weight (`planning.grip_capacity`; below 1 no controller
    holds the object with this grasp); NaN without the simulation's truth or a plan.
    `holdable`: whether that capacity reaches HOLDABLE_CAPACITY.
    force_floor_over_g: the least summed contact force with which the planned contacts hold
    the object at the true friction (moment included where the capacity's is, within the
    caps), over the true weight (`planning.force_floor`): the floor of f_max_over_g for that
    grasp; NaN where the capacity is, or where the contacts cannot hold the weight at all.
    f_max_over_floor: f_max_over_g over that floor (1 = no controller could use less).
    com_estimate: the centre-of-mass probe's last estimate [m] along the cloud's long axis
        from its centre (`com_regrasp`); com_error: that estimate minus the truth [m], both
        taken from the grip at the probe (analysis only); NaN where no probe concluded.
    regrasps: how many times the probe sent the episode back to grasp.
    com_time_added: [s] the rig time the probe and its regrasps added to the episode: from the
        first probed lift's start to the last lift's start (`ComStage.time_added`; the last
        lift then runs as a lift that needed no regrasp would); 0 without a regrasp.
    grasp_family: the planned grasp's family (`planning.families.FAMILIES`; "" without a
        planned grasp, e.g. a grasp file or a failed plan).

    A NaN is a missing value: in the JSON the tool writes (`run --json`, episodes.jsonl;
    `strict_json`) it is null. g_est_over_g and mu_est_over_mu are null when the controller
    made no estimate (no tactile frame arrived: `--fault no_frames`), grip_capacity_over_g
    as above.
    """

    object: str
    category: str
    method: str
    success: bool
    failure_reason: str
    f_max_over_g: float
    f_peak_contact_over_g: float
    success_public: bool
    failure_reason_public: str
    g_est_over_g: float
    mu_est_over_mu: float
    max_slip: float
    max_rotation_deg: float
    lifted: bool
    criteria: dict
    criteria_public: dict
    mass: float
    friction: float
    traces: dict = field(default_factory=dict, repr=False)
    rig: str = ""
    rig_variation: dict = field(default_factory=dict)
    faults: list = field(default_factory=list)
    set_down: bool = False
    grip_capacity_over_g: float = float("nan")
    force_floor_over_g: float = float("nan")
    f_max_over_floor: float = float("nan")
    com_estimate: float = float("nan")
    com_error: float = float("nan")
    regrasps: int = 0
    com_time_added: float = 0.0
    grasp_family: str = ""

    @property
    def holdable(self) -> bool | None:
        """The planned grasp could carry HOLDABLE_CAPACITY times the weight (a failure is then
        the controller's); None when its capacity is unknown (no truth or no plan)."""
        c = self.grip_capacity_over_g
        return None if not np.isfinite(c) else bool(c >= HOLDABLE_CAPACITY)

    def summary(self) -> dict:
        """The metrics without traces, JSON-ready (numpy values as Python numbers and lists)."""
        d = {f: getattr(self, f) for f in self.__dataclass_fields__ if f != "traces"}
        return _jsonable(d)


def _jsonable(value):
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _relative(position, rotation, wrist: WristState):
    R = wrist.rotation
    return R.T @ (position - wrist.position), R.T @ rotation


def _angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.degrees(np.arccos(min(max(c, -1.0), 1.0))))  # np.clip's value, cheaper


class MetricsTracker:
    """Accumulates an episode's metrics tick by tick.

    criteria: ours (`success`); public: the public protocol's (`success_public`). A drop
    ends the episode at the larger of the two drop distances, so that the public reading
    sees every slip up to its own limit. rig, rig_variation: copied into the result.
    """

    def __init__(self, criteria: SuccessCriteria, spec: ObjectSpec,
                 public: SuccessCriteria = PUBLIC_CRITERIA, rig: str = "",
                 rig_variation: Mapping | None = None):
        self.criteria = criteria
        self.public = public
        self.spec = spec
        self.rig = str(rig)
        self.rig_variation = dict(rig_variation or {})
        self.drop_distance = max(criteria.drop_distance, public.drop_distance)
        self.mass_true = spec.mass
        self.f_peak = 0.0
        self.f_peak_contact = 0.0
        self.ref = None
        self.max_slip = 0.0
        self.max_rot = 0.0
        self.dropped = False
        self.failure = ""
        self.in_transport = False
        self.transport_done = False
        self.start_height = None
        self.last: TickRecord | None = None
        self.grasp_started = False
        self.faults: list = []  # the Episode's fault log (objects with as_dict(), or dicts)
        self.set_down_ok = False
        self.grip_capacity = float("nan")
        """The plan's grip capacity over the true weight (EpisodeResult.grip_capacity_over_g)."""
        self.force_floor = float("nan")
        """The plan's force floor over the true weight (EpisodeResult.force_floor_over_g)."""
        self.com_estimate = self.com_error = float("nan")
        self.regrasps = 0
        self.com_time_added = 0.0
        self.grasp_family = ""
        """The planned grasp's family (EpisodeResult.grasp_family)."""
        keys = ("time", "stage", "target_normal", "measured_normal", "mu_est", "mass_est",
                "mass_true", "total_force", "part_forces", "wrist_z")
        self.traces: dict[str, list] = {k: [] for k in keys}

    def start_grasp(self, t: float) -> None:
        self.grasp_started = True

    def grasped(self, object_pose, wrist: WristState) -> None:
        self.ref = _relative(object_pose[0], object_pose[1], wrist)
        self.start_height = float(object_pose[0][2])

    def start_transport(self, t: float) -> None:
        self.in_transport = True

    def end_transport(self, t: float) -> None:
        self.transport_done = True
        self.in_transport = False

    def set_down(self, on_table: bool | None) -> None:
        """The hand is about to open over the table after a set-down: motion in the hand is
        no longer tracked. on_table: whether the object touches the table (None: unknown)."""
        self.set_down_ok = bool(on_table) and not self.dropped
        self.in_transport = False
        self.transport_done = False

    def com_estimated(self, estimate: float, error: float, regrasps: int) -> None:
        """The centre-of-mass probe concluded: its estimate [m], its error against the truth
        [m] (NaN without it) and the regrasps so far."""
        self.com_estimate, self.com_error = float(estimate), float(error)
        self.regrasps = int(regrasps)

    def regrasp(self, count: int) -> None:
        """The object is set down to be grasped again (`count` regrasps so far): motion in
        the hand counts from the next grasp on (the pivot that sent it back is not a slip of
        the grasp that holds)."""
        self.regrasps = int(count)
        self.ref = None
        self.in_transport = False
        self.max_slip = self.max_rot = 0.0

    def mass_changed(self, mass: float) -> None:
        self.mass_true = mass

    def fail(self, reason: str) -> None:
        if not self.failure:
            self.failure = reason

    @staticmethod
    def _part_forces(finger_forces: Mapping[str, float]) -> np.ndarray:
        """(5,) [N] in HAND_PARTS order; a missing part or a bad value raises ValueError."""
        missing = [p for p in HAND_PARTS if p not in finger_forces]
        if missing:
            raise ValueError(
                f"finger_forces lacks {missing}; it needs the keys {', '.join(HAND_PARTS)}"
            )
        values = [float(finger_forces[p]) for p in HAND_PARTS]
        forces = np.array(values)
        if not all(math.isfinite(f) and f >= 0.0 for f in values):
            bad = {p: f for p, f in zip(HAND_PARTS, forces.tolist(), strict=True)
                   if not (np.isfinite(f) and f >= 0.0)}
            raise ValueError(f"finger_forces must be finite magnitudes >= 0 N, got {bad}")
        return forces

    def update(self, rec: TickRecord, finger_forces: Mapping[str, float], touches_table: bool,
               stage: str) -> None:
        """Take one tick: its record, the true |contact force| [N] on the object of each hand
        part (keys HAND_PARTS: each finger's links together, and the palm), whether the
        object touches the table, and the stage name."""
        self.last = rec
        forces = self._part_forces(finger_forces)
        total = float(forces.sum())
        if self.grasp_started:
            weight = self.mass_true * GRAVITY
            self.f_peak = max(self.f_peak, total / weight)
            self.f_peak_contact = max(self.f_peak_contact, float(forces[:-1].max()) / weight)
        if self.ref is not None and (self.in_transport or self.transport_done):
            # _relative(object pose, the wrist's), without building a WristState
            R_w = rec.wrist_rotation
            p = R_w.T @ (rec.object_position - rec.wrist_position)
            R = R_w.T @ rec.object_rotation
            e = p - self.ref[0]
            slip = math.sqrt(e.dot(e))  # np.linalg.norm, exactly
            rot = _angle_deg(self.ref[1], R)
            self.max_slip = max(self.max_slip, slip)
            self.max_rot = max(self.max_rot, rot)
            if slip > self.drop_distance and not self.dropped:
                self.dropped = True
                self.fail(f"dropped at t={rec.time:.2f} s (moved {slip * 100:.1f} cm in the hand)")
        t = self.traces
        t["time"].append(rec.time)
        t["stage"].append(stage)
        t["target_normal"].append(np.einsum("ij,ij->i", rec.target_forces, rec.normals))
        t["measured_normal"].append(np.einsum("ij,ij->i", rec.measured_forces, rec.normals))
        t["mu_est"].append(rec.mu_est)
        t["mass_est"].append(rec.mass_est)
        t["mass_true"].append(self.mass_true)
        t["total_force"].append(total)
        t["part_forces"].append(forces)
        t["wrist_z"].append(float(rec.wrist_position[2]))

    def _lifted(self, c: SuccessCriteria) -> bool:
        rec = self.last
        if rec is None or self.start_height is None:
            return False
        return bool(rec.object_position[2] - self.start_height >= c.min_lift)

    def _reason(self, c: SuccessCriteria) -> str:
        """Why the episode fails under criteria `c` ("" when it succeeds)."""
        if self.failure:
            return self.failure
        if self.ref is None:
            return "grasping stage did not finish"
        if not self.transport_done:
            return "transport did not finish"
        if not self._lifted(c):
            return "object not lifted"
        if self.max_slip >= c.max_slip:
            return f"slipped {self.max_slip * 100:.1f} cm in the hand"
        if self.max_rot >= c.max_rotation_deg:
            return f"rotated {self.max_rot:.1f} deg in the hand"
        return ""

    def result(self) -> EpisodeResult:
        """The episode's metrics from the ticks seen so far."""
        rec = self.last
        reason = self._reason(self.criteria)
        reason_public = self._reason(self.public)
        mu_true = rec.mu_true if rec is not None else self.spec.friction
        mu_est = rec.mu_est if rec is not None else float("nan")
        mass_est = rec.mass_est if rec is not None else float("nan")
        traces = {k: (np.array(v) if k != "stage" else list(v)) for k, v in self.traces.items()}
        if not self.traces["part_forces"]:
            traces["part_forces"] = np.zeros((0, len(HAND_PARTS)))
        traces["fingers"] = list(FINGERS)
        traces["parts"] = list(HAND_PARTS)
        return EpisodeResult(
            object=self.spec.name,
            category=self.spec.category,
            method=rec.method if rec is not None else "",
            success=not reason,
            failure_reason=reason,
            f_max_over_g=float(self.f_peak),
            f_peak_contact_over_g=float(self.f_peak_contact),
            success_public=not reason_public,
            failure_reason_public=reason_public,
            g_est_over_g=float(mass_est / self.mass_true),
            mu_est_over_mu=float(mu_est / mu_true),
            max_slip=float(self.max_slip),
            max_rotation_deg=float(self.max_rot),
            lifted=self._lifted(self.criteria),
            criteria=asdict(self.criteria),
            criteria_public=asdict(self.public),
            mass=float(self.mass_true),
            friction=float(mu_true),
            traces=traces,
            rig=self.rig,
            rig_variation=dict(self.rig_variation),
            faults=[f.as_dict() if hasattr(f, "as_dict") else dict(f) for f in self.faults],
            set_down=self.set_down_ok,
            grip_capacity_over_g=float(self.grip_capacity),
            force_floor_over_g=float(self.force_floor),
            f_max_over_floor=float(self.f_peak / self.force_floor),
            com_estimate=float(self.com_estimate),
            com_error=float(self.com_error),
            regrasps=int(self.regrasps),
            com_time_added=float(self.com_time_added),
            grasp_family=str(self.grasp_family),
        )
