"""The LEAP hand's Dynamixel XC330-M288-T in current-based position control (mode 5).

The servo's own firmware closes a P-D loop on its output encoder and commands a motor current,
clipped at the goal current. That law is linear up to the clip, so it runs as a MuJoCo
position actuator whose gain, damping and force range are the register gains and the goal
current converted below (evaluated in C every physics step, on the true joint angle plus the
servo's zero offset, i.e. on what its encoder measures). Python (`XC330Drive`, vectorised)
keeps what is not linear: the Goal Position register (whole encoder units), the zero offsets,
and backlash, a gap between motor and link. Gear friction is on the joints, as a damping that
MuJoCo integrates implicitly, set every step to (static friction) / hypot(qd, v_creep) plus
the viscous friction: Coulomb friction above v_creep, a stiff hold below it. MuJoCo's own
dry friction (`frictionloss`, `XC330Config(friction_model="frictionloss")`) matches it within
the tolerances of tests/test_servo_native.py but costs more than it saves: its 16 rows go
through the no-slip post-solve (NOSLIP_ITERATIONS) with the contacts' friction, about 20 us a
step on a held rigid object against the 1.4 us of Python it saves (docs/speed.md). The D term
acts on the velocity (a goal step's one-sample derivative kick, clipped by the goal current,
is left out), and the encoder's rounding inside the loop (+-0.5 unit, against a 7-unit
friction deadband) too.

Units, from the Dynamixel X-series e-manual (shared/reference/hardware.md):

- position: 2 pi / 4096 rad per unit (12-bit absolute encoder on the output shaft);
- velocity: 0.229 rev/min per unit = 0.02398 rad/s (one position unit per 64 ms);
- current: 1.34 mA per unit; torque: 0.93 N*m at 1.80 A (5 V) = 0.517 N*m/A at the horn.

The gain registers convert as KPP = P / 128 and KPD = D / 16 (the e-manual's "constant
includes sampling time"). The firmware's output is a current command in current units, so KPP
is in current units per position unit and KPD in current units per velocity unit (the
firmware's error rate is in its own velocity unit). With the LEAP API's P 600, D 200:

- kp = 600/128 [unit/pulse] * 4096/(2 pi) [pulse/rad] * 1.34 mA * 0.517 N*m/A
  = 4.69 * 651.9 * 1.34e-3 A * 0.517 = 2.12 N*m/rad;
- kd = 200/16 [unit/vel unit] / 0.02398 [rad/s per vel unit] * 1.34 mA * 0.517 N*m/A
  = 12.5 * 41.7 * 1.34e-3 A * 0.517 = 0.361 N*m*s/rad;
- torque cap at the full hand's 550 mA goal current: 0.55 A * 0.517 N*m/A = 0.284 N*m (the
  LEAP Hand lite's 350 mA: 0.181 N*m).

The side (abduction) servos, IDs 0, 4 and 8, get 0.75x both gains, as the LEAP API sets them.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from tacdexgrasp.hand.leap_hand import (
    FULL_HAND_CURRENT,
    JOINT_NAMES,
    N_JOINTS,
    XC330_TORQUE_CONSTANT,
)
from tacdexgrasp.sim.servo import SIDE_JOINT_IDS

PULSES_PER_RAD = 4096 / (2 * np.pi)
"""Encoder units per radian (12 bits per turn)."""

VELOCITY_UNIT = 0.229 * 2 * np.pi / 60
"""Present Velocity unit [rad/s] (0.229 rev/min)."""

CURRENT_UNIT = 1.34e-3
"""Current unit [A] (Goal / Present Current)."""

MAX_GOAL_CURRENT = FULL_HAND_CURRENT
"""Largest goal current the LEAP hand's README allows [A]."""

FRICTION_MODELS = ("damping", "frictionloss")
"""XC330Config.friction_model: the gear's static friction as a per-step damping (reference)
or as MuJoCo's frictionloss."""


@dataclass(frozen=True)
class XC330Config:
    """Nominal XC330-M288-T as the LEAP API configures it (each value: fact or reason).

    p_gain, d_gain: Position P / D Gain registers (LEAP API: 600, 200; I gain 0, so none here).
    side_gain_scale: factor on both for the side servos (LEAP API: 0.75).
    goal_current [A]: the current limit (the full hand's 550 mA, `leap_hand.FULL_HAND_CURRENT`;
        the LEAP Hand lite runs 350 mA; up to MAX_GOAL_CURRENT).
    torque_constant [N*m/A]: output torque per amp (e-manual, 5 V: 0.93 N*m / 1.80 A).
    static_friction [N*m]: load-independent gear friction. No XC330 figure is published;
        2.5% of the 0.93 N*m stall torque, the ratio identified for the Dynamixel MX-106
        (0.212 of 8.4 N*m, Rhoban's BAM actuator identification). The e-manual's N*m/A is
        measured at the horn, so load-dependent gear losses are already in torque_constant.
    viscous_friction [N*m*s/rad]: a coreless micro motor's drag (~1e-8 N*m*s/rad at the rotor)
        times the 288.35^2 gear ratio, plus gear lubricant: about 2e-3.
    backlash [rad]: total play of the gear train. Not published for the XC330; the metal-gear
        XH430's is 0.25 deg and users report more than the figure in practice: 0.5 deg.
    armature [kg*m^2]: rotor and gears reflected to the joint (as the ideal rig; a 0.1 g*cm^2
        rotor times 288.35^2 is ~1e-3, the same order).
    friction_model: how the static friction acts on an engaged joint. "damping" (the
        reference, the default): a damping static / hypot(qd, v_creep) that XC330Drive sets
        every step; "frictionloss": MuJoCo's own dry friction (`dof_frictionloss` = static,
        a constraint row per joint, soft by `friction_solref`), nothing per step in Python.
        docs/speed.md gives what each costs and how far they differ.
    friction_solref: (timeconst [s], dampratio) of the frictionloss rows ("frictionloss"
        only; MuJoCo's default is (0.02, 1), which lets a held joint creep).
    """

    p_gain: int = 600
    d_gain: int = 200
    side_gain_scale: float = 0.75
    goal_current: float = FULL_HAND_CURRENT
    torque_constant: float = XC330_TORQUE_CONSTANT
    static_friction: float = 0.025 * 0.93
    viscous_friction: float = 2e-3
    backlash: float = np.deg2rad(0.5)
    armature: float = 2e-3
    friction_model: str = "damping"
    friction_solref: tuple[float, float] = (0.002, 1.0)

    def __post_init__(self) -> None:
        if self.friction_model not in FRICTION_MODELS:
            raise ValueError(
                f"XC330Config.friction_model must be one of {FRICTION_MODELS}, "
                f"got {self.friction_model!r}"
            )
        solref = tuple(self.friction_solref)
        if len(solref) != 2 or not all(np.isfinite(solref)) or not min(solref) > 0:
            raise ValueError(
                "XC330Config.friction_solref must be (timeconst [s], dampratio), both > 0, "
                f"got {self.friction_solref!r}"
            )
        for name in ("p_gain", "d_gain"):
            value = getattr(self, name)
            if not (isinstance(value, int | np.integer) and 0 <= value <= 16383):
                raise ValueError(f"XC330Config.{name} is a register in 0..16383, got {value!r}")
        if not 0 < self.goal_current <= MAX_GOAL_CURRENT:
            raise ValueError(
                f"XC330Config.goal_current must be in (0, {MAX_GOAL_CURRENT}] A "
                f"(the LEAP hand's limit), got {self.goal_current!r}"
            )
        for name in ("side_gain_scale", "torque_constant", "armature"):
            if not getattr(self, name) > 0:
                raise ValueError(f"XC330Config.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("static_friction", "viscous_friction", "backlash"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"XC330Config.{name} must be >= 0, got {getattr(self, name)!r}")

    def gain_scale(self) -> np.ndarray:
        """(16,) factor on the gain registers: side_gain_scale on the side servos."""
        scale = np.ones(N_JOINTS)
        scale[list(SIDE_JOINT_IDS)] = self.side_gain_scale
        return scale

    @property
    def kp_current(self) -> float:
        """P term [A/rad] of a flexion servo (KPP in SI)."""
        return self.p_gain / 128 * PULSES_PER_RAD * CURRENT_UNIT

    @property
    def kd_current(self) -> float:
        """D term [A*s/rad] of a flexion servo (KPD in SI)."""
        return self.d_gain / 16 / VELOCITY_UNIT * CURRENT_UNIT

    def joint_stiffness(self) -> np.ndarray:
        """(16,) nominal stiffness kp [N*m/rad] (undrawn: what a nominal model may assume)."""
        return self.kp_current * self.torque_constant * self.gain_scale()

    def joint_damping(self) -> np.ndarray:
        """(16,) nominal firmware damping kd [N*m*s/rad]."""
        return self.kd_current * self.torque_constant * self.gain_scale()

    @property
    def torque_cap(self) -> float:
        """Stall torque at the goal current [N*m]."""
        return self.goal_current * self.torque_constant


def xc330_actuators(spec: mujoco.MjSpec, config: XC330Config) -> None:
    """Give a scene's servos the nominal XC330 law (position actuators with the register
    gains and the goal-current force range) and joints (armature, viscous damping; the
    static friction is added by XC330Drive every step).

    XC330Drive sets each servo's drawn values on the compiled model, so that every episode's
    draw can differ without recompiling.
    """
    kp, kd = config.joint_stiffness(), config.joint_damping()
    for i, name in enumerate(JOINT_NAMES):
        act = spec.actuator(f"{name}_servo")
        act.set_to_position(kp=float(kp[i]), kv=float(kd[i]))
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = (-config.torque_cap, config.torque_cap)
        joint = spec.joint(name)
        joint.armature = config.armature
        joint.damping = (config.viscous_friction, 0.0, 0.0)


@dataclass(frozen=True)
class ServoDraw:
    """Per-servo values of one rig, (16,) each: what varies between real servos.

    current_gain: motor current per commanded current unit (the servo reports the commanded
    current); torque_constant [N*m/A]; zero_offset [rad]: encoder reading minus true angle;
    static_friction [N*m]; viscous_friction [N*m*s/rad]; backlash [rad].
    """

    current_gain: np.ndarray
    torque_constant: np.ndarray
    zero_offset: np.ndarray
    static_friction: np.ndarray
    viscous_friction: np.ndarray
    backlash: np.ndarray

    @classmethod
    def nominal(cls, config: XC330Config) -> ServoDraw:
        """Every servo exactly as the data sheet and the LEAP API say."""
        one = np.ones(N_JOINTS)
        return cls(
            current_gain=one.copy(),
            torque_constant=one * config.torque_constant,
            zero_offset=np.zeros(N_JOINTS),
            static_friction=one * config.static_friction,
            viscous_friction=one * config.viscous_friction,
            backlash=one * config.backlash,
        )


def _slice_if_contiguous(index: np.ndarray) -> slice | np.ndarray:
    """A slice for consecutive indices (indexing with it gives a view, not a copy)."""
    first = int(index[0])
    if np.array_equal(index, np.arange(first, first + len(index))):
        return slice(first, first + len(index))
    return index


def _block_of(index: np.ndarray) -> tuple[slice, np.ndarray] | None:
    """(block, order) when `index` holds a run of consecutive numbers in any order:
    index[order] is block's run, so a per-joint array a[order] is in the block's order (a
    view of the block then stands for a gather or scatter with `index`). None otherwise."""
    order = np.argsort(index, kind="stable")
    block = _slice_if_contiguous(np.asarray(index)[order])
    return (block, order) if isinstance(block, slice) else None


class XC330Drive:
    """The 16 servos' firmware registers and gear trains on a compiled model (vectorised).

    `set_goal` writes the Goal Position registers (encoder frame); the actuators then hold the
    true joints at goal minus zero offset. `actuate()` runs before every physics step;
    `registers` gives what the servos would report on the bus [register units].

    Backlash (`face`: +1 or -1 on a face, NaN crossing, 0 parked): while the motor presses on
    one face of the gap, rotor, gears and link move as one joint (armature = rotor inertia,
    gear friction on the joint) and the motor torque drives it. The face separates when the
    contact force between motor and link would pull, F = tau_motor - J_rotor * qdd < 0 on
    face +1 (> 0 on face -1), with a motor torque beyond the static friction against the face.
    Then the rotor (inertia J_rotor, the same static and viscous friction) moves on its own in
    Python under the motor torque, the link keeps only its own inertia (`OUTPUT_INERTIA`
    added), and no motor torque reaches it until the rotor has crossed to a face (`slack`, the
    rotor's position in the gap [-b/2, b/2], reaches it): an inelastic impact that keeps the
    momentum of rotor and link (the link's inertia taken at the reset pose). Simplifications:
    the gear friction stays on the joint while its rotor crosses, so a light link in the gap
    is held by it rather than free (the lost motion at a reversal is modelled, a
    free-swinging link inside the gap is not); a face stays engaged while the torque does not
    turn against it by more than the static friction.
    """

    CREEP_SPEED = 1e-3
    """v_creep [rad/s]: the static friction acts as a damping static_friction / hypot(qd,
    v_creep), so a joint loaded to a fraction r < 1 of its static friction creeps at
    v_creep * r / sqrt(1 - r^2) (0.6 mrad/s at r = 0.5) instead of holding exactly."""

    OUTPUT_INERTIA = 1e-5
    """Armature [kg*m^2] of a link whose rotor is in the gap: the output gear and horn (~1e-7)
    raised to a floor that keeps the light link resolved at 1 kHz."""

    def __init__(self, model: mujoco.MjModel, config: XC330Config, draw: ServoDraw):
        self.config = config
        self.draw = draw
        self._model = model
        self._qadr = np.array([model.joint(n).qposadr[0] for n in JOINT_NAMES], dtype=np.intp)
        self._vadr = np.array([model.joint(n).dofadr[0] for n in JOINT_NAMES], dtype=np.intp)
        act = np.array([model.actuator(f"{n}_servo").id for n in JOINT_NAMES], dtype=np.intp)
        contiguous = np.array_equal(act, np.arange(act[0], act[0] + N_JOINTS))
        self._act = slice(int(act[0]), int(act[0]) + N_JOINTS) if contiguous else act
        self._act_ids = act
        self.dt = float(model.opt.timestep)
        self.native_friction = config.friction_model == "frictionloss"
        """The static friction is MuJoCo's frictionloss (nothing per step in Python)."""
        if self.native_friction:
            model.dof_frictionloss[self._vadr] = draw.static_friction
            model.dof_solref[self._vadr] = config.friction_solref
            self.actuate = self._check_faces
        else:
            model.dof_frictionloss[self._vadr] = 0.0
        model.dof_damping[self._vadr] = draw.viscous_friction
        self._damping = model.dof_damping
        self._dofs = _block_of(self._vadr)
        """(slice, order): the joints' dofs are a block of the model's in another order (the
        kinematic tree's): the every-step friction runs on views of that block, on per-joint
        values put in its order (the same operations element by element). None: not a block."""
        dof_order = self._dofs[1] if self._dofs is not None else np.arange(N_JOINTS)
        self._joint_damping = model.dof_damping[self._dofs[0]] if self._dofs else None
        """The joints' damping as a view of the model's, in dof order (None: not a block)."""
        self._viscous = np.asarray(draw.viscous_friction, float)
        self._viscous_dof = self._viscous[dof_order]
        self._static_dof = np.asarray(draw.static_friction, float)[dof_order]
        self._creep = np.full(N_JOINTS, self.CREEP_SPEED)
        self._b = np.empty(N_JOINTS)
        self._x = np.empty(N_JOINTS)
        # torque per commanded current unit, and the law in SI on the true joint angle
        per_unit = draw.current_gain * draw.torque_constant * CURRENT_UNIT  # [N*m/unit]
        scale = config.gain_scale()
        self._kp = config.p_gain / 128 * scale * PULSES_PER_RAD * per_unit  # [N*m/rad]
        self._kd = config.d_gain / 16 * scale / VELOCITY_UNIT * per_unit  # [N*m*s/rad]
        self._tau_max = config.goal_current / CURRENT_UNIT * per_unit  # [N*m]
        self._per_unit = per_unit
        model.actuator_forcerange[act, 0] = -self._tau_max
        model.actuator_forcerange[act, 1] = self._tau_max
        self._offset = np.asarray(draw.zero_offset, float)
        self._half_gap = np.asarray(draw.backlash, float) / 2
        self._rotor_inertia = config.armature
        self._static = np.asarray(draw.static_friction, float)
        self._neg_static = -self._static
        self._neg_tau_max = -self._tau_max
        self._pushed = np.empty(N_JOINTS, dtype=bool)
        self._zeros = np.zeros(N_JOINTS)
        self.goal = np.zeros(N_JOINTS)
        self.face = np.ones(N_JOINTS)
        self.slack = self._half_gap.copy()
        self.rotor_velocity = np.zeros(N_JOINTS)
        """Absolute velocity [rad/s] of a rotor crossing its gap."""
        self._free_torque = np.zeros(N_JOINTS)
        self._parked = 0
        """Number of rotors parked in their gaps (`face` 0)."""
        self._tick = 0
        self._engaged = np.ones(N_JOINTS, dtype=bool)
        self._arrived = np.zeros(N_JOINTS, dtype=bool)
        self._set_engaged(self._engaged)

    # conversions between joint angles and the servo's registers -----------------------------
    @staticmethod
    def to_units(q_measured) -> np.ndarray:
        """Position units (rounded) of encoder-frame angles [rad]."""
        return np.rint(np.asarray(q_measured, float) * PULSES_PER_RAD)

    def measured(self, q_true) -> np.ndarray:
        """Encoder-frame angles [rad] of true joint angles (the zero offsets added)."""
        return np.asarray(q_true, float) + self._offset

    def true(self, q_measured) -> np.ndarray:
        """True joint angles [rad] of encoder-frame angles."""
        return np.asarray(q_measured, float) - self._offset

    def reset(self, data: mujoco.MjData) -> None:
        """Rotors at rest on their + faces (the gears engaged). Call it before the drive runs,
        with the data it will run on."""
        self._data = data
        self._qpos, self._qvel, self._qacc = data.qpos, data.qvel, data.qacc
        self._force = data.actuator_force
        # views for the every-step code (None where the joints are not contiguous)
        self._joint_qvel = data.qvel[self._dofs[0]] if self._dofs else None
        """The joints' velocities as a view, in dof order (None: not a block)."""
        self._joint_force = self._force[self._act] if isinstance(self._act, slice) else None
        full = np.zeros((self._model.nv, self._model.nv))
        mujoco.mj_fullM(self._model, data, full)
        self._link_inertia = np.diag(full)[self._vadr] - self._model.dof_armature[self._vadr]
        """Each link's own inertia about its joint [kg*m^2], at the reset pose."""
        self.face[:] = 1.0
        self.slack[:] = self._half_gap
        self.rotor_velocity[:] = 0.0
        self._arrived[:] = False
        self._parked = 0
        self._set_engaged(np.ones(N_JOINTS, dtype=bool))

    def set_goal(self, q_measured) -> None:
        """Write the Goal Position registers from encoder-frame angles [rad]."""
        self.goal = self.to_units(q_measured)
        self._data.ctrl[self._act] = self.goal / PULSES_PER_RAD - self._offset
        if self._parked:
            self._unpark()

    # what the servos report --------------------------------------------------------------
    @property
    def motor_torque(self) -> np.ndarray:
        """Torque the motors produce now [N*m] (the last step's), before the backlash."""
        return np.where(self._engaged, self._force[self._act], self._free_torque)

    @property
    def link_torque(self) -> np.ndarray:
        """Motor torque that reached the links in the last step [N*m]."""
        return np.where(self._engaged, self._force[self._act], 0.0)

    def joint_positions(self) -> np.ndarray:
        """True joint angles now [rad]."""
        return self._qpos[self._qadr]

    def joint_velocities(self) -> np.ndarray:
        """Joint velocities now [rad/s]."""
        return self._qvel[self._vadr]

    def registers(self, q, dq, tau) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Present Position, Velocity and Current [units] of true angles q [rad], velocities dq
        [rad/s] and motor torques tau [N*m]: the encoder (angle plus zero offset, rounded), and
        the commanded current (what the servo itself measures and reports)."""
        position = np.rint((q + self._offset) * PULSES_PER_RAD)
        return position, np.rint(dq / VELOCITY_UNIT), tau / self._per_unit

    @property
    def present_position(self) -> np.ndarray:
        """Present Position now [units]."""
        return self.registers(self.joint_positions(), self.joint_velocities(), self._zeros)[0]

    @property
    def present_current(self) -> np.ndarray:
        """Present Current now [units]."""
        return self.motor_torque / self._per_unit

    # every physics step -------------------------------------------------------------------
    def actuate(self) -> None:
        """Before a physics step: check the faces, and move rotors that cross their gaps.

        The common case costs a few numpy calls: every face still pushed, or held by less
        torque against it than the static friction, and no rotor crossing (a rotor parked in
        its gap by static friction, `face` 0, is rechecked on a new goal and every
        `PARKED_CHECK` steps).
        """
        # gear friction: Coulomb above the creep speed, a stiff damping below (implicit);
        # hypot(qd, v_creep) is a smooth max(|qd|, v_creep)
        qvel = self._joint_qvel
        if qvel is None:
            b = np.hypot(self._qvel[self._vadr], self._creep, out=self._b)
            np.divide(self._static, b, out=b)
            b += self._viscous
            self._damping[self._vadr] = b
        else:  # on views in dof order: no gather, no scatter
            b = np.hypot(qvel, self._creep, out=self._b)
            np.divide(self._static_dof, b, out=b)
            np.add(b, self._viscous_dof, out=self._joint_damping)
        force = self._joint_force  # the faces, as _check_faces (inline: one call less)
        x = np.multiply(self.face, self._force[self._act] if force is None else force, out=self._x)
        if np.count_nonzero(np.greater_equal(x, self._neg_static, out=self._pushed)) < N_JOINTS:
            self._backlash()
        elif self._parked:
            self._tick += 1
            if self._tick >= self.PARKED_CHECK:
                self._unpark()

    def _check_faces(self) -> None:
        """Before a physics step: check the faces (all of `actuate` with the friction native)."""
        force = self._joint_force
        x = np.multiply(self.face, self._force[self._act] if force is None else force, out=self._x)
        # face * force + static >= 0, exactly (a sum of two doubles rounds to a number >= 0
        # iff it is >= 0; NaN, a crossing rotor, fails both)
        if np.count_nonzero(np.greater_equal(x, self._neg_static, out=self._pushed)) < N_JOINTS:
            self._backlash()
        elif self._parked:
            self._tick += 1
            if self._tick >= self.PARKED_CHECK:
                self._unpark()

    PARKED_CHECK = 10
    """Steps between checks whether a parked rotor's torque has grown beyond its friction (its
    link is held by that friction, so its torque changes only slowly between goal writes)."""

    def _law(self, q, dq) -> np.ndarray:
        """The firmware's torque [N*m] for true angles q and velocities dq (as the actuator)."""
        target = self._data.ctrl[self._act]
        tau = self._kp * (target - q) - self._kd * dq
        return np.minimum(np.maximum(tau, self._neg_tau_max, out=tau), self._tau_max, out=tau)

    def _unpark(self) -> None:
        """Set rotors parked in their gaps moving again where the torque beats the friction."""
        self._tick = 0
        tau = self._law(self._qpos[self._qadr], self._qvel[self._vadr])
        face = self.face
        parked = face == 0.0
        self._free_torque = np.where(parked, tau, self._free_torque)
        moving = np.abs(tau, out=tau) > self._static
        moving &= parked
        if np.count_nonzero(moving):
            face[moving] = np.nan
            parked &= ~moving
        self._parked = int(np.count_nonzero(parked))

    def _set_engaged(self, engaged: np.ndarray) -> None:
        """Gate the actuators (no motor torque reaches a link whose rotor is in the gap)."""
        self._engaged = engaged
        m, act = self._model, self._act_ids
        on = engaged.astype(float)
        m.actuator_gainprm[act, 0] = self._kp * on
        m.actuator_biasprm[act, 1] = -self._kp * on
        m.actuator_biasprm[act, 2] = -self._kd * on
        light = self.OUTPUT_INERTIA
        m.dof_armature[self._vadr] = np.where(engaged, self._rotor_inertia, light)

    def _backlash(self) -> None:
        """Separate, advance and land the rotors; gate the actuators where that changed."""
        q = self._qpos[self._qadr]
        dq = self._qvel[self._vadr]
        tau = self._law(q, dq)
        face = self.face
        h = self._half_gap
        changed = False
        # a face separates when it would pull and the torque beats the friction against it
        against = face * self._force[self._act] + self._static < self._zeros
        against &= ~self._arrived  # a face just reached holds for one step
        self._arrived[:] = False
        if np.count_nonzero(against):
            force = self._force[self._act] - self._rotor_inertia * self._qacc[self._vadr]
            leaving = against & (face * force < 0.0) & (face * tau < -self._static)
            if np.count_nonzero(leaving):  # the rotor leaves its face with the joint's velocity
                self.slack = np.where(leaving, face * h, self.slack)
                self.rotor_velocity = np.where(leaving, dq, self.rotor_velocity)
                face[leaving] = np.nan
                changed = True
        crossing = np.isnan(face)
        if np.count_nonzero(crossing):
            fs = self._static
            w = self.rotor_velocity
            direction = np.where(w != 0.0, np.sign(w), np.sign(tau))
            accel = (tau - direction * fs - self.draw.viscous_friction * w) / self._rotor_inertia
            w_new = w + self.dt * accel
            # static friction holds a rotor at rest, and stops (never reverses) a moving one
            stop = (np.abs(tau) <= fs) & ((w == 0.0) | (np.sign(w_new) != np.sign(w)))
            w_new = np.where(stop | ~crossing, 0.0, w_new)
            s = np.where(crossing, self.slack + self.dt * (w_new - dq), self.slack)
            up, down = crossing & (s >= h), crossing & (s <= -h)
            landed = up | down
            if np.count_nonzero(landed):  # inelastic impact of rotor and link: momentum is kept
                J, link = self._rotor_inertia, self._link_inertia[landed]
                common = (J * w_new[landed] + link * dq[landed]) / (J + link)
                self._qvel[self._vadr[landed]] = common
                face[up], face[down] = 1.0, -1.0
                self._arrived |= landed
                w_new = np.where(landed, 0.0, w_new)
                changed = True
            parked = crossing & ~landed & (w_new == 0.0)
            if np.count_nonzero(parked):
                face[parked] = 0.0
                self._parked = int(np.count_nonzero(face == 0.0))
            self.slack = np.minimum(np.maximum(s, -h), h)
            self.rotor_velocity = w_new
        self._free_torque = tau
        if changed:
            self._set_engaged(np.abs(face) == 1.0)
