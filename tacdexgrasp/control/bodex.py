"""BODex baseline's closing block: the squeeze pose q_pregrasp + eta dq_grasp as a position
target.

No tactile feedback: the servos' current limit alone bounds the squeeze. The pose is reached
over the same n1 steps as the other methods' closing, then held through the transport
(eta = squeeze_eta, the paper's 3).
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.hand.leap_hand import finger_mask


class SqueezeClosing:
    """Interpolate from the pregrasp to the squeeze pose in n1 steps, then hold it."""

    reads = ("closing",)

    @classmethod
    def build(cls, p: ControllerParams, lower, upper, q_pregrasp, dq_grasp, fingers):
        return cls(q_pregrasp, dq_grasp, fingers, p.closing.n1, p.closing.squeeze_eta,
                   lower, upper)

    def __init__(self, q_pregrasp, dq_grasp, fingers, n1: int, eta: float, lower, upper):
        self.q_pregrasp = np.asarray(q_pregrasp, float).copy()
        used = finger_mask(fingers)
        self.q_squeeze = np.clip(
            self.q_pregrasp + eta * np.where(used, np.asarray(dq_grasp, float), 0.0), lower, upper
        )
        self.n1 = int(n1)
        self.steps = 0

    @property
    def done(self) -> bool:
        return self.steps >= self.n1

    def step(self, in_contact: set[str]) -> np.ndarray:
        """The next interpolated pose [rad] (contacts are not used)."""
        self.steps += 1
        s = min(self.steps / self.n1, 1.0)
        return self.q_pregrasp + s * (self.q_squeeze - self.q_pregrasp)

    def target(self) -> np.ndarray:
        """The squeeze pose once closing is done, else the pose reached [rad]."""
        if self.done:
            return self.q_squeeze.copy()
        return self.q_pregrasp + min(self.steps / self.n1, 1.0) * (self.q_squeeze - self.q_pregrasp)

    def keep_closing(self, q_cmd: np.ndarray, tracked: set[str]) -> np.ndarray:
        """The squeeze is held as it is."""
        return q_cmd
