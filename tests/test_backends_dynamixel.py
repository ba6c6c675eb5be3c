"""The LEAP hand over dynamixel-sdk, against a Protocol 2.0 bus emulated on a pseudo-terminal:
the SDK's own packets, CRCs and timeouts run for real."""

from __future__ import annotations

import time

import numpy as np
import pytest

from tacdexgrasp.backends import dynamixel_protocol as dxl
from tacdexgrasp.backends.dynamixel_bus import BusError
from tacdexgrasp.backends.leap_dynamixel import LeapDynamixelHand
from tacdexgrasp.backends.leap_motor import (
    RAD_PER_UNIT,
    joint_to_units,
    units_to_joint,
    urdf_joint_limits,
)
from tacdexgrasp.backends.rig_config import HandConfig
from tacdexgrasp.emulators.dynamixel_emulator import DynamixelBusEmulator, FirstOrderServos

pytest.importorskip("dynamixel_sdk")

OFFSETS = np.linspace(-0.05, 0.05, 16)
"""Motor offsets [rad] the emulated hand is built with and the config knows."""


def wait_until(condition, timeout: float = 3.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.01)
    return condition()


@pytest.fixture
def bus():
    emulator = DynamixelBusEmulator(FirstOrderServos(q0=np.full(16, 0.2)), offsets=OFFSETS)
    with emulator:
        yield emulator


def start_hand(emulator, **fields) -> LeapDynamixelHand:
    config = HandConfig(port=emulator.port, offsets=tuple(OFFSETS), read_rate_hz=100, **fields)
    return LeapDynamixelHand(config).start()


def test_protocol_crc_stuffing_and_packets():
    # the e-manual's read example: id 1, read 4 bytes from 132
    assert dxl.packet(1, dxl.READ, bytes((0x84, 0, 4, 0))).hex() == "fffffd0001070002840004001d15"
    body = bytes((0x55, 0xFF, 0xFF, 0xFD, 0x01, 0xFF, 0xFF, 0xFD))
    assert dxl.stuff(body).count(0xFD) == 4 and dxl.unstuff(dxl.stuff(body)) == body
    good = dxl.packet(3, dxl.WRITE, bytes((116, 0, 0xFF, 0xFF, 0xFD, 0x00)))
    bad = bytearray(good)
    bad[-1] ^= 0xFF
    buffer = bytearray(b"\x00junk" + good + bytes(bad) + good[:5])
    found = dxl.split_packets(buffer)
    assert [(i.dxl_id, i.crc_ok) for i in found] == [(3, True), (3, False)]
    assert found[0].params == bytes((116, 0, 0xFF, 0xFF, 0xFD, 0x00))  # unstuffed
    assert bytes(buffer) == good[:5]  # an incomplete packet waits for the rest


def test_the_conversion_is_the_leap_softwares():
    q = np.array([0.0, 1.0, -0.5] + [0.2] * 13)
    units = joint_to_units(q, np.zeros(16))
    assert units[0] == 2048  # joint 0 is the motor's mid-range (pi)
    assert units[1] == round((1.0 + np.pi) / RAD_PER_UNIT)
    assert np.allclose(units_to_joint(joint_to_units(q, OFFSETS), OFFSETS), q, atol=RAD_PER_UNIT)


def test_start_configures_the_servos_and_holds_the_present_pose(bus):
    hand = start_hand(bus)
    try:
        for i in range(16):
            scale = 0.75 if i in (0, 4, 8) else 1.0
            assert bus.register(i, dxl.ADDR_OPERATING_MODE, 1) == 5
            assert bus.register(i, dxl.ADDR_POSITION_P_GAIN, 2) == round(600 * scale)
            assert bus.register(i, dxl.ADDR_POSITION_I_GAIN, 2) == 0
            assert bus.register(i, dxl.ADDR_POSITION_D_GAIN, 2) == round(200 * scale)
            assert bus.register(i, dxl.ADDR_GOAL_CURRENT, 2) == round(550 / 1.34)
            assert bus.register(i, dxl.ADDR_RETURN_DELAY, 1) == 0
            assert bus.register(i, dxl.ADDR_TORQUE_ENABLE, 1) == 1
        state = hand.joint_state()
        assert np.allclose(state.q, 0.2, atol=2 * RAD_PER_UNIT)  # offsets taken out
        assert np.allclose(hand.target, state.q)  # no jump at start
        assert wait_until(lambda: hand.rates()["reads"] > 20)
        assert hand.rates()["fast_sync_read"] is True
    finally:
        hand.close()
    assert wait_until(
        lambda: all(bus.register(i, dxl.ADDR_TORQUE_ENABLE, 1) == 0 for i in range(16))
    )


def test_commands_are_clipped_and_non_finite_ones_refused(bus):
    hand = start_hand(bus)
    try:
        lower, upper = urdf_joint_limits()
        assert hand.command(np.full(16, 10.0))
        assert wait_until(lambda: bus.sync_writes >= 2)
        goals = np.array([bus.register(i, dxl.ADDR_GOAL_POSITION, 4, True) for i in range(16)])
        assert np.allclose(units_to_joint(goals, OFFSETS), upper, atol=RAD_PER_UNIT)
        writes = bus.sync_writes
        assert not hand.command(np.full(16, np.nan))
        time.sleep(0.05)
        assert bus.sync_writes == writes and hand.refused == 1
        assert np.allclose(hand.target, upper)
        target = (lower + upper) / 2
        assert hand.command(target)
        assert wait_until(lambda: np.allclose(hand.joint_state().q, target, atol=0.01))
        assert wait_until(lambda: hand.rates()["command_hz"] >= 0 and hand.rates()["commands"] >= 2)
    finally:
        hand.close()


def test_plain_sync_read_when_the_firmware_has_no_fast_sync_read():
    servos = FirstOrderServos(q0=np.full(16, 0.3))
    with DynamixelBusEmulator(servos, offsets=OFFSETS, fast_sync_read=False) as emulator:
        hand = start_hand(emulator)
        try:
            assert hand.rates()["fast_sync_read"] is False
            assert wait_until(lambda: hand.rates()["reads"] > 10)
            assert np.allclose(hand.joint_state().q, 0.3, atol=2 * RAD_PER_UNIT)
        finally:
            hand.close()


def test_a_corrupted_packet_is_counted_and_skipped(bus):
    hand = start_hand(bus)
    try:
        assert wait_until(lambda: hand.rates()["reads"] > 5)
        bus.corrupt(1)
        assert wait_until(lambda: hand.rates()["read_errors"]["corrupt"] == 1)
        reads = hand.rates()["reads"]
        assert wait_until(lambda: hand.rates()["reads"] > reads + 5)
        assert hand.fault is None
    finally:
        hand.close()


def test_a_lost_servo_faults_the_hand_names_it_and_opens(bus):
    hand = start_hand(bus, open_pose=(0.1,) * 16)
    try:
        bus.silence([5])
        assert wait_until(lambda: hand.fault is not None)
        assert "5 (middle_mcp_flex)" in hand.fault and "stopped answering" in hand.fault

        # the E-stop policy "open": the servos that still listen got the open pose
        def goal():
            return units_to_joint(bus.register(0, dxl.ADDR_GOAL_POSITION, 4, True), OFFSETS[0])

        assert wait_until(lambda: abs(goal() - 0.1) < 2 * RAD_PER_UNIT)
        assert not hand.command(np.zeros(16))  # latched
        with pytest.raises(BusError, match="after a fault"):
            hand.rearm()
    finally:
        hand.close()


def test_a_dead_bus_faults_in_plain_words(bus):
    hand = start_hand(bus)
    try:
        bus.bus_off()
        assert wait_until(lambda: hand.fault is not None)
        assert "no servo" in hand.fault and bus.port in hand.fault
    finally:
        hand.close()


def test_the_torque_off_policy_on_a_fault(bus):
    hand = start_hand(bus, estop="torque_off")
    try:
        bus.silence([15])
        assert wait_until(lambda: hand.fault is not None)
        assert "15 (thumb_dip)" in hand.fault
    finally:
        hand.close()
    # the broadcast torque-off reached every servo that still listens
    assert wait_until(
        lambda: all(bus.register(i, dxl.ADDR_TORQUE_ENABLE, 1) == 0 for i in range(15))
    )


def test_estop_torque_off_and_rearm(bus):
    hand = start_hand(bus, estop="torque_off")
    try:

        def torque(value):  # a broadcast has no answer: wait for the emulator to take it
            return wait_until(
                lambda: all(bus.register(i, dxl.ADDR_TORQUE_ENABLE, 1) == value for i in range(16))
            )

        hand.estop()
        assert torque(0) and not hand.command(np.zeros(16))
        hand.rearm()
        assert torque(1) and hand.command(np.zeros(16))
    finally:
        hand.close()


def test_start_says_which_servo_is_missing():
    servos = FirstOrderServos()
    with DynamixelBusEmulator(servos) as emulator:
        emulator.silence([12])
        with pytest.raises(BusError, match=r"12 \(thumb_base\)"):
            start_hand(emulator)
    with pytest.raises(BusError, match="does not exist"):
        LeapDynamixelHand(HandConfig(port="/dev/no-such-u2d2")).start()
