"""Build an object in code and a method from blocks, and run an episode with them.

    python3 examples/custom_object_and_method.py [--scenario lift_hold] [--seed 0]

The object is an `ObjectSpec` (SI units; the same fields as an object file, docs/usage.md).
The method is a `Composition`: a block class for each stage, each building itself from the
parameters (`build(params, lower, upper)`, lower and upper the joint limits) and naming the
parameter blocks it reads (`reads`: a live change of those rebuilds it). Here the improved
method's estimator (robust mu~ and G~) is combined with the paper's cone program and force
PID; registering it under a name makes it a method like the built-in ones
(`EpisodeConfig(method=...)`).
"""

from __future__ import annotations

import argparse

from tacdexgrasp.control import registry
from tacdexgrasp.control.closing import ContactClosing
from tacdexgrasp.control.cone_allocation import ConeAllocation
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.robust_estimator import RobustEstimator
from tacdexgrasp.control.tacdexgrasp_method import Composition
from tacdexgrasp.control.trackers import PidTracker
from tacdexgrasp.episode import Episode, EpisodeConfig
from tacdexgrasp.objects import ObjectSpec

MUG = ObjectSpec(
    name="mug",
    category="rigid",
    shape="cylinder",
    size=(0.035, 0.09),  # radius, length [m]
    axis="z",  # standing
    mass=0.12,  # [kg]
    friction=0.7,
    com_offset=(0.0, 0.0, -0.01),  # [m], a heavier base
    color=(0.85, 0.3, 0.2, 1.0),
)

ROBUST_ESTIMATE_PAPER_ALLOCATION = Composition(
    name="robust-estimate",
    closing=ContactClosing,
    estimator=RobustEstimator,
    allocator=ConeAllocation,
    tracker=PidTracker,
)


def register(composition: Composition) -> str:
    """Make `composition` a method by its name (`registry.make_method` finds it)."""
    registry.COMPOSITIONS[composition.name] = composition
    return composition.name


def _ratio(value) -> str:
    return "-" if value is None or value != value else f"{value:.2f}"  # None / NaN: no frame


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="lift_hold")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    method = register(ROBUST_ESTIMATE_PAPER_ALLOCATION)
    params = ControllerParams().with_changes(beta1=0.1)  # any field, flat or by block
    config = EpisodeConfig(object=MUG, method=method, scenario=args.scenario, seed=args.seed,
                           params=params)
    episode = Episode(config)
    print(f"method {episode.method.name}: estimator {type(episode.method.estimator).__name__}, "
          f"allocator {type(episode.method.allocator).__name__}")
    result = episode.run()
    print(f"{MUG.display_name} ({MUG.mass * 1000:.0f} g), {args.scenario}: success "
          f"{result.success}, F_max/G {result.f_max_over_g:.2f}, "
          f"mu~/mu {_ratio(result.mu_est_over_mu)}, G~/G {_ratio(result.g_est_over_g)}")



if __name__ == "__main__":
    main()
