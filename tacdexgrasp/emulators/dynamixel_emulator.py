"""A simulated Dynamixel bus on a pseudo-terminal: 16 X-series servos answering Protocol 2.0
(ping, read, write, sync read, fast sync read, sync write, reboot) with the protocol's CRC,
so that dynamixel-sdk, opening the terminal's path with pyserial, runs for real against it.

Each servo has a control table (the addresses of `dynamixel_protocol`); EEPROM writes (below
64) while its torque is on are refused with an access error, as the firmware does. What the
servos do is a `ServoModel` in joint space: `FirstOrderServos` (a lag toward the goal, no
physics) or the MuJoCo hand (`emulated_rig.SimHandServos`). Goal positions are turned into
joint angles with the LEAP conversion and the emulator's own `offsets` (the "true" ones).

Faults for the tests: `silence(ids)` (lost servos: no answer, goals ignored), `bus_off()`
(nothing answers), `corrupt(n)` (the next n status packets go out with a bad CRC), and
`fast_sync_read=False` (old firmware: fast sync read gets no answer).
"""

from __future__ import annotations

import os
import select
import threading
import time
import tty
from typing import Protocol

import numpy as np

from tacdexgrasp.backends import dynamixel_protocol as dxl
from tacdexgrasp.backends.leap_motor import (
    AMP_PER_UNIT,
    RAD_S_PER_UNIT,
    joint_to_units,
    units_to_joint,
)
from tacdexgrasp.hand.leap_hand import N_JOINTS

MODEL_NUMBER = 1200
"""Model number the emulated servos answer a ping with (an X-series number)."""

TABLE_SIZE = 256

_PRESENT = np.dtype([("current", "<i2"), ("velocity", "<i4"), ("position", "<i4")])
"""The 10-byte block at 126, as the control table lays it out."""


class ServoModel(Protocol):
    """What moves behind the emulated servos, in joint space (LEAP joint order)."""

    def set_goals(self, q: np.ndarray, torque: np.ndarray, current_limit: np.ndarray) -> None:
        """Goal angles (16,) [rad], torque enabled (16,) bool, current limits (16,) [A]."""
        ...

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint angles [rad], velocities [rad/s] and motor currents [A], each (16,)."""
        ...


class FirstOrderServos:
    """Each joint follows its goal with time constant `tau` [s] and at most `max_velocity`
    [rad/s]; its current is `amps_per_rad` times the error, capped at the current limit.
    A joint without torque stays where it is. Time is the wall clock."""

    def __init__(
        self,
        q0=None,
        tau: float = 0.03,
        max_velocity: float = 6.0,
        amps_per_rad: float = 2.0,
        clock=time.monotonic,
    ):
        self.q = np.zeros(N_JOINTS) if q0 is None else np.array(q0, float)
        self.dq = np.zeros(N_JOINTS)
        self.goal = self.q.copy()
        self.torque = np.zeros(N_JOINTS, bool)
        self.limit = np.full(N_JOINTS, 1.0)
        self.tau, self.max_velocity, self.amps_per_rad = tau, max_velocity, amps_per_rad
        self._clock = clock
        self._t = clock()
        self._lock = threading.Lock()

    def _advance(self) -> None:
        now = self._clock()
        dt, self._t = max(now - self._t, 0.0), now
        if dt == 0.0:
            return
        error = np.where(self.torque, self.goal - self.q, 0.0)
        v = np.clip(error / self.tau, -self.max_velocity, self.max_velocity)
        step = np.clip(v * dt, -np.abs(error), np.abs(error))
        self.q = self.q + step
        self.dq = step / dt

    def set_goals(self, q, torque, current_limit) -> None:
        with self._lock:
            self._advance()
            self.goal = np.array(q, float)
            self.torque = np.array(torque, bool)
            self.limit = np.array(current_limit, float)

    def state(self):
        with self._lock:
            self._advance()
            error = np.where(self.torque, self.goal - self.q, 0.0)
            current = np.clip(self.amps_per_rad * error, -self.limit, self.limit)
            return self.q.copy(), self.dq.copy(), current


class DynamixelBusEmulator:
    """Servos `ids` (joint order) behind a pseudo-terminal; `port` is the path to open."""

    def __init__(
        self,
        servos: ServoModel,
        ids=tuple(range(N_JOINTS)),
        offsets=None,
        fast_sync_read: bool = True,
        firmware: int = 46,
    ):
        self.servos = servos
        self.ids = tuple(int(i) for i in ids)
        self.offsets = np.zeros(N_JOINTS) if offsets is None else np.array(offsets, float)
        self.fast_sync_read = fast_sync_read
        self.tables = {i: bytearray(TABLE_SIZE) for i in self.ids}
        for i, table in self.tables.items():
            table[dxl.ADDR_MODEL_NUMBER : dxl.ADDR_MODEL_NUMBER + 2] = dxl.le_bytes(MODEL_NUMBER, 2)
            table[dxl.ADDR_FIRMWARE_VERSION] = firmware
            table[dxl.ADDR_ID] = i
            table[dxl.ADDR_RETURN_DELAY] = 250
            table[dxl.ADDR_OPERATING_MODE] = 3
            table[dxl.ADDR_POSITION_P_GAIN : dxl.ADDR_POSITION_P_GAIN + 2] = dxl.le_bytes(800, 2)
            table[dxl.ADDR_GOAL_CURRENT : dxl.ADDR_GOAL_CURRENT + 2] = dxl.le_bytes(1193, 2)
            table[dxl.ADDR_PRESENT_VOLTAGE : dxl.ADDR_PRESENT_VOLTAGE + 2] = dxl.le_bytes(50, 2)
            table[dxl.ADDR_PRESENT_TEMPERATURE] = 31
        self.silent: set[int] = set()
        self.off = False
        self._corrupt = 0
        self.received = 0
        self.bad_crc_received = 0
        self.sync_writes = 0
        self.group_reads = 0
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        self._buffer = bytearray()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._refresh_present()
        for i in self.ids:  # goals start where the joints are
            t = self.tables[i]
            t[dxl.ADDR_GOAL_POSITION : dxl.ADDR_GOAL_POSITION + 4] = t[
                dxl.ADDR_PRESENT_POSITION : dxl.ADDR_PRESENT_POSITION + 4
            ]

    # -- life cycle --------------------------------------------------------------------------
    def start(self) -> DynamixelBusEmulator:
        self._thread = threading.Thread(target=self._run, name="dxl-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self) -> DynamixelBusEmulator:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- faults ------------------------------------------------------------------------------
    def silence(self, ids) -> None:
        """These servos stop answering (and taking goals)."""
        self.silent |= set(ids)

    def restore(self, ids=None) -> None:
        """These servos (all if None) answer again; the bus is on again."""
        self.silent -= set(self.ids if ids is None else ids)
        self.off = False

    def bus_off(self) -> None:
        """No servo answers anything."""
        self.off = True

    def corrupt(self, n: int = 1) -> None:
        """The next `n` status packets go out with a wrong CRC."""
        self._corrupt += int(n)

    # -- registers -------------------------------------------------------------------------
    def register(self, dxl_id: int, address: int, size: int, signed: bool = False) -> int:
        """A register of one servo's control table."""
        return dxl.le_int(self.tables[dxl_id][address : address + size], signed)

    def _refresh_present(self) -> None:
        q, dq, amps = self.servos.state()
        block = np.zeros(len(self.ids), dtype=_PRESENT)
        block["current"] = np.clip(np.rint(amps / AMP_PER_UNIT), -32768, 32767)
        block["velocity"] = np.rint(dq / RAD_S_PER_UNIT)
        block["position"] = joint_to_units(q, self.offsets)
        raw = block.tobytes()
        n = dxl.STATE_LENGTH
        for k, i in enumerate(self.ids):
            self.tables[i][dxl.STATE_ADDRESS : dxl.STATE_ADDRESS + n] = raw[k * n : (k + 1) * n]

    def _apply_goals(self) -> None:
        units = np.array([self.register(i, dxl.ADDR_GOAL_POSITION, 4, True) for i in self.ids])
        torque = np.array([self.tables[i][dxl.ADDR_TORQUE_ENABLE] == 1 for i in self.ids])
        limit = np.array([self.register(i, dxl.ADDR_GOAL_CURRENT, 2) for i in self.ids])
        self.servos.set_goals(units_to_joint(units, self.offsets), torque, limit * AMP_PER_UNIT)

    def _write_table(self, dxl_id: int, address: int, data: bytes) -> int:
        """Write into one table; the error number (access error for EEPROM with torque on)."""
        t = self.tables[dxl_id]
        if address + len(data) > TABLE_SIZE:
            return dxl.ERR_DATA_LENGTH
        if address < dxl.EEPROM_END and t[dxl.ADDR_TORQUE_ENABLE]:
            return dxl.ERR_ACCESS
        t[address : address + len(data)] = data
        return dxl.ERR_NONE

    # -- the wire ----------------------------------------------------------------------------
    def _send(self, data: bytes, status: bool = True) -> None:
        if status and self._corrupt > 0:
            self._corrupt -= 1
            data = data[:-1] + bytes(((data[-1] + 1) & 0xFF,))
        try:
            os.write(self._master, data)
        except OSError:
            self._stop.set()

    def _answers(self, dxl_id: int) -> bool:
        return not self.off and dxl_id in self.tables and dxl_id not in self.silent

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._master], [], [], 0.05)
                if not ready:
                    continue
                chunk = os.read(self._master, 4096)
            except OSError:
                return
            self._buffer.extend(chunk)
            for inst in dxl.split_packets(self._buffer):
                self.received += 1
                self._handle(inst)

    def _handle(self, inst: dxl.Instruction) -> None:
        broadcast = inst.dxl_id == dxl.BROADCAST_ID
        if not inst.crc_ok:
            self.bad_crc_received += 1
            if not broadcast and self._answers(inst.dxl_id):
                self._send(dxl.status_packet(inst.dxl_id, dxl.ERR_CRC))
            return
        p, code = inst.params, inst.instruction
        if code == dxl.SYNC_WRITE:
            self._sync_write(p)
        elif code in (dxl.SYNC_READ, dxl.FAST_SYNC_READ):
            self._sync_read(p, fast=code == dxl.FAST_SYNC_READ)
        elif broadcast:
            if code == dxl.PING:
                for i in self.ids:
                    if self._answers(i):
                        self._send(dxl.status_packet(i, data=self._ping_data(i)))
        elif not self._answers(inst.dxl_id):
            return
        elif code == dxl.PING:
            self._send(dxl.status_packet(inst.dxl_id, data=self._ping_data(inst.dxl_id)))
        elif code == dxl.READ and len(p) == 4:
            address, size = p[0] | (p[1] << 8), p[2] | (p[3] << 8)
            self._refresh_present()
            data = bytes(self.tables[inst.dxl_id][address : address + size])
            self._send(dxl.status_packet(inst.dxl_id, data=data))
        elif code == dxl.WRITE and len(p) >= 3:
            error = self._write_table(inst.dxl_id, p[0] | (p[1] << 8), p[2:])
            self._apply_goals()
            self._send(dxl.status_packet(inst.dxl_id, error))
        elif code == dxl.REBOOT:
            self.tables[inst.dxl_id][dxl.ADDR_TORQUE_ENABLE] = 0
            self._apply_goals()
            self._send(dxl.status_packet(inst.dxl_id))
        else:
            self._send(dxl.status_packet(inst.dxl_id, dxl.ERR_INSTRUCTION))

    def _ping_data(self, dxl_id: int) -> bytes:
        t = self.tables[dxl_id]
        return bytes(t[0:2]) + bytes((t[dxl.ADDR_FIRMWARE_VERSION],))

    def _sync_write(self, p: bytes) -> None:
        if len(p) < 4 or self.off:
            return
        address, size = p[0] | (p[1] << 8), p[2] | (p[3] << 8)
        body = p[4:]
        for k in range(0, len(body) - size, size + 1):
            dxl_id, data = body[k], body[k + 1 : k + 1 + size]
            if self._answers(dxl_id):
                self._write_table(dxl_id, address, data)
        self.sync_writes += 1
        self._apply_goals()

    def _sync_read(self, p: bytes, fast: bool) -> None:
        if len(p) < 4 or (fast and not self.fast_sync_read):
            return
        address, size = p[0] | (p[1] << 8), p[2] | (p[3] << 8)
        ids = list(p[4:])
        self.group_reads += 1
        self._refresh_present()
        if not fast:
            for i in ids:
                if self._answers(i):
                    data = bytes(self.tables[i][address : address + size])
                    self._send(dxl.status_packet(i, data=data))
            return
        # one status packet: per servo error, id, data, CRC; the last CRC is the packet's
        length = 1 + len(ids) * (size + 4)
        out = bytearray(dxl.HEADER + bytes((dxl.BROADCAST_ID, length & 0xFF, length >> 8)))
        out.append(dxl.STATUS)
        crc = dxl.crc16(out)
        for i in ids:
            if not self._answers(i):
                self._send(bytes(out), status=False)  # the servos after it wait in vain
                return
            block = bytes((dxl.ERR_NONE, i)) + bytes(self.tables[i][address : address + size])
            crc = dxl.crc16(block, crc)  # each servo's CRC covers the packet up to it
            out += block + bytes((crc & 0xFF, crc >> 8))
            crc = dxl.crc16(out[-2:], crc)
        self._send(bytes(out))
