"""Physics settings shared by every scene, method and object.

One place for the solver options and the contact parameters, so that a test of the contact
model checks exactly what the rig runs. The numbers live in `tacdexgrasp.core.physics_settings`
(no MuJoCo there: the object descriptions check objects against them); this module puts them
on a MuJoCo scene.
"""

from __future__ import annotations

import mujoco

from tacdexgrasp.core.physics_settings import (
    CONTACT_CONDIM,
    HAND_FRICTION,
    IMPRATIO,
    NOSLIP_ITERATIONS,
    TIMESTEP,
)
from tacdexgrasp.core.types import GRAVITY

__all__ = [
    "CONTACT_CONDIM",
    "HAND_FRICTION",
    "IMPRATIO",
    "NOSLIP_ITERATIONS",
    "TIMESTEP",
    "apply_options",
]


def apply_options(spec: mujoco.MjSpec) -> None:
    """Set the solver options on a scene spec."""
    opt = spec.option
    opt.timestep = TIMESTEP
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    opt.impratio = IMPRATIO
    opt.noslip_iterations = NOSLIP_ITERATIONS
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    opt.gravity = (0.0, 0.0, -GRAVITY)
