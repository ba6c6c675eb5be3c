"""Disturbances of a held object: mass added at once or poured in, pushes, and the scenario's
timed events. They act through the simulator's ground truth (`hardware.GroundTruth`), so only
a simulated rig can apply them; on a real rig they are done by hand."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from tacdexgrasp.core.types import GRAVITY
from tacdexgrasp.episode.stages import StageError
from tacdexgrasp.runtime.metrics import MetricsTracker


class Disturbances:
    """One episode's disturbances. truth: the rig's ground truth (None on a real rig);
    metrics: told of every mass change; note: logs an event with the next tick's record."""

    def __init__(self, truth, metrics: MetricsTracker, note: Callable[[str], None]):
        self.truth = truth
        self.metrics = metrics
        self.note = note
        self.pending: list = []
        """The scenario's events not yet run, by time (`scenarios.Event`)."""
        self.pours: list[list[float]] = []
        """[kg still to pour, kg/s] of each pour under way."""

    def require_truth(self, what: str):
        if self.truth is None:
            raise StageError(f"{what}: this rig cannot apply it (no simulator); do it by hand")
        return self.truth

    def add_mass(self, dm: float) -> None:
        """Add `dm` [kg] to the object at once (simulated rigs only)."""
        truth = self.require_truth("add mass")
        truth.add_mass(dm)
        self.metrics.mass_changed(truth.object_mass())
        self.note(f"added {dm * 1000:.0f} g (object now {truth.object_mass() * 1000:.0f} g)")

    def pour(self, dm: float, duration: float) -> None:
        """Add `dm` [kg] gradually over `duration` [s], as rice poured into the cup."""
        if not np.isfinite(dm) or dm <= 0 or not duration > 0:
            raise ValueError(
                f"pour needs a mass > 0 kg and a duration > 0 s, got {dm!r}, {duration!r}"
            )
        self.require_truth("pour")
        self.pours.append([float(dm), float(dm) / float(duration)])
        self.note(f"pouring {dm * 1000:.0f} g over {duration:.1f} s")

    def run_pours(self, dt: float) -> None:
        """Pour what the pours under way add in `dt` [s]."""
        for pour in self.pours:
            step = min(pour[0], pour[1] * dt)
            if step > 0:
                self.truth.add_mass(step)
                pour[0] -= step
        self.pours = [p for p in self.pours if p[0] > 1e-9]
        self.metrics.mass_changed(self.truth.object_mass())

    def push(self, force, duration: float) -> None:
        """Push the object with `force` (3,) [N] for `duration` [s] (simulated rigs only)."""
        self.require_truth("push").push(force, duration)
        self.note(f"push {np.round(force, 3).tolist()} N for {duration:.2f} s")

    def schedule(self, events) -> None:
        """The scenario's events (`scenarios.Event`) to run from now on, by time."""
        self.pending = sorted(events, key=lambda e: e.time)

    def run_due(self, elapsed: float, force_scale: float, by=None) -> None:
        """Run the events due `elapsed` [s] after the lift; a `push_weight` pushes with
        `force_scale` times the object's weight. by: what applies them (its `add_mass`,
        `pour` and `push`: the Episode's own, so that they are what an operator's are;
        None: these)."""
        by = self if by is None else by
        while self.pending and self.pending[0].time <= elapsed:
            event = self.pending.pop(0)
            if event.kind == "add_mass" and event.duration > 0:
                by.pour(float(event.value), event.duration)
            elif event.kind == "add_mass":
                by.add_mass(float(event.value))
            elif event.kind == "push_weight":
                weight = self.require_truth("push").object_mass() * GRAVITY
                force = force_scale * weight * np.asarray(event.value, float)
                by.push(force, event.duration)
            elif event.kind == "push":
                by.push(np.asarray(event.value, float), event.duration)
