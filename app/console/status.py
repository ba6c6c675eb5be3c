"""The status line's facts, read from the session: which actions are legal now, what the
stage means, the ghost hand's poses, the recording; `loop_status` gathers them for a frame.
Read-only: nothing here changes the session or the episode."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from app.console.frame import LoopStatus, PlanPoses, RecordingStatus
from app.console.pacing import Rates
from app.console.session import ConsoleSession
from tacdexgrasp.episode import Episode, Stage


class HasEpisode(Protocol):
    """What the stage line and the ghost hand read: the session's episode."""

    episode: Episode


def legal_actions(session: ConsoleSession) -> dict[str, bool]:
    """Which stage buttons, wrist motions ("wrist"), reset and re-arm are allowed now: the
    Episode's answer (`Episode.allowed`), plus the console's own reset and re-arm."""
    ep = session.episode
    latched = session.estop_latched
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


def stage_text(session: HasEpisode) -> str:
    """A line on the stage the episode is in now (so it is never stale)."""
    ep = session.episode
    if ep.stage == Stage.TRANSPORT:
        return f"transport: {ep.scenario.description}"
    if ep.stage == Stage.FAILED:
        return f"failed: {ep.failure}" if ep.failure else "failed"
    return STAGE_TEXT.get(ep.stage, ep.stage.value)


def plan_poses(session: HasEpisode) -> PlanPoses | None:
    """The predicted grasp to draw as a ghost hand, while it is still ahead (predicted and
    approach); None otherwise."""
    ep = session.episode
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


def recording_status(recorder) -> RecordingStatus | None:
    """The recorder's state for the Record tab (None: the console cannot record)."""
    if recorder is None:
        return None
    return RecordingStatus(
        active=recorder.active,
        name=recorder.name,
        size_bytes=recorder.size_bytes,
        dropped=recorder.dropped,
        error=recorder.error,
        viewer_url=recorder.viewer_url or "",
        folder=str(recorder.folder),
    )


def loop_status(
    session: ConsoleSession, rates: Rates, message: tuple[str, bool], busy: str | None
) -> LoopStatus:
    """The status of now. message: the operator message still shown (text, is_error); busy:
    the name of the exclusive job that holds the episode (every action waits for it)."""
    ep, pace = session.episode, session.pace
    legal = legal_actions(session)
    if busy is not None:
        legal = dict.fromkeys(legal, False)
    text, is_error = message
    if busy is not None and not text:
        text, is_error = f"{busy}...", False
    if pace.held_for_viewer:
        text, is_error = "waiting for a viewer: the simulation starts when one connects", False
    return LoopStatus(
        rtf=rates.rtf,
        control_hz=rates.control_hz,
        rig_status=ep.rig_status(),
        render_hz=rates.render_hz,
        speed=pace.speed,
        paused=pace.paused,
        estopped=session.estop_latched,
        legal=legal,
        object_name=_object_label(ep.config.object, ep.object_spec),
        method=ep.config.method,
        scenario=ep.config.scenario,
        seed=ep.config.seed,
        params=session.params,
        params_version=session.params_version,
        params_origin=session.params_origin,
        message=text,
        message_is_error=is_error,
        overlays=dict(session.overlays),
        stage_text=stage_text(session),
        recording=recording_status(session.recorder),
        plan=plan_poses(session),
        presets=tuple(session.preset_names),
        presets_folder=str(session.presets.folder),
    )


def _object_label(obj, spec) -> str:
    """The name the operator chose (a built-in name or file path), else the spec's name."""
    return obj if isinstance(obj, str) else getattr(spec, "name", str(obj))
