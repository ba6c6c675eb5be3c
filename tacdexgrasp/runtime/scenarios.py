"""Transport-stage scenarios: the wrist motion after the grasp and the disturbances.

Times of events are seconds after the lift ends. Every scenario starts with a
gentle lift (slow for the first 4 mm, while the weight moves from the table onto the
fingers, then faster), so that the success window (the motion after it) is what the paper calls
"transported for 5 seconds".
"""

from __future__ import annotations

from dataclasses import dataclass, field

from tacdexgrasp.core import trajectories as tr
from tacdexgrasp.core.trajectories import Pose

LIFT_HEIGHT = 0.10  # [m]
GENTLE_HEIGHT = 0.010  # [m] first, slow part of the lift, while the weight moves onto the fingers
GENTLE_TIME = 2.5  # [s]
LIFT_TIME = 4.0  # [s] the whole lift


@dataclass(frozen=True)
class Event:
    """A disturbance at `time` [s] after the lift ends.

    kind: "add_mass" (value: kg, poured over `duration` [s], at once when 0), "push"
    (value: force (3,) [N] for `duration` [s]), "push_weight" (value: a unit direction (3,);
    the force is the episode's force_scale times the object's true weight along it).
    """

    time: float
    kind: str
    value: object
    duration: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """A named wrist motion after the lift and the events during it."""

    name: str
    description: str
    motion: str
    duration: float
    events: tuple[Event, ...] = field(default_factory=tuple)

    def trajectory(self, grasp_pose: Pose) -> tr.Trajectory:
        """Lift from the grasp pose, then this scenario's motion."""
        p, R = grasp_pose.position, grasp_pose.rotation
        lift = tr.Waypoints(
            [grasp_pose, Pose(p + [0, 0, GENTLE_HEIGHT], R), Pose(p + [0, 0, LIFT_HEIGHT], R)],
            [GENTLE_TIME, LIFT_TIME - GENTLE_TIME],
        )
        top = lift.pose(lift.duration)
        if self.motion == "hold":
            rest: tr.Trajectory = tr.Hold(top, self.duration)
        elif self.motion == "carry":
            rest = tr.transport_path(top, 0.12, self.duration)
        elif self.motion == "shake":
            rest = tr.Sequence(
                [tr.Shake(top, 0.02, 3.0, self.duration - 1.0, axis=(0, 0, 1)), tr.Hold(top, 1.0)]
            )
        elif self.motion == "letters":
            path = tr.letters(top, "AR", size=0.08)
            rest = tr.Sequence([path, tr.Hold(top, max(self.duration - path.duration, 0.1))])
        else:
            raise ValueError(f"unknown motion {self.motion!r}")
        return tr.Sequence([lift, rest])

    @property
    def lift_time(self) -> float:
        return LIFT_TIME

    @property
    def gate_time(self) -> float:
        """[s] after the lift starts, where a gating method may hold the lift (the end of its
        gentle first centimetre, when the weight has moved onto the fingers)."""
        return GENTLE_TIME

    @property
    def total_time(self) -> float:
        """Lift plus motion [s]; for `letters` the motion may run longer than `duration`."""
        return LIFT_TIME + self.duration


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("transport", "lift, then carry the object along a path for 5 s", "carry", 5.0),
        Scenario("lift_hold", "lift and hold still for 5 s", "hold", 5.0),
        Scenario(
            "mass_steps",
            "lift, hold, and pour 30 g in twice (rice into the cup, 0.6 s each)",
            "hold",
            6.0,
            (Event(1.5, "add_mass", 0.03, 0.6), Event(3.5, "add_mass", 0.03, 0.6)),
        ),
        Scenario("shake", "lift, then shake vertically at 3 Hz, +-2 cm for 4 s", "shake", 5.0),
        Scenario("letters", "lift, then trace the letters A and R in the air", "letters", 5.0),
        Scenario(
            "push",
            "lift, hold, and push the object sideways (0.5 N for 0.3 s)",
            "hold",
            5.0,
            (Event(2.0, "push", (0.0, 0.5, 0.0), 0.3),),
        ),
    )
}


DISTURB_DIRECTIONS: dict[str, tuple[float, float, float]] = {
    "+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0), "+y": (0.0, 1.0, 0.0),
    "-y": (0.0, -1.0, 0.0), "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0),
}
"""The six directions of the public simulation protocol's disturbance test."""

DISTURB_TIME = 0.5
"""[s] after the lift at which the disturbing force starts ..."""

DISTURB_DURATION = 2.0
"""[s] ... and how long it acts (the public protocol's 2 s)."""

for _d, _u in DISTURB_DIRECTIONS.items():
    SCENARIOS[f"disturb{_d}"] = Scenario(
        f"disturb{_d}",
        f"lift, hold, and push the object along {_d} with force_scale x its weight for 2 s",
        "hold",
        DISTURB_TIME + DISTURB_DURATION + 1.0,
        (Event(DISTURB_TIME, "push_weight", _u, DISTURB_DURATION),),
    )

DISTURB_SCENARIOS = tuple(f"disturb{d}" for d in DISTURB_DIRECTIONS)
"""The six disturbance scenarios; `disturb` names them all in the bench."""


def disturb_scenario(direction: str) -> str:
    """The scenario name of a disturbance direction ("+x" ... "-z"); ValueError lists them."""
    if direction not in DISTURB_DIRECTIONS:
        raise ValueError(
            f"unknown force direction {direction!r}; valid: {', '.join(DISTURB_DIRECTIONS)}"
        )
    return f"disturb{direction}"


def get_scenario(name: str) -> Scenario:
    """A scenario by name; unknown names list the valid ones."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; valid: {', '.join(SCENARIOS)}") from None
