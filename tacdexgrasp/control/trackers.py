"""Tracker blocks: joint targets that realise the target forces.

`PidTracker` is the paper's joint-space contact-force PID (closed loop on the measured
forces); `OpenLoopTracker` is the w/o PID ablation, which inverts the servos' nominal
stiffness instead of measuring. Both act in each finger's flexion plane unless
`pid_abduction` is set.
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.control.force_pid import ForcePID
from tacdexgrasp.control.method import Observation
from tacdexgrasp.control.params import ControllerParams, TrackerParams
from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS

FINGER_GROUPS = [list(FINGER_JOINTS[f]) for f in FINGERS]
FLEXION_MASK = np.ones(16)
FLEXION_MASK[[FINGER_JOINTS[f][0] for f in ("index", "middle", "ring")]] = 0.0
"""Joints the force PID moves when abduction is held: all but the fingers' side joints."""
_UP4 = np.tile([0.0, 0.0, 1.0], (4, 1))
"""(4, 3) the normals of fingers without a contact (unused: their errors are masked)."""
_ALL_ACTIVE = np.ones(4, dtype=bool)
_ALL_ACTIVE.flags.writeable = False


class PidTracker:
    """tau = J^T (f~ - f) on the measured forces, q_cmd from the force PID (see force_pid);
    `internal_only`: drive only the squeeze part of the errors (`force_pid` module doc)."""

    reads = ("tracker",)

    @classmethod
    def build(cls, p: ControllerParams, lower, upper) -> PidTracker:
        return cls(p.tracker, lower, upper)

    def __init__(self, params: TrackerParams, lower, upper, internal_only: bool = False) -> None:
        self.params = params
        self.pid = ForcePID.from_params(
            16, lower, upper, params, finger_joints=FINGER_GROUPS, internal_only=internal_only
        )

    def reset(self) -> None:
        self.pid.reset()

    def adopt_state(self, old: PidTracker) -> None:
        """Keep the integrators and derivative memory of `old`."""
        self.pid.adopt_state(old.pid)

    def track(self, obs: Observation, targets, q_last: np.ndarray, dt: float) -> np.ndarray:
        cs = obs.contacts
        if cs.fingers == FINGERS and all(f in targets for f in FINGERS):
            # every finger in contact with a target: the contact set's stacked arrays, in
            # FINGERS order, are the PID's inputs as they are (the same values as below)
            J = cs.jacobians if self.params.pid_abduction else cs.jacobians * FLEXION_MASK
            J = J.reshape(12, 16)
            ft = np.array([targets[f] for f in FINGERS], dtype=float).reshape(4, 3)
            fr, nrm, active = cs.forces_world, cs.normals, _ALL_ACTIVE
        else:
            J, ft, fr, nrm, active = self._some_fingers(cs, targets)
        self.pid.q_cmd_prev = q_last.copy()
        return self.pid.step(obs.joints.q, J, ft, fr, nrm, active, dt=dt).q_cmd

    def _some_fingers(self, cs, targets):
        """(J (12, 16), targets, measured forces, normals (4, 3), active (4,)) in FINGERS
        order, zeros (and up normals) for the fingers without a contact or a target."""
        by_finger = {c.finger: (c, cs.jacobians[i]) for i, c in enumerate(cs.contacts)}
        J = np.zeros((12, 16))
        ft, fr, nrm = np.zeros((4, 3)), np.zeros((4, 3)), _UP4.copy()
        active = np.zeros(4, dtype=bool)
        for k, f in enumerate(FINGERS):
            if f in by_finger and f in targets:
                c, Jf = by_finger[f]
                J[3 * k : 3 * k + 3] = Jf if self.params.pid_abduction else Jf * FLEXION_MASK
                ft[k], fr[k], nrm[k] = targets[f], c.force_world, c.normal
                active[k] = True
        return J, ft, fr, nrm, active


class SqueezePidTracker(PidTracker):
    """The improved method's force PID: the squeeze part of the errors only while
    `robust.track_squeeze_only` is on."""

    reads = ("tracker", "robust")

    @classmethod
    def build(cls, p: ControllerParams, lower, upper) -> SqueezePidTracker:
        return cls(p.tracker, lower, upper, internal_only=p.robust.track_squeeze_only)


class OpenLoopTracker:
    """w/o PID: q = q_touch + K^-1 J^T f~, with K the nominal servo stiffness and q_touch the
    joint targets at the first transport tick; step- and joint-limited like the PID."""

    reads = ("tracker",)

    @classmethod
    def build(cls, p: ControllerParams, lower, upper) -> OpenLoopTracker:
        return cls(p.tracker, lower, upper)

    def __init__(self, params: TrackerParams, lower, upper) -> None:
        self.params = params
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.reset()

    def reset(self) -> None:
        self.q_touch: np.ndarray | None = None

    def adopt_state(self, old: OpenLoopTracker) -> None:
        self.q_touch = None if old.q_touch is None else old.q_touch.copy()

    def track(self, obs: Observation, targets, q_last: np.ndarray, dt: float) -> np.ndarray:
        if self.q_touch is None:
            self.q_touch = q_last.copy()
        q = q_last.copy()
        for i, c in enumerate(obs.contacts.contacts):
            if c.finger in targets:
                idx = list(FINGER_JOINTS[c.finger])
                tau = obs.contacts.jacobians[i].T @ targets[c.finger]
                q[idx] = self.q_touch[idx] + tau[idx] / self.params.servo_stiffness
        step = np.clip(q - q_last, -self.params.max_step, self.params.max_step)
        return np.clip(q_last + step, self.lower, self.upper)
