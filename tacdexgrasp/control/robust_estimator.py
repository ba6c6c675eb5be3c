"""The improved method's estimator: mu~ that errs low, G~ that keeps up with the load.

- mu~ is a quantile (RobustParams.mu_quantile) of the window of friction observations, each
  first averaged over `mu_average` ticks, floored by `mu_floor` (mu_init until the first
  observation). The paper's window maximum of raw ratios rides on the noise's peaks and ends
  above the true mu on most objects; its floor, mu_init = 0.4, lies above some objects' own
  friction (a shampoo bottle's 0.35-0.4).
- m~ is the larger of the long-window mean (the paper's) and the mean of the last
  `weight_rise_window` samples: it rises as fast as the load arrives and falls as slowly as
  the paper's, floored by mass_init.
- with `mass_memory` > 0, m~ stays at least that fraction of its largest value since the
  grasp began.
- with `side_load_window` > 0, G~ also holds the horizontal part of the measured net
  contact force (averaged): the load a push or the carry puts on the grasp sideways.
- G~ is settled when the last `settle_window` mass samples stay within +-settle_tolerance of
  their mean: the lift may then speed up.
- with `mu_hold_settled`, mu~ stops taking observations the first time G~ is settled above
  mass_init (the weight is on the fingers).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from tacdexgrasp.control.blocks import Estimate
from tacdexgrasp.control.estimators import FrictionEstimator, WeightEstimator, mean
from tacdexgrasp.control.method import Observation
from tacdexgrasp.control.params import EstimatorParams, RobustParams
from tacdexgrasp.types import GRAVITY

UP = np.array([0.0, 0.0, 1.0])
_HORIZONTAL = np.array([1.0, 1.0, 0.0])


class RobustEstimator:
    """Estimator block of the improved method (see module doc)."""

    def __init__(self, est: EstimatorParams, robust: RobustParams) -> None:
        self.params, self.robust = est, robust
        self.friction = FrictionEstimator(
            est.mu_window, mu_init=est.mu_init, force_threshold=est.friction_threshold,
            smoothing=robust.mu_average,
        )
        window = max(est.weight_window, robust.settle_window)
        self.weight = WeightEstimator(
            window, mass_init=est.mass_init, force_threshold=est.weight_threshold
        )
        self.largest_mass = 0.0
        """[kg] the largest m~ since the grasp began (for mass_memory)."""
        self.side_loads: deque[np.ndarray] = deque(maxlen=max(robust.side_load_window, 1))
        """The last side_load_window horizontal net contact forces (3,) [N] (z = 0)."""
        self.mu_held = False
        """mu~ no longer takes observations (mu_hold_settled, once G~ settled)."""

    def reset(self) -> None:
        self.friction.reset()
        self.weight.reset()
        self.side_loads.clear()
        self.largest_mass = 0.0
        self.mu_held = False

    def adopt_state(self, old: RobustEstimator) -> None:
        for new, prev in ((self.friction, old.friction), (self.weight, old.weight)):
            for value in prev.samples:
                new._obs.append(float(value))
            new.rejected, new.skipped = prev.rejected, prev.skipped
        self.friction._raw.extend(old.friction._raw)
        self.side_loads.extend(old.side_loads)
        self.largest_mass = old.largest_mass
        self.mu_held = old.mu_held

    @property
    def mu(self) -> float:
        """mu~: the window quantile of averaged observations, at least mu_floor (mu_init
        before the first observation)."""
        samples = self.friction.samples
        if samples.size == 0:
            return self.params.mu_init
        if self.robust.mu_quantile == 1.0:  # np.quantile's value at 1.0, without its cost
            return max(self.robust.mu_floor, float(samples.max()))
        return max(self.robust.mu_floor, float(np.quantile(samples, self.robust.mu_quantile)))

    @property
    def mass(self) -> float:
        """m~ [kg]: the larger of the long and the rise-window means, at least mass_init."""
        samples = self.weight.samples
        if samples.size == 0:
            return self.params.mass_init
        long = mean(samples[-self.params.weight_window :])
        rise = mean(samples[-self.robust.weight_rise_window :])
        return max(self.params.mass_init, long, rise)

    @property
    def settled(self) -> bool:
        """Whether the last settle_window mass samples agree within the tolerance."""
        samples = self.weight.samples[-self.robust.settle_window :]
        if samples.size < self.robust.settle_window:
            return False
        average = mean(samples)
        level = max(average, self.params.mass_init)
        return float(np.abs(samples - average).max()) <= self.robust.settle_tolerance * level

    def observe(self, obs: Observation) -> Estimate:
        if not self.mu_held:
            self.friction.update(obs.contacts)
        weighed = self.weight.update(obs.contacts, obs.wrist.acceleration)
        if self.robust.mu_hold_settled and self.settled and self.mass > self.params.mass_init:
            self.mu_held = True  # settled with a load on the fingers, not at the empty floor
        mass = self.mass
        if self.robust.mass_memory > 0.0:
            self.largest_mass = max(self.largest_mass, mass)
            mass = max(mass, self.robust.mass_memory * self.largest_mass)
        support = mass * GRAVITY * UP
        if self.robust.side_load_window > 0:
            if weighed:
                self.side_loads.append(obs.contacts.forces_world.sum(axis=0) * _HORIZONTAL)
            if self.side_loads:
                support = support + np.mean(self.side_loads, axis=0)
        return Estimate(self.mu, mass, support, self.settled)
