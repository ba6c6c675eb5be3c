"""A flood against the Tac3D receiver on the loopback, to measure its memory bound and what
still gets through (run once by hand; the suite has a short, paced version).

    python3 tools/tac3d_flood.py --seconds 60

Four sensors listen on free loopback ports and get valid frames at 30 Hz each (as four
Tac3D cores send them), while a second process sends crafted and random datagrams to the
same ports as fast as it can: forged high serials, frames that claim 65535 parts of 60 kB,
heads with bad fields, deep nesting and aliases, and random bytes. Printed: the receiver
process's peak resident memory, the reassembly's peak pending bytes, the valid frames sent
and decoded, and the drops by reason.
"""

from __future__ import annotations

import argparse
import multiprocessing
import random
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from tacdexgrasp.backends import tac3d_wire as wire  # noqa: E402
from tacdexgrasp.backends.rig_config import SensorConfig, SensorsConfig  # noqa: E402
from tacdexgrasp.backends.tac3d_sensors import Tac3DSensors  # noqa: E402
from tacdexgrasp.core.types import FINGERS, PadReading, TactileFrame  # noqa: E402
from tacdexgrasp.emulators.tac3d_emitter import Tac3DEmitter, free_udp_ports  # noqa: E402


def garbage(rng: random.Random) -> list[bytes]:
    """One burst of hostile datagrams."""
    h = wire.HEADER.pack
    serial = rng.getrandbits(32)
    heads = [
        "SN: X\nindex: 1\ndata:\n- {name: F, type: mat, dtype: f64, width: abc, height: 1}\n",
        "index: .inf\n",
        "InitializeProgress: abc\n",
        "- " * 3000 + "x\n",
        "a: &a [1]\nb: [*a, *a]\n",
        "data:\n- {name: F, type: mat, dtype: f64, width: -1, height: -8, offset: 0}\n",
    ]
    kind = rng.randrange(6)
    if kind == 0:
        return [h(0xFFFFFFF0 + rng.randrange(16), 1, 0) + b"x"]
    if kind == 1:
        return [h(serial, 65535, rng.randrange(1, 65535)) + b"\0" * 60000]
    if kind == 2:
        return [h(serial, 40, k) + b"\0" * 1400 for k in range(1, 30)]
    if kind == 3:
        head = rng.choice(heads).encode()
        return [h(serial, 1, 0) + head, h(serial, 1, 1) + b"\0" * 8]
    if kind == 4:
        return [rng.randbytes(rng.randrange(0, 1500))]
    return [h(serial, rng.randrange(0, 9), rng.randrange(0, 9)) + rng.randbytes(200)]


def flood(ports: list[int], seconds: float, counter) -> None:
    """The attacker: another process sending as fast as it can."""
    import socket

    rng = random.Random(1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    end = time.monotonic() + seconds
    n = 0
    while time.monotonic() < end:
        port = ports[n % len(ports)]
        for datagram in garbage(rng):
            try:
                sock.sendto(datagram, ("127.0.0.1", port))
            except OSError:
                pass
            n += 1
    counter.value = n


def peak_rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    args = parser.parse_args()
    ports = dict(zip(FINGERS, free_udp_ports(4), strict=True))
    sensors_config = tuple(SensorConfig(f, p, f"EMU-{f.upper()}") for f, p in ports.items())
    sensors = Tac3DSensors(SensorsConfig(sensors_config, bind="127.0.0.1", timeout_s=0.0))
    decoded = dict.fromkeys(FINGERS, 0)

    def count(finger, frame, reading) -> None:
        decoded[finger] += 1

    sensors.on_frame = count
    sensors.start()
    emitter = Tac3DEmitter(ports)
    xs = -0.01 + (np.arange(20) + 0.5) * 0.001
    grid = np.stack(np.meshgrid(xs, xs, indexing="ij"), axis=-1)
    pads = {f: PadReading(f, np.zeros((20, 20, 3)), grid) for f in FINGERS}
    rss_before = peak_rss_mb()
    counter = multiprocessing.Value("q", 0)
    attacker = multiprocessing.Process(target=flood, args=(list(ports.values()), args.seconds,
                                                           counter))
    attacker.start()
    peak_pending, k = 0, 0
    t0 = time.monotonic()
    while time.monotonic() - t0 < args.seconds:
        emitter.send(TactileFrame(k / 30, k, pads), time.time())
        k += 1
        peak_pending = max(peak_pending, *(p.assembler.pending_bytes
                                           for p in sensors._pads.values()))
        time.sleep(max(t0 + k / 30 - time.monotonic(), 0.0))
    attacker.join()
    time.sleep(0.2)
    drops = sensors.drops()
    alive = sensors._thread is not None and sensors._thread.is_alive()
    sensors.close()
    emitter.close()
    print(f"flood: {counter.value} hostile datagrams in {args.seconds:g} s to 4 ports")
    print(f"receiver thread alive at the end: {alive}")
    print(f"valid frames: {k} sent per sensor; decoded {decoded}")
    print(f"peak RSS {peak_rss_mb():.1f} MB (before the flood {rss_before:.1f} MB); peak "
          f"pending reassembly {peak_pending / 1e6:.2f} MB on one port (bound "
          f"{wire.MAX_PENDING * wire.MAX_FRAME_BYTES / 2**20:.0f} MiB per port)")
    print(f"drops by reason: {drops}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
