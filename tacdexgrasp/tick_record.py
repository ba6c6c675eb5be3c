"""What the loop knows after one tick: everything the console shows and the recorder keeps."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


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
