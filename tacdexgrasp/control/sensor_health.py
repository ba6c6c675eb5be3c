"""Sensor health: every tactile frame is checked before the controller sees it.

The Episode runs `SensorHealth.check` on each frame. It finds

- **stale frames**: older than `max_frame_age` by their timestamp (rig clock), stamped before
  the last frame used, or none at all after the first (`stale_frame`); a frame that is not
  stale but old on average is reported as `latency` and still used;
- **non-finite values** in a pad's taxels, resultant or normal (`non_finite`);
- **dead pads**: a pad that has shown noise and then reads exactly zero on every taxel for
  `flatline_frames` frames (a live sensor always shows its noise), or that reads less than
  `dead_force` while its finger's joints press: the joint targets beyond the measured angles
  in the closing direction, each less the lag a free joint may show
  (`dead_tracking_error`), by more than `dead_deflection` in total, the finger still
  (`dead_pad`); until it is found, exact zeros from a pad that has shown noise are
  bridged by its last reading;
- **dropouts**: a pad missing from `max_consecutive_missing` frames in a row, or from
  `max_dropouts` of the last `dropout_window` frames (`dropout`); until then a missing pad's
  last reading stands in for it, for at most `max_pad_gap`;
- **noise** far above the sensor's own floor: the per-taxel noise, estimated from the
  frame-to-frame differences (robust: median absolute deviation over all taxels), above
  `noise_factor` times the floor the pad showed over its first `noise_baseline_frames`
  frames (`noise`).

A pad found faulty stays faulty for the episode (latched) and is removed from the frame the
controller uses; the controller then holds with the fingers left. Stale frames are never
given to the controller (`HealthCheck.usable` is None): the Episode holds the last joint
command and, after `set_down_after` without a good frame, lowers the object to the table.
"""

from __future__ import annotations

import math
from bisect import bisect_left, insort
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from tacdexgrasp.core.types import FINGERS, PadReading, TactileFrame
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS

FAULT_KINDS = ("stale_frame", "latency", "non_finite", "dead_pad", "dropout", "noise")
"""What `SensorHealth` detects; the Episode adds `solver` (allocator failures), `command`
(a non-finite joint command, refused), `rig` (a hardware fault) and `set_down`."""

PAD_FAULT_KINDS = ("non_finite", "dead_pad", "dropout", "noise")
"""The kinds that take one pad out of use."""


@dataclass(frozen=True)
class SensorHealthParams:
    """Thresholds of the sensor checks (see the module doc). Times in s, forces in N, joint
    angles in rad, counts in frames."""

    max_frame_age: float = 0.25
    latency_warning: float = 0.08
    latency_window: int = 10
    set_down_after: float = 0.5
    max_pad_gap: float = 0.1
    max_consecutive_missing: int = 3
    dropout_window: int = 30
    max_dropouts: int = 6
    flatline_frames: int = 5
    dead_force: float = 0.05
    dead_deflection: float = 0.06
    dead_tracking_error: float = 0.025
    """[rad] how far a free joint may rest short of its target, left out of each joint's
    press: the gear's static friction over the servo's P gain (0.023 N*m / 2.12 N*m/rad =
    0.011 rad for a flexion joint, 0.015 for a side joint at 0.75x gain), about doubled for
    the spread between servos and the links' own weight. Without it, a finger that closes
    through free space in a bent posture sums four such lags past `dead_deflection` and its
    live pad is taken out of use before it ever touches the object."""
    dead_speed: float = 0.1
    dead_frames: int = 5
    noise_baseline_frames: int = 20
    noise_floor_min: float = 5e-5
    noise_factor: float = 3.0
    noise_window: int = 15
    min_healthy_pads: int = 2
    """A frame with fewer healthy pads of the grasp than this is no good frame."""
    stand_in: bool = True
    """A faulty pad's last reading in contact (at most `stand_in_age` before the fault) stands
    in for it: its finger holds its command, so its force stays about the same, and the
    allocation and the estimates go on counting the load it carries."""
    stand_in_age: float = 1.0
    solver_timeout: float = 1.0
    """How long the allocator may fail in a row while the object is held before the Episode
    sets it down [s]."""

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if name == "stand_in":
                if not isinstance(value, bool):
                    raise ValueError(f"SensorHealthParams.stand_in: must be a bool, got {value!r}")
            elif isinstance(value, bool) or not np.isfinite(value) or value < 0:
                raise ValueError(f"SensorHealthParams.{name}: must be a number >= 0, got {value!r}")


@dataclass
class Fault:
    """One detected fault: kind (FAULT_KINDS or the Episode's), finger ("" for the whole
    frame), time [s] of the rig clock when first seen, detail (plain words), ticks: how many
    ticks it has been active."""

    kind: str
    finger: str
    time: float
    detail: str
    ticks: int = 1

    @property
    def text(self) -> str:
        """'index: dead pad: reads 0.00 N while its joints press 0.06 rad' style."""
        where = f"{self.finger}: " if self.finger else ""
        return f"{where}{self.kind.replace('_', ' ')}: {self.detail}"

    def as_dict(self) -> dict:
        """JSON-ready: kind, finger, time [s], detail, ticks."""
        return {
            "kind": self.kind,
            "finger": self.finger,
            "time": round(float(self.time), 4),
            "detail": self.detail,
            "ticks": int(self.ticks),
        }


@dataclass(frozen=True)
class HealthCheck:
    """The outcome of one check.

    usable: the frame for the controller (faulty pads removed, short gaps filled), or None
    when there is no fresh frame (stale, none yet). stale: why the frame is stale ("" when
    fresh). good: whether this is a good frame (fresh, with at least `min_healthy_pads`
    healthy pads of the grasp). new: the frame was not checked before (a repeated frame
    carries nothing new to act on). active: the faults active now, as texts. faulty: the
    pads taken out of use.
    """

    usable: TactileFrame | None
    stale: str = ""
    good: bool = False
    active: tuple[str, ...] = ()
    faulty: frozenset[str] = frozenset()
    new: bool = False


@dataclass
class _PadState:
    last: PadReading | None = None
    last_seen: float = -np.inf
    contact: PadReading | None = None
    contact_seen: float = -np.inf
    stand_in: PadReading | None = None
    consecutive_missing: int = 0
    misses: deque = field(default_factory=deque)
    flat: int = 0
    pressing: int = 0
    previous: np.ndarray | None = None
    sigmas: list = field(default_factory=list)
    recent: MedianWindow = field(default_factory=lambda: MedianWindow())
    floor: float | None = None
    noisy: bool = False  # it has shown noise: exact zeros then mean a dead sensor


_FINGER_JOINTS = {
    f: slice(j[0], j[-1] + 1) if list(j) == list(range(j[0], j[-1] + 1)) else np.array(j)
    for f, j in FINGER_JOINTS.items()
}
"""Each finger's joints as an index (a slice where they are consecutive: a view, no copy)."""

_SQRT2 = float(np.sqrt(2.0))


def _finite(value) -> bool:
    """Whether every value of an array (or array-like) is finite."""
    if type(value) is not np.ndarray or value.dtype != np.float64:
        value = np.asarray(value, float)
    return np.count_nonzero(np.isfinite(value)) == value.size


def pad_is_finite(reading: PadReading) -> bool:
    """Whether every value of a pad reading is finite."""
    if not (_finite(reading.taxel_forces) and _finite(reading.taxel_positions)):
        return False
    normal, resultant = reading.normal, reading.resultant_force
    return (normal is None or _finite(normal)) and (resultant is None or _finite(resultant))


def _median_inplace(a: np.ndarray) -> float:
    """np.median of a 1-D float array, exactly (the same partition of the middle and the
    same mean of two), without its overhead; `a` is reordered."""
    n = a.size
    if n == 0:
        return float(np.median(a))
    h = n // 2
    if n % 2:
        a.partition((h, n - 1))
        m = a[h]
    else:
        a.partition((h - 1, h, n - 1))
        m = (a[h - 1] + a[h]) / 2
    return math.nan if math.isnan(a[n - 1]) else float(m)  # NaNs partition to the end


def _median_list(values) -> float:
    """np.median of a few Python numbers, exactly (the mean of the middle two as np.mean
    takes it: their sum over 2), in Python."""
    s = sorted(values)
    n = len(s)
    if n == 0 or any(map(math.isnan, s)):
        return float(np.median(np.asarray(s, float)))  # empty or NaN: numpy's answer
    h = n // 2
    return float(s[h]) if n % 2 else float((s[h - 1] + s[h]) / 2)


class MedianWindow:
    """A window of Python floats (oldest first) that keeps its values sorted as they come
    and go, so that `median()` is `_median_list(window)` without a sort per call: the same
    sorted list (equal values oldest first, where `sorted`, a stable sort, puts them; a
    value leaving takes the leftmost of its equals, the oldest), so the same middle values
    and mean of two. With a NaN in the window (no order) or none at all, `_median_list`."""

    __slots__ = ("_values", "_ranked", "_nans")

    def __init__(self, values=()):
        self._values: deque[float] = deque()
        self._ranked: list[float] = []  # the values but NaNs, sorted
        self._nans = 0
        for v in values:
            self.append(v)

    def append(self, value: float) -> None:
        self._values.append(value)
        if value == value:
            insort(self._ranked, value)  # after its equals: the newest of them
        else:
            self._nans += 1

    def popleft(self) -> float:
        value = self._values.popleft()
        if value == value:
            del self._ranked[bisect_left(self._ranked, value)]  # the oldest of its equals
        else:
            self._nans -= 1
        return value

    def __len__(self) -> int:
        return len(self._values)

    def __iter__(self):
        return iter(self._values)

    def median(self) -> float:
        """np.median of the values (`_median_list`'s number)."""
        s, n = self._ranked, len(self._ranked)
        if self._nans or n == 0:
            return _median_list(self._values)
        h = n // 2
        return float(s[h]) if n % 2 else float((s[h - 1] + s[h]) / 2)


def noise_sigma(taxels: np.ndarray, previous: np.ndarray) -> float:
    """Per-taxel noise std [N] from two consecutive frames' taxel forces (robust: the median
    absolute deviation of their difference, over sqrt 2)."""
    d = np.subtract(taxels, previous, dtype=float).ravel()
    med = _median_inplace(d.copy())
    np.subtract(d, med, out=d)
    np.abs(d, out=d)
    return float(1.4826 * _median_inplace(d) / _SQRT2)


def _row_medians(a: np.ndarray) -> np.ndarray:
    """np.median of each row of a 2-D float array with n >= 1 columns and no NaN, exactly
    (as `_median_inplace`: each row's same order statistics, values the partition's
    algorithm cannot change, and the same mean of two); `a` is reordered."""
    n = a.shape[1]
    h = n // 2
    if n % 2:
        a.partition(h, axis=1)
        return a[:, h].copy()
    a.partition((h - 1, h), axis=1)
    return (a[:, h - 1] + a[:, h]) / 2


def noise_sigmas(taxels: np.ndarray, previous: np.ndarray) -> list[float]:
    """`noise_sigma` of k pads in one pass: taxels, previous (k, ...) their stacked taxel
    forces now and at the frame before [N]; the k sigmas [N], the same floats as k calls
    (the same differences, each row's same medians, the same products). Where a difference
    is not finite (its row's sum is not), the pads are computed one by one."""
    k = taxels.shape[0]
    d = np.subtract(taxels, previous, dtype=float).reshape(k, -1)
    if k == 0 or d.shape[1] == 0 or not all(map(math.isfinite, np.add.reduce(d, axis=1).tolist())):
        return [noise_sigma(t, p) for t, p in zip(taxels, previous, strict=True)]
    med = _row_medians(d.copy())  # finite differences: finite medians, no NaN below
    np.subtract(d, med[:, None], out=d)
    np.abs(d, out=d)
    return [1.4826 * m / _SQRT2 for m in _row_medians(d).tolist()]  # as float(...) of each


def _finite_vector(value) -> bool:
    """`_finite` of a normal or resultant: Python's isfinite on a float64 vector's values
    (the same test, without numpy's calls), `_finite` for anything else."""
    if type(value) is np.ndarray and value.dtype == np.float64 and value.ndim == 1:
        return all(map(math.isfinite, value.tolist()))
    return _finite(value)


@dataclass
class FrameValues:
    """What `SensorHealth` reads of each pad of one frame, computed for the frame's pads in
    one pass (`frame_values`); a finger missing from a dict is computed on its own.

    finite: whether the pad's reading is finite (`pad_is_finite`); nonzero: whether any
    taxel force is nonzero (`_any` of them); sigma: its noise sigma against its previous
    taxels (`noise_sigma`), for the pads that have previous taxels of their shape."""

    finite: dict[str, bool] = field(default_factory=dict)
    nonzero: dict[str, bool] = field(default_factory=dict)
    sigma: dict[str, float] = field(default_factory=dict)


def frame_values(readings: list[PadReading], previous: list[np.ndarray | None]) -> FrameValues:
    """The `FrameValues` of `readings` (each its own finger's) with each one's previous taxel
    forces (None: none yet). The pads are stacked when every one holds float64 taxels of one
    shape (else nothing is computed here). A pad's taxels are finite when their sum is (any
    NaN or infinity makes the sum non-finite); where the sum is not, `pad_is_finite` decides.
    The same values as the per-pad functions (tests/test_sensor_health_batched.py)."""
    values = FrameValues()
    if not readings:
        return values
    shape = readings[0].taxel_forces.shape
    for r in readings:
        t = r.taxel_forces
        if type(t) is not np.ndarray or t.dtype != np.float64 or t.shape != shape:
            return values
    k = len(readings)
    taxels = np.array([r.taxel_forces for r in readings])  # (k, ...) [N]
    flat = taxels.reshape(k, -1)
    sums = np.add.reduce(flat, axis=1).tolist()
    nonzero = np.logical_or.reduce(flat, axis=1).tolist()  # a NaN counts, as in _any
    checked: dict[int, bool] = {}  # the positions arrays already checked, by id
    for reading, total, count in zip(readings, sums, nonzero, strict=True):
        finger = reading.finger
        values.nonzero[finger] = count
        positions = reading.taxel_positions
        ok = checked.get(id(positions))
        if ok is None:
            ok = checked[id(positions)] = _finite(positions)
        normal, resultant = reading.normal, reading.resultant_force
        finite = (
            ok
            and (normal is None or _finite_vector(normal))
            and (resultant is None or _finite_vector(resultant))
        )
        if finite and not math.isfinite(total):
            finite = pad_is_finite(reading)  # a NaN or an infinity, or a sum overflowing
        values.finite[finger] = finite
    rows = [i for i, p in enumerate(previous) if p is not None and p.shape == shape]
    if rows:
        every = len(rows) == k
        before = np.array([previous[i] for i in rows], dtype=float)
        sigmas = noise_sigmas(taxels if every else taxels[rows], before)
        for i, sigma in zip(rows, sigmas, strict=True):
            values.sigma[readings[i].finger] = sigma
    return values


def _any(value) -> bool:
    """np.any, for an array without the wrappers' cost (a NaN counts, as in np.any)."""
    return np.count_nonzero(value) > 0 if type(value) is np.ndarray else bool(np.any(value))


class SensorHealth:
    """Checks each tactile frame (see the module doc); one per episode."""

    def __init__(self, params: SensorHealthParams | None = None):
        self.params = params or SensorHealthParams()
        self.faults: list[Fault] = []
        self.faulty: dict[str, Fault] = {}
        self._pads = {f: _PadState() for f in FINGERS}
        self._ages: deque[float] = deque(maxlen=self.params.latency_window)
        self._seen_frame = False
        self._last_sequence: int | None = None
        self._last_stamp = -np.inf
        self._last_usable: TactileFrame | None = None
        self._open: dict[tuple[str, str], Fault] = {}

    # -- the fault log ----------------------------------------------------------------------
    def report(self, kind: str, finger: str, time: float, detail: str) -> Fault:
        """Log a fault, or count one more tick of the same (kind, finger) fault."""
        key = (kind, finger)
        fault = self._open.get(key)
        if fault is None:
            fault = Fault(kind, finger, float(time), detail)
            self._open[key] = fault
            self.faults.append(fault)
        else:
            fault.ticks += 1
        return fault

    def clear(self, kind: str, finger: str = "") -> None:
        """The (kind, finger) fault is over (it stays in `faults`; the next one is new)."""
        self._open.pop((kind, finger), None)

    def active(self) -> tuple[str, ...]:
        """The faults active now, as texts (latched pads, stale frames, solver, ...)."""
        return tuple(f.text for f in self._open.values())

    def _latch(self, kind: str, finger: str, time: float, detail: str) -> None:
        if finger not in self.faulty:
            self.faulty[finger] = self.report(kind, finger, time, detail)
            state = self._pads[finger]
            if self.params.stand_in and time - state.contact_seen <= self.params.stand_in_age:
                state.stand_in = state.contact

    # -- the check --------------------------------------------------------------------------
    def check(
        self,
        frame: TactileFrame | None,
        now: float,
        q: np.ndarray | None = None,
        dq: np.ndarray | None = None,
        command: np.ndarray | None = None,
        closing: np.ndarray | None = None,
        fingers=FINGERS,
        engaged: bool = False,
    ) -> HealthCheck:
        """Check `frame` at rig time `now` [s].

        q, dq: measured joints [rad], [rad/s]; command: the joint targets held [rad];
        closing: (16,) the closing direction of each joint (sign of the grasp's dq, 0 where
        it does not move); fingers: the grasp's fingers; engaged: whether the fingers hold
        or close on the object (the dead-pad test by pressing runs only then).
        """
        p = self.params
        if frame is None:
            if not self._seen_frame:
                return HealthCheck(None, active=self.active())
            return self._stale("no tactile frame", now)
        self._seen_frame = True
        age = now - frame.stamp
        if not np.isfinite(frame.stamp):
            return self._stale("the frame has no valid timestamp", now)
        if frame.stamp < self._last_stamp - 1e-9:
            return self._stale(f"frame stamped {self._last_stamp - frame.stamp:.3f} s back", now)
        if age > p.max_frame_age:
            return self._stale(f"newest frame is {age:.2f} s old", now)
        self._open.pop(("stale_frame", ""), None)
        new = not (frame.sequence == self._last_sequence and self._last_usable is not None)
        if not new:
            usable = self._last_usable  # no new frame yet: the same data, already checked
        else:
            self._last_sequence = frame.sequence
            self._last_stamp = frame.stamp
            self._ages.append(age)
            usable = self._check_pads(frame, now, q, dq, command, closing, engaged)
            self._last_usable = usable
        if len(self._ages) == self._ages.maxlen:
            median = _median_list(self._ages)
            if median > p.latency_warning:
                self.report("latency", "", now, f"frames arrive {median * 1e3:.0f} ms old")
            else:
                self._open.pop(("latency", ""), None)
        healthy = [f for f in fingers if f in usable.pads and f not in self.faulty]
        good = len(healthy) >= min(p.min_healthy_pads, len(tuple(fingers)))
        return HealthCheck(usable, "", good, self.active(), frozenset(self.faulty), new)

    def _stale(self, why: str, now: float) -> HealthCheck:
        self.report("stale_frame", "", now, why)
        return HealthCheck(None, why, False, self.active(), frozenset(self.faulty))

    def _frame_values(self, frame: TactileFrame) -> FrameValues:
        """The frame's per-pad values for the pads not yet faulty (`frame_values`), with the
        previous taxels each pad's noise check kept."""
        readings, previous = [], []
        for finger in FINGERS:
            reading = frame.pads.get(finger)
            if reading is not None and finger not in self.faulty:
                readings.append(reading)
                previous.append(self._pads[finger].previous)
        return frame_values(readings, previous)

    def _check_pads(self, frame, now, q, dq, command, closing, engaged) -> TactileFrame:
        p = self.params
        pads: dict[str, PadReading] = {}
        values = self._frame_values(frame)
        finite, nonzero, sigmas = values.finite, values.nonzero, values.sigma
        for finger in FINGERS:
            state = self._pads[finger]
            reading = frame.pads.get(finger)
            if finger in self.faulty:
                continue
            state.misses.append(reading is None)
            while len(state.misses) > p.dropout_window:
                state.misses.popleft()
            if reading is None:
                state.consecutive_missing += 1
                missed = sum(state.misses)
                if state.last is not None and (
                    state.consecutive_missing >= p.max_consecutive_missing
                    or missed >= p.max_dropouts
                ):
                    self._latch(
                        "dropout", finger, now,
                        f"missing from {missed} of the last {len(state.misses)} frames",
                    )
                elif state.last is not None and now - state.last_seen <= p.max_pad_gap:
                    pads[finger] = state.last
                continue
            state.consecutive_missing = 0
            ok = finite.get(finger)
            if not (pad_is_finite(reading) if ok is None else ok):
                self._latch("non_finite", finger, now, "NaN or Inf in its reading")
                continue
            if self._dead(finger, reading, state, now, q, dq, command, closing, engaged,
                          nonzero.get(finger)):  # fmt: skip
                continue
            if state.flat and state.noisy and state.last is not None:
                pads[finger] = state.last  # exact zeros from a live sensor are no reading
                continue
            if self._noisy(finger, reading, state, now, sigmas.get(finger)):
                continue
            state.last, state.last_seen = reading, now
            if reading.normal_force >= p.dead_force:
                state.contact, state.contact_seen = reading, now
            pads[finger] = reading
        for finger in self.faulty:
            stand_in = self._pads[finger].stand_in
            if stand_in is not None:
                pads[finger] = stand_in
        return TactileFrame(frame.stamp, frame.sequence, {f: pads[f] for f in FINGERS if f in pads})

    def _dead(self, finger, reading, state, now, q, dq, command, closing, engaged,
              nonzero=None) -> bool:  # fmt: skip
        """Whether `reading` shows `finger`'s pad dead (latched here). nonzero: whether a
        taxel force is nonzero, when known (`frame_values`)."""
        p = self.params
        resultant = reading.resultant_force
        if nonzero is None:
            nonzero = _any(reading.taxel_forces)
        flat = not nonzero and (resultant is None or not _any(resultant))
        state.flat = state.flat + 1 if flat else 0
        if state.flat >= p.flatline_frames and state.noisy:
            self._latch("dead_pad", finger, now, "reads exactly 0 N on every taxel")
            return True
        if not engaged or q is None or command is None or closing is None:
            state.pressing = 0
            return False
        fn = reading.normal_force
        if not fn < p.dead_force and p.dead_frames > 0:  # not pressing, whatever the joints
            state.pressing = 0
            return False
        idx = _FINGER_JOINTS[finger]
        if not (type(q) is type(command) is type(closing) is np.ndarray):
            q, command, closing = np.asarray(q), np.asarray(command), np.asarray(closing)
        # np.sum and np.max, as the ufuncs' reductions without the wrappers
        lag = (command[idx] - q[idx]) * closing[idx] - p.dead_tracking_error
        deflection = float(np.add.reduce(np.maximum(0.0, lag)))
        if dq is not None and type(dq) is not np.ndarray:
            dq = np.asarray(dq)
        still = dq is None or float(np.maximum.reduce(np.abs(dq[idx]))) < p.dead_speed
        pressing = fn < p.dead_force and deflection > p.dead_deflection and still
        state.pressing = state.pressing + 1 if pressing else 0
        if state.pressing >= p.dead_frames:
            self._latch(
                "dead_pad", finger, now,
                f"reads {fn:.2f} N while its joints press {deflection:.3f} rad",
            )
            return True
        return False

    def _noisy(self, finger, reading, state, now, sigma=None) -> bool:
        """Whether `reading` shows `finger`'s pad noisy (latched here). sigma: its noise
        sigma against the previous taxels, when known (`frame_values`)."""
        p = self.params
        taxels = np.asarray(reading.taxel_forces, float)
        previous, state.previous = state.previous, taxels
        if previous is None or previous.shape != taxels.shape:
            return False
        if sigma is None:
            sigma = noise_sigma(taxels, previous)
        if state.floor is None:
            state.sigmas.append(sigma)
            if len(state.sigmas) >= p.noise_baseline_frames:
                median = _median_list(state.sigmas)
                state.noisy = median > 0.0
                state.floor = max(median, p.noise_floor_min)
            return False
        state.recent.append(sigma)
        while len(state.recent) > p.noise_window:
            state.recent.popleft()
        if len(state.recent) < p.noise_window:
            return False
        level = state.recent.median()
        if level > p.noise_factor * state.floor:
            self._latch(
                "noise", finger, now,
                f"noise {level * 1e3:.2f} mN per taxel, {level / state.floor:.1f}x its floor",
            )
            return True
        return False

    @property
    def floors(self) -> dict[str, float | None]:
        """Each pad's noise floor per taxel [N] (None until measured)."""
        return {f: s.floor for f, s in self._pads.items()}
