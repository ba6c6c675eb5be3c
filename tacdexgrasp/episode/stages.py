"""The stages of an episode, which operator action each allows, and the stage time limits."""

from __future__ import annotations

from enum import StrEnum


class Stage(StrEnum):
    """Stages of an episode (Algorithm 1 plus the operator's release and E-stop)."""

    IDLE = "idle"
    PREDICTED = "predicted"
    APPROACH = "approach"
    CLOSING = "closing"
    GRASPED = "grasped"
    TRANSPORT = "transport"
    REGRASP = "regrasp"
    DONE = "done"
    RELEASE = "release"
    SETDOWN = "setdown"
    ESTOP = "estop"
    FAILED = "failed"


LEGAL: dict[str, frozenset[Stage]] = {
    "predict": frozenset({Stage.IDLE, Stage.PREDICTED, Stage.FAILED}),
    "grasp": frozenset({Stage.PREDICTED}),
    "transport": frozenset({Stage.GRASPED}),
    "release": frozenset({Stage.GRASPED, Stage.TRANSPORT, Stage.DONE}),
    "wrist": frozenset(Stage)
    - {Stage.APPROACH, Stage.CLOSING, Stage.SETDOWN, Stage.ESTOP, Stage.REGRASP},
    "calibrate": frozenset({Stage.IDLE, Stage.PREDICTED, Stage.RELEASE, Stage.FAILED}),
}
"""From which stages each operator action is allowed (never while the E-stop is latched).
"wrist" covers the operator's wrist motions (`shake`, `trace_letters`, `move_wrist`): not
while the hand approaches the pregrasp or closes, when the wrist must follow the grasp, nor
while it sets the object down after losing its sensing or to grasp it again (`regrasp`).
"calibrate" (re-zero a real rig's tactile sensors) only while no finger touches anything, and
only on a rig that can."""

HOLDING = frozenset({Stage.GRASPED, Stage.TRANSPORT, Stage.DONE})
"""Stages in which the hand holds the object."""

ENGAGED = HOLDING | {Stage.CLOSING, Stage.SETDOWN}
"""Stages in which the fingers close on or press the object (sensor_health's dead-pad test)."""

GRASP_STAGE_TIMEOUT = 30.0
"""[s] longest approach plus closing before the grasp counts as failed: the approach (at most
6 s) and the largest closing that the parameters allow (n1 <= 200 steps of at most 3 tactile
frames at 30 Hz: 20 s), with margin. It does not grow with n1, so no value can hang `run`."""

OPEN_WAIT = 0.5
"""After setting the object down, how long the open hand waits before the episode ends [s]."""


class StageError(RuntimeError):
    """An operator action that the current stage does not allow."""
