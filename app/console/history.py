"""Rolling time series for the plots, filled from TickRecords (live or replayed)."""

from __future__ import annotations

import numpy as np

from app.console.frame import FORCE_STAGES, normal_forces
from tacdexgrasp.core.types import GRAVITY as GRAVITY_MAGNITUDE
from tacdexgrasp.runtime.tick_record import TickRecord

SERIES = (
    "time", "fn_thumb", "fn_index", "fn_middle", "fn_ring",
    "ft_thumb", "ft_index", "ft_middle", "ft_ring",
    "G_est", "G_true", "mu_est", "mu_true", "solve_ms",
)
"""Columns kept per tick: measured (fn_) and target (ft_) normal forces [N], |G~| and the true
weight [N], mu~ and the true friction, solve time [ms]."""


class History:
    """The last `capacity` ticks of SERIES; NaN estimates are held at their last value."""

    def __init__(self, capacity: int = 450):
        self.capacity = capacity
        self._data = np.zeros((len(SERIES), capacity))
        self._n = 0
        self._last_tick = -1
        self._hold = {"G_est": 0.0, "mu_est": 0.0}
        self.version = 0

    def clear(self) -> None:
        self._n, self._last_tick = 0, -1
        self._hold = {"G_est": 0.0, "mu_est": 0.0}
        self.version += 1

    def append(self, record: TickRecord, params_mu: float, params_mass: float) -> None:
        """Add one tick (ignored if it repeats the last tick number)."""
        if record.tick == self._last_tick:
            return
        if record.tick < self._last_tick:
            self.clear()
        self._last_tick = record.tick
        measured, target = normal_forces(record)
        if record.stage not in FORCE_STAGES:
            target = np.zeros(4)
        g = float(np.linalg.norm(record.gravity_est))
        if not np.isfinite(g):
            g = self._hold["G_est"] or params_mass * GRAVITY_MAGNITUDE
        mu = record.mu_est if np.isfinite(record.mu_est) else (self._hold["mu_est"] or params_mu)
        self._hold.update(G_est=g, mu_est=mu)
        row = np.concatenate(
            [[record.time], measured, target,
             [g, record.mass_true * GRAVITY_MAGNITUDE, mu, record.mu_true,
              record.solve_time_s * 1e3]]
        )
        row = np.nan_to_num(row, nan=0.0, posinf=0.0, neginf=0.0)
        if self._n < self.capacity:
            self._data[:, self._n] = row
            self._n += 1
        else:
            self._data[:, :-1] = self._data[:, 1:]
            self._data[:, -1] = row
        self.version += 1

    def __len__(self) -> int:
        return self._n

    def column(self, name: str) -> np.ndarray:
        return self._data[SERIES.index(name), : self._n].copy()

    def columns(self, *names: str) -> tuple[np.ndarray, ...]:
        """Time first, then the named columns (at least two points: uPlot needs a range)."""
        cols = [self.column("time"), *(self.column(n) for n in names)]
        if self._n == 0:
            return tuple(np.zeros(2) for _ in cols)
        if self._n == 1:
            cols = [np.repeat(c, 2) for c in cols]
            cols[0][1] += 1e-3
        return tuple(cols)
