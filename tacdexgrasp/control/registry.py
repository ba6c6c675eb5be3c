"""Methods by name, so that a run picks its method with a string."""

from __future__ import annotations

from tacdexgrasp.control.bodex import BODex
from tacdexgrasp.control.cop import COP
from tacdexgrasp.control.method import GraspMethod
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.tacdexgrasp_method import NoPid, NoSocp, TacDexGrasp

METHODS: dict[str, type[GraspMethod]] = {
    "tacdexgrasp": TacDexGrasp,
    "cop": COP,
    "bodex": BODex,
    "no-pid": NoPid,
    "no-socp": NoSocp,
}
"""Method name -> class, in the paper's table order is COP, BODex, w/o PID, w/o SOCP, ours."""

PAPER_ORDER = ("cop", "bodex", "no-pid", "no-socp", "tacdexgrasp")


def make_method(name: str, params: ControllerParams, lower, upper) -> GraspMethod:
    """Instantiate a method by name; unknown names list the valid ones."""
    try:
        cls = METHODS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; valid methods: {', '.join(METHODS)}") from None
    return cls(params, lower, upper)
