"""Perception: what the robot sees of the scene (a virtual depth camera, segmented clouds)."""
