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
        self._fingers: tuple[str, ...] = ()
        """The fingers of the last frame's pads, in the order of the arrays below."""
        self._shear: np.ndarray | None = None
        """(k, taxels, 2) each pad's shear field per unit press (a list of (rows, cols, 2)
        arrays where the grids differ; None: no pad)."""
        self._cops: tuple[np.ndarray, list[bool]] = (np.zeros((0, 2)), [])
        """Each pad's centre of pressure (k, 2) [m] and whether it has one."""
        self._points: np.ndarray | None = None
        """(k, 3) [m] each contact point in the hand (palm) frame."""
        self._q: np.ndarray | None = None

    def adopt_state(self, old: SlipDetector) -> None:
        self._fingers, self._shear, self._q = old._fingers, old._shear, old._q
        self._cops, self._points = old._cops, old._points

    def observe(self, obs: Observation) -> SlipReading:
        """This frame's slip (and remember the frame for the next).

        The pads are computed together (the stacked taxel fields of `ContactSet.pad_fields`,
        stacked products and row norms): per pad the same operations as one at a time."""
        R, p = obs.wrist.rotation, obs.wrist.position
        q = np.asarray(obs.joints.q, float)
        dq = np.zeros_like(q) if self._q is None or self._q.shape != q.shape else q - self._q
        cset = obs.contacts
        rows = [(k, r) for k, c in enumerate(cset.contacts)
                if (r := obs.frame.pads.get(c.finger)) is not None]
        fingers = tuple(r.finger for _, r in rows)
        if not rows:
            lost = ()
            shear = points = None
        else:
            k_in = [k for k, _ in rows]
            fields, at = cset.pad_fields([r for _, r in rows])
            fn = np.maximum(-_rows(fields.sums, at)[:, 2], MIN_NORMAL)  # each field's press [N]
            shear = _shear_fields(fields, at, [r for _, r in rows], fn)
            cops = (_rows(fields.cops, at), [bool(fields.has_cop[i]) for i in at])
            points = _rotate_back(R, _rows(cset.positions, k_in) - p)
            carried = _rotate_back(R, _rows(cset.jacobians, k_in) @ dq)
            signals, incipient, gross = self._compare(fingers, shear, cops, points, carried)
            lost = tuple(f for f in self._fingers if f not in fingers and _reads(obs, f))
        if rows:
            self._fingers, self._shear, self._cops, self._points = fingers, shear, cops, points
        else:
            self._fingers, self._shear, self._points = (), None, None
            self._cops = (np.zeros((0, 2)), [])
        self._q = q
        if not rows:
            return SlipReading((), (), lost, {})
        return SlipReading(tuple(incipient), tuple(gross), lost, signals)

    def _compare(self, fingers, shear, cops, points, carried):
        """(signals, incipient, gross) of this frame's pads against the last frame's: shear
        fields (k, taxels, 2), centres of pressure ((k, 2) [m], whether each pad has one),
        hand-frame points (k, 3) [m] and the finger motion's part of their steps, carried
        (k, 3) [m]."""
        prev = {f: i for i, f in enumerate(self._fingers)}
        common = [(i, prev[f]) for i, f in enumerate(fingers) if f in prev
                  and self._shear[prev[f]].shape == shear[i].shape]
        signals, incipient, gross = {}, [], []
        if not common:
            return signals, incipient, gross
        now, was = [i for i, _ in common], [j for _, j in common]
        same = now == was == list(range(len(fingers))) and len(self._fingers) == len(fingers)
        d_point = points - self._points if same else points[now] - self._points[was]
        moved = _row_norms(d_point - _rows(carried, now)).tolist()
        (cop_now, has_now), (cop_was, has_was) = cops, self._cops
        d_cop = cop_now - cop_was if same else cop_now[now] - cop_was[was]
        cop_steps = _row_norms(d_cop).tolist()  # [m], where both frames have a cop
        if not (isinstance(shear, np.ndarray) and isinstance(self._shear, np.ndarray)):
            change = [float(np.abs(shear[i] - self._shear[j]).sum()) for i, j in common]
        else:  # the sum over each pad's field, as one at a time
            d_shear = shear - self._shear if same else shear[now] - self._shear[was]
            change = np.abs(d_shear).reshape(len(now), -1).sum(axis=1).tolist()
        for n, (i, j) in enumerate(common):
            f = fingers[i]
            cop_step = cop_steps[n] if has_now[i] and has_was[j] else 0.0
            signals[f] = (change[n], cop_step, moved[n])
            if not math.isfinite(change[n] + cop_step + moved[n]):
                continue
            if change[n] >= self.shear_jump:
                incipient.append(f)
            if cop_step >= self.cop_step or moved[n] >= self.motion_step:
                gross.append(f)
        return signals, incipient, gross


def _shear_fields(fields, at: list[int], readings, fn: np.ndarray):
    """(k, taxels, 2) each pad's taxel shear (sensor x, y) [N] over its press fn (k,) [N]
    (`PadFields.shear`); a list of (rows, cols, 2) arrays where the pads' grids differ."""
    if fields.taxels is not None:
        return fields.shear(at, fn)
    return [np.asarray(r.taxel_forces[..., :2], float) / f
            for r, f in zip(readings, fn.tolist(), strict=True)]


def _rows(a: np.ndarray, rows: list[int]) -> np.ndarray:
    """a[rows]; `a` itself (no copy) when `rows` are all of its rows in order."""
    return a if rows == list(range(len(a))) else a[rows]


def _rotate_back(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(k, 3) R^T v of each row of `v` (k, 3): world to hand frame, per row the matmul
    R.T @ v_k (the same BLAS call)."""
    return (R.T @ v[:, :, None])[:, :, 0]


def _row_norms(x: np.ndarray) -> np.ndarray:
    """(k,) each row's Euclidean norm, sqrt(x . x) (as np.linalg.norm of the row)."""
    return np.sqrt(np.add.reduce(x * x, axis=1))


def _reads(obs: Observation, finger: str) -> bool:
    """Whether the finger's pad is in this frame with finite forces (a dropped or NaN pad tells
    nothing about the object)."""
    reading = obs.frame.pads.get(finger)
    return reading is not None and bool(np.isfinite(reading.taxel_sum).all())
