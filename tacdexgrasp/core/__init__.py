"""Core types and interfaces: value objects, poses and wrist trajectories, the hardware
interfaces, and the checked readers and writers of what the tool is given and prints. It
imports nothing else of the library (`tests/test_architecture.py`)."""
