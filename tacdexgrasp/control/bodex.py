"""BODex baseline: execute the squeeze pose q_pregrasp + eta dq_grasp as a position target.

No tactile feedback: the servos' current limit alone bounds the squeeze. The pose is
reached over the same n1 steps as the other methods' closing, then held (eta = 3, as the
paper sets it).
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.control.method import GraspMethod, Observation, TickReport
from tacdexgrasp.leap_hand import finger_mask


class BODex(GraspMethod):
    name = "bodex"
    eta = 3.0

    def begin(self, q_pregrasp, dq_grasp, fingers) -> None:
        super().begin(q_pregrasp, dq_grasp, fingers)
        used = finger_mask(fingers)
        self.q_pregrasp = np.asarray(q_pregrasp, float)
        self.q_squeeze = np.clip(
            self.q_pregrasp + self.eta * np.where(used, dq_grasp, 0.0), self.lower, self.upper
        )
        self.steps = 0

    def closing_step(self, obs: Observation) -> TickReport:
        self.steps += 1
        s = min(self.steps / self.params.n1, 1.0)
        return TickReport(self.q_pregrasp + s * (self.q_squeeze - self.q_pregrasp))

    @property
    def closing_done(self) -> bool:
        return self.steps >= self.params.n1

    def transport_step(self, obs: Observation) -> TickReport:
        return TickReport(self.q_squeeze.copy())
