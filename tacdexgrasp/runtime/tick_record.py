"""What the loop knows after one tick: everything the console shows and the recorder keeps."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from tacdexgrasp.core.types import FINGERS

if TYPE_CHECKING:
    from tacdexgrasp.control.method import Observation, TickReport
    from tacdexgrasp.core.hardware import GroundTruth, Rig

NAN3 = np.full(3, np.nan)
_NAN4 = np.full(4, np.nan)
_NAN4.flags.writeable = False  # copied for each record


@dataclass(frozen=True)
class TickRecord:
    """One controller tick (one tactile frame).

    Arrays indexed by finger follow types.FINGERS. World frame, SI units.

    time [s] simulation time; tick: tick counter; stage: Stage value; method: method name.
    q, q_target: (16,) [rad] measured joints and the targets sent.
    wrist_position (3,), wrist_rotation (3, 3): measured hand base; wrist_target (3,).
    object_position (3,), object_rotation (3, 3): true object pose (simulation only).
    in_contact: (4,) bool; contact_points, normals: (4, 3) [m], unit inward normals;
    measured_forces, target_forces: (4, 3) [N] on the object (zeros where none);
    has_target: (4,) bool; force_ratio: (4,) |f_t| / (mu~ f_n) (NaN out of contact);
    at_limit: (4,) bool, target normal force at gamma_up.
    taxels: (4, rows, cols, 3) [N] sensor-frame taxel forces.
    mu_est, mass_est [kg], gravity_est (3,) [N]; mu_true, mass_true [kg].
    solver_status, solve_time_s [s], tick_time_s [s] (wall time of the controller tick).
    held: the method held its last targets; note: why.
    events: what happened this tick (disturbances, operator commands, stage changes).
    faults: the faults active at this tick, in plain words (a pad out of use, a stale frame,
    solver failures, a set-down; `control.sensor_health`), for the console's alarm.
    wrist_acceleration: (3,) [m/s^2] the hand's linear acceleration (gravity excluded) the
    controller saw this tick (the weight estimate corrects for it).
    control_stage: the stage whose logic the controller ran on this tick's frame ("" when no
    good new frame reached it); with the contacts and wrist_acceleration, the observation
    stream a what-if replay (`tacdexgrasp.whatif`) reruns the blocks on.
    controller_params: the controller parameters in effect, as nested JSON
    (`ControllerParams.to_dict`; recorded when they change).
    force_ratio_true: (4,) |f_t| / (mu f_n) at the simulation's true mu (analysis only; NaN on
    hardware and out of contact), beside force_ratio's ratio at the estimate mu~.
    slipping: (4,) bool, the fingers the method's own slip detector saw slip this tick.
    """

    time: float
    tick: int
    stage: str
    method: str
    q: np.ndarray
    q_target: np.ndarray
    wrist_position: np.ndarray
    wrist_rotation: np.ndarray
    wrist_target: np.ndarray
    object_position: np.ndarray
    object_rotation: np.ndarray
    in_contact: np.ndarray
    contact_points: np.ndarray
    normals: np.ndarray
    measured_forces: np.ndarray
    target_forces: np.ndarray
    has_target: np.ndarray
    force_ratio: np.ndarray
    at_limit: np.ndarray
    taxels: np.ndarray
    mu_est: float
    mass_est: float
    gravity_est: np.ndarray
    mu_true: float
    mass_true: float
    solver_status: str = ""
    solve_time_s: float = 0.0
    tick_time_s: float = 0.0
    held: bool = False
    note: str = ""
    events: tuple[str, ...] = field(default_factory=tuple)
    faults: tuple[str, ...] = field(default_factory=tuple)
    wrist_acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))
    control_stage: str = ""
    controller_params: str = ""
    force_ratio_true: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))
    slipping: np.ndarray = field(default_factory=lambda: np.zeros(4, bool))

    @property
    def total_force(self) -> float:
        """Sum over fingers of |measured force| [N]."""
        return float(np.linalg.norm(self.measured_forces, axis=1).sum())

    @classmethod
    def from_tick(
        cls,
        rig: Rig,
        truth: GroundTruth | None,
        obs: Observation | None,
        report: TickReport,
        *,
        tick: int,
        stage: str,
        method: str,
        tick_time: float,
        raw_frame,
        mu_init: float,
        gamma_up: float,
        events: tuple[str, ...],
        faults: tuple[str, ...],
        control_stage: str,
        controller_params: str,
    ) -> TickRecord:
        """The record of one tick: what `rig` measures now, what the controller saw (`obs`,
        None when no good new frame reached it) and answered (`report`), and the truth when
        there is one (analysis only). raw_frame: the frame the sensors sent, faulty pads too
        (their taxels, non-finite as 0); mu_init: the mu~ of the force ratios before the
        method has an estimate; gamma_up [N]: the cap `at_limit` compares with."""
        in_contact = np.zeros(4, bool)
        points, normals = np.zeros((4, 3)), np.zeros((4, 3))
        measured, targets = np.zeros((4, 3)), np.zeros((4, 3))
        has_target, at_limit = np.zeros(4, bool), np.zeros(4, bool)
        ratio, ratio_true = _NAN4.copy(), _NAN4.copy()
        taxels = np.zeros((4, *rig.taxel_grid, 3))
        mu = report.mu if math.isfinite(report.mu) else mu_init
        mu_true = truth.object_friction() if truth else np.nan  # analysis only
        if raw_frame is not None:
            for k, f in enumerate(FINGERS):
                pad = raw_frame.pads.get(f)
                if pad is not None and pad.taxel_forces.shape == taxels[k].shape:
                    taxels[k] = pad.taxel_forces
            if not np.logical_and.reduce(np.isfinite(taxels), axis=None):  # .all(), cheaper
                # non-finite as 0, all pads in one pass
                np.nan_to_num(taxels, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
        if obs is not None and len(obs.contacts):
            cset = obs.contacts
            rows = [FINGERS.index(c.finger) for c in cset.contacts]  # one contact per finger
            in_contact[rows] = True
            # the contact set's stacked arrays: each row its contact's position, normal, force
            points[rows], normals[rows], measured[rows] = (
                cset.positions, cset.normals, cset.forces_world)
            for k, c in zip(rows, cset.contacts, strict=True):
                fn = c.force_local[0]
                ratio[k] = c.tangential_magnitude / (mu * fn) if fn > 1e-9 else np.nan
                ratio_true[k] = ratio[k] * mu / mu_true  # NaN without the truth
        for f, t in report.target_forces.items():
            k = FINGERS.index(f)
            targets[k], has_target[k] = t, True
            n = normals[k] if in_contact[k] else t / max(np.linalg.norm(t), 1e-9)
            at_limit[k] = float(t @ n) >= gamma_up - 0.02
        wrist = rig.wrist.state()
        commanded = getattr(rig.wrist, "commanded_position", None)  # the position alone
        wrist_target = commanded() if commanded is not None else rig.wrist.commanded_pose().position
        obj_p, obj_R = truth.object_pose() if truth else (NAN3, np.full((3, 3), np.nan))
        return cls(
            time=rig.time,
            tick=tick,
            stage=stage,
            method=method,
            q=rig.hand.joint_state().q,
            q_target=rig.hand.target,
            wrist_position=wrist.position,
            wrist_rotation=wrist.rotation,
            wrist_target=wrist_target,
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
            mu_true=mu_true,
            mass_true=truth.object_mass() if truth else np.nan,
            solver_status=report.solver_status,
            solve_time_s=report.solve_time_s,
            tick_time_s=tick_time,
            held=report.held,
            note=report.note,
            events=events,
            faults=faults,
            wrist_acceleration=(obs.wrist if obs is not None else wrist).acceleration,
            control_stage=control_stage if obs is not None else "",
            controller_params=controller_params,
            force_ratio_true=ratio_true,
            slipping=np.array([f in report.slipping for f in FINGERS]),
        )
