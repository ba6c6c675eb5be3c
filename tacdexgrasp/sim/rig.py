"""The simulated rig: MuJoCo physics behind the hardware interfaces.

One `SimRig` owns the model and data and implements `tacdexgrasp.core.hardware.Rig`: its `hand`,
`sensors`, `wrist` and `camera` are the hardware interfaces, `truth` the simulator-only
ground truth; disturbances (mass, pushes, friction) act on the object.
"""

from __future__ import annotations

import logging
from bisect import bisect_left

import mujoco
import numpy as np

from tacdexgrasp.core.hardware import RigCapabilities
from tacdexgrasp.core.trajectories import Hold, Pose, Trajectory, Waypoints
from tacdexgrasp.core.types import GRAVITY, JointState, TactileFrame, WristState
from tacdexgrasp.hand.leap_hand import JOINT_NAMES, N_JOINTS
from tacdexgrasp.objects import ObjectSpec, get_object
from tacdexgrasp.sim.bus import EVENT_TOLERANCE
from tacdexgrasp.sim.camera import SimCamera
from tacdexgrasp.sim.object_builder import add_object
from tacdexgrasp.sim.object_state import ObjectHandle
from tacdexgrasp.sim.scene import ACCEL_SENSOR, TABLE_TOP_Z, build_scene
from tacdexgrasp.sim.servo import ServoConfig
from tacdexgrasp.sim.tactile import TactileConfig, TactileStream
from tacdexgrasp.sim.truth import SimGroundTruth

log = logging.getLogger("tacdexgrasp.sim")

DEFAULT_WRIST_POSE = Pose(np.array([-0.30, 0.0, 0.30]), np.eye(3))
"""Where the hand starts: above the table and out of the camera's view, palm down [m]."""

_GRAVITY_VECTOR = np.array([0.0, 0.0, GRAVITY])
_GRAVITY_VECTOR.flags.writeable = False

_SENSORS_OFF = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)

PER_STEP = "per step"
"""`SimWrist.mount_plan` for a trajectory that must be asked at each step."""


class SimHand:
    """The LEAP hand's servos (implements hardware.Hand)."""

    def __init__(self, rig: SimRig):
        self._rig = rig
        m = rig.model
        self._qadr = np.array([m.joint(n).qposadr[0] for n in JOINT_NAMES])
        self._vadr = np.array([m.joint(n).dofadr[0] for n in JOINT_NAMES])
        self._act = np.array([m.actuator(f"{n}_servo").id for n in JOINT_NAMES])
        self.lower = np.array([m.joint(n).range[0] for n in JOINT_NAMES])
        self.upper = np.array([m.joint(n).range[1] for n in JOINT_NAMES])
        self._target = np.clip(np.zeros(N_JOINTS), self.lower, self.upper)
        self.refused = 0
        self._apply()

    @property
    def torque_limit(self) -> float:
        """Each joint's torque at the configured current limit [N*m] (nominal: the drawn
        torque constants stay unknown to a controller)."""
        return self._rig.servo.torque_cap

    @property
    def nominal_joint_stiffness(self) -> np.ndarray:
        """(16,) servo stiffness [N*m/rad] a nominal-model controller may assume."""
        return self._rig.servo.joint_stiffness()

    def joint_state(self) -> JointState:
        d = self._rig.data
        return JointState(
            float(d.time),
            d.qpos[self._qadr].copy(),
            d.qvel[self._vadr].copy(),
            d.actuator_force[self._act].copy(),
        )

    @property
    def target(self) -> np.ndarray:
        return self._target.copy()

    def command(self, q_target) -> bool:
        q = np.asarray(q_target, dtype=float)
        if q.shape != (N_JOINTS,):
            raise ValueError(f"joint targets must have shape ({N_JOINTS},), got {q.shape}")
        if not np.all(np.isfinite(q)):
            self.refused += 1
            log.warning("refused non-finite joint targets; holding the last safe target")
            return False
        self._target = np.clip(q, self.lower, self.upper)
        self._apply()
        return True

    def _apply(self) -> None:
        self._rig.data.ctrl[self._act] = self._target

    def set_configuration(self, q) -> None:
        """Teleport the joints to q and hold it (scene setup only, before contact)."""
        q = np.clip(np.asarray(q, float), self.lower, self.upper)
        self._rig.data.qpos[self._qadr] = q
        self._rig.data.qvel[self._vadr] = 0.0
        self.command(q)


class SimWrist:
    """The 6-DoF mount standing in for the arm (implements hardware.Wrist).

    It follows a trajectory without blocking: the rig moves the mount every physics step.
    """

    def __init__(self, rig: SimRig, start: Pose, max_speed: float = 0.3, max_rate: float = 1.5):
        self._rig = rig
        self.max_speed, self.max_rate = max_speed, max_rate  # [m/s], [rad/s]
        m = rig.model
        self._mocap = m.body("wrist_target").mocapid[0]
        self._palm = m.body("palm").id
        self._free_v = m.joint("wrist_free").dofadr[0]
        self._accel = m.sensor(ACCEL_SENSOR).adr[0]
        self._trajectory: Trajectory = Hold(start, 0.0)
        self._t0 = 0.0
        self._at_end = False
        self._quat = np.zeros(4)
        self._views = None  # (data, the views `state` reads), made on first use

    def follow(self, trajectory: Trajectory) -> None:
        """Start following `trajectory` now."""
        self._trajectory = trajectory
        self._t0 = self._rig.data.time
        self._at_end = False

    def command_pose(self, position, rotation) -> None:
        """Move to a pose at the mount's speed limits."""
        start = self.commanded_pose()
        goal = Pose(np.asarray(position, float), np.asarray(rotation, float))
        distance = np.linalg.norm(goal.position - start.position)
        angle = np.linalg.norm(mujoco_rotvec(start.rotation.T @ goal.rotation))
        duration = max(1.875 * distance / self.max_speed, 1.875 * angle / self.max_rate, 0.05)
        self.follow(Waypoints([start, goal], [duration]))

    @property
    def trajectory(self) -> Trajectory:
        """The trajectory being followed (a Hold when idle)."""
        return self._trajectory

    def commanded_pose(self) -> Pose:
        return self._trajectory.pose(self._rig.data.time - self._t0)

    def commanded_position(self) -> np.ndarray:
        """[m] `commanded_pose().position` (the same numbers), without its rotation."""
        return self._trajectory.position(self._rig.data.time - self._t0)

    @property
    def busy(self) -> bool:
        """True while a trajectory is being followed."""
        return self._rig.data.time - self._t0 < self._trajectory.duration

    def update_mount(self) -> None:
        """Move the mount to the commanded pose at the current time."""
        if self._at_end:
            return
        self._at_end = not self.busy
        pose = self.commanded_pose()
        d = self._rig.data
        d.mocap_pos[self._mocap] = pose.position
        mujoco.mju_mat2Quat(self._quat, pose.rotation.reshape(9))
        d.mocap_quat[self._mocap] = self._quat

    def mount_plan(self, times: list[float]):
        """The mount poses `update_mount` would set before steps at `times` [s]: None when it
        would set none (the mount is at the end), PER_STEP when the trajectory cannot be
        sampled ahead (call `update_mount` before each step), else positions (j, 3) and j
        quaternions (4,) for the first j steps (the mount stays put after them), None where
        the quaternion is the previous step's."""
        if self._at_end:
            return None
        t0 = self._t0
        rel = [t - t0 for t in times]
        duration = self._trajectory.duration
        count = len(rel)
        if not rel[-1] < duration:  # the last write, at the first step no longer busy
            count = bisect_left(rel, duration) + 1  # increasing times: the first r >= it
        sampled = self._trajectory.sample(rel[:count])
        if sampled is None:
            return PER_STEP
        positions, rotations = sampled
        quats: list[np.ndarray | None] = []
        last = None
        for rotation in rotations:
            if rotation is last:
                quats.append(None)  # the same rotation object: the same quaternion
            else:
                quat = np.empty(4)
                mujoco.mju_mat2Quat(quat, np.asarray(rotation, float).reshape(9))
                quats.append(quat)
                last = rotation
        self._at_end = count < len(rel) or not rel[-1] < duration
        return positions, quats

    def state(self) -> WristState:
        d = self._rig.data
        views = self._views
        if views is None or views[0] is not d:
            views = self._views = self._state_views(d)
        _, accel, xmat, xpos, linear, angular = views
        R = xmat.copy()
        return WristState(
            float(d.time),
            xpos.copy(),
            R,
            linear.copy(),
            accel - _GRAVITY_VECTOR,  # a new array
            R @ angular,
        )

    def _state_views(self, d) -> tuple:
        """(d, and views into it of the accelerometer (3,), the palm's rotation (3, 3) and
        position (3,), the free joint's linear and angular velocity (3,)): MjData's arrays
        keep their memory, so the views read its current values."""
        a, palm, v = self._accel, self._palm, self._free_v
        return (d, d.sensordata[a : a + 3], d.xmat[palm].reshape(3, 3), d.xpos[palm],
                d.qvel[v : v + 3], d.qvel[v + 3 : v + 6])  # fmt: skip


def mujoco_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vector of a rotation matrix [rad]."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.asarray(R, float).reshape(9))
    vel = np.zeros(3)
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel


class SimRig(RigCapabilities):
    """Physics, hand, sensors, wrist and object of one simulated episode.

    obj: an ObjectSpec, a built-in name or an object file, or None for an empty table.
    object_position: where the object's bottom rests on the table [m]; object_yaw [rad].
    This is the ideal rig (nominal servos and sensors); `sim.realistic_rig` derives the
    realistic one through the `_build_spec`, `_make_hand` and `_make_sensors` hooks.
    """

    kind = "ideal"
    variation = None
    """The drawn rig variation (sim.variation.RigVariation); None: nothing drawn."""

    def __init__(
        self,
        obj: ObjectSpec | str | None = None,
        object_position=(0.0, 0.0, TABLE_TOP_Z),
        object_yaw: float = 0.0,
        wrist_pose: Pose = DEFAULT_WRIST_POSE,
        servo: ServoConfig | None = None,
        tactile: TactileConfig | None = None,
        seed: int = 0,
    ):
        self.servo = servo or ServoConfig()
        self.tactile_config = tactile or TactileConfig()
        self.object_spec = get_object(obj) if isinstance(obj, str) else obj
        position = np.asarray(object_position, float)

        def place(spec):
            if self.object_spec is not None:
                add_object(spec, self.object_spec, position, object_yaw)

        self.spec = self._build_spec(wrist_pose, place)
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)
        self.object = (
            ObjectHandle(self.model, self.data, self.object_spec) if self.object_spec else None
        )
        self.hand = self._make_hand()
        self._actuate = getattr(self.hand, "actuate", None)
        self._servo_parts = getattr(self.hand, "servo_parts", None)
        self.wrist = SimWrist(self, wrist_pose)
        self.sensors = self._make_sensors(seed)
        self.camera = SimCamera(self)
        self.truth = SimGroundTruth(self) if self.object is not None else None
        self._push_until = -1.0
        self._pushing = False

    def _build_spec(self, wrist_pose: Pose, place) -> mujoco.MjSpec:
        return build_scene(self.servo, wrist_pose.position, wrist_pose.rotation, place)

    def _make_hand(self) -> SimHand:
        return SimHand(self)

    def _make_sensors(self, seed: int) -> TactileStream:
        return TactileStream(self.model, self.tactile_config, seed=seed)

    @property
    def tactile_rate_hz(self) -> float:
        """Tactile frame rate [Hz]."""
        return float(self.tactile_config.rate_hz)

    @property
    def taxel_grid(self) -> tuple[int, int]:
        """Taxel rows and columns per pad."""
        return (self.tactile_config.rows, self.tactile_config.cols)

    def wait_for_frame(self) -> TactileFrame | None:
        """Advance physics to the next tactile frame (hardware.Rig)."""
        return self.step_until_frame()

    def wait(self, duration: float) -> None:
        """Advance physics by `duration` [s] (hardware.Rig)."""
        self.step_for(duration)

    @property
    def time(self) -> float:
        """Simulation time [s]."""
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def step(self, n: int = 1) -> None:
        """Advance physics by n steps, moving the mount and sampling the sensors on time.

        Before each step the mount moves to the commanded pose, a push that has run its time
        ends and the hand's servos run (`actuate`); after it the sensors sample when due.
        Steps run in blocks between sensor events: the mount's poses for a block are taken
        ahead (`SimWrist.mount_plan`, exactly the poses it would take step by step), and a
        block with nothing to do in Python between steps runs in one `mj_step` call. The
        result is bit for bit that of stepping one at a time.
        """
        self._run(n, None)

    def step_until_frame(self, max_steps: int = 10_000) -> TactileFrame | None:
        """Step until a new tactile frame has been delivered; return it."""
        last = self.sensors.latest()
        self._run(max_steps, last.sequence if last else -1)
        return self.sensors.latest()

    def _run(self, n: int, sequence: int | None) -> None:
        """Step n times, or until a frame other than `sequence` is delivered (not None).

        MuJoCo's sensors (the palm accelerometer; nothing in the loop reads them) are
        evaluated only in the last step of each block: every other step's readings would be
        overwritten unread, so `sensordata` after a block, when anything may read it, is
        exactly what it would be with every step evaluating them. Sensors feed nothing back
        into the dynamics."""
        opt = self.model.opt
        flags = opt.disableflags
        try:
            self._run_blocks(n, sequence, flags | _SENSORS_OFF, flags)
        finally:
            opt.disableflags = flags

    def _run_blocks(self, n: int, sequence: int | None, quiet: int, flags: int) -> None:
        m, d = self.model, self.data
        opt = m.opt
        sensors, wrist, actuate = self.sensors, self.wrist, self._actuate
        step = mujoco.mj_step
        # a hand with servo parts: what its actuate(t) does, inline (one call less a step)
        parts = self._servo_parts() if self._servo_parts is not None else None
        bus, servo_step = parts if parts is not None else (None, None)
        dt = opt.timestep
        mount_pos = d.mocap_pos[wrist._mocap]
        mount_quat = d.mocap_quat[wrist._mocap]
        left = n
        while left > 0:
            t = d.time
            if self._pushing and t >= self._push_until:
                self.object.clear_force(d)
                self._pushing = False
            # the block: the times before each of its steps; it ends with the step after which
            # the sensors are due, or before the step at which a push ends
            times = [t]
            k = 1
            pushing, push_until = self._pushing, self._push_until
            while k < left:
                t += dt  # as MuJoCo advances d.time
                if sensors.due(t) or (pushing and t >= push_until):
                    break
                times.append(t)
                k += 1
            last = k - 1  # the step that evaluates the sensors
            opt.disableflags = quiet if last else flags
            plan = wrist.mount_plan(times)
            if plan is PER_STEP:
                for j in range(k):
                    wrist.update_mount()
                    if actuate is not None:
                        actuate(times[j])
                    if j == last:
                        opt.disableflags = flags
                    step(m, d)
            else:
                moved = 0
                if plan is not None:
                    positions, quats = plan
                    moved = len(positions)
                    for j in range(moved):
                        mount_pos[:] = positions[j]
                        quat = quats[j]
                        if quat is not None:
                            mount_quat[:] = quat
                        if bus is not None:
                            t = times[j]  # d.time, bit for bit
                            if t + EVENT_TOLERANCE >= bus.next_event:
                                bus.service(t)
                            servo_step()
                        elif actuate is not None:
                            actuate(times[j])
                        if j == last:
                            opt.disableflags = flags
                        step(m, d)
                if bus is not None:
                    for j in range(moved, last):
                        t = times[j]
                        if t + EVENT_TOLERANCE >= bus.next_event:
                            bus.service(t)
                        servo_step()
                        step(m, d)
                    if moved < k:
                        t = times[last]
                        if t + EVENT_TOLERANCE >= bus.next_event:
                            bus.service(t)
                        servo_step()
                        opt.disableflags = flags
                        step(m, d)
                elif actuate is not None:
                    for j in range(moved, k):
                        actuate(times[j])
                        if j == last:
                            opt.disableflags = flags
                        step(m, d)
                elif moved < k:  # nothing to do between these steps: one call (and the last)
                    if moved < last:
                        step(m, d, nstep=last - moved)
                    opt.disableflags = flags
                    step(m, d)
            left -= k
            if sensors.due(d.time):
                sensors.sample(m, d)
                if sequence is not None:
                    frame = sensors.latest()
                    if frame is not None and frame.sequence != sequence:
                        return

    def step_for(self, duration: float) -> None:
        """Advance physics by `duration` [s]."""
        self.step(max(int(round(duration / self.timestep)), 0))

    # Disturbances -------------------------------------------------------------------------
    def _require_object(self) -> ObjectHandle:
        if self.object is None:
            raise RuntimeError("this rig has no object")
        return self.object

    def add_mass(self, dm: float, offset=(0.0, 0.0, 0.0)) -> None:
        """Add `dm` [kg] to the object (e.g. rice poured into the cup), at `offset` [m]."""
        if not np.isfinite(dm) or dm <= 0:
            raise ValueError(f"added mass must be a positive number of kg, got {dm!r}")
        self._require_object().add_mass(self.model, dm, offset)

    def push(self, force, duration: float) -> None:
        """Apply an external force (3,) [N] to the object for `duration` [s] from now."""
        force = np.asarray(force, float)
        if force.shape != (3,) or not np.all(np.isfinite(force)):
            raise ValueError(f"push force must be 3 finite numbers [N], got {force!r}")
        if not duration > 0:
            raise ValueError(f"push duration must be > 0 s, got {duration!r}")
        self._require_object().apply_force(self.data, force)
        self._push_until = self.time + duration
        self._pushing = True

    def set_friction(self, mu: float) -> None:
        """Use friction coefficient `mu` for the object from now on."""
        if not np.isfinite(mu) or not 0 < mu <= 3:
            raise ValueError(f"friction must be in (0, 3], got {mu!r}")
        self._require_object().set_friction(self.model, mu)

    def object_mass(self) -> float:
        """True current object mass [kg]."""
        return float(self._require_object().mass(self.model))
