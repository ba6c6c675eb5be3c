"""The fixed entity layout of a TacDexGrasp recording (.rrd, Rerun 0.41), and its blueprint.

Every per-tick entity carries two timelines: ``sim_time`` (duration, simulation time [s])
and ``tick`` (sequence, `TickRecord.tick`). World frame, SI units, fingers in
`types.FINGERS` order (thumb, index, middle, ring); "class id" below is that index.
Which TickRecord field is written where, and how it is read back: `mapping.FIELDS`; the
entities marked "drawn" are derived for the viewer and never read back.

Layout version 2 records the contact normals as data (contacts/<finger>/normal) and the
method per tick; the reader refuses version 1 files, whose normals were only drawn. Version 3
adds world/object_surface, the true surface of a deformable object (written with
`Recorder.log_surface`, e.g. by the console); version 2 files read as before, without it.
Version 4 (this one) adds the rest of what the controller observed, so that a what-if replay
(`tacdexgrasp.whatif`) can rerun its estimator and allocator blocks on a recording:
wrist/acceleration, stage/controller and log/params. Versions 2 and 3 read as
before, without them (NaN acceleration, "" stage and parameters); the what-if replay refuses
them, naming what is missing.

========================= =============== ==========================================================
Entity                    Archetype       Content (per tick unless marked)
========================= =============== ==========================================================
world                     ViewCoordinates static: right-handed, z up; AnnotationContext:
                          AnnotationCtx.  class id -> finger name and colour
world/table               Boxes3D         static: table top (z = 0)
world/hand                Transform3D     measured wrist (palm frame) pose in the world
world/hand/<link>         Transform3D     drawn: link frame in the palm frame (URDF via
                                          Pinocchio, from q); every `link_every` ticks
world/hand/<link>/visual  Boxes3D         static: the URDF visual of the link
world/wrist_target        Points3D        commanded wrist position [m]
world/object              Transform3D     true object pose (object frame = bbox centre)
world/object/shape        Boxes3D/...     static: the object's shape
world/object_surface      Mesh3D          deformable objects: the true surface's vertices
                                          [m] (world, float32), at the ticks logged;
                                          triangle indices with the first of them
world/contacts            Points3D        contact points of fingers in contact [m], class ids
world/contacts/normals    Arrows3D        drawn: unit inward normals times NORMAL_LENGTH [m]
world/forces/measured     Arrows3D        drawn: measured force times ARROW_SCALE [m/N],
                                          ending at the contact point (the finger pushes)
world/forces/target       Arrows3D        drawn: target force, the same way
world/friction_cones      LineStrips3D    drawn: cone of half-angle atan(mu~) around each
                                          normal, apex at the contact, opening outwards
tactile/taxels            Tensor          (4, rows, cols, 3) float32 [N], sensor frames
joints/<finger>/q         Scalars (4)     measured joint angles [rad], named by joint
joints/<finger>/q_target  Scalars (4)     joint targets sent [rad]
forces/target/<finger>    Scalars (3)     target force, world x y z [N]
forces/measured/<finger>  Scalars (3)     measured force, world x y z [N]
forces/normal/<finger>    Scalars (2)     drawn: target, measured normal components f . n [N]
forces/ratio/<finger>     Scalars (1)     |f_t| / (mu~ f_n) (NaN out of contact)
contacts/<finger>         Scalars (3)     in_contact, has_target, at_limit (0 / 1)
contacts/<finger>/normal  Scalars (3)     unit inward contact normal, world x y z (every
                                          finger, as the TickRecord has it)
estimates/mu              Scalars (2)     mu~, mu (truth)
estimates/mass            Scalars (2)     mass~, mass (truth) [kg]
estimates/gravity         Scalars (3)     G~, world x y z [N]
solver/time               Scalars (2)     solve time, controller tick time [s] (wall)
solver/held               Scalars (1)     the method held its last targets (0 / 1)
solver/status             StateChange     solver status, when it changes
solver/note               TextLog         the method's note, when it changes
stage                     StateChange     stage name, when it changes (StateConfiguration
                                          static: every stage name)
stage/index               Scalars (1)     drawn: index of the stage in the `stages` property
                                          (its rows are the ticks the reader lists)
method                    StateChange     the method's name, when it changes
log/events                TextLog         `TickRecord.events`: stage changes (INFO),
                                          disturbances (WARN), operator commands (INFO)
log/faults                TextLog         `TickRecord.faults` when they change (WARN): the
                                          active faults, one per line ("(no fault)": none)
wrist/acceleration        Scalars (3)     the hand's linear acceleration the controller saw
                                          (gravity excluded), world x y z [m/s^2] (v4)
stage/controller          StateChange     the stage whose logic the controller ran on the
                                          tick's frame, when it changes ("": no good new
                                          frame reached it) (v4)
log/params                TextLog         the controller parameters in effect, nested JSON
                                          (ControllerParams.to_dict), when they change (v4)
========================= =============== ==========================================================

Recording properties (static, `rr.send_property`; each a column per recording):
``layout`` (layout_name, layout_version, stages, fingers, joints, links, flush_every,
flush_interval, link_every, taxel_dtype), ``episode`` (object, method, scenario, seed, vary_object,
software_version, started, external_grasp), ``params`` (ControllerParams.flat()), and,
written by `Recorder.finish` / `close`, ``outcome`` (EpisodeResult.summary(), non-scalars as
JSON, plus status "finished" | "closed" | "interrupted" | "error", and error).

Precision: Scalars are float64 (joint angles, forces, normals: what the what-if replay
reads, exact); poses, points and arrows float32 (about 1e-7 relative, i.e. < 0.1 um here);
taxels float32, or float16 in compact recordings (the console's, `recorder.COMPACT`:
relative 2**-11, under the sensor's 1 mN noise below 2 N; property taxel_dtype). The link
frames, drawn for Rerun's viewer only, follow from q (the replay recomputes them); compact
recordings log them every fifth tick.

Size: a clean close merges each entity's per-block chunks into a few large ones
(`compact`), losslessly; a killed writer's file keeps its blocks (every one readable).
"""

from __future__ import annotations

from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS, JOINT_NAMES

LAYOUT_NAME = "tacdexgrasp"
LAYOUT_VERSION = 4
APPLICATION_ID = "tacdexgrasp"

TIME = "sim_time"
"""Duration timeline: simulation time [s]."""
TICK = "tick"
"""Sequence timeline: controller tick counter."""

PROP_LAYOUT = "layout"
PROP_EPISODE = "episode"
PROP_PARAMS = "params"
PROP_OUTCOME = "outcome"

WORLD = "world"
TABLE = "world/table"
HAND = "world/hand"
WRIST_TARGET = "world/wrist_target"
OBJECT = "world/object"
OBJECT_SHAPE = "world/object/shape"
OBJECT_SURFACE = "world/object_surface"
CONTACTS = "world/contacts"
NORMALS = "world/contacts/normals"
ARROWS_MEASURED = "world/forces/measured"
ARROWS_TARGET = "world/forces/target"
CONES = "world/friction_cones"
TAXELS = "tactile/taxels"
MU = "estimates/mu"
MASS = "estimates/mass"
GRAVITY_EST = "estimates/gravity"
SOLVER_TIME = "solver/time"
SOLVER_HELD = "solver/held"
SOLVER_STATUS = "solver/status"
SOLVER_NOTE = "solver/note"
STAGE = "stage"
STAGE_INDEX = "stage/index"
EVENTS = "log/events"
FAULTS = "log/faults"
METHOD = "method"
WRIST_ACCELERATION = "wrist/acceleration"
CONTROL_STAGE = "stage/controller"
PARAMS_LOG = "log/params"

NORMAL_LENGTH = 0.015
"""Drawn length of a contact normal [m]."""
ARROW_SCALE = 0.02
"""Drawn length of a force arrow per newton [m/N]."""
CONE_HEIGHT = 0.03
"""Drawn height of a friction cone [m]."""
CONE_SEGMENTS = 16
"""Segments of a friction cone's rim."""

TAXEL_DIMS = ("finger", "row", "col", "xyz")
FINGER_COLORS = {
    "thumb": (230, 85, 13),
    "index": (49, 130, 189),
    "middle": (49, 163, 84),
    "ring": (117, 107, 177),
}


def link_path(link: str) -> str:
    """Entity of a hand link's frame."""
    return f"{HAND}/{link}"


def joints_q(finger: str) -> str:
    return f"joints/{finger}/q"


def joints_q_target(finger: str) -> str:
    return f"joints/{finger}/q_target"


def contact_normal(finger: str) -> str:
    """Scalars entity of a finger's unit inward contact normal (world x y z)."""
    return f"contacts/{finger}/normal"


def force_target(finger: str) -> str:
    return f"forces/target/{finger}"


def force_measured(finger: str) -> str:
    return f"forces/measured/{finger}"


def force_normal(finger: str) -> str:
    return f"forces/normal/{finger}"


def force_ratio(finger: str) -> str:
    return f"forces/ratio/{finger}"


def contact_flags(finger: str) -> str:
    return f"contacts/{finger}"


def finger_joint_names(finger: str) -> list[str]:
    """Names of `finger`'s joints, in the order of its joints/<finger>/q series."""
    return [JOINT_NAMES[i] for i in FINGER_JOINTS[finger]]


SERIES_NAMES: dict[str, list[str]] = {
    **{joints_q(f): finger_joint_names(f) for f in FINGERS},
    **{joints_q_target(f): [f"{n} target" for n in finger_joint_names(f)] for f in FINGERS},
    **{force_target(f): ["x", "y", "z"] for f in FINGERS},
    **{force_measured(f): ["x", "y", "z"] for f in FINGERS},
    **{force_normal(f): ["target", "measured"] for f in FINGERS},
    **{force_ratio(f): ["|f_t| / (mu~ f_n) estimate", "|f_t| / (mu f_n) truth"]
       for f in FINGERS},
    **{contact_flags(f): ["in contact", "has target", "at limit", "slips"] for f in FINGERS},
    **{contact_normal(f): ["n x", "n y", "n z"] for f in FINGERS},
    MU: ["mu~", "mu"],
    MASS: ["mass~ [kg]", "mass [kg]"],
    GRAVITY_EST: ["x", "y", "z"],
    SOLVER_TIME: ["solve [s]", "tick [s]"],
    SOLVER_HELD: ["held"],
    STAGE_INDEX: ["stage"],
    WRIST_ACCELERATION: ["x", "y", "z"],
}
"""Every Scalars entity and the names of its series (its width)."""


def blueprint():
    """The viewer layout: 3D scene, per-finger forces and joints, estimates, solver, logs."""
    import rerun.blueprint as rrb

    def finger_views(kind: str) -> list:
        views = []
        for f in FINGERS:
            if kind == "forces":
                contents = [force_normal(f)]
                name = f"{f}: normal force [N]"
            else:
                contents = [joints_q(f), joints_q_target(f)]
                name = f"{f}: joints [rad]"
            views.append(rrb.TimeSeriesView(origin="/", contents=contents, name=name))
        return views

    scene = rrb.Spatial3DView(origin=WORLD, name="Scene")
    left = rrb.Vertical(
        scene,
        rrb.Tabs(
            rrb.TextLogView(origin="/", contents=[EVENTS, FAULTS, SOLVER_NOTE], name="Events"),
            rrb.TensorView(origin=TAXELS, name="Taxels"),
            rrb.StateTimelineView(origin="/", contents=[STAGE, SOLVER_STATUS], name="Stages"),
        ),
        row_shares=[3, 1],
    )
    right = rrb.Vertical(
        rrb.Tabs(
            rrb.Grid(*finger_views("forces"), grid_columns=2, name="Forces"),
            rrb.Grid(*finger_views("joints"), grid_columns=2, name="Joints"),
            rrb.TimeSeriesView(origin="/", contents=["forces/ratio/**"], name="Cone usage"),
        ),
        rrb.Horizontal(
            rrb.TimeSeriesView(origin="/", contents=[MU], name="mu~ vs mu"),
            rrb.TimeSeriesView(origin="/", contents=[MASS], name="mass~ vs mass [kg]"),
        ),
        rrb.Horizontal(
            rrb.TimeSeriesView(origin="/", contents=[SOLVER_TIME], name="Solver / tick time [s]"),
            rrb.TimeSeriesView(origin="/", contents=[STAGE_INDEX], name="Stage"),
        ),
        row_shares=[3, 1, 1],
    )
    return rrb.Blueprint(rrb.Horizontal(left, right, column_shares=[3, 2]))
