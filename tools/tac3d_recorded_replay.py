"""Replay frames recorded from real Tac3D sensors through the project's receiver, with
garbage between and inside them, and count how many are decoded bit for bit.

The recordings are read in the Tac3D SDK's own layout (one folder per sensor, named by its
SN, holding `3D_Positions.npy`, `3D_Forces.npy`, ... of shape (frames, points, 3), and
`index.npy`, `sendTimestamp.npy`), as the SDK's public example data ships them; nothing of
it is part of this project. Each frame goes out as the sensor sends it (a YAML head, then the
payload in parts), its head written with the data items as flow mappings or as block
mappings in turn, over loopback to a `Tac3DSensors` receiver configured with that SN; after
every frame come a few hostile datagrams (random bytes, heads cut short or malformed, parts
of frames that never complete). A frame counts as decoded when the receiver hands it on
with every matrix equal to the recording's.

    python3 tools/tac3d_recorded_replay.py DIR [DIR ...]   # DIR: a sensor's folder, or above
"""

from __future__ import annotations

import argparse
import random
import sys
import time
from pathlib import Path

import numpy as np

from tacdexgrasp.backends.rig_config import Mount, SensorConfig, SensorsConfig
from tacdexgrasp.backends.tac3d_sensors import Tac3DSensors
from tacdexgrasp.backends.tac3d_wire import HEADER, encode_frame
from tacdexgrasp.emulators.tac3d_emitter import Tac3DEmitter, free_udp_ports

MATRICES = ("3D_Positions", "3D_Normals", "3D_Displacements", "3D_Forces",
            "3D_ResultantForce", "3D_ResultantMoment")
"""The recorded matrices sent with each frame (those a recording has)."""


def sensor_folders(paths: list[Path]) -> list[Path]:
    """Every folder under `paths` that holds a recording of one sensor (a 3D_Forces.npy)."""
    found = []
    for path in paths:
        found += sorted({p.parent for p in Path(path).rglob("3D_Forces.npy")})
    return found


def load_recording(folder: Path) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """(matrices name -> (frames, rows, 3), frame indices, send timestamps [s])."""
    mats = {name: np.load(folder / f"{name}.npy", allow_pickle=False)
            for name in MATRICES if (folder / f"{name}.npy").exists()}
    index = np.load(folder / "index.npy", allow_pickle=False)
    stamps = np.load(folder / "sendTimestamp.npy", allow_pickle=False)
    return mats, index, stamps


def hostile(rng: random.Random, serial: int) -> list[bytes]:
    """A few datagrams no receiver should take: random bytes, a head cut short, a head of
    bad YAML, and the first part of a frame that claims parts that never come."""
    head = b"index: 1\nSN: AD2-0000X\ntimestamp: 0.0\ndata:\n- name: 3D_Forces\n"
    return [
        rng.randbytes(rng.randrange(0, 64)),
        HEADER.pack(serial + 7919, 3, 0) + head[: rng.randrange(1, len(head))],
        HEADER.pack(serial + 7927, 2, 0) + b"index: [1, {\n",
        HEADER.pack(serial + 7933, 65535, 1) + rng.randbytes(512),
    ]


def replay(folder: Path, seed: int = 0) -> dict:
    """Send one sensor's recording (module doc); returns the counts."""
    mats, index, stamps = load_recording(folder)
    n_frames, n_points = mats["3D_Forces"].shape[:2]
    side = int(round(np.sqrt(n_points)))
    if side * side != n_points:
        raise ValueError(f"{folder}: {n_points} points per frame is not a square grid")
    sn = folder.name
    (port,) = free_udp_ports(1)
    config = SensorsConfig((SensorConfig("index", port, sn, Mount()),), grid=(side, side),
                           timeout_s=0.0)
    sensors = Tac3DSensors(config).start()
    emitter = Tac3DEmitter({"index": port})
    decoded: dict[int, dict] = {}
    sensors.on_frame = lambda finger, frame, reading: decoded.__setitem__(
        frame.index, {k: frame.mat(k) for k in mats})
    pad = sensors._pads["index"]
    rng = random.Random(seed)
    sent = 0

    def settle() -> None:  # paced, so that the kernel's buffer never overflows
        end = time.monotonic() + 5.0
        while pad.datagrams < sent and time.monotonic() < end:
            time.sleep(0.0005)

    try:
        for k in range(n_frames):
            fields = {name: m[k].reshape(m.shape[1], m.shape[2]) for name, m in mats.items()}
            serial = 1000 + k
            packets = encode_frame(sn, int(index[k]), float(stamps[k]), fields, serial,
                                   flow_items=k % 2 == 0)
            garbage = hostile(rng, serial)
            cut = rng.randrange(1, len(packets))
            for datagram in packets[:cut] + garbage + packets[cut:]:
                emitter.send_packets("index", [datagram])
                sent += 1
                settle()
        alive = sensors._thread.is_alive()
    finally:
        sensors.close()
        emitter.close()
    equal = sum(
        1 for k in range(n_frames)
        if int(index[k]) in decoded and all(
            np.array_equal(decoded[int(index[k])][name], m[k]) for name, m in mats.items())
    )
    return {"sensor": sn, "frames": n_frames, "decoded_equal": equal, "datagrams": sent,
            "receiver_alive": alive, "dropped": {**pad.assembler.dropped, **pad.dropped}}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("paths", nargs="+", type=Path, help="recording folders")
    args = parser.parse_args(argv)
    folders = sensor_folders(args.paths)
    if not folders:
        print("no recording found (a folder holding 3D_Forces.npy)", file=sys.stderr)
        return 2
    total = good = 0
    for folder in folders:
        r = replay(folder)
        total, good = total + r["frames"], good + r["decoded_equal"]
        drops = {k: v for k, v in r["dropped"].items() if v}
        print(f"{r['sensor']}: {r['decoded_equal']}/{r['frames']} frames decoded equal, "
              f"{r['datagrams']} datagrams, receiver alive {r['receiver_alive']}, dropped {drops}")
    print(f"all: {good}/{total} recorded frames decoded equal")
    return 0 if good == total else 1


if __name__ == "__main__":
    sys.exit(main())
