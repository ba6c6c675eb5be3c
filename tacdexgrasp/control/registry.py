"""Methods by name: each a composition of blocks, so that a run picks its method with a string.

| method      | closing        | estimator  | allocator        | tracker          |
|-------------|----------------|------------|------------------|------------------|
| robust      | contact        | robust     | robust cone      | squeeze PID      |
| tacdexgrasp | contact        | tactile    | cone (SOCP)      | force PID        |
| no-pid      | contact        | tactile    | cone (SOCP)      | open loop        |
| no-socp     | contact        | tactile    | heuristic split  | force PID        |
| cop         | contact        | none       | slip grip (COP)  | force PID        |
| bodex       | squeeze pose   | none       | none             | none (hold pose) |

Each block class builds itself from the parameters and names the parameter blocks it reads
(`blocks`: `build`, `reads`), so a composition is its classes.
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
from tacdexgrasp.control.trackers import OpenLoopTracker, PidTracker, SqueezePidTracker

COMPOSITIONS: dict[str, Composition] = {
    "robust": Composition(
        "robust", ContactClosing, RobustEstimator, RobustAllocation, SqueezePidTracker,
        gates_lift=True,
        probes_com=True,
        presses_friction=True,
    ),
    "tacdexgrasp": Composition(
        "tacdexgrasp", ContactClosing, GraspEstimator, ConeAllocation, PidTracker
    ),
    "cop": Composition("cop", ContactClosing, BlindEstimator, SlipGrip, PidTracker),
    "bodex": Composition("bodex", SqueezeClosing, BlindEstimator, None, None),
    "no-pid": Composition("no-pid", ContactClosing, GraspEstimator, ConeAllocation,
                          OpenLoopTracker),
    "no-socp": Composition("no-socp", ContactClosing, GraspEstimator, HeuristicSplit,
                           PidTracker),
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
