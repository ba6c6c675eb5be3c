"""`tacdexgrasp hardware ...`: the real rig's commands.

tacdexgrasp hardware check --rig-config rig.toml [--seconds 2] [--json]
    what answers (hand servos, tactile sensors, arm, camera), the rates measured and what is
    missing, in plain words; exit 1 when a part does not answer. Nothing moves.
tacdexgrasp hardware tac3d-listen --port 9988 --frames 10 [--json] [--rig-config rig.toml]
    decode the Tac3D frames arriving on one UDP port and print, per frame: SN, index, send
    timestamp, the sensor's resultant force, and the pad-frame contact force, normal and
    centre of pressure the controller would see (mount and signs from --rig-config).
"""

from __future__ import annotations

import argparse
import queue
import sys

from app.arg_types import integer, number, port
from tacdexgrasp.backends.rig_config import (
    TAC3D_PORTS,
    RigConfigError,
    SensorConfig,
    SensorsConfig,
    load_rig_config,
)
from tacdexgrasp.core import strict_json


def add_parsers(subparsers) -> None:
    """Add `hardware check` and `hardware tac3d-listen` to the `tacdexgrasp` command."""
    hardware = subparsers.add_parser("hardware", help="the real rig: check it, listen to a sensor")
    sub = hardware.add_subparsers(dest="hardware_command", required=True)
    check = sub.add_parser("check", help="what answers, the rates measured, what is missing")
    check.add_argument("--rig-config", required=True, help="the rig's TOML file")
    check.add_argument("--seconds", type=number(0.2, 600.0), default=2.0,
                       help="time to measure the rates, 0.2-600 s")
    check.add_argument("--json", action="store_true", help="print one JSON object")
    listen = sub.add_parser("tac3d-listen", help="decode and print a Tac3D sensor's frames")
    listen.add_argument("--port", type=port(allow_any=False), default=9988,
                        help="UDP port the sensor sends to (1-65535)")
    listen.add_argument("--frames", type=integer(1, 1_000_000), default=10,
                        help="frames to print")
    listen.add_argument("--timeout", type=number(0.0, 3600.0, low_open=True), default=5.0,
                        help="seconds to wait per frame (0-3600, above 0)")
    listen.add_argument("--rig-config", help="take the sensor's mount and signs from this file")
    listen.add_argument(
        "--bind", default=None,
        help="local IPv4 address on the sensors' network (default: the rig file's, else "
        "127.0.0.1)",
    )
    listen.add_argument("--calibrate", action="store_true", help="send $C after the 1st frame")
    listen.add_argument("--json", action="store_true", help="one JSON object per frame")
    hardware.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.hardware_command == "check":
        return _check(args)
    return _listen(args)


def _check(args: argparse.Namespace) -> int:
    from tacdexgrasp.backends.rig_check import check_rig

    config = load_rig_config(args.rig_config)
    items = check_rig(config, seconds=max(args.seconds, 0.2))
    ok = all(item.ok for item in items)
    if args.json:
        out = {
            "ok": ok,
            "items": [
                {"part": i.part, "ok": i.ok, "text": i.text, "details": i.details} for i in items
            ],
        }
        print(strict_json.dumps(out, indent=2))
    else:
        for item in items:
            print(f"{'ok     ' if item.ok else 'MISSING'}  {item.text}")
        print("everything answers" if ok else "some parts do not answer (MISSING above)")
    return 0 if ok else 1


def _listen_config(args: argparse.Namespace) -> SensorsConfig:
    finger = next((f for f, p in TAC3D_PORTS.items() if p == args.port), "index")
    if args.rig_config is None:
        return SensorsConfig((SensorConfig(finger, args.port),), bind=args.bind or "127.0.0.1")
    config = load_rig_config(args.rig_config).sensors
    match = [s for s in config.sensors if s.port == args.port]
    if not match:
        ports = ", ".join(f"{s.finger} {s.port}" for s in config.sensors)
        raise RigConfigError(f"{args.rig_config}: no sensor on port {args.port} (it has {ports})")
    return SensorsConfig(
        (match[0],),
        bind=args.bind or config.bind,
        grid=config.grid,
        position_unit=config.position_unit,
        force_sign=config.force_sign,
        normal_sign=config.normal_sign,
        contact_threshold_n=config.contact_threshold_n,
        timeout_s=0.0,
    )


def frame_summary(frame, reading) -> dict:
    """What tac3d-listen prints for one frame (sensor frame raw values, pad frame mapped)."""
    fr = frame.mat("3D_ResultantForce")
    cop = reading.center_of_pressure()
    return {
        "finger": reading.finger,
        "SN": frame.sn,
        "index": frame.index,
        "send_timestamp": frame.send_timestamp,
        "recv_timestamp": frame.recv_timestamp,
        "resultant_force": None if fr is None else fr.reshape(3).tolist(),
        "pad": {
            "contact_force": reading.resultant.tolist(),
            "normal_force": reading.normal_force,
            "normal": None if reading.normal is None else reading.normal.tolist(),
            "center_of_pressure": None if cop is None else cop.tolist(),
        },
    }


def _listen(args: argparse.Namespace) -> int:
    from tacdexgrasp.backends.tac3d_sensors import SensorError, Tac3DSensors

    config = _listen_config(args)
    arrived: queue.Queue = queue.Queue()
    sensors = Tac3DSensors(config)
    sensors.on_frame = lambda finger, frame, reading: arrived.put((frame, reading))
    try:
        sensors.start()
    except SensorError as exc:
        print(f"tacdexgrasp hardware tac3d-listen: {exc}", file=sys.stderr)
        return 1
    printed = 0
    try:
        while printed < args.frames:
            try:
                frame, reading = arrived.get(timeout=args.timeout)
            except queue.Empty:
                _report_silence(args, sensors.status())
                return 1
            summary = frame_summary(frame, reading)
            if args.json:
                print(strict_json.dumps(summary), flush=True)
            else:
                print(_line(summary), flush=True)
            printed += 1
            if printed == 1 and args.calibrate:
                sensors.calibrate()
                print("sent $C (calibrate) to the sensor", file=sys.stderr)
        drops = sensors.drops()
        if drops:
            print(f"dropped on UDP port {args.port}: {_drops_text(drops)}", file=sys.stderr)
    finally:
        sensors.close()
    return 0


def _drops_text(drops: dict) -> str:
    """'3 malformed, 1 wrong_sn' from {reason: count}."""
    return ", ".join(f"{n} {reason}" for reason, n in drops.items())


def _report_silence(args: argparse.Namespace, status: dict) -> None:
    st = next(iter(status.values()))
    d = {k: v for k, v in st["dropped"].items() if v}
    why = f"; dropped: {_drops_text(d)} (last: {st['last_error']})" if d else ""
    print(
        f"tacdexgrasp hardware tac3d-listen: no frame on UDP port {args.port} for "
        f"{args.timeout:g} s{why}",
        file=sys.stderr,
    )


def _line(s: dict) -> str:
    pad = s["pad"]

    def fmt(v):
        return "-" if v is None else "(" + ", ".join(f"{x:+.3f}" for x in v) + ")"

    return (
        f"{s['SN']} #{s['index']} t={s['send_timestamp']:.3f} resultant {fmt(s['resultant_force'])}"
        f" N | pad force {fmt(pad['contact_force'])} N, normal {fmt(pad['normal'])}, "
        f"CoP {fmt(pad['center_of_pressure'])} m"
    )
