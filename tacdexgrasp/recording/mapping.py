"""The one table from TickRecord fields to recording entities, and back.

`FIELDS` holds one `Field` per TickRecord field, in dataclass order: the entity (or entities)
it is written to, its codec (how a block of ticks is encoded to Arrow columns, or how its
changes are sent) and how it is decoded again, with the value a tick gets where the entity
lacks it. `Recorder` buffers and writes ticks through this table only, and `Recording.frame`
rebuilds TickRecords through it only. What is drawn but never read back (link frames, force
and normal arrows, friction cones, normal force components, the stage index) is in
`scene.draw_block`.

Units are the TickRecord's (world frame, SI: m, rad, N, kg, s). Precision of a value read
back: Scalars are float64 (exact); poses, points and taxels float32 (about 1e-7 relative);
sim_time is stored in whole nanoseconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import rerun as rr

from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS
from tacdexgrasp.recording import layout as L
from tacdexgrasp.recording.encoding import _col_major


# -- codecs --------------------------------------------------------------------------------------
class Codec:
    """How one TickRecord field is written and read back.

    Dense codecs: `encode(values (n, *shape), block)` adds columns to an `encoding.Block`;
    sparse ones (`sparse = True`): `rows(value, last)` gives the texts to send for one tick
    and `send(stream, index, texts)` sends those of a block. `decode(frames, field)` returns
    the field for every tick of the recording (an array (n, *shape) or a list), taking its
    data from the reader's `_Frames`.
    """

    sparse = False
    dtype = np.float64  # of the recorder's buffer
    atol = 0.0  # absolute error a value may come back with (for values of order 1)

    def entities(self) -> tuple[str, ...]:
        raise NotImplementedError

    def encode(self, values: np.ndarray, block) -> None:
        raise NotImplementedError

    def decode(self, frames, field: Field):
        raise NotImplementedError


@dataclass(frozen=True)
class Timeline(Codec):
    """The field is the index of every row: `sim_time` (duration [ns]) or `tick` (sequence)."""

    timeline: str

    @property
    def atol(self) -> float:
        return 1e-9 if self.timeline == L.TIME else 0.0  # sim_time: whole nanoseconds

    def entities(self) -> tuple[str, ...]:
        return ()

    def encode(self, values, block) -> None:
        block.set_index(self.timeline, values)

    def decode(self, frames, field):
        rec = frames.rec
        return (rec.times if self.timeline == L.TIME else rec.ticks).copy()


@dataclass(frozen=True)
class Part:
    """Flat items `items` of a field's value go to columns column, column + 1, ... of the
    Scalars `entity`."""

    entity: str
    column: int
    items: tuple[int, ...]


@dataclass(frozen=True)
class ScalarColumns(Codec):
    """The value, flattened, spread over columns of Scalars entities (float64, exact); one
    entity may hold columns of several fields (its width: `layout.SERIES_NAMES`)."""

    parts: tuple[Part, ...]

    def entities(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(p.entity for p in self.parts))

    def encode(self, values, block) -> None:
        flat = values.reshape(len(values), -1)
        for p in self.parts:
            block.scalars(p.entity)[:, p.column : p.column + len(p.items)] = flat[:, p.items]

    def decode(self, frames, field):
        size = int(np.prod(field.shape, dtype=int))
        out = np.full((frames.n, size), field.fill, dtype=float)
        for p in self.parts:
            values, present = frames.scalars(p.entity)
            if values.ndim < 2 or values.shape[1] < p.column + len(p.items):
                continue  # a recording from before this column existed: the field's fill
            cols = values[present, p.column : p.column + len(p.items)]
            out[np.ix_(present, p.items)] = cols
        out = out.reshape(frames.n, *field.shape)
        return out > 0.5 if field.kind == "bool" else out


@dataclass(frozen=True)
class Transform(Codec):
    """One part of a Transform3D, one per tick: "translation" (3,) [m] or "rotation" (3, 3)
    (stored column-major as mat3x3); float32."""

    entity: str
    part: str
    atol = 1e-6

    @property
    def component(self) -> str:
        return "Transform3D:translation" if self.part == "translation" else "Transform3D:mat3x3"

    def entities(self) -> tuple[str, ...]:
        return (self.entity,)

    def encode(self, values, block) -> None:
        data = values if self.part == "translation" else _col_major(values)
        block.add(self.entity, self.component, block.enc.vectors(self.component, data, block.ones))

    def decode(self, frames, field):
        ticks, values = frames.one_per_tick(self.entity, self.component)
        if self.part == "rotation":
            values = values.reshape(-1, 3, 3).transpose(0, 2, 1)
        return frames.align(ticks, values.reshape(len(ticks), *field.shape), field.fill)


@dataclass(frozen=True)
class Point(Codec):
    """One Points3D position (3,) [m] per tick; float32."""

    entity: str
    atol = 1e-6

    def entities(self) -> tuple[str, ...]:
        return (self.entity,)

    def encode(self, values, block) -> None:
        c = "Points3D:positions"
        block.add(self.entity, c, block.enc.vectors(c, values, block.ones))

    def decode(self, frames, field):
        ticks, values = frames.one_per_tick(self.entity, "Points3D:positions")
        return frames.align(ticks, values.reshape(len(ticks), *field.shape), field.fill)


@dataclass(frozen=True)
class FingerPoints(Codec):
    """Points3D of the fingers where the bool field `mask` is set, with their finger as class
    id; float32. The other fingers come back as `Field.fill`."""

    entity: str
    mask: str
    atol = 1e-6

    def entities(self) -> tuple[str, ...]:
        return (self.entity,)

    def encode(self, values, block) -> None:
        mask = block.buffers[self.mask] > 0.5
        counts = mask.sum(axis=1).astype(np.int32)
        enc = block.enc
        block.add(
            self.entity,
            "Points3D:positions",
            enc.vectors("Points3D:positions", values[mask], counts),
        )
        block.add(
            self.entity,
            "Points3D:class_ids",
            enc.class_ids("Points3D:class_ids", np.nonzero(mask)[1], counts),
        )

    def decode(self, frames, field):
        return frames.per_finger(self.entity, "Points3D:positions", field.fill)


@dataclass(frozen=True)
class Tensor(Codec):
    """One Tensor per tick [N], dims `layout.TAXEL_DIMS`; stored float32 (`atol`), or float16
    where the recorder was asked for compact taxels (`recorder.COMPACT`: relative error
    <= 2**-11, i.e. <= 0.12 mN below 0.25 N, under the sensor's 1 mN noise); read back as
    float32."""

    entity: str
    dtype = np.float32
    atol = 1e-6

    def entities(self) -> tuple[str, ...]:
        return (self.entity,)

    def encode(self, values, block) -> None:
        block.add(self.entity, "Tensor:data", block.enc.tensors(values, block.taxel_dtype))

    def decode(self, frames, field):
        """(n, *shape) in the stored dtype (float16 stays float16, half the memory of a long
        recording's column; `Field.value` gives each TickRecord float32)."""
        rec = frames.rec
        if rec.has(self.entity, "Tensor:data"):
            col = rec._col(self.entity, "Tensor:data")
            values = col.uniform()
            if values is not None and len(col.ticks):
                values = values[:, 0]
                if np.array_equal(col.ticks, rec.ticks):  # every tick: no aligned copy
                    return values
                dtype = values.dtype if values.dtype == np.float16 else np.float32
                return frames.align(col.ticks, values, field.fill, dtype)
        return np.full((frames.n, *_default_taxel_shape()), field.fill, np.float32)


@dataclass(frozen=True)
class Changes(Codec):
    """A str sent when it differs from the previous tick's (and at the first tick): as a
    StateChange ("state") or a TextLog of `level` ("text"). Read back as the latest change at
    or before each tick ("" before the first)."""

    entity: str
    archetype: str = "state"
    level: str = "DEBUG"
    sparse = True

    def entities(self) -> tuple[str, ...]:
        return (self.entity,)

    def rows(self, value, last) -> list[str]:
        return [str(value)] if value != last else []

    def send(self, stream, index: list, texts: list[str]) -> None:
        if self.archetype == "state":
            columns = rr.StateChange.columns(state=texts)
        else:
            columns = rr.TextLog.columns(text=texts, level=[self.level] * len(texts))
        stream.send_columns(self.entity, index, columns)

    def decode(self, frames, field):
        return frames.latest(self.entity, self.archetype)


@dataclass(frozen=True)
class TextsChanges(Changes):
    """A tuple of str sent as one TextLog of `level`, one str per line, when it differs from
    the previous tick's; the empty tuple as NO_TEXTS. Read back as the latest at or before
    each tick (() before the first)."""

    archetype: str = "text"
    level: str = "WARN"

    def rows(self, value, last) -> list[str]:
        return ["\n".join(value) if value else NO_TEXTS] if value != last else []

    def decode(self, frames, field):
        texts = frames.latest(self.entity, self.archetype)
        return [tuple(t.split("\n")) if t and t != NO_TEXTS else () for t in texts]


NO_TEXTS = "(no fault)"
"""What `TextsChanges` writes for an empty tuple."""


@dataclass(frozen=True)
class Events(Codec):
    """Every str of a tuple, as a TextLog at its tick (level: `event_level`)."""

    entity: str
    sparse = True

    def entities(self) -> tuple[str, ...]:
        return (self.entity,)

    def rows(self, value, last) -> list[str]:
        return [str(text) for text in value]

    def send(self, stream, index: list, texts: list[str]) -> None:
        levels = [event_level(t) for t in texts]
        stream.send_columns(self.entity, index, rr.TextLog.columns(text=texts, level=levels))

    def decode(self, frames, field):
        by_tick: dict[int, list[str]] = {}
        for tick, _, text, _ in frames.rec.texts(self.entity):
            by_tick.setdefault(tick, []).append(text)
        return [tuple(by_tick.get(int(t), ())) for t in frames.rec.ticks]


def event_level(text: str) -> str:
    """TextLog level of an event: WARN for disturbances, INFO for the rest."""
    if text.startswith(("added ", "push ", "friction")):
        return "WARN"
    return "INFO"


def _default_taxel_shape() -> tuple[int, ...]:
    from tacdexgrasp.sim.tactile import TactileConfig

    cfg = TactileConfig()
    return (len(FINGERS), cfg.rows, cfg.cols, 3)


# -- the table -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Field:
    """One TickRecord field: name; codec; kind, the type of its value ("float", "int", "bool",
    "str" or "texts", a tuple of str), an array when `shape` is not () (None: the shape as
    recorded); fill, the value of a tick its entity lacks (an older writer, a cut file)."""

    name: str
    codec: Codec
    kind: str = "float"
    shape: tuple[int, ...] | None = ()
    fill: object = 0.0

    def value(self, column, k: int):
        """The TickRecord value of tick row k from the decoded `column` (arrays are copies)."""
        v = column[k]
        if self.kind == "texts":
            return tuple(v)
        if self.kind == "str":
            return str(v)
        if self.shape == ():
            return {"float": float, "int": int, "bool": bool}[self.kind](v)
        if v.dtype == np.float16:  # compact taxels: float32 in the TickRecord
            return v.astype(np.float32)
        return np.array(v)


def _one(entity: str, column: int = 0) -> ScalarColumns:
    """A scalar in column `column` of `entity`."""
    return ScalarColumns((Part(entity, column, (0,)),))


def _vector(entity: str, width: int) -> ScalarColumns:
    return ScalarColumns((Part(entity, 0, tuple(range(width))),))


def _per_finger(entity_of, width: int = 1, column: int = 0) -> ScalarColumns:
    """A (4,) or (4, width) array: finger k's row to `entity_of(finger)` from `column`."""
    return ScalarColumns(
        tuple(
            Part(entity_of(f), column, tuple(range(k * width, (k + 1) * width)))
            for k, f in enumerate(FINGERS)
        )
    )


def _joints(entity_of) -> ScalarColumns:
    """A (16,) joint array: each finger's joints (`FINGER_JOINTS`) to `entity_of(finger)`."""
    return ScalarColumns(tuple(Part(entity_of(f), 0, FINGER_JOINTS[f]) for f in FINGERS))


NAN = float("nan")

FIELDS: tuple[Field, ...] = (
    Field("time", Timeline(L.TIME)),
    Field("tick", Timeline(L.TICK), kind="int"),
    Field("stage", Changes(L.STAGE), kind="str", fill=""),
    Field("method", Changes(L.METHOD), kind="str", fill=""),
    Field("q", _joints(L.joints_q), shape=(16,), fill=NAN),
    Field("q_target", _joints(L.joints_q_target), shape=(16,), fill=NAN),
    Field("wrist_position", Transform(L.HAND, "translation"), shape=(3,)),
    Field("wrist_rotation", Transform(L.HAND, "rotation"), shape=(3, 3)),
    Field("wrist_target", Point(L.WRIST_TARGET), shape=(3,)),
    Field("object_position", Transform(L.OBJECT, "translation"), shape=(3,)),
    Field("object_rotation", Transform(L.OBJECT, "rotation"), shape=(3, 3)),
    Field("in_contact", _per_finger(L.contact_flags, column=0), kind="bool", shape=(4,)),
    Field("contact_points", FingerPoints(L.CONTACTS, mask="in_contact"), shape=(4, 3)),
    Field("normals", _per_finger(L.contact_normal, 3), shape=(4, 3)),
    Field("measured_forces", _per_finger(L.force_measured, 3), shape=(4, 3)),
    Field("target_forces", _per_finger(L.force_target, 3), shape=(4, 3)),
    Field("has_target", _per_finger(L.contact_flags, column=1), kind="bool", shape=(4,)),
    Field("force_ratio", _per_finger(L.force_ratio), shape=(4,), fill=NAN),
    Field("at_limit", _per_finger(L.contact_flags, column=2), kind="bool", shape=(4,)),
    Field("taxels", Tensor(L.TAXELS), shape=None),
    Field("mu_est", _one(L.MU, 0), fill=NAN),
    Field("mass_est", _one(L.MASS, 0), fill=NAN),
    Field("gravity_est", _vector(L.GRAVITY_EST, 3), shape=(3,)),
    Field("mu_true", _one(L.MU, 1), fill=NAN),
    Field("mass_true", _one(L.MASS, 1), fill=NAN),
    Field("solver_status", Changes(L.SOLVER_STATUS), kind="str", fill=""),
    Field("solve_time_s", _one(L.SOLVER_TIME, 0)),
    Field("tick_time_s", _one(L.SOLVER_TIME, 1)),
    Field("held", _one(L.SOLVER_HELD), kind="bool"),
    Field("note", Changes(L.SOLVER_NOTE, archetype="text"), kind="str", fill=""),
    Field("events", Events(L.EVENTS), kind="texts", fill=()),
    Field("faults", TextsChanges(L.FAULTS), kind="texts", fill=()),
    Field("wrist_acceleration", _vector(L.WRIST_ACCELERATION, 3), shape=(3,), fill=NAN),
    Field("control_stage", Changes(L.CONTROL_STAGE), kind="str", fill=""),
    Field("controller_params", Changes(L.PARAMS_LOG, archetype="text"), kind="str", fill=""),
    Field("force_ratio_true", _per_finger(L.force_ratio, column=1), shape=(4,), fill=NAN),
    Field("slipping", _per_finger(L.contact_flags, column=3), kind="bool", shape=(4,)),
)
"""Every TickRecord field, in dataclass order (see the module doc)."""

DENSE: tuple[Field, ...] = tuple(f for f in FIELDS if not f.codec.sparse)
SPARSE: tuple[Field, ...] = tuple(f for f in FIELDS if f.codec.sparse)

READ_BACK: tuple[str, ...] = (
    *dict.fromkeys(e for f in FIELDS for e in f.codec.entities()),
    L.OBJECT_SURFACE,
)
"""Every entity a reader of TickRecords needs (and the deformable object's surface): what
`read_recording(path, entities=READ_BACK)` reads, leaving out what is only drawn."""
