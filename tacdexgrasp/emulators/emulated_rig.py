"""The emulated real rig: the MuJoCo rig stepping in real time in a background thread, behind
the three emulators, so that a `HardwareRig` runs its real code paths against it.

- the hand: a `DynamixelBusEmulator` on a pseudo-terminal whose servos are the simulated
  hand (`SimHandServos`: goals become `hand.command`, the state is `hand.joint_state`);
- the sensors: a `Tac3DEmitter` that sends each new simulated tactile frame (20 x 20 pads)
  as Tac3D frames to 127.0.0.1, one port per finger;
- the arm: an `RTDEStandIn` whose servo targets the simulated wrist mount tracks at every
  physics step (`MountTracking`), and whose actual TCP pose and speed are the palm's.

`rig_config()` is the RigConfig that points a HardwareRig at them; `sim` is the simulator
(its ground truth stays on this side: the HardwareRig has none). Faults are injected through
`bus`, `emitter` and `arm`.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import replace

import numpy as np

from tacdexgrasp.backends.rig_config import (
    ArmConfig,
    HandConfig,
    Mount,
    RigConfig,
    SensorConfig,
    SensorsConfig,
)
from tacdexgrasp.backends.rotations import matrix_to_rotvec, rotvec_to_matrix
from tacdexgrasp.core.trajectories import Pose, Trajectory
from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.emulators.dynamixel_emulator import DynamixelBusEmulator
from tacdexgrasp.emulators.tac3d_emitter import Tac3DEmitter, free_udp_ports
from tacdexgrasp.emulators.ur_standin import RTDEStandIn, pose_vector
from tacdexgrasp.runtime.rigs import build_rig
from tacdexgrasp.sim.tactile import TactileConfig

STEPS_PER_CHUNK = 4
"""Physics steps between two exchanges with the emulators (goals in, state out)."""

TRUTH_PERIOD = 0.01
"""How often the truth snapshots that cost more are taken [s of simulation]."""

MAX_LAG = 0.2
"""When the simulation falls this far behind the wall clock [s], it gives the time up."""


class SimHandServos:
    """The simulated hand as the emulated servos' model (dynamixel_emulator.ServoModel).

    Only the simulation thread touches MuJoCo: goals wait in a mailbox it applies before its
    next steps, and the state is the snapshot it took after its last ones, so the bus
    emulator never waits for the simulation. Joints without torque hold where they are; the
    current limit is the simulator's own."""

    def __init__(self, torque_per_amp: float = 0.5):
        self.torque_per_amp = torque_per_amp
        self.pending: tuple[np.ndarray, np.ndarray] | None = None
        self.snapshot: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def set_goals(self, q, torque, current_limit) -> None:
        self.pending = (np.array(q, float), np.array(torque, bool))

    def state(self):
        q, dq, effort = self.snapshot
        return q.copy(), dq.copy(), effort / self.torque_per_amp

    def apply(self, hand) -> None:
        """On the simulation thread: send the waiting goals to the simulated hand."""
        pending, self.pending = self.pending, None
        if pending is not None:
            q, torque = pending
            hand.command(np.where(torque, q, hand.joint_state().q))

    def take_snapshot(self, hand) -> None:
        """On the simulation thread: the state the servos report until the next one."""
        js = hand.joint_state()
        self.snapshot = (js.q, js.dq, js.effort)


class MountTracking(Trajectory):
    """The simulated wrist mount tracking the arm's latest servo target with a first-order lag
    of `tau` [s] at every physics step, as the UR's own servo smoothing does (the targets come
    at the servo rate; jumping the mount to each would shake the hand)."""

    duration = math.inf

    def __init__(self, start: Pose, tau: float = 0.02):
        self.tau = tau
        self.target = start
        self._pose = start
        self._t: float | None = None

    def pose(self, t: float) -> Pose:
        if self._t is None or t <= self._t:
            self._t = t if self._t is None else self._t
            return self._pose
        k = 1.0 - math.exp(-(t - self._t) / self.tau)
        self._t = t
        here, goal = self._pose, self.target
        rotation = here.rotation
        if np.abs(goal.rotation - rotation).max() > 1e-12:
            rotation = rotation @ rotvec_to_matrix(k * matrix_to_rotvec(rotation.T @ goal.rotation))
        self._pose = Pose(here.position + (goal.position - here.position) * k, rotation)
        return self._pose


class SimArm:
    """The simulated wrist as the UR stand-in's arm (ur_standin.ArmModel): the target goes to
    the mount's tracking, the actual pose and speed are the palm's, as the simulation thread
    last saw them."""

    def __init__(self, tracking: MountTracking):
        self.tracking = tracking
        self.snapshot = (np.zeros(6), np.zeros(6))

    def set_target(self, pose) -> None:
        self.tracking.target = Pose(np.array(pose[:3], float), rotvec_to_matrix(pose[3:6]))

    def actual(self):
        pose, speed = self.snapshot
        return pose.copy(), speed.copy()

    def take_snapshot(self, wrist) -> None:
        """On the simulation thread."""
        s = wrist.state()
        pose = np.array(pose_vector(s.position, s.rotation))
        self.snapshot = (pose, np.concatenate([s.velocity, s.angular_velocity]))


class EmulatedRig:
    """The MuJoCo rig behind the emulators (see the module doc).

    obj: the object on the table; kind: the simulated rig ("ideal" or "realistic"); grid: the
    pads' taxels; mounts: per-finger pad-from-sensor mounts the emitter undoes (and the
    config gives the receiver); offsets: the hand's motor offsets [rad]; fast_sync_read:
    whether the emulated firmware answers fast sync read.
    """

    def __init__(
        self,
        obj="white_box",
        kind: str = "ideal",
        grid: tuple[int, int] = (20, 20),
        mounts: dict[str, Mount] | None = None,
        offsets=None,
        fast_sync_read: bool = True,
        seed: int = 0,
    ):
        tactile = TactileConfig(rows=grid[0], cols=grid[1], noise_std=0.0)
        self.sim = build_rig(kind, obj, seed, tactile=tactile)
        self.grid = grid
        self.mounts = {f: (mounts or {}).get(f, Mount()) for f in FINGERS}
        self.offsets = np.zeros(16) if offsets is None else np.asarray(offsets, float)
        self.servos = SimHandServos()
        self.servos.take_snapshot(self.sim.hand)
        self.bus = DynamixelBusEmulator(
            self.servos, offsets=self.offsets, fast_sync_read=fast_sync_read
        )
        self.ports = dict(zip(FINGERS, free_udp_ports(len(FINGERS)), strict=True))
        self.emitter = Tac3DEmitter(self.ports, mounts=self.mounts)
        start = self.sim.wrist.state()
        self.tracking = MountTracking(Pose(start.position, start.rotation))
        self.sim.wrist.follow(self.tracking)
        self.sim_arm = SimArm(self.tracking)
        self.sim_arm.take_snapshot(self.sim.wrist)
        self.arm = RTDEStandIn(arm=self.sim_arm)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.lag_given_up = 0.0
        self.frames_sent = 0
        self._truth_time = -1.0
        self.object_position = None
        self.touches_table = None
        self.finger_forces = None
        """Snapshots of the simulator's truth (object position [m], table contact, summed
        contact forces per hand part [N]), taken on the simulation thread."""
        self._record_truth()

    def clock(self) -> float:
        """The simulation's time [s]: the emulated rig's clock (pass it to build_hardware_rig)."""
        return float(self.sim.data.time)

    # -- the config a HardwareRig uses -----------------------------------------------------------
    def rig_config(self, **hand) -> RigConfig:
        """A RigConfig for this rig: hand on the pty (`hand` overrides HandConfig fields),
        sensors on the emitter's ports with its mounts, the arm as type "ur" (pass `arm` =
        (self.arm, self.arm) to build_hardware_rig)."""
        sensors = tuple(
            SensorConfig(f, self.ports[f], self.emitter.sns[f], self.mounts[f]) for f in FINGERS
        )
        hand_config = replace(HandConfig(port=self.bus.port, offsets=tuple(self.offsets)), **hand)
        return RigConfig(
            hand=hand_config,
            sensors=SensorsConfig(sensors, bind="127.0.0.1", grid=self.grid),
            arm=ArmConfig(
                type="ur", host="emulated", max_speed=0.5, max_rate=2.0, servo_rate_hz=50.0
            ),
            object=self.sim.object_spec.name if self.sim.object_spec is not None else None,
        )

    # -- what the simulator knows, read on its thread -------------------------------------------
    def _record_truth(self) -> None:
        truth = self.sim.truth
        if truth is None:
            return
        self.object_position = truth.object_pose()[0].copy()
        if self.sim.time - self._truth_time >= TRUTH_PERIOD:
            self._truth_time = self.sim.time
            self.touches_table = truth.touches_table()
            self.finger_forces = truth.finger_forces()

    # -- real time ---------------------------------------------------------------------------
    def start(self) -> EmulatedRig:
        self.bus.start()
        self._thread = threading.Thread(target=self._run, name="emulated-rig", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.bus.stop()
        self.emitter.close()

    def __enter__(self) -> EmulatedRig:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _run(self) -> None:
        sim = self.sim
        dt = sim.timestep
        wall0 = time.monotonic() - sim.time
        last = sim.sensors.latest()
        seq = last.sequence if last is not None else -1
        while not self._stop.is_set():
            behind = (time.monotonic() - wall0) - sim.time
            if behind < dt:
                time.sleep(min(dt - behind, 0.002))
                continue
            if behind > MAX_LAG:
                self.lag_given_up += behind - dt
                wall0 += behind - dt
            self.servos.apply(sim.hand)
            sim.step(min(int(behind / dt), STEPS_PER_CHUNK) or 1)
            self.servos.take_snapshot(sim.hand)
            self.sim_arm.take_snapshot(sim.wrist)
            self._record_truth()
            frame = sim.sensors.latest()
            if frame is not None and frame.sequence != seq:
                seq = frame.sequence
                self.emitter.send(frame, float(frame.stamp))
                self.frames_sent += 1
            time.sleep(0)  # let the other threads have the interpreter
