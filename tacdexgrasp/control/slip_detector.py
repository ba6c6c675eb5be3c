"""Per-pad slip within one tactile frame, from the taxel field (the improved method's reflex).

Each frame, for every pad in contact in this frame and the one before:

- shear field change: sum over taxels of |s_k / f_n - s_k,prev / f_n,prev|, s_k each
  taxel's shear (sensor x, y) [N] and f_n the taxels' summed normal force [N]: the shear field per
  unit of pressing force, so that a squeeze that scales the whole patch changes nothing. A
  contact that starts to slip, or a load that arrives at it, reshapes it. At `shear_jump` or
  more the pad shows *incipient* slip.
- centre-of-pressure motion on the pad [m], and the contact point's motion in the hand
  (palm) frame [m] beyond what the finger's own motion carries it (J dq, from the measured
  joints): the object moving over the pad. At `cop_step` / `motion_step` or more the pad
  shows *gross* slip.
- a pad that was in contact and is no longer, while another still is: the object leaves it
  (gross slip of the grasp as a whole). Only a pad that reads this frame, and reads finite
  forces, can be lost: a pad missing from the frame (a dropout) or reading NaN is a sensor
  fault (`sensor_health`), not the object leaving it.

Nothing here sees the simulation's truth: only the frame's taxels, the contacts built from it
and the measured wrist pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tacdexgrasp.control.exact_ops import norm as _norm
from tacdexgrasp.control.method import Observation

MIN_NORMAL = 0.05
"""[N] a pad pressed less than this gives no shear ratio (it divides by the normal force)."""


@dataclass(frozen=True)
class SlipReading:
    """One frame's verdict: incipient and gross slip per finger, fingers lost, and the signals
    (finger -> shear change [-], COP step [m], hand-frame step [m]) for traces."""

    incipient: tuple[str, ...] = ()
    gross: tuple[str, ...] = ()
    lost: tuple[str, ...] = ()
    signals: dict | None = None

    @property
    def fingers(self) -> tuple[str, ...]:
        """Every finger that shows slip of either kind (lost ones too)."""
        seen = dict.fromkeys((*self.incipient, *self.gross, *self.lost))
        return tuple(seen)

    @property
    def any_gross(self) -> bool:
        return bool(self.gross or self.lost)


class SlipDetector:
    """Slip per pad from consecutive tactile frames (module doc).

    shear_jump [-], cop_step [m], motion_step [m]: the thresholds of the module doc.
    """

    def __init__(self, shear_jump: float, cop_step: float, motion_step: float) -> None:
        self.shear_jump, self.cop_step, self.motion_step = shear_jump, cop_step, motion_step
        self.reset()

    def reset(self) -> None:
        self._shear: dict[str, np.ndarray] = {}
        self._cop: dict[str, np.ndarray] = {}
        self._point: dict[str, np.ndarray] = {}
        self._q: np.ndarray | None = None

    def adopt_state(self, old: SlipDetector) -> None:
        self._shear, self._cop, self._point = dict(old._shear), dict(old._cop), dict(old._point)
        self._q = old._q

    def observe(self, obs: Observation) -> SlipReading:
        """This frame's slip (and remember the frame for the next)."""
        R, p = obs.wrist.rotation, obs.wrist.position
        q = np.asarray(obs.joints.q, float)
        dq = np.zeros_like(q) if self._q is None or self._q.shape != q.shape else q - self._q
        shear, cops, points, signals = {}, {}, {}, {}
        incipient, gross = [], []
        for k, c in enumerate(obs.contacts.contacts):
            reading = obs.frame.pads.get(c.finger)
            if reading is None:
                continue
            f = c.finger
            total, cops[f] = obs.contacts.pad_sums(f, reading)  # computed once per tick
            fn = max(-float(total[2]), MIN_NORMAL)  # the field's own press
            shear[f] = np.asarray(reading.taxel_forces[..., :2], float) / fn
            points[f] = R.T @ (np.asarray(c.position, float) - p)
            if f not in self._shear or shear[f].shape != self._shear[f].shape:
                continue
            change = float(np.abs(shear[f] - self._shear[f]).sum())
            cop_step = 0.0
            if cops[f] is not None and self._cop.get(f) is not None:
                cop_step = _norm(cops[f] - self._cop[f])
            carried = R.T @ (obs.contacts.jacobians[k] @ dq)
            moved = _norm(points[f] - self._point[f] - carried)
            signals[f] = (change, cop_step, moved)
            if not math.isfinite(change + cop_step + moved):
                continue
            if change >= self.shear_jump:
                incipient.append(f)
            if cop_step >= self.cop_step or moved >= self.motion_step:
                gross.append(f)
        lost = tuple(f for f in self._shear if f not in shear and _reads(obs, f)) if shear else ()
        self._shear, self._cop, self._point, self._q = shear, cops, points, q
        return SlipReading(tuple(incipient), tuple(gross), lost, signals)


def _reads(obs: Observation, finger: str) -> bool:
    """Whether the finger's pad is in this frame with finite forces (a dropped or NaN pad tells
    nothing about the object)."""
    reading = obs.frame.pads.get(finger)
    return reading is not None and bool(np.isfinite(reading.taxel_sum).all())
