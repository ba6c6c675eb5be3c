"""The real rig (implements hardware.Rig): the LEAP hand, the Tac3D sensors, the arm (or a
fixed wrist) and a camera stand-in on one clock, built from a rig config file.

`build_hardware_rig(path)` starts the sensors first and waits for their first frames (a
missing sensor is reported before any motor moves), then the hand (torque on, holding where
it is), then the arm. `truth` is None: there is no simulator. The clock is the host's
monotonic clock, from 0 at the start.

Faults: the hand's watchdog (`LeapDynamixelHand.fault`), a sensor silent for its timeout
(`Tac3DSensors.fault`) or the arm's (`URWrist.fault`). `wait_for_frame()` and `wait()`
check them: on the first, the rig applies the E-stop (hand policy, arm stopped) and raises
RigFault with the reason, so an episode's tick stops there and says why.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

from tacdexgrasp.backends.camera import NoCamera, PointCloudCamera
from tacdexgrasp.backends.dynamixel_bus import BusError
from tacdexgrasp.backends.fixed_wrist import FixedWrist
from tacdexgrasp.backends.leap_dynamixel import LeapDynamixelHand
from tacdexgrasp.backends.rig_config import RigConfig, load_rig_config
from tacdexgrasp.backends.tac3d_sensors import SensorError, Tac3DSensors
from tacdexgrasp.backends.ur_arm import ArmError, URWrist, connect
from tacdexgrasp.core.hardware import RigCapabilities, RigFault
from tacdexgrasp.core.types import TactileFrame

__all__ = ["RIG_ERRORS", "RigFault", "RigStartError", "HardwareRig", "build_hardware_rig"]

log = logging.getLogger("tacdexgrasp.core.hardware")

FIRST_FRAMES_TIMEOUT = 3.0
"""How long the start waits for the first frame of every sensor [s]."""

WAIT_SLICE = 0.02
"""`wait()` checks the faults this often [s]."""


class RigStartError(RuntimeError):
    """The rig could not start; the message says what does not answer."""


RIG_ERRORS = (RigStartError, RigFault, BusError, SensorError, ArmError)
"""What starting or running the real rig raises, each with a message in plain words (a bad
config file is a RigConfigError, a ValueError)."""


class HardwareRig(RigCapabilities):
    """The parts of a real rig behind the Rig interface (see the module doc)."""

    truth = None
    can_calibrate = True

    def __init__(self, config: RigConfig, hand, sensors, wrist, camera, object_spec, clock):
        self.config = config
        self.hand = hand
        self.sensors = sensors
        self.wrist = wrist
        self.camera = camera
        self.object_spec = object_spec
        self._clock = clock
        self.tactile_rate_hz = float(config.sensors.nominal_rate_hz)
        self.taxel_grid = tuple(config.sensors.grid)
        self._faulted: str | None = None

    @property
    def time(self) -> float:
        """The rig's clock [s]."""
        return self._clock()

    # -- hardware.Rig --------------------------------------------------------------------------
    def wait_for_frame(self) -> TactileFrame | None:
        """Wait for the next tactile frame (up to 3 frame periods); RigFault on a fault."""
        self.check()
        frame = self.sensors.wait_for_frame(3.0 / self.tactile_rate_hz)
        self.check()
        return frame

    def wait(self, duration: float) -> None:
        """Let `duration` [s] pass; RigFault on a fault."""
        end = self._clock() + max(float(duration), 0.0)
        while True:
            self.check()
            left = end - self._clock()
            if left <= 0:
                return
            time.sleep(min(left, WAIT_SLICE))

    # -- faults and the E-stop -----------------------------------------------------------------
    @property
    def fault(self) -> str | None:
        """The first part's fault (hand, then sensors, then arm), or None."""
        for part in (self.hand, self.sensors, self.wrist):
            reason = getattr(part, "fault", None)
            if reason:
                return reason
        return None

    def check(self) -> None:
        """RigFault (after applying the E-stop) when a part has faulted."""
        reason = self.fault
        if reason is None:
            return
        if self._faulted is None:
            self._faulted = reason
            log.error("rig fault, E-stop applied: %s", reason)
            self.estop()
        raise RigFault(reason)

    def estop(self) -> None:
        """The hardware E-stop: the hand's policy (open or torque off), the arm stopped."""
        self.hand.estop()
        self.wrist.stop()

    @property
    def estopped(self) -> bool:
        """Whether the E-stop is latched (the hand refuses commands until `rearm()`)."""
        return bool(getattr(self.hand, "estopped", False))

    def rearm(self) -> None:
        """Leave the E-stop (not after a fault: restart the rig)."""
        if self._faulted is not None:
            raise RigFault(f"the rig cannot be re-armed after a fault: {self._faulted}")
        self.hand.rearm()
        self.wrist.rearm()

    def calibrate(self, fingers=None) -> list[str]:
        """Re-zero the tactile sensors (`$C`); the fingers reached."""
        return self.sensors.calibrate(fingers)

    # -- the console's status line ---------------------------------------------------------------
    def rates(self) -> dict:
        """Measured rates: hand reads and commands, tactile frames per finger, arm servo."""
        return {
            "hand": self.hand.rates(),
            "tactile_hz": self.sensors.rates(),
            "arm": self.wrist.rates(),
        }

    def status_line(self) -> str:
        """'hand read 99 Hz, command 30 Hz | tactile index 31 middle 30 ... Hz (dropped: 3
        malformed) | arm 100 Hz'; the drops are the sensors' datagrams and frames refused,
        by reason (shown once there are any)."""
        r = self.rates()
        hand = f"hand read {r['hand']['read_hz']:.0f} Hz, command {r['hand']['command_hz']:.0f} Hz"
        tactile = " ".join(f"{f} {hz:.0f}" for f, hz in r["tactile_hz"].items())
        drops = getattr(self.sensors, "drops", dict)()
        if drops:
            tactile += " Hz (dropped: " + ", ".join(f"{n} {k}" for k, n in drops.items()) + ")"
        else:
            tactile += " Hz"
        arm = r["arm"]
        arm_text = f"arm {arm['servo_hz']:.0f} Hz" if arm.get("type") == "ur" else "fixed wrist"
        fault = self.fault
        return f"{hand} | tactile {tactile} | {arm_text}" + (
            f" | FAULT: {fault}" if fault else ""
        )

    def close(self) -> None:
        """Stop the arm, the hand (torque off unless configured otherwise) and the sensors."""
        for part in (self.wrist, self.hand, self.sensors):
            try:
                part.close()
            except Exception as exc:  # closing must go on to the next part
                log.error("closing %s failed: %s", type(part).__name__, exc)

    def __enter__(self) -> HardwareRig:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def object_spec_of(config: RigConfig):
    """The ObjectSpec of the config's object, or a placeholder for an unknown object (its mass
    and friction are not known: metrics that use them are not meaningful)."""
    from tacdexgrasp.objects import ObjectSpec, get_object

    if config.object is not None:
        return get_object(config.object)
    return ObjectSpec("unknown_object", "rigid", "box", (0.05, 0.05, 0.05), 0.1, 0.5)


def wait_first_frames(sensors: Tac3DSensors, timeout: float = FIRST_FRAMES_TIMEOUT) -> None:
    """Wait until every configured sensor has sent a frame; RigStartError names the others."""
    wanted = {s.finger for s in sensors.config.sensors}
    end = time.monotonic() + timeout
    frame = None
    while time.monotonic() < end:
        frame = sensors.wait_for_frame(0.1)
        if frame is not None and wanted <= set(frame.pads):
            return
    missing = [
        f"{f} (UDP port {s['port']}{', ' + _why(s) if _why(s) else ''})"
        for f, s in sensors.status().items()
        if s["frames"] == 0 or frame is None or f not in frame.pads
    ]
    raise RigStartError(
        f"no frames in {timeout:g} s from the tactile sensor(s) {', '.join(missing)}"
    )


def _why(status: dict) -> str:
    d = status["dropped"]
    if d["initializing"]:
        return f"still initialising ({status['initialize_progress']:.0f} %)"
    if d["wrong_sn"]:
        return f"frames come from SN {status['sn']}, not the configured one"
    if d["bad"] or d["malformed"] or d["bad_head"] or d["oversized"]:
        return f"frames cannot be decoded: {status['last_error']}"
    return ""


def build_hardware_rig(
    config: str | Path | RigConfig,
    arm=None,
    clock=None,
    first_frames_timeout: float = FIRST_FRAMES_TIMEOUT,
) -> HardwareRig:
    """Start the real rig of a config file (or RigConfig). RigStartError, BusError,
    SensorError or ArmError say in plain words what does not answer.

    arm: (control, receive) interfaces to use instead of connecting with ur-rtde (the tests'
    stand-in). clock: the rig's time [s] (default: the monotonic clock from 0 now; the
    emulated rig passes its simulation time, so that a simulation slower than real time
    slows the whole rig alike). first_frames_timeout: how long to wait for every sensor's
    first frame [s]."""
    if not isinstance(config, RigConfig):
        config = load_rig_config(config)
    if clock is None:
        t0 = time.monotonic()

        def clock() -> float:
            return time.monotonic() - t0

    spec = object_spec_of(config)
    camera = (
        PointCloudCamera(config.camera.point_cloud) if config.camera.point_cloud else NoCamera()
    )
    started = []
    try:
        sensors = Tac3DSensors(config.sensors, clock).start()
        started.append(sensors)
        wait_first_frames(sensors, first_frames_timeout)
        hand = LeapDynamixelHand(config.hand, clock).start()
        started.append(hand)
        if config.arm.type == "ur":
            control, receive = arm if arm is not None else connect(config.arm)
            wrist = URWrist(config.arm, control, receive, clock).start()
        else:
            wrist = FixedWrist(config.arm.pose, clock)
        started.append(wrist)
    except Exception:
        for part in reversed(started):
            part.close()
        raise
    return HardwareRig(config, hand, sensors, wrist, camera, spec, clock)
