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
from tacdexgrasp.backends.tac3d_emitter import Tac3DEmitter, free_udp_ports, sensor_fields
from tacdexgrasp.backends.tac3d_sensors import Tac3DSensors, pad_reading
from tacdexgrasp.backends.tac3d_wire import FrameAssembler, encode_frame
from tacdexgrasp.types import FINGERS, PadReading, TactileFrame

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
