"""Tac3D sensors over UDP on 127.0.0.1: the wire format decoded natively, the mount mapping
to the pads the controller sees, and the faults (lost, late, repeated, initialising frames,
a sensor that stops sending)."""

from __future__ import annotations

import json
import random
import threading
import time
from argparse import Namespace

import numpy as np
import pytest

from app import hardware_cli
from tacdexgrasp.backends import tac3d_head
from tacdexgrasp.backends.rig_config import Mount, SensorConfig, SensorsConfig
from tacdexgrasp.backends.tac3d_sensors import Tac3DSensors, pad_reading
from tacdexgrasp.backends.tac3d_wire import FrameAssembler, encode_frame
from tacdexgrasp.core.types import FINGERS, PadReading, TactileFrame
from tacdexgrasp.emulators.tac3d_emitter import Tac3DEmitter, free_udp_ports, sensor_fields

GRID = (20, 20)
MOUNTS = {
    "thumb": Mount((0.001, 0.0, 0.0), (np.pi, 0.0, 0.0)),
    "index": Mount((0.0, -0.002, 0.001), (0.0, 0.0, np.pi / 2)),
    "middle": Mount(),
    "ring": Mount((0.0, 0.0, 0.0), (0.1, -0.2, 0.3)),
}
"""Pad-from-sensor mounts: the emitter undoes them, the receiver applies them."""

HEAD = """# a frame head as Tac3D SDK 3.2 writes it
index: 17
SN: "AD2-0046R"
timestamp: 1234.5
msg: ''
data:
- name: 3D_Positions
  type: mat
  dtype: f64
  width: 3
  height: 400
  offset: 0
  length: 9600
- name: InitializeProgress   # not all sensors send it
  type: i32
  offset: 9600
  length: 4
"""


def taxel_grid() -> np.ndarray:
    xs = -0.01 + (np.arange(GRID[0]) + 0.5) * 0.02 / GRID[0]
    return np.stack(np.meshgrid(xs, xs, indexing="ij"), axis=-1)


def pressed(finger: str, force: float = 1.0, at=(8, 11)) -> PadReading:
    """A pad pressed by `force` [N] spread on a 3 x 3 patch, with some tangential force."""
    taxels = np.zeros((*GRID, 3))
    r, c = at
    taxels[r - 1 : r + 2, c - 1 : c + 2] = np.array([0.05, -0.02, -1.0]) * force / 9
    normal = np.array([0.0, 0.1, 1.0]) / np.linalg.norm([0.0, 0.1, 1.0])
    return PadReading(finger, taxels, taxel_grid(), normal)


def config(ports: dict[str, int], **fields) -> SensorsConfig:
    sensors = tuple(SensorConfig(f, ports[f], f"EMU-{f.upper()}", MOUNTS[f]) for f in ports)
    return SensorsConfig(sensors, bind="127.0.0.1", grid=GRID, **fields)


@pytest.fixture
def link():
    """Sensors listening on free loopback ports and an emitter sending to them."""
    ports = dict(zip(FINGERS, free_udp_ports(4), strict=True))
    sensors = Tac3DSensors(config(ports, stale_after_s=0.1, timeout_s=0.4)).start()
    emitter = Tac3DEmitter(ports, mounts=MOUNTS)
    yield sensors, emitter
    sensors.close()
    emitter.close()


def send(emitter, sensors, pads, n: int = 1, period: float = 0.02) -> TactileFrame | None:
    frame = None
    for k in range(n):
        emitter.send(TactileFrame(k * period, k, pads), timestamp=time.monotonic())
        frame = sensors.wait_for_frame(0.3)
    return frame


def test_the_head_is_read_as_yaml_in_any_style_and_checked():
    head = tac3d_head.load(HEAD.encode())
    assert head["index"] == 17 and head["SN"] == "AD2-0046R" and head["timestamp"] == 1234.5
    assert head["msg"] == "" and len(head["data"]) == 2
    item = {"name": "3D_Positions", "type": "mat", "dtype": "f64", "width": 3, "height": 400}
    assert head["data"][0] == {**item, "offset": 0, "length": 9600}
    checked = tac3d_head.check_head(head, 9604)
    assert checked.sn == "AD2-0046R" and checked.index == 17 and checked.timestamp == 1234.5
    assert [i.name for i in checked.items] == ["3D_Positions", "InitializeProgress"]
    assert checked.items[0] == tac3d_head.Item("3D_Positions", "mat", 0, 9600, "f64", 3, 400)
    # the same head with its data items as flow mappings, as some recorded frames are
    flow = tac3d_head.dump(head, flow_items=True)
    assert "- {name: 3D_Positions, type: mat" in flow
    assert tac3d_head.load(flow.encode()) == head == tac3d_head.load(tac3d_head.dump(head).encode())
    # every field checked: type, range, finiteness, the payload's bounds
    bad = [
        ("width: 3", "width: abc", "width"),
        ("width: 3", "width: -1", "width"),
        ("height: 400", "height: -8", "height"),
        ("index: 17", "index: .inf", "index"),
        ('SN: "AD2-0046R"', "SN: [1, 2]", "SN"),
        ("offset: 9600", "offset: 9601", "length"),
        ("length: 9600", "length: 9592", "does not fill"),
        ("dtype: f64", "dtype: f128", "dtype"),
        ("timestamp: 1234.5", "timestamp: .nan", "timestamp"),
    ]
    for old, new, word in bad:
        text = HEAD.replace(old, new, 1)
        assert text != HEAD
        with pytest.raises(tac3d_head.HeadError, match=word):
            tac3d_head.parse_head(text.encode(), 9604)
    with pytest.raises(tac3d_head.HeadError, match="InitializeProgress"):
        tac3d_head.parse_head(b"InitializeProgress: abc\n", 0)
    with pytest.raises(tac3d_head.HeadError, match="deeper than"):
        tac3d_head.load(("- " * 3000 + "1\n").encode())
    with pytest.raises(tac3d_head.HeadError, match="alias"):
        tac3d_head.load(b"a: &x [1]\nb: *x\n")
    with pytest.raises(tac3d_head.HeadError, match="at most"):
        tac3d_head.load(b"#" * (tac3d_head.MAX_HEAD_BYTES + 1))
    with pytest.raises(tac3d_head.HeadError, match="not valid YAML"):
        tac3d_head.load(b"a: [1, 2\n")
    with pytest.raises(tac3d_head.HeadError, match="mapping"):
        tac3d_head.check_head([1, 2], 0)


def test_packets_in_any_order_and_interleaved_frames_are_reassembled():
    fields = sensor_fields(pressed("index"), Mount())
    fields["InitializeProgress"] = 100
    a = encode_frame("SN1", 5, 10.0, fields, serial=5)
    b = encode_frame("SN1", 6, 10.03, fields, serial=6)
    assert len(a) > 20  # 400 x 3 doubles do not fit one packet
    datagrams = a + b
    random.Random(1).shuffle(datagrams)
    assembler = FrameAssembler()
    frames = [f for d in datagrams if (f := assembler.add(d, 1.0)) is not None]
    assert sorted(f.index for f in frames) == [5, 6]
    frame = frames[0]
    assert frame.sn == "SN1" and frame.initialized and frame.initialize_progress == 100
    for name in ("3D_Positions", "3D_Normals", "3D_Displacements", "3D_Forces"):
        assert frame.mat(name).shape == (400, 3)
    assert np.array_equal(frame.mat("3D_Forces"), fields["3D_Forces"])
    assert frame.mat("3D_ResultantForce").shape == (1, 3)
    # a frame that never completes is dropped once newer ones are under way
    assembler = FrameAssembler(max_pending=2)
    for serial in (7, 8, 9):
        for d in encode_frame("SN1", serial, 0.0, fields, serial)[:-1]:
            assembler.add(d, 0.0)
    assert assembler.incomplete == 1
    assert assembler.add(b"\x01\x02", 0.0) is None and assembler.malformed == 1


def test_the_pads_the_controller_sees_are_the_ones_sent(link):
    sensors, emitter = link
    pads = {f: pressed(f, force=1.0 + k) for k, f in enumerate(FINGERS)}
    frame = send(emitter, sensors, pads)
    end = time.monotonic() + 2.0
    while time.monotonic() < end and (frame is None or set(frame.pads) != set(FINGERS)):
        frame = send(emitter, sensors, pads)  # a loaded machine may split the first frame
    assert frame is not None and set(frame.pads) == set(FINGERS)
    for f, sent in pads.items():
        got = frame.pads[f]
        assert got.taxel_forces.shape == (*GRID, 3)
        assert np.allclose(got.taxel_forces, sent.taxel_forces, atol=1e-12)
        assert np.allclose(got.taxel_positions, sent.taxel_positions, atol=1e-12)
        assert np.allclose(got.normal, sent.normal, atol=1e-9)
        assert np.allclose(got.resultant_force, sent.taxel_sum, atol=1e-12)
        assert got.normal_force == pytest.approx(sent.normal_force)
        assert np.allclose(got.center_of_pressure(), sent.center_of_pressure(), atol=1e-12)
    assert sensors.fault is None and all(s["frames"] >= 1 for s in sensors.status().values())


def test_an_idle_pad_has_no_normal():
    idle = PadReading("middle", np.zeros((*GRID, 3)), taxel_grid())
    fields = sensor_fields(idle, Mount())
    frame = FrameAssembler()
    for d in encode_frame("S", 1, 0.0, fields, 1):
        out = frame.add(d, 0.0)
    sc = SensorsConfig((SensorConfig("middle", 1),), grid=GRID)
    reading = pad_reading(out, "middle", sc.sensors[0], sc)
    assert reading.normal is None and reading.normal_force == 0.0


def test_late_repeated_initialising_and_foreign_frames_are_dropped(link):
    sensors, emitter = link
    pads = {"index": pressed("index")}
    fields = sensor_fields(pads["index"], MOUNTS["index"])

    def raw(index: int, sn: str = "EMU-INDEX", **extra):
        emitter.send_packets("index", encode_frame(sn, index, 0.0, {**fields, **extra}, index))
        sensors.wait_for_frame(0.2)

    raw(10)
    raw(12)
    raw(11)  # late
    raw(12)  # repeated
    status = sensors.status()["index"]
    assert status["index"] == 12 and status["dropped"]["out_of_order"] == 2
    raw(13, InitializeProgress=40)
    status = sensors.status()["index"]
    assert status["dropped"]["initializing"] == 1 and status["initialize_progress"] == 40
    raw(14, sn="AD2-9999X")
    assert sensors.status()["index"]["dropped"]["wrong_sn"] == 1
    raw(15)
    assert sensors.status()["index"]["frames"] == 3
    time.sleep(0.6)  # silence, then a small index: the sensor restarted, followed
    raw(1)
    assert sensors.status()["index"]["index"] == 1


def test_a_sensor_that_stops_sending_is_left_out_then_a_fault(link):
    sensors, emitter = link
    pads = {f: pressed(f) for f in FINGERS}
    end = time.monotonic() + 2.0  # every pad heard first (a loaded machine delays the reader)
    frame = send(emitter, sensors, pads, n=3)
    while time.monotonic() < end and (frame is None or set(frame.pads) != set(FINGERS)):
        frame = send(emitter, sensors, pads)
    assert frame is not None and set(frame.pads) == set(FINGERS)
    emitter.mute("ring")
    end = time.monotonic() + 2.0
    frame = None
    while time.monotonic() < end and (frame is None or "ring" in frame.pads):
        frame = send(emitter, sensors, pads, period=0.03)
    assert frame is not None and set(frame.pads) == {"thumb", "index", "middle"}
    while time.monotonic() < end and sensors.fault is None:
        send(emitter, sensors, pads)
    assert sensors.fault is not None
    assert "ring" in sensors.fault and str(emitter.ports["ring"]) in sensors.fault
    assert "index" not in sensors.fault


def test_calibration_goes_back_to_each_sender(link):
    sensors, emitter = link
    end = time.monotonic() + 2.0
    while time.monotonic() < end and any(s["frames"] == 0 for s in sensors.status().values()):
        send(emitter, sensors, {f: pressed(f) for f in FINGERS})
    assert sorted(sensors.calibrate()) == sorted(FINGERS)
    assert sensors.calibrate(["thumb"]) == ["thumb"]
    end = time.monotonic() + 1.0
    while time.monotonic() < end and len(emitter.commands["thumb"]) < 2:
        emitter.poll_commands()
        time.sleep(0.01)
    assert emitter.commands["thumb"] == [b"$C", b"$C"] and emitter.commands["ring"] == [b"$C"]


def listen_args(port: int, **fields) -> Namespace:
    values = dict(frames=1, timeout=1.0, rig_config=None, calibrate=False, json=False)
    values.update(fields)
    return Namespace(hardware_command="tac3d-listen", port=port, bind="127.0.0.1", **values)


def test_tac3d_listen_prints_what_the_controller_would_see(capsys):
    (port,) = free_udp_ports(1)
    emitter = Tac3DEmitter({"index": port}, sns={"index": "AD2-0046R"})
    stop = threading.Event()

    def emit():
        k = 0
        while not stop.is_set() and k < 200:
            emitter.send(TactileFrame(0.0, k, {"index": pressed("index", 2.0)}), 100.0 + k)
            k += 1
            time.sleep(0.02)

    thread = threading.Thread(target=emit, daemon=True)
    thread.start()
    try:
        args = listen_args(port, frames=3, timeout=3.0, calibrate=True, json=True)
        assert hardware_cli.run(args) == 0
    finally:
        stop.set()
        thread.join(timeout=2.0)
    time.sleep(0.05)
    emitter.poll_commands()
    emitter.close()
    assert emitter.commands["index"] == [b"$C"]  # --calibrate, after the first frame
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(lines) == 3
    first = lines[0]
    assert first["SN"] == "AD2-0046R" and first["send_timestamp"] >= 100.0
    assert [line["index"] for line in lines] == sorted(line["index"] for line in lines)
    assert first["resultant_force"] == pytest.approx([0.1, -0.04, -2.0])
    assert first["pad"]["normal_force"] == pytest.approx(2.0)
    assert first["pad"]["center_of_pressure"] == pytest.approx(taxel_grid()[8, 11].tolist())
    assert first["pad"]["normal"][2] > 0.99


def test_tac3d_listen_says_when_nothing_arrives(capsys):
    (port,) = free_udp_ports(1)
    assert hardware_cli.run(listen_args(port, frames=1, timeout=0.2)) == 1
    assert f"no frame on UDP port {port}" in capsys.readouterr().err


# -- what faces the network: bounded reassembly, checked heads, a receiver nothing stops --------
def _fields() -> dict:
    fields = sensor_fields(pressed("index"), Mount())
    fields["InitializeProgress"] = 100
    return fields


def test_reassembly_is_bounded_and_forged_serials_cannot_block_new_frames():
    from tacdexgrasp.backends import tac3d_wire as wire

    now = [0.0]
    assembler = FrameAssembler(clock=lambda: now[0])
    # four 9-byte datagrams with high serials (a frame of one payload packet, never finished)
    for i in range(4):
        assert assembler.add(wire.HEADER.pack(0xFFFFFFF0 + i, 1, 0) + b"x", 0.0) is None
    # a real frame (serial 3, below all of them: a sensor that restarted) still comes through
    frames = [assembler.add(d, 0.0) for d in encode_frame("SN1", 3, 0.0, _fields(), 3)]
    assert frames[-1] is not None and frames[-1].index == 3 and frames[-1].serial == 3
    # a frame that claims 65535 parts is refused at its first packet; one that gathers more
    # than MAX_FRAME_BYTES is dropped, and the pending bytes stay bounded throughout
    part = b"\0" * 60000
    assert assembler.add(wire.HEADER.pack(77, 65535, 1) + part, 0.0) is None
    assert assembler.dropped["oversized"] == 1 and assembler.pending_bytes < 100
    for k in range(1, 40):
        assembler.add(wire.HEADER.pack(78, 1000, k) + part, 0.0)
        assert assembler.pending_bytes <= wire.MAX_PENDING * wire.MAX_FRAME_BYTES
    assert assembler.dropped["oversized"] >= 2 and assembler.pending_bytes <= 21 * 60000
    # frames left incomplete expire after MAX_AGE
    now[0] = 10.0
    assert assembler.add(wire.HEADER.pack(5, 2, 0) + b"a: 1", 0.0) is None
    assert assembler.pending_bytes == 4 and assembler.incomplete >= 3
    assert assembler.last_error


def _crafted(rng: random.Random) -> list[list[bytes]]:
    """Datagram sequences that stopped or blinded the old receiver, and random ones."""
    from tacdexgrasp.backends import tac3d_wire as wire

    def frame(head: str, payload: bytes = b"\0" * 8, serial: int = 900) -> list[bytes]:
        return [wire.HEADER.pack(serial, 1, 0) + head.encode(), wire.HEADER.pack(serial, 1, 1)
                + payload]

    item = "data:\n- {name: 3D_Forces, type: mat, dtype: f64, width: %s, height: %s, offset: 0, "
    item += "length: 8}\n"
    sequences = [
        frame("SN: EMU-INDEX\nindex: 1\n" + item % ("abc", 1)),
        frame("SN: EMU-INDEX\nindex: 1\n" + item % (-1, -8)),
        frame("SN: EMU-INDEX\nindex: .inf\n"),
        frame("SN: EMU-INDEX\nindex: 5\nInitializeProgress: abc\n"),
        frame("SN: EMU-INDEX\ndata:\n- {name: InitializeProgress, type: f64, offset: 0, "
              "length: 8}\n", b"\0\0\0\0\0\0\xf8\x7f"),  # a NaN progress
        frame("- " * 3000 + "x\n"),
        frame("[" * 3000 + "]" * 3000),
        frame("a: &a [1, 2]\nb: [*a, *a, *a]\n"),
        frame("SN: EMU-INDEX\nindex: 99999999999999999999999\n"),
        frame("k: " + "v" * 20000 + "\n"),  # a head over MAX_HEAD_BYTES
        frame("SN: EMU-INDEX\ndata: 7\n"),
        frame("SN: EMU-INDEX\nindex: 2\ndata:\n- {name: a, type: f64, offset: 4, length: 8}\n"),
        frame("SN: EMU-INDEX\ntimestamp: 2001-02-30\n"),
        frame("\xff\xfe garbage", b""),
        [wire.HEADER.pack(0xFFFFFFF0 + i, 1, 0) + b"x" for i in range(4)],
        [wire.HEADER.pack(4242, 65535, k) + b"\0" * 60000 for k in range(1, 4)],
        [wire.HEADER.pack(4243, 200, k) + b"\0" * 60000 for k in range(1, 20)],
        [b"", b"\x01", b"\x00" * 7],
        [wire.HEADER.pack(11, 1, 5)],  # a packet number above the count
        encode_frame("EMU-INDEX", 10**9, 0.0, {"3D_Positions": np.zeros((400, 3)),
                                               "3D_Forces": np.full((400, 3), 1e308)}, 901),
    ]
    for _ in range(40):
        n = rng.randrange(1, 4)
        sequences.append([
            rng.randbytes(rng.randrange(0, 64)) if rng.random() < 0.3 else
            wire.HEADER.pack(rng.getrandbits(32), rng.randrange(0, 8), rng.randrange(0, 8))
            + rng.randbytes(rng.randrange(0, 1500))
            for _ in range(n)
        ])
    return sequences


def test_no_datagram_stops_the_receiver_and_every_valid_frame_is_decoded():
    """Loopback fuzz: crafted and random datagrams, before, between and inside valid frames
    (block and flow-style heads); every valid frame is decoded, memory stays bounded, the
    drops are counted by reason, and a frame with a foreign SN does not redirect $C."""
    import socket

    from tacdexgrasp.backends import tac3d_wire as wire

    rng = random.Random(25)
    (port,) = free_udp_ports(1)
    sensors = Tac3DSensors(config({"index": port}, timeout_s=0.0)).start()
    emitter = Tac3DEmitter({"index": port}, mounts=MOUNTS)
    spoofer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    spoofer.bind(("127.0.0.1", 0))
    spoofer.setblocking(False)
    decoded, sent = [], 0
    sensors.on_frame = lambda finger, frame, reading: decoded.append(frame.index)
    fields = sensor_fields(pressed("index"), MOUNTS["index"])
    pad = sensors._pads["index"]

    def settle(n_sent: int) -> None:  # paced: the kernel's buffer never overflows
        end = time.monotonic() + 5.0
        while pad.datagrams < n_sent and time.monotonic() < end:
            time.sleep(0.001)

    peak = 0
    try:
        for k, garbage in enumerate(_crafted(rng)):
            index = k + 1
            packets = encode_frame("EMU-INDEX", index, 0.0, fields, serial=1000 + index,
                                   flow_items=k % 2 == 1)
            cut = rng.randrange(1, len(packets))
            mixed = packets[:cut] + garbage[:4] + packets[cut:] if len(garbage) <= 4 else (
                garbage + packets)
            for datagram in mixed:
                emitter.send_packets("index", [datagram])
                sent += 1
                if len(datagram) > 8000:
                    settle(sent)
            settle(sent)
            peak = max(peak, pad.assembler.pending_bytes)
            assert sensors._thread.is_alive()
        # a frame from another SN, sent from another address, is dropped and not followed
        spoof = encode_frame("AD2-9999X", 10**6, 0.0, fields, serial=5)
        for datagram in spoof:
            spoofer.sendto(datagram, ("127.0.0.1", port))
            sent += 1
        settle(sent)
        assert sensors.calibrate() == ["index"]
        time.sleep(0.05)
        emitter.poll_commands()
        assert emitter.commands["index"] == [b"$C"]
        assert _nothing(spoofer)
    finally:
        sensors.close()
        emitter.close()
        spoofer.close()
    n_valid = len(_crafted(random.Random(25)))
    assert decoded == list(range(1, n_valid + 1)), decoded
    assert peak <= wire.MAX_PENDING * wire.MAX_FRAME_BYTES
    drops = {**pad.assembler.dropped, **pad.dropped}  # kept after close
    print("fuzz drops:", drops, "peak pending bytes:", peak, "datagrams:", sent)
    assert drops["bad_head"] >= 12 and drops["oversized"] >= 2 and drops["malformed"] >= 3
    assert drops["wrong_sn"] == 1 and drops["bad"] == 1 and drops["error"] == 0


def _nothing(sock) -> bool:
    try:
        sock.recv(16)
    except BlockingIOError:
        return True
    return False


def test_tac3d_listen_goes_on_after_a_bad_head_and_counts_the_drop(capsys):
    """The issue's repro: one bad head and an 8-byte part, then three valid frames."""
    from tacdexgrasp.backends import tac3d_wire as wire

    (port,) = free_udp_ports(1)
    emitter = Tac3DEmitter({"index": port}, sns={"index": "AD2-0046R"})
    stop = threading.Event()

    def emit():
        time.sleep(0.3)  # the listener is up
        bad_width = "data:\n- {name: 3D_Forces, type: mat, width: abc, height: 1, length: 8}\n"
        for head in (bad_width, "InitializeProgress: abc"):
            emitter.send_packets("index", [wire.HEADER.pack(9, 1, 0) + head.encode(),
                                           wire.HEADER.pack(9, 1, 1) + b"\0" * 8])
        k = 0
        while not stop.is_set() and k < 100:
            emitter.send(TactileFrame(0.0, k, {"index": pressed("index")}), 10.0 + k)
            k += 1
            time.sleep(0.03)

    thread = threading.Thread(target=emit, daemon=True)
    thread.start()
    try:
        assert hardware_cli.run(listen_args(port, frames=3, timeout=3.0)) == 0
    finally:
        stop.set()
        thread.join(timeout=2.0)
        emitter.close()
    captured = capsys.readouterr()
    assert len(captured.out.splitlines()) == 3
    assert f"dropped on UDP port {port}: 2 bad_head" in captured.err
