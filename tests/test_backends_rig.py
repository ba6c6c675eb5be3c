"""The real rig built from its config file (through `rigs.build_rig_from_config`), on a light
emulated rig: the Dynamixel bus on a pseudo-terminal with simple servos, Tac3D frames on the
loopback, a fixed wrist. Faults stop the rig with the reason; `hardware check` says what
answers."""

from __future__ import annotations

import os
import threading
import time
from argparse import Namespace
from dataclasses import replace

import numpy as np
import pytest

from app import hardware_cli
from tacdexgrasp.backends import dynamixel_protocol as dxl
from tacdexgrasp.backends.hardware_rig import RigFault, RigStartError, build_hardware_rig
from tacdexgrasp.backends.rig_config import (
    HandConfig,
    RigConfig,
    RigConfigError,
    SensorConfig,
    SensorsConfig,
    dump_rig_config,
    load_rig_config,
)
from tacdexgrasp.core.types import FINGERS, PadReading, TactileFrame
from tacdexgrasp.emulators.dynamixel_emulator import DynamixelBusEmulator, FirstOrderServos
from tacdexgrasp.emulators.tac3d_emitter import Tac3DEmitter, free_udp_ports
from tacdexgrasp.episode import Episode, EpisodeConfig, Stage
from tacdexgrasp.hand.leap_hand import URDF_PATH
from tacdexgrasp.runtime.rigs import build_rig_from_config

pytest.importorskip("dynamixel_sdk")

EXAMPLE = URDF_PATH.parents[2] / "docs" / "rig.example.toml"


class PadStream:
    """Idle pads sent at 30 Hz from a thread, as four Tac3D cores would."""

    def __init__(self, ports: dict[str, int]):
        self.emitter = Tac3DEmitter(ports)
        xs = -0.01 + (np.arange(20) + 0.5) * 0.001
        grid = np.stack(np.meshgrid(xs, xs, indexing="ij"), axis=-1)
        self.pads = {f: PadReading(f, np.zeros((20, 20, 3)), grid) for f in FINGERS}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        k = 0
        while not self._stop.wait(1 / 30) and k < 3000:
            self.emitter.send(TactileFrame(k / 30, k, self.pads), time.time())
            k += 1

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.emitter.close()


@pytest.fixture
def light_rig(tmp_path):
    """(config path, bus emulator, pad stream) of a light emulated rig."""
    bus = DynamixelBusEmulator(FirstOrderServos(q0=np.full(16, 0.1))).start()
    ports = dict(zip(FINGERS, free_udp_ports(4), strict=True))
    stream = PadStream(ports)
    sensors = tuple(SensorConfig(f, p, stream.emitter.sns[f]) for f, p in ports.items())
    config = RigConfig(
        hand=HandConfig(port=bus.port, read_rate_hz=50, watchdog_s=0.5),
        sensors=SensorsConfig(sensors, bind="127.0.0.1", timeout_s=0.5),
        object="white_box",
    )
    path = tmp_path / "rig.toml"
    path.write_text(dump_rig_config(config))
    yield path, bus, stream
    stream.close()
    bus.stop()


def test_the_example_config_is_valid_and_errors_name_the_field(tmp_path):
    config = load_rig_config(EXAMPLE)
    assert config.hand.estop == "open" and config.hand.current_limit_ma == 550
    assert config.sensors.bind == "127.0.0.1"  # not every network unless the file says so
    ports = {s.finger: s.port for s in config.sensors.sensors}
    assert ports == {"index": 9988, "middle": 9989, "ring": 9990, "thumb": 9991}
    assert config.arm.type == "fixed" and config.camera.point_cloud is None
    path = tmp_path / "rig.toml"
    path.write_text(dump_rig_config(config))
    assert replace(load_rig_config(path), path=None) == replace(config, path=None)
    for text, words in (
        ('[hand]\nestop = "brake"\n', ["[hand] field 'estop'", "open, torque_off"]),
        ("[hand]\nids = [0, 1]\n", ["[hand] field 'ids'", "16"]),
        ("[sensors.index]\nprot = 9988\n", ["[sensors.index]", "'prot'"]),
        ('[arm]\ntype = "ur"\n', ["[arm] field 'host'"]),
        ("[hand]\nbaud = 'fast'\n", ["[hand] field 'baud'", "integer"]),
        ("[wrist]\n", ["'wrist'", "valid"]),
        ('[sensors]\nbind = "lab"\n', ["[sensors] field 'bind'", "IPv4 address"]),
    ):
        path.write_text(text)
        with pytest.raises(RigConfigError) as info:
            load_rig_config(path)
        assert all(w in str(info.value) for w in words), (text, str(info.value))


def test_a_rig_from_its_config_file_runs_behind_the_rig_interface(light_rig):
    path, bus, stream = light_rig
    rig = build_rig_from_config(path)
    try:
        assert rig.truth is None and rig.taxel_grid == (20, 20) and rig.tactile_rate_hz == 30
        assert rig.object_spec.name == "white_box"
        frame = rig.wait_for_frame()
        assert set(frame.pads) == set(FINGERS)
        assert frame.pads["ring"].taxel_forces.shape == (20, 20, 3)
        t0 = rig.time
        rig.wait(0.2)
        assert rig.time - t0 >= 0.2
        state = rig.hand.joint_state()
        assert np.allclose(state.q, 0.1, atol=0.01)
        assert all(bus.register(i, dxl.ADDR_TORQUE_ENABLE, 1) == 1 for i in range(16))
        rates = rig.rates()
        assert rates["hand"]["read_hz"] > 5 and min(rates["tactile_hz"].values()) > 5
        assert "hand read" in rig.status_line() and "fixed wrist" in rig.status_line()
        assert "dropped" not in rig.status_line()
        stream.emitter.send_packets("ring", [b"\x01\x02"])  # a stray datagram: counted
        end = time.monotonic() + 2.0
        while time.monotonic() < end and "dropped" not in rig.status_line():
            time.sleep(0.01)
        assert "(dropped: 1 malformed)" in rig.status_line()
        # no camera: the prediction stage fails and says what to do instead
        episode = Episode(EpisodeConfig(object="white_box"), rig=rig)
        assert episode.predict() is None and episode.stage == Stage.FAILED
        assert "grasp file" in episode.failure
        rig.estop()
        assert not rig.hand.command(np.zeros(16))
        rig.rearm()
        assert rig.hand.command(np.zeros(16))
    finally:
        rig.close()


def test_a_lost_servo_stops_the_rig_with_the_reason(light_rig):
    path, bus, _ = light_rig
    rig = build_rig_from_config(path)
    try:
        rig.wait_for_frame()
        bus.silence([9])
        with pytest.raises(RigFault, match=r"9 \(ring_mcp_flex\)"):
            for _ in range(100):
                rig.wait_for_frame()
        assert rig.hand.estopped
        with pytest.raises(RigFault):
            rig.rearm()
    finally:
        rig.close()


def test_a_silent_sensor_stops_the_rig_with_the_reason(light_rig):
    path, _, stream = light_rig
    rig = build_rig_from_config(path)
    try:
        rig.wait_for_frame()
        stream.emitter.mute("middle")
        with pytest.raises(RigFault, match="middle"):
            for _ in range(100):
                rig.wait_for_frame()
    finally:
        rig.close()


def test_a_missing_sensor_is_reported_before_any_motor_moves(light_rig):
    path, bus, stream = light_rig
    stream.emitter.mute("thumb")
    time.sleep(0.1)
    config = load_rig_config(path)
    with pytest.raises(RigStartError, match=r"thumb \(UDP port"):
        build_hardware_rig(config, first_frames_timeout=1.0)
    assert all(bus.register(i, dxl.ADDR_TORQUE_ENABLE, 1) == 0 for i in range(16))


def test_hardware_check_says_what_answers_and_what_is_missing(light_rig, capsys):
    path, bus, stream = light_rig
    args = Namespace(hardware_command="check", rig_config=str(path), seconds=0.6, json=False)
    stray = threading.Thread(target=_stray_heads, args=(stream.emitter, "index", 0.3))
    stray.start()
    assert hardware_cli.run(args) == 0
    stray.join()
    out = capsys.readouterr().out
    assert "bad_head" in out and "dropped:" in out, out
    assert "16 of 16 servos answer" in out and "fast sync read of all servos" in out
    assert "index sensor on UDP port" in out and "frames/s" in out
    assert "no arm" in out and "everything answers" in out
    bus.silence([3])
    stream.emitter.mute("ring")
    time.sleep(0.1)
    assert hardware_cli.run(args) == 1
    out = capsys.readouterr().out
    assert "MISSING" in out and "3 (index_dip)" in out
    assert "ring sensor on UDP port" in out and "no frames" in out
    assert torque_untouched(bus)


def _stray_heads(emitter, finger: str, seconds: float) -> None:
    """Frames with a bad head on one sensor's port for `seconds` (a thread's body)."""
    from tacdexgrasp.backends.tac3d_wire import HEADER

    end = time.monotonic() + seconds
    while time.monotonic() < end:
        emitter.send_packets(finger, [HEADER.pack(7, 1, 0) + b"index: .inf\n",
                                      HEADER.pack(7, 1, 1) + b"\0" * 8])
        time.sleep(0.02)


def torque_untouched(bus) -> bool:
    return all(bus.register(i, dxl.ADDR_TORQUE_ENABLE, 1) == 0 for i in range(16))


def torque_goes_off(bus, within: float = 1.0) -> bool:
    """Whether every servo's torque is off within `within` [s]: a torque-off is a sync write,
    which the servos do not answer, so the emulator may apply it after the write returned."""
    end = time.monotonic() + within
    while not torque_untouched(bus) and time.monotonic() < end:
        time.sleep(0.01)
    return torque_untouched(bus)


# -- the real rig behind `run --rig-config`, the Episode's E-stop and the console --------------
GRASP = URDF_PATH.parents[2] / "tests" / "data" / "backends_white_box_grasp.json"


def _silence_once_torque_is_on(bus, ids, after: float) -> threading.Thread:
    """Silence servos `ids` `after` [s] once the hand has enabled its torque (a thread)."""

    def run() -> None:
        end = time.monotonic() + 20.0
        while time.monotonic() < end and bus.register(0, dxl.ADDR_TORQUE_ENABLE, 1) != 1:
            time.sleep(0.01)
        time.sleep(after)
        bus.silence(ids)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_run_on_a_rig_config_ends_a_rig_fault_in_one_line_and_stops_safely(light_rig, capsys):
    from app.cli import main
    from tacdexgrasp.backends.leap_motor import joint_to_units

    path, bus, _ = light_rig
    thread = _silence_once_torque_is_on(bus, [9], after=0.5)
    code = main(["run", "--rig-config", str(path), "--grasp", str(GRASP), "--scenario",
                 "lift_hold"])
    thread.join()
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("tacdexgrasp run: error: rig fault:") and "9 (ring_mcp_flex)" in err[0]
    # stopped safely: the E-stop policy ("open": the open pose under the current limit), and
    # torque left on as the policy wants (a faulted bus is not trusted to turn it off)
    goals = [bus.register(i, dxl.ADDR_GOAL_POSITION, 4) for i in range(16) if i != 9]
    open_units = np.delete(joint_to_units(np.zeros(16), np.zeros(16)), 9)
    assert np.allclose(goals, open_units, atol=2)


def test_run_on_a_rig_config_needs_a_grasp(light_rig, capsys):
    from app.cli import main

    path, bus, _ = light_rig
    assert main(["run", "--rig-config", str(path)]) == 2
    assert "--rig-config needs --grasp" in capsys.readouterr().err
    assert torque_untouched(bus)  # refused before the rig started


def test_the_episode_estop_reaches_the_rig_and_a_rig_fault_ends_the_episode(light_rig):
    from tacdexgrasp.episode import StageError

    path, bus, _ = light_rig
    rig = build_rig_from_config(path)
    try:
        episode = Episode(EpisodeConfig(object="white_box"), rig=rig)
        episode.tick()
        episode.estop()
        assert episode.stage == Stage.ESTOP and rig.hand.estopped
        episode.rearm()
        assert episode.stage == Stage.IDLE and not rig.hand.estopped
        bus.silence([2])
        for _ in range(60):
            record = episode.tick()
            if episode.rig_fault:
                break
        assert "2 (index_pip)" in episode.rig_fault and episode.stage == Stage.FAILED
        assert episode.failure.startswith("rig fault:") and episode.estopped
        assert any(f.kind == "rig" for f in episode.faults) and record.faults
        with pytest.raises(StageError, match="restart the rig"):
            episode.rearm()
        episode.tick()  # a faulted rig keeps answering ticks with the last record
    finally:
        rig.close()


def test_the_console_drives_the_rig_of_a_config(light_rig):
    from app.console.options import add_arguments, config_from_args
    from tacdexgrasp.runtime.rigs import close_shared_rigs, taxel_positions

    path, _, _ = light_rig
    import argparse

    args = add_arguments(argparse.ArgumentParser()).parse_args(["--rig-config", str(path)])
    try:
        config = config_from_args(args)
        assert config.rig == str(path)
        first, second = Episode(config), Episode(config)  # a Reset: the same rig, shared
        assert first.rig is second.rig and first.truth is None
        assert "hand read" in first.rig_status() and "tactile" in second.rig_status()
        first.estop()
        assert Episode(config).stage == Stage.ESTOP  # a Reset does not re-arm the hand
        assert taxel_positions(config.rig).shape == (20, 20, 2)
    finally:
        close_shared_rigs()
    bad = add_arguments(argparse.ArgumentParser()).parse_args(["--rig-config", "rig.json"])
    with pytest.raises(ValueError, match="--rig-config"):
        config_from_args(bad)


def test_the_console_sends_the_sensors_calibration_only_with_the_hand_open(light_rig):
    from types import SimpleNamespace

    from app.console import commands as c
    from app.console.actions import apply
    from app.console.commands import Refused
    from tacdexgrasp.runtime.rigs import close_shared_rigs

    path, _, stream = light_rig
    try:
        episode = Episode(replace(EpisodeConfig(object="white_box"), rig=str(path)))
        loop = SimpleNamespace(episode=episode)
        end = time.monotonic() + 3.0
        status = episode.rig.sensors.status
        while time.monotonic() < end and any(s["frames"] == 0 for s in status().values()):
            time.sleep(0.05)
        assert episode.can("calibrate")
        text = apply(loop, c.CalibrateSensors())
        assert all(f in text for f in FINGERS)
        end = time.monotonic() + 2.0
        while time.monotonic() < end and any(not stream.emitter.commands[f] for f in FINGERS):
            stream.emitter.poll_commands()
            time.sleep(0.01)
        assert all(stream.emitter.commands[f] == [b"$C"] for f in FINGERS)
        episode.stage = Stage.GRASPED  # as if the fingers held the object
        assert not episode.can("calibrate")
        with pytest.raises(Refused, match="not allowed in stage 'grasped'"):
            apply(loop, c.CalibrateSensors())
    finally:
        close_shared_rigs()
    simulated = SimpleNamespace(episode=Episode(EpisodeConfig(object="white_box", rig="ideal")))
    assert not simulated.episode.can("calibrate")
    with pytest.raises(Refused, match="simulated"):
        apply(simulated, c.CalibrateSensors())


def test_a_real_rig_reports_the_torque_of_its_files_current_and_the_caps_follow(light_rig):
    path, _, _ = light_rig
    text = path.read_text().replace("current_limit_ma = 550", "current_limit_ma = 400")
    assert text != path.read_text()
    path.write_text(text)
    rig = build_rig_from_config(path)
    try:
        assert rig.hand.torque_limit == pytest.approx(0.40 * 0.93 / 1.80)
        episode = Episode(EpisodeConfig(object="white_box", method="robust"), rig=rig)
        assert episode.method.params.get("joint_torque_cap") == pytest.approx(0.40 * 0.93 / 1.8)
    finally:
        rig.close()


# -- a sensor fault under estop = "open": the hand opens before anything else -------------------
CLOSED = np.array([0.0, 0.9, 0.8, 0.6] * 3 + [0.5, 0.6, 0.5, 0.5])
"""[rad] a closed grip, far from the open pose (zeros)."""

RUNS = int(os.environ.get("TDG_SENSOR_FAULT_RUNS", "3"))
"""Sensor faults per test run (20 of 20 were measured once with TDG_SENSOR_FAULT_RUNS=20)."""


def _registers(bus, address: int) -> np.ndarray:
    return np.array([bus.register(i, address, 4, signed=True) for i in range(16)])


def test_a_sensor_fault_opens_the_hand_before_the_torque_goes_off(light_rig):
    from tacdexgrasp.backends.leap_motor import joint_to_units

    path, bus, stream = light_rig
    open_units = joint_to_units(np.zeros(16), np.zeros(16))
    closed_units = joint_to_units(CLOSED, np.zeros(16))
    for run in range(RUNS):
        stream.emitter.unmute("ring")
        rig = build_rig_from_config(path)
        try:
            assert rig.hand.command(CLOSED)
            end = time.monotonic() + 3.0
            while time.monotonic() < end and np.abs(_registers(
                    bus, dxl.ADDR_PRESENT_POSITION) - closed_units).max() > 20:
                rig.wait(0.02)
            assert np.abs(_registers(bus, dxl.ADDR_PRESENT_POSITION) - closed_units).max() <= 20
            stream.emitter.mute("ring")
            with pytest.raises(RigFault, match="ring"):
                for _ in range(200):
                    rig.wait_for_frame()
        finally:
            rig.close()
        # read from the emulated servos: every goal at the open pose, every joint there, and
        # only then torque off (the config's torque_off_on_close)
        goals, present = (_registers(bus, a) for a in (dxl.ADDR_GOAL_POSITION,
                                                       dxl.ADDR_PRESENT_POSITION))
        assert np.abs(goals - open_units).max() <= 2, (run, goals)
        assert np.abs(present - open_units).max() <= 40, (run, present)  # 0.05 rad = 33 units
        assert rig.hand.open_reached is True
        assert torque_goes_off(bus), run


def test_a_rig_fault_is_one_line_with_its_cause_even_without_pytest_logging(
        light_rig, capsys, monkeypatch):
    """Bad CRC replies are not a bus that stopped answering; the library's log records do not
    add lines of their own (logging's last-resort handler is what a plain shell sees)."""
    import logging

    from app.cli import main

    monkeypatch.setattr(logging.getLogger(), "handlers", [])  # as outside pytest
    path, bus, _ = light_rig

    def corrupt_once_torque_is_on() -> None:
        end = time.monotonic() + 20.0
        while time.monotonic() < end and bus.register(0, dxl.ADDR_TORQUE_ENABLE, 1) != 1:
            time.sleep(0.01)
        time.sleep(0.5)
        bus.corrupt(10**6)

    thread = threading.Thread(target=corrupt_once_torque_is_on, daemon=True)
    thread.start()
    code = main(["run", "--rig-config", str(path), "--grasp", str(GRASP), "--scenario",
                 "lift_hold"])
    thread.join()
    bus.corrupt(-10**6)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert "corrupted packets (bad CRC)" in err[0] and "stopped answering" not in err[0], err
