"""The .rrd file under a recording: its message framing (how much of a killed writer's file
is whole), and its chunks decoded into per-entity columns (tick, time, values), through
`rerun.chunk.RrdReader` only. `reader.read_recording` builds a `Recording` from them."""

from __future__ import annotations

import struct
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from tacdexgrasp.recording import layout as L

_MAGIC = b"RRF2"
_HEADER = 12  # FourCC, version, encoding options
_MSG_END = 0  # message kind of the end marker (followed by the footer)


class RecordingError(ValueError):
    """A file that is not a readable TacDexGrasp recording; the message says why."""


# -- the file's framing --------------------------------------------------------------------------
@dataclass(frozen=True)
class _Framing:
    good_end: int  # [bytes] end of the last complete message
    size: int  # [bytes]
    messages: int
    ended: bool  # Rerun's end marker was found (the writer closed the file)


def scan_framing(path: Path) -> _Framing:
    """Walk the .rrd message framing (kind u64, length u64, payload) without decoding."""
    size = path.stat().st_size
    with path.open("rb") as fh:
        head = fh.read(_HEADER)
        if len(head) < 4 or head[:4] != _MAGIC:
            raise RecordingError(
                f"{path}: not a Rerun recording (.rrd): it starts with {head[:8]!r} instead of "
                f"{_MAGIC!r}" + ("" if path.suffix == ".rrd" else f" (and is named {path.name!r})")
            )
        if len(head) < _HEADER:
            raise RecordingError(f"{path}: truncated: only {size} bytes, shorter than the header")
        pos, count = _HEADER, 0
        while pos + 16 <= size:
            fh.seek(pos)
            kind, length = struct.unpack("<QQ", fh.read(16))
            if pos + 16 + length > size:
                break
            pos += 16 + length
            count += 1
            if kind == _MSG_END:
                return _Framing(pos, size, count, True)
        return _Framing(pos, size, count, False)


# -- decoded columns -----------------------------------------------------------------------------
@dataclass
class Column:
    """One component of one entity over time, rows sorted by tick.

    Row i holds items values[starts[i] : starts[i] + counts[i]]; values is an ndarray of
    items (numbers, vectors, tensors) or a list (strings).
    """

    segments: list = field(default_factory=list)
    ticks: np.ndarray = None
    times: np.ndarray = None
    counts: np.ndarray = None
    starts: np.ndarray = None
    values: object = None
    _rows: list | None = None

    def add(self, ticks, times, counts, values) -> None:
        if len(ticks):
            self.segments.append((ticks, times, counts, values))

    def finish(self) -> None:
        segs = self.segments
        ticks = np.concatenate([s[0] for s in segs]).astype(np.int64)
        times = np.concatenate([s[1] for s in segs]).astype(float)
        counts = np.concatenate([s[2] for s in segs]).astype(np.int64)
        if all(isinstance(s[3], np.ndarray) for s in segs):
            values = np.concatenate([s[3] for s in segs])
        else:
            values = [v for s in segs for v in s[3]]
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        order = np.argsort(ticks, kind="stable")
        self.ticks, self.times = ticks[order], times[order]
        self.counts, self.starts = counts[order], starts[order]
        self.values, self.segments = values, []

    @property
    def rows(self) -> list:
        if self._rows is None:
            v = self.values
            self._rows = [v[a : a + c] for a, c in zip(self.starts, self.counts, strict=True)]
        return self._rows

    def singles(self) -> tuple[np.ndarray, np.ndarray | None]:
        """(ticks, values (m, ...)) of the rows with one item, leaving out empty rows (e.g.
        the link frames between those logged every `link_every` ticks); values None when a
        row holds several."""
        if not isinstance(self.values, np.ndarray) or np.any(self.counts > 1):
            return self.ticks, None
        one = self.counts == 1
        return self.ticks[one], self.values[self.starts[one]]

    def uniform(self) -> np.ndarray | None:
        """Values as (n, count, ...) when every row has the same number of items, else None."""
        if not len(self.counts) or not isinstance(self.values, np.ndarray):
            return None
        c = int(self.counts[0])
        if np.any(self.counts != c):
            return None
        if np.all(self.starts == np.arange(len(self.starts)) * c):
            return self.values.reshape(len(self.counts), c, *self.values.shape[1:])
        return np.stack([self.values[a : a + c] for a in self.starts])


def _decode(array: pa.Array):
    """A Rerun component column (one list per row) -> (valid rows mask, items per row, items).

    Items: ndarray (n_items,), (n_items, k) for fixed-size lists, (n_items, *shape) for
    tensors, or a list of str.
    """
    if isinstance(array, pa.ChunkedArray):
        array = array.combine_chunks()
    valid = np.asarray(array.is_valid().to_numpy(zero_copy_only=False), bool)
    offsets = array.offsets.to_numpy().astype(np.int64)
    counts = np.where(valid, np.diff(offsets), 0)
    inner = array.values
    vtype = inner.type
    keep = (
        np.concatenate(
            [np.arange(a, b) for a, b in zip(offsets[:-1][valid], offsets[1:][valid], strict=True)]
        )
        if not valid.all()
        else slice(offsets[0], offsets[-1])
    )
    if pa.types.is_string(vtype) or pa.types.is_large_string(vtype):
        items = inner.to_pylist()
        items = items[keep] if isinstance(keep, slice) else [items[i] for i in keep]
        return valid, counts[valid], items
    if pa.types.is_struct(vtype):
        items = _tensors(inner)
    elif pa.types.is_fixed_size_list(vtype):
        items = inner.flatten().to_numpy(zero_copy_only=False).reshape(-1, vtype.list_size)
    else:
        items = inner.to_numpy(zero_copy_only=False)
    return valid, counts[valid], items[keep]


def _tensors(structs: pa.StructArray) -> np.ndarray:
    """TensorData structs -> (n, *shape) array (every tensor of a column has one shape)."""
    shapes = structs.field("shape")
    shape_vals = shapes.values.to_numpy(zero_copy_only=False)
    shape_off = shapes.offsets.to_numpy()
    buffers = structs.field("buffer")
    codes = buffers.type_codes.to_numpy(zero_copy_only=False)
    value_off = buffers.offsets.to_numpy(zero_copy_only=False)
    children = {}
    for i, code in enumerate(buffers.type.type_codes):
        child = buffers.field(i)
        if pa.types.is_list(child.type):
            children[code] = (child.offsets.to_numpy(), child.values.to_numpy(zero_copy_only=False))
    n = len(structs)
    first = tuple(int(x) for x in shape_vals[shape_off[0] : shape_off[1]]) if n else ()
    size = int(np.prod(first))
    if n and np.all(codes == codes[0]) and np.all(np.diff(shape_off) == len(first)):
        c_off, c_vals = children[codes[0]]
        rows = value_off[:n]
        same = np.all(shape_vals.reshape(n, len(first)) == np.asarray(first)) if first else True
        starts = c_off[rows]
        if same and np.all(c_off[rows + 1] - starts == size) and np.all(
            np.diff(starts) == size
        ):  # the usual column: one shape, one dtype, contiguous (no copy per tensor)
            return np.asarray(c_vals[starts[0] : starts[0] + n * size]).reshape(n, *first)
    out = []
    for j in range(n):
        shape = tuple(int(x) for x in shape_vals[shape_off[j] : shape_off[j + 1]])
        c_off, c_vals = children[codes[j]]
        o = value_off[j]
        out.append(np.asarray(c_vals[c_off[o] : c_off[o + 1]]).reshape(shape))
    if not out:
        return np.zeros((0,))
    try:
        return np.stack(out)
    except ValueError as exc:
        raise RecordingError(f"tensors of different shapes in one column: {exc}") from exc


def _property_value(values):
    if isinstance(values, list) and len(values) == 1:
        return values[0]
    return values


# -- the chunks --------------------------------------------------------------------------------
def _content_filter(entities) -> list[str] | None:
    """Rerun entity-path filter expressions for `entities` (None: everything)."""
    if entities is None:
        return None
    wanted = {e.strip("/") for e in entities} | {L.STAGE_INDEX}
    return [f"+ /{e}" for e in sorted(wanted)] + ["+ /__properties/**"]


def _selected(reader, store):
    """(the chunk stream of `store`, whether it is fragmented): through the file's manifest
    where it has one (so that a filter loads only the chunks it keeps; a killed writer's file
    has none, and is taken as fragmented)."""
    try:
        lazy = reader.store(store=store)
    except Exception:  # no footer / manifest
        return reader.stream(store=store), True
    return lazy.stream(), _fragmented(lazy)


FRAGMENTED = 8
"""Chunks per entity above which a selective read merges them first (`_merged_profile`); a
compacted recording (`compact`) has about one per entity."""


def _fragmented(lazy) -> bool:
    """Whether the store's manifest lists many chunks per entity (a file never compacted)."""
    try:
        lines = str(lazy.summary()).splitlines()
    except Exception:
        return True
    entities = {line.split(" ", 1)[0] for line in lines}
    return len(lines) > FRAGMENTED * max(len(entities), 1)


def _merged_profile():
    """Compaction for a selective read: one large chunk per entity where possible (a file
    holds thousands of small ones, and each costs a decode)."""
    from rerun.chunk import OptimizationProfile

    big = 1 << 30
    return OptimizationProfile(
        max_bytes=big, max_rows=big, max_rows_if_unsorted=big, extra_passes=0
    )


def read_chunks(source: Path, shown: Path, entities=None) -> tuple[dict, dict]:
    import rerun as rr

    properties: dict = {}
    columns: dict = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no footer/manifest" on files of killed writers
        try:
            reader = rr.chunk.RrdReader(source)
            stores = reader.recordings()
        except Exception as exc:  # the rerun bindings raise RuntimeError / ValueError
            raise RecordingError(f"{shown}: unreadable .rrd: {exc}") from exc
        if not stores:
            raise RecordingError(
                f"{shown}: holds no recording (only {len(reader.blueprints())} blueprint(s))"
            )
        store = next((s for s in stores if s.application_id == L.APPLICATION_ID), stores[0])
        try:
            content = _content_filter(entities)
            if content is None:
                stream = reader.stream(store=store)
            else:
                stream, fragmented = _selected(reader, store)
                stream = stream.filter(content=content)
                if fragmented:  # thousands of small chunks: merge them before decoding
                    stream = stream.collect(optimize=_merged_profile()).stream()
            for chunk in stream:
                _take(chunk, properties, columns)
        except RecordingError:
            raise
        except Exception as exc:
            raise RecordingError(f"{shown}: could not decode a chunk: {exc}") from exc
    return properties, columns


def _take(chunk, properties: dict, columns: dict) -> None:
    entity = chunk.entity_path.lstrip("/")
    batch = chunk.to_record_batch()
    data = [f for f in batch.schema if (f.metadata or {}).get(b"rerun:kind") == b"data"]
    if chunk.is_static:
        if entity.startswith("__properties/"):
            props = properties.setdefault(entity.split("/", 1)[1], {})
            for f in data:
                values = batch.column(f.name).to_pylist()[-1]
                name = (f.metadata or {}).get(b"rerun:component", f.name.encode()).decode()
                props[name.split(":")[-1]] = _property_value(values)
        return
    if L.TICK not in batch.schema.names:
        return
    ticks = batch.column(L.TICK).to_numpy(zero_copy_only=False)
    if L.TIME in batch.schema.names:
        times = batch.column(L.TIME).cast(pa.int64()).to_numpy(zero_copy_only=False) * 1e-9
    else:
        times = np.full(len(ticks), np.nan)
    for f in data:
        valid, counts, items = _decode(batch.column(f.name))
        col = columns.setdefault((entity, f.name), Column())
        col.add(ticks[valid], times[valid], counts, items)
