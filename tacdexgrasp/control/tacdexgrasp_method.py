"""The grasp controller as a loop over blocks: the paper's method and every baseline.

A `GraspMethod` is a composition (see `registry`): a closing block for the grasping stage,
then, every transport tick,

    estimate = estimator.observe(obs)                       # mu~, G~ from the tactile contacts
    targets  = allocator.allocate(obs, estimate, dt)        # target force per finger
    q_cmd    = tracker.track(obs, targets, q_last, dt)      # joint targets realising them
    q_cmd    = closing.keep_closing(q_cmd, fingers with a target)

If the allocator fails (an AllocationError or any other exception from its solver), the last
good targets of the fingers still in contact are held and the tick says so. Without contacts
(or without an allocator) the last command is held.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tacdexgrasp.control.allocation import AllocationError
from tacdexgrasp.control.blocks import Allocator, Estimator, Tracker
from tacdexgrasp.control.method import Observation, TickReport
from tacdexgrasp.control.params import ControllerParams

DEFAULT_DT = 1.0 / 30.0
"""[s] tick period assumed before the second frame (the paper's 30 Hz)."""


@dataclass(frozen=True)
class Composition:
    """How to build a method's blocks from its parameters (functions of (params, lower,
    upper)); `allocator` and `tracker` None for a method that only holds its closing pose.
    `blocks` names, for each builder, the parameter blocks it reads (a live change of those
    rebuilds it)."""

    name: str
    closing: Callable
    estimator: Callable
    allocator: Callable | None
    tracker: Callable | None
    reads: dict[str, tuple[str, ...]]
    gates_lift: bool = False
    """Whether the method asks the lift to wait at its first centimetre until its grip is
    ready (`TickReport.ready`)."""
    probes_com: bool = False
    """Whether the Episode probes the lift of an elongated object for its centre of mass and
    grasps it again over it (`com_regrasp`; `robust.com_probe` switches it off)."""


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
        make = getattr(self.composition, block)
        return None if make is None else make(self.params, self.lower, self.upper)

    # -- grasping stage ----------------------------------------------------------------------
    def begin(self, q_pregrasp: np.ndarray, dq_grasp: np.ndarray, fingers) -> None:
        """Start the grasping stage from the pregrasp (a new grasp: every block resets)."""
        self.closing = self.composition.closing(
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
        targets: dict[str, np.ndarray] = {}
        status, solve_time, note, held = "", 0.0, "", False
        slipping: tuple[str, ...] = ()
        if self.allocator is not None:
            self.allocator.observe(obs, dt)
            if len(obs.contacts) == 0:
                note = "no contact"
            else:
                try:
                    allocation = self.allocator.allocate(obs, estimate, dt)
                    targets, status = allocation.targets, allocation.status
                    solve_time, slipping = allocation.solve_time_s, allocation.slipping
                    self.last_targets = targets
                except Exception as exc:  # AllocationError, or any failure inside a solver
                    fingers = obs.contacts.fingers
                    targets = {f: t for f, t in self.last_targets.items() if f in fingers}
                    if isinstance(exc, AllocationError):
                        status, note = exc.status or "failed", f"allocator: {exc}"
                    else:
                        status, note = "error", f"allocator: {type(exc).__name__}: {exc}"
                    held = True
        if targets and self.tracker is not None:
            q_cmd = self.tracker.track(obs, targets, self.q_last, dt)
        else:
            q_cmd = self.q_last.copy()
        if self.closing is not None:
            q_cmd = self.closing.keep_closing(q_cmd, set(targets))
        self.q_last = q_cmd.copy()
        ready = estimate.settled and not slipping and not held
        return TickReport(
            q_cmd, targets, estimate.mu, estimate.mass, estimate.gravity_support, status,
            solve_time, held, note, ready, estimate.slipping,
        )

    # -- live tuning ---------------------------------------------------------------------
    def update_params(self, params: ControllerParams) -> None:
        """Use new parameters from the next tick on. Only the blocks that read a changed
        parameter block are rebuilt; each rebuilt block takes over its predecessor's state
        (estimates, integrators, previous targets), so a grasp in progress goes on."""
        changed = params.changed_blocks(self.params)
        self.params = params
        for block in ("estimator", "allocator", "tracker"):
            old = getattr(self, block)
            if old is None or not changed & set(self.composition.reads[block]):
                continue
            new = self._build(block)
            new.adopt_state(old)
            setattr(self, block, new)
