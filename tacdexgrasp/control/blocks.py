"""The three blocks of a grasp controller and what passes between them.

Each transport tick: an `Estimator` turns the tactile contacts into estimates (mu~, G~), an
`Allocator` turns the estimates into target forces per finger, a `Tracker` turns the targets
into joint targets. A method (`tacdexgrasp_method.GraspMethod`) composes one of each with a
closing block for the grasping stage; the ablations and baselines are block swaps.

Every block class says what it reads: `reads`, the `ControllerParams` blocks (field names)
its `build(params, lower, upper)` takes (a live change of one of them rebuilds the block),
`lower` / `upper` the joint limits [rad] (None where no tracker needs them).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Protocol

import numpy as np

from tacdexgrasp.control.method import Observation


@dataclass(frozen=True)
class Estimate:
    """The estimator's output: mu~, mass m~ [kg] and the support G~ (3,) [N] (NaN: none);
    settled: whether the estimates have stopped changing (the lift may speed up).

    The improved method's reflex (`slip_reflex`) adds: external_load (3,) [N], the net force
    the contacts must supply beyond G~ (a push; zeros: none); mu_plan, the friction the
    allocation plans with while the friction probe lowers the squeeze (NaN: plan with mu);
    slipping / slip_all: the fingers whose pads show slip this frame, and whether the whole
    grip should tighten (gross slip, a lost contact, a load's onset); pressing: the wrist
    presses down on the object the table holds (`robust.friction_press`): the pads slide on
    purpose, so the allocation's grip floors let go; mu_window: mu~ without what the press
    showed (NaN: the same as mu), the part the plan's share applies to is the press's."""

    mu: float = float("nan")
    mass: float = float("nan")
    gravity_support: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    settled: bool = True
    external_load: np.ndarray = field(default_factory=lambda: np.zeros(3))
    mu_plan: float = float("nan")
    slipping: tuple[str, ...] = ()
    slip_all: bool = False
    pressing: bool = False
    mu_window: float = float("nan")


@dataclass(frozen=True)
class Allocation:
    """Target world forces (3,) [N] per finger, the solver's status and time [s];
    slipping: the fingers whose contacts the allocator saw slip this tick."""

    targets: dict[str, np.ndarray]
    status: str = ""
    solve_time_s: float = 0.0
    slipping: tuple[str, ...] = ()


class Estimator(Protocol):
    reads: ClassVar[tuple[str, ...]]

    @classmethod
    def build(cls, params, lower, upper) -> Estimator:
        """The block with `params` (the blocks named in `reads`)."""

    def reset(self) -> None:
        """Forget every observation (a new grasp)."""

    def adopt_state(self, old) -> None:
        """Take over a predecessor's state (a rebuild after a live parameter change)."""

    def observe(self, obs: Observation) -> Estimate:
        """Take one tick's observation; return the estimates after it."""


class Allocator(Protocol):
    reads: ClassVar[tuple[str, ...]]

    @classmethod
    def build(cls, params, lower, upper) -> Allocator:
        """The block with `params` (the blocks named in `reads`)."""

    def reset(self) -> None:
        """Forget the previous targets (a new grasp)."""

    def adopt_state(self, old) -> None:
        """Take over a predecessor's state (a rebuild after a live parameter change)."""

    def observe(self, obs: Observation, dt: float) -> None:
        """See every transport tick's observation, contacts or not (`dt` [s] since the last)."""

    def allocate(self, obs: Observation, estimate: Estimate, dt: float) -> Allocation:
        """Target forces for the fingers in contact (AllocationError when it cannot)."""


class Tracker(Protocol):
    reads: ClassVar[tuple[str, ...]]

    @classmethod
    def build(cls, params, lower, upper) -> Tracker:
        """The block with `params` (the blocks named in `reads`)."""

    def reset(self) -> None:
        """Forget integrators and references (a new grasp)."""

    def adopt_state(self, old) -> None:
        """Take over a predecessor's state (a rebuild after a live parameter change)."""

    def track(
        self, obs: Observation, targets: dict[str, np.ndarray], q_last: np.ndarray, dt: float
    ) -> np.ndarray:
        """(16,) [rad] joint targets that drive the measured forces to `targets`, from the
        last command `q_last` [rad], `dt` [s] after the previous tick."""


class BlindEstimator:
    """No estimates (methods that do not estimate mu and G)."""

    reads = ()

    @classmethod
    def build(cls, p, lower, upper) -> BlindEstimator:
        return cls()

    def reset(self) -> None:
        return None

    def observe(self, obs: Observation) -> Estimate:
        return Estimate()

    def adopt_state(self, old: BlindEstimator) -> None:
        return None
