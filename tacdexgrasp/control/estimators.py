"""Online estimates of the friction coefficient mu~ and the weight support G~ (paper, Sec. III-C).

Both estimators take one tactile sample per controller tick, as a sequence of
`contact.Contact` (measured world forces the fingers apply to the object).

Sample screening, shared by both (documented safe behaviour, never NaN):
- a contact whose force, normal or tangents are non-finite, or whose normal force is below
  -force_threshold (a pulling pad: sensor or sign fault), makes the whole sample *rejected*;
- contacts with |f_n| <= force_threshold count as not loaded;
- an empty sample, or one without a loaded contact, is *skipped* (the object is not held).
A rejected or skipped sample leaves the estimate unchanged; `update` returns False for it and
the counters `rejected` / `skipped` record it.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from ..core.types import GRAVITY
from .blocks import Estimate
from .contact import Contact
from .exact_ops import all_finite
from .method import Observation
from .params import ControllerParams, EstimatorParams

UP = np.array([0.0, 0.0, 1.0])
"""World up (gravity is -GRAVITY * UP)."""


def mean(values) -> float:
    """np.mean of a 1-D array or sequence of floats, exactly (the same sum divided by the
    count), without np.mean's overhead (it runs several times per controller tick)."""
    a = values if isinstance(values, np.ndarray) else np.fromiter(values, float, len(values))
    return float(a.sum()) / a.size


def _check_window(window: int) -> int:
    if int(window) != window or window < 1:
        raise ValueError(f"window must be a positive integer (samples), got {window!r}")
    return int(window)


def _screen(contacts: Sequence[Contact], force_threshold: float):
    """(world forces (k, 3), local forces (k, 3), loaded mask (k,)) or a reason string.

    `contacts`: a sequence of Contact, or a `ContactSet` (its arrays, computed once per tick,
    are used)."""
    if contacts is None or len(contacts) == 0:
        return "empty"
    try:
        if hasattr(contacts, "forces_local"):  # a ContactSet: its arrays and check, once a tick
            finite, world, local = contacts.finite, contacts.forces_world, contacts.forces_local
        else:
            bases = np.array([c.basis for c in contacts], dtype=float)
            world = np.array([c.force_world for c in contacts], dtype=float).reshape(-1, 3)
            local = np.einsum("kji,kj->ki", bases, world)  # B^T f per contact
            finite = bool(np.isfinite(bases).all() and np.isfinite(world).all())
    except (TypeError, ValueError, AttributeError):
        return "invalid"
    if not finite:
        return "invalid"
    fn = local[:, 0]
    normal = fn.tolist()  # finite: Python's min and comparisons are numpy's
    if min(normal) < -force_threshold:
        return "invalid"
    if not any(f > force_threshold for f in normal):
        return "unloaded"
    return world, local, fn > force_threshold


class _WindowEstimator:
    """Shared state of the sliding-window estimators: the accepted observations and counters
    of rejected (invalid) and skipped (unusable) samples."""

    def __init__(self, window: int) -> None:
        self.window = _check_window(window)
        self._obs: deque[float] = deque(maxlen=self.window)
        self.rejected = 0
        self.skipped = 0
        self.last_observation: float | None = None
        """The last accepted raw observation (None before any)."""

    def reset(self) -> None:
        """Forget all observations (the estimate returns to its initial value) and counters."""
        self._obs.clear()
        self.rejected = self.skipped = 0
        self.last_observation = None

    def resize(self, window: int) -> None:
        """Change the window length [samples], keeping the most recent observations."""
        self.window = _check_window(window)
        self._obs = deque(self._obs, maxlen=self.window)

    @property
    def n_samples(self) -> int:
        """Accepted samples in the window."""
        return len(self._obs)

    @property
    def samples(self) -> np.ndarray:
        """The accepted observations in the window, oldest first."""
        return np.fromiter(self._obs, float, len(self._obs))

    def largest(self) -> float | None:
        """The largest accepted observation in the window (None: none), as samples.max()
        (the observations are finite: Python's max of them is numpy's), without the copy."""
        return max(self._obs) if self._obs else None


class FrictionEstimator(_WindowEstimator):
    """mu~ = max(mu_init, max over the last `window` observations of mu^).

    Per accepted tick, mu^ = mean over loaded contacts (f_n > force_threshold [N]) of
    |f_t| / f_n, each ratio clipped to mu_max. The paper calls mu_init = 0.4 a reasonable
    lower bound, so it stays a floor after the window fills: the window max can only raise
    mu~ above it. (Without the floor, a firmly squeezed grasp shows small ratios, mu~ falls,
    the SOCP asks for more normal force, the ratios fall further: a runaway squeeze.)

    window: number of accepted samples kept. mu_init: floor and initial value (> 0).
    force_threshold: [N] normal force above which a contact counts as loaded.
    mu_max: cap on each observed ratio (near-threshold contacts give noisy ratios).
    smoothing: mu^ is first averaged over this many consecutive accepted samples (1 = raw):
        a window maximum of raw samples rides on the noise's peaks.
    """

    def __init__(
        self,
        window: int,
        *,
        mu_init: float,
        force_threshold: float,
        mu_max: float = 2.0,
        smoothing: int = 1,
    ) -> None:
        super().__init__(window)
        if not (math.isfinite(mu_init) and mu_init > 0.0):
            raise ValueError(f"mu_init must be finite and > 0, got {mu_init!r}")
        if not (math.isfinite(force_threshold) and force_threshold >= 0.0):
            raise ValueError(f"force_threshold must be >= 0 [N], got {force_threshold!r}")
        if not (math.isfinite(mu_max) and mu_max >= mu_init):
            raise ValueError(f"mu_max must be finite and >= mu_init, got {mu_max!r}")
        self.mu_init = float(mu_init)
        self.force_threshold = float(force_threshold)
        self.mu_max = float(mu_max)
        self.smoothing = _check_window(smoothing)
        self._raw: deque[float] = deque(maxlen=self.smoothing)

    def reset(self) -> None:
        """Forget all observations (mu~ back to mu_init) and the counters."""
        super().reset()
        self._raw.clear()

    @property
    def mu(self) -> float:
        """Current estimate mu~ (>= mu_init)."""
        return max(self.mu_init, max(self._obs, default=self.mu_init))

    def update(self, contacts: Sequence[Contact]) -> bool:
        """Add one tick's contacts; True if the sample was used (see module doc)."""
        screened = _screen(contacts, self.force_threshold)
        if isinstance(screened, str):
            if screened == "invalid":
                self.rejected += 1
            else:
                self.skipped += 1
            return False
        _, local, loaded = screened
        f = local[loaded]
        ratios = np.minimum(np.hypot(f[:, 1], f[:, 2]) / f[:, 0], self.mu_max)
        obs = mean(ratios)
        self._raw.append(obs)
        self._obs.append(mean(self._raw))
        self.last_observation = obs
        return True


class WeightEstimator(_WindowEstimator):
    """G~ = m~ g UP with m~ = max(mass_init, mean of the last `window` samples of m^).

    Per accepted tick, with F = sum of the measured world contact forces [N] (all contacts of
    the sample) and a the object's acceleration [m/s^2] (world, gravity excluded, from the
    hand kinematics): m^ = F . (a + g UP) / |a + g UP|^2. This is the least-squares mass for
    F = m (a + g UP), the full-vector form of the paper's G^ = g / (g + a) sum F (identical
    for vertical motion and a vertical F). mass_init (paper: 20 g) is the initial value and
    also a floor, like mu_init. Each m^ is clipped to [0, mass_max].

    Besides the screening in the module doc, a sample is rejected if `acceleration` is
    non-finite, and skipped if |a + g UP| < min_effective_gravity (near free fall the mass
    is unobservable).
    """

    def __init__(
        self,
        window: int,
        *,
        mass_init: float,
        force_threshold: float,
        mass_max: float = 5.0,
        min_effective_gravity: float = 0.2 * GRAVITY,
        gravity: float = GRAVITY,
    ) -> None:
        super().__init__(window)
        if not (math.isfinite(mass_init) and mass_init >= 0.0):
            raise ValueError(f"mass_init must be finite and >= 0 [kg], got {mass_init!r}")
        if not (math.isfinite(force_threshold) and force_threshold >= 0.0):
            raise ValueError(f"force_threshold must be >= 0 [N], got {force_threshold!r}")
        if not (math.isfinite(mass_max) and mass_max > mass_init):
            raise ValueError(f"mass_max must be finite and > mass_init [kg], got {mass_max!r}")
        if not (math.isfinite(gravity) and gravity > 0.0):
            raise ValueError(f"gravity must be > 0 [m/s^2], got {gravity!r}")
        self.mass_init = float(mass_init)
        self.force_threshold = float(force_threshold)
        self.mass_max = float(mass_max)
        self.min_effective_gravity = float(min_effective_gravity)
        self.gravity = float(gravity)

    @property
    def mass(self) -> float:
        """Current estimate m~ [kg] (>= mass_init)."""
        if not self._obs:
            return self.mass_init
        return max(self.mass_init, mean(self._obs))

    @property
    def gravity_support(self) -> np.ndarray:
        """(3,) [N] G~ = m~ g UP, the force the grasp must supply (pointing up)."""
        return self.mass * self.gravity * UP

    def update(self, contacts: Sequence[Contact], acceleration=(0.0, 0.0, 0.0)) -> bool:
        """Add one tick's contacts and object acceleration [m/s^2]; True if used."""
        try:
            a = np.asarray(acceleration, dtype=float).reshape(3)
        except (TypeError, ValueError):
            self.rejected += 1
            return False
        if not all_finite(a):
            self.rejected += 1
            return False
        screened = _screen(contacts, self.force_threshold)
        if isinstance(screened, str):
            if screened == "invalid":
                self.rejected += 1
            else:
                self.skipped += 1
            return False
        world, _, _ = screened
        effective = a + self.gravity * UP
        e2 = float(effective @ effective)
        if e2 < self.min_effective_gravity**2:
            self.skipped += 1
            return False
        m_hat = float(world.sum(axis=0) @ effective) / e2
        m_hat = min(max(m_hat, 0.0), self.mass_max)
        self._obs.append(m_hat)
        self.last_observation = m_hat
        return True


class GraspEstimator:
    """Both estimates behind one `update`, as the controller tick uses them.

    Exposes `mu`, `mass`, `gravity_support`, `reset()` and `update(contacts, acceleration)`;
    `friction` and `weight` are the underlying estimators. As the controller's estimator
    block (`blocks.Estimator`) it takes a whole observation in `observe`.
    """

    reads = ("estimator",)

    @classmethod
    def build(cls, p: ControllerParams, lower, upper) -> GraspEstimator:
        return cls.from_params(p.estimator)

    def __init__(self, friction: FrictionEstimator, weight: WeightEstimator) -> None:
        self.friction = friction
        self.weight = weight

    @classmethod
    def from_params(cls, p: EstimatorParams) -> GraspEstimator:
        """Both estimators with the windows, floors and thresholds of `p`."""
        return cls(
            FrictionEstimator(
                p.mu_window, mu_init=p.mu_init, force_threshold=p.friction_threshold,
                smoothing=p.mu_smoothing,
            ),
            WeightEstimator(
                p.weight_window, mass_init=p.mass_init, force_threshold=p.weight_threshold
            ),
        )

    def adopt_state(self, old: GraspEstimator) -> None:
        """Take over `old`'s observations and counters (a live parameter change)."""
        for new, prev in ((self.friction, old.friction), (self.weight, old.weight)):
            new._obs.extend(prev._obs)
            new.rejected, new.skipped = prev.rejected, prev.skipped
            new.last_observation = prev.last_observation
        self.friction._raw.extend(old.friction._raw)

    def observe(self, obs: Observation) -> Estimate:
        """Update from one tick's contacts and the hand's acceleration; the estimates after."""
        self.update(obs.contacts, obs.wrist.acceleration)
        return Estimate(self.mu, self.mass, self.gravity_support.copy())

    @property
    def mu(self) -> float:
        """mu~ (see FrictionEstimator)."""
        return self.friction.mu

    @property
    def mass(self) -> float:
        """m~ [kg] (see WeightEstimator)."""
        return self.weight.mass

    @property
    def gravity_support(self) -> np.ndarray:
        """(3,) [N] G~."""
        return self.weight.gravity_support

    def reset(self) -> None:
        """Reset both estimators."""
        self.friction.reset()
        self.weight.reset()

    def update(
        self, contacts: Sequence[Contact], acceleration=(0.0, 0.0, 0.0)
    ) -> tuple[bool, bool]:
        """Update both; returns (friction sample used, weight sample used)."""
        return self.friction.update(contacts), self.weight.update(contacts, acceleration)
