"""What each command does to the session. Runs only on the loop thread, between ticks.

A handler returns a short message for the operator, or raises: `Refused` (and the library's
StageError / ValueError) for actions that are not allowed now or have bad arguments. The loop
shows either to the operator; nothing is swallowed. Handlers act on the `ConsoleSession` and
through `Episode` methods only (the Episode decides what each stage allows, wrist motions
included); they never call the loop. Handlers whose work is slow (preset files, building an
episode, planning) return a `JobRequest` instead of a message: the loop runs its work off its
thread and its `done` callback back on it. So a command flows one way: loop -> actions ->
session.
"""

from __future__ import annotations

import stat
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from app.console import commands as c
from app.console.commands import Refused
from app.console.geometry import matrix_from_wxyz
from app.console.jobs import JobRequest
from app.console.presets import preset_name
from app.console.session import ConsoleSession
from tacdexgrasp.episode import Episode, EpisodeConfig, Stage, StageError
from tacdexgrasp.hand import workspace
from tacdexgrasp.hand.workspace import clip_wrist_position

Outcome = str | JobRequest
"""What a handler returns: a message for the operator ("" for none), or slow work to run."""


def _require_armed(session: ConsoleSession, what: str) -> None:
    if session.estop_latched:
        raise Refused(f"{what}: the E-stop is latched; re-arm first")


PREDICT_TIMEOUT = 60.0
"""[s] after which a grasp prediction still running is reported (it keeps the episode)."""


# -- stage actions ----------------------------------------------------------------------------
def _predict(session: ConsoleSession, cmd: c.Predict) -> Outcome:
    """Plan on a job thread that holds the episode (the loop does not tick meanwhile)."""
    ep = session.episode
    _require_armed(session, "predict")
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

    return JobRequest("predict", ep.predict, done, True, PREDICT_TIMEOUT)


def _grasp(session: ConsoleSession, cmd: c.Grasp) -> str:
    session.episode.note_event("operator: grasp")
    session.episode.grasp()
    session.teleop_goal = None
    return ""  # the stage line says what happens (approach, then closing)


def _transport(session: ConsoleSession, cmd: c.Transport) -> str:
    session.episode.note_event("operator: transport")
    session.episode.transport()
    session.teleop_goal = None
    return ""  # the stage line shows the scenario while it runs


def _release(session: ConsoleSession, cmd: c.Release) -> str:
    session.episode.note_event("operator: release")
    session.episode.release()
    session.teleop_goal = None
    return "released"


def _build(session: ConsoleSession, config: EpisodeConfig, what: str, text: str) -> Outcome:
    """Build a new episode on a job thread; install it unless the E-stop latched meanwhile."""
    _require_armed(session, what)

    def done(episode: Episode) -> str:
        if session.estop_latched:
            raise Refused(f"{what}: the E-stop latched while the episode was built; discarded")
        session.install(episode)
        return text

    def work() -> Episode:
        check_object_file(config.object)
        return session.build_episode(config)

    return JobRequest(what, work, done)


MAX_OBJECT_FILE_BYTES = 1 << 20
"""Largest object file (TOML or JSON) the console reads [bytes]."""


def check_object_file(obj) -> None:
    """An object named by a path must be a regular file of at most MAX_OBJECT_FILE_BYTES
    (no FIFO, device or endless file); built-in names and specs pass. Runs on a job thread."""
    from pathlib import Path

    from tacdexgrasp.runtime.rigs import object_names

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


def _reset(session: ConsoleSession, cmd: c.Reset) -> Outcome:
    return _build(session, session.episode.config, "reset", "episode reset")


def _estop(session: ConsoleSession, cmd: c.EStop) -> str:
    session.episode.note_event("operator: E-stop")
    session.episode.estop()
    session.teleop_goal = None
    return "E-STOP latched: hand opened, wrist held. Re-arm to continue."


def _rearm(session: ConsoleSession, cmd: c.Rearm) -> str:
    if not session.episode.estopped:
        raise Refused("re-arm: the E-stop is not latched")
    session.episode.rearm()
    session.episode.note_event("operator: re-arm")
    return "re-armed: the episode continues from idle"


def _calibrate(session: ConsoleSession, cmd: c.CalibrateSensors) -> str:
    try:
        reached = session.episode.calibrate_sensors()
    except (ValueError, StageError) as exc:
        raise Refused(f"calibrate: {exc}") from None
    return f"calibration sent to the {', '.join(reached)} sensors"


def _rebuild(session: ConsoleSession, cmd: c.Rebuild) -> Outcome:
    _require_armed(session, "rebuild")
    config = replace(
        session.episode.config,
        object=cmd.object,
        method=cmd.method,
        scenario=cmd.scenario,
        seed=int(cmd.seed),
        vary_object=int(cmd.seed) > 0,
        external_grasp=None,
    )
    text = f"new episode: {cmd.object} with {cmd.method}, scenario {cmd.scenario}"
    return _build(session, config, "rebuild", text)


# -- tuning -----------------------------------------------------------------------------------
def _set_params(session: ConsoleSession, cmd: c.SetParams, client_id: int | None) -> str:
    params = session.params.with_changes(**dict(cmd.changes))
    session.set_params(params, origin=client_id)
    text = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in cmd.changes)
    session.episode.note_event(f"operator: params {text}")
    return f"parameters: {text}"


def _load_preset(session: ConsoleSession, cmd: c.LoadPreset) -> Outcome:
    """Read the preset on a job thread (bounded, regular files in the presets folder only);
    apply it and show what was translated from an old layout."""
    store = session.presets
    preset_name(cmd.name)  # a bad name is refused at once

    def done(report) -> str:
        session.set_params(report.params, origin=None)
        session.episode.note_event(f"operator: loaded preset {cmd.name}")
        notes = "; ".join(report.notes)
        return f"loaded preset {cmd.name}" + (f" (translated: {notes})" if notes else "")

    return JobRequest("load preset", lambda: store.load(cmd.name), done)


def _save_preset(session: ConsoleSession, cmd: c.SavePreset) -> Outcome:
    store, params = session.presets, session.params  # the parameters of now, on this thread
    preset_name(cmd.name)
    show_names = session.listing_presets()

    def work():
        return store.save(cmd.name, params), store.names()

    def done(result) -> str:
        path, names = result
        show_names(names)
        session.episode.note_event(f"operator: saved preset {path.name}")
        return f"saved preset {path.name} in {store.folder}"

    return JobRequest("save preset", work, done)


def _list_presets(session: ConsoleSession, cmd: c.ListPresets) -> Outcome:
    show_names = session.listing_presets()

    def done(names) -> str:
        show_names(names)
        return ""

    return JobRequest("list presets", session.presets.names, done)


def _set_recording(session: ConsoleSession, cmd: c.SetRecording) -> str:
    return session.start_recording() if cmd.on else session.stop_recording()


# -- time -------------------------------------------------------------------------------------
def _set_paused(session: ConsoleSession, cmd: c.SetPaused) -> str:
    session.set_paused(cmd.paused)
    session.episode.note_event("operator: pause" if cmd.paused else "operator: resume")
    return "paused" if cmd.paused else "running"


def _step(session: ConsoleSession, cmd: c.Step) -> str:
    if not session.pace.paused:
        raise Refused("single step works while paused; pause first")
    if not 1 <= int(cmd.ticks) <= 1000:
        raise Refused(f"step: ticks must be 1..1000, got {cmd.ticks}")
    session.pace.pending_steps += int(cmd.ticks)
    session.episode.note_event(f"operator: step {int(cmd.ticks)}")
    return f"stepping {cmd.ticks} tick(s)"


def _set_speed(session: ConsoleSession, cmd: c.SetSpeed) -> str:
    if not np.isfinite(cmd.speed) or cmd.speed < 0 or cmd.speed > 100:
        raise Refused(f"speed must be in [0, 100] (0 = as fast as possible), got {cmd.speed}")
    session.set_speed(float(cmd.speed))
    session.episode.note_event(f"operator: speed {cmd.speed:g}")
    return "speed: as fast as possible" if cmd.speed == 0 else f"speed {cmd.speed:g}x"


# -- disturbances -----------------------------------------------------------------------------
def _add_mass(session: ConsoleSession, cmd: c.AddMass) -> str:
    if cmd.duration > 0:
        session.episode.pour(float(cmd.mass), float(cmd.duration))
        return f"pouring {cmd.mass * 1000:.0f} g over {cmd.duration:g} s"
    session.episode.add_mass(float(cmd.mass))
    return f"added {cmd.mass * 1000:.0f} g"


def _push(session: ConsoleSession, cmd: c.Push) -> str:
    session.episode.push(np.asarray(cmd.force, float), float(cmd.duration))
    return f"push {np.round(cmd.force, 3).tolist()} N for {cmd.duration:.2f} s"


def _shake(session: ConsoleSession, cmd: c.Shake) -> str:
    session.episode.shake(cmd.amplitude, cmd.frequency, cmd.duration, cmd.axis)
    session.teleop_goal = None
    return f"shake +-{cmd.amplitude * 100:.1f} cm at {cmd.frequency:g} Hz for {cmd.duration:g} s"


def _letters(session: ConsoleSession, cmd: c.TraceLetters) -> str:
    session.episode.trace_letters(cmd.text, cmd.size)
    session.teleop_goal = None
    return f"tracing {cmd.text!r}"


def _teleop(session: ConsoleSession, cmd: c.TeleopPose) -> str:
    """Move the wrist toward the gizmo's pose, clipped into the workspace box (the palm stays
    above the table); the operator is told when a drag first leaves the box."""
    R = matrix_from_wxyz(cmd.wxyz)
    position = np.asarray(cmd.position, float)
    if position.shape != (3,) or not np.all(np.isfinite(position)):
        raise Refused(f"teleop: the position must be 3 finite numbers [m], got {cmd.position}")
    position, clipped = clip_wrist_position(position)
    previous = session.teleop_goal
    was_clipped = previous is not None and _on_workspace_edge(previous[0])
    session.episode.move_wrist(position, R)
    session.teleop_goal = (position, R)
    if clipped and not was_clipped:
        return f"teleop: the wrist stops at the workspace's edge ({workspace.describe()})"
    return ""


def _on_workspace_edge(position: np.ndarray) -> bool:
    lo, hi = np.asarray(workspace.WORKSPACE_MIN), np.asarray(workspace.WORKSPACE_MAX)
    return bool(np.any(np.isclose(position, lo) | np.isclose(position, hi)))


# -- view -------------------------------------------------------------------------------------
def _overlay(session: ConsoleSession, cmd: c.SetOverlay) -> str:
    if cmd.name not in session.overlays:
        raise Refused(f"unknown overlay {cmd.name!r}; valid: {', '.join(session.overlays)}")
    session.overlays[cmd.name] = bool(cmd.visible)
    return ""


HANDLERS: dict[type, Callable[..., Outcome]] = {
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
"""Command type -> handler(session, command); SetParams also takes the client id."""


def apply(session: ConsoleSession, cmd: c.Command, client_id: int | None = None) -> Outcome:
    """Apply one command to the session: a message for the operator, or a `JobRequest` for
    the loop to run (its `done` callback gives the message)."""
    if isinstance(cmd, c.SetParams):  # the parameters' origin: whose sliders not to move
        return _set_params(session, cmd, client_id)
    handler = HANDLERS.get(type(cmd))
    if handler is None:
        raise Refused(f"unknown command {type(cmd).__name__}")
    return handler(session, cmd)
