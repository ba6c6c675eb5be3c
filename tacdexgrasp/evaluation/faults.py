"""Fault injection for the fault bench: a wrapper around any rig's sensors (and, for
`solver_failure`, the method's allocator), and the runner that drives an episode with it.

Faults (`FAULTS`), each from `onset` seconds after the transport starts (`DEFAULT_ONSET`: the
object is up and being carried; `solver_failure` always from the start of the transport, for
the whole of it):

- `dead_pad:F`: pad F reads exactly zero (taxels, resultant; no normal);
- `nan_pad:F`: pad F reads NaN;
- `dropout50:F`, `dropout100:F`: pad F is missing from half of the frames (drawn per frame,
  seeded) or from all of them;
- `noise5x`: every pad's taxel noise is five times its floor (white noise of sqrt(24) times
  the floor is added; the floor is measured per pad from the frames before the onset);
- `latency3x`: every frame reaches the controller three times as old as the rig delivers it;
- `no_frames`: the sensors stop: the newest frame stays the last one before the onset;
- `solver_failure`: the allocator raises (a RuntimeError, not an AllocationError) on every
  call.

A pad fault without a finger applies to `DEFAULT_FINGER`. `FaultyRig` forwards everything
else to the rig it wraps, and counts every joint command with a non-finite value that reaches
the hand (`nonfinite_commands`: it must stay 0).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from tacdexgrasp.control.sensor_health import noise_sigma
from tacdexgrasp.core.types import FINGERS, PadReading, TactileFrame

PAD_FAULTS = ("dead_pad", "nan_pad", "dropout50", "dropout100")
"""Faults of one pad (`NAME:finger`)."""

FRAME_FAULTS = ("noise5x", "latency3x", "no_frames", "solver_failure")
"""Faults of every pad, of the frame stream or of the solver."""

FAULTS = PAD_FAULTS + FRAME_FAULTS
"""Every fault the injector knows."""

DEFAULT_FINGER = "index"
"""The pad a pad fault hits when no finger is given."""

DEFAULT_ONSET = 5.0
"""[s] after the transport starts: the lift (4 s) is over and the object is carried."""

EXPECTED_KINDS = {
    "dead_pad": ("dead_pad",),
    "nan_pad": ("non_finite",),
    "dropout50": ("dropout",),
    "dropout100": ("dropout",),
    "noise5x": ("noise",),
    "latency3x": ("latency",),
    "no_frames": ("stale_frame",),
    "solver_failure": ("solver",),
}
"""The fault kinds (`control.sensor_health`, the Episode's) that report each injected fault."""


@dataclass(frozen=True)
class FaultSpec:
    """One injected fault: name (FAULTS), finger (pad faults only), onset [s] after the
    transport starts (None: the fault's default)."""

    name: str
    finger: str = ""
    onset: float | None = None

    def __post_init__(self) -> None:
        if self.name not in FAULTS:
            raise ValueError(f"fault: unknown name {self.name!r}; valid: {', '.join(FAULTS)}")
        if self.name in PAD_FAULTS:
            if not self.finger:
                object.__setattr__(self, "finger", DEFAULT_FINGER)
            if self.finger not in FINGERS:
                raise ValueError(
                    f"fault {self.name}: unknown finger {self.finger!r}; valid: "
                    f"{', '.join(FINGERS)}"
                )
        elif self.finger:
            raise ValueError(f"fault {self.name}: takes no finger (it hits every pad)")
        if self.onset is not None and not (np.isfinite(self.onset) and self.onset >= 0):
            raise ValueError(f"fault {self.name}: onset must be >= 0 s, got {self.onset!r}")

    @classmethod
    def parse(cls, text: str, onset: float | None = None) -> FaultSpec:
        """'NAME' or 'NAME:finger' (ValueError names the valid ones)."""
        name, _, finger = str(text).strip().partition(":")
        return cls(name, finger, onset)

    @property
    def label(self) -> str:
        """'dead_pad:index', 'noise5x'."""
        return f"{self.name}:{self.finger}" if self.finger else self.name

    @property
    def start(self) -> float:
        """[s] after the transport starts."""
        if self.name == "solver_failure":
            return 0.0 if self.onset is None else self.onset
        return DEFAULT_ONSET if self.onset is None else self.onset


class InjectedSolverFailure(RuntimeError):
    """What the `solver_failure` allocator raises."""


class FaultInjector:
    """Applies `specs` to tactile frames once armed (`arm(t0)`, t0 the rig time [s] at which
    the transport started). seed: the dropout draws and the noise."""

    def __init__(self, specs, seed: int = 0):
        self.specs = tuple(specs)
        self.t0: float | None = None
        self.seed = int(seed)
        self._floors: dict[str, list[float]] = {f: [] for f in FINGERS}
        self._previous: dict[str, np.ndarray] = {}
        self._arrivals: deque[tuple[float, float, TactileFrame]] = deque(maxlen=64)
        self._delivered: TactileFrame | None = None
        self._frozen: TactileFrame | None = None
        self._cache: tuple[int, int, TactileFrame | None] | None = None
        self.faulted_frames = 0

    def arm(self, t0: float) -> None:
        """Count the onsets from rig time t0 [s] (the start of the transport)."""
        if self.t0 is None:
            self.t0 = float(t0)

    def active(self, spec: FaultSpec, now: float) -> bool:
        """Whether `spec` acts at rig time `now` [s]."""
        return self.t0 is not None and now >= self.t0 + spec.start - 1e-9

    def any_active(self, name: str, now: float) -> bool:
        return any(s.name == name and self.active(s, now) for s in self.specs)

    def frame(self, inner: TactileFrame | None, now: float) -> TactileFrame | None:
        """The frame the controller gets at rig time `now` [s] for the rig's newest `inner`."""
        if inner is not None and (self._cache is None or self._cache[0] != inner.sequence):
            self._observe(inner, now)
        key = -1 if inner is None else inner.sequence
        step = int(np.floor(now * 1e4))
        if self._cache is not None and self._cache[0] == key and self._cache[1] == step:
            return self._cache[2]
        out = self._apply(inner, now)
        self._cache = (key, step, out)
        return out

    def _observe(self, inner: TactileFrame, now: float) -> None:
        """A new frame from the rig: its arrival (for the latency) and, before any fault, the
        pads' noise floors."""
        self._arrivals.append((now, max(now - inner.stamp, 0.0), inner))
        if self.t0 is not None and any(self.active(s, now) for s in self.specs):
            return
        self._frozen = inner
        for finger, pad in inner.pads.items():
            prev = self._previous.get(finger)
            taxels = np.asarray(pad.taxel_forces, float)
            if prev is not None and prev.shape == taxels.shape and np.all(np.isfinite(taxels)):
                self._floors[finger].append(noise_sigma(taxels, prev))
            self._previous[finger] = taxels

    def floor(self, finger: str) -> float:
        """The pad's measured noise floor per taxel [N] (1 mN before any measurement)."""
        values = self._floors.get(finger) or []
        return float(np.median(values[-60:])) if values else 1e-3

    def _apply(self, inner: TactileFrame | None, now: float) -> TactileFrame | None:
        if not any(self.active(s, now) for s in self.specs if s.name != "solver_failure"):
            return inner
        self.faulted_frames += 1
        if self.any_active("no_frames", now):
            return self._frozen
        frame = inner
        if self.any_active("latency3x", now):
            frame = self._delayed(now)
        if frame is None:
            return None
        pads = dict(frame.pads)
        for spec in self.specs:
            if spec.name not in PAD_FAULTS or not self.active(spec, now):
                continue
            pad = pads.get(spec.finger)
            if spec.name == "dropout100" or (
                spec.name == "dropout50" and self._draw(frame.sequence, spec.finger) < 0.5
            ):
                pads.pop(spec.finger, None)
            elif pad is not None and spec.name == "dead_pad":
                pads[spec.finger] = _filled(pad, 0.0)
            elif pad is not None and spec.name == "nan_pad":
                pads[spec.finger] = _filled(pad, np.nan)
        if self.any_active("noise5x", now):
            for finger, pad in list(pads.items()):
                pads[finger] = self._noisy(pad, frame.sequence)
        return TactileFrame(frame.stamp, frame.sequence, pads)

    def _delayed(self, now: float) -> TactileFrame | None:
        """The newest frame that has waited twice its own age since it arrived."""
        for arrived, age, frame in reversed(self._arrivals):
            if now >= arrived + 2.0 * age - 1e-9:
                self._delivered = frame
                return frame
        return self._delivered

    def _draw(self, sequence: int, finger: str) -> float:
        """A uniform draw fixed by (seed, frame, finger)."""
        rng = np.random.default_rng([self.seed, int(sequence), FINGERS.index(finger)])
        return float(rng.random())

    def _noisy(self, pad: PadReading, sequence: int) -> PadReading:
        rng = np.random.default_rng([self.seed, int(sequence), FINGERS.index(pad.finger), 5])
        std = np.sqrt(24.0) * self.floor(pad.finger)
        noise = rng.normal(0.0, std, pad.taxel_forces.shape)
        resultant = pad.resultant_force
        if resultant is not None:
            resultant = resultant + noise.reshape(-1, 3).sum(axis=0)
        return replace(pad, taxel_forces=pad.taxel_forces + noise, resultant_force=resultant)


def _filled(pad: PadReading, value: float) -> PadReading:
    """`pad` with every force at `value` (and no normal)."""
    taxels = np.full_like(np.asarray(pad.taxel_forces, float), value)
    resultant = None if pad.resultant_force is None else np.full(3, value)
    normal = None if np.isfinite(value) else np.full(3, value)
    return replace(pad, taxel_forces=taxels, resultant_force=resultant, normal=normal)


class FaultySensors:
    """The wrapped rig's sensors as the injector changes them (hardware.TactileSensors)."""

    def __init__(self, rig: FaultyRig):
        self._rig = rig

    def latest(self) -> TactileFrame | None:
        rig = self._rig
        return rig.injector.frame(rig.inner.sensors.latest(), rig.inner.time)

    def __getattr__(self, name):
        return getattr(self._rig.inner.sensors, name)


class CountingHand:
    """The wrapped rig's hand, counting the commands with a non-finite value that reach it."""

    def __init__(self, hand):
        self._hand = hand
        self.nonfinite_commands = 0
        self.commands = 0

    def command(self, q_target) -> bool:
        self.commands += 1
        if not np.all(np.isfinite(np.asarray(q_target, float))):
            self.nonfinite_commands += 1
        return self._hand.command(q_target)

    def __getattr__(self, name):
        return getattr(self._hand, name)


class FaultyRig:
    """`inner` (any hardware.Rig) with its frames passed through `injector`; everything else
    is the inner rig's."""

    def __init__(self, inner, injector: FaultInjector):
        self.inner = inner
        self.injector = injector
        self.sensors = FaultySensors(self)
        self.hand = CountingHand(inner.hand)

    def wait_for_frame(self) -> TactileFrame | None:
        self.inner.wait_for_frame()
        return self.sensors.latest()

    def __getattr__(self, name):
        return getattr(self.inner, name)


class FailingAllocator:
    """An allocator that raises InjectedSolverFailure once its fault is active."""

    def __init__(self, inner, injector: FaultInjector, rig):
        self._inner = inner
        self._injector = injector
        self._rig = rig
        self.failures = 0

    def allocate(self, obs, estimate, dt):
        if self._injector.any_active("solver_failure", self._rig.time):
            self.failures += 1
            raise InjectedSolverFailure("injected solver failure")
        return self._inner.allocate(obs, estimate, dt)

    def __getattr__(self, name):
        return getattr(self._inner, name)


def parse_faults(texts, onset: float | None = None) -> tuple[FaultSpec, ...]:
    """FaultSpecs from 'NAME[:finger]' texts (ValueError names the valid ones)."""
    return tuple(FaultSpec.parse(t, onset) for t in texts)


def faulty_episode(config, specs, rig=None, on_tick=None, seed: int | None = None):
    """An Episode on `rig` (None: the one `config` names) with `specs` injected, and the
    callback to run it with (`episode.run(on_tick=...)`): it arms the injector when the
    transport starts (the onsets count from there) and passes each TickRecord on to
    `on_tick`. The injector is `episode.rig.injector`. seed: the injector's draws (None: the
    episode's seed)."""
    from tacdexgrasp.episode import Episode
    from tacdexgrasp.runtime.rigs import build_rig

    if rig is None:
        rig = build_rig(
            config.rig, config.object, config.seed, config.vary_object, config.servo,
            config.tactile,
        )
    injector = FaultInjector(specs, config.seed if seed is None else seed)
    faulty = FaultyRig(rig, injector)
    episode = Episode(config, rig=faulty)
    if any(s.name == "solver_failure" for s in specs) and episode.method.allocator is not None:
        episode.method.allocator = FailingAllocator(episode.method.allocator, injector, faulty)

    def tick(record) -> None:
        started = episode.transport_started  # None through the improved method's press
        if record.stage == "transport" and injector.t0 is None and started is not None:
            injector.arm(started)
        if on_tick is not None:
            on_tick(record)

    return episode, tick


def run_with_faults(config, specs, rig=None, on_tick=None, seed: int | None = None):
    """Run a whole episode with `specs` injected (see `faulty_episode`); returns (result,
    report): report holds the faults injected, the onset of each [s after the transport
    started], whether each was reported by the episode, and the non-finite commands that
    reached the hand (must be 0)."""
    episode, tick = faulty_episode(config, specs, rig, on_tick, seed)
    result = episode.run(on_tick=tick)
    return result, fault_report(result, specs, episode.rig.injector, episode.rig.hand)


def fault_report(result, specs, injector: FaultInjector, hand: CountingHand) -> dict:
    """What was injected and what the episode reported (JSON-ready)."""
    kinds = sorted({f["kind"] for f in result.faults})
    reported = {}
    for spec in specs:
        want = EXPECTED_KINDS[spec.name]
        reported[spec.label] = any(
            f["kind"] in want and (not spec.finger or f["finger"] == spec.finger)
            for f in result.faults
        )
    return {
        "injected": [s.label for s in specs],
        "onset_s": {s.label: s.start for s in specs},
        "armed": injector.t0 is not None,
        "reported": reported,
        "reported_kinds": kinds,
        "nonfinite_commands": hand.nonfinite_commands,
        "commands": hand.commands,
    }
