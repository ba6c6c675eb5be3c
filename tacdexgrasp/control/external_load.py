"""The external load: the net contact force beyond what the weight estimate explains.

The contacts supply F = m (a + g UP) - P on a held object of mass m pushed with P. With m~
the weight estimate and a the hand's measured acceleration, the residual r = F - m~ (a + g UP)
holds -P, plus what the pads' calibration adds to F (each pad reads a few percent off, so the
squeeze's internal forces do not cancel in the sum: a bias of 0.1-0.3 N that moves slowly).

- While no load acts, the bias b follows r (exponential mean, BIAS_RATE per frame).
- A *load event* starts when |r - b| exceeds the deadband, load_deadband * m~ g +
  DEADBAND_N, and r jumped by at least JUMP times the deadband since the frame before (a
  push arrives at once; rice poured in over half a second is weight, which the weight
  estimate follows): then the load is L = r - b, b stays as it was, and the caller stops feeding
  the weight estimator (G~ stays the weight: neither the push nor the bias leaks into it).
- A push arrives at once; what grows after its first ONSET frames is the pads' bias growing
  with the squeeze the load itself called for (a feedback that would wind the grip up to the
  caps): |L| stays at most the largest |L| of the event's first ONSET frames.
- The event ends when |r - b| is back inside the deadband, or after `absorb` frames: a load
  that stays that long cannot be told from weight (rice poured in, a mass set down at once),
  so the weight estimate takes it over from then on (no new event for HOLDOFF frames while
  it does).

Before the weight has settled on the fingers once, there is no load estimate (the rising
weight would read as a load). Forces [N], accelerations [m/s^2].
"""

from __future__ import annotations

import math

import numpy as np

from tacdexgrasp.control.exact_ops import all_finite
from tacdexgrasp.control.exact_ops import norm as _norm
from tacdexgrasp.core.types import GRAVITY

UP = np.array([0.0, 0.0, 1.0])

DEADBAND_N = 0.05
"""[N] the deadband's part that does not scale with the weight (the pads' noise)."""

ONSET = 4
"""[frames] the load's size is taken from the event's first frames (module doc)."""

TAIL = 10
"""[frames] after a load event ends the object still rings (it slid a little and is caught):
the weight estimate takes no samples for this long (`settling`)."""

JUMP = 0.5
"""A load event starts only on a jump of the residual of this share of the deadband."""

HOLDOFF = 15
"""[frames] after a load is absorbed, no new event (the weight estimate takes it over)."""

BIAS_RATE = 0.1
"""Share of the residual's change the bias takes per frame while no load acts."""


class ExternalLoad:
    """External-load estimate (module doc): `deadband` relative to m~ g, `absorb` [frames]."""

    def __init__(self, deadband: float, absorb: int) -> None:
        self.deadband, self.absorb = float(deadband), int(absorb)
        self.reset()

    def reset(self) -> None:
        self.bias = np.zeros(3)
        """(3,) [N] the residual while no load acts (the pads' calibration, m~'s error)."""
        self.load = np.zeros(3)
        """(3,) [N] the latest load estimate L (zeros when none acts)."""
        self.active = False
        """Whether a load event is on."""
        self.onset = False
        """Whether the event began this frame."""
        self.frames = 0
        """Frames the event has lasted."""
        self._armed = False
        self._seeded = False
        self._holdoff = 0
        self._since = TAIL
        self._size = 0.0
        self._previous: np.ndarray | None = None

    def adopt_state(self, old: ExternalLoad) -> None:
        self.bias, self.load = old.bias.copy(), old.load.copy()
        self.active, self.onset, self.frames = old.active, old.onset, old.frames
        self._armed, self._seeded, self._holdoff = old._armed, old._seeded, old._holdoff
        self._since, self._size = old._since, old._size
        self._previous = old._previous

    @property
    def settling(self) -> bool:
        """Whether a load acts or ended less than TAIL frames ago (the weight estimate waits)."""
        return self.active or self._since < TAIL

    def observe(self, net_force, mass: float, acceleration, settled: bool) -> np.ndarray:
        """One frame: net measured contact force (3,), weight estimate m~ [kg], the hand's
        acceleration (3,), whether the weight estimate has settled; the load L (3,) after."""
        net = np.asarray(net_force, float)
        a = np.asarray(acceleration, float)
        self.onset = False
        if not (all_finite(net) and all_finite(a) and math.isfinite(mass)):
            return self.load  # an unusable frame changes nothing
        residual = net - mass * (a + GRAVITY * UP)
        if not self._seeded:
            self.bias, self._seeded = residual.copy(), True
        self._armed |= settled
        excess = residual - self.bias
        band = self.deadband * mass * GRAVITY + DEADBAND_N
        self._holdoff = max(self._holdoff - 1, 0)
        previous, self._previous = self._previous, residual
        outside = bool(self._armed and _norm(excess) > band)
        if not self.active:
            jumped = previous is not None and _norm(residual - previous) > JUMP * band
            outside = outside and jumped and not self._holdoff
        if outside and self.frames < self.absorb:
            self.onset = not self.active
            self.active = True
            self.frames += 1
            size = float(_norm(excess))
            if self.frames <= ONSET:
                self._size = max(self._size if self.frames > 1 else 0.0, size)
            elif size > self._size:
                excess = excess * (self._size / size)
            self.load = excess
            self._since = 0
            return self.load
        if self.active and outside:  # absorbed: the weight estimate takes it over; no new
            self._holdoff = HOLDOFF  # event while it does
        self.active, self.frames = False, 0
        self._since += 1
        self.load = np.zeros(3)
        self.bias = self.bias + BIAS_RATE * (residual - self.bias)
        return self.load
