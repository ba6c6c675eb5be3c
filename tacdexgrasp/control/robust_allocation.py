"""The improved method's allocator: the paper's cone program, with a margin on the load and
a grip floor raised by slip instead of by the measured tangential force.

The paper's tactile lower bound gamma_low_i = |f_t,i| / mu~ takes the measured tangential
force, which includes the internal forces between opposing fingers: more normal force makes
more of them, which raises the bound again (the grip creeps to the hand's limit). And while
a contact slides, |f_t| / f_n sits at the true mu, so the bound rises by only 1/margin per
tick and the slide goes on. Here instead each contact has a grip floor g_i [N]:

- slipping (measured |f_t| / f_n >= slip_ratio * friction_margin * mu~): g_i rises to
  (1 + slip_gain) times the measured normal force, every tick it slips;
- sticking: g_i falls by grip_relax per tick (towards 0: the least squeeze that holds);

and the program asks the targets to support (1 + load_margin) G~ within the same cones.

Per-finger force caps: each contact's normal force is bounded by what its finger can push
along the normal at the servos' current limit, f_cap = cap_fraction * joint_torque_cap /
max_j |(J^T n)_j| over the finger's joints (and by gamma_up). One thumb opposes three fingers
and so carries their summed squeeze: asked beyond its cap, it gives way and the object is
pushed out of the grasp (oreo box, 5 seeds: 0/5 when the squeeze was raised by a larger
friction margin, 4/5 with the caps).

Moment balance (`robust.moment_length` > 0): the measured contact forces give the line the
load acts along, relative to the contacts' centroid: with F = sum f_i and
T = sum (p_i - c) x f_i, the lever is r = F x T / |F|^2 (the part of the arm that makes a
torque), averaged over `moment_window` ticks (restarted when the contact set changes) and at
most MAX_LEVER long. The program then also asks for the torque r x (1 + load_margin) G~
about c, weighted by 1 / moment_length^2: an object held off its centre of mass gets the
normal forces whose cones hold that torque's tangential forces too.

The reflex (`slip_reflex`, from the estimate): the program supports (1 + load_margin)
(G~ + L), L the external load; a pad that shows slip in its taxel field gets the grip floor
f_n + reflex_gain |G~| at once, and every contact does on gross slip, a lost contact or a load's
onset (all within the caps), at most once per REFRACTORY ticks per contact (a squeeze that
rises reshapes the shear field too: without the pause the reflex would feed itself). While
the friction probe runs (estimate.mu_plan finite) the
program plans with mu_plan and the grip floors are let go: the probe lowers the squeeze;
else, where the press raised mu~ above what the grasp's own observations show
(estimate.mu_window), it plans with `plan_share` x mu~, never below mu_window. While the
wrist presses down before the lift (estimate.pressing) the floors stay as they were and the
program plans with mu_window, the friction before the press: the pads slide at their
friction on purpose; a floor that held each normal force the sliding showed ratcheted the
squeeze up as the object was pressed into the table, and a plan that followed mu~ as it rose
let a contact go.
"""

from __future__ import annotations

import math

import numpy as np

from tacdexgrasp.control.allocation import AllocationProblem
from tacdexgrasp.control.blocks import Allocation, Estimate
from tacdexgrasp.control.exact_ops import all_finite, norm
from tacdexgrasp.control.force_caps import normal_force_caps
from tacdexgrasp.control.method import Observation
from tacdexgrasp.control.params import AllocatorParams, ControllerParams, RobustParams
from tacdexgrasp.control.pyramid import PyramidAllocator
from tacdexgrasp.control.socp import SocpAllocator

BOUND_GAP = 0.01
"""[N] the grip floors stay this far below gamma_up (the bounds must leave a feasible set)."""

MAX_LEVER = 0.15
"""[m] longest lever the moment balance believes (about the hand's span: a longer one comes
from a net force too small to divide by)."""

MIN_NET_FORCE = 0.05
"""[N] below this measured net force the lever is not updated (nothing is held yet)."""

REFRACTORY = 8
"""[ticks] after a reflex raised a contact's grip floor, that contact's next raise waits."""

CONTACT_MEMORY = 10
"""[ticks] a finger that drops out of the contact set keeps its grip floor and its previous
target this long (about 0.3 s at 31 Hz): a pad whose contact slides past the sensing face's
edge reads nothing for a frame or two while the finger still presses (the white box, seed 2:
the index and the middle dropped out for one frame each at the lift's gate with 0.5-0.9 N on
them). Without the memory the returning contact came back with floor 0 and a previous target
of 0, so the smoothness term kept its target at 0, the PID opened the finger and the box
turned 11.9 deg about the line between the two others."""

_NO_FORCE = np.zeros(3)
"""(3,) [N] the previous target of a finger that had none."""



class RobustAllocation:
    """Allocator block of the improved method (see module doc)."""

    reads = ("allocator", "robust")

    @classmethod
    def build(cls, p: ControllerParams, lower, upper) -> RobustAllocation:
        return cls(p.allocator, p.robust)

    def __init__(self, params: AllocatorParams, robust: RobustParams) -> None:
        self.params, self.robust = params, robust
        self.solver = SocpAllocator() if params.solver == "socp" else PyramidAllocator()
        self.reset()

    def reset(self) -> None:
        self.f_prev: dict[str, np.ndarray] = {}
        self.floor: dict[str, float] = {}
        """Grip floor per finger [N]."""
        self.levers: list[np.ndarray] = []
        """The last moment_window levers [m] (world) of the load about the contacts' centroid."""
        self._lever_fingers: tuple[str, ...] = ()
        self.refractory: dict[str, int] = {}
        """Ticks until each contact's grip floor may be raised by the reflex again."""
        self.absent: dict[str, int] = {}
        """Ticks each remembered finger has been out of the contact set (CONTACT_MEMORY)."""

    def adopt_state(self, old: RobustAllocation) -> None:
        self.f_prev, self.floor = dict(old.f_prev), dict(old.floor)
        self.levers, self._lever_fingers = list(old.levers), old._lever_fingers
        self.refractory = dict(getattr(old, "refractory", {}))
        self.absent = dict(getattr(old, "absent", {}))

    def _lever(self, contacts) -> tuple[np.ndarray, np.ndarray]:
        """(arms (m, 3) [m] about the contacts' centroid, mean lever (3,) [m]; module doc)."""
        pos = np.array([c.position for c in contacts], float)
        arms = pos - pos.mean(axis=0)
        fingers = tuple(c.finger for c in contacts)
        if fingers != self._lever_fingers:
            self.levers, self._lever_fingers = [], fingers
        f = np.array([c.force_world for c in contacts], float)
        net = f.sum(axis=0)
        nn = float(net @ net)
        if len(contacts) > 1 and nn > MIN_NET_FORCE**2 and np.all(np.isfinite(arms)):
            lever = np.cross(net, np.cross(arms, f).sum(axis=0)) / nn
            length = float(np.linalg.norm(lever))
            if length > MAX_LEVER:
                lever *= MAX_LEVER / length
            self.levers = [*self.levers, lever][-self.robust.moment_window :]
        mean = np.mean(self.levers, axis=0) if self.levers else np.zeros(3)
        return arms, mean

    def observe(self, obs: Observation, dt: float) -> None:
        return None

    def _caps(self, obs: Observation) -> np.ndarray:
        """(m,) [N] each contact's normal-force cap (module doc)."""
        r = self.robust
        cset = obs.contacts
        return normal_force_caps(
            cset.jacobians, cset.normals, cset.fingers, r.cap_fraction * r.joint_torque_cap,
            float(self.params.gamma_up),
        )

    def _update_floors(self, obs: Observation, mu_plan: float, caps,
                       estimate: Estimate | None = None) -> tuple[str, ...]:
        r = self.robust
        cset = obs.contacts
        # B^T f per contact: the contact set's, which the estimators computed this tick (its
        # einsum's sums may differ from a matmul's in the last bit: about 1e-16 N)
        local = cset.forces_local
        normal = local[:, 0].tolist()
        tangential = np.hypot(local[:, 1], local[:, 2]).tolist()
        slipping = []
        fingers = cset.fingers
        probing = estimate is not None and math.isfinite(estimate.mu_plan)
        pressing = estimate is not None and estimate.pressing
        reflex = () if estimate is None else estimate.slipping
        every = estimate is not None and estimate.slip_all
        step = 0.0
        support = None if estimate is None else np.asarray(estimate.gravity_support, float)
        if support is not None and all_finite(support):
            step = r.reflex_gain * norm(support.ravel())  # np.linalg.norm, exactly
        for finger, fn, ft, cap in zip(fingers, normal, tangential, caps.tolist(), strict=True):
            floor = self.floor.get(finger, 0.0)
            if pressing:  # the pads slide on purpose: every floor stays as it was
                self.floor[finger] = floor
                continue
            if probing:
                floor = 0.0  # the probe lowers the squeeze
            elif fn > 0 and ft >= r.slip_ratio * mu_plan * fn:
                slipping.append(finger)
                floor = max(floor, (1.0 + r.slip_gain) * fn)
            else:
                floor = max(floor - r.grip_relax, 0.0)
            wait = self.refractory.get(finger, 0)
            if (every or finger in reflex) and wait == 0:
                floor = max(floor, fn + step)
                wait = REFRACTORY
                if finger not in slipping:
                    slipping.append(finger)
            self.refractory[finger] = max(wait - 1, 0)
            self.floor[finger] = max(min(floor, cap - BOUND_GAP), 0.0)
        for finger in fingers:
            self.absent.pop(finger, None)
        for finger in [f for f in self.floor if f not in fingers]:
            gone = self.absent.get(finger, 0) + 1
            if gone > CONTACT_MEMORY:  # forgotten: it comes back as a new contact
                del self.floor[finger]
                self.absent.pop(finger, None)
                self.f_prev.pop(finger, None)
            else:
                self.absent[finger] = gone
        return tuple(slipping)

    def allocate(self, obs: Observation, estimate: Estimate, dt: float) -> Allocation:
        p = self.params
        contacts = obs.contacts.contacts
        probing = math.isfinite(estimate.mu_plan)
        planned = estimate.mu_plan if probing else estimate.mu
        caps = self._caps(obs)
        # a pad counts as at its cone against the friction believed (mu~, or the probe's)
        slipping = self._update_floors(obs, p.friction_margin * planned, caps, estimate)
        window = estimate.mu_window
        if estimate.pressing:  # the squeeze as before the press: mu~ rises within it
            planned = window
        elif not probing and window == window and window < planned:
            # what the press showed, planned with a share: the margin for the pads' uneven
            # share of the load that an estimate erring low used to leave
            planned = max(window, self.robust.plan_share * planned)
        mu = p.friction_margin * planned
        # max(floor, gamma_low), at most max(cap - BOUND_GAP, 0) (Python's min and max of
        # finite floats are np.minimum's and np.maximum's)
        gamma_low = np.array([
            min(max(self.floor[c.finger], p.gamma_low), max(cap - BOUND_GAP, 0.0))
            for c, cap in zip(contacts, caps.tolist(), strict=True)
        ])
        support = np.asarray(estimate.gravity_support, float)
        if self.robust.external_load:
            support = support + np.asarray(estimate.external_load, float)
        support = (1.0 + self.robust.load_margin) * support
        held = np.array([self.f_prev.get(c.finger, _NO_FORCE) for c in contacts])
        f_prev = (obs.contacts.bases.transpose(0, 2, 1) @ held[:, :, None])[:, :, 0]  # B^T f
        moment = {}
        if self.robust.moment_length > 0.0:
            arms, lever = self._lever(contacts)
            moment = {
                "torque_arms": arms,
                "torque_support": np.cross(lever, support),
                "torque_weight": 1.0 / self.robust.moment_length**2,
            }
        problem = AllocationProblem.from_contacts(
            obs.contacts, mu, support, f_prev, gamma_low, caps, p.beta1, p.beta2, **moment
        )
        solution = self.solver.solve(problem)
        targets = {c.finger: solution.forces_world[i] for i, c in enumerate(contacts)}
        remembered = {f: t for f, t in self.f_prev.items() if f in self.absent}
        self.f_prev = {**remembered, **targets}
        return Allocation(targets, solution.status, solution.total_time_s, slipping)
