"""The slip detector computed over the pads together gives the per-pad values' bits.

`SlipDetector.observe` stacks the pads' shear fields, hand-frame points and steps (issue 27
item 3); the reference here is the per-pad detector it replaced, one pad at a time.
"""

from __future__ import annotations

import math

import numpy as np

from tacdexgrasp.control.exact_ops import norm
from tacdexgrasp.control.method import Observation
from tacdexgrasp.control.slip_detector import MIN_NORMAL, SlipDetector
from tacdexgrasp.control.tactile_contacts import contacts_from_frame
from tacdexgrasp.core.types import JointState, WristState
from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.perf.tick_bench import grasp_q
from tools.tick_fingerprint import varied_frames


class _PerPad:
    """The detector one pad at a time (the form before the pads were stacked)."""

    def __init__(self, shear_jump, cop_step, motion_step):
        self.thresholds = shear_jump, cop_step, motion_step
        self._shear, self._cop, self._point, self._q = {}, {}, {}, None

    def observe(self, obs):
        shear_jump, cop_limit, motion_step = self.thresholds
        R, p = obs.wrist.rotation, obs.wrist.position
        q = np.asarray(obs.joints.q, float)
        dq = np.zeros_like(q) if self._q is None else q - self._q
        shear, cops, points, signals, incipient, gross = {}, {}, {}, {}, [], []
        for k, c in enumerate(obs.contacts.contacts):
            reading = obs.frame.pads.get(c.finger)
            if reading is None:
                continue
            f = c.finger
            total, cops[f] = reading.taxel_sum, reading.center_of_pressure()
            fn = max(-float(total[2]), MIN_NORMAL)
            shear[f] = np.asarray(reading.taxel_forces[..., :2], float) / fn
            points[f] = R.T @ (np.asarray(c.position, float) - p)
            if f not in self._shear:
                continue
            change = float(np.abs(shear[f] - self._shear[f]).sum())
            cop_step = 0.0
            if cops[f] is not None and self._cop.get(f) is not None:
                cop_step = norm(cops[f] - self._cop[f])
            carried = R.T @ (obs.contacts.jacobians[k] @ dq)
            moved = norm(points[f] - self._point[f] - carried)
            signals[f] = (change, cop_step, moved)
            if not math.isfinite(change + cop_step + moved):
                continue
            if change >= shear_jump:
                incipient.append(f)
            if cop_step >= cop_limit or moved >= motion_step:
                gross.append(f)
        lost = ()
        if shear:
            lost = tuple(f for f in self._shear if f not in shear and f in obs.frame.pads
                         and np.isfinite(obs.frame.pads[f].taxel_sum).all())
        self._shear, self._cop, self._point, self._q = shear, cops, points, q
        return tuple(incipient), tuple(gross), lost, signals


def test_stacked_slip_detector_gives_the_per_pad_bits():
    kin = HandKinematics()
    rng = np.random.default_rng(4)
    q0 = grasp_q()
    thresholds = (0.3, 0.0005, 0.001)
    stacked, reference = SlipDetector(*thresholds), _PerPad(*thresholds)
    frames = varied_frames(260)
    seen_signals = seen_slip = 0
    for k, frame in enumerate(frames):
        if k % 37 == 5:  # a dropout: the pad leaves the frame
            frame.pads.pop("index")
        q = q0 + 0.02 * np.sin(0.05 * k + np.arange(16)) + rng.normal(0.0, 1e-4, 16)
        kin.update(q)
        angle = 0.3 * math.sin(0.02 * k)
        R = np.array([[math.cos(angle), 0.0, math.sin(angle)], [0.0, 1.0, 0.0],
                      [-math.sin(angle), 0.0, math.cos(angle)]])
        wrist = WristState(k / 30.0, np.array([0.01 * k, 0.0, 0.2]), R)
        cset = contacts_from_frame(frame, kin, wrist)
        obs = Observation(frame, JointState(k / 30.0, q, np.zeros(16), np.zeros(16)), wrist,
                          cset)
        got = stacked.observe(obs)
        incipient, gross, lost, signals = reference.observe(obs)
        assert (got.incipient, got.gross, got.lost) == (incipient, gross, lost)
        assert got.signals.keys() == signals.keys()
        for f, values in signals.items():
            assert np.array_equal(np.array(got.signals[f]), np.array(values), equal_nan=True)
        seen_signals += len(signals)
        seen_slip += bool(incipient or gross or lost)
    assert seen_signals > 500 and seen_slip > 5  # the stream compared something
