"""Methods by name: each a composition of blocks, so that a run picks its method with a string.

| method      | closing        | estimator  | allocator        | tracker          |
|-------------|----------------|------------|------------------|------------------|
| robust      | contact        | robust     | robust cone      | squeeze PID      |
| tacdexgrasp | contact        | tactile    | cone (SOCP)      | force PID        |
| no-pid      | contact        | tactile    | cone (SOCP)      | open loop        |
| no-socp     | contact        | tactile    | heuristic split  | force PID        |
| cop         | contact        | none       | slip grip (COP)  | force PID        |
| bodex       | squeeze pose   | none       | none             | none (hold pose) |
"""

from __future__ import annotations

from tacdexgrasp.control.blocks import BlindEstimator
from tacdexgrasp.control.bodex import SqueezeClosing
from tacdexgrasp.control.closing import ContactClosing
from tacdexgrasp.control.cone_allocation import ConeAllocation
from tacdexgrasp.control.cop import SlipGrip
from tacdexgrasp.control.estimators import GraspEstimator
from tacdexgrasp.control.heuristic_split import HeuristicSplit
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.robust_allocation import RobustAllocation
from tacdexgrasp.control.robust_estimator import RobustEstimator
from tacdexgrasp.control.tacdexgrasp_method import Composition, GraspMethod
from tacdexgrasp.control.trackers import OpenLoopTracker, PidTracker


def contact_closing(p: ControllerParams, lower, upper, q_pregrasp, dq_grasp, fingers):
    c = p.closing
    return ContactClosing(q_pregrasp, dq_grasp, fingers, c.n1, c.closing_overshoot, lower, upper)


def squeeze_closing(p: ControllerParams, lower, upper, q_pregrasp, dq_grasp, fingers):
    c = p.closing
    return SqueezeClosing(q_pregrasp, dq_grasp, fingers, c.n1, c.squeeze_eta, lower, upper)


def tactile_estimator(p: ControllerParams, lower, upper):
    return GraspEstimator.from_params(p.estimator)


def blind_estimator(p: ControllerParams, lower, upper):
    return BlindEstimator()


def robust_estimator(p: ControllerParams, lower, upper):
    return RobustEstimator(p.estimator, p.robust)


def robust_allocation(p: ControllerParams, lower, upper):
    return RobustAllocation(p.allocator, p.robust)


def cone_allocation(p: ControllerParams, lower, upper):
    return ConeAllocation(p.allocator)


def heuristic_split(p: ControllerParams, lower, upper):
    return HeuristicSplit(p.allocator)


def slip_grip(p: ControllerParams, lower, upper):
    return SlipGrip(p.slip_grip, p.allocator.gamma_up, p.contact_threshold)


def pid_tracker(p: ControllerParams, lower, upper):
    return PidTracker(p.tracker, lower, upper)


def squeeze_pid_tracker(p: ControllerParams, lower, upper):
    return PidTracker(p.tracker, lower, upper, internal_only=p.robust.track_squeeze_only)


def open_loop_tracker(p: ControllerParams, lower, upper):
    return OpenLoopTracker(p.tracker, lower, upper)


_PAPER_READS = {"estimator": ("estimator",), "allocator": ("allocator",), "tracker": ("tracker",)}

COMPOSITIONS: dict[str, Composition] = {
    "robust": Composition(
        "robust", contact_closing, robust_estimator, robust_allocation, squeeze_pid_tracker,
        {"estimator": ("estimator", "robust"), "allocator": ("allocator", "robust"),
         "tracker": ("tracker", "robust")},
        gates_lift=True,
        probes_com=True,
    ),
    "tacdexgrasp": Composition(
        "tacdexgrasp", contact_closing, tactile_estimator, cone_allocation, pid_tracker,
        _PAPER_READS,
    ),
    "cop": Composition(
        "cop", contact_closing, blind_estimator, slip_grip, pid_tracker,
        {"estimator": (), "allocator": ("slip_grip", "allocator", "contact_threshold"),
         "tracker": ("tracker",)},
    ),
    "bodex": Composition(
        "bodex", squeeze_closing, blind_estimator, None, None,
        {"estimator": (), "allocator": (), "tracker": ()},
    ),
    "no-pid": Composition(
        "no-pid", contact_closing, tactile_estimator, cone_allocation, open_loop_tracker,
        _PAPER_READS,
    ),
    "no-socp": Composition(
        "no-socp", contact_closing, tactile_estimator, heuristic_split, pid_tracker,
        _PAPER_READS,
    ),
}
"""Method name -> its blocks."""

METHODS = tuple(COMPOSITIONS)
"""Valid method names."""

PAPER_ORDER = ("cop", "bodex", "no-pid", "no-socp", "tacdexgrasp")
"""The paper's table order: COP, BODex, w/o PID, w/o SOCP, ours."""

DEFAULT_METHOD = "robust"
"""The method runs, the bench's first column and the console use unless told otherwise."""

BENCH_ORDER = (DEFAULT_METHOD, *PAPER_ORDER)
"""The bench's columns: the improved method first, then the paper's table."""


def make_method(name: str, params: ControllerParams, lower, upper) -> GraspMethod:
    """Build a method by name; unknown names list the valid ones."""
    try:
        composition = COMPOSITIONS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; valid methods: {', '.join(METHODS)}") from None
    return GraspMethod(composition, params, lower, upper)
