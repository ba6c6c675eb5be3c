"""The real LEAP hand over its Dynamixel bus (implements hardware.Hand).

Start-up, as the LEAP API does it: torque off (the EEPROM settings need it), return delay 0
(the maintainers' latency tip; `zero_return_delay`), operating mode 5 (current-based
position), position gains P 600, I 0, D 200 (0.75x on the side motors 0, 4 and 8), the
current limit as goal current, the goal set to where each joint is (no jump), torque on.

A bus thread then runs `read_rate_hz` cycles a second: it writes the newest commanded goal
(a sync write, only when a new one came) and reads the state (a sync read). `joint_state()`
returns the last read, `command()` hands a goal to the thread and returns at once. Goals are
clipped to the joint limits (the URDF's, narrowed by the config) and non-finite ones refused,
as the simulated hand does; no out-of-limit or non-finite value ever reaches the bus.

Watchdog: when no full read succeeds for `watchdog_s`, the thread pings every servo to say
what is wrong (which servos are silent, or a bus that answers pings but corrupts reads),
applies the E-stop policy as far as the bus still listens, sets `fault` to that sentence and
stops. The rig (`hardware_rig`) turns a fault into an exception the episode stops on.

E-stop (`estop()`, policy `hand.estop` in the config, `rig_config.ESTOP_POLICIES`): "open"
(default) moves to `open_pose` with torque on, under the current limit, so that fingers stay
controlled and their force capped; "torque_off" disables torque (limp fingers). Either way
the hand refuses commands until `rearm()`, which re-enables torque holding the present pose.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import numpy as np

from tacdexgrasp.backends import dynamixel_protocol as dxl
from tacdexgrasp.backends.dynamixel_bus import TRIES, BusConnection, BusError, joint_label
from tacdexgrasp.backends.leap_motor import (
    AMP_PER_UNIT,
    RAD_S_PER_UNIT,
    current_to_units,
    joint_to_units,
    units_to_joint,
    urdf_joint_limits,
)
from tacdexgrasp.backends.rate_meter import RateMeter
from tacdexgrasp.backends.rig_config import HandConfig
from tacdexgrasp.core.types import JointState
from tacdexgrasp.hand.leap_hand import N_JOINTS, joint_torque_limit

log = logging.getLogger("tacdexgrasp.core.hardware.hand")

OPEN_TIMEOUT = 2.0
"""How long closing after an "open" E-stop waits for the open pose [s]."""

OPEN_TOLERANCE = 0.05
"""A joint this close to its open-pose angle [rad] has reached it."""


def joint_limits(config: HandConfig) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) [rad]: the URDF's limits, narrowed by the config's where it gives any."""
    lower, upper = (a.copy() for a in urdf_joint_limits())
    if config.lower is not None:
        lower = np.maximum(lower, config.lower)
    if config.upper is not None:
        upper = np.minimum(upper, config.upper)
    if np.any(lower >= upper):
        raise BusError("the configured joint limits leave no range inside the URDF's limits")
    return lower, upper


class LeapDynamixelHand:
    """The LEAP hand on its bus (see the module doc). `clock` gives the rig's time [s]."""

    def __init__(self, config: HandConfig, clock: Callable[[], float] = time.monotonic):
        self.config = config
        self._clock = clock
        self.lower, self.upper = joint_limits(config)
        self.torque_limit = joint_torque_limit(config.current_limit_ma / 1000.0)
        """Each joint's torque at the rig file's current limit [N*m] (XC330-M288-T)."""
        self._offsets = np.array(config.offsets, float)
        self._target = np.zeros(N_JOINTS)
        self._pending: np.ndarray | None = None
        self._state: JointState | None = None
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._actions: list[Callable[[], None]] = []
        self._thread: threading.Thread | None = None
        self._bus: BusConnection | None = None
        self._fault: str | None = None
        self.estopped = False
        self.torque_on = False
        self.open_reached: bool | None = None
        """After closing from an "open" E-stop: whether the open pose was reached."""
        self.refused = 0
        self.reads = RateMeter(clock=clock)
        self.commands = RateMeter(clock=clock)
        self.read_errors = {"timeout": 0, "corrupt": 0, "busy": 0, "port": 0, "other": 0}

    # -- start and stop ---------------------------------------------------------------------
    def start(self) -> LeapDynamixelHand:
        """Open the bus, configure the servos, enable torque holding the present pose and
        start the bus thread. BusError says in plain words what failed."""
        c = self.config
        bus = BusConnection(c.port, c.baud, c.ids)
        try:
            silent = bus.silent_ids()
            if silent:
                names = ", ".join(joint_label(c.ids, i) for i in silent)
                raise BusError(
                    f"motor(s) {names} do not answer on {c.port} at {c.baud} baud "
                    "(power, cable, ids or baud rate?)"
                )
            goal_current = current_to_units(c.current_limit_ma / 1000.0)
            for i in c.ids:
                scale = c.side_gain_scale if i in c.side_ids else 1.0
                bus.write(i, dxl.ADDR_TORQUE_ENABLE, 1, 0, "torque off")
                if c.zero_return_delay:
                    bus.write(i, dxl.ADDR_RETURN_DELAY, 1, 0, "return delay 0")
                bus.write(i, dxl.ADDR_OPERATING_MODE, 1, dxl.MODE_CURRENT_BASED_POSITION, "mode 5")
                bus.write(i, dxl.ADDR_POSITION_P_GAIN, 2, round(c.p_gain * scale), "P gain")
                bus.write(i, dxl.ADDR_POSITION_I_GAIN, 2, round(c.i_gain * scale), "I gain")
                bus.write(i, dxl.ADDR_POSITION_D_GAIN, 2, round(c.d_gain * scale), "D gain")
                bus.write(i, dxl.ADDR_GOAL_CURRENT, 2, goal_current, "the current limit")
            fast = bus.use_fast_read(c.fast_sync_read)
            for _ in range(TRIES):
                read = bus.read_state()
                if read.ok:
                    break
            if not read.ok:
                kind = "fast sync read" if fast else "sync read"
                raise BusError(f"the first {kind} of the hand failed ({read.error})")
            self._store(read)
            self._target = np.clip(self._state.q, self.lower, self.upper)
            if not bus.write_goals(joint_to_units(self._target, self._offsets)):
                raise BusError("the first goal write failed")
            for i in c.ids:
                bus.write(i, dxl.ADDR_TORQUE_ENABLE, 1, 1, "torque on")
            self.torque_on = True
        except BusError:
            bus.close()
            raise
        self._bus = bus
        self._last_ok = self._clock()
        self._thread = threading.Thread(target=self._run, name="leap-bus", daemon=True)
        self._thread.start()
        mode = "fast sync read" if fast else "sync read"
        log.info("LEAP hand on %s: torque on, %s", c.port, mode)
        return self

    def close(self) -> None:
        """Stop the bus thread and close the port. After an E-stop under the "open" policy the
        hand opens first: the open pose is written (on the bus thread, before anything else)
        and waited for, up to OPEN_TIMEOUT; only then is torque disabled, if
        `torque_off_on_close`. A faulted bus is left as its fault left it."""
        if self._thread is not None:
            healthy = self._fault is None and self._thread.is_alive()
            if healthy and self.estopped and self.config.estop == "open":
                self.open_reached = self._open_and_wait()
            if self.config.torque_off_on_close and healthy:
                self._call(self._torque_off)
            self._stop.set()
            self._wake.set()
            self._thread.join(timeout=2.0)
            if not self._thread.is_alive():
                self._finish_on_this_thread(healthy)
            self._thread = None
        if self._bus is not None:
            self._bus.close()
            self._bus = None

    def _finish_on_this_thread(self, healthy: bool) -> None:
        """The bus thread has ended: run what it left queued (a slow machine can leave the
        torque-off of `close` behind its last read) and make sure torque is off when the
        config asks for it; the port is this thread's now."""
        with self._lock:
            actions, self._actions = self._actions, []
        for action in actions:
            action()
        if self.config.torque_off_on_close and healthy and self.torque_on:
            self._torque_off()

    # -- hardware.Hand -----------------------------------------------------------------------
    def joint_state(self) -> JointState:
        """The last read: q [rad], dq [rad/s], effort [N*m] (current times torque_per_amp)."""
        with self._lock:
            return self._state

    @property
    def target(self) -> np.ndarray:
        return self._target.copy()

    def command(self, q_target) -> bool:
        """Hand a goal (16,) [rad] to the bus thread; clipped to the limits. Non-finite goals,
        and every goal while the E-stop is latched, are refused (False)."""
        q = np.asarray(q_target, dtype=float)
        if q.shape != (N_JOINTS,):
            raise ValueError(f"joint targets must have shape ({N_JOINTS},), got {q.shape}")
        if not np.all(np.isfinite(q)):
            self.refused += 1
            log.warning("refused non-finite joint targets; holding the last safe target")
            return False
        if self.estopped:
            return False
        self._set_goal(q)
        return True

    def _set_goal(self, q: np.ndarray) -> None:
        with self._lock:
            self._target = np.clip(q, self.lower, self.upper)
            self._pending = self._target.copy()
        self._wake.set()

    # -- state -------------------------------------------------------------------------------
    @property
    def fault(self) -> str | None:
        """Why the hand stopped (the watchdog's sentence), or None while it runs."""
        return self._fault

    def rates(self) -> dict:
        """Measured read and command rates [Hz], error counts and the read mode."""
        state = self._state
        return {
            "read_hz": self.reads.rate(),
            "command_hz": self.commands.rate(),
            "reads": self.reads.count,
            "commands": self.commands.count,
            "read_errors": dict(self.read_errors),
            "fast_sync_read": bool(self._bus.fast) if self._bus is not None else False,
            "state_age_s": self._clock() - state.stamp if state is not None else float("inf"),
        }

    def estop(self) -> None:
        """Apply the E-stop policy and refuse commands until `rearm()`."""
        self.estopped = True
        if self.config.estop == "torque_off":
            self._call(self._torque_off)
        else:
            self._set_goal(np.array(self.config.open_pose, float))

    @property
    def open_pose(self) -> np.ndarray:
        """The E-stop's open pose (16,) [rad], inside the joint limits."""
        return np.clip(np.array(self.config.open_pose, float), self.lower, self.upper)

    def _open_and_wait(self, timeout: float | None = None) -> bool:
        """Write the open pose now (torque on, on the bus thread) and wait until every joint
        reads within OPEN_TOLERANCE of it; whether it was reached in `timeout` [s]."""
        q_open = self.open_pose
        with self._lock:
            self._target, self._pending = q_open.copy(), None

        def write() -> None:
            if not self.torque_on:
                self._bus.broadcast_byte(dxl.ADDR_TORQUE_ENABLE, 1)
                self.torque_on = True
            for _ in range(TRIES):
                if self._bus.write_goals(joint_to_units(q_open, self._offsets)):
                    self.commands.tick()
                    return

        self._call(write)
        written = self._clock()
        end = time.monotonic() + (OPEN_TIMEOUT if timeout is None else timeout)
        while time.monotonic() < end and self._thread is not None and self._thread.is_alive():
            state = self._state
            if state is not None and state.stamp >= written and np.all(
                np.abs(state.q - q_open) <= OPEN_TOLERANCE
            ):
                return True
            time.sleep(0.005)
        log.warning("the hand did not reach its open pose in %.1f s before closing", OPEN_TIMEOUT)
        return False

    def rearm(self) -> None:
        """Leave the E-stop: torque on (if it was off) holding the present pose."""
        if self._fault is not None:
            raise BusError(f"the hand cannot be re-armed after a fault: {self._fault}")
        if not self.torque_on:
            self._call(self._torque_on_here)
        self.estopped = False

    # -- the bus thread ----------------------------------------------------------------------
    def _call(self, action: Callable[[], None], timeout: float = 1.0) -> None:
        """Run `action` on the bus thread (it owns the port) and wait for it."""
        done = threading.Event()

        def run():
            try:
                action()
            finally:
                done.set()

        with self._lock:
            self._actions.append(run)
        self._wake.set()
        if self._thread is not None and self._thread.is_alive():
            done.wait(timeout)

    def _torque_off(self) -> None:
        """Disable every servo's torque; a sync write has no answers, so it goes out up to
        TRIES times until the port takes it."""
        for _ in range(TRIES):
            if self._bus.broadcast_byte(dxl.ADDR_TORQUE_ENABLE, 0):
                break
        self.torque_on = False

    def _torque_on_here(self) -> None:
        state = self._state
        with self._lock:
            self._target = np.clip(state.q, self.lower, self.upper)
            self._pending = None
        self._bus.write_goals(joint_to_units(self._target, self._offsets))
        self._bus.broadcast_byte(dxl.ADDR_TORQUE_ENABLE, 1)
        self.torque_on = True

    def _store(self, read) -> None:
        q = units_to_joint(read.position, self._offsets)
        dq = read.velocity * RAD_S_PER_UNIT
        effort = read.current * AMP_PER_UNIT * self.config.torque_per_amp
        with self._lock:
            self._state = JointState(self._clock(), q, dq, effort)

    def _run(self) -> None:
        period = 1.0 / self.config.read_rate_hz
        next_read = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                actions, self._actions = self._actions, []
                goal, self._pending = self._pending, None
            for action in actions:
                action()
            if goal is not None and self.torque_on:
                if self._bus.write_goals(joint_to_units(goal, self._offsets)):
                    self.commands.tick()
            now = time.monotonic()
            if now >= next_read:
                next_read = max(next_read + period, now)
                if not self._read_once():
                    return
            self._wake.wait(max(next_read - time.monotonic(), 0.0))
            self._wake.clear()

    def _read_once(self) -> bool:
        """One state read and the watchdog; False once the hand has faulted."""
        read = self._bus.read_state()
        now = self._clock()
        if read.ok:
            self._store(read)
            self.reads.tick()
            self._last_ok = now
            return True
        self.read_errors[read.error] = self.read_errors.get(read.error, 0) + 1
        if read.error == "port":
            port = self.config.port
            self._on_fault(f"the hand's serial port {port} failed: {self._bus.port_error}")
            return False
        if now - self._last_ok <= self.config.watchdog_s:
            return True
        self._apply_policy()  # at once: the diagnosis pings every servo first
        self._fault = self._diagnose(now - self._last_ok)
        log.error("LEAP hand fault: %s", self._fault)
        return False

    def _diagnose(self, age: float) -> str:
        """One sentence with the cause, from one ping per servo: no answer at all (power,
        cable, U2D2), some servos silent, answers with a bad CRC (wiring, termination, baud
        rate), or pings fine but reads failing."""
        c, bus = self.config, self._bus
        words = {i: bus.ping_word(i) for i in c.ids}
        silent = [i for i, w in words.items() if w == "timeout"]
        garbled = [i for i, w in words.items() if w not in ("ok", "timeout")]
        e = self.read_errors
        counts = f"{e['corrupt']} corrupt packets, {e['timeout']} timeouts so far"
        if len(silent) == len(c.ids):
            return (
                f"the hand's bus stopped answering: no servo on {c.port} has answered for "
                f"{age:.2f} s (power, cable or U2D2?)"
            )
        if silent:
            names = ", ".join(joint_label(c.ids, i) for i in silent)
            return f"servo(s) {names} stopped answering on {c.port} ({age:.2f} s without a read)"
        if garbled:
            return (
                f"the hand's bus answers with corrupted packets (bad CRC) from "
                f"{len(garbled)} of {len(c.ids)} servos for {age:.2f} s ({counts}): check the "
                "cable, its termination and the baud rate"
            )
        return (
            f"the hand's bus answers pings but its reads keep failing for {age:.2f} s "
            f"({counts}): check the cable, its termination and the baud rate"
        )

    def _on_fault(self, reason: str) -> None:
        """Apply the E-stop policy as far as the bus listens, then report the fault."""
        log.error("LEAP hand fault: %s", reason)
        self._apply_policy()
        self._fault = reason

    def _apply_policy(self) -> None:
        """The E-stop policy, best effort on a failing bus; commands are refused from now."""
        self.estopped = True
        try:
            if self.config.estop == "torque_off":
                self._torque_off()
            else:
                self._bus.write_goals(joint_to_units(self.open_pose, self._offsets))
        except Exception as exc:  # best effort on a bus that is failing
            log.error("E-stop policy after the fault did not go out: %s", exc)
