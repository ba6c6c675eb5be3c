"""The LEAP hand's Dynamixel bus: goal writes and state reads in cycles, each with a latency.

The host's bus loop runs `rate_hz` cycles a second. At a cycle's start it sends the newest
goal the controller has commanded since the last cycle (a sync write), which the servos hold
`write_latency` later, and it samples the servos' state (a sync read of position, velocity
and current), which the host has `read_latency` later. So a command takes effect at the next
cycle plus the write latency, and the controller's joint state is the last read: between
`read_latency` and one period plus `read_latency` old.

Default latencies, from the bus facts in shared/reference/hardware.md (Protocol 2.0 at
4 Mbaud, 10 bits a byte, 16 servos):

- write: a sync write of 16 goal positions is 94 bytes = 0.24 ms on the wire, plus one USB
  frame (1 ms) from the host: 1.2 ms;
- read: a sync read is a 30-byte instruction and 16 status packets of 21 bytes (366 bytes =
  0.92 ms), each servo answering after its return delay time (250 us, the default the
  maintainers suggest lowering) = 4 ms, plus the USB latency timer at 1 ms (the stock 16 ms
  would not allow 100 Hz): 5.9 ms.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tacdexgrasp.core.types import JointState

_WIRE_BYTE = 10 / 4_000_000
"""Seconds per byte on the 4 Mbaud bus."""

WRITE_LATENCY = 94 * _WIRE_BYTE + 1e-3
"""Sync write of 16 goal positions plus one USB frame [s]."""

READ_LATENCY = (30 + 16 * 21) * _WIRE_BYTE + 16 * 250e-6 + 1e-3
"""Sync read of 16 x 10 bytes, 16 return delays of 250 us, USB latency timer 1 ms [s]."""

EVENT_TOLERANCE = 1e-9
"""Tolerance on event times [s] (physics time accumulates 1 ms steps): an event at time e is
due at t when t + EVENT_TOLERANCE >= e."""
_EPS = EVENT_TOLERANCE


@dataclass(frozen=True)
class BusConfig:
    """rate_hz: bus cycles a second (the issue's 100 Hz; users report 30-90 Hz from Python,
    about 60 Hz under ROS 2); write_latency, read_latency [s]: see the module doc."""

    rate_hz: float = 100.0
    write_latency: float = WRITE_LATENCY
    read_latency: float = READ_LATENCY

    def __post_init__(self) -> None:
        if not 0 < self.rate_hz <= 1000:
            raise ValueError(f"BusConfig.rate_hz must be in (0, 1000] Hz, got {self.rate_hz!r}")
        if self.write_latency < 0 or self.read_latency < 0:
            raise ValueError("BusConfig latencies must be >= 0 s")
        if self.write_latency + self.read_latency > self.period + _EPS:
            raise ValueError(
                f"a write ({self.write_latency * 1e3:.1f} ms) and a read "
                f"({self.read_latency * 1e3:.1f} ms) must fit in one bus cycle "
                f"({self.period * 1e3:.1f} ms at {self.rate_hz:g} Hz): lower rate_hz"
            )

    @property
    def period(self) -> float:
        """Bus cycle [s]."""
        return 1.0 / self.rate_hz


class DynamixelBus:
    """Cycles of one write and one read between the host and the servos.

    apply(goal): called when a written goal reaches the servos (encoder-frame angles [rad]).
    sample(stamp): the servos' registers now, in any cheap raw form (at each cycle's start);
    decode(stamp, raw): that sample as the JointState the host reads (only when read).
    The rig calls `service(t)` whenever `t >= next_event`.
    """

    def __init__(
        self,
        config: BusConfig,
        apply: Callable[[np.ndarray], None],
        sample: Callable[[], object],
        decode: Callable[[float, object], JointState],
        t0: float = 0.0,
    ):
        self.config = config
        self._apply = apply
        self._sample = sample
        self._decode = decode
        self._cycle = int(np.floor(t0 * config.rate_hz + _EPS)) + 1
        self._host_goal: np.ndarray | None = None
        self._writes: deque[tuple[float, np.ndarray]] = deque()
        self._reads: deque[tuple[float, float, object]] = deque()
        self._latest = (t0, sample())
        self._decoded: JointState | None = None
        self.next_event = self._cycle_time()

    @property
    def latest(self) -> JointState:
        """The last read the host has (stamped when the servos were sampled)."""
        if self._decoded is None:
            self._decoded = self._decode(*self._latest)
        return self._decoded

    def _cycle_time(self) -> float:
        return self._cycle * self.config.period

    def command(self, goal: np.ndarray) -> None:
        """The host's newest goal (encoder-frame angles [rad]), sent at the next cycle."""
        self._host_goal = np.array(goal, float)

    def reset(self, t: float) -> None:
        """Drop what is in flight and read the servos now (scene setup)."""
        self._host_goal = None
        self._writes.clear()
        self._reads.clear()
        self._latest = (t, self._sample())
        self._decoded = None

    def service(self, t: float) -> None:
        """Run the bus events due at time t [s]."""
        cfg = self.config
        due = t + _EPS
        start = self._cycle_time()
        while start <= due:
            if self._host_goal is not None:
                self._writes.append((start + cfg.write_latency, self._host_goal))
                self._host_goal = None
            self._reads.append((start + cfg.read_latency, start, self._sample()))
            self._cycle += 1
            start = self._cycle_time()
        writes, reads = self._writes, self._reads
        while writes and writes[0][0] <= due:
            self._apply(writes.popleft()[1])
        while reads and reads[0][0] <= due:
            self._latest = reads.popleft()[1:]
            self._decoded = None
        self.next_event = min(
            start,
            writes[0][0] if writes else np.inf,
            reads[0][0] if reads else np.inf,
        )
