"""The Tac3D SDK's UDP wire format (SDK 3.2), decoded and encoded natively.

Every UDP packet starts with a little-endian `=IHH` header: the frame's serial number
(uint32), the number N of payload packets (uint16) and this packet's number (uint16).
Packet 0 carries the frame head, packets 1..N the payload, concatenated in packet order.
The head is ASCII YAML (read and checked by `tac3d_head`) with `index`, `SN`, `timestamp`
(the send time, in the sensor's clock [s]), `msg` and a `data` list; each item has `name`,
`type` (`mat`, `f64`, `i32`, `img`), for `mat` a `dtype` (`f64`), `width` and `height`,
and `offset` and `length` (bytes into the payload). Matrices are little-endian, row-major,
`height` rows of `width` columns: 400 x 3 for `3D_Positions`, `3D_Normals`, `3D_Displacements` and
`3D_Forces`, 1 x 3 for `3D_ResultantForce` and `3D_ResultantMoment`. A frame whose
`InitializeProgress` is present and not 100 is still initialising (the receiver drops it).

`FrameAssembler` puts packets back together (in any order, several frames interleaved), within
fixed bounds on parts, bytes, pending frames and age, and never raises;
`encode_frame` writes a frame as the sensor would (for the emulator and the tests).
"""

from __future__ import annotations

import math
import struct
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from tacdexgrasp.backends import tac3d_head

HEADER = struct.Struct("=IHH")
"""Serial number, payload packet count, packet number."""

PACKET_PAYLOAD = 1400
"""Payload bytes per packet when encoding (the SDK's UDP packet size)."""

MAT_FIELDS: tuple[str, ...] = (
    "3D_Positions",
    "3D_Normals",
    "3D_Displacements",
    "3D_Forces",
    "3D_ResultantForce",
    "3D_ResultantMoment",
)
"""The matrix fields the controller side reads."""

CALIBRATE = b"$C"
"""Command to the sender of a frame: calibrate (re-zero the forces)."""

QUIT = b"$Q"

_DTYPES = tac3d_head.DTYPES


class FrameError(ValueError):
    """A frame that cannot be decoded; the message says what is wrong."""


@dataclass(frozen=True)
class Tac3DFrame:
    """One decoded frame.

    sn: the sensor's serial number; index: its frame counter; send_timestamp: the head's
    `timestamp` [s] (sensor clock); recv_timestamp: when its last packet arrived [s]
    (receiver clock); serial: the packet header's frame number; fields: every data item
    (matrices as float arrays (height, width), f64 and i32 items as numbers, img as bytes);
    head: the parsed head.
    """

    sn: str
    index: int
    send_timestamp: float
    recv_timestamp: float
    serial: int
    fields: dict
    head: dict = field(default_factory=dict)

    def mat(self, name: str) -> np.ndarray | None:
        value = self.fields.get(name)
        return value if isinstance(value, np.ndarray) else None

    @property
    def initialize_progress(self) -> float | None:
        """The `InitializeProgress` item (or head key) [%], checked in [0, 100]; None when
        absent."""
        value = self.fields.get("InitializeProgress", self.head.get("InitializeProgress"))
        return None if value is None else float(value)

    @property
    def initialized(self) -> bool:
        progress = self.initialize_progress
        return progress is None or progress == 100


def decode_frame(head_bytes: bytes, payload: bytes, serial: int, recv_time: float) -> Tac3DFrame:
    """A frame from its head (packet 0's bytes after the header) and concatenated payload.
    FrameError names what is wrong: the head (`tac3d_head`), a matrix with non-finite
    values, or an InitializeProgress item outside [0, 100]."""
    try:
        head = tac3d_head.parse_head(head_bytes, len(payload))
    except tac3d_head.HeadError as exc:
        raise FrameError(f"bad frame head: {exc}") from None
    fields = {item.name: _item(item, payload) for item in head.items}
    progress = fields.get("InitializeProgress")
    if progress is not None:
        try:
            fields["InitializeProgress"] = tac3d_head.progress_of(progress)
        except tac3d_head.HeadError as exc:
            raise FrameError(f"bad data item: {exc}") from None
    raw = dict(head.raw)
    if head.progress is not None:
        raw["InitializeProgress"] = head.progress
    return Tac3DFrame(head.sn, head.index, head.timestamp, recv_time, serial, fields, raw)


def _item(item: tac3d_head.Item, payload: bytes):
    raw = payload[item.offset : item.offset + item.length]
    if item.type == "mat":
        values = np.frombuffer(raw, _DTYPES[item.dtype]).astype(float)
        if not np.all(np.isfinite(values)):
            raise FrameError(f"data item {item.name!r} holds non-finite values")
        return values.reshape(item.height, item.width)
    if item.type == "f64":
        value = struct.unpack("<d", raw)[0]
        if not math.isfinite(value):
            raise FrameError(f"data item {item.name!r} is not finite ({value})")
        return value
    if item.type == "i32":
        return struct.unpack("<i", raw)[0]
    return bytes(raw)  # img and unknown types: kept as bytes


def encode_frame(
    sn: str,
    index: int,
    timestamp: float,
    fields: dict,
    serial: int,
    packet_payload: int = PACKET_PAYLOAD,
    msg: str = "",
    flow_items: bool = False,
) -> list[bytes]:
    """The UDP packets of one frame. `fields`: name -> (height, width) float array (sent as
    f64 `mat`), int (i32) or float (f64). flow_items: write each data item of the head as
    a YAML flow mapping (`- {name: ..., type: mat, ...}`)."""
    items, chunks, offset = [], [], 0
    for name, value in fields.items():
        if isinstance(value, np.ndarray):
            data = np.ascontiguousarray(value, "<f8").tobytes()
            height, width = value.shape
            item = {"name": name, "type": "mat", "dtype": "f64"}
            item.update(width=int(width), height=int(height))
        elif isinstance(value, int | np.integer):
            data, item = struct.pack("<i", int(value)), {"name": name, "type": "i32"}
        else:
            data, item = struct.pack("<d", float(value)), {"name": name, "type": "f64"}
        item["offset"], item["length"] = offset, len(data)
        items.append(item)
        chunks.append(data)
        offset += len(data)
    head = {"index": int(index), "SN": sn, "timestamp": float(timestamp), "msg": msg}
    head["data"] = items
    payload = b"".join(chunks)
    parts = [payload[k : k + packet_payload] for k in range(0, len(payload), packet_payload)]
    count = len(parts)
    text = tac3d_head.dump(head, flow_items).encode()
    packets = [HEADER.pack(serial & 0xFFFFFFFF, count, 0) + text]
    packets += [HEADER.pack(serial & 0xFFFFFFFF, count, k + 1) + p for k, p in enumerate(parts)]
    return packets


MAX_PARTS = 1024
"""Most payload packets a frame may claim (an SDK frame of six 400 x 3 matrices has 42)."""

MAX_FRAME_BYTES = 1 << 20
"""Most bytes one frame may gather (head and payload) before it is dropped [bytes]."""

MAX_PENDING = 4
"""Frames under reassembly at once, per port; a new one evicts the least advanced."""

SERIAL_WINDOW = 64
"""Serials up to this far after the last decoded frame's are the sender's next ones."""

MAX_AGE = 0.5
"""A frame still incomplete this long after its first packet is dropped [s]."""

DROP_REASONS: tuple[str, ...] = ("malformed", "oversized", "incomplete", "bad_head")
"""Why the assembler drops: a packet that is no Tac3D packet or disagrees with its frame
(`malformed`), a frame over MAX_PARTS or MAX_FRAME_BYTES (`oversized`), a frame evicted or
expired before its last packet came (`incomplete`), a complete frame whose head or fields
fail their checks (`bad_head`)."""


@dataclass
class _Pending:
    count: int
    started: float
    parts: dict = field(default_factory=dict)
    size: int = 0


class FrameAssembler:
    """Packets of one sender back into frames, within fixed bounds (module constants): `add`
    returns a frame when its last missing packet arrives, never raises, and holds at most
    `max_pending` frames of at most MAX_FRAME_BYTES each (so at most max_pending x 1 MiB).

    A new frame beyond `max_pending` evicts a pending one: first those off the sender's
    serial sequence, then the one with the fewest packets, the oldest of those. A frame is
    never refused for its serial: a sensor that restarts its counter, or forged high
    serials, cannot block the new frames, and forgeries go before a real frame under way.
    Frames older than `max_age` [s] are dropped. `dropped` counts the drops by
    reason (DROP_REASONS), `last_error` says the latest; `clock` [s] times the age limit."""

    def __init__(self, max_pending: int = MAX_PENDING, max_age: float = MAX_AGE, clock=None):
        self.max_pending = max_pending
        self.max_age = max_age
        self._clock = clock or time.monotonic
        self._pending: dict[int, _Pending] = {}
        self._last_serial: int | None = None
        self.packets = 0
        self.frames = 0
        self.dropped: Counter = Counter(dict.fromkeys(DROP_REASONS, 0))
        self.last_error = ""

    @property
    def incomplete(self) -> int:
        return self.dropped["incomplete"]

    @property
    def malformed(self) -> int:
        """Packets and frames refused as malformed, oversized or with a bad head."""
        return self.dropped["malformed"] + self.dropped["oversized"] + self.dropped["bad_head"]

    @property
    def pending_bytes(self) -> int:
        """Bytes held by the frames under reassembly (safe to read from another thread: the
        list is copied in one step under the GIL)."""
        return sum(p.size for p in list(self._pending.values()))

    def add(self, datagram: bytes, recv_time: float) -> Tac3DFrame | None:
        self.packets += 1
        try:
            return self._add(datagram, recv_time)
        except Exception as exc:  # a bug must not stop the receiver: counted, dropped
            self._drop("malformed", f"packet not handled ({type(exc).__name__}: {exc})")
            return None

    def _add(self, datagram: bytes, recv_time: float) -> Tac3DFrame | None:
        if len(datagram) < HEADER.size:
            return self._drop("malformed", f"a {len(datagram)}-byte packet (no header)")
        serial, count, number = HEADER.unpack_from(datagram)
        if number > count:
            return self._drop("malformed", f"packet {number} of a frame of {count} packets")
        if count > MAX_PARTS:
            return self._drop("oversized", f"a frame of {count} packets (at most {MAX_PARTS})")
        now = self._clock()
        self._expire(now)
        entry = self._pending.get(serial)
        if entry is None:
            while len(self._pending) >= self.max_pending:
                least = min(self._pending, key=self._progress)
                del self._pending[least]
                self._drop("incomplete", f"frame {least} evicted by newer frames")
            entry = self._pending[serial] = _Pending(count, now)
        if entry.count != count:
            del self._pending[serial]
            return self._drop("malformed", f"frame {serial}: packets disagree on the count")
        body = datagram[HEADER.size :]
        previous = entry.parts.get(number)
        entry.size += len(body) - (len(previous) if previous is not None else 0)
        entry.parts[number] = body
        if entry.size > MAX_FRAME_BYTES:
            del self._pending[serial]
            return self._drop("oversized", f"frame {serial} over {MAX_FRAME_BYTES} bytes")
        if len(entry.parts) < count + 1:
            return None
        del self._pending[serial]
        parts = entry.parts
        payload = b"".join(parts[k] for k in range(1, count + 1))
        try:
            frame = decode_frame(parts[0], payload, serial, recv_time)
        except FrameError as exc:
            return self._drop("bad_head", str(exc))
        self.frames += 1
        self._last_serial = serial
        return frame

    def _progress(self, serial: int) -> tuple[bool, int, float]:
        """Eviction order: frames off the sender's serial sequence first (the next
        SERIAL_WINDOW after the last decoded one are on it), then the fewest packets, then
        the oldest: forged frames go before a real one under way."""
        entry = self._pending[serial]
        last = self._last_serial
        on_sequence = last is not None and 0 < (serial - last) % 2**32 <= SERIAL_WINDOW
        return on_sequence, len(entry.parts), entry.started

    def _expire(self, now: float) -> None:
        for serial in [s for s, p in self._pending.items() if now - p.started > self.max_age]:
            del self._pending[serial]
            self._drop("incomplete", f"frame {serial} incomplete after {self.max_age:g} s")

    def _drop(self, reason: str, why: str) -> None:
        self.dropped[reason] += 1
        self.last_error = why
        return None
