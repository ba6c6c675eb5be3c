"""The one place that builds a rig for an episode: today the MuJoCo rig, realistic or ideal.

The Episode, the console and the bench get their rig from `build_rig`, so a hardware rig can
be added here without touching them. The simulator is imported only when a simulated rig is
built.
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.core.hardware import Rig
from tacdexgrasp.objects import BUILTIN_OBJECTS, PAPER_OBJECTS, ObjectSpec, get_object, vary

SIM_RIG_KINDS = ("realistic", "ideal")
"""Simulated rigs: `realistic` (the real hand's and sensors' imperfections, varied per episode,
the default) and `ideal` (nominal servos and sensors, for debugging)."""

POSE_YAW_RANGE = 0.15
"""Seeded episodes place the object with a yaw in +-this [rad] ..."""

POSE_OFFSET_RANGE = 0.005
"""... and a table position offset in +-this per axis [m] (seed 0: the nominal pose)."""


def resolve_object(obj) -> ObjectSpec:
    """An ObjectSpec from a spec, a built-in name or an object file (ValueError lists names)."""
    return obj if isinstance(obj, ObjectSpec) else get_object(obj)


def build_rig(
    kind: str = "realistic",
    obj=None,
    seed: int = 0,
    vary_object: bool = False,
    servo=None,
    tactile=None,
) -> Rig:
    """A simulated rig of `kind` with `obj` on the table, placed and varied by `seed`; or,
    when `kind` is a rig config file (`*.toml`), the real rig it describes, opened once per
    process and shared by every episode (`shared_hardware_rig`; the other arguments do not
    apply: the real object is on the real table).

    vary_object: on the ideal rig, also scale the object's mass and friction by a few %
    (seeded); the realistic rig always draws the object's mass and friction with the rest of
    its variation (`sim.variation`), so the flag adds nothing there.
    servo, tactile: override the rig kind's servo and tactile configuration.
    """
    if is_rig_config(kind):
        return shared_hardware_rig(kind)
    if kind not in SIM_RIG_KINDS:
        raise ValueError(f"unknown rig {kind!r}; valid rigs: {', '.join(SIM_RIG_KINDS)}")
    from tacdexgrasp.sim.factory import make_sim_rig

    spec = resolve_object(obj) if obj is not None else None
    rng = np.random.default_rng(seed)
    if vary_object and spec is not None and kind == "ideal":
        spec = vary(spec, rng)
    yaw = float(rng.uniform(-POSE_YAW_RANGE, POSE_YAW_RANGE)) if seed else 0.0
    offset = rng.uniform(-POSE_OFFSET_RANGE, POSE_OFFSET_RANGE, size=2) if seed else np.zeros(2)
    position = (offset[0], offset[1], 0.0)
    return make_sim_rig(kind, spec, position, yaw, seed=seed, servo=servo, tactile=tactile)


def servo_at_current(kind: str, milliamps: float | None):
    """The servo configuration of simulated rig `kind` with the servos' goal current at
    `milliamps` [mA] (`sim.factory.servo_with_goal_current`; every rig's default is the full
    LEAP hand's 550 mA, 350 mA models the LEAP Hand lite); None: None, the rig's own. The
    controller's force caps follow from the rig built with it (`hardware.Hand.torque_limit`,
    read by the Episode), not from here. ValueError for a current outside (0, 550] mA or a
    real rig (its current is its rig file's `hand.current_limit_ma`)."""
    if milliamps is None:
        return None
    if is_rig_config(kind):
        raise ValueError(
            "goal-current: a real rig takes its current from its rig file (hand.current_limit_ma)"
        )
    _check_sim_kind(kind)
    from tacdexgrasp.sim.factory import servo_with_goal_current

    try:
        return servo_with_goal_current(kind, milliamps)
    except ValueError as exc:
        raise ValueError(f"goal-current: {exc}") from None


# -- what a front end needs to know about the rigs, without importing the simulator itself ----
def _check_sim_kind(kind: str) -> None:
    if kind not in SIM_RIG_KINDS:
        raise ValueError(f"unknown rig {kind!r}; valid rigs: {', '.join(SIM_RIG_KINDS)}")


def object_names() -> tuple[str, ...]:
    """Keys of the built-in objects (the paper's twelve and "cup"), in catalogue order."""
    return tuple(BUILTIN_OBJECTS)


def paper_object_names() -> tuple[str, ...]:
    """Keys of the paper's twelve objects, in its tables' order."""
    return tuple(PAPER_OBJECTS)


def table_top_z(kind: str = "realistic") -> float:
    """Height of the table top the object rests on, in the world frame of rig `kind` [m] (a
    real rig's config does not say: the simulated one's, for the drawing)."""
    if not is_rig_config(kind):
        _check_sim_kind(kind)
    from tacdexgrasp.sim.scene import TABLE_TOP_Z

    return float(TABLE_TOP_Z)


def taxel_positions(kind: str = "realistic", tactile=None) -> np.ndarray:
    """(rows, cols, 2) taxel centres in the pad plane [m] of each fingertip pad of rig `kind`.

    tactile: the tactile configuration that overrides the kind's own (EpisodeConfig.tactile).
    A real rig (a rig config file): the taxels its sensors last sent.
    """
    if is_rig_config(kind):
        frame = shared_hardware_rig(kind).sensors.latest()
        pads = list(frame.pads.values()) if frame is not None else []
        if pads:
            return np.asarray(pads[0].taxel_positions, float)
    else:
        _check_sim_kind(kind)
    from tacdexgrasp.sim.tactile import TactileConfig

    return (tactile or TactileConfig()).taxel_positions()


def build_rig_from_config(path) -> Rig:
    """The real rig a rig config file describes (`tacdexgrasp.backends.rig_config`): the LEAP
    hand, the Tac3D sensors and the arm, started and ready (`backends.hardware_rig`)."""
    from tacdexgrasp.backends.hardware_rig import build_hardware_rig

    return build_hardware_rig(path)


def is_rig_config(kind) -> bool:
    """Whether a rig name is a real rig's config file (`*.toml`) rather than a simulated
    kind."""
    return str(kind).lower().endswith(".toml")


_SHARED: dict[str, Rig] = {}


def shared_hardware_rig(path) -> Rig:
    """The real rig of config file `path`, started on first use and shared from then on (one
    serial port, one set of UDP ports: the console's episodes take turns on it); closed at
    exit, or by `close_shared_rigs()`."""
    import atexit
    from pathlib import Path

    key = str(Path(path).resolve())
    rig = _SHARED.get(key)
    if rig is None:
        rig = _SHARED[key] = build_rig_from_config(path)
        if len(_SHARED) == 1:
            atexit.register(close_shared_rigs)
    return rig


def open_rig_config(path) -> Rig:
    """`shared_hardware_rig(path)` for a front end's `--rig-config`: a file that is no rig
    config (not `*.toml`), or a rig that does not start, is a ValueError that says why."""
    if not is_rig_config(path):
        raise ValueError(f"--rig-config: {path}: a rig config is a .toml file")
    from tacdexgrasp.backends.hardware_rig import RIG_ERRORS

    try:
        return shared_hardware_rig(path)
    except RIG_ERRORS as exc:
        raise ValueError(f"--rig-config: the rig did not start: {exc}") from None


def close_shared_rigs() -> None:
    """Close every real rig `shared_hardware_rig` opened."""
    while _SHARED:
        _, rig = _SHARED.popitem()
        rig.close()
