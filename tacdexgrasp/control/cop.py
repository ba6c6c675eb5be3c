"""COP baseline (after Takahashi et al., ICRA 2008): squeeze on slip, relax when stable.

Slip is detected from the motion of each pad's centre of pressure (COP) between tactile
frames. The thresholds and steps were not published in a form we could check; ours, chosen
once and used for every object:

- slip: some finger's COP moves more than `slip_step` [m] in one frame, or its normal force
  falls below half of the previous frame's (the contact is being lost);
- on slip, the grip force per finger rises by `squeeze` [N]; after `stable_time` [s] without
  slip it relaxes by `relax` [N] per frame, never below `grip_min` [N];
- distribution: each finger opposing the thumb gets the grip force along its normal, the
  thumb the sum of theirs (so normal forces balance), all within gamma_up;
- tracking: the same joint-space force PID as TacDexGrasp (normal components).
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.control.method import Observation, TickReport
from tacdexgrasp.control.tacdexgrasp_method import TacDexGrasp


class COP(TacDexGrasp):
    name = "cop"
    slip_step = 0.0003
    squeeze = 0.25
    relax = 0.02
    stable_time = 0.5
    grip_min = 0.3

    def reset_transport(self) -> None:
        super().reset_transport()
        self.grip = self.grip_min
        self._cop_prev: dict[str, np.ndarray] = {}
        self._fn_prev: dict[str, float] = {}
        self._since_slip = 0.0
        self.slips = 0

    def _detect_slip(self, obs: Observation) -> bool:
        slip = False
        cops, fns = {}, {}
        for finger, reading in obs.frame.pads.items():
            cop = reading.center_of_pressure(threshold=self.params.contact_threshold)
            if cop is None:
                continue
            cops[finger], fns[finger] = cop, reading.normal_force
            if finger in self._cop_prev:
                moved = np.linalg.norm(cop - self._cop_prev[finger])
                lost = reading.normal_force < 0.5 * self._fn_prev[finger]
                slip |= bool(moved > self.slip_step or lost)
        for finger in self._cop_prev:
            if finger not in cops:
                slip = True  # a contact vanished
        self._cop_prev, self._fn_prev = cops, fns
        return slip

    def compute_targets(self, obs: Observation):
        contacts = obs.contacts.contacts
        others = [c for c in contacts if c.finger != "thumb"]
        cap = self.params.gamma_up
        grip = min(self.grip, cap / max(len(others), 1))
        targets = {c.finger: grip * c.normal for c in others}
        for c in contacts:
            if c.finger == "thumb":
                targets["thumb"] = min(grip * max(len(others), 1), cap) * c.normal
        return targets, "heuristic", 0.0

    def transport_step(self, obs: Observation) -> TickReport:
        dt = (
            1.0 / 30.0
            if self._last_stamp is None
            else max(obs.frame.stamp - self._last_stamp, 1e-3)
        )
        if self._detect_slip(obs):
            self.slips += 1
            self.grip = min(self.grip + self.squeeze, self.params.gamma_up)
            self._since_slip = 0.0
        else:
            self._since_slip += dt
            if self._since_slip >= self.stable_time:
                self.grip = max(self.grip - self.relax, self.grip_min)
        report = super().transport_step(obs)
        nan = float("nan")
        return TickReport(
            report.q_target, report.target_forces, nan, nan, np.full(3, nan),
            report.solver_status, 0.0, report.held, report.note,
        )  # fmt: skip
