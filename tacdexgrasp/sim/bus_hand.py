"""The realistic rig's hand: XC330 servos behind a Dynamixel bus (implements hardware.Hand).

Commands are encoder-frame joint angles, as on the real hand: a servo holds its true joint
at the command minus its zero offset. `joint_state()` is the last bus read: encoder position
and velocity in register units converted to rad and rad/s, effort the reported current times
the nominal torque constant (what the host can compute), not live physics.
"""

from __future__ import annotations

import numpy as np

from tacdexgrasp.core.types import JointState
from tacdexgrasp.sim.bus import EVENT_TOLERANCE, BusConfig, DynamixelBus
from tacdexgrasp.sim.rig import SimHand
from tacdexgrasp.sim.xc330 import (
    CURRENT_UNIT,
    PULSES_PER_RAD,
    VELOCITY_UNIT,
    ServoDraw,
    XC330Config,
    XC330Drive,
)


class BusHand(SimHand):
    """The LEAP hand's 16 XC330s, their firmware run every physics step, read and written
    over the bus at its rate and latencies. `nominal_joint_stiffness` comes from the nominal
    registers and torque constant (XC330Config.joint_stiffness), not from the draw."""

    def __init__(self, rig, config: XC330Config, draw: ServoDraw, bus: BusConfig):
        self.config = config
        self.drive = XC330Drive(rig.model, config, draw)
        self.drive.reset(rig.data)
        self._effort_per_unit = CURRENT_UNIT * config.torque_constant
        t0 = float(rig.data.time)
        self.bus = DynamixelBus(bus, self.drive.set_goal, self._sample, self._decode, t0)
        super().__init__(rig)
        self.drive.set_goal(self._target)  # powered up holding the start pose

    def _sample(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The servos' state now, raw (true angles, velocities, motor torques)."""
        d = self.drive
        return d.joint_positions(), d.joint_velocities(), d.motor_torque

    def _decode(self, stamp: float, raw) -> JointState:
        """A raw sample as the registers report it, in SI (effort: the reported current
        times the nominal torque constant, as the host computes it)."""
        position, velocity, current = self.drive.registers(*raw)
        return JointState(
            stamp,
            position / PULSES_PER_RAD,
            velocity * VELOCITY_UNIT,
            current * self._effort_per_unit,
        )

    def joint_state(self) -> JointState:
        """The last state read over the bus (stamped when the servos were sampled)."""
        return self.bus.latest

    def _apply(self) -> None:
        self.bus.command(self._target)

    def actuate(self, time: float) -> None:
        """Run the bus events due at `time` [s], then one firmware step (called each step)."""
        bus = self.bus
        if time + EVENT_TOLERANCE >= bus.next_event:
            bus.service(time)
        self.drive.actuate()

    def servo_parts(self):
        """(bus, firmware step): the rig's stepping loop runs `actuate(t)` inline with them,
        `bus.service(t)` when t + EVENT_TOLERANCE >= bus.next_event, then the step (no
        arguments)."""
        return self.bus, self.drive.actuate

    def set_configuration(self, q) -> None:
        """Teleport the joints so that the encoders read q, and hold it (scene setup only)."""
        q = np.clip(np.asarray(q, float), self.lower, self.upper)
        data = self._rig.data
        data.qpos[self._qadr] = np.clip(self.drive.true(q), self.lower, self.upper)
        data.qvel[self._vadr] = 0.0
        self._target = q
        self.drive.reset(data)
        self.drive.set_goal(q)
        self.bus.reset(float(data.time))
