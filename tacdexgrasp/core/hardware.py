"""The hardware interfaces the Episode drives, and the simulator-only ground truth.

`Rig` bundles a hand, four fingertip sensors, a wrist and a depth camera behind one clock.
The MuJoCo rig implements it (`tacdexgrasp.sim.rig.SimRig`); a real LEAP hand (Dynamixel
bus), Tac3D sensors (UDP) and an arm can implement the same methods. What only a simulator
knows (true contact forces, the object's pose, disturbances) is `GroundTruth`, reached as
`rig.truth`, which is None on real hardware: metrics, recorder and console use it when present.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from tacdexgrasp.core.trajectories import Pose, Trajectory
from tacdexgrasp.core.types import JointState, TactileFrame, WristState


class RigFault(RuntimeError):
    """A part of a real rig stopped working (a silent bus, a sensor gone quiet, the arm); the
    message says which and why. The rig has applied its E-stop before raising it; the Episode
    ends the episode with the message as its failure (`Episode.rig_fault`)."""


class Hand(Protocol):
    """A 16-joint hand under position control, joints in `leap_hand.JOINT_NAMES` order."""

    lower: np.ndarray  # [rad]
    upper: np.ndarray  # [rad]
    torque_limit: float
    """Each joint's torque at the servos' configured current limit [N*m]: the one value the
    controller's force caps are set from (`Episode`), simulated or real."""

    def joint_state(self) -> JointState: ...

    def command(self, q_target: np.ndarray) -> bool:
        """Send joint targets [rad]; clipped to the limits. Non-finite targets are refused
        (the last safe target is held) and False is returned."""
        ...

    @property
    def target(self) -> np.ndarray:
        """The target being held [rad]."""
        ...


class TactileSensors(Protocol):
    """Four fingertip sensors delivering frames."""

    def latest(self) -> TactileFrame | None:
        """The newest delivered frame (None before the first)."""
        ...


class Wrist(Protocol):
    """The arm that carries the hand. It follows trajectories without blocking."""

    def state(self) -> WristState: ...

    def follow(self, trajectory: Trajectory) -> None:
        """Start following `trajectory` (in rig time, from now)."""
        ...

    def command_pose(self, position: np.ndarray, rotation: np.ndarray) -> None:
        """Move to a pose (the arm's own interpolation and speed limits apply)."""
        ...

    def commanded_pose(self) -> Pose:
        """Where the arm is being told to be now."""
        ...

    @property
    def trajectory(self) -> Trajectory:
        """The trajectory being followed (a Hold when idle)."""
        ...

    @property
    def busy(self) -> bool:
        """True while a trajectory is being followed."""
        ...


class DepthCamera(Protocol):
    """The fixed scene camera of the prediction stage."""

    def capture_object_cloud(self) -> np.ndarray:
        """(k, 3) [m] world points segmented as the object (single view)."""
        ...


class GroundTruth(Protocol):
    """What only a simulator knows, and the disturbances it can apply to the object."""

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Object position [m] and rotation (3, 3) world-from-object."""
        ...

    def object_mass(self) -> float:
        """True current object mass [kg]."""
        ...

    def object_friction(self) -> float:
        """True sliding friction coefficient of the object."""
        ...

    def object_com(self) -> np.ndarray | None:
        """True centre of mass (3,) [m] in the world; None where it has none (a flex)."""
        ...

    def finger_forces(self) -> dict[str, float]:
        """Summed |contact force| [N] between the object and each part of the hand:
        "thumb", "index", "middle", "ring" (all links of that finger) and "palm"."""
        ...

    def touches_table(self) -> bool:
        """Whether the object touches the table."""
        ...

    def surface_mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """The object's current surface: world vertices (k, 3) [m] and triangle faces (l, 3)
        (vertex indices); a deformable object's follows its deformation."""
        ...

    def add_mass(self, dm: float) -> None:
        """Add `dm` [kg] to the object at once."""
        ...

    def push(self, force: np.ndarray, duration: float) -> None:
        """Apply an external force (3,) [N] to the object for `duration` [s]."""
        ...


class Rig(Protocol):
    """Hand, sensors, wrist and camera on one clock; `truth` only in simulation."""

    hand: Hand
    sensors: TactileSensors
    wrist: Wrist
    camera: DepthCamera
    truth: GroundTruth | None
    object_spec: object | None
    """The object's description (`tacdexgrasp.objects.ObjectSpec`) when known, for the metrics."""
    tactile_rate_hz: float
    taxel_grid: tuple[int, int]
    """Taxel rows and columns of each pad."""

    @property
    def time(self) -> float:
        """The rig's clock [s]."""
        ...

    def wait_for_frame(self) -> TactileFrame | None:
        """Let time pass until the next tactile frame is delivered; return it."""
        ...

    def wait(self, duration: float) -> None:
        """Let `duration` [s] pass."""
        ...

    # -- optional capabilities: a rig without one inherits RigCapabilities' answer ---------
    kind: str
    """"ideal" or "realistic" for a simulated rig, "hardware" for a real one."""
    variation: object | None
    """The rig's per-episode draw (`sim.variation.RigVariation`, with `to_dict()`), None when
    nothing was drawn."""
    can_calibrate: bool
    """Whether `calibrate` re-zeroes real sensors (a simulated pad has no zero drift)."""

    @property
    def estopped(self) -> bool:
        """Whether the rig's own E-stop is latched (a shared real rig may be left so)."""
        ...

    def estop(self) -> None:
        """Apply the rig's own E-stop (a real hand's policy, the arm stopped)."""
        ...

    def rearm(self) -> None:
        """Leave the rig's E-stop; RigFault when the rig refuses (after a fault)."""
        ...

    def calibrate(self, fingers=None) -> list[str]:
        """Re-zero the tactile sensors; the fingers reached (only when `can_calibrate`)."""
        ...

    def status_line(self) -> str:
        """The rig's own one-line status (a real rig's measured rates and fault), or ""."""
        ...


class RigCapabilities:
    """What a rig that lacks an optional capability of `Rig` answers: a rig class inherits
    this and overrides what it has, so that the Episode asks every rig the same way."""

    kind = "hardware"
    variation = None
    can_calibrate = False

    @property
    def estopped(self) -> bool:
        return False

    def estop(self) -> None:
        """No rig-side E-stop: the Episode's own (hand open, wrist held) is all there is."""

    def rearm(self) -> None:
        """Nothing to re-arm."""

    def calibrate(self, fingers=None) -> list[str]:
        raise ValueError(f"a {self.kind} rig has no tactile sensors to re-zero")

    def status_line(self) -> str:
        return ""
