"""`tacdexgrasp hardware check`: what of a rig config answers, the rates measured, what is
missing, in plain words. Nothing moves: the hand is only pinged and read (torque untouched),
the sensors are listened to, the arm's receive interface alone is opened.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from tacdexgrasp.backends.camera import load_cloud
from tacdexgrasp.backends.dynamixel_bus import BusConnection, BusError, joint_label
from tacdexgrasp.backends.leap_dynamixel import joint_limits
from tacdexgrasp.backends.leap_motor import units_to_joint
from tacdexgrasp.backends.rig_config import RigConfig
from tacdexgrasp.backends.tac3d_sensors import SensorError, Tac3DSensors
from tacdexgrasp.hand.leap_hand import JOINT_NAMES

LIMIT_MARGIN = 0.2
"""A joint reading this far outside its limits [rad] hints at wrong offsets."""


@dataclass(frozen=True)
class CheckItem:
    """One line of the check: the part, whether it is usable, the sentence, the numbers."""

    part: str
    ok: bool
    text: str
    details: dict = field(default_factory=dict)


def check_sensors(config: RigConfig, seconds: float) -> list[CheckItem]:
    """Listen to every configured sensor for `seconds`."""
    sc = config.sensors
    if not sc.sensors:
        return [CheckItem("sensors", False, "no tactile sensors are configured ([sensors.*])")]
    try:
        sensors = Tac3DSensors(sc).start()
    except SensorError as exc:
        return [CheckItem("sensors", False, str(exc))]
    try:
        time.sleep(seconds)
        status = sensors.status()
        frames = {s.finger: sensors.last_frame(s.finger) for s in sc.sensors}
    finally:
        sensors.close()
    items = []
    if sc.bind == "0.0.0.0":
        text = "the sensors' ports listen on every network (bind 0.0.0.0): set [sensors] bind"
        items.append(CheckItem("sensors", True, text + " to this computer's address on theirs"))
    for s in sc.sensors:
        st, frame = status[s.finger], frames[s.finger]
        where = f"{s.finger} sensor on UDP port {s.port}"
        d = st["dropped"]
        if frame is not None:
            fr = frame.mat("3D_ResultantForce")
            rest = "" if fr is None else f", resultant now {np.round(fr.reshape(3), 3).tolist()} N"
            text = f"{where}: {st['rate_hz']:.1f} frames/s, SN {st['sn']}{rest}"
            dropped = {k: v for k, v in d.items() if v}
            if dropped:
                counts = ", ".join(f"{n} {reason}" for reason, n in dropped.items())
                text += f" (dropped: {counts}; last: {st['last_error']})"
            items.append(CheckItem(s.finger, True, text, st))
        elif d["initializing"]:
            progress = st["initialize_progress"]
            text = f"{where}: answers but is still initialising ({progress:.0f} %); wait and retry"
            items.append(CheckItem(s.finger, False, text, st))
        elif d["wrong_sn"]:
            text = f"{where}: frames come from SN {st['sn']}, the config expects {s.sn}"
            items.append(CheckItem(s.finger, False, text + " (cables or ports swapped?)", st))
        elif d["bad"] or d["malformed"] or d["bad_head"] or d["oversized"]:
            text = f"{where}: frames arrive but cannot be decoded: {st['last_error']}"
            items.append(CheckItem(s.finger, False, text, st))
        else:
            text = (
                f"{where}: no frames in {seconds:g} s (is its Tac3D core running and sending to "
                f"this computer's port {s.port}?)"
            )
            items.append(CheckItem(s.finger, False, text, st))
    return items


def check_hand(config: RigConfig, seconds: float) -> list[CheckItem]:
    """Ping every servo, read their health, measure the state read rate (read-only)."""
    c = config.hand
    try:
        bus = BusConnection(c.port, c.baud, c.ids)
    except BusError as exc:
        return [CheckItem("hand", False, str(exc))]
    items = []
    try:
        infos = [bus.info(i) for i in c.ids]
        answering = [i for i in infos if i.model is not None]
        missing = [joint_label(c.ids, i.dxl_id) for i in infos if i.model is None]
        if answering:
            volts = [i.voltage for i in answering if i.voltage is not None]
            temps = [i.temperature for i in answering if i.temperature is not None]
            text = (
                f"hand on {c.port} at {c.baud} baud: {len(answering)} of {len(c.ids)} servos answer"
            )
            if volts and temps:
                text += f", {min(volts):.1f}-{max(volts):.1f} V, up to {max(temps):.0f} C"
            items.append(CheckItem("hand", not missing, text, {"servos": len(answering)}))
        if missing:
            text = f"servo(s) {', '.join(missing)} do not answer (power, cable, ids, baud rate?)"
            items.append(CheckItem("hand", False, text))
        errors = [i for i in answering if i.hardware_error]
        for i in errors:
            text = (
                f"servo {joint_label(c.ids, i.dxl_id)} reports hardware error "
                f"{i.hardware_error:#04x} (overload, overheating or voltage: power-cycle it)"
            )
            items.append(CheckItem("hand", False, text))
        if not missing:
            items += _read_rates(bus, c, seconds)
    finally:
        bus.close()
    return items


def _read_rates(bus: BusConnection, c, seconds: float) -> list[CheckItem]:
    items = []
    fast = bus.use_fast_read("auto") if c.fast_sync_read == "auto" else c.fast_sync_read == "on"
    modes = [True, False] if fast else [False]
    last = None
    for mode in modes:
        bus.fast = mode
        n, errors, t0 = 0, 0, time.monotonic()
        while time.monotonic() - t0 < seconds / len(modes):
            read = bus.read_state()
            if read.ok:
                n, last = n + 1, read
            else:
                errors += 1
        span = time.monotonic() - t0
        name = "fast sync read" if mode else "sync read"
        text = f"{name} of all servos: {n / span:.0f} reads/s"
        text += f" ({errors} failed)" if errors else ""
        items.append(CheckItem("hand rate", n > 0, text, {"mode": name, "hz": n / span}))
    if not fast:
        items.append(CheckItem("hand rate", True, "fast sync read: not answered (older firmware)"))
    if last is not None:
        q = units_to_joint(last.position, c.offsets)
        lower, upper = joint_limits(c)
        bad = np.flatnonzero((q < lower - LIMIT_MARGIN) | (q > upper + LIMIT_MARGIN))
        for k in bad:
            text = (
                f"joint {JOINT_NAMES[k]} reads {q[k]:.2f} rad, outside its limits "
                f"[{lower[k]:.2f}, {upper[k]:.2f}]: check hand.offsets and the motor ids"
            )
            items.append(CheckItem("hand", False, text))
    return items


def check_arm(config: RigConfig, receive=None) -> list[CheckItem]:
    """The arm: a fixed wrist's pose, or whether the UR arm's receive interface answers."""
    a = config.arm
    if a.type == "fixed":
        pose = np.round(a.pose.translation, 3).tolist()
        return [CheckItem("arm", True, f"no arm: the wrist is fixed at {pose} m (world)")]
    if receive is None:
        try:
            import rtde_receive
        except ImportError:
            text = "ur-rtde is not installed; install the ur extra: pip install -e '.[ur]'"
            return [CheckItem("arm", False, text)]
        try:
            receive = rtde_receive.RTDEReceiveInterface(a.host)
        except Exception as exc:  # ur-rtde raises RuntimeError when the arm does not answer
            return [CheckItem("arm", False, f"the UR arm at {a.host} does not answer: {exc}")]
    try:
        tcp = receive.getActualTCPPose()
    except Exception as exc:  # a dropped connection
        return [CheckItem("arm", False, f"the UR arm at {a.host} stopped answering: {exc}")]
    pose = np.round(tcp[:3], 3).tolist()
    return [CheckItem("arm", True, f"UR arm at {a.host} answers; TCP at {pose} m (robot base)")]


def check_camera(config: RigConfig) -> list[CheckItem]:
    path = config.camera.point_cloud
    if path is None:
        text = "no camera: the prediction stage needs a grasp file (--grasp grasp.json)"
        return [CheckItem("camera", True, text)]
    try:
        points = load_cloud(path)
    except ValueError as exc:
        return [CheckItem("camera", False, str(exc))]
    return [CheckItem("camera", True, f"point cloud {path}: {len(points)} points")]


def check_rig(config: RigConfig, seconds: float = 2.0, arm_receive=None) -> list[CheckItem]:
    """Every check, sensors first (they need time to listen), then hand, arm, camera."""
    return (
        check_sensors(config, seconds / 2)
        + check_hand(config, seconds / 2)
        + check_arm(config, arm_receive)
        + check_camera(config)
    )
