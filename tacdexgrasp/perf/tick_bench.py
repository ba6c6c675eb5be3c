"""Latency of one full controller tick: kinematics, contacts, estimation, SOCP, PID.

The tick runs on synthetic tactile frames of a four-finger grasp (each pad pressed with a
slowly varying force), so that only the controller is timed; `run_tick_bench` times the
improved method (`robust`) and the paper's (`tacdexgrasp`) on the same frames.
"""

from __future__ import annotations

import time

import numpy as np

from tacdexgrasp.control.method import Observation
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.registry import make_method
from tacdexgrasp.control.tactile_contacts import contacts_from_frame
from tacdexgrasp.core.types import FINGERS, JointState, PadReading, TactileFrame, WristState
from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS
from tacdexgrasp.sim.tactile import TactileConfig

GRASP_Q = {"index": (0.0, 0.9, 0.5, 0.4), "middle": (0.0, 0.9, 0.5, 0.4),
           "ring": (0.0, 0.9, 0.5, 0.4), "thumb": (1.3, 0.6, 0.3, 0.3)}

TICK_METHODS = ("robust", "tacdexgrasp")
"""The methods `run_tick_bench` times: the improved one, then the paper's."""

WARMUP = 100
"""Ticks left out of the percentiles (caches, the solver's first build)."""


def _frame(k: int, rng, positions) -> TactileFrame:
    pads = {}
    for f in FINGERS:
        taxels = np.zeros((*positions.shape[:2], 3))
        fn = 0.8 + 0.2 * np.sin(0.1 * k)
        taxels[4:6, 4:6] = [0.05, 0.1, -fn / 4]
        taxels += rng.normal(0.0, 0.002, taxels.shape)
        pads[f] = PadReading(f, taxels, positions, np.array([0.0, 0.0, 1.0]))
    return TactileFrame(k / 30.0, k, pads)


def grasp_q() -> np.ndarray:
    """(16,) [rad] the synthetic grasp's joint angles (GRASP_Q in LEAP order)."""
    q = np.zeros(16)
    for f, vals in GRASP_Q.items():
        q[list(FINGER_JOINTS[f])] = vals
    return q


def synthetic_frames(n_ticks: int, seed: int = 0) -> list[TactileFrame]:
    """`n_ticks` tactile frames of the synthetic four-finger grasp (module doc)."""
    rng = np.random.default_rng(seed)
    positions = TactileConfig().taxel_positions()
    return [_frame(k, rng, positions) for k in range(n_ticks)]


def run_ticks(method_name: str, frames, kin: HandKinematics | None = None):
    """Run `frames` through a fresh `method_name` (one full tick each: kinematics, contacts,
    the method's transport step); return (tick wall times [s], the TickReports)."""
    kin = HandKinematics() if kin is None else kin
    q = grasp_q()
    method = make_method(method_name, ControllerParams(), kin.lower, kin.upper)
    method.begin(q, np.zeros(16), FINGERS)
    wrist = WristState(0.0, np.array([0.0, 0.0, 0.2]), np.eye(3))
    zeros = np.zeros(16)
    ticks, reports = [], []
    for k, frame in enumerate(frames):
        t0 = time.perf_counter()
        kin.update(q)
        contacts = contacts_from_frame(frame, kin, wrist)
        joints = JointState(frame.stamp, q, zeros, zeros)
        report = method.transport_step(Observation(frame, joints, wrist, contacts))
        ticks.append(time.perf_counter() - t0)
        reports.append(report)
        if k == 0 and len(contacts) != 4:
            raise RuntimeError("tick benchmark expects four contacts")
    return ticks, reports


def run_tick_bench(n_ticks: int = 3000, seed: int = 0, methods=TICK_METHODS) -> dict:
    """p50/p99 [ms] of a full tick and the SOCP solve's p50 [ms], per method in `methods`
    (keys `tick_<method>_p50_ms`, `tick_<method>_p99_ms`, `tick_<method>_solve_p50_ms`), all
    on the same frames, each after WARMUP ticks."""
    if n_ticks <= WARMUP:
        raise ValueError(f"n_ticks must be > {WARMUP}, got {n_ticks}")
    frames = synthetic_frames(n_ticks, seed)
    kin = HandKinematics()
    out: dict = {"tick_ticks": n_ticks - WARMUP}
    for name in methods:
        ticks, reports = run_ticks(name, frames, kin)
        ticks_ms = np.array(ticks[WARMUP:]) * 1e3
        solves_ms = np.array([r.solve_time_s for r in reports[WARMUP:]]) * 1e3
        out[f"tick_{name}_p50_ms"] = float(np.percentile(ticks_ms, 50))
        out[f"tick_{name}_p99_ms"] = float(np.percentile(ticks_ms, 99))
        out[f"tick_{name}_solve_p50_ms"] = float(np.percentile(solves_ms, 50))
    return out


if __name__ == "__main__":
    for key, value in run_tick_bench().items():
        print(f"{key:>32}: {value:.4g}" if isinstance(value, float) else f"{key:>32}: {value}")
