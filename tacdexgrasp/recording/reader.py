"""Read a TacDexGrasp recording (.rrd) back: per-tick signals as numpy arrays, or TickRecords.

    recording = read_recording("recordings/20250101-120000_white_box_tacdexgrasp.rrd")
    ticks, f = recording.series("forces/target/thumb")   # (n,), (n, 3) [N]
    record = recording.frame(time=4.2)                    # a TickRecord, for replay

Uses `rerun.chunk.RrdReader` only (no extra packages). A file whose writer was killed has no
end marker and may end inside a message: by default it is read up to its last complete
message and `Recording.complete` is False with `problem` saying why; `strict=True` raises
instead. Empty, foreign and hopelessly truncated files raise `RecordingError`, and so do
files of layout version 1 (before the contact normals were recorded as data; see `layout`).
Which entity gives which TickRecord field: `mapping.FIELDS`; a deformable object's surface,
when it was logged: `Recording.surfaces()`. A reader that needs a few signals reads only
their entities (`read_recording(path, entities=...)`, e.g. the what-if replay) and decodes
only the fields it uses (`Recording.fields(names)`). A long recording replays through
`Recording.records()` (TickRecords built on access, from `mapping.READ_BACK` entities)
rather than `frames()` (all of them at once).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.recording import layout as L
from tacdexgrasp.recording.mapping import FIELDS
from tacdexgrasp.recording.rrd_file import Column, RecordingError, read_chunks, scan_framing
from tacdexgrasp.runtime.tick_record import TickRecord

MIN_LAYOUT_VERSION = 2
"""Oldest layout read: version 1 drew the contact normals as arrows only."""


@dataclass(frozen=True)
class Recording:
    """A recording read back (see module doc).

    path; properties: {name: {field: value}} (layout, episode, params, outcome);
    ticks (n,) every recorded tick, times (n,) [s]; complete: the writer closed the file;
    problem: "" or why the file is incomplete.
    """

    path: Path
    properties: dict
    ticks: np.ndarray
    times: np.ndarray
    complete: bool
    problem: str
    _columns: dict = field(repr=False, default_factory=dict)
    _cache: dict = field(repr=False, default_factory=dict, compare=False)

    # -- metadata ---------------------------------------------------------------------------------
    @property
    def episode(self) -> dict:
        return self.properties.get(L.PROP_EPISODE, {})

    @property
    def params(self) -> dict:
        return self.properties.get(L.PROP_PARAMS, {})

    @property
    def outcome(self) -> dict | None:
        """EpisodeResult.summary() plus status, or None when the writer never closed."""
        return self.properties.get(L.PROP_OUTCOME)

    @property
    def entities(self) -> list[str]:
        """Entity paths with per-tick data (without the leading '/')."""
        return sorted({e for e, _ in self._columns})

    @property
    def duration(self) -> float:
        """Recorded simulation time span [s]."""
        return float(self.times[-1] - self.times[0]) if len(self.times) else 0.0

    def __len__(self) -> int:
        return len(self.ticks)

    # -- raw access -------------------------------------------------------------------------------
    def column(self, entity: str, component: str) -> tuple[np.ndarray, list]:
        """(ticks (n,), per-row values) of one component, e.g. ("world/contacts",
        "Points3D:positions"); rows are numpy arrays (strings: lists)."""
        key = (entity.strip("/"), component)
        if key not in self._columns:
            have = sorted(c for e, c in self._columns if e == key[0])
            hint = f"; it has {have}" if have else f"; entities: {self.entities}"
            raise KeyError(f"{self.path.name}: no {component!r} on {entity!r}{hint}")
        col = self._columns[key]
        return col.ticks, col.rows

    def has(self, entity: str, component: str = "Scalars:scalars") -> bool:
        return (entity.strip("/"), component) in self._columns

    # -- typed access -----------------------------------------------------------------------------
    def _col(self, entity: str, component: str) -> Column:
        self.column(entity, component)  # raises a KeyError that lists what there is
        return self._columns[(entity.strip("/"), component)]

    def series(self, entity: str) -> tuple[np.ndarray, np.ndarray]:
        """A Scalars entity: (ticks (n,), values (n, w) float64, or (n,) when w == 1)."""
        col = self._col(entity, "Scalars:scalars")
        values = col.uniform()
        if values is None:
            raise RecordingError(f"{self.path.name}: {entity} has rows of different widths")
        values = values.astype(float, copy=False)
        return col.ticks, values[:, 0] if values.shape[1] == 1 else values

    def transforms(self, entity: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A Transform3D entity: (ticks (n,), positions (n, 3) [m], rotations (n, 3, 3))."""
        pos = self._col(entity, "Transform3D:translation")
        mats = self._col(entity, "Transform3D:mat3x3")
        (pt, p), (mt, m) = pos.singles(), mats.singles()  # rows without one: not logged then
        if not np.array_equal(pt, mt) or p is None or m is None:
            raise RecordingError(f"{self.path.name}: {entity} translations and rotations differ")
        R = m.astype(float).reshape(-1, 3, 3).transpose(0, 2, 1)  # stored column-major
        return pt, p.astype(float), R

    def tensors(self, entity: str = L.TAXELS) -> tuple[np.ndarray, np.ndarray]:
        """A Tensor entity: (ticks (n,), values (n, *shape) float32)."""
        col = self._col(entity, "Tensor:data")
        values = col.uniform()
        if values is None:
            raise RecordingError(f"{self.path.name}: {entity} has rows without one tensor each")
        return col.ticks, values[:, 0].astype(np.float32, copy=False)  # float16: compact

    def texts(self, entity: str = L.EVENTS) -> list[tuple[int, float, str, str]]:
        """A TextLog entity: [(tick, time [s], text, level)] in order."""
        out = []
        if not self.has(entity, "TextLog:text"):
            return out
        col = self._columns[(entity.strip("/"), "TextLog:text")]
        lev = self._columns.get((entity.strip("/"), "TextLog:level"))
        for i, texts in enumerate(col.rows):
            levels = lev.rows[i] if lev is not None and len(lev.rows) == len(col.rows) else None
            for j, text in enumerate(texts):
                level = levels[j] if levels and j < len(levels) else ""
                out.append((int(col.ticks[i]), float(col.times[i]), text, level))
        return out

    def states(self, entity: str = L.STAGE) -> list[tuple[int, float, str]]:
        """A StateChange entity: [(tick, time [s], state)] at each change."""
        if not self.has(entity, "StateChange:state"):
            return []
        col = self._columns[(entity.strip("/"), "StateChange:state")]
        return [
            (int(t), float(s), (r[0] if r else ""))
            for t, s, r in zip(col.ticks, col.times, col.rows, strict=True)
        ]

    def surfaces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The deformable object's recorded surface (`layout.OBJECT_SURFACE`): ticks (m,),
        vertices (m, k, 3) [m] in the world (from float32) and faces (l, 3) vertex indices;
        None when the recording has none (rigid objects, layout 2, runs that did not log it)."""
        key = (L.OBJECT_SURFACE, "Mesh3D:vertex_positions")
        faces_key = (L.OBJECT_SURFACE, "Mesh3D:triangle_indices")
        if key not in self._columns or faces_key not in self._columns:
            return None
        col = self._columns[key]
        vertices = col.uniform()
        if vertices is None:
            raise RecordingError(f"{self.path.name}: surfaces with different vertex counts")
        faces_col = self._columns[faces_key]
        faces = np.asarray(faces_col.rows[0], np.int64).reshape(-1, 3)
        if len(faces) and faces.max() >= vertices.shape[1]:
            raise RecordingError(f"{self.path.name}: surface faces index missing vertices")
        return col.ticks, vertices.astype(float), faces

    # -- replay -----------------------------------------------------------------------------------
    def frames(self) -> list[TickRecord]:
        """Every tick as a TickRecord (see `frame` for what is filled how)."""
        return self._frames().all()

    def frame(self, tick: int | None = None, time: float | None = None) -> TickRecord:
        """The TickRecord at `tick`, or the last one at or before `time` [s] (the first if
        `time` precedes it).

        Every TickRecord field is recorded and decoded as `mapping.FIELDS` says, which also
        gives the value of a tick missing from an entity (`Field.fill`: NaN for q, q_target,
        force_ratio and the mu / mass estimates and truths, "" for stage, method,
        solver_status and note, zeros or False otherwise). Scalars (normals included) come
        back exactly (float64); poses, points and taxels from float32 (about 1e-7 relative);
        contact points only at fingers in contact (zeros elsewhere).
        Link poses are not part of a TickRecord: see `transforms(layout.link_path(link))`.
        """
        if len(self.ticks) == 0:
            raise RecordingError(f"{self.path.name}: the recording holds no ticks")
        if tick is not None:
            k = int(np.searchsorted(self.ticks, tick))
            if k >= len(self.ticks) or self.ticks[k] != tick:
                first, last = int(self.ticks[0]), int(self.ticks[-1])
                raise KeyError(f"tick {tick} is not in {self.path.name} (ticks {first}..{last})")
        elif time is not None:
            k = max(int(np.searchsorted(self.times, time + 1e-9, side="right")) - 1, 0)
        else:
            raise ValueError("give a tick or a time")
        return self._frames().one(k)

    def records(self):
        """Every tick as a TickRecord, built when it is asked for (`records.TickRecords`: a
        sequence, as `frames()` but without holding them all)."""
        from tacdexgrasp.recording.records import TickRecords

        return TickRecords(self._frames())

    def fields(self, names) -> dict:
        """{name: column} of the named TickRecord fields for every tick, decoded through
        `mapping.FIELDS` (arrays (n, ...), lists for str fields), without building
        TickRecords; an unknown name lists the valid ones."""
        valid = {f.name for f in FIELDS}
        unknown = [n for n in names if n not in valid]
        if unknown:
            raise KeyError(f"no TickRecord field(s) {unknown}; valid: {sorted(valid)}")
        return {n: self._frames().field(n) for n in names}

    def _frames(self) -> _Frames:
        if "frames" not in self._cache:
            self._cache["frames"] = _Frames(self)
        return self._cache["frames"]


class _Frames:
    """Aligns the columns of a Recording to its ticks and builds TickRecords through
    `mapping.FIELDS`; the codecs there read the columns through the methods below."""

    def __init__(self, rec: Recording):
        self.rec = rec
        self.n = len(rec.ticks)
        self._cache: dict = {}

    def align(self, ticks: np.ndarray, values: np.ndarray, fill, dtype=float) -> np.ndarray:
        """Rows `values` at `ticks` -> (n, ...) on the recording's ticks, `fill` elsewhere."""
        return self._aligned(ticks, values, fill, dtype)[0]

    def _aligned(self, ticks, values, fill, dtype=float) -> tuple[np.ndarray, np.ndarray]:
        out = np.full((self.n, *values.shape[1:]), fill, dtype=dtype)
        present = np.zeros(self.n, bool)
        if len(ticks):
            k = np.searchsorted(self.rec.ticks, ticks)
            ok = (k < self.n) & (self.rec.ticks[np.minimum(k, self.n - 1)] == ticks)
            out[k[ok]] = values[ok]
            present[k[ok]] = True
        return out, present

    def scalars(self, entity: str) -> tuple[np.ndarray, np.ndarray]:
        """A Scalars entity: values (n, width) [NaN where absent], present (n,) bool."""
        key = ("scalars", entity)
        if key not in self._cache:
            width = len(L.SERIES_NAMES[entity])
            ticks, v = np.zeros(0, np.int64), np.zeros((0, width))
            if self.rec.has(entity):
                ticks, v = self.rec.series(entity)
                v = v.reshape(len(ticks), -1)
            self._cache[key] = self._aligned(ticks, v, np.nan)
        return self._cache[key]

    def one_per_tick(self, entity: str, component: str) -> tuple[np.ndarray, np.ndarray]:
        """(ticks (m,), values (m, k)) of a component with one item per row; empty if absent
        or if some row has another number of items."""
        if self.rec.has(entity, component):
            col = self.rec._col(entity, component)
            v = col.uniform()
            if v is not None and v.shape[1] == 1:
                return col.ticks, v[:, 0].astype(float)
        return np.zeros(0, np.int64), np.zeros(0)

    def per_finger(self, entity: str, component: str, fill=0.0) -> np.ndarray:
        """Variable-count rows with class ids -> (n, 4, 3), `fill` where absent."""
        out = np.full((self.n, len(FINGERS), 3), fill, dtype=float)
        ids_component = component.split(":")[0] + ":class_ids"
        if not (self.rec.has(entity, component) and self.rec.has(entity, ids_component)):
            return out
        col = self.rec._col(entity, component)
        ids = self.rec._col(entity, ids_component)
        if not np.array_equal(col.counts, ids.counts) or len(col.values) == 0:
            return out
        item_row = np.repeat(np.arange(len(col.ticks)), col.counts)
        item_idx = np.concatenate(
            [np.arange(a, a + c) for a, c in zip(col.starts, col.counts, strict=True)]
        )
        id_idx = np.concatenate(
            [np.arange(a, a + c) for a, c in zip(ids.starts, ids.counts, strict=True)]
        )
        k = np.searchsorted(self.rec.ticks, col.ticks)[item_row]
        ok = (k < self.n) & (self.rec.ticks[np.minimum(k, self.n - 1)] == col.ticks[item_row])
        finger = np.asarray(ids.values, int)[id_idx]
        out[k[ok], finger[ok]] = np.asarray(col.values, float)[item_idx][ok]
        return out

    def latest(self, entity: str, kind: str) -> list[str]:
        """Latest-at values of a sparse StateChange ("state") or TextLog ("text") entity per
        tick ("" before the first)."""
        if kind == "state":
            changes = [(t, s) for t, _, s in self.rec.states(entity)]
        else:
            changes = [(t, s) for t, _, s, _ in self.rec.texts(entity)]
        out = [""] * self.n
        if not changes:
            return out
        ticks = np.array([c[0] for c in changes])
        idx = np.searchsorted(ticks, self.rec.ticks, side="right") - 1
        return [changes[i][1] if i >= 0 else "" for i in idx]

    def field(self, name: str):
        """One field's decoded column (n, ...) or list (cached)."""
        key = ("field", name)
        if key not in self._cache:
            f = next(f for f in FIELDS if f.name == name)
            self._cache[key] = f.codec.decode(self, f)
        return self._cache[key]

    def build(self) -> dict:
        """{field name: its decoded column (n, ...) or list}, for every field of FIELDS."""
        if "built" not in self._cache:
            self._cache["built"] = {f.name: self.field(f.name) for f in FIELDS}
        return self._cache["built"]

    def one(self, k: int) -> TickRecord:
        """The TickRecord of row k (its arrays are copies: callers may change them)."""
        columns = self.build()
        return TickRecord(**{f.name: f.value(columns[f.name], k) for f in FIELDS})

    def all(self) -> list[TickRecord]:
        return [self.one(k) for k in range(self.n)]


# -- reading -------------------------------------------------------------------------------------
def read_recording(path, strict: bool = False, entities=None) -> Recording:
    """Read a recording written by `Recorder` (see module doc). Raises RecordingError.

    entities: None reads every entity; a collection of entity paths reads only those (and
    the properties and the tick index, `layout.STAGE_INDEX`), which is much faster for a
    reader that needs a few signals (the other fields then read as their `Field.fill`)."""
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    if path.is_dir():
        raise RecordingError(f"{path}: is a directory, not a recording")
    if path.stat().st_size == 0:
        raise RecordingError(f"{path}: empty file (0 bytes): nothing was ever written to it")
    framing = scan_framing(path)
    problem = ""
    if not framing.ended:
        cut = framing.size - framing.good_end
        problem = "the file ends without Rerun's end marker (the writer was killed or crashed)"
        if cut:
            problem += f"; its last {cut} bytes are an incomplete message and were skipped"
        if framing.messages == 0:
            raise RecordingError(f"{path}: truncated: no complete message after the header")
        if strict:
            raise RecordingError(f"{path}: truncated: {problem}")
    source, tmp = path, None
    if framing.good_end < framing.size and not framing.ended:
        fd, tmp = tempfile.mkstemp(suffix=".rrd", prefix="tdg-repair-")
        with os.fdopen(fd, "wb") as out, path.open("rb") as src:
            out.write(src.read(framing.good_end))
        source = Path(tmp)
    try:
        properties, columns = read_chunks(source, path, entities)
    finally:
        if tmp is not None:
            os.unlink(tmp)
    layout = properties.get(L.PROP_LAYOUT)
    if not layout or layout.get("layout_name") != L.LAYOUT_NAME:
        found = sorted({e for e, _ in columns})[:8]
        raise RecordingError(
            f"{path}: a Rerun recording but not a TacDexGrasp one (no '{L.PROP_LAYOUT}' property "
            f"naming layout {L.LAYOUT_NAME!r}); its entities include {found}"
        )
    version = int(layout.get("layout_version", 0))
    if version > L.LAYOUT_VERSION:
        raise RecordingError(
            f"{path}: layout version {version} is newer than this reader ({L.LAYOUT_VERSION}); "
            "update tacdexgrasp"
        )
    if version < MIN_LAYOUT_VERSION:
        raise RecordingError(
            f"{path}: layout version {version} is older than this reader reads "
            f"({MIN_LAYOUT_VERSION}..{L.LAYOUT_VERSION}): it did not record the contact "
            "normals as data; record the episode again"
        )
    for col in columns.values():
        col.finish()
    index = columns.get((L.STAGE_INDEX, "Scalars:scalars"))
    ticks = index.ticks if index is not None else np.zeros(0, np.int64)
    times = index.times if index is not None else np.zeros(0)
    if framing.ended and L.PROP_OUTCOME not in properties:
        problem = "the file was closed without an outcome"
    if not framing.ended and len(ticks):
        problem += f"; read {len(ticks)} ticks up to tick {int(ticks[-1])} (t = {times[-1]:.3f} s)"
    return Recording(path, properties, ticks, times, framing.ended, problem, columns)
