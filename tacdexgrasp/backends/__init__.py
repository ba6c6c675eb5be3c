"""Real-hardware backends behind the `tacdexgrasp.core.hardware` interfaces.

The rig: `hardware_rig` (HardwareRig, build_hardware_rig) from a TOML file (`rig_config`),
checked by `rig_check` (`tacdexgrasp hardware check`).

- The LEAP hand: `leap_dynamixel` (the Hand: start-up, bus thread, watchdog, E-stop) over
  `dynamixel_bus` (dynamixel-sdk: port, sync write, fast or plain sync read), with the motor
  conversion in `leap_motor`.
- The Tac3D sensors: `tac3d_sensors` (UDP ports, pad mapping, combined frames) over the wire
  format in `tac3d_wire` and its head reader `tac3d_head`.
- The arm: `ur_arm` (ur-rtde, servoL follower with limits) or `fixed_wrist`; `rotations`.
- The camera stand-ins: `camera`. Measured rates: `rate_meter`.

Their emulators, for the tests without hardware, live above the rig factory in
`tacdexgrasp.emulators`; nothing here imports them or the factory.
"""
