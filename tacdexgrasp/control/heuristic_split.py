"""The w/o SOCP ablation's allocator: the paper's fixed split of the estimated weight.

The thumb applies eta G~ / (2 mu~) and the other n - 1 fingers share eta G~ / (2 (n-1) mu~)
each, along their normals (eta = heuristic_eta). With the thumb out of contact, the n fingers
get eta G~ / (2 n mu~) each. Every normal force is capped at gamma_up.
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.control.blocks import Allocation, Estimate
from tacdexgrasp.control.method import Observation
from tacdexgrasp.control.params import AllocatorParams, ControllerParams


class HeuristicSplit:
    """Allocator block of the w/o SOCP ablation (see module doc)."""

    reads = ("allocator",)

    @classmethod
    def build(cls, p: ControllerParams, lower, upper) -> HeuristicSplit:
        return cls(p.allocator)

    def __init__(self, params: AllocatorParams) -> None:
        self.params = params

    def reset(self) -> None:
        return None

    def adopt_state(self, old) -> None:
        return None

    def observe(self, obs: Observation, dt: float) -> None:
        return None

    def allocate(self, obs: Observation, estimate: Estimate, dt: float) -> Allocation:
        contacts = obs.contacts.contacts
        eta, mu, n = self.params.heuristic_eta, estimate.mu, len(contacts)
        G = float(np.linalg.norm(estimate.gravity_support))
        thumb_in = any(c.finger == "thumb" for c in contacts)
        targets = {}
        for c in contacts:
            if c.finger == "thumb":
                fn = eta * G / (2 * mu)
            elif thumb_in:
                fn = eta * G / (2 * max(n - 1, 1) * mu)
            else:
                fn = eta * G / (2 * n * mu)
            targets[c.finger] = min(fn, self.params.gamma_up) * c.normal
        return Allocation(targets, "heuristic", 0.0)
