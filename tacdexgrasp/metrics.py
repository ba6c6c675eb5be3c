"""Episode metrics: success, F_max/G, G~/G, mu~/mu, per-finger force traces, failure reason.

F_max/G is the peak over the episode (grasping and transport stages, sampled at every
tactile frame) of the summed magnitudes of all contact forces between the hand and the
object (simulator ground truth, pads and links), divided by the true weight.
Success: the object is lifted and transported to the end of the scenario, never dropped,
moving less than `max_slip` and turning less than `max_rotation_deg` relative to the hand
after the grasping stage.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from tacdexgrasp.sim.objects import ObjectSpec
from tacdexgrasp.tick_record import TickRecord
from tacdexgrasp.types import FINGERS, GRAVITY, WristState


@dataclass(frozen=True)
class SuccessCriteria:
    """Thresholds of a successful episode: max_slip [m], max_rotation_deg [deg] relative to
    the hand; min_lift [m] above the table at the end; drop_distance [m] of relative motion
    taken as a drop."""

    max_slip: float = 0.01
    max_rotation_deg: float = 10.0
    min_lift: float = 0.03
    drop_distance: float = 0.03


@dataclass(frozen=True)
class EpisodeResult:
    """Metrics of one episode (see module doc)."""

    object: str
    category: str
    method: str
    success: bool
    failure_reason: str
    f_max_over_g: float
    g_est_over_g: float
    mu_est_over_mu: float
    max_slip: float
    max_rotation_deg: float
    lifted: bool
    criteria: dict
    mass: float
    friction: float
    traces: dict = field(default_factory=dict, repr=False)

    def summary(self) -> dict:
        """The scalar metrics (no traces), JSON-ready."""
        d = asdict(self)
        d.pop("traces")
        return d


def _relative(position, rotation, wrist: WristState):
    R = wrist.rotation
    return R.T @ (position - wrist.position), R.T @ rotation


def _angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


class MetricsTracker:
    """Accumulates an episode's metrics tick by tick."""

    def __init__(self, criteria: SuccessCriteria, spec: ObjectSpec):
        self.criteria = criteria
        self.spec = spec
        self.mass_true = spec.mass
        self.f_peak = 0.0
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
        self.traces: dict[str, list] = {
            "time": [], "stage": [], "target_normal": [], "measured_normal": [],
            "mu_est": [], "mass_est": [], "mass_true": [], "total_force": [], "wrist_z": [],
        }  # fmt: skip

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

    def mass_changed(self, mass: float) -> None:
        self.mass_true = mass

    def fail(self, reason: str) -> None:
        if not self.failure:
            self.failure = reason

    def update(self, rec: TickRecord, true_force: float, touches_table: bool, stage: str) -> None:
        self.last = rec
        if self.grasp_started:
            self.f_peak = max(self.f_peak, true_force / (self.mass_true * GRAVITY))
        if self.ref is not None and (self.in_transport or self.transport_done):
            wrist = WristState(rec.time, rec.wrist_position, rec.wrist_rotation)
            p, R = _relative(rec.object_position, rec.object_rotation, wrist)
            slip = float(np.linalg.norm(p - self.ref[0]))
            rot = _angle_deg(self.ref[1], R)
            self.max_slip = max(self.max_slip, slip)
            self.max_rot = max(self.max_rot, rot)
            if slip > self.criteria.drop_distance and not self.dropped:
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
        t["total_force"].append(true_force)
        t["wrist_z"].append(float(rec.wrist_position[2]))

    def result(self) -> EpisodeResult:
        c = self.criteria
        rec = self.last
        lifted = bool(
            rec is not None and self.start_height is not None
            and rec.object_position[2] - self.start_height >= c.min_lift
        )  # fmt: skip
        reason = self.failure
        if not reason:
            if self.ref is None:
                reason = "grasping stage did not finish"
            elif not self.transport_done:
                reason = "transport did not finish"
            elif not lifted:
                reason = "object not lifted"
            elif self.max_slip >= c.max_slip:
                reason = f"slipped {self.max_slip * 100:.1f} cm in the hand"
            elif self.max_rot >= c.max_rotation_deg:
                reason = f"rotated {self.max_rot:.1f} deg in the hand"
        mu_true = rec.mu_true if rec is not None else self.spec.friction
        mu_est = rec.mu_est if rec is not None else float("nan")
        mass_est = rec.mass_est if rec is not None else float("nan")
        traces = {k: (np.array(v) if k != "stage" else list(v)) for k, v in self.traces.items()}
        traces["fingers"] = list(FINGERS)
        return EpisodeResult(
            object=self.spec.name, category=self.spec.category,
            method=rec.method if rec is not None else "", success=not reason,
            failure_reason=reason, f_max_over_g=float(self.f_peak),
            g_est_over_g=float(mass_est / self.mass_true), mu_est_over_mu=float(mu_est / mu_true),
            max_slip=float(self.max_slip), max_rotation_deg=float(self.max_rot), lifted=lifted,
            criteria=asdict(c), mass=float(self.mass_true), friction=float(mu_true), traces=traces,
        )  # fmt: skip
