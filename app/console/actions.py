"""What each command does to the episode. Runs only on the loop thread, between ticks.

A handler returns a short message for the operator, or raises: `Refused` (and the library's
StageError / ValueError) for actions that are not allowed now or have bad arguments. The loop
shows either to the operator; nothing is swallowed. Handlers act through `Episode` methods
only (the Episode decides what each stage allows, wrist motions included); they see the loop
as the `ConsoleState` protocol, so that this module does not import the loop. Handlers whose
work is slow (preset files, building an episode, planning) start a job (`jobs.py`) and
finish in its `done` callback, back on the loop thread.
"""

from __future__ import annotations

import stat
from collections.abc import Callable
from dataclasses import replace
from typing import Protocol

import numpy as np

from app.console import commands as c
from app.console.frame import PlanPoses
from app.console.geometry import matrix_from_wxyz
from app.console.presets import PresetStore, preset_name
from tacdexgrasp import workspace
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.episode import Episode, EpisodeConfig, Stage, StageError
from tacdexgrasp.workspace import clip_wrist_position


class ConsoleState(Protocol):
    """What the handlers use of the console loop (`loop.ConsoleLoop` implements it)."""

    episode: Episode
    teleop_goal: tuple[np.ndarray, np.ndarray] | None
    """Where the operator last sent the wrist: position [m], rotation (3, 3); None: not set."""
    overlays: dict[str, bool]
    paused: bool
    pending_steps: int
    presets: PresetStore
    preset_names: list[str]

    @property
    def params(self) -> ControllerParams: ...

    @property
    def estop_latched(self) -> bool: ...

    def build_episode(self, config: EpisodeConfig) -> Episode: ...

    def install(self, episode: Episode) -> None: ...

    def start_job(self, name, work, done, client_id=None, exclusive=False, timeout=10.0): ...

    def start_recording(self) -> str: ...

    def stop_recording(self) -> str: ...

    def set_params(self, params: ControllerParams, origin: int | None) -> None: ...

    def set_paused(self, paused: bool) -> None: ...

    def set_speed(self, speed: float) -> None: ...

    def rebuild(self, config: EpisodeConfig) -> None: ...


class Refused(RuntimeError):
    """A command the console does not allow now (the message says why)."""


def _require_armed(loop: ConsoleState, what: str) -> None:
    if loop.estop_latched:
        raise Refused(f"{what}: the E-stop is latched; re-arm first")


PREDICT_TIMEOUT = 60.0
"""[s] after which a grasp prediction still running is reported (it keeps the episode)."""


# -- stage actions ----------------------------------------------------------------------------
def _predict(loop: ConsoleState, cmd: c.Predict, client_id: int | None) -> str:
    """Plan on a job thread that holds the episode (the loop does not tick meanwhile)."""
    ep = loop.episode
    _require_armed(loop, "predict")
    if not ep.can("predict"):
        ep.predict()  # raises the Episode's StageError, which says why
    ep.note_event("operator: predict")

    def done(_) -> str:
        if ep.stage == Stage.FAILED:
            raise Refused(f"prediction failed: {ep.failure}")
        plan = ep.plan
        family = getattr(plan, "family", "")
        others = ", ".join(
            f"{a.family} {a.capacity:.2f} N" for a in getattr(plan, "alternatives", ())
        )
        named = f" ({family} grasp, capacity {plan.capacity:.2f} N)" if family else ""
        fainter = f"; fainter ghosts: the other families' best ({others})" if others else ""
        return f"grasp predicted{named}: the ghost hand shows the pregrasp and the grasp{fainter}"

    loop.start_job("predict", ep.predict, done, client_id, True, PREDICT_TIMEOUT)
    return ""


def _grasp(loop: ConsoleState, cmd: c.Grasp) -> str:
    loop.episode.note_event("operator: grasp")
    loop.episode.grasp()
    loop.teleop_goal = None
    return ""  # the stage line says what happens (approach, then closing)


def _transport(loop: ConsoleState, cmd: c.Transport) -> str:
    loop.episode.note_event("operator: transport")
    loop.episode.transport()
    loop.teleop_goal = None
    return ""  # the stage line shows the scenario while it runs


def _release(loop: ConsoleState, cmd: c.Release) -> str:
    loop.episode.note_event("operator: release")
    loop.episode.release()
    loop.teleop_goal = None
    return "released"


def _build(loop: ConsoleState, config: EpisodeConfig, what: str, text: str, client_id) -> str:
    """Build a new episode on a job thread; install it unless the E-stop latched meanwhile."""
    _require_armed(loop, what)

    def done(episode: Episode) -> str:
        if loop.estop_latched:
            raise Refused(f"{what}: the E-stop latched while the episode was built; discarded")
        loop.install(episode)
        return text

    def work() -> Episode:
        check_object_file(config.object)
        return loop.build_episode(config)

    loop.start_job(what, work, done, client_id)
    return ""


MAX_OBJECT_FILE_BYTES = 1 << 20
"""Largest object file (TOML or JSON) the console reads [bytes]."""


def check_object_file(obj) -> None:
    """An object named by a path must be a regular file of at most MAX_OBJECT_FILE_BYTES
    (no FIFO, device or endless file); built-in names and specs pass. Runs on a job thread."""
    from pathlib import Path

    from tacdexgrasp.rigs import object_names

    if not isinstance(obj, str) or obj in object_names():
        return
    try:
        info = Path(obj).expanduser().stat()
    except OSError:
        return  # no such file: the loader says so, with the built-in names
    if not stat.S_ISREG(info.st_mode):
        raise Refused(f"object file {obj!r} is not a regular file")
    if info.st_size > MAX_OBJECT_FILE_BYTES:
        raise Refused(f"object file {obj!r}: {info.st_size} bytes, over {MAX_OBJECT_FILE_BYTES}")


def _reset(loop: ConsoleState, cmd: c.Reset, client_id: int | None) -> str:
    return _build(loop, loop.episode.config, "reset", "episode reset", client_id)


def _estop(loop: ConsoleState, cmd: c.EStop) -> str:
    loop.episode.note_event("operator: E-stop")
    loop.episode.estop()
    loop.teleop_goal = None
    return "E-STOP latched: hand opened, wrist held. Re-arm to continue."


def _rearm(loop: ConsoleState, cmd: c.Rearm) -> str:
    if not loop.episode.estopped:
        raise Refused("re-arm: the E-stop is not latched")
    loop.episode.rearm()
    loop.episode.note_event("operator: re-arm")
    return "re-armed: the episode continues from idle"


def _calibrate(loop: ConsoleState, cmd: c.CalibrateSensors) -> str:
    try:
        reached = loop.episode.calibrate_sensors()
    except (ValueError, StageError) as exc:
        raise Refused(f"calibrate: {exc}") from None
    return f"calibration sent to the {', '.join(reached)} sensors"


def _rebuild(loop: ConsoleState, cmd: c.Rebuild, client_id: int | None) -> str:
    _require_armed(loop, "rebuild")
    config = replace(
        loop.episode.config,
        object=cmd.object,
        method=cmd.method,
        scenario=cmd.scenario,
        seed=int(cmd.seed),
        vary_object=int(cmd.seed) > 0,
        external_grasp=None,
    )
    text = f"new episode: {cmd.object} with {cmd.method}, scenario {cmd.scenario}"
    return _build(loop, config, "rebuild", text, client_id)


# -- tuning -----------------------------------------------------------------------------------
def _set_params(loop: ConsoleState, cmd: c.SetParams, client_id: int | None) -> str:
    params = loop.params.with_changes(**dict(cmd.changes))
    loop.set_params(params, origin=client_id)
    text = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in cmd.changes)
    loop.episode.note_event(f"operator: params {text}")
    return f"parameters: {text}"


def _load_preset(loop: ConsoleState, cmd: c.LoadPreset, client_id: int | None) -> str:
    """Read the preset on a job thread (bounded, regular files in the presets folder only);
    apply it and show what was translated from an old layout."""
    store = loop.presets
    preset_name(cmd.name)  # a bad name is refused at once

    def done(report) -> str:
        loop.set_params(report.params, origin=None)
        loop.episode.note_event(f"operator: loaded preset {cmd.name}")
        notes = "; ".join(report.notes)
        return f"loaded preset {cmd.name}" + (f" (translated: {notes})" if notes else "")

    loop.start_job("load preset", lambda: store.load(cmd.name), done, client_id)
    return ""


def _save_preset(loop: ConsoleState, cmd: c.SavePreset, client_id: int | None) -> str:
    store, params = loop.presets, loop.params  # the parameters of now, taken on this thread
    preset_name(cmd.name)

    def work():
        return store.save(cmd.name, params), store.names()

    def done(result) -> str:
        path, names = result
        loop.preset_names[:] = names
        loop.episode.note_event(f"operator: saved preset {path.name}")
        return f"saved preset {path.name} in {store.folder}"

    loop.start_job("save preset", work, done, client_id)
    return ""


def _list_presets(loop: ConsoleState, cmd: c.ListPresets, client_id: int | None) -> str:
    def done(names) -> str:
        loop.preset_names[:] = names
        return ""

    loop.start_job("list presets", loop.presets.names, done, client_id)
    return ""


def _set_recording(loop: ConsoleState, cmd: c.SetRecording) -> str:
    return loop.start_recording() if cmd.on else loop.stop_recording()


# -- time -------------------------------------------------------------------------------------
def _set_paused(loop: ConsoleState, cmd: c.SetPaused) -> str:
    loop.set_paused(cmd.paused)
    loop.episode.note_event("operator: pause" if cmd.paused else "operator: resume")
    return "paused" if cmd.paused else "running"


def _step(loop: ConsoleState, cmd: c.Step) -> str:
    if not loop.paused:
        raise Refused("single step works while paused; pause first")
    if not 1 <= int(cmd.ticks) <= 1000:
        raise Refused(f"step: ticks must be 1..1000, got {cmd.ticks}")
    loop.pending_steps += int(cmd.ticks)
    loop.episode.note_event(f"operator: step {int(cmd.ticks)}")
    return f"stepping {cmd.ticks} tick(s)"


def _set_speed(loop: ConsoleState, cmd: c.SetSpeed) -> str:
    if not np.isfinite(cmd.speed) or cmd.speed < 0 or cmd.speed > 100:
        raise Refused(f"speed must be in [0, 100] (0 = as fast as possible), got {cmd.speed}")
    loop.set_speed(float(cmd.speed))
    loop.episode.note_event(f"operator: speed {cmd.speed:g}")
    return "speed: as fast as possible" if cmd.speed == 0 else f"speed {cmd.speed:g}x"


# -- disturbances -----------------------------------------------------------------------------
def _add_mass(loop: ConsoleState, cmd: c.AddMass) -> str:
    if cmd.duration > 0:
        loop.episode.pour(float(cmd.mass), float(cmd.duration))
        return f"pouring {cmd.mass * 1000:.0f} g over {cmd.duration:g} s"
    loop.episode.add_mass(float(cmd.mass))
    return f"added {cmd.mass * 1000:.0f} g"


def _push(loop: ConsoleState, cmd: c.Push) -> str:
    loop.episode.push(np.asarray(cmd.force, float), float(cmd.duration))
    return f"push {np.round(cmd.force, 3).tolist()} N for {cmd.duration:.2f} s"


def _shake(loop: ConsoleState, cmd: c.Shake) -> str:
    loop.episode.shake(cmd.amplitude, cmd.frequency, cmd.duration, cmd.axis)
    loop.teleop_goal = None
    return f"shake +-{cmd.amplitude * 100:.1f} cm at {cmd.frequency:g} Hz for {cmd.duration:g} s"


def _letters(loop: ConsoleState, cmd: c.TraceLetters) -> str:
    loop.episode.trace_letters(cmd.text, cmd.size)
    loop.teleop_goal = None
    return f"tracing {cmd.text!r}"


def _teleop(loop: ConsoleState, cmd: c.TeleopPose) -> str:
    """Move the wrist toward the gizmo's pose, clipped into the workspace box (the palm stays
    above the table); the operator is told when a drag first leaves the box."""
    R = matrix_from_wxyz(cmd.wxyz)
    position = np.asarray(cmd.position, float)
    if position.shape != (3,) or not np.all(np.isfinite(position)):
        raise Refused(f"teleop: the position must be 3 finite numbers [m], got {cmd.position}")
    position, clipped = clip_wrist_position(position)
    previous = loop.teleop_goal
    was_clipped = previous is not None and _on_workspace_edge(previous[0])
    loop.episode.move_wrist(position, R)
    loop.teleop_goal = (position, R)
    if clipped and not was_clipped:
        return f"teleop: the wrist stops at the workspace's edge ({workspace.describe()})"
    return ""


def _on_workspace_edge(position: np.ndarray) -> bool:
    lo, hi = np.asarray(workspace.WORKSPACE_MIN), np.asarray(workspace.WORKSPACE_MAX)
    return bool(np.any(np.isclose(position, lo) | np.isclose(position, hi)))


# -- view -------------------------------------------------------------------------------------
def _overlay(loop: ConsoleState, cmd: c.SetOverlay) -> str:
    if cmd.name not in loop.overlays:
        raise Refused(f"unknown overlay {cmd.name!r}; valid: {', '.join(loop.overlays)}")
    loop.overlays[cmd.name] = bool(cmd.visible)
    return ""


HANDLERS: dict[type, Callable] = {
    c.Predict: _predict,
    c.Grasp: _grasp,
    c.Transport: _transport,
    c.Release: _release,
    c.Reset: _reset,
    c.EStop: _estop,
    c.Rearm: _rearm,
    c.CalibrateSensors: _calibrate,
    c.Rebuild: _rebuild,
    c.LoadPreset: _load_preset,
    c.SavePreset: _save_preset,
    c.ListPresets: _list_presets,
    c.SetRecording: _set_recording,
    c.SetPaused: _set_paused,
    c.Step: _step,
    c.SetSpeed: _set_speed,
    c.AddMass: _add_mass,
    c.Push: _push,
    c.Shake: _shake,
    c.TraceLetters: _letters,
    c.TeleopPose: _teleop,
    c.SetOverlay: _overlay,
}
"""Command type -> handler(loop, command)."""


WITH_CLIENT = (c.SetParams, c.Predict, c.Reset, c.Rebuild, c.LoadPreset, c.SavePreset,
               c.ListPresets)
"""Handlers that also take the client id (for their jobs' messages, or the parameters'
origin)."""

HANDLERS[c.SetParams] = _set_params


def apply(loop: ConsoleState, cmd: c.Command, client_id: int | None = None) -> str:
    """Apply one command to the loop's episode; returns a message for the operator."""
    handler = HANDLERS.get(type(cmd))
    if handler is None:
        raise Refused(f"unknown command {type(cmd).__name__}")
    if isinstance(cmd, WITH_CLIENT):
        return handler(loop, cmd, client_id)
    return handler(loop, cmd)


def legal_actions(loop: ConsoleState) -> dict[str, bool]:
    """Which stage buttons, wrist motions ("wrist"), reset and re-arm are allowed now: the
    Episode's answer (`Episode.allowed`), plus the console's own reset and re-arm."""
    ep = loop.episode
    latched = loop.estop_latched
    legal = {k: v and not latched for k, v in ep.allowed().items()}
    legal["reset"] = not latched
    legal["rearm"] = ep.estopped
    return legal


STAGE_TEXT = {
    Stage.IDLE: "idle: Predict plans a grasp from the camera's point cloud",
    Stage.PREDICTED: "grasp predicted (ghost hand): Grasp approaches and closes",
    Stage.APPROACH: "approaching the pregrasp",
    Stage.CLOSING: "closing the fingers until each pad senses the object",
    Stage.GRASPED: "grasped: Transport lifts the object",
    Stage.DONE: "transport finished: holding the object; Release or Reset",
    Stage.RELEASE: "released: the hand is open, the wrist holds",
    Stage.ESTOP: "E-STOP latched: hand open, wrist held; Re-arm to continue",
    Stage.SETDOWN: "setting the object down on the table, then opening (the faults say why)",
    Stage.REGRASP: "the object pivots off its centre of mass: setting it down to grasp it "
    "again over the estimate",
}
"""What each stage means for the operator (transport and failed are built from the episode)."""


def stage_text(loop: ConsoleState) -> str:
    """A line on the stage the episode is in now (so it is never stale)."""
    ep = loop.episode
    if ep.stage == Stage.TRANSPORT:
        return f"transport: {ep.scenario.description}"
    if ep.stage == Stage.FAILED:
        return f"failed: {ep.failure}" if ep.failure else "failed"
    return STAGE_TEXT.get(ep.stage, ep.stage.value)


def plan_poses(loop: ConsoleState) -> PlanPoses | None:
    """The predicted grasp to draw as a ghost hand, while it is still ahead (predicted and
    approach); None otherwise."""
    ep = loop.episode
    plan = ep.plan
    if plan is None or ep.stage not in (Stage.PREDICTED, Stage.APPROACH):
        return None
    wrist = plan.wrist if plan.wrist is not None else ep.commanded_wrist_pose()
    q0 = np.asarray(plan.q_pregrasp, float)
    alternatives = tuple(
        (a.family, float(a.capacity), np.asarray(a.wrist.position, float),
         np.asarray(a.wrist.rotation, float), np.asarray(a.q_grasp, float))
        for a in getattr(plan, "alternatives", ())
    )  # fmt: skip
    return PlanPoses(
        np.asarray(wrist.position, float),
        np.asarray(wrist.rotation, float),
        q0,
        q0 + np.asarray(plan.dq_grasp, float),
        family=getattr(plan, "family", ""),
        capacity=float(getattr(plan, "capacity", float("nan"))),
        alternatives=alternatives,
    )
