"""The grasping stage of Algorithm 1: close the fingers not yet in contact.

A closing block starts at the pregrasp, gives one joint target per tick until `done`, then
`target()` is where the transport stage starts and `keep_closing` moves, during transport,
the grasp's fingers that have no force target yet.
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.control.exact_ops import clip
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS


class ContactClosing:
    """Moves each finger from the pregrasp along dq_grasp until its pad senses contact.

    A finger not in contact advances dq_grasp / n1 per step; one in contact stays. The
    stage ends when every used finger is in contact, or after n1 (1 + overshoot) steps, a
    finger being allowed to close up to (1 + overshoot) dq_grasp to find the surface.
    """

    reads = ("closing",)

    @classmethod
    def build(cls, p: ControllerParams, lower, upper, q_pregrasp, dq_grasp, fingers):
        return cls(q_pregrasp, dq_grasp, fingers, p.closing.n1, p.closing.closing_overshoot,
                   lower, upper)

    def __init__(self, q_pregrasp, dq_grasp, fingers, n1: int, overshoot: float, lower, upper):
        self.q_pregrasp = np.asarray(q_pregrasp, float).copy()
        self.dq_grasp = np.asarray(dq_grasp, float).copy()
        self.fingers = tuple(fingers)
        self.n1 = int(n1)
        self.max_progress = 1.0 + float(overshoot)
        self.lower, self.upper = lower, upper
        self.progress = {f: 0.0 for f in self.fingers}
        self.steps = 0
        self.touched: set[str] = set()
        self.done = False

    def start_at(self, progress: float) -> None:
        """Begin `progress` (0 to 1) of the way along dq_grasp: the hand is already there (a
        regrasp closes the fingers part of the way while the wrist moves to the grasp). The
        steps to there count as taken, so the closing's reach and step budget, and each
        step's size, are those of a closing from the pregrasp."""
        if not 0.0 <= progress < 1.0:
            raise ValueError(f"start_at: progress must be in [0, 1), got {progress}")
        if self.steps:
            raise RuntimeError("start_at: only before the closing's first step")
        self.progress = {f: float(progress) for f in self.fingers}
        self.steps = int(np.floor(progress * self.n1))

    def step(self, in_contact: set[str]) -> np.ndarray:
        """Advance the fingers not in `in_contact` (finger names); return joint targets [rad]."""
        self.steps += 1
        self.touched |= in_contact & set(self.fingers)
        for f in self.fingers:
            if f not in in_contact:
                self.progress[f] = min(self.progress[f] + 1.0 / self.n1, self.max_progress)
        all_in = all(f in in_contact for f in self.fingers)
        self.done = all_in or self.steps >= int(np.ceil(self.n1 * self.max_progress))
        return self.target()

    def target(self) -> np.ndarray:
        """The joint targets [rad] at the present progress."""
        q = self.q_pregrasp.copy()
        for f, s in self.progress.items():
            idx = list(FINGER_JOINTS[f])
            q[idx] += s * self.dq_grasp[idx]
        return clip(q, self.lower, self.upper)

    def keep_closing(self, q_cmd: np.ndarray, tracked: set[str]) -> np.ndarray:
        """Fingers of the grasp without a target keep closing slowly to find the object, up to
        where the closing budget ends (whichever direction each joint moves)."""
        q = q_cmd.copy()
        for f in self.fingers:
            if f in tracked:
                continue
            idx = list(FINGER_JOINTS[f])
            limit = self.q_pregrasp[idx] + self.max_progress * self.dq_grasp[idx]
            step = self.dq_grasp[idx] / self.n1
            moved = q[idx] + step
            q[idx] = np.where(
                step >= 0,
                np.minimum(moved, np.maximum(limit, q[idx])),
                np.maximum(moved, np.minimum(limit, q[idx])),
            )
        return clip(q, self.lower, self.upper)  # np.clip, exactly
