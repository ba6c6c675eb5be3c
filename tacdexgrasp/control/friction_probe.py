"""Friction learned from below: lower the squeeze in small steps until a contact cannot follow.

The allocation keeps every contact inside the cone it plans with, so the measured ratios
|f_t| / f_n never exceed the estimate mu~ by much and a higher friction is never seen (a grippy
soft toy, true mu 1.04-1.2, stayed at the 0.4 floor). The probe, once the weight has settled on
the fingers and nothing disturbs the grip for `wait` frames:

1. plans with mu_plan = mu~, then raises mu_plan by the factor (1 + step) every `step_frames`
   frames: the allocation asks for less normal force, and the loaded contacts' measured
   ratios rise with it while they stick;
2. keeps the largest ratio any loaded contact (f_n > threshold [N]) showed while the grip was
   quiet, the largest ratio the contacts are known to hold ("from below");
3. stops when the grip is disturbed (incipient or gross slip at a pad, a load, a lost
   contact), when the ratios stop following the plan (the largest measured ratio rises by
   less than STALL of the plan's rise: the contact is at its friction), when mu_plan reaches
   `max_mu`, when a loaded contact's normal force falls below `min_normal` [N], or after
   MAX_FRAMES; the ratios of the last LAG frames before a disturbance are not kept (the slip
   may have begun in them).

It waits for the hand to stand still (the lift's gate, which waits for it, or a hold), so
that it does not weaken the grip while the centre-of-mass probe watches the moving lift. Then
the learned value is handed to the estimator (which takes mu_safety of it) and mu_plan
is NaN again: the allocation plans with mu~ and the squeeze comes back with that margin. One
probe per grasp. The probe sees only measured forces, never the simulation's friction.
"""

from __future__ import annotations

from collections import deque

import numpy as np

STALL = 0.0
"""The probe stops when the largest measured ratio has risen, since the probe began, by less
than this share of the rise of the plan LAG frames before (the squeeze PID needs about that
long to follow a new plan)."""

LAG = 2
"""[frames] ratios this recent are not kept when a disturbance ends the probe."""

MAX_FRAMES = 150
"""[frames] longest probe (about 5 s at the sensor's 31 Hz)."""


class FrictionProbe:
    """The probe's state machine (module doc)."""

    def __init__(self, step: float, step_frames: int, max_mu: float, wait: int,
                 min_normal: float, threshold: float) -> None:
        self.step, self.step_frames, self.max_mu = float(step), int(step_frames), float(max_mu)
        self.wait, self.min_normal, self.threshold = int(wait), float(min_normal), threshold
        self.reset()

    def reset(self) -> None:
        self.state = "wait"
        """"wait" (for a quiet, settled grip), "lower" (probing) or "done"."""
        self.quiet = 0
        self.frames = 0
        self.mu_plan = float("nan")
        self.best = 0.0
        """The largest ratio kept (module doc, 2.)."""
        self.learned: float | None = None
        """The value the probe ended with (None before)."""
        self.reason = ""
        """Why the probe ended."""
        self._recent: deque[float] = deque(maxlen=LAG)
        self._cones: deque[float] = deque(maxlen=LAG + 1)
        self._start: tuple[float, float] | None = None

    def adopt_state(self, old: FrictionProbe) -> None:
        for name in ("state", "quiet", "frames", "mu_plan", "best", "learned", "reason"):
            setattr(self, name, getattr(old, name))
        self._recent = deque(old._recent, maxlen=LAG)
        self._cones = deque(old._cones, maxlen=LAG + 1)
        self._start = old._start

    @property
    def probing(self) -> bool:
        return self.state == "lower"

    def _end(self, reason: str, keep_recent: bool) -> None:
        if keep_recent and self._recent:
            self.best = max(self.best, max(self._recent))
        self.state, self.reason, self.mu_plan = "done", reason, float("nan")
        self.learned = self.best if self.best > 0.0 else None

    def observe(self, forces_local: np.ndarray, mu: float, settled: bool,
                disturbed: bool, still: bool = True) -> float:
        """One frame: the contacts' measured local forces (m, 3) [N] (f_n first), the estimate
        mu~, whether the weight has settled on the fingers, whether the grip is disturbed
        this frame, whether the hand stands still; the mu the allocation plans with (NaN:
        mu~)."""
        if self.state == "done":
            return self.mu_plan
        f = np.asarray(forces_local, float).reshape(-1, 3)
        loaded = f[:, 0] > self.threshold
        ratio = np.hypot(f[loaded, 1], f[loaded, 2]) / f[loaded, 0] if loaded.any() else None
        if self.state == "wait":
            self.quiet = self.quiet + 1 if (settled and still and not disturbed) else 0
            if self.quiet >= self.wait and ratio is not None:
                self.state, self.mu_plan, self.frames = "lower", float(mu), 0
            return self.mu_plan
        self.frames += 1
        if disturbed or ratio is None:
            self._end("slip" if disturbed else "contact lost", keep_recent=False)
            return self.mu_plan
        top = float(ratio.max())
        if len(self._recent) == LAG:
            self.best = max(self.best, self._recent[0])
        self._recent.append(top)
        if self._start is None:
            self._start = (top, self.mu_plan)
        self._cones.append(self.mu_plan)
        following = (top / max(self._start[0], 1e-9)) / (self._cones[0] / self._start[1])
        if len(self._cones) > LAG and self.frames > 2 * self.step_frames and following < STALL:
            self._end("stall", keep_recent=True)
        elif float(f[loaded, 0].min()) < self.min_normal:
            self._end("least normal force", keep_recent=True)
        elif self.mu_plan >= self.max_mu or self.frames >= MAX_FRAMES:
            self._end("limit", keep_recent=True)
        elif self.frames % self.step_frames == 0:
            self.mu_plan = min(self.mu_plan * (1.0 + self.step), self.max_mu)
        return self.mu_plan
