"""When the console's next tick is due, and the rates the loop reports.

`Pacing` paces the simulation to real time x speed: it keeps an anchor (a wall time [s] and
the episode time [s] then) and says how long until the next tick; pause, single steps and
the hold until the first viewer stop it. `Rates` keeps the wall times of recent ticks and
frames for the status line (real-time factor, control and render rates).
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np

MAX_LAG = 0.25
"""Wall seconds the simulation may fall behind before the pacing stops trying to catch up."""


class Pacing:
    """speed: simulated seconds per wall second (0 = as fast as possible); paused: ticks wait
    for single steps (`pending_steps`); held_for_viewer: nothing runs until `release()`."""

    def __init__(self, speed: float = 1.0, paused: bool = False, held_for_viewer: bool = False):
        self.speed = float(speed)
        self.paused = bool(paused)
        self.pending_steps = 0
        self.held_for_viewer = bool(held_for_viewer)
        self.released_at: float | None = None  # episode time [s] when the first viewer came
        self._anchor_next = False
        self.anchor(0.0)

    def anchor(self, sim_time: float) -> None:
        """Pace from now on as if `sim_time` [s] were now."""
        self._anchor_wall = time.perf_counter()
        self._anchor_sim = float(sim_time)

    def set_paused(self, paused: bool, sim_time: float) -> None:
        self.paused = bool(paused)
        if not self.paused:
            self.pending_steps = 0
        self.anchor(sim_time)

    def set_speed(self, speed: float, sim_time: float) -> None:
        self.speed = float(speed)
        self.anchor(sim_time)

    def release(self, sim_time: float) -> None:
        """A viewer came: start at the next `due()` if the simulation was held for one."""
        if self.held_for_viewer:
            self.held_for_viewer = False
            self.released_at = sim_time
            self._anchor_next = True

    def due(self, now: float, sim_time: float, blocked: bool = False) -> float:
        """Seconds until the next tick is due (<= 0: now; inf: paused, held for a viewer, or
        `blocked` (an exclusive job holds the episode))."""
        if self.held_for_viewer or blocked:
            return np.inf
        if self._anchor_next:
            self._anchor_next = False
            self.anchor(sim_time)
        if self.paused:
            return 0.0 if self.pending_steps > 0 else np.inf
        if self.speed <= 0:
            return 0.0
        due = self._anchor_wall + (sim_time - self._anchor_sim) / self.speed
        if now - due > MAX_LAG:
            self.anchor(sim_time)
            return 0.0
        return due - now

    def took_tick(self) -> None:
        """A due tick ran: while paused it used up one single step."""
        if self.paused:
            self.pending_steps -= 1


class Rates:
    """Wall times [perf_counter s] of the last ticks (with their episode times) and frames."""

    def __init__(self, size: int = 120):
        self.ticks: deque[tuple[float, float]] = deque(maxlen=size)
        self.renders: deque[float] = deque(maxlen=size)

    def tick(self, wall: float, sim_time: float) -> None:
        self.ticks.append((wall, sim_time))

    def render(self, wall: float) -> None:
        self.renders.append(wall)

    def new_episode(self) -> None:
        """Forget the ticks: rates must not mix two episodes' clocks."""
        self.ticks.clear()

    @property
    def rtf(self) -> float:
        """Simulated / wall seconds over the last wall second."""
        recent = _last_second(self.ticks)
        if len(recent) < 2 or recent[-1][0] <= recent[0][0]:
            return 0.0
        return (recent[-1][1] - recent[0][1]) / (recent[-1][0] - recent[0][0])

    @property
    def control_hz(self) -> float:
        return _rate(self.ticks)

    @property
    def render_hz(self) -> float:
        return _rate([(t, 0.0) for t in self.renders])


def _last_second(samples) -> list[tuple[float, float]]:
    s = list(samples)
    if len(s) < 2:
        return s
    return [x for x in s if x[0] >= s[-1][0] - 1.0]


def _rate(samples) -> float:
    """Events per second over the last second of (wall, _) samples."""
    recent = _last_second(samples)
    if len(recent) < 2:
        return 0.0
    span = recent[-1][0] - recent[0][0]
    return (len(recent) - 1) / span if span > 0 else 0.0
