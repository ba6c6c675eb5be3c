"""Tac3D-like sensor timing, noise and calibration on top of the taxel synthesis.

Facts from the recorded frames in shared/reference/hardware.md: frames arrive 32 ms apart
(median), 26 ms at the 5th and 49 ms at the 95th percentile; the idle resultant noise is
0.5-1.8 mN per axis; the reported resultant differs from the sum of the point forces (normal
ratio median 1.01-1.06, tangential difference median 0.09-0.14 N). The real sensor has a
20 x 20 grid; the paper's 10 x 10 stays the default (`Tac3DConfig(rows=20, cols=20)`).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import mujoco
import numpy as np

from tacdexgrasp.core.types import FINGERS, PadReading, TactileFrame
from tacdexgrasp.sim.tactile import TactileConfig, TactileStream
from tacdexgrasp.sim.variation import PadDraw

TAC3D_GRID = (20, 20)
"""The real sensor's points per pad (400)."""

_Z95 = 1.6448536269514722
"""Standard normal 95th percentile."""


@dataclass(frozen=True)
class Tac3DConfig(TactileConfig):
    """The Tac3D sensor model (the grid and contact fields as TactileConfig).

    rate_hz: median frame rate (1 / 32 ms). interval_p5, interval_p95: 5th and 95th
    percentiles of the frame interval as multiples of its median (26/32, 49/32); intervals
    are drawn from a log-normal split at the median that matches all three. Latency: each
    frame is delivered `latency_frames` median intervals plus `transport_latency` [s] after
    it was sampled: one frame for exposure and the sensor's own processing, plus UDP and the
    SDK's parsing; no published figure, 2 ms chosen (a 10-40 kB frame on a LAN takes well
    under 1 ms, the YAML head and arrays about 1 ms to parse). noise_std [N]: extra white
    noise per taxel on top of each pad's drawn resultant noise (none by default).
    """

    rate_hz: float = 1 / 0.032
    noise_std: float = 0.0
    interval_p5: float = 26 / 32
    interval_p95: float = 49 / 32
    transport_latency: float = 0.002

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0 < self.interval_p5 <= 1 <= self.interval_p95:
            raise ValueError("Tac3DConfig needs 0 < interval_p5 <= 1 <= interval_p95")
        if self.transport_latency < 0:
            raise ValueError("Tac3DConfig.transport_latency must be >= 0 s")

    @property
    def latency(self) -> float:
        """Sampling-to-delivery delay of every frame [s]."""
        return self.latency_frames / self.rate_hz + self.transport_latency


class Tac3DStream(TactileStream):
    """Jittered frame times, a fixed latency, per-pad scale, noise and calibration.

    Each frame's taxels are the synthesized forces times the pad's force scale, plus white
    noise whose sum over the grid has the pad's resultant noise (per-taxel std = resultant
    std / sqrt(rows * cols)); its `resultant_force` is the pad's calibration applied to the
    sum of its taxels, which is what `PadReading.resultant` returns.
    """

    def __init__(self, model: mujoco.MjModel, config: Tac3DConfig, pads: PadDraw, seed: int = 0):
        super().__init__(model, config, seed=seed)
        self._rng = np.random.default_rng([int(seed), 2])
        self._pads = pads
        n = config.rows * config.cols
        self._taxel_noise = np.sqrt(pads.resultant_noise**2 / n + config.noise_std**2)
        self._noise_scale = self._taxel_noise.reshape(-1, 1, 1, 1)
        self._force_scale = np.asarray(pads.force_scale, float).reshape(-1, 1, 1, 1)
        self._calibration = pads.calibration()
        self._median = 1.0 / config.rate_hz
        self._sigma_low = np.log(1.0 / config.interval_p5) / _Z95
        self._sigma_high = np.log(config.interval_p95) / _Z95
        self._in_flight: deque[tuple[float, TactileFrame]] = deque()
        self._next_event = 0.0

    def draw_interval(self) -> float:
        """Time to the next frame [s] (split log-normal around the median)."""
        z = self._rng.standard_normal()
        return self._median * float(np.exp(z * (self._sigma_low if z < 0 else self._sigma_high)))

    def due(self, time: float) -> bool:
        """Whether a frame is to be sampled or delivered at time `time` [s]."""
        return time + 1e-9 >= self._next_event

    def sample(self, model, data) -> None:
        """Sample the pads if a frame is due; deliver the frames whose latency has passed."""
        now = float(data.time)
        if now + 1e-9 >= self.next_sample_time:
            self.next_sample_time += self.draw_interval()
            if self.next_sample_time < now:
                self.next_sample_time = now + self.draw_interval()
            self._capture(model, data, now)
        while self._in_flight and self._in_flight[0][0] <= now + 1e-9:
            frame = self._in_flight.popleft()[1]
            if self._rng.random() >= self.config.dropout:
                self._latest = frame
        pending = self._in_flight[0][0] if self._in_flight else np.inf
        self._next_event = min(self.next_sample_time, pending)

    def _capture(self, model, data, now: float) -> None:
        taxels, normals = self.synth.taxel_forces(model, data)
        cfg = self.config
        # all pads at once, (pad, row, col, xyz): the same numbers as pad by pad (the noise
        # of one normal(0, sigma_k) draw per pad in order: sigma times a standard normal,
        # normal's + 0 changes no sum)
        taxels *= self._force_scale
        noise = self._rng.standard_normal((len(FINGERS), cfg.rows, cfg.cols, 3))
        noise *= self._noise_scale
        taxels += noise
        totals = np.add.reduce(taxels.reshape(len(FINGERS), -1, 3), axis=1)  # .sum(axis=1)
        positions, calibration = self.synth.positions, self._calibration
        pads = {
            finger: PadReading(
                finger, taxels[k], positions, normals[k], calibration[k] @ totals[k]
            )
            for k, finger in enumerate(FINGERS)
        }
        self._sequence += 1
        frame = TactileFrame(now, self._sequence, pads)
        self._in_flight.append((now + self.config.latency, frame))

    def reset(self) -> None:
        super().reset()
        self._in_flight.clear()
        self._next_event = 0.0
