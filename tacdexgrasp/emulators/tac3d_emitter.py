"""A loopback Tac3D emitter: pad readings (from the simulator) sent as Tac3D frames over UDP,
one socket and port per finger, as four Tac3D core processes would send them.

Each reading (pad frame) goes back into the sensor frame through the inverse of the mount
the receiver is configured with, positions in `position_unit` (mm), so that the receiver's
mapping is exercised and must give the reading back. Fields: 3D_Positions (the taxel
centres in the pad plane), 3D_Normals (the reading's normal where pressed, else the pad
normal), 3D_Displacements (0.5 mm per N of taxel force, a stand-in), 3D_Forces,
3D_ResultantForce (the reading's resultant) and 3D_ResultantMoment (of the taxel forces about
the sensor origin, N * position unit). Each socket also answers nothing but counts the
commands it receives (`commands`), `$C` among them.

Faults for the tests: `mute(finger)` (the sensor stops sending), `initializing[finger] = p`
(frames carry InitializeProgress p), and `send_packets` for hand-made packet sequences.
"""

from __future__ import annotations

import socket
import threading

import numpy as np

from tacdexgrasp.backends.rig_config import Mount
from tacdexgrasp.backends.tac3d_wire import encode_frame
from tacdexgrasp.core.types import PadReading, TactileFrame


def free_udp_ports(n: int) -> list[int]:
    """`n` UDP ports on 127.0.0.1 that nothing listens on now."""
    socks = []
    for _ in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        socks.append(s)
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def sensor_fields(
    reading: PadReading, mount: Mount, position_unit: float = 0.001, force_sign: float = 1.0
) -> dict:
    """The Tac3D matrix fields of a pad reading, in the sensor frame of `mount`."""
    R, t = mount.rotation, mount.translation
    rows, cols = reading.taxel_forces.shape[:2]
    n = rows * cols
    xy = reading.taxel_positions.reshape(n, 2)
    pad_points = np.column_stack([xy, np.zeros(n)])
    points = (pad_points - t) @ R / position_unit  # R^T (p - t), row-wise
    forces_pad = reading.taxel_forces.reshape(n, 3)
    forces = force_sign * (forces_pad @ R)
    normal = reading.normal if reading.normal is not None else np.array([0.0, 0.0, 1.0])
    pressed = (-forces_pad[:, 2] > 1e-6)[:, None]
    normals_pad = np.where(pressed, normal, np.array([0.0, 0.0, 1.0]))
    normals = normals_pad @ R
    resultant = force_sign * (R.T @ reading.resultant)
    moment = np.cross(points, forces).sum(axis=0)
    return {
        "3D_Positions": points,
        "3D_Normals": normals,
        "3D_Displacements": 0.5 * forces,
        "3D_Forces": forces,
        "3D_ResultantForce": resultant.reshape(1, 3),
        "3D_ResultantMoment": moment.reshape(1, 3),
    }


class Tac3DEmitter:
    """Sends frames to `host`:`ports[finger]` (loopback by default)."""

    def __init__(
        self,
        ports: dict[str, int],
        host: str = "127.0.0.1",
        sns: dict[str, str] | None = None,
        mounts: dict[str, Mount] | None = None,
        position_unit: float = 0.001,
        force_sign: float = 1.0,
    ):
        self.ports = dict(ports)
        self.host = host
        self.sns = {f: (sns or {}).get(f, f"EMU-{f.upper()}") for f in self.ports}
        self.mounts = {f: (mounts or {}).get(f, Mount()) for f in self.ports}
        self.position_unit, self.force_sign = position_unit, force_sign
        self.socks = {}
        for f in self.ports:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.bind((host, 0))
            sock.setblocking(False)
            self.socks[f] = sock
        self.index = dict.fromkeys(self.ports, 0)
        self.serial = dict.fromkeys(self.ports, 0)
        self.muted: set[str] = set()
        self.initializing: dict[str, int] = {}
        self.commands: dict[str, list[bytes]] = {f: [] for f in self.ports}
        self.sent = dict.fromkeys(self.ports, 0)
        self._lock = threading.Lock()

    def close(self) -> None:
        for sock in self.socks.values():
            sock.close()

    def mute(self, finger: str) -> None:
        """This sensor stops sending."""
        self.muted.add(finger)

    def unmute(self, finger: str) -> None:
        self.muted.discard(finger)

    def send(self, frame: TactileFrame, timestamp: float) -> None:
        """Send every pad of `frame` (except muted ones) as one Tac3D frame each;
        `timestamp` [s] is the head's send time."""
        with self._lock:
            self.poll_commands()
            for finger, reading in frame.pads.items():
                if finger not in self.ports or finger in self.muted:
                    continue
                fields = sensor_fields(
                    reading, self.mounts[finger], self.position_unit, self.force_sign
                )
                if finger in self.initializing:
                    fields["InitializeProgress"] = int(self.initializing[finger])
                self.index[finger] += 1
                self.serial[finger] += 1
                packets = encode_frame(
                    self.sns[finger], self.index[finger], timestamp, fields, self.serial[finger]
                )
                self.send_packets(finger, packets)
                self.sent[finger] += 1

    def send_packets(self, finger: str, packets: list[bytes]) -> None:
        """Send raw datagrams from this finger's socket, in the given order."""
        address = (self.host, self.ports[finger])
        for datagram in packets:
            try:
                self.socks[finger].sendto(datagram, address)
            except OSError:
                pass  # nobody listening (or the buffer is full): UDP drops it

    def poll_commands(self) -> None:
        """Collect the commands (`$C`, ...) sent back to each sensor."""
        for finger, sock in self.socks.items():
            while True:
                try:
                    data, _ = sock.recvfrom(64)
                except (BlockingIOError, InterruptedError, OSError):
                    break
                self.commands[finger].append(data)
