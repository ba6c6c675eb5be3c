"""Simulation speed: simulated seconds per wall second with the hand holding an object.

For a rigid and a deformable object, a TacDexGrasp episode runs until the object is lifted
and held; then `seconds` of simulated time are timed twice: the full loop (1 kHz physics,
tactile synthesis at 30 Hz, the controller every frame) and physics with tactile synthesis
alone (the controller's targets frozen).
"""

from __future__ import annotations

import time

from tacdexgrasp.episode import Episode, EpisodeConfig, Stage

OBJECTS = {"rigid": "white_box", "deformable": "soft_toy"}


def _held_episode(obj: str) -> Episode:
    ep = Episode(EpisodeConfig(object=obj, scenario="lift_hold"))
    ep.rig.step_for(0.3)
    ep.predict()
    ep.grasp()
    while ep.stage in (Stage.APPROACH, Stage.CLOSING):
        ep.tick()
    if ep.stage != Stage.GRASPED:
        raise RuntimeError(f"{obj}: grasp failed ({ep.failure})")
    ep.transport()
    lift_end = ep.rig.time + ep.scenario.lift_time
    while ep.rig.time < lift_end:
        ep.tick()
    return ep


def run_sim_bench(seconds: float = 5.0) -> dict:
    """Real-time factors [simulated s / wall s] of the held rigid and deformable objects."""
    out: dict = {"physics_rate_hz": 1.0 / Episode(EpisodeConfig()).rig.timestep}
    for kind, obj in OBJECTS.items():
        ep = _held_episode(obj)
        t_sim, t0 = ep.rig.time, time.perf_counter()
        while ep.rig.time < t_sim + seconds:
            ep.tick()
        loop_wall = time.perf_counter() - t0
        t_sim, t0 = ep.rig.time, time.perf_counter()
        ep.rig.step_for(seconds)
        physics_wall = time.perf_counter() - t0
        out[f"{kind}_object"] = obj
        out[f"{kind}_realtime_factor"] = seconds / loop_wall
        out[f"{kind}_physics_tactile_realtime_factor"] = seconds / physics_wall
        out[f"{kind}_still_held"] = bool(not ep.metrics.dropped)
    out["simulated_seconds"] = seconds
    return out
