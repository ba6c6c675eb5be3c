"""The four Tac3D fingertip sensors over UDP (implements hardware.TactileSensors).

One UDP port per finger (the Tac3D core of each sensor sends there; the public LEAP + Tac3D
setup uses 9988-9991 for index, middle, ring, thumb). One receiver thread reads all ports,
puts packets back into frames (`tac3d_wire`), and drops frames that are still initialising,
come from another serial number than the config names, or are older than the newest one
already taken (late or repeated; a sensor that restarts its counter is followed).

Each frame becomes the pad's `PadReading` in the pad frame the controller uses (as in
simulation): the config's mount maps sensor-frame points, forces and normals into the pad
frame, `position_unit` turns 3D_Positions into metres. Taxel forces are `3D_Forces`
(rows x cols), `resultant_force` the sensor's own `3D_ResultantForce`, the normal the
pressing-weighted mean of `3D_Normals` (None below `contact_threshold_n`).

The pads' frames arrive unsynchronised; a new `TactileFrame` is published when every live
pad has sent a frame since the last one, or `max_skew_s` after the first of them arrived.
A pad silent for `stale_after_s` is left out (a missing finger, as on a dropout); a sensor
silent for `timeout_s` is a fault (`fault`). `calibrate()` sends the SDK's `$C` back to the
address each sensor's last taken frame came from.

No datagram can stop the receiver: the ports listen on `bind` only (the sensors' network,
from the rig file), reassembly is bounded (`tac3d_wire.FrameAssembler`), heads are checked
field by field (`tac3d_head`), a flood on one port is read in batches, and every error is
counted by reason (`status()["dropped"]`, `drops()`) and the datagram dropped.
"""

from __future__ import annotations

import selectors
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from tacdexgrasp.backends.rate_meter import RateMeter
from tacdexgrasp.backends.rig_config import SensorConfig, SensorsConfig
from tacdexgrasp.backends.tac3d_wire import CALIBRATE, FrameAssembler, FrameError, Tac3DFrame
from tacdexgrasp.core.types import PadReading, TactileFrame

RECEIVE_BUFFER = 212992
"""Socket receive buffer [bytes] (what the SDK asks for)."""

RESTART_GAP = 1000
RESTART_SILENCE = 0.5
"""A frame index at or below the newest taken one is late or repeated and dropped, unless it is
RESTART_GAP below it or comes after RESTART_SILENCE [s] without frames: then the sensor
restarted its counter."""


MAX_POSITION = 1.0
MAX_FORCE = 1000.0
"""A frame with a point beyond MAX_POSITION [m] of the pad or a point force beyond MAX_FORCE
[N] (a Tac3D reads tens of N) is refused: such values could only overflow downstream."""

DRAIN_BATCH = 256
"""Most datagrams read from one port before the others get their turn."""

FRAME_DROP_REASONS: tuple[str, ...] = ("out_of_order", "initializing", "wrong_sn", "bad", "error")
"""Why a decoded frame is not taken: late or repeated, still initialising, another SN than
the configured one, not mappable to the pad grid, or an unexpected error (counted; the
receiver goes on). The assembler's reasons (`tac3d_wire.DROP_REASONS`) come before these."""


class SensorError(RuntimeError):
    """A sensor port that cannot be opened; the message says which and why."""


def pad_reading(frame: Tac3DFrame, finger: str, sensor: SensorConfig, config: SensorsConfig):
    """The PadReading (pad frame) the controller sees for one decoded frame."""
    rows, cols = config.grid
    n = rows * cols
    P, F = frame.mat("3D_Positions"), frame.mat("3D_Forces")
    if P is None or F is None:
        raise FrameError(f"{finger}: the frame has no 3D_Positions or 3D_Forces")
    if P.shape != (n, 3) or F.shape != (n, 3):
        raise FrameError(
            f"{finger}: 3D_Positions {P.shape} and 3D_Forces {F.shape} must be {n} x 3 "
            f"(grid {rows} x {cols})"
        )
    R, t = sensor.mount.rotation, sensor.mount.translation
    with np.errstate(over="ignore", invalid="ignore"):
        positions = (P * config.position_unit) @ R.T + t
        forces = config.force_sign * (F @ R.T)
    if not (np.abs(positions).max() <= MAX_POSITION and np.abs(forces).max() <= MAX_FORCE):
        raise FrameError(
            f"{finger}: 3D_Positions beyond {MAX_POSITION:g} m or 3D_Forces beyond "
            f"{MAX_FORCE:g} N per point (no sensor reads that)"
        )
    N = frame.mat("3D_Normals")
    normals = config.normal_sign * (N @ R.T) if N is not None and N.shape == (n, 3) else None
    press = np.clip(-forces[:, 2], 0.0, None)
    normal = None
    if press.sum() >= config.contact_threshold_n:
        mean = press @ normals if normals is not None else np.array([0.0, 0.0, 1.0])
        norm = np.linalg.norm(mean)
        normal = mean / norm if norm > 1e-12 else None
    Fr = frame.mat("3D_ResultantForce")
    resultant = config.force_sign * (R @ Fr.reshape(3)) if Fr is not None and Fr.size == 3 else None
    return PadReading(
        finger,
        forces.reshape(rows, cols, 3),
        positions[:, :2].reshape(rows, cols, 2),
        normal,
        resultant,
    )


@dataclass
class _Pad:
    """What the receiver keeps per sensor."""

    sensor: SensorConfig
    sock: socket.socket
    assembler: FrameAssembler = field(default_factory=FrameAssembler)
    rate: RateMeter = field(default_factory=RateMeter)
    reading: PadReading | None = None
    frame: Tac3DFrame | None = None
    received_at: float = -np.inf
    sender: tuple | None = None
    sn_seen: str = ""
    dropped: dict = field(default_factory=lambda: dict.fromkeys(FRAME_DROP_REASONS, 0))
    progress: float | None = None
    datagrams: int = 0


class Tac3DSensors:
    """The configured sensors (see the module doc); `clock` gives the rig's time [s]."""

    def __init__(self, config: SensorsConfig, clock: Callable[[], float] = time.monotonic):
        if not config.sensors:
            raise SensorError("the rig config lists no sensors ([sensors.index] ... tables)")
        self.config = config
        self._clock = clock
        self._pads: dict[str, _Pad] = {}
        self._selector = selectors.DefaultSelector()
        self._cond = threading.Condition()
        self._latest: TactileFrame | None = None
        self._sequence = 0
        self._fresh: set[str] = set()
        self._cycle_start = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._started_at = 0.0
        self.on_frame: Callable[[str, Tac3DFrame, PadReading], None] | None = None
        """Optional callback per accepted pad frame (tac3d-listen prints them)."""

    # -- start and stop -------------------------------------------------------------------
    def start(self) -> Tac3DSensors:
        """Bind every port and start the receiver thread (SensorError names a busy port)."""
        try:
            for s in self.config.sensors:
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER)
                try:
                    sock.bind((self.config.bind, s.port))
                except OSError as exc:
                    sock.close()
                    raise SensorError(
                        f"cannot listen for the {s.finger} sensor on UDP "
                        f"{self.config.bind}:{s.port}: {exc.strerror or exc} (is another "
                        "listener running?)"
                    ) from None
                sock.setblocking(False)
                self._pads[s.finger] = _Pad(s, sock, rate=RateMeter(clock=self._clock))
                self._selector.register(sock, selectors.EVENT_READ, s.finger)
        except SensorError:
            self.close()
            raise
        self._started_at = self._clock()
        self._thread = threading.Thread(target=self._run, name="tac3d-rx", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        for pad in self._pads.values():
            try:
                self._selector.unregister(pad.sock)
            except (KeyError, ValueError):
                pass
            pad.sock.close()
        self._pads.clear()
        self._selector.close()

    # -- hardware.TactileSensors ----------------------------------------------------------
    def latest(self) -> TactileFrame | None:
        """The newest published frame (None before the first)."""
        return self._latest

    def wait_for_frame(self, timeout: float) -> TactileFrame | None:
        """Wait up to `timeout` [s] for a frame newer than the present one; the newest."""
        with self._cond:
            seq = self._sequence
            self._cond.wait_for(lambda: self._sequence != seq or self._stop.is_set(), timeout)
            return self._latest

    # -- the console's and the check's --------------------------------------------------------
    def calibrate(self, fingers=None) -> list[str]:
        """Send `$C` (re-zero) to where each finger's last taken frame came from (a frame with
        the configured SN: a spoofed one never sets it); the fingers it was sent to."""
        sent = []
        for finger, pad in self._pads.items():
            if (fingers is None or finger in fingers) and pad.sender is not None:
                pad.sock.sendto(CALIBRATE, pad.sender)
                sent.append(finger)
        return sent

    @property
    def fault(self) -> str | None:
        """A sentence naming the sensors silent for `timeout_s`, or None."""
        timeout = self.config.timeout_s
        if timeout <= 0 or not self._pads:
            return None
        now = self._clock()
        silent = []
        for finger, pad in self._pads.items():
            since = pad.received_at if pad.frame is not None else self._started_at
            if now - since > timeout:
                silent.append(f"{finger} (UDP port {pad.sensor.port})")
        if not silent:
            return None
        return f"no tactile frames for {timeout:g} s from the sensor(s) {', '.join(silent)}"

    def rates(self) -> dict[str, float]:
        """Frames per second per finger [Hz]."""
        return {f: pad.rate.rate() for f, pad in self._pads.items()}

    def status(self) -> dict[str, dict]:
        """Per finger: port, frames taken, rate [Hz], age of the newest [s], SN, index,
        initialisation progress and the frames dropped by reason."""
        now = self._clock()
        out = {}
        for finger, pad in self._pads.items():
            a = pad.assembler
            out[finger] = {
                "port": pad.sensor.port,
                "frames": pad.rate.count,
                "rate_hz": pad.rate.rate(),
                "age_s": now - pad.received_at if pad.frame is not None else float("inf"),
                "sn": pad.sn_seen,
                "index": pad.frame.index if pad.frame is not None else None,
                "initialize_progress": pad.progress,
                "datagrams": pad.datagrams,
                "dropped": {**a.dropped, **pad.dropped},
                "pending_bytes": a.pending_bytes,
                "last_error": a.last_error,
            }
        return out

    def drops(self) -> dict[str, int]:
        """Datagrams and frames dropped, by reason, summed over the sensors (zeros left out)."""
        total: dict[str, int] = {}
        for pad in self._pads.values():
            for reason, n in {**pad.assembler.dropped, **pad.dropped}.items():
                if n:
                    total[reason] = total.get(reason, 0) + n
        return total

    def last_frame(self, finger: str) -> Tac3DFrame | None:
        pad = self._pads.get(finger)
        return pad.frame if pad is not None else None

    # -- the receiver thread --------------------------------------------------------------
    def _run(self) -> None:
        tick = max(min(self.config.max_skew_s, 0.005), 0.001)
        while not self._stop.is_set():
            try:
                events = self._selector.select(tick)
            except (OSError, ValueError):
                return
            for key, _ in events:
                self._drain(key.data)
            with self._cond:
                if self._fresh and self._clock() - self._cycle_start >= self.config.max_skew_s:
                    self._publish()

    def _drain(self, finger: str) -> None:
        """Read up to DRAIN_BATCH datagrams of one port (a flood on one port cannot starve the
        others or the publishing); every error is counted and the datagram dropped."""
        pad = self._pads[finger]
        for _ in range(DRAIN_BATCH):
            try:
                data, sender = pad.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            pad.datagrams += 1
            try:
                frame = pad.assembler.add(data, self._clock())
                if frame is not None:
                    self._take(pad, frame, sender)
            except Exception as exc:  # never let one frame stop the receiver thread
                pad.dropped["error"] += 1
                pad.assembler.last_error = f"frame not handled ({type(exc).__name__}: {exc})"

    def _take(self, pad: _Pad, frame: Tac3DFrame, sender) -> None:
        s = pad.sensor
        pad.sn_seen = frame.sn
        if s.sn is not None and frame.sn != s.sn:
            pad.dropped["wrong_sn"] += 1
            return
        pad.progress = frame.initialize_progress
        if not frame.initialized:
            pad.dropped["initializing"] += 1
            return
        last = pad.frame
        if last is not None and frame.sn == last.sn and frame.index <= last.index:
            restarted = last.index - frame.index >= RESTART_GAP
            restarted |= self._clock() - pad.received_at > RESTART_SILENCE
            if not restarted:
                pad.dropped["out_of_order"] += 1
                return
        try:
            reading = pad_reading(frame, s.finger, s, self.config)
        except FrameError as exc:
            pad.dropped["bad"] += 1
            pad.assembler.last_error = str(exc)
            return
        now = self._clock()
        pad.frame, pad.reading, pad.received_at = frame, reading, now
        pad.sender = sender  # only a frame taken (the configured SN) says where $C goes
        pad.rate.tick()
        if self.on_frame is not None:
            self.on_frame(s.finger, frame, reading)
        with self._cond:
            if not self._fresh:
                self._cycle_start = now
            self._fresh.add(s.finger)
            if self._live(now) <= self._fresh:
                self._publish()

    def _live(self, now: float) -> set[str]:
        stale = self.config.stale_after_s
        return {f for f, p in self._pads.items() if now - p.received_at <= stale}

    def _publish(self) -> None:
        """Publish the live pads as a new frame (the caller holds the condition)."""
        now = self._clock()
        live = self._live(now)
        pads = {f: self._pads[f].reading for f in live if self._pads[f].reading is not None}
        stamp = min((self._pads[f].received_at for f in self._fresh), default=now)
        self._fresh = set()
        self._sequence += 1
        self._latest = TactileFrame(float(stamp), self._sequence, pads)
        self._cond.notify_all()
