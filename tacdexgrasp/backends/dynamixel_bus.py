"""The LEAP hand's Dynamixel bus through dynamixel-sdk: the port, register writes, the state
read and the goal write for the hand's 16 motor ids.

Protocol 2.0 (`PacketHandler(2.0)`). Goals go out as one GroupSyncWrite of the 4-byte goal
position at 116; the state comes back as one GroupSyncRead of the 10-byte block at 126
(present current, velocity, position), with fast sync read (one status packet for all
servos) where the servos answer it and plain sync read (one status packet each) otherwise.
dynamixel-sdk opens the port with pyserial, so any serial device path works, a pseudo-terminal
included (`dynamixel_emulator`). The SDK is imported on first use: it is the optional
`hardware` extra (`pip install -e ".[hardware]"`).

A BusConnection is used by one thread at a time (the SDK's port is not thread-safe).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from tacdexgrasp.backends import dynamixel_protocol as dxl
from tacdexgrasp.hand.leap_hand import JOINT_NAMES

READ_WAIT = 0.002
"""pyserial read timeout [s]. The SDK opens the port non-blocking and polls it in a loop while
it waits for a status packet; with this timeout each poll waits in select for up to 2 ms
instead, which leaves the CPU (and Python's interpreter lock) to the controller and the
other threads. Its packet timeouts are unchanged."""


TRIES = 3
"""Attempts of a start-up write, a ping and a first read before they count as failed."""


class BusError(RuntimeError):
    """The bus could not be opened or a servo refused a setting; the message says which."""


def sdk():
    """The dynamixel_sdk module, or a BusError that says how to install it."""
    try:
        import dynamixel_sdk
    except ImportError:
        raise BusError(
            "dynamixel-sdk is not installed; install the hardware extra: "
            "pip install -e '.[hardware]'"
        ) from None
    return dynamixel_sdk


def joint_label(ids: tuple[int, ...], dxl_id: int) -> str:
    """'5 (middle_mcp_flex)': a motor id with the joint it drives."""
    return f"{dxl_id} ({JOINT_NAMES[ids.index(dxl_id)]})" if dxl_id in ids else str(dxl_id)


@dataclass(frozen=True)
class ServoInfo:
    """What one servo answers to a ping and a few reads (None where it did not answer)."""

    dxl_id: int
    model: int | None
    firmware: int | None = None
    voltage: float | None = None  # [V]
    temperature: float | None = None  # [deg C]
    hardware_error: int | None = None


@dataclass(frozen=True)
class StateRead:
    """One group read: raw present current, velocity and position registers (16,) in the
    hand's id order, or `error` (a short word: timeout, corrupt, busy, port, other) on
    failure; "port" is the serial device itself failing (unplugged)."""

    current: np.ndarray | None = None
    velocity: np.ndarray | None = None
    position: np.ndarray | None = None
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


def _signed(value: int, size: int) -> int:
    bits = 8 * size
    value &= (1 << bits) - 1
    return value - (1 << bits) if value >= 1 << (bits - 1) else value


class BusConnection:
    """An open port to the hand's servos `ids` (in joint order)."""

    def __init__(self, port: str, baud: int, ids: tuple[int, ...]):
        s = sdk()
        self.port_name, self.baud, self.ids = port, int(baud), tuple(ids)
        if not os.path.exists(port):
            raise BusError(
                f"the hand's serial port {port} does not exist (is the U2D2 plugged in, and is "
                "the path right?)"
            )
        self._s = s
        self.port = s.PortHandler(port)
        try:
            opened = self.port.openPort()
        except Exception as exc:  # pyserial's SerialException and OSError
            raise BusError(f"cannot open the hand's serial port {port}: {exc}") from None
        if not opened or not self.port.setBaudRate(self.baud):
            raise BusError(f"cannot set {port} to {self.baud} baud")
        self.port.ser.timeout = READ_WAIT
        self.ph = s.PacketHandler(2.0)
        self._reader = s.GroupSyncRead(self.port, self.ph, dxl.STATE_ADDRESS, dxl.STATE_LENGTH)
        for i in self.ids:
            self._reader.addParam(i)
        self._writer = s.GroupSyncWrite(self.port, self.ph, dxl.ADDR_GOAL_POSITION, 4)
        self._writer_ready = False
        self.fast = False
        self.port_error = ""
        """The last exception of the serial port itself (a device that went away)."""

    def close(self) -> None:
        try:
            self.port.closePort()
        except Exception:  # already closed, or the device went away
            pass

    def _release(self) -> None:
        self.port.is_using = False  # the SDK leaves it set on some failures

    def _result_word(self, result: int) -> str:
        s = self._s
        return {
            s.COMM_RX_TIMEOUT: "timeout",
            s.COMM_RX_CORRUPT: "corrupt",
            s.COMM_PORT_BUSY: "busy",
        }.get(result, "other")

    # -- single servos ------------------------------------------------------------------------
    def ping(self, dxl_id: int) -> int | None:
        """The servo's model number, or None when it does not answer."""
        model, result, _ = self.ph.ping(self.port, dxl_id)
        self._release()
        return int(model) if result == self._s.COMM_SUCCESS else None

    def ping_word(self, dxl_id: int) -> str:
        """One ping's outcome: "ok", or what failed (timeout: nothing came back; corrupt: an
        answer with a bad CRC or framing; busy, other)."""
        _, result, _ = self.ph.ping(self.port, dxl_id)
        self._release()
        return "ok" if result == self._s.COMM_SUCCESS else self._result_word(result)

    def info(self, dxl_id: int) -> ServoInfo:
        """Ping and a few health registers of one servo."""
        model = self.ping(dxl_id)
        if model is None:
            return ServoInfo(dxl_id, None)

        def read(addr: int, size: int):
            data, result, _ = self.ph.readTxRx(self.port, dxl_id, addr, size)
            self._release()
            return dxl.le_int(data, signed=False) if result == self._s.COMM_SUCCESS else None

        volts = read(dxl.ADDR_PRESENT_VOLTAGE, 2)
        return ServoInfo(
            dxl_id,
            model,
            read(dxl.ADDR_FIRMWARE_VERSION, 1),
            None if volts is None else volts * 0.1,
            read(dxl.ADDR_PRESENT_TEMPERATURE, 1),
            read(dxl.ADDR_HARDWARE_ERROR, 1),
        )

    def write(self, dxl_id: int, address: int, size: int, value: int, what: str) -> None:
        """Write a register of one servo and check its answer (BusError names the servo);
        a lost or corrupted answer is retried (the write is idempotent)."""
        data = list(dxl.le_bytes(value, size))
        for _ in range(TRIES):
            result, error = self.ph.writeTxRx(self.port, dxl_id, address, size, data)
            self._release()
            if result == self._s.COMM_SUCCESS:
                break
        if result != self._s.COMM_SUCCESS:
            raise BusError(
                f"motor {joint_label(self.ids, dxl_id)} did not take {what} "
                f"({self.ph.getTxRxResult(result)})"
            )
        if error & 0x7F:
            raise BusError(
                f"motor {joint_label(self.ids, dxl_id)} refused {what}: "
                f"{self.ph.getRxPacketError(error)}"
            )

    def broadcast_byte(self, address: int, value: int) -> bool:
        """Write one byte at `address` to every servo of the hand in one sync write (no
        answers: the best effort of a fault); True when it went out."""
        writer = self._s.GroupSyncWrite(self.port, self.ph, address, 1)
        for i in self.ids:
            writer.addParam(i, [int(value) & 0xFF])
        ok = writer.txPacket() == self._s.COMM_SUCCESS
        self._release()
        return ok

    # -- the hand's cycle --------------------------------------------------------------------
    def write_goals(self, units: np.ndarray) -> bool:
        """Sync-write goal positions (16,) [register units]; True when it went out."""
        for i, u in zip(self.ids, units, strict=True):
            data = list(dxl.le_bytes(int(u), 4))
            if self._writer_ready:
                self._writer.changeParam(i, data)
            else:
                self._writer.addParam(i, data)
        self._writer_ready = True
        try:
            ok = self._writer.txPacket() == self._s.COMM_SUCCESS
        except Exception as exc:  # pyserial's SerialException, OSError: the port went away
            self.port_error = str(exc)
            ok = False
        self._release()
        return ok

    def use_fast_read(self, mode: str) -> bool:
        """Choose the read: "on" fast sync read, "off" plain sync read, "auto" fast when one
        try of it succeeds. Returns whether fast sync read is used."""
        has_fast = hasattr(self._reader, "fastSyncRead")  # dynamixel-sdk 3.8 and later
        if mode == "off" or (mode == "auto" and not has_fast):
            self.fast = False
        elif mode == "on":
            if not has_fast:
                raise BusError("this dynamixel-sdk has no fast sync read; upgrade it or use auto")
            self.fast = True
        else:
            self.fast = True
            if not any(self.read_state().ok for _ in range(TRIES)):
                self.port.clearPort()
                self.fast = False
        return self.fast

    def read_state(self) -> StateRead:
        """One group read of present current, velocity and position."""
        r = self._reader
        try:
            result = r.fastSyncRead() if self.fast else r.txRxPacket()
        except (IndexError, ValueError, TypeError):  # the SDK indexes a short packet
            result = self._s.COMM_RX_CORRUPT
        except Exception as exc:  # pyserial's SerialException, OSError: the port went away
            self._release()
            self.port_error = str(exc)
            return StateRead(error="port")
        self._release()
        if result != self._s.COMM_SUCCESS:
            return StateRead(error=self._result_word(result))
        n = len(self.ids)
        cur, vel, pos = np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n, np.int64)
        for k, i in enumerate(self.ids):
            if not r.isAvailable(i, dxl.ADDR_PRESENT_CURRENT, dxl.STATE_LENGTH):
                return StateRead(error="corrupt")
            cur[k] = _signed(r.getData(i, dxl.ADDR_PRESENT_CURRENT, 2), 2)
            vel[k] = _signed(r.getData(i, dxl.ADDR_PRESENT_VELOCITY, 4), 4)
            pos[k] = _signed(r.getData(i, dxl.ADDR_PRESENT_POSITION, 4), 4)
        return StateRead(cur, vel, pos)

    def silent_ids(self, tries: int = TRIES) -> list[int]:
        """The hand's ids that do not answer any of `tries` pings now."""
        return [i for i in self.ids if all(self.ping(i) is None for _ in range(tries))]
