"""Typed operator commands: what a GUI callback may ask of the loop.

Callbacks never touch the episode; they build one of these frozen values and queue it. The
loop thread applies it between ticks (see `actions.py`); the E-stop does not queue, it goes
to the loop out of band (`ConsoleLoop.request_estop`). `needs_control` says whether only the
client holding the control lock may send it (the E-stop is open to every viewer). A command
that is not allowed now raises `Refused`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar


class Refused(RuntimeError):
    """A command the console does not allow now (the message says why)."""


@dataclass(frozen=True)
class Command:
    """Base of every console command."""

    needs_control: ClassVar[bool] = True
    moves_wrist: ClassVar[bool] = False


# -- stage actions (Algorithm 1) ------------------------------------------------------------
@dataclass(frozen=True)
class Predict(Command):
    """Capture the point cloud and plan a grasp."""


@dataclass(frozen=True)
class Grasp(Command):
    """Approach the pregrasp and close the fingers."""

    moves_wrist: ClassVar[bool] = True


@dataclass(frozen=True)
class Transport(Command):
    """Follow the scenario's wrist motion while the controller holds the object."""

    moves_wrist: ClassVar[bool] = True


@dataclass(frozen=True)
class Release(Command):
    """Open the hand and hold the wrist."""


@dataclass(frozen=True)
class Reset(Command):
    """Start a fresh episode with the current settings."""


@dataclass(frozen=True)
class EStop(Command):
    """Latching emergency stop: open the hand, hold the wrist; any viewer may send it."""

    needs_control: ClassVar[bool] = False


@dataclass(frozen=True)
class Rearm(Command):
    """Clear a latched E-stop."""


@dataclass(frozen=True)
class CalibrateSensors(Command):
    """Re-zero the real rig's tactile sensors (the Tac3D's calibrate command), with no finger
    touching anything."""


# -- episode setup ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Rebuild(Command):
    """Build a new episode: object (built-in name or object file), method, scenario, seed."""

    object: str
    method: str
    scenario: str
    seed: int = 0


# -- controller tuning -----------------------------------------------------------------------
@dataclass(frozen=True)
class SetParams(Command):
    """Change controller parameters by name (ControllerParams fields); next tick."""

    changes: tuple[tuple[str, float | int | bool | str], ...]

    @classmethod
    def of(cls, **changes) -> SetParams:
        return cls(tuple(sorted(changes.items())))


@dataclass(frozen=True)
class LoadPreset(Command):
    """Load controller parameters from the preset `name` in the presets folder."""

    name: str


@dataclass(frozen=True)
class SavePreset(Command):
    """Save the current controller parameters as preset `name` (.json) in the presets folder."""

    name: str


@dataclass(frozen=True)
class ListPresets(Command):
    """Read the names of the presets in the presets folder (for the Tune tab)."""

    needs_control: ClassVar[bool] = False


# -- recording -------------------------------------------------------------------------------
@dataclass(frozen=True)
class SetRecording(Command):
    """Start (True) or stop (False) recording this episode and every later one."""

    on: bool


# -- time ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SetPaused(Command):
    """Pause or resume the simulation."""

    paused: bool


@dataclass(frozen=True)
class Step(Command):
    """Advance `ticks` controller ticks while paused."""

    ticks: int = 1


@dataclass(frozen=True)
class SetSpeed(Command):
    """Simulated seconds per wall second; 0 runs as fast as the machine allows."""

    speed: float


# -- disturbances ----------------------------------------------------------------------------
@dataclass(frozen=True)
class AddMass(Command):
    """Add `mass` [kg] to the object: at once, or poured over `duration` [s] (rice)."""

    mass: float
    duration: float = 0.0


@dataclass(frozen=True)
class Push(Command):
    """Push the object with `force` (3,) [N] for `duration` [s]."""

    force: tuple[float, float, float]
    duration: float


@dataclass(frozen=True)
class Shake(Command):
    """Shake the wrist about its commanded pose: amplitude [m], frequency [Hz], duration [s]."""

    moves_wrist: ClassVar[bool] = True
    amplitude: float = 0.02
    frequency: float = 3.0
    duration: float = 3.0
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class TraceLetters(Command):
    """Trace capital letters in the air from the commanded pose; size [m]."""

    moves_wrist: ClassVar[bool] = True
    text: str = "AR"
    size: float = 0.08


@dataclass(frozen=True)
class TeleopPose(Command):
    """Move the wrist to a pose within the mount's speed limits: position [m], wxyz."""

    moves_wrist: ClassVar[bool] = True
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)


# -- view ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SetOverlay(Command):
    """Show or hide one overlay of the 3D view (see scene.OVERLAYS)."""

    name: str
    visible: bool


# -- internal --------------------------------------------------------------------------------
@dataclass(frozen=True)
class JobDone(Command):
    """A job's result coming back to the loop (posted by the loop's jobs, never by a GUI)."""

    needs_control: ClassVar[bool] = False
    job: int = 0
    result: object = None
    error: BaseException | None = None


@dataclass(frozen=True)
class Queued:
    """A command on its way to the loop: who sent it, when [perf_counter s], its number."""

    command: Command
    client_id: int | None
    seq: int
    submitted: float
    applied: float = field(default=float("nan"), compare=False)
