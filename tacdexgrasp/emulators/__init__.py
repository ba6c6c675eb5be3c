"""Emulated hardware for the tests without a rig, behind the real backends' own code paths.

`dynamixel_emulator` (a Protocol 2.0 bus on a pseudo-terminal, packets from
`backends.dynamixel_protocol`), `tac3d_emitter` (Tac3D frames on the loopback), `ur_standin`
(ur-rtde's methods) and `emulated_rig` (the MuJoCo rig in real time behind all three, built
by the rig factory `tacdexgrasp.runtime.rigs`). This package sits above the factory and the
backends: it imports them, they import nothing of it.
"""
