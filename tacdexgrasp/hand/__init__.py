"""The hand model: the LEAP hand's facts, its URDF read once, its kinematics through
Pinocchio, and the wrist's workspace."""
