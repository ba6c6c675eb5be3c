"""The operator's side of an episode: which actions are legal now, release and the E-stop,
the disturbances the console applies, the wrist motions, and what the console reads of the
rig. The console moves the wrist only through these (each is legal where `can("wrist")` is),
and reads the rig only through the accessors here.

`OperatorActions` is a part of `Episode` (`episode.runner`), written apart: it uses the
Episode's rig, stage, plan and E-stop latch.
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.core.hardware import RigFault
from tacdexgrasp.core.trajectories import Pose, Shake, Trajectory, letters
from tacdexgrasp.episode.stages import LEGAL, Stage, StageError
from tacdexgrasp.hand.workspace import check_wrist_position


class OperatorActions:
    """The operator actions and accessors of `Episode` (module doc)."""

    # -- legality ----------------------------------------------------------------------------
    def _require(self, action: str, label: str | None = None) -> None:
        """Raise StageError unless `action` (a LEGAL key) is legal now; `label` names it."""
        label = label or action
        if self._estop:
            raise StageError(f"{label}: the E-stop is latched; re-arm first")
        if self.stage not in LEGAL[action]:
            allowed = ", ".join(s.value for s in Stage if s in LEGAL[action])
            raise StageError(
                f"{label} is not allowed in stage {self.stage.value!r} (only in {allowed})"
            )

    def can(self, action: str) -> bool:
        """Whether `action` (a LEGAL key: "predict", "grasp", "transport", "release", "wrist"
        or "calibrate") is legal now."""
        if action == "calibrate" and not self.rig.can_calibrate:
            return False
        return not self._estop and self.stage in LEGAL.get(action, frozenset())

    # -- release and the E-stop ---------------------------------------------------------------
    def release(self) -> None:
        """Open the hand to the pregrasp and hold the wrist where it is."""
        self._require("release")
        self._open_and_hold()
        self._set_stage(Stage.RELEASE)

    def estop(self) -> None:
        """Latching emergency stop: open the hand, hold the wrist, refuse actions until rearm;
        a rig with its own E-stop (`rig.estop()`, the real rig's hand policy and arm stop)
        applies it too."""
        self._estop = True
        try:
            self._open_and_hold()
        finally:
            self.rig.estop()
            self._set_stage(Stage.ESTOP)

    def rearm(self) -> None:
        """Clear the E-stop (and the rig's, `rig.rearm()`); the episode continues from idle.
        StageError when the rig refuses (after a rig fault)."""
        if not self._estop:
            return
        if self.rig_fault is not None:
            raise StageError(f"re-arm: the rig faulted ({self.rig_fault}); restart the rig")
        try:
            self.rig.rearm()
        except RigFault as exc:
            raise StageError(f"re-arm: {exc}") from None
        self._estop = False
        self._set_stage(Stage.IDLE)

    @property
    def estopped(self) -> bool:
        return self._estop

    def rig_status(self) -> str:
        """The rig's own status line (a real rig's measured rates and fault,
        `rig.status_line()`), "" for a rig without one."""
        return self.rig.status_line()

    @property
    def transport_started(self) -> float | None:
        """The rig time [s] at which the transport stage began (None before)."""
        return self._transport_t0 if self._trajectory is not None else None

    # -- disturbances (simulated rigs only: `episode.disturbances`) --------------------------
    def add_mass(self, dm: float) -> None:
        """Add `dm` [kg] to the object at once (simulated rigs only)."""
        self.disturbances.add_mass(dm)

    def pour(self, dm: float, duration: float) -> None:
        """Add `dm` [kg] gradually over `duration` [s], as rice poured into the cup."""
        self.disturbances.pour(dm, duration)

    def push(self, force, duration: float) -> None:
        """Push the object with `force` (3,) [N] for `duration` [s] (simulated rigs only)."""
        self.disturbances.push(force, duration)

    # -- operator wrist motions ---------------------------------------------------------------
    # The console moves the wrist only through these (each is legal where can("wrist") is), and
    # reads the rig only through the accessors below them.
    def allowed(self) -> dict[str, bool]:
        """Every operator action (LEGAL's keys, "wrist" included) -> whether it is legal now."""
        return {action: self.can(action) for action in LEGAL}

    def shake(
        self,
        amplitude: float,
        frequency: float,
        duration: float,
        axis=(0.0, 0.0, 1.0),
    ) -> None:
        """Shake the wrist about its commanded pose: +-`amplitude` [m] along `axis` (3,) (world,
        any length) at `frequency` [Hz] for `duration` [s]; limits 0.1 m, 10 Hz, 30 s."""
        self._require("wrist", "shake")
        if not (0 < amplitude <= 0.1 and 0 < frequency <= 10 and 0 < duration <= 30):
            raise ValueError(
                "shake: amplitude (0, 0.1] m, frequency (0, 10] Hz, duration (0, 30] s"
            )
        axis = np.asarray(axis, float)
        if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-9:
            raise ValueError(f"shake: the axis must be 3 finite numbers, not all 0, got {axis!r}")
        wrist = self.rig.wrist
        wrist.follow(Shake(wrist.commanded_pose(), amplitude, frequency, duration, axis))
        text = f"shake +-{amplitude * 100:.1f} cm at {frequency:g} Hz for {duration:g} s"
        self.note_event(f"operator: {text}")

    def trace_letters(self, text: str, size: float = 0.08) -> None:
        """Trace capital letters `text` in the vertical x-z plane from the commanded wrist pose,
        each `size` [m] high (0.01 to 0.2 m)."""
        self._require("wrist", "trace letters")
        if not 0.01 <= size <= 0.2:
            raise ValueError(f"letter size must be 0.01..0.2 m, got {size}")
        wrist = self.rig.wrist
        wrist.follow(letters(wrist.commanded_pose(), text, size=size))
        self.note_event(f"operator: trace letters {text!r}")

    def move_wrist(self, position, rotation) -> None:
        """Move the wrist to `position` (3,) [m] and `rotation` (3, 3) world-from-hand, within
        the arm's own speed limits (teleoperation)."""
        self._require("wrist", "moving the wrist")
        p, R = np.asarray(position, float), np.asarray(rotation, float)
        finite = np.isfinite(p).all() and np.isfinite(R).all()
        if p.shape != (3,) or R.shape != (3, 3) or not finite:
            raise ValueError("move wrist: needs a finite position (3,) [m] and rotation (3, 3)")
        check_wrist_position(p, "move wrist: position")
        self.rig.wrist.command_pose(p, R)

    def calibrate_sensors(self) -> list[str]:
        """Re-zero a real rig's tactile sensors (the Tac3D's calibrate command); the fingers
        reached. Only with no finger touching anything (LEGAL["calibrate"]): a sensor
        re-zeroed under load would read the grip as no force. ValueError in simulation or
        before any frame; StageError in another stage."""
        if not self.rig.can_calibrate:
            raise ValueError(
                "the simulated pads have no zero drift; a real rig's Tac3D sensors re-zero "
                "on this command"
            )
        self._require("calibrate", "calibrate sensors")
        reached = self.rig.calibrate()
        if not reached:
            raise ValueError("no sensor has sent a frame yet, so none can be reached")
        self.note_event(f"operator: calibrate sensors ({', '.join(reached)})")
        return reached

    @property
    def wrist_trajectory(self) -> Trajectory | None:
        """The trajectory the wrist follows now (a Hold when idle)."""
        return self.rig.wrist.trajectory

    def commanded_wrist_pose(self) -> Pose:
        """Where the wrist is being told to be now: position [m] and rotation (3, 3)."""
        return self.rig.wrist.commanded_pose()

    @property
    def time(self) -> float:
        """The rig's clock [s]."""
        return self.rig.time

    def object_surface(self, in_object_frame: bool = False) -> tuple[np.ndarray, np.ndarray] | None:
        """The object's true surface now, from the simulator (None without ground truth):
        vertices (k, 3) [m] in the world, or in the object frame if `in_object_frame`, and
        triangle faces (l, 3) as vertex indices."""
        if self.truth is None:
            return None
        vertices, faces = self.truth.surface_mesh()
        if in_object_frame:
            p, R = self.truth.object_pose()
            vertices = (vertices - p) @ R
        return vertices, faces
