"""The grasp controller as a loop over blocks: the paper's method and every baseline.

A `GraspMethod` is a composition (see `registry`): a closing block for the grasping stage,
then, every transport tick,

    estimate = estimator.observe(obs)                       # mu~, G~ from the tactile contacts
    targets  = allocator.allocate(obs, estimate, dt)        # target force per finger
    q_cmd    = tracker.track(obs, targets, q_last, dt)      # joint targets realising them
    q_cmd    = closing.keep_closing(q_cmd, fingers with a target)

If the allocator fails (an AllocationError or any other exception from its solver), the last
good targets of the fingers still in contact are held and the tick says so (`allocate_or_hold`,
which the what-if replay steps too). Without contacts (or without an allocator) the last
command is held. A live parameter change rebuilds the blocks that read a changed parameter
block (`rebuilt`, the replay's too).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tacdexgrasp.control.allocation import AllocationError
from tacdexgrasp.control.blocks import Allocator, Estimate, Estimator, Tracker
from tacdexgrasp.control.method import Observation, TickReport
from tacdexgrasp.control.params import ControllerParams

DEFAULT_DT = 1.0 / 30.0
"""[s] tick period assumed before the second frame (the paper's 30 Hz)."""


BLOCKS = ("estimator", "allocator", "tracker")
"""The transport stage's blocks, in the order a tick steps them."""


@dataclass(frozen=True)
class Composition:
    """A method's block classes (see `blocks`: each builds itself from the parameters and
    says which parameter blocks it reads); `allocator` and `tracker` None for a method that
    only holds its closing pose."""

    name: str
    closing: type
    estimator: type
    allocator: type | None
    tracker: type | None
    gates_lift: bool = False
    """Whether the method asks the lift to wait at its first centimetre until its grip is
    ready (`TickReport.ready`)."""
    probes_com: bool = False
    """Whether the Episode probes the lift of an elongated object for its centre of mass and
    grasps it again over it (`com_regrasp`; `robust.com_probe` switches it off)."""
    presses_friction: bool = False
    """Whether the Episode presses the wrist down on the object before the lift, so that the
    pads slide at their friction (`robust.friction_press` [m] deep; 0 switches it off)."""

    def reads(self, block: str) -> tuple[str, ...]:
        """The parameter blocks that `block` ("closing", "estimator", ...) reads."""
        cls = getattr(self, block)
        return () if cls is None else tuple(cls.reads)

    def build(self, block: str, params: ControllerParams, lower, upper):
        """A new `block` (one of BLOCKS) built with `params`; None where the method has none."""
        cls = getattr(self, block)
        return None if cls is None else cls.build(params, lower, upper)


def rebuilt(composition: Composition, block: str, old, changed: set[str], params, lower, upper):
    """`old` (the method's `block`), or, if it reads a parameter block in `changed`, a new one
    built with `params` that took over old's state (estimates, integrators, previous
    targets), so that a grasp in progress goes on."""
    if old is None or not changed & set(composition.reads(block)):
        return old
    new = composition.build(block, params, lower, upper)
    new.adopt_state(old)
    return new


@dataclass(frozen=True)
class AllocationStep:
    """One tick's targets (3,) world [N] per finger, the allocator's status, its solve time
    [s] and the fingers it saw slip; held: it failed and the last good targets of the fingers
    still in contact are held (note says why); fresh: new targets were computed (the ones to
    hold next time)."""

    targets: dict[str, np.ndarray] = field(default_factory=dict)
    status: str = ""
    solve_time_s: float = 0.0
    slipping: tuple[str, ...] = ()
    held: bool = False
    note: str = ""
    fresh: bool = False


def allocate_or_hold(
    allocator: Allocator, obs: Observation, estimate: Estimate, dt: float,
    last_targets: dict[str, np.ndarray],
) -> AllocationStep:
    """The allocator's step of a transport tick (module doc): it observes every tick; with
    contacts it allocates, and a failure (an AllocationError or any other exception from
    its solver) holds `last_targets` of the fingers still in contact."""
    allocator.observe(obs, dt)
    if len(obs.contacts) == 0:
        return AllocationStep(note="no contact")
    try:
        a = allocator.allocate(obs, estimate, dt)
    except Exception as exc:  # AllocationError, or any failure inside a solver
        fingers = obs.contacts.fingers
        held = {f: t for f, t in last_targets.items() if f in fingers}
        if isinstance(exc, AllocationError):
            status, note = exc.status or "failed", f"allocator: {exc}"
        else:
            status, note = "error", f"allocator: {type(exc).__name__}: {exc}"
        return AllocationStep(held, status, held=True, note=note)
    return AllocationStep(a.targets, a.status, a.solve_time_s, a.slipping, fresh=True)


class GraspMethod:
    """A grasping method composed of blocks (see module doc)."""

    def __init__(self, composition: Composition, params: ControllerParams, lower, upper):
        self.composition = composition
        self.name = composition.name
        self.params = params
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.closing = None
        self.estimator: Estimator = self._build("estimator")
        self.allocator: Allocator | None = self._build("allocator")
        self.tracker: Tracker | None = self._build("tracker")
        self._reset_transport()

    def _build(self, block: str):
        return self.composition.build(block, self.params, self.lower, self.upper)

    # -- grasping stage ----------------------------------------------------------------------
    def begin(self, q_pregrasp: np.ndarray, dq_grasp: np.ndarray, fingers) -> None:
        """Start the grasping stage from the pregrasp (a new grasp: every block resets)."""
        self.closing = self.composition.closing.build(
            self.params, self.lower, self.upper, q_pregrasp, dq_grasp, fingers
        )
        for block in (self.estimator, self.allocator, self.tracker):
            if block is not None:
                block.reset()
        self._reset_transport()

    def shares_closing(self, other: GraspMethod) -> bool:
        """Whether `other` closes the hand exactly as this method does (the same closing block
        with the same parameters)."""
        return (self.composition.closing is other.composition.closing
                and self.params.closing == other.params.closing)

    def take_closing(self, other: GraspMethod) -> None:
        """Go on from `other`'s grasping stage (`shares_closing`) as if this method had run
        it: every block reset as `begin` resets them, other's closing kept with its state."""
        self.closing = other.closing
        for block in (self.estimator, self.allocator, self.tracker):
            if block is not None:
                block.reset()
        self._reset_transport()

    def _reset_transport(self) -> None:
        self.q_last: np.ndarray | None = None
        self.last_targets: dict[str, np.ndarray] = {}
        self._last_stamp: float | None = None

    def closing_step(self, obs: Observation) -> TickReport:
        """One step of the grasping stage."""
        if self.closing is None:
            raise RuntimeError("begin() must be called before closing")
        return TickReport(self.closing.step(set(obs.contacts.fingers)))

    @property
    def closing_done(self) -> bool:
        """Whether the grasping stage has finished."""
        return self.closing is not None and self.closing.done

    # -- transport stage ---------------------------------------------------------------------
    def transport_step(self, obs: Observation) -> TickReport:
        """One tick of the transport stage: estimate, allocate, track (see module doc)."""
        estimate = self.estimator.observe(obs)
        stamp = obs.frame.stamp
        dt = DEFAULT_DT if self._last_stamp is None else max(stamp - self._last_stamp, 1e-3)
        self._last_stamp = stamp
        if self.q_last is None:
            self.q_last = self.closing.target() if self.closing else obs.joints.q.copy()
        step = AllocationStep()
        if self.allocator is not None:
            step = allocate_or_hold(self.allocator, obs, estimate, dt, self.last_targets)
            if step.fresh:
                self.last_targets = step.targets
        targets = step.targets
        if targets and self.tracker is not None:
            q_cmd = self.tracker.track(obs, targets, self.q_last, dt)
        else:
            q_cmd = self.q_last.copy()
        if self.closing is not None:
            q_cmd = self.closing.keep_closing(q_cmd, set(targets))
        self.q_last = q_cmd.copy()
        ready = estimate.settled and not step.slipping and not step.held
        return TickReport(
            q_cmd, targets, estimate.mu, estimate.mass, estimate.gravity_support, step.status,
            step.solve_time_s, step.held, step.note, ready, estimate.slipping,
        )

    # -- live tuning ---------------------------------------------------------------------
    def update_params(self, params: ControllerParams) -> None:
        """Use new parameters from the next tick on. Only the blocks that read a changed
        parameter block are rebuilt; each rebuilt block takes over its predecessor's state
        (estimates, integrators, previous targets), so a grasp in progress goes on."""
        changed = params.changed_blocks(self.params)
        self.params = params
        for block in BLOCKS:
            old = getattr(self, block)
            setattr(self, block, rebuilt(self.composition, block, old, changed, params,
                                         self.lower, self.upper))
