"""What a grasping method sees at one tick, and what it reports."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tacdexgrasp.control.tactile_contacts import ContactSet
from tacdexgrasp.core.types import JointState, TactileFrame, WristState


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
    note: why, when held. ready: the method's grip is ready for the motion to go on (its
    estimates have settled and no contact slips); methods that never wait say True.
    slipping: the fingers whose pads the method's own slip detector (the taxel field) saw
    slip this tick; none for methods without one.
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
    ready: bool = True
    slipping: tuple[str, ...] = ()
