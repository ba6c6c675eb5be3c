"""COP baseline's allocator (after Takahashi et al., ICRA 2008): squeeze on slip, relax when
stable.

Slip is detected from the motion of each pad's centre of pressure (COP) between tactile
frames. The thresholds and steps were not published in a form we could check; ours
(`SlipGripParams`) were chosen once and are used for every object:

- slip: some finger's COP moves more than `slip_step` [m] in one frame, its normal force
  falls below half of the previous frame's (the contact is being lost), or a contact vanishes;
- on slip, the grip force per finger rises by `squeeze` [N]; after `stable_time` [s] without
  slip it relaxes by `relax` [N] per frame, never below `grip_min` [N];
- distribution: each finger opposing the thumb gets the grip force along its normal, the
  thumb the sum of theirs (so normal forces balance), all within gamma_up.
The tracker is the same joint-space force PID as TacDexGrasp's.
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.control.blocks import Allocation, Estimate
from tacdexgrasp.control.method import Observation
from tacdexgrasp.control.params import ControllerParams, SlipGripParams


class SlipGrip:
    """Allocator block of the COP baseline (see module doc)."""

    reads = ("slip_grip", "allocator", "contact_threshold")

    @classmethod
    def build(cls, p: ControllerParams, lower, upper) -> SlipGrip:
        return cls(p.slip_grip, p.allocator.gamma_up, p.contact_threshold)

    def __init__(self, params: SlipGripParams, gamma_up: float, contact_threshold: float):
        self.params = params
        self.gamma_up = float(gamma_up)
        self.contact_threshold = float(contact_threshold)
        self.reset()

    def reset(self) -> None:
        self.grip = self.params.grip_min
        self._cop_prev: dict[str, np.ndarray] = {}
        self._fn_prev: dict[str, float] = {}
        self._since_slip = 0.0
        self.slips = 0

    def adopt_state(self, old: SlipGrip) -> None:
        self.grip, self.slips, self._since_slip = old.grip, old.slips, old._since_slip
        self._cop_prev, self._fn_prev = dict(old._cop_prev), dict(old._fn_prev)

    def detect_slip(self, obs: Observation) -> bool:
        """Whether this frame shows slip (and remember it for the next)."""
        slip = False
        cops, fns = {}, {}
        for finger, reading in obs.frame.pads.items():
            cop = reading.center_of_pressure(threshold=self.contact_threshold)
            if cop is None:
                continue
            cops[finger], fns[finger] = cop, reading.normal_force
            if finger in self._cop_prev:
                moved = np.linalg.norm(cop - self._cop_prev[finger])
                lost = reading.normal_force < 0.5 * self._fn_prev[finger]
                slip |= bool(moved > self.params.slip_step or lost)
        if any(finger not in cops for finger in self._cop_prev):
            slip = True  # a contact vanished
        self._cop_prev, self._fn_prev = cops, fns
        return slip

    def observe(self, obs: Observation, dt: float) -> None:
        """Squeeze on slip, relax after a stable spell (every tick, contacts or not)."""
        p = self.params
        if self.detect_slip(obs):
            self.slips += 1
            self.grip = min(self.grip + p.squeeze, self.gamma_up)
            self._since_slip = 0.0
        else:
            self._since_slip += dt
            if self._since_slip >= p.stable_time:
                self.grip = max(self.grip - p.relax, p.grip_min)

    def allocate(self, obs: Observation, estimate: Estimate, dt: float) -> Allocation:
        contacts = obs.contacts.contacts
        others = [c for c in contacts if c.finger != "thumb"]
        grip = min(self.grip, self.gamma_up / max(len(others), 1))
        targets = {c.finger: grip * c.normal for c in others}
        for c in contacts:
            if c.finger == "thumb":
                targets["thumb"] = min(grip * max(len(others), 1), self.gamma_up) * c.normal
        return Allocation(targets, "heuristic", 0.0)
