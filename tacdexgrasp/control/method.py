"""The interface every grasping method implements, and what one tick reports."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from tacdexgrasp.control.closing import ContactClosing
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.tactile_contacts import ContactSet
from tacdexgrasp.types import JointState, TactileFrame, WristState


@dataclass(frozen=True)
class Observation:
    """What a method sees at one tick: the newest tactile frame, joints, wrist, contacts."""

    frame: TactileFrame
    joints: JointState
    wrist: WristState
    contacts: ContactSet


@dataclass(frozen=True)
class TickReport:
    """A method's output for one tick.

    q_target: (16,) [rad] joint targets. target_forces: per finger in contact, the target
    force on the object (3,) world [N] (methods without force targets give none).
    mu, mass [kg], gravity_support (3,) [N]: the method's estimates (NaN when it has none).
    solver_status, solve_time_s: the allocator's status and time ("" / 0 when not used).
    held: True if the tick could not compute new targets and held the last good ones.
    note: why, when held.
    """

    q_target: np.ndarray
    target_forces: dict[str, np.ndarray] = field(default_factory=dict)
    mu: float = float("nan")
    mass: float = float("nan")
    gravity_support: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    solver_status: str = ""
    solve_time_s: float = 0.0
    held: bool = False
    note: str = ""


class GraspMethod(ABC):
    """A grasping method: the grasping stage (closing) and the transport stage (holding).

    The default closing is the paper's: move only the fingers not yet in contact along
    dq_grasp, n1 steps for the full delta. BODex overrides it with its squeeze pose.
    """

    name: str = ""

    def __init__(self, params: ControllerParams, lower: np.ndarray, upper: np.ndarray):
        self.params = params
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.closing: ContactClosing | None = None

    def begin(self, q_pregrasp: np.ndarray, dq_grasp: np.ndarray, fingers) -> None:
        """Start the grasping stage from the pregrasp."""
        self.closing = ContactClosing(
            q_pregrasp, dq_grasp, fingers, self.params.n1, self.params.closing_overshoot,
            self.lower, self.upper,
        )  # fmt: skip
        self.reset_transport()

    def closing_step(self, obs: Observation) -> TickReport:
        """One step of the grasping stage."""
        if self.closing is None:
            raise RuntimeError("begin() must be called before closing")
        return TickReport(self.closing.step(set(obs.contacts.fingers)))

    @property
    def closing_done(self) -> bool:
        """Whether the grasping stage has finished."""
        return self.closing is not None and self.closing.done

    def reset_transport(self) -> None:
        """Clear the transport-stage state (called by begin); nothing by default."""
        return None

    @abstractmethod
    def transport_step(self, obs: Observation) -> TickReport:
        """One tick of the transport stage."""

    def update_params(self, params: ControllerParams) -> None:
        """Apply new parameters at the next tick (estimates and integrators are kept)."""
        self.params = params
