"""The real rig's configuration file (TOML): the hand's bus, the sensors' ports and mounts, the
arm, the camera stand-in and the object. `docs/rig.example.toml` shows every field.

    object = "white_box"        # optional: a built-in name or object file, for the metrics
    [hand]                      # the LEAP hand on its Dynamixel bus (leap_dynamixel)
    port = "/dev/ttyUSB0"       baud = 4000000
    ids = [0, ..., 15]          # motor id of each joint, LEAP order (leap_hand.JOINT_NAMES)
    offsets = [0.0, ...]        # [rad] motor = joint + pi + offset (see leap_motor)
    lower, upper = [...]        # [rad] optional, inside the URDF's limits
    current_limit_ma = 550      p_gain = 600  i_gain = 0  d_gain = 200
    side_ids = [0, 4, 8]        side_gain_scale = 0.75
    estop = "open"              # or "torque_off"
    open_pose = [0.0, ...]      # [rad] where "open" moves the hand
    read_rate_hz = 100          watchdog_s = 0.25   fast_sync_read = "auto"  # on | off
    [sensors]                   # options for all pads, then one table per finger
    bind = "127.0.0.1"          position_unit = 0.001   force_sign = 1.0   normal_sign = 1.0
    [sensors.index]
    port = 9988                 sn = "AD2-0046R"        # sn optional
    mount = { xyz = [0, 0, 0], rpy = [0, 0, 0] }        # pad from sensor [m], [rad]
    [arm]
    type = "fixed"              pose = { xyz = [...], rpy = [...] }   # world from palm
    # or type = "ur", host = "192.168.1.10", max_speed, max_rate, workspace_min/max ...
    [camera]
    point_cloud = "cloud.npy"   # optional: (k, 3) world points [m] of the object

Errors (RigConfigError, a ValueError) name the file, the table, the field and what is valid.
"""

from __future__ import annotations

import ipaddress
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.hand.leap_hand import N_JOINTS

ESTOP_POLICIES: tuple[str, ...] = ("open", "torque_off")
"""What the hand does on an E-stop or a bus fault: `open` moves to `open_pose` with torque on
under the current limit (the default: fingers do not go limp around an object or a person's
hand, and the force they can exert stays capped); `torque_off` disables every servo's torque
(the fingers go limp and can be moved by hand)."""

FAST_SYNC_READ_MODES: tuple[str, ...] = ("auto", "on", "off")
"""`auto`: use fast sync read when the servos answer it, else plain sync read."""

ARM_TYPES: tuple[str, ...] = ("fixed", "ur")

TAC3D_PORTS: dict[str, int] = {"index": 9988, "middle": 9989, "ring": 9990, "thumb": 9991}
"""The public LEAP + Tac3D setup's UDP port per finger."""


class RigConfigError(ValueError):
    """A rig config that cannot be used; the message names the file, table and field."""


@dataclass(frozen=True)
class Mount:
    """A rigid transform: translation xyz [m] and URDF roll-pitch-yaw [rad] (extrinsic X, Y,
    Z: R = Rz(yaw) Ry(pitch) Rx(roll)). It maps child-frame points into the parent frame."""

    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) parent-from-child rotation."""
        r, p, y = self.rpy
        cr, sr = math.cos(r), math.sin(r)
        cp, sp = math.cos(p), math.sin(p)
        cy, sy = math.cos(y), math.sin(y)
        return np.array(
            [
                [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                [-sp, cp * sr, cp * cr],
            ]
        )

    @property
    def translation(self) -> np.ndarray:
        return np.array(self.xyz, float)

    @property
    def matrix(self) -> np.ndarray:
        """4x4 homogeneous parent-from-child transform."""
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.rotation, self.translation
        return T


@dataclass(frozen=True)
class HandConfig:
    """The LEAP hand's bus and servo settings (see the module doc; units in the names)."""

    port: str = "/dev/ttyUSB0"
    baud: int = 4_000_000
    ids: tuple[int, ...] = tuple(range(N_JOINTS))
    offsets: tuple[float, ...] = (0.0,) * N_JOINTS
    lower: tuple[float, ...] | None = None
    upper: tuple[float, ...] | None = None
    current_limit_ma: float = 550.0
    p_gain: int = 600
    i_gain: int = 0
    d_gain: int = 200
    side_ids: tuple[int, ...] = (0, 4, 8)
    side_gain_scale: float = 0.75
    estop: str = "open"
    open_pose: tuple[float, ...] = (0.0,) * N_JOINTS
    read_rate_hz: float = 100.0
    watchdog_s: float = 0.25
    fast_sync_read: str = "auto"
    zero_return_delay: bool = True
    torque_per_amp: float = 0.5
    torque_off_on_close: bool = True


@dataclass(frozen=True)
class SensorConfig:
    """One Tac3D sensor: its finger, UDP port, expected serial number (None: any) and the
    pad-from-sensor mount."""

    finger: str
    port: int
    sn: str | None = None
    mount: Mount = field(default_factory=Mount)


@dataclass(frozen=True)
class SensorsConfig:
    """The Tac3D sensors and how their frames become pad readings.

    bind: the local IPv4 address the UDP ports listen on: this computer's address on the
    sensors' network (the default 127.0.0.1 hears only Tac3D cores on this computer; "0.0.0.0",
    every network, only when written so). grid: points per pad (rows, cols).
    position_unit: metres per unit of 3D_Positions (the SDK reports mm). force_sign,
    normal_sign: +1 or -1 applied to the forces and normals before the mount, so that a
    press reads as a negative pad z force and a normal about +z (check with
    `tacdexgrasp hardware tac3d-listen`). contact_threshold_n: below this pressing force [N]
    a pad reports no normal. stale_after_s: a pad whose newest frame is older is left out of
    the frames; timeout_s: a sensor silent this long is a fault (0: never). max_skew_s: how
    long a new combined frame waits for the other pads after the first one arrived.
    nominal_rate_hz: the frame rate the controller assumes.
    """

    sensors: tuple[SensorConfig, ...] = ()
    bind: str = "127.0.0.1"
    grid: tuple[int, int] = (20, 20)
    position_unit: float = 0.001
    force_sign: float = 1.0
    normal_sign: float = 1.0
    contact_threshold_n: float = 0.02
    stale_after_s: float = 0.1
    timeout_s: float = 1.0
    max_skew_s: float = 0.012
    nominal_rate_hz: float = 30.0


@dataclass(frozen=True)
class ArmConfig:
    """The arm carrying the hand.

    type "fixed": no arm; the wrist reports `pose` (world from palm) and the operator moves
    the hand. type "ur": a UR arm over ur-rtde at `host`, following trajectories by servoL at
    `servo_rate_hz` within `max_speed` [m/s], `max_rate` [rad/s] and the workspace box
    `workspace_min`..`workspace_max` [m] (palm position, world); `acceleration` [m/s^2] for
    stopping; `lookahead_time` [s] and `gain` are servoL's. `base` is the world-from-robot-
    base transform, `palm` the TCP-from-palm transform.
    """

    type: str = "fixed"
    host: str = ""
    pose: Mount = field(default_factory=lambda: Mount((0.0, 0.0, 0.3), (0.0, 0.0, 0.0)))
    max_speed: float = 0.10
    max_rate: float = 0.5
    acceleration: float = 0.5
    workspace_min: tuple[float, float, float] = (-0.6, -0.6, 0.0)
    workspace_max: tuple[float, float, float] = (0.6, 0.6, 0.8)
    servo_rate_hz: float = 100.0
    lookahead_time: float = 0.1
    gain: float = 300.0
    base: Mount = field(default_factory=Mount)
    palm: Mount = field(default_factory=Mount)


@dataclass(frozen=True)
class CameraConfig:
    """point_cloud: a file of the object's world points [m] ((k, 3) .npy, or text x y z per
    line) used as the camera's view; None: no camera (give the Episode a grasp file)."""

    point_cloud: str | None = None


@dataclass(frozen=True)
class RigConfig:
    """A whole rig. object: built-in name or object file for the metrics (None: unknown)."""

    hand: HandConfig = field(default_factory=HandConfig)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    arm: ArmConfig = field(default_factory=ArmConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    object: str | None = None
    path: Path | None = None


# -- reading -----------------------------------------------------------------------------------
class _Table:
    """Typed reads of one TOML table; every error names the file, the table and the field."""

    def __init__(self, data: Any, where: str, table: str):
        self.where, self.table = where, table
        if not isinstance(data, dict):
            self.fail(None, "must be a table")
        self.data = data
        self.used: set[str] = set()

    def fail(self, key: str | None, message: str):
        name = f"[{self.table}]" if key is None else f"[{self.table}] field {key!r}"
        raise RigConfigError(f"{self.where}: {name} {message}")

    def get(self, key: str, default):
        self.used.add(key)
        return self.data.get(key, default)

    def number(self, key: str, default: float, low: float, high: float) -> float:
        value = self.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.fail(key, f"must be a number in [{low:g}, {high:g}], got {value!r}")
        if not (math.isfinite(value) and low <= value <= high):
            self.fail(key, f"must be in [{low:g}, {high:g}], got {value!r}")
        return float(value)

    def integer(self, key: str, default: int, low: int, high: int) -> int:
        value = self.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            self.fail(key, f"must be an integer in [{low}, {high}], got {value!r}")
        return int(value)

    def string(self, key: str, default: str | None, choices=None) -> str | None:
        value = self.get(key, default)
        if value is None:
            return None
        if not isinstance(value, str):
            self.fail(key, f"must be a string, got {value!r}")
        if choices is not None and value not in choices:
            self.fail(key, f"is {value!r}; valid values: {', '.join(choices)}")
        return value

    def boolean(self, key: str, default: bool) -> bool:
        value = self.get(key, default)
        if not isinstance(value, bool):
            self.fail(key, f"must be true or false, got {value!r}")
        return value

    def vector(self, key: str, default, size: int, integer: bool = False):
        value = self.get(key, default)
        if value is None:
            return None
        kind = "integers" if integer else "numbers"
        ok = isinstance(value, list | tuple) and len(value) == size
        ok = ok and all(
            not isinstance(v, bool) and isinstance(v, int if integer else int | float)
            for v in value
        )
        if not ok or not all(math.isfinite(v) for v in value):
            self.fail(key, f"must be a list of {size} finite {kind}, got {value!r}")
        return tuple(int(v) for v in value) if integer else tuple(float(v) for v in value)

    def mount(self, key: str, default: Mount) -> Mount:
        value = self.get(key, None)
        if value is None:
            return default
        sub = _Table(value, self.where, f"{self.table}.{key}")
        mount = Mount(sub.vector("xyz", (0.0, 0.0, 0.0), 3), sub.vector("rpy", (0.0,) * 3, 3))
        sub.done()
        return mount

    def done(self, extra: tuple[str, ...] = ()) -> None:
        unknown = sorted(set(self.data) - self.used - set(extra))
        if unknown:
            valid = ", ".join(sorted(self.used))
            self.fail(None, f"has unknown field(s) {', '.join(map(repr, unknown))}; valid: {valid}")


def _hand(data: Any, where: str) -> HandConfig:
    t, d = _Table(data, where, "hand"), HandConfig()
    ids = t.vector("ids", d.ids, N_JOINTS, integer=True)
    if len(set(ids)) != N_JOINTS or not all(0 <= i <= 252 for i in ids):
        t.fail("ids", f"must be {N_JOINTS} different motor ids in [0, 252], got {list(ids)}")
    side = t.get("side_ids", list(d.side_ids))
    if not isinstance(side, list) or not all(i in ids for i in side):
        t.fail("side_ids", f"must list motor ids from 'ids', got {side!r}")
    lower = t.vector("lower", None, N_JOINTS)
    upper = t.vector("upper", None, N_JOINTS)
    pairs = zip(lower or (), upper or (), strict=False)
    if lower is not None and upper is not None and not all(a < b for a, b in pairs):
        t.fail("lower", "must be below 'upper' for every joint")
    hand = HandConfig(
        port=t.string("port", d.port),
        baud=t.integer("baud", d.baud, 9600, 10_500_000),
        ids=ids,
        offsets=t.vector("offsets", d.offsets, N_JOINTS),
        lower=lower,
        upper=upper,
        current_limit_ma=t.number("current_limit_ma", d.current_limit_ma, 10.0, 1750.0),
        p_gain=t.integer("p_gain", d.p_gain, 0, 16383),
        i_gain=t.integer("i_gain", d.i_gain, 0, 16383),
        d_gain=t.integer("d_gain", d.d_gain, 0, 16383),
        side_ids=tuple(int(i) for i in side),
        side_gain_scale=t.number("side_gain_scale", d.side_gain_scale, 0.0, 2.0),
        estop=t.string("estop", d.estop, ESTOP_POLICIES),
        open_pose=t.vector("open_pose", d.open_pose, N_JOINTS),
        read_rate_hz=t.number("read_rate_hz", d.read_rate_hz, 1.0, 1000.0),
        watchdog_s=t.number("watchdog_s", d.watchdog_s, 0.02, 10.0),
        fast_sync_read=t.string("fast_sync_read", d.fast_sync_read, FAST_SYNC_READ_MODES),
        zero_return_delay=t.boolean("zero_return_delay", d.zero_return_delay),
        torque_per_amp=t.number("torque_per_amp", d.torque_per_amp, 0.01, 10.0),
        torque_off_on_close=t.boolean("torque_off_on_close", d.torque_off_on_close),
    )
    t.done()
    return hand


def _sensors(data: Any, where: str) -> SensorsConfig:
    t, d = _Table(data, where, "sensors"), SensorsConfig()
    sensors = []
    for finger in FINGERS:
        if finger not in t.data:
            continue
        s = _Table(t.data[finger], where, f"sensors.{finger}")
        sensors.append(
            SensorConfig(
                finger,
                s.integer("port", TAC3D_PORTS[finger], 1, 65535),
                s.string("sn", None),
                s.mount("mount", Mount()),
            )
        )
        s.done()
    ports = [s.port for s in sensors]
    if len(set(ports)) != len(ports):
        t.fail(None, f"gives two sensors the same port: {ports}")
    grid = t.vector("grid", d.grid, 2, integer=True)
    if not all(2 <= n <= 64 for n in grid):
        t.fail("grid", f"must be 2..64 points per side, got {list(grid)}")
    config = SensorsConfig(
        sensors=tuple(sensors),
        bind=_ipv4(t, "bind", d.bind),
        grid=grid,
        position_unit=t.number("position_unit", d.position_unit, 1e-6, 1.0),
        force_sign=_sign(t, "force_sign", d.force_sign),
        normal_sign=_sign(t, "normal_sign", d.normal_sign),
        contact_threshold_n=t.number("contact_threshold_n", d.contact_threshold_n, 0.0, 10.0),
        stale_after_s=t.number("stale_after_s", d.stale_after_s, 0.01, 10.0),
        timeout_s=t.number("timeout_s", d.timeout_s, 0.0, 60.0),
        max_skew_s=t.number("max_skew_s", d.max_skew_s, 0.0, 1.0),
        nominal_rate_hz=t.number("nominal_rate_hz", d.nominal_rate_hz, 1.0, 1000.0),
    )
    t.done(extra=FINGERS)
    return config


def _ipv4(t: _Table, key: str, default: str) -> str:
    value = t.string(key, default)
    try:
        ipaddress.IPv4Address(value)
    except ValueError:
        t.fail(key, f"must be an IPv4 address (this computer's on the sensors' network), "
                    f"got {value!r}")
    return value


def _sign(t: _Table, key: str, default: float) -> float:
    value = t.number(key, default, -1.0, 1.0)
    if value not in (-1.0, 1.0):
        t.fail(key, f"must be 1 or -1, got {value!r}")
    return value


def _arm(data: Any, where: str) -> ArmConfig:
    t, d = _Table(data, where, "arm"), ArmConfig()
    kind = t.string("type", d.type, ARM_TYPES)
    host = t.string("host", d.host)
    if kind == "ur" and not host:
        t.fail("host", "is needed for type = 'ur' (the arm's IP address)")
    lo = t.vector("workspace_min", d.workspace_min, 3)
    hi = t.vector("workspace_max", d.workspace_max, 3)
    if not all(a < b for a, b in zip(lo, hi, strict=True)):
        t.fail("workspace_min", f"must be below 'workspace_max' on every axis: {lo} vs {hi}")
    arm = ArmConfig(
        type=kind,
        host=host,
        pose=t.mount("pose", d.pose),
        max_speed=t.number("max_speed", d.max_speed, 0.001, 1.0),
        max_rate=t.number("max_rate", d.max_rate, 0.01, 3.0),
        acceleration=t.number("acceleration", d.acceleration, 0.01, 5.0),
        workspace_min=lo,
        workspace_max=hi,
        servo_rate_hz=t.number("servo_rate_hz", d.servo_rate_hz, 1.0, 500.0),
        lookahead_time=t.number("lookahead_time", d.lookahead_time, 0.03, 0.2),
        gain=t.number("gain", d.gain, 100.0, 2000.0),
        base=t.mount("base", d.base),
        palm=t.mount("palm", d.palm),
    )
    t.done()
    return arm


def _camera(data: Any, where: str, folder: Path | None) -> CameraConfig:
    t = _Table(data, where, "camera")
    cloud = t.string("point_cloud", None)
    t.done()
    if cloud is not None and folder is not None and not Path(cloud).is_absolute():
        cloud = str(folder / cloud)
    return CameraConfig(cloud)


SECTIONS: tuple[str, ...] = ("object", "hand", "sensors", "arm", "camera")
"""Top-level keys of a rig config."""


def rig_config_from_dict(data: Any, where: str = "rig config", path: Path | None = None):
    """A RigConfig from parsed TOML (`where` names it in errors; relative files are taken
    from `path`'s folder)."""
    if not isinstance(data, dict):
        raise RigConfigError(f"{where}: must be a TOML document with tables {SECTIONS}")
    unknown = sorted(set(data) - set(SECTIONS))
    if unknown:
        raise RigConfigError(
            f"{where}: unknown key(s) {', '.join(map(repr, unknown))}; valid: {', '.join(SECTIONS)}"
        )
    obj = data.get("object")
    if obj is not None and not isinstance(obj, str):
        raise RigConfigError(f"{where}: 'object' must be a built-in object name or a file path")
    folder = path.parent if path is not None else None
    if obj is not None and folder is not None and obj.endswith((".toml", ".json")):
        if not Path(obj).is_absolute():
            obj = str(folder / obj)
    return RigConfig(
        hand=_hand(data.get("hand", {}), where),
        sensors=_sensors(data.get("sensors", {}), where),
        arm=_arm(data.get("arm", {}), where),
        camera=_camera(data.get("camera", {}), where, folder),
        object=obj,
        path=path,
    )


def load_rig_config(path: str | Path) -> RigConfig:
    """Read and check a rig config file; RigConfigError says what is wrong."""
    path = Path(path).expanduser()
    where = f"rig config {str(path)!r}"
    if not path.is_file():
        raise RigConfigError(f"{where} does not exist")
    from tacdexgrasp.core.safe_load import read_document

    data = read_document(path, "rig config", "TOML", error=RigConfigError, where=where)
    return rig_config_from_dict(data, where, path.resolve())


# -- writing -----------------------------------------------------------------------------------
def _toml_value(value) -> str:
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return repr(int(value))
    if isinstance(value, float | np.floating):
        return repr(float(value))
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, Mount):
        return f"{{ xyz = {_toml_value(value.xyz)}, rpy = {_toml_value(value.rpy)} }}"
    return "[" + ", ".join(_toml_value(v) for v in value) + "]"


def _toml_table(name: str, obj, skip: tuple[str, ...] = ()) -> list[str]:
    lines = [f"[{name}]"]
    for key, value in vars(obj).items():
        if key not in skip and value is not None:
            lines.append(f"{key} = {_toml_value(value)}")
    return lines


def dump_rig_config(config: RigConfig) -> str:
    """The TOML text of a RigConfig (load_rig_config reads it back to the same config)."""
    lines = [f"object = {_toml_value(config.object)}", ""] if config.object else []
    lines += _toml_table("hand", config.hand) + [""]
    lines += _toml_table("sensors", config.sensors, skip=("sensors",)) + [""]
    for s in config.sensors.sensors:
        lines += _toml_table(f"sensors.{s.finger}", s, skip=("finger",)) + [""]
    lines += _toml_table("arm", config.arm) + [""]
    if config.camera.point_cloud is not None:
        lines += _toml_table("camera", config.camera)
    return "\n".join(lines).rstrip() + "\n"
