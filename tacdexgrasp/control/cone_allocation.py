"""The paper's allocator: target forces from the friction-cone program with tactile bounds.

Each tick it builds an `AllocationProblem` from the contacts (cone mu = friction_margin * mu~,
the tactile lower bound gamma_low_i = |f_t,i| / mu, the previous targets for smoothness) and
solves it exactly (SOCP, Clarabel) or with the linearised cone (pyramid QP).
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.control.allocation import AllocationProblem, tighten_lower_bounds
from tacdexgrasp.control.blocks import Allocation, Estimate
from tacdexgrasp.control.method import Observation
from tacdexgrasp.control.params import AllocatorParams, ControllerParams
from tacdexgrasp.control.pyramid import PyramidAllocator
from tacdexgrasp.control.socp import SocpAllocator

_NO_FORCE = np.zeros(3)
"""(3,) [N] the previous target of a finger that had none."""


class ConeAllocation:
    """Allocator block: min ||sum f - G~||^2 + beta1 ||f - f_prev||^2 + beta2 ||f||^2 in cones."""

    reads = ("allocator",)

    @classmethod
    def build(cls, p: ControllerParams, lower, upper) -> ConeAllocation:
        return cls(p.allocator)

    def __init__(self, params: AllocatorParams) -> None:
        self.params = params
        self.solver = SocpAllocator() if params.solver == "socp" else PyramidAllocator()
        self.reset()

    def reset(self) -> None:
        self.f_prev: dict[str, np.ndarray] = {}
        """Previous targets per finger, world frame [N] (tangent bases change between ticks)."""

    def adopt_state(self, old: ConeAllocation) -> None:
        self.f_prev = dict(old.f_prev)

    def observe(self, obs: Observation, dt: float) -> None:
        return None

    def allocate(self, obs: Observation, estimate: Estimate, dt: float) -> Allocation:
        p = self.params
        contacts = obs.contacts.contacts
        mu = p.friction_margin * estimate.mu
        cset = obs.contacts
        # B^T f per contact, as each Contact.force_local computes it (a stacked matmul), and
        # its tangential magnitude |f_t| [N] (Contact.tangential_magnitude)
        local = (cset.bases.transpose(0, 2, 1) @ cset.forces_world[:, :, None])[:, :, 0]
        gamma_low = tighten_lower_bounds(
            np.hypot(local[:, 1], local[:, 2]), mu, p.gamma_up, p.gamma_low
        )
        held = np.array([self.f_prev.get(c.finger, _NO_FORCE) for c in contacts], float)
        f_prev = (cset.bases.transpose(0, 2, 1) @ held.reshape(-1, 3)[:, :, None])[:, :, 0]
        problem = AllocationProblem.from_contacts(  # the contact set: its stacked bases
            cset, mu, estimate.gravity_support, f_prev, gamma_low, p.gamma_up, p.beta1,
            p.beta2,
        )
        solution = self.solver.solve(problem)
        targets = {c.finger: solution.forces_world[i] for i, c in enumerate(contacts)}
        self.f_prev = dict(targets)
        return Allocation(targets, solution.status, solution.total_time_s)
