"""A short fixed-command run on the ideal rig, and the reference it must reproduce exactly.

`fixed_command_run` starts with the hand above the white box (`start_pose`), lowers it,
closes the fingers in steps and lifts, recording joints, servo torques, the object and every
delivered tactile frame. The wrist only translates, so the run does not depend on how
trajectories interpolate rotations. The
reference in data/ideal_rig_reference.npz was written by this module from the rig before the
realistic rig existed (`python tests/ideal_reference.py`, with the pre-change tree on the
path); the ideal rig must reproduce it bit for bit.
"""

from pathlib import Path

import numpy as np

FINGERS = ("thumb", "index", "middle", "ring")

REFERENCE = Path(__file__).resolve().parent / "data" / "ideal_rig_reference.npz"
SEED = 3
OBJECT = "white_box"

INPUTS = ("q_pregrasp", "dq_grasp", "wrist_position", "wrist_rotation")
"""The commands stored with the reference (from the grasp planner, rounded)."""


CLEARANCE = np.array([0.0, 0.0, 0.08])
"""Start this far above the grasp pose [m]."""


def start_pose(reference):
    """The wrist pose the rig starts in (above the stored grasp pose)."""
    from tacdexgrasp.core.trajectories import Pose

    return Pose(reference["wrist_position"] + CLEARANCE, reference["wrist_rotation"])


def fixed_command_run(rig, q_pregrasp, dq_grasp, wrist_position, wrist_rotation) -> dict:
    """Run the fixed command sequence on `rig`; return the recorded arrays."""
    q_log, tau_log, obj_log = [], [], []
    frames, seen = [], -1

    def record(n_steps):
        nonlocal seen
        for _ in range(n_steps // 10):
            rig.step(10)
            js = rig.hand.joint_state()
            q_log.append(js.q)
            tau_log.append(js.effort)
            obj_log.append(rig.object.pose(rig.data)[0])
            frame = rig.sensors.latest()
            if frame is not None and frame.sequence != seen:
                seen = frame.sequence
                frames.append(np.stack([frame.pads[f].taxel_forces for f in FINGERS]))

    rig.hand.command(q_pregrasp)
    record(500)
    rig.wrist.command_pose(wrist_position, wrist_rotation)
    record(1000)
    for k in range(1, 21):
        rig.hand.command(np.asarray(q_pregrasp) + np.asarray(dq_grasp) * (k / 10))
        record(50)
    lift = np.asarray(wrist_position) + np.array([0.0, 0.0, 0.05])
    rig.wrist.command_pose(lift, wrist_rotation)
    record(1000)
    return {
        "q": np.array(q_log),
        "effort": np.array(tau_log),
        "object_position": np.array(obj_log),
        "pad_resultants": np.array([f.reshape(4, -1, 3).sum(axis=1) for f in frames]),
        "taxel_sum_of_squares": np.array([np.sum(f**2) for f in frames]),
        "last_taxels": frames[-1],
    }


if __name__ == "__main__":
    from tacdexgrasp.sim.rig import SimRig

    # the inputs: a grasp planned on the white box (seed 3), kept from the first reference
    inputs = {k: np.load(REFERENCE)[k] for k in INPUTS}
    rig = SimRig(OBJECT, seed=SEED, wrist_pose=start_pose(inputs))
    out = fixed_command_run(rig, *(inputs[k] for k in INPUTS))
    np.savez_compressed(REFERENCE, **inputs, **out)
    print({k: v.shape for k, v in out.items()})
