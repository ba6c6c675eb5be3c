"""Joint-space contact-force PID (paper, Sec. III-C): joint position targets from force errors.

    tau    = J(q)^T (f~ - f_real)                      [N*m]
    q_cmd  = q + kp tau + ki int(tau dt) + kd d(tau)/dt  [rad]

J is the stacked (3m, n_joints) world-frame fingertip position Jacobian [m/rad] and the
forces are stacked world forces the fingers apply to the object [N], so moving a fingertip
along +f increases f and positive gains close the loop. With `normal_only` (the default, as
in the paper, where only normal components are regulated) each contact's error is projected
on its inward normal first: e_i <- (n_i . e_i) n_i.

Then: anti-windup (the integral is clamped to +-integral_limit [N*m*s] and frozen on joints
whose command saturated in the error's direction), the per-tick step limit
|q_cmd - q_cmd_prev| <= max_step [rad] and the joint limits. Per-finger integrators reset
when a finger loses contact (`active` mask; `finger_joints` says which joints each finger
drives). Inactive fingers' joints hold their last command.

Never NaN: if any input used this tick is non-finite (or dt <= 0) the previous command is
held unchanged, no state is updated and the returned `PIDCommand.held` is True.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class PIDCommand:
    """One tick's output.

    q_cmd: (n_joints,) [rad] joint position targets (always finite, within limits).
    tau: (n_joints,) [N*m] error torque J^T e used this tick (zeros when held).
    held: True if the input was rejected and the last safe command was repeated.
    reason: why it was held ("" otherwise).
    step_limited, at_limit: (n_joints,) bool, joints clipped by the step or joint limit.
    """

    q_cmd: np.ndarray
    tau: np.ndarray
    held: bool
    reason: str
    step_limited: np.ndarray
    at_limit: np.ndarray


def _vector(value, n: int, name: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


class ForcePID:
    """Contact-force PID producing joint position targets (see module doc).

    n_joints: number of hand joints. kp [rad/(N*m)], ki [rad/(N*m*s)], kd [rad*s/(N*m)]:
        scalar or (n_joints,) gains (>= 0). Defaults suit a position-servoed finger of joint
        stiffness ~1-5 N*m/rad on ~1000 N/m contacts at 30 Hz; tune on the hand.
    q_min, q_max: (n_joints,) [rad] joint limits. max_step: [rad] per-tick command change.
    integral_limit: [N*m*s] clamp of each joint's int(tau dt).
    dt: [s] default tick period (tactile rate). derivative_filter: [0, 1) first-order
        smoothing of d(tau)/dt (0 = raw finite difference).
    normal_only: regulate only the normal component of each contact's error.
    finger_joints: joint indices driven by each contact/finger, in contact order; None means
        one group (integrators reset only when no contact is active).
    """

    def __init__(
        self,
        n_joints: int,
        q_min,
        q_max,
        kp=0.3,
        ki=6.0,
        kd=0.0,
        max_step: float = 0.05,
        integral_limit: float = 0.1,
        dt: float = 1.0 / 30.0,
        derivative_filter: float = 0.0,
        normal_only: bool = True,
        finger_joints: Sequence[Sequence[int]] | None = None,
    ) -> None:
        if int(n_joints) != n_joints or n_joints < 1:
            raise ValueError(f"n_joints must be a positive integer, got {n_joints!r}")
        n = self.n_joints = int(n_joints)
        self.q_min = _vector(q_min, n, "q_min")
        self.q_max = _vector(q_max, n, "q_max")
        if np.any(self.q_min > self.q_max):
            raise ValueError("q_min must be <= q_max for every joint")
        self.kp, self.ki, self.kd = (_vector(g, n, name) for g, name in ((kp, "kp"), (ki, "ki"), (kd, "kd")))
        if np.any(self.kp < 0) or np.any(self.ki < 0) or np.any(self.kd < 0):
            raise ValueError("PID gains must be >= 0")
        for value, name in ((max_step, "max_step"), (integral_limit, "integral_limit"), (dt, "dt")):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        if not 0.0 <= derivative_filter < 1.0:
            raise ValueError(f"derivative_filter must be in [0, 1), got {derivative_filter!r}")
        self.max_step = float(max_step)
        self.integral_limit = float(integral_limit)
        self.dt = float(dt)
        self.derivative_filter = float(derivative_filter)
        self.normal_only = bool(normal_only)
        if finger_joints is not None:
            groups = [np.asarray(g, dtype=int) for g in finger_joints]
            for g in groups:
                if g.size and (g.min() < 0 or g.max() >= n):
                    raise ValueError(f"finger_joints index out of range 0..{n - 1}: {g.tolist()}")
            self.finger_joints: list[np.ndarray] | None = groups
        else:
            self.finger_joints = None
        self.reset()

    # ---- state ----------------------------------------------------------------------------

    def reset(self, q_cmd=None) -> None:
        """Clear integrators and derivative memory; set the last command (None = unknown)."""
        n = self.n_joints
        self.integral = np.zeros(n)
        self._tau_prev = np.zeros(n)
        self._have_prev = np.zeros(n, dtype=bool)
        self._dtau = np.zeros(n)
        self.q_cmd_prev: np.ndarray | None = None
        if q_cmd is not None:
            q = np.asarray(q_cmd, dtype=float).reshape(n)
            if not np.all(np.isfinite(q)):
                raise ValueError("reset command must be finite")
            self.q_cmd_prev = np.clip(q, self.q_min, self.q_max)

    def reset_joints(self, joints) -> None:
        """Clear the integrator and derivative memory of the given joints."""
        self.integral[joints] = 0.0
        self._dtau[joints] = 0.0
        self._have_prev[joints] = False

    def _joint_mask(self, active: np.ndarray) -> np.ndarray:
        """(n,) bool: joints driven by an active contact."""
        if self.finger_joints is None:
            return np.full(self.n_joints, bool(active.any()))
        mask = np.zeros(self.n_joints, dtype=bool)
        for i, joints in enumerate(self.finger_joints[: active.size]):
            if active[i]:
                mask[joints] = True
        return mask

    def _hold(self, q, reason: str) -> PIDCommand:
        if self.q_cmd_prev is None:
            q = np.asarray(q, dtype=float).reshape(-1) if q is not None else np.empty(0)
            if q.shape != (self.n_joints,) or not np.all(np.isfinite(q)):
                raise ValueError(
                    f"cannot hold: input rejected ({reason}) and no previous command; "
                    "call reset(q_cmd) with the current joint targets first"
                )
            self.q_cmd_prev = np.clip(q, self.q_min, self.q_max)
        none = np.zeros(self.n_joints, dtype=bool)
        return PIDCommand(self.q_cmd_prev.copy(), np.zeros(self.n_joints), True, reason, none, none)

    # ---- the tick -------------------------------------------------------------------------

    def step(
        self,
        q,
        jacobian,
        f_target,
        f_real,
        normals=None,
        active=None,
        dt: float | None = None,
    ) -> PIDCommand:
        """One control tick.

        q: (n,) [rad] measured joints. jacobian: (3m, n) [m/rad] stacked world fingertip
        Jacobian. f_target, f_real: (m, 3) [N] target and measured world forces on the object.
        normals: (m, 3) inward unit normals (needed when normal_only). active: (m,) bool
        contacts in touch (None = all); inactive contacts contribute no error, their fingers'
        integrators reset and their joints hold the last command. dt: [s] (None = self.dt).
        """
        n = self.n_joints
        try:
            q = np.asarray(q, dtype=float).reshape(n)
            J = np.asarray(jacobian, dtype=float)
            ft = np.asarray(f_target, dtype=float).reshape(-1, 3)
            fr = np.asarray(f_real, dtype=float).reshape(-1, 3)
            m = ft.shape[0]
            J = J.reshape(3 * m, n)
            if fr.shape != (m, 3):
                raise ValueError("f_real shape")
            act = np.ones(m, dtype=bool) if active is None else np.asarray(active, bool).reshape(m)
            nrm = None
            if self.normal_only:
                if normals is None:
                    raise ValueError("normals are required with normal_only=True")
                nrm = np.asarray(normals, dtype=float).reshape(m, 3)
        except (TypeError, ValueError) as exc:
            return self._hold(q if isinstance(q, np.ndarray) else None, f"bad input: {exc}")
        dt = self.dt if dt is None else float(dt)
        if not (math.isfinite(dt) and dt > 0.0):
            return self._hold(q, f"bad dt {dt!r}")
        used = [q, J[np.repeat(act, 3)], ft[act], fr[act]]
        if nrm is not None:
            used.append(nrm[act])
        if not all(np.all(np.isfinite(x)) for x in used):
            return self._hold(q, "non-finite input")

        if self.q_cmd_prev is None:
            self.q_cmd_prev = np.clip(q, self.q_min, self.q_max)
        err = np.where(act[:, None], ft - fr, 0.0)
        if nrm is not None:
            unit = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
            err = np.sum(err * unit, axis=1, keepdims=True) * unit
            err[~act] = 0.0
        Jm = np.where(np.repeat(act, 3)[:, None], J, 0.0)
        tau = Jm.T @ err.reshape(-1)

        joints_on = self._joint_mask(act)
        self.reset_joints(~joints_on)

        # derivative (zero on the first tick after a reset)
        raw = np.where(self._have_prev, (tau - self._tau_prev) / dt, 0.0)
        a = self.derivative_filter
        self._dtau = a * self._dtau + (1.0 - a) * raw
        self._tau_prev = tau.copy()
        self._have_prev = joints_on.copy()

        integral = np.clip(self.integral + tau * dt, -self.integral_limit, self.integral_limit)
        integral = np.where(joints_on, integral, 0.0)
        q_raw = q + self.kp * tau + self.ki * integral + self.kd * self._dtau
        q_raw = np.where(joints_on, q_raw, self.q_cmd_prev)

        lo = np.maximum(self.q_cmd_prev - self.max_step, self.q_min)
        hi = np.minimum(self.q_cmd_prev + self.max_step, self.q_max)
        q_cmd = np.clip(q_raw, lo, hi)
        clipped_up, clipped_down = q_raw > hi, q_raw < lo
        at_limit = ((q_raw > self.q_max) | (q_raw < self.q_min)) & (clipped_up | clipped_down)
        step_limited = (clipped_up | clipped_down) & ~at_limit
        # anti-windup: keep the old integral where the command saturated in tau's direction
        freeze = (clipped_up & (tau > 0)) | (clipped_down & (tau < 0))
        self.integral = np.where(freeze, np.where(joints_on, self.integral, 0.0), integral)
        self.q_cmd_prev = q_cmd
        return PIDCommand(q_cmd.copy(), tau, False, "", step_limited, at_limit)
