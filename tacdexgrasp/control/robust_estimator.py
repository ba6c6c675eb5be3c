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
- with `inertia_window` > 0, G~ also holds m~ times the largest wrist acceleration of that
  window beyond load_margin g (which the plan's margin covers), upward: the load a shake
  puts on the grasp, from the arm's measurement.
- with `side_load_window` > 0, G~ also holds the horizontal part of the measured net
  contact force (averaged): the load a push or the carry puts on the grasp sideways.
- G~ is settled when the last `settle_window` mass samples stay within +-settle_tolerance of
  their mean: the lift may then speed up.
- with `mu_hold_settled`, mu~ stops taking observations the first time G~ is settled above
  mass_init (the weight is on the fingers).
- the reflex and the probe (`slip_reflex`): `reflex` runs the per-pad slip detector;
  `external_load` estimates the load beyond the weight and stops feeding the weight estimate
  while one acts (G~ stays the weight). The slip verdicts count only while every pad that read
  in the grasp's first frame still reads: with a pad out of use its finger holds still, and
  raising the others' grip against it pushes the object, so the reflex stands down. mu~ is
  mu_safety times the larger of the window quantile and the friction probe's value; until the
  probe has run (the hand standing still), the estimate is not settled once the weight is on
  the fingers (a gated lift waits for it), and mu_plan tells the allocation the friction to
  plan with.
- with `friction_press` > 0, mu~ also keeps the largest friction observation (averaged as the
  window's) seen while the wrist went down before the weight was on the fingers: the press
  before the lift (`Episode` press), in which the pads slide down the sides of an object the
  table holds, at their friction. The window would forget it 10 s later; a ratio that a
  contact showed is a value the friction reaches, so it is kept for the grasp. While it
  presses, the estimate says so (`Estimate.pressing`): the pads slide on purpose. While a
  pad that read in the grasp's first frame is missing, mu~ is the window's alone: the
  finger of a pad out of use holds still and takes no share the plan can count on, so the
  grip goes back to the margin of an estimate that errs low.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from tacdexgrasp.control.blocks import Estimate
from tacdexgrasp.control.estimators import FrictionEstimator, WeightEstimator, mean
from tacdexgrasp.control.exact_ops import norm
from tacdexgrasp.control.external_load import ExternalLoad
from tacdexgrasp.control.friction_probe import FrictionProbe
from tacdexgrasp.control.method import Observation
from tacdexgrasp.control.params import ControllerParams, EstimatorParams, RobustParams
from tacdexgrasp.control.slip_detector import SlipDetector, SlipReading
from tacdexgrasp.core.types import GRAVITY

UP = np.array([0.0, 0.0, 1.0])

STILL = 0.002
"""[m/s] below this wrist speed the hand stands still (the friction probe may run)."""

PRESS_SAMPLES = 300
"""[samples] the press's observations kept (it lasts about 18 frames)."""

PRESS_STEP = 5e-5
"""[m] the wrist goes down (the press) when it is this much lower than at the last observed
frame: the press's 4 mm/s is 0.13 mm a 30 Hz frame. Read from the measured positions, which
a recording keeps as they were (its replay has no wrist velocity)."""
_HORIZONTAL = np.array([1.0, 1.0, 0.0])


class RobustEstimator:
    """Estimator block of the improved method (see module doc)."""

    reads = ("estimator", "robust")

    @classmethod
    def build(cls, p: ControllerParams, lower, upper) -> RobustEstimator:
        return cls(p.estimator, p.robust)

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
        self.accelerations: deque[float] = deque(maxlen=max(robust.inertia_window, 1))
        """|a| [m/s^2] of the wrist over the last inertia_window ticks."""
        """The last side_load_window horizontal net contact forces (3,) [N] (z = 0)."""
        self.mu_held = False
        """mu~ no longer takes observations (mu_hold_settled, once G~ settled)."""
        r = robust
        self.slip = SlipDetector(r.shear_jump, r.cop_step, r.motion_step)
        self.load = ExternalLoad(r.load_deadband, r.load_absorb)
        self.probe = FrictionProbe(
            r.probe_step, r.probe_step_ticks, r.probe_max_mu, r.probe_wait, r.probe_min_normal,
            est.friction_threshold,
        )
        self.last_slip = SlipReading()
        """The slip detector's last reading (for traces)."""
        self.press_friction = FrictionEstimator(
            PRESS_SAMPLES, mu_init=est.mu_init, force_threshold=est.friction_threshold,
            smoothing=robust.mu_average,
        )
        """The friction observations of the press (module doc), apart from the window's."""
        self._last_z: float | None = None
        """[m] the wrist's height at the last observed frame."""
        self._whole = True
        """Every pad that read in the grasp's first frame reads (the reflex's view)."""
        self._slip_armed = False
        self._weighed_cache: tuple | None = None
        """(the weight samples, `_weighed` of them) last computed (`_weighed_now`)."""
        self._slip_pads: frozenset[str] | None = None
        """Slip counts once the weight has settled on the fingers (before, the contacts are
        still forming: a quiet hold's shear change stays below 0.1, a squeeze that is still
        rising reaches 0.5-1)."""

    def reset(self) -> None:
        self.friction.reset()
        self.weight.reset()
        self.slip.reset()
        self.load.reset()
        self.probe.reset()
        self.last_slip = SlipReading()
        self._slip_armed = False
        self._slip_pads: frozenset[str] | None = None
        self.side_loads.clear()
        self.accelerations.clear()
        self.largest_mass = 0.0
        self.mu_held = False
        self.press_friction.reset()
        self._last_z = None
        self._whole = True

    def adopt_state(self, old: RobustEstimator) -> None:
        for new, prev in ((self.friction, old.friction), (self.weight, old.weight)):
            for value in prev.samples:
                new._obs.append(float(value))
            new.rejected, new.skipped = prev.rejected, prev.skipped
        self.friction._raw.extend(old.friction._raw)
        self.side_loads.extend(old.side_loads)
        self.accelerations.extend(old.accelerations)
        self.largest_mass = old.largest_mass
        self.mu_held = old.mu_held
        for value in old.press_friction.samples:
            self.press_friction._obs.append(float(value))
        self.press_friction._raw.extend(old.press_friction._raw)
        self._last_z, self._whole = old._last_z, old._whole
        for block in ("slip", "load", "probe"):
            getattr(self, block).adopt_state(getattr(old, block))
        self.last_slip, self._slip_armed = old.last_slip, old._slip_armed
        self._slip_pads = old._slip_pads

    @property
    def mu(self) -> float:
        """mu~: the window quantile of averaged observations (or the probe's or the press's
        value, the largest), at least mu_floor (mu_init before the first observation)."""
        return self._mu(self.pressed)

    @property
    def mu_window(self) -> float:
        """mu~ without the press's value: what the grasp's own observations show."""
        return self._mu(0.0)

    @property
    def pressed(self) -> float:
        """The largest friction observation of the press (averaged as the window's); 0
        before one."""
        return self.press_friction.largest() or 0.0

    def _mu(self, pressed: float) -> float:
        r = self.robust
        if r.mu_quantile == 1.0:  # np.quantile's value at 1.0, without its cost
            seen = self.friction.largest()
            if seen is None:
                return self.params.mu_init
        else:
            samples = self.friction.samples
            if samples.size == 0:
                return self.params.mu_init
            seen = float(np.quantile(samples, r.mu_quantile))
        if r.friction_probe and self.probe.learned is not None:
            seen = max(seen, self.probe.learned)
        if pressed > seen:
            seen = pressed
        if r.mu_safety != 1.0:
            seen *= r.mu_safety
        return max(r.mu_floor, seen)

    @property
    def mass(self) -> float:
        """m~ [kg]: the larger of the long and the rise-window means, at least mass_init."""
        return self._weighed(self.weight.samples)[0]

    @property
    def settled(self) -> bool:
        """Whether the last settle_window mass samples agree within the tolerance."""
        return self._weighed(self.weight.samples)[1]

    def _weighed_now(self) -> tuple[float, bool]:
        """`_weighed` of the weight estimator's present samples, computed again only when
        they changed (a tick asks before and after its own sample; the one before is the
        last tick's after, unless something else fed or reset the estimator)."""
        key = tuple(self.weight._obs)  # the samples themselves: the value depends on nothing else
        if self._weighed_cache is None or self._weighed_cache[0] != key:
            self._weighed_cache = (key, self._weighed(self.weight.samples))
        return self._weighed_cache[1]

    def _weighed(self, samples: np.ndarray) -> tuple[float, bool]:
        """(m~ [kg], settled) from the weight estimator's samples (`mass`, `settled`)."""
        init = self.params.mass_init
        if samples.size == 0:
            return init, False
        long_mean = mean(samples[-self.params.weight_window :])
        mass = max(init, long_mean, mean(samples[-self.robust.weight_rise_window :]))
        window = self.robust.settle_window
        if samples.size < window:
            return mass, False
        last = samples[-window:]
        # the long window's mean where both windows hold the same samples (size >= window)
        same = min(samples.size, self.params.weight_window) == window
        average = long_mean if same else mean(last)
        level = max(average, init)
        spread = max(abs(x - average) for x in last.tolist())  # finite samples (clipped m^):
        # Python's max is np.max
        return mass, spread <= self.robust.settle_tolerance * level

    def _remembered(self, mass: float) -> float:
        """m~ with mass_memory applied (and the largest m~ kept up to date)."""
        if self.robust.mass_memory > 0.0:
            self.largest_mass = max(self.largest_mass, mass)
            mass = max(mass, self.robust.mass_memory * self.largest_mass)
        return mass

    def observe(self, obs: Observation) -> Estimate:
        r = self.robust
        mass_before, settled = self._weighed_now()
        on_fingers = settled and mass_before > self.params.mass_init
        if r.reflex or r.friction_probe:  # the probe ends on the slip it sees
            reading = self.slip.observe(obs)
            if self._slip_pads is None:
                self._slip_pads = frozenset(obs.frame.pads)
            self._slip_armed |= on_fingers
            whole = self._slip_pads <= obs.frame.pads.keys()
            self._whole = whole
            quiet = not (whole and self._slip_armed)
            self.last_slip = SlipReading(signals=reading.signals) if quiet else reading
        if r.external_load and len(obs.contacts):  # before the weight takes this frame
            self.load.observe(
                obs.contacts.forces_world.sum(axis=0),
                max(mass_before, r.mass_memory * self.largest_mass), obs.wrist.acceleration,
                on_fingers,
            )
        z, last_z = float(obs.wrist.position[2]), self._last_z
        self._last_z = z
        pressing = (r.friction_press > 0.0 and not on_fingers and last_z is not None
                    and z - last_z < -PRESS_STEP)
        if pressing:  # the press's ratios are kept apart: the plan's share applies to them
            self.press_friction.update(obs.contacts)
        elif not self.mu_held:
            self.friction.update(obs.contacts)
        if r.external_load and self.load.settling:
            weighed = False  # a load acts (or just ended): G~ stays the weight
        else:
            weighed = self.weight.update(obs.contacts, obs.wrist.acceleration)
        weight = self._weighed_now() if weighed else (mass_before, settled)
        if r.mu_hold_settled and weight[1] and weight[0] > self.params.mass_init:
            self.mu_held = True  # settled with a load on the fingers, not at the empty floor
        mass = self._remembered(weight[0])
        support = mass * GRAVITY * UP
        if r.inertia_window > 0:  # the wrist's recent motion's load, before the pads feel it
            a = norm(np.asarray(obs.wrist.acceleration, float).ravel())
            if a == a:  # a rig without an accelerometer's reading (NaN) adds nothing
                self.accelerations.append(a)
            # the load margin already covers load_margin g; the support takes the excess
            extra = max(self.accelerations, default=0.0) - r.load_margin * GRAVITY
            if extra > 0.0:
                support = support + (mass * extra) * UP
        if r.side_load_window > 0:
            if weighed:
                self.side_loads.append(obs.contacts.forces_world.sum(axis=0) * _HORIZONTAL)
            if self.side_loads:
                support = support + np.mean(self.side_loads, axis=0)
        return self._reflex_estimate(obs, mass, support, weight, pressing)

    def _reflex_estimate(self, obs: Observation, mass: float, support,
                         weight: tuple[float, bool], pressing: bool = False) -> Estimate:
        """The estimate with the reflex's and the probe's parts (module doc); `weight`:
        (m~, settled) after this tick's sample (`_weighed`)."""
        r, slip = self.robust, self.last_slip
        raw_mass, settled = weight
        load_on = r.external_load and self.load.active
        disturbed = bool(slip.fingers) or load_on
        mu_plan, ended = float("nan"), False
        mu = self.mu
        if r.friction_probe and len(obs.contacts):
            was = self.probe.probing
            on_fingers = settled and raw_mass > self.params.mass_init
            still = norm(np.asarray(obs.wrist.velocity, float).ravel()) < STILL
            mu_plan = self.probe.observe(obs.contacts.forces_local, mu, on_fingers,
                                         disturbed, still)
            ended = was and not self.probe.probing and self.probe.reason in ("slip", "stall")
            mu = self.mu  # the probe may have learned a value
        if not self._whole and self.pressed > 0.0:
            mu = self.mu_window  # a pad out of use: its finger holds still, the margin is gone
        slip_all = r.reflex and (slip.any_gross or (load_on and self.load.onset))
        external = self.load.load.copy() if load_on else np.zeros(3)
        if r.friction_probe and self.probe.state != "done" and raw_mass > self.params.mass_init:
            settled = False  # a gated lift waits for the probe (up to its gate_timeout)
        slipping = slip.fingers if r.reflex else ()
        window = self.mu_window if r.friction_press > 0.0 else float("nan")
        return Estimate(mu, mass, support, settled, external, mu_plan, slipping,
                        bool(slip_all or ended), pressing, window)
