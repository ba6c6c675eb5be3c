"""TacDexGrasp (the paper's method) and its two ablations, w/o PID and w/o SOCP.

Each tick of the transport stage: contacts from the tactile frame -> estimates (mu~, G~)
-> target forces (the SOCP with the tactile lower bound) -> tracking (the joint-space force
PID). The ablations swap one block: w/o SOCP takes the paper's heuristic split, w/o PID
applies the targets open loop through the servo stiffness.
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.control.allocation import (
    AllocationError,
    AllocationProblem,
    tighten_lower_bounds,
)
from tacdexgrasp.control.estimators import FrictionEstimator, GraspEstimator, WeightEstimator
from tacdexgrasp.control.force_pid import ForcePID
from tacdexgrasp.control.method import GraspMethod, Observation, TickReport
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.pyramid import PyramidAllocator
from tacdexgrasp.control.socp import SocpAllocator
from tacdexgrasp.leap_hand import FINGER_JOINTS
from tacdexgrasp.types import FINGERS

FINGER_GROUPS = [list(FINGER_JOINTS[f]) for f in FINGERS]
FLEXION_MASK = np.ones(16)
FLEXION_MASK[[FINGER_JOINTS[f][0] for f in ("index", "middle", "ring")]] = 0.0
"""Joints the force PID moves when abduction is held: all but the fingers' side joints."""


class TacDexGrasp(GraspMethod):
    """SOCP force allocation + force PID, with tactile estimation of mu and G."""

    name = "tacdexgrasp"

    def __init__(self, params: ControllerParams, lower, upper):
        super().__init__(params, lower, upper)
        self.allocator = SocpAllocator() if params.allocator == "socp" else PyramidAllocator()
        self._build(params)

    def _build(self, p: ControllerParams) -> None:
        self.estimator = GraspEstimator(
            FrictionEstimator(
                p.mu_window, p.mu_init, p.friction_threshold, smoothing=p.mu_smoothing
            ),
            WeightEstimator(p.weight_window, p.mass_init, p.contact_threshold),
        )
        self.pid = ForcePID(
            16, self.lower, self.upper, kp=p.kp, ki=p.ki, kd=p.kd, max_step=p.max_step,
            normal_only=p.tracking == "normal", finger_joints=FINGER_GROUPS, base=p.pid_base,
        )  # fmt: skip
        self.f_prev: dict[str, np.ndarray] = {}
        self.last_targets: dict[str, np.ndarray] = {}
        self._last_stamp: float | None = None

    def reset_transport(self) -> None:
        self._build(self.params)

    def update_params(self, params: ControllerParams) -> None:
        old = self.params
        super().update_params(params)
        if params.allocator != old.allocator:
            self.allocator = SocpAllocator() if params.allocator == "socp" else PyramidAllocator()
        est = self.estimator
        est.friction.mu_init = params.mu_init
        est.friction.force_threshold = params.friction_threshold
        est.weight.mass_init = params.mass_init
        est.weight.force_threshold = params.contact_threshold
        if params.mu_window != old.mu_window:
            est.friction.resize(params.mu_window)
        if params.weight_window != old.weight_window:
            est.weight.resize(params.weight_window)
        pid = self.pid
        pid.kp[:], pid.ki[:], pid.kd[:] = params.kp, params.ki, params.kd
        pid.max_step = params.max_step
        pid.normal_only = params.tracking == "normal"
        pid.base = params.pid_base

    # -- blocks the ablations replace -----------------------------------------------------
    def compute_targets(self, obs: Observation) -> tuple[dict[str, np.ndarray], str, float]:
        """Target world forces per contact finger, solver status, solve time [s]."""
        p = self.params
        contacts = obs.contacts.contacts
        mu = p.friction_margin * self.estimator.mu
        gamma_low = tighten_lower_bounds(
            [c.tangential_magnitude for c in contacts], mu, p.gamma_up, p.gamma_low
        )
        # previous targets are kept in the world frame: tangent bases may change between ticks
        f_prev = np.array([c.basis.T @ self.f_prev.get(c.finger, np.zeros(3)) for c in contacts])
        problem = AllocationProblem.from_contacts(
            contacts, mu, self.estimator.gravity_support, f_prev, gamma_low, p.gamma_up,
            p.beta1, p.beta2,
        )  # fmt: skip
        solution = self.allocator.solve(problem)
        targets = {c.finger: solution.forces_world[i] for i, c in enumerate(contacts)}
        self.f_prev = dict(targets)
        return targets, solution.status, solution.total_time_s

    def track(self, obs: Observation, targets: dict[str, np.ndarray], dt: float) -> np.ndarray:
        """Joint targets that drive the measured forces to `targets`."""
        cs = obs.contacts
        by_finger = {c.finger: (c, cs.jacobians[i]) for i, c in enumerate(cs.contacts)}
        J = np.zeros((12, 16))
        ft, fr, nrm = np.zeros((4, 3)), np.zeros((4, 3)), np.tile([0.0, 0.0, 1.0], (4, 1))
        active = np.zeros(4, dtype=bool)
        for k, f in enumerate(FINGERS):
            if f in by_finger and f in targets:
                c, Jf = by_finger[f]
                J[3 * k : 3 * k + 3] = Jf if self.params.pid_abduction else Jf * FLEXION_MASK
                ft[k], fr[k], nrm[k] = targets[f], c.force_world, c.normal
                active[k] = True
        command = self.pid.step(obs.joints.q, J, ft, fr, nrm, active, dt=dt)
        return command.q_cmd

    # -- the tick ---------------------------------------------------------------------------
    def transport_step(self, obs: Observation) -> TickReport:
        est = self.estimator
        contacts = obs.contacts
        est.update(contacts.contacts, obs.wrist.acceleration)
        stamp = obs.frame.stamp
        dt = 1.0 / 30.0 if self._last_stamp is None else max(stamp - self._last_stamp, 1e-3)
        self._last_stamp = stamp
        if self.pid.q_cmd_prev is None:
            self.pid.reset(self.closing.target() if self.closing else obs.joints.q)
        status, solve_time, note, held = "", 0.0, "", False
        if len(contacts) == 0:
            targets: dict[str, np.ndarray] = {}
            note = "no contact"
        else:
            try:
                targets, status, solve_time = self.compute_targets(obs)
                self.last_targets = targets
            except AllocationError as exc:
                targets = {f: t for f, t in self.last_targets.items() if f in contacts.fingers}
                status, note, held = exc.status or "failed", f"allocator: {exc}", True
        q_cmd = self.track(obs, targets, dt) if targets else self.pid.q_cmd_prev.copy()
        q_cmd = self._close_missing(q_cmd, set(targets))
        self.pid.q_cmd_prev = q_cmd.copy()
        return TickReport(
            q_cmd, targets, est.mu, est.mass, est.gravity_support.copy(), status, solve_time,
            held, note,
        )  # fmt: skip

    def _close_missing(self, q_cmd: np.ndarray, tracked: set[str]) -> np.ndarray:
        """Fingers of the grasp without a target keep closing slowly to find the object."""
        if self.closing is None:
            return q_cmd
        q = q_cmd.copy()
        c = self.closing
        for f in c.fingers:
            if f in tracked:
                continue
            idx = list(FINGER_JOINTS[f])
            limit = c.q_pregrasp[idx] + c.max_progress * c.dq_grasp[idx]
            step = c.dq_grasp[idx] / c.n1
            moved = q[idx] + step
            # stop where the closing budget ends, whichever direction each joint moves
            q[idx] = np.where(step >= 0, np.minimum(moved, np.maximum(limit, q[idx])),
                              np.maximum(moved, np.minimum(limit, q[idx])))  # fmt: skip
        return np.clip(q, self.lower, self.upper)


class NoSocp(TacDexGrasp):
    """Ablation w/o SOCP: the thumb applies eta G~ / (2 mu~), the other n-1 fingers share
    eta G~ / (2 (n-1) mu~) each, along their normals (eta = 2). With the thumb out of
    contact, the n fingers get eta G~ / (2 n mu~) each."""

    name = "no-socp"
    eta = 2.0

    def compute_targets(self, obs):
        contacts = obs.contacts.contacts
        G = float(np.linalg.norm(self.estimator.gravity_support))
        mu, n = self.estimator.mu, len(contacts)
        thumb_in = any(c.finger == "thumb" for c in contacts)
        targets = {}
        for c in contacts:
            if c.finger == "thumb":
                fn = self.eta * G / (2 * mu)
            elif thumb_in:
                fn = self.eta * G / (2 * max(n - 1, 1) * mu)
            else:
                fn = self.eta * G / (2 * n * mu)
            targets[c.finger] = min(fn, self.params.gamma_up) * c.normal
        return targets, "heuristic", 0.0


class NoPid(TacDexGrasp):
    """Ablation w/o PID: SOCP targets applied open loop, q = q_touch + K^-1 J^T f~, with K
    the nominal servo stiffness and q_touch the joint targets at the end of closing."""

    name = "no-pid"
    servo_stiffness = 2.0  # [N*m/rad], the nominal kp of the hand's servos

    def reset_transport(self) -> None:
        super().reset_transport()
        self.q_touch: np.ndarray | None = None

    def track(self, obs, targets, dt):
        if self.q_touch is None:
            self.q_touch = self.pid.q_cmd_prev.copy()
        q = self.pid.q_cmd_prev.copy()
        for i, c in enumerate(obs.contacts.contacts):
            if c.finger in targets:
                idx = list(FINGER_JOINTS[c.finger])
                tau = obs.contacts.jacobians[i].T @ targets[c.finger]
                q[idx] = self.q_touch[idx] + tau[idx] / self.servo_stiffness
        step = np.clip(q - self.pid.q_cmd_prev, -self.params.max_step, self.params.max_step)
        return np.clip(self.pid.q_cmd_prev + step, self.lower, self.upper)
