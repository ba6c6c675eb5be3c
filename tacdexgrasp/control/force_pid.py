"""Joint-space contact-force PID (paper, Sec. III-C): joint position targets from force errors.

    tau    = J(q)^T (f~ - f_real)                         [N*m]
    q_cmd  = base + kp tau + ki int(tau dt) + kd d(tau)/dt  [rad]

with base = q, the measured joints, as in the paper (`base="measured"`), or the previous
command (`base="command"`).

J is the stacked (3m, n_joints) world-frame fingertip position Jacobian [m/rad] and the
forces are stacked world forces the fingers apply to the object [N], so moving a fingertip
along +f increases f and positive gains close the loop. With `normal_only` (the default, as
in the paper, where only normal components are regulated) each contact's error is projected
on its inward normal first: e_i <- (n_i . e_i) n_i.

With `internal_only` the part of the errors that would push the object as a whole is removed
too: the errors e_i (each in its projection P_i, n_i n_i^T or I) give the net force error
d = (sum P_i)^+ sum P_i e_i, and e_i <- P_i (e_i - d), so that sum e_i = 0. The net force on
a held object is set by its weight and acceleration, not by the fingers: with pads that read
a few percent high or low, targets that balance in the sensors' readings cannot all be met,
and integrating that remainder moves every finger the same way while the squeeze stays put
(the grasp creeps through the hand). What is left is the squeeze, which the fingers can set.
This needs the measured contacts to close the squeeze among themselves: some pair's normals at
more than 90 deg, and their measured normal forces' net at most SQUEEZE_CLOSED of their sum.
When what they push against is not among them (the opposing pad out of use, its finger
holding), their whole error is kept.

Then: anti-windup (the integral is clamped to +-integral_limit [N*m*s] and frozen on joints
whose command saturated in the error's direction), the per-tick step limit
|q_cmd - q_cmd_prev| <= max_step [rad] and the joint limits. Per-finger integrators reset
when a finger loses contact (`active` mask; `finger_joints` says which joints each finger
drives). Inactive fingers' joints hold their last command.

Gains and stability (quasi-static position servos of stiffness K [N*m/rad] on every joint, a
rigid contact pinning the tip, square J): with base="measured" each tick gives
f' = K (kp e + ki S'), e = f~ - f, S' = S + e dt, stable iff K kp < 1 and
K (kp + ki dt / 2) < 1; the integral holds the servo's deflection K^-1 J^T f. Softer contacts
lower the loop gain (slower, never less stable in the scalar case).

Caveat of the measured base: a deflection that no regulated error integrates (tangential load
with normal_only, or any load with zero error) is re-based every tick, so the command creeps
by K^-1 J^T f_t per tick under a persistent tangential load. base="command" avoids that
creep: the command itself holds the deflection and kp acts as an integral gain (stable for
K kp < 2, deadbeat at 1; ki is then usually 0).

Never NaN: if any input used this tick is non-finite (or dt <= 0) the previous command is
held unchanged, no state is updated and the returned `PIDCommand.held` is True.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tacdexgrasp.control.exact_ops import all_finite as _all_finite
from tacdexgrasp.control.exact_ops import clip
from tacdexgrasp.control.exact_ops import norm as _norm
from tacdexgrasp.control.exact_ops import pinv as _pinv
from tacdexgrasp.control.exact_ops import row_norms as _row_norms
from tacdexgrasp.control.once import once
from tacdexgrasp.control.sym3 import pinv_psd3


@dataclass(frozen=True, eq=False)
class PIDCommand:
    """One tick's output.

    q_cmd: (n_joints,) [rad] joint position targets (always finite, within limits).
    tau: (n_joints,) [N*m] error torque J^T e used this tick (zeros when held).
    held: True if the input was rejected and the last safe command was repeated.
    reason: why it was held ("" otherwise).
    clipping: (q_raw, lo, hi, q_min, q_max), each (n_joints,) [rad]: the unclipped command,
        this tick's bounds and the joint limits (None when held: nothing clipped), from
        which `step_limited` and `at_limit` are computed when read (the tick itself needs
        neither).
    """

    q_cmd: np.ndarray
    tau: np.ndarray
    held: bool
    reason: str
    clipping: tuple | None = None

    @once
    def at_limit(self) -> np.ndarray:
        """(n_joints,) bool, joints clipped by a joint limit."""
        if self.clipping is None:
            return np.zeros(self.q_cmd.shape, dtype=bool)
        q_raw, lo, hi, q_min, q_max = self.clipping
        return ((q_raw > hi) & (hi >= q_max)) | ((q_raw < lo) & (lo <= q_min))

    @once
    def step_limited(self) -> np.ndarray:
        """(n_joints,) bool, joints clipped by the step limit (and not by a joint limit)."""
        if self.clipping is None:
            return np.zeros(self.q_cmd.shape, dtype=bool)
        q_raw, lo, hi, _, _ = self.clipping
        return ((q_raw > hi) | (q_raw < lo)) & ~self.at_limit


def _vector(value, n: int, name: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def _is_bool_vector(value) -> bool:
    """Whether `value` is already a 1-D bool ndarray (used as it is)."""
    return type(value) is np.ndarray and value.dtype == np.bool_ and value.ndim == 1


def _all_active(m: int) -> np.ndarray:
    """(m,) bool, all True, read-only (one array per m, shared by the ticks)."""
    mask = _ALL_ACTIVE.get(m)
    if mask is None:
        mask = _ALL_ACTIVE[m] = np.ones(m, dtype=bool)
        mask.flags.writeable = False
    return mask


_ALL_ACTIVE: dict[int, np.ndarray] = {}


NET_FORCE_RCOND = 0.3
"""Directions in which the contacts' projections sum to less than this fraction of the
largest are left out of the net force (a pinch has no normal component along its faces).
Along such a direction the normals are mostly across it, so the tangential forces (friction)
carry a net error there: a shift of load between two fingers on the same side whose normals
lie tens of degrees apart is a squeeze the fingers can set, not a creep. 0.1 took out the
shift between the index and the middle on a 26 mm ball (normals about 60 deg apart, 0.23 of
the squeeze axis): the index stayed at 0.13 N against its 0.41 N target and the ball turned
14 deg (small ball, seed 3). Only the improved method's squeeze tracking uses it."""


SQUEEZE_CLOSED = 0.5
"""Largest |net| / sum of the active contacts' measured normal forces (full forces without
normals) for which they count as squeezing each other (module doc)."""


def _closed_squeeze(normals: np.ndarray | None, measured: np.ndarray, act: np.ndarray) -> bool:
    """Whether the active contacts squeeze each other (module doc), in Python floats (a few
    rows: cheaper than numpy's calls; the sums run in another order than numpy's, so a
    decision can differ from `_closed_squeeze_reference` only where |net| is within about
    1e-16 of SQUEEZE_CLOSED * total, tests/test_force_pid.py)."""
    rows = [i for i, on in enumerate(act.tolist()) if on]
    if len(rows) < 2:
        return False  # one contact never squeezes itself
    forces = measured.tolist()
    if normals is None:
        parts = [forces[i] for i in rows]
    else:
        every = normals.tolist()
        units = []
        for i in rows:
            n0, n1, n2 = every[i]
            size = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
            units.append((n0 / size, n1 / size, n2 / size) if size > 0.0 else _NAN3)
        if not any(a0 * b0 + a1 * b1 + a2 * b2 < 0.0
                   for k, (a0, a1, a2) in enumerate(units) for b0, b1, b2 in units[k + 1:]):
            return False  # no pair of normals more than 90 deg apart
        parts = []
        for i, (n0, n1, n2) in zip(rows, units, strict=True):
            f0, f1, f2 = forces[i]
            fn = f0 * n0 + f1 * n1 + f2 * n2  # the measured normal force [N]
            parts.append((fn * n0, fn * n1, fn * n2))
    total = math.fsum(math.sqrt(x * x + y * y + z * z) for x, y, z in parts)
    net = math.sqrt(sum(x for x, _, _ in parts) ** 2 + sum(y for _, y, _ in parts) ** 2
                    + sum(z for _, _, z in parts) ** 2)
    return total > 0.0 and net <= SQUEEZE_CLOSED * total


_NAN3 = (math.nan, math.nan, math.nan)


def _closed_squeeze_reference(normals: np.ndarray | None, measured: np.ndarray,
                              act: np.ndarray) -> bool:
    """`_closed_squeeze` in numpy (the form it replaced; kept for the tests)."""
    every = bool(act.all())
    if not every and np.count_nonzero(act) < 2:
        return False
    f = measured if every else measured[act]
    if normals is None:
        parts = f
    else:
        na = normals if every else normals[act]
        n = na / _row_norms(na)
        if not (n @ n.T < 0.0).any():
            return False
        parts = np.add.reduce(f * n, axis=1, keepdims=True) * n  # np.sum's own reduction
    total = float(_row_norms(parts).sum())
    return total > 0.0 and _norm(parts.sum(axis=0)) <= SQUEEZE_CLOSED * total


def _internal_part(err: np.ndarray, unit: np.ndarray | None, act: np.ndarray) -> np.ndarray:
    """(m, 3) errors without their net force part (module doc); unit None = full errors."""
    if unit is None:
        proj = np.broadcast_to(np.eye(3), (err.shape[0], 3, 3))
    else:
        proj = unit[:, :, None] * unit[:, None, :]
    if not act.all():
        proj = proj * act[:, None, None]  # (times 1.0 where active: the same values)
    total = proj.sum(axis=0)
    inverse = pinv_psd3(total, NET_FORCE_RCOND)  # np.linalg.pinv within 1e-13 / lambda_1
    if inverse is None:  # two directions kept, or a singular value at the cutoff
        inverse = _pinv(total, NET_FORCE_RCOND)  # np.linalg.pinv, exactly
    net = inverse @ err.sum(axis=0)
    return np.einsum("mij,mj->mi", proj, err - net)


class ForcePID:
    """Contact-force PID producing joint position targets (see module doc).

    n_joints: number of hand joints. kp [rad/(N*m)], ki [rad/(N*m*s)], kd [rad*s/(N*m)]:
        scalar or (n_joints,) gains (>= 0); the controller's values are in
        `params.TrackerParams` (see stability in the module doc).
    q_min, q_max: (n_joints,) [rad] joint limits. max_step: [rad] per-tick command change.
    integral_limit: [N*m*s] clamp of each joint's int(tau dt).
    dt: [s] default tick period (tactile rate).
    normal_only: regulate only the normal component of each contact's error (paper).
    internal_only: also remove the net force part of the errors (see module doc).
    base: "measured" (q_cmd built on the measured q, paper) or "command" (on the last
        command; see module doc for the trade-off).
    finger_joints: joint indices driven by each contact/finger, in contact order; None means
        one group (integrators reset only when no contact is active).
    """

    def __init__(
        self,
        n_joints: int,
        q_min,
        q_max,
        *,
        kp,
        ki,
        kd,
        max_step: float,
        integral_limit: float,
        normal_only: bool,
        base: str,
        internal_only: bool = False,
        dt: float = 1.0 / 30.0,
        finger_joints: Sequence[Sequence[int]] | None = None,
    ) -> None:
        if int(n_joints) != n_joints or n_joints < 1:
            raise ValueError(f"n_joints must be a positive integer, got {n_joints!r}")
        n = self.n_joints = int(n_joints)
        self.q_min = _vector(q_min, n, "q_min")
        self.q_max = _vector(q_max, n, "q_max")
        if np.any(self.q_min > self.q_max):
            raise ValueError("q_min must be <= q_max for every joint")
        self.kp, self.ki, self.kd = (
            _vector(g, n, name) for g, name in ((kp, "kp"), (ki, "ki"), (kd, "kd"))
        )
        if np.any(self.kp < 0) or np.any(self.ki < 0) or np.any(self.kd < 0):
            raise ValueError("PID gains must be >= 0")
        for value, name in ((max_step, "max_step"), (integral_limit, "integral_limit"), (dt, "dt")):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        self.max_step = float(max_step)
        self.integral_limit = float(integral_limit)
        self.dt = float(dt)
        self.normal_only = bool(normal_only)
        self.internal_only = bool(internal_only)
        if base not in ("measured", "command"):
            raise ValueError(f"base must be 'measured' or 'command', got {base!r}")
        self.base = base
        if finger_joints is not None:
            groups = [np.asarray(g, dtype=int) for g in finger_joints]
            for g in groups:
                if g.size and (g.min() < 0 or g.max() >= n):
                    raise ValueError(f"finger_joints index out of range 0..{n - 1}: {g.tolist()}")
            self.finger_joints: list[np.ndarray] | None = groups
        else:
            self.finger_joints = None
        self._masks: dict[tuple, np.ndarray] = {}
        """`_joint_mask` per pattern of active contacts."""
        self.reset()

    @classmethod
    def from_params(cls, n_joints: int, q_min, q_max, params, finger_joints=None,
                    internal_only: bool = False) -> ForcePID:
        """A PID with the gains, limits and modes of a `params.TrackerParams`."""
        return cls(
            n_joints, q_min, q_max, kp=params.kp, ki=params.ki, kd=params.kd,
            max_step=params.max_step, integral_limit=params.integral_limit,
            normal_only=params.tracking == "normal", base=params.pid_base,
            internal_only=internal_only, finger_joints=finger_joints,
        )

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

    def adopt_state(self, old: ForcePID) -> None:
        """Take over `old`'s integrators, derivative memory and last command."""
        self.integral = old.integral.copy()
        self._tau_prev, self._dtau = old._tau_prev.copy(), old._dtau.copy()
        self._have_prev = old._have_prev.copy()
        self.q_cmd_prev = None if old.q_cmd_prev is None else old.q_cmd_prev.copy()

    def reset_joints(self, joints) -> None:
        """Clear the integrator and derivative memory of the given joints."""
        self.integral[joints] = 0.0
        self._dtau[joints] = 0.0
        self._have_prev[joints] = False

    def _joint_mask(self, active: np.ndarray) -> np.ndarray:
        """(n,) bool, read-only: joints driven by an active contact (kept per pattern of
        `active`: a tick's pattern is nearly always the last one's)."""
        key = tuple(active.tolist())
        mask = self._masks.get(key)
        if mask is None:
            if self.finger_joints is None:
                mask = np.full(self.n_joints, bool(active.any()))
            else:
                mask = np.zeros(self.n_joints, dtype=bool)
                for i, joints in enumerate(self.finger_joints[: active.size]):
                    if active[i]:
                        mask[joints] = True
            mask.flags.writeable = False
            self._masks[key] = mask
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
        return PIDCommand(self.q_cmd_prev.copy(), np.zeros(self.n_joints), True, reason)

    # ---- the tick -------------------------------------------------------------------------

    @staticmethod
    def _shaped(value, shape: tuple[int, ...], name: str) -> np.ndarray:
        """Float array of `shape` (-1 = any); ValueError naming the input otherwise."""
        try:
            arr = np.asarray(value, dtype=float)
            return arr.reshape(shape)
        except (TypeError, ValueError) as exc:
            got = np.shape(value) if not isinstance(value, (str, bytes)) else type(value)
            raise ValueError(f"{name} must have shape {shape}, got {got}") from exc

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
        contacts in touch (None = all); inactive contacts contribute no error (their values
        may be NaN), their fingers' integrators reset and their joints hold the last command.
        dt: [s] (None = self.dt).

        Wrong shapes or a missing `normals` raise ValueError (a caller bug); non-finite values
        in what this tick uses, or dt <= 0, hold the last command (`held`, `reason`).
        """
        n = self.n_joints
        q = self._shaped(q, (n,), "q")
        ft = self._shaped(f_target, (-1, 3), "f_target")
        m = ft.shape[0]
        fr = self._shaped(f_real, (m, 3), "f_real")
        J = self._shaped(jacobian, (3 * m, n), "jacobian")
        act = _all_active(m)
        if active is not None:
            act = active if _is_bool_vector(active) else np.asarray(active).astype(bool).reshape(-1)
            if act.shape != (m,):
                raise ValueError(f"active must have shape ({m},), got {act.shape}")
        nrm = None
        if self.normal_only:
            if normals is None:
                raise ValueError("normals (m, 3) are required with normal_only=True")
            nrm = self._shaped(normals, (m, 3), "normals")
        dt = self.dt if dt is None else float(dt)
        if not (math.isfinite(dt) and dt > 0.0):
            return self._hold(q, f"bad dt {dt!r}")
        every = bool(act.all())
        if every:  # the usual tick: every contact active, nothing to select
            used = [q, J, ft, fr] if nrm is None else [q, J, ft, fr, nrm]
        else:
            used = [q, J[np.repeat(act, 3)], ft[act], fr[act]]
            if nrm is not None:
                used.append(nrm[act])
        if not _all_finite(np.concatenate([x.ravel() for x in used])):  # one pass over all
            return self._hold(q, "non-finite input")

        if self.q_cmd_prev is None:
            self.q_cmd_prev = np.clip(q, self.q_min, self.q_max)
        err = ft - fr if every else np.where(act[:, None], ft - fr, 0.0)
        unit = None
        if nrm is not None:
            unit = nrm / np.maximum(_row_norms(nrm), 1e-12)
            err = np.add.reduce(err * unit, axis=1, keepdims=True) * unit  # np.sum's own
            if not every:
                err[~act] = 0.0
        if self.internal_only and _closed_squeeze(nrm, fr, act):
            err = _internal_part(err, unit, act)
        # J^T e over the active contacts' rows (J itself when all are: the same C-ordered
        # values, so the same product)
        Jm = np.ascontiguousarray(J) if every else np.where(np.repeat(act, 3)[:, None], J, 0.0)
        tau = Jm.T @ err.reshape(-1)

        joints_on = self._joint_mask(act)
        every_joint = bool(joints_on.all())  # the usual tick: no joint to reset or hold
        if not every_joint:
            self.reset_joints(~joints_on)

        # derivative (zero on the first tick after a reset)
        if self._have_prev.all():
            raw = (tau - self._tau_prev) / dt  # np.where's value on every joint
        else:
            raw = np.where(self._have_prev, (tau - self._tau_prev) / dt, 0.0)
        self._dtau = raw
        self._tau_prev = tau.copy()
        self._have_prev = joints_on.copy()

        integral = clip(self.integral + tau * dt, -self.integral_limit, self.integral_limit)
        if not every_joint:
            integral = np.where(joints_on, integral, 0.0)
        q_base = q if self.base == "measured" else self.q_cmd_prev
        q_raw = q_base + self.kp * tau + self.ki * integral + self.kd * self._dtau
        if not every_joint:
            q_raw = np.where(joints_on, q_raw, self.q_cmd_prev)

        lo = np.maximum(self.q_cmd_prev - self.max_step, self.q_min)
        hi = np.minimum(self.q_cmd_prev + self.max_step, self.q_max)
        q_cmd = clip(q_raw, lo, hi)
        clipped_up, clipped_down = q_raw > hi, q_raw < lo
        # anti-windup: keep the old integral where the command saturated in tau's direction
        freeze = (clipped_up & (tau > 0)) | (clipped_down & (tau < 0))
        kept = self.integral if every_joint else np.where(joints_on, self.integral, 0.0)
        self.integral = np.where(freeze, kept, integral)
        self.q_cmd_prev = q_cmd
        return PIDCommand(q_cmd.copy(), tau, False, "", (q_raw, lo, hi, self.q_min, self.q_max))
