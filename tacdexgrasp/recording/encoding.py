"""Arrow encoding for recordings: Rerun-typed Arrow columns built straight from numpy blocks,
collected per block of ticks into one RecordBatch (`Block`), and recording-property values as
explicit Arrow arrays."""

from __future__ import annotations

import functools
import json

import numpy as np
import pyarrow as pa
import rerun as rr

from tacdexgrasp.recording import layout as L


class _Encoder:
    """Builds Rerun-typed Arrow columns straight from numpy blocks (one batch per flush).

    The Arrow types and component metadata are copied from one-row chunks made with the
    official archetype API, so the columns match what `rr.log` would write.
    """

    def __init__(self, taxel_shape: tuple[int, ...]):
        idx = [rr.TimeColumn(L.TICK, sequence=[0])]
        z3 = np.zeros((1, 3))
        probes = [
            rr.Scalars.columns(scalars=[0.0]),
            rr.Transform3D.columns(translation=z3, mat3x3=np.eye(3)[None]),
            rr.Points3D.columns(positions=z3, class_ids=[0]),
            rr.Arrows3D.columns(vectors=z3, origins=z3, class_ids=[0]),
            rr.LineStrips3D.columns(strips=[np.zeros((2, 3))], class_ids=[0]),
        ]
        self.fields: dict[str, pa.Field] = {}
        self._cache: dict[tuple[str, str], pa.Field] = {}
        for cols in probes:
            self._learn(rr.chunk.Chunk.from_columns("probe", idx, cols))
        tensor = rr.Tensor(np.zeros(taxel_shape, np.float32), dim_names=L.TAXEL_DIMS)
        batch = next(
            b for b in tensor.as_component_batches() if "data" in str(b.component_descriptor())
        )
        desc = batch.component_descriptor()
        self.fields["Tensor:data"] = pa.field(
            "Tensor:data",
            pa.list_(batch.as_arrow_array().type),
            metadata={
                b"rerun:kind": b"data",
                b"rerun:archetype": desc.archetype.encode(),
                b"rerun:component": desc.component.encode(),
                b"rerun:component_type": desc.component_type.encode(),
            },
        )

    def _learn(self, chunk) -> None:
        for f in chunk.to_record_batch().schema:
            if (f.metadata or {}).get(b"rerun:kind") == b"data":
                self.fields[f.name] = f

    def field(self, entity: str, component: str) -> pa.Field:
        """The Arrow field of `component` on `entity` (cached)."""
        key = (entity, component)
        if key not in self._cache:
            t = self.fields[component]
            meta = dict(t.metadata)
            meta[b"rerun:entity_path"] = ("/" + entity).encode()
            self._cache[key] = pa.field(f"/{entity}:{component}", t.type, metadata=meta)
        return self._cache[key]

    # Arrays ------------------------------------------------------------------------------
    def scalars(self, values: np.ndarray) -> pa.Array:
        """(n, w) float64 -> list<double>, one row of w scalars per tick."""
        n, w = values.shape
        offsets = _steps(n, w)
        flat = pa.array(np.ascontiguousarray(values, dtype=np.float64).reshape(-1))
        return pa.ListArray.from_arrays(offsets, flat, type=self.fields["Scalars:scalars"].type)

    def vectors(self, component: str, flat: np.ndarray, counts: np.ndarray) -> pa.Array:
        """(m, k) values split into rows of `counts` items -> list<fixed_size_list<f32>[k]>."""
        list_type = self.fields[component].type
        inner = pa.FixedSizeListArray.from_arrays(
            pa.array(np.ascontiguousarray(flat, dtype=np.float32).reshape(-1)),
            type=list_type.value_type,
        )
        return pa.ListArray.from_arrays(_offsets(counts), inner, type=list_type)

    def class_ids(self, component: str, ids: np.ndarray, counts: np.ndarray) -> pa.Array:
        list_type = self.fields[component].type
        values = pa.array(np.asarray(ids, dtype=np.uint16), type=list_type.value_type)
        return pa.ListArray.from_arrays(_offsets(counts), values, type=list_type)

    def strips(self, points: np.ndarray, strip_lengths: np.ndarray, counts: np.ndarray):
        """Line strips: points (p, 3), points per strip, strips per row."""
        list_type = self.fields["LineStrips3D:strips"].type
        strip_type = list_type.value_type
        point_type = strip_type.value_type
        inner = pa.FixedSizeListArray.from_arrays(
            pa.array(np.ascontiguousarray(points, dtype=np.float32).reshape(-1)), type=point_type
        )
        strips = pa.ListArray.from_arrays(_offsets(strip_lengths), inner, type=strip_type)
        return pa.ListArray.from_arrays(_offsets(counts), strips, type=list_type)

    def tensors(self, block: np.ndarray, dtype=np.float32) -> pa.Array:
        """(n, *shape) values -> list<TensorData>, one tensor per tick, stored as `dtype`
        (`TENSOR_DTYPES`: float32, or float16 for compact recordings)."""
        child_name = TENSOR_DTYPES[np.dtype(dtype).name]
        list_type = self.fields["Tensor:data"].type
        struct_type = list_type.value_type
        n, shape = block.shape[0], block.shape[1:]
        size = int(np.prod(shape))
        shape_f, names_f, buffer_f = (struct_type.field(i) for i in range(3))
        shapes = pa.ListArray.from_arrays(
            pa.array(np.arange(0, n * len(shape) + 1, len(shape), dtype=np.int32)),
            pa.array(np.tile(np.asarray(shape, np.uint64), n), type=shape_f.type.value_type),
            type=shape_f.type,
        )
        names = pa.ListArray.from_arrays(
            pa.array(np.arange(0, n * len(shape) + 1, len(shape), dtype=np.int32)),
            pa.array(list(L.TAXEL_DIMS) * n, type=names_f.type.value_type),
            type=names_f.type,
        )
        union_type = buffer_f.type
        children = []
        code = None
        for i in range(union_type.num_fields):
            child = union_type.field(i)
            if child.name == child_name:
                code = union_type.type_codes[i]
                values = pa.array(np.ascontiguousarray(block, dtype).reshape(-1))
                offsets = pa.array(np.arange(0, n * size + 1, size, dtype=np.int32))
                children.append(pa.ListArray.from_arrays(offsets, values, type=child.type))
            else:
                children.append(pa.array([], type=child.type))
        buffers = pa.Array.from_buffers(
            union_type,
            n,
            [
                None,
                pa.py_buffer(np.full(n, code, np.int8)),
                pa.py_buffer(np.arange(n, dtype=np.int32)),
            ],
            children=children,
        )
        structs = pa.StructArray.from_arrays(
            [shapes, names, buffers], fields=[shape_f, names_f, buffer_f]
        )
        return pa.ListArray.from_arrays(
            pa.array(np.arange(n + 1, dtype=np.int32)), structs, type=list_type
        )


TENSOR_DTYPES = {"float32": "F32", "float16": "F16"}
"""Storage dtypes of the taxel tensors -> the TensorData buffer variant holding them."""


class Block:
    """The columns of one block of n ticks, collected into one Arrow RecordBatch.

    enc: the `_Encoder`; buffers: {name: (n, ...) array} of the block (TickRecord fields and
    derived signals); ones: (n,) int32 ones, the counts of one-item-per-tick columns;
    taxel_dtype: how the taxel tensors are stored (`TENSOR_DTYPES`).
    Scalars entities are filled column by column (`scalars`) and added at the end.
    """

    def __init__(
        self, enc: _Encoder, buffers: dict[str, np.ndarray], n: int, taxel_dtype=np.float32
    ):
        self.enc, self.buffers, self.n = enc, buffers, n
        self.taxel_dtype = np.dtype(taxel_dtype)
        self.ones = np.ones(n, np.int32)
        self._index: dict[str, tuple[pa.Field, pa.Array]] = {}
        self._columns: list[tuple[pa.Field, pa.Array]] = []
        self._scalars: dict[str, np.ndarray] = {}

    def set_index(self, timeline: str, values: np.ndarray) -> None:
        """The block's `sim_time` [s] (stored as whole ns) or `tick` values."""
        meta = {b"rerun:kind": b"index", b"rerun:index_name": timeline.encode()}
        if timeline == L.TIME:
            ns = np.round(np.asarray(values, float) * 1e9).astype(np.int64)
            column = (
                pa.field(timeline, pa.duration("ns"), metadata=meta),
                pa.array(ns, pa.duration("ns")),
            )
        else:
            column = (
                pa.field(timeline, pa.int64(), metadata=meta),
                pa.array(np.asarray(values).astype(np.int64)),
            )
        self._index[timeline] = column

    def add(self, entity: str, component: str, array: pa.Array) -> None:
        self._columns.append((self.enc.field(entity, component), array))

    def scalars(self, entity: str) -> np.ndarray:
        """The (n, width) float64 block of a Scalars entity (NaN until filled), width from
        `layout.SERIES_NAMES`."""
        if entity not in self._scalars:
            self._scalars[entity] = np.full((self.n, len(L.SERIES_NAMES[entity])), np.nan)
        return self._scalars[entity]

    def record_batch(self) -> pa.RecordBatch:
        """Index columns (sim_time, tick) first, then every added column."""
        if set(self._index) != {L.TIME, L.TICK}:
            raise ValueError(f"a block needs both timelines, has {sorted(self._index)}")
        columns = [self._index[L.TIME], self._index[L.TICK], *self._columns]
        for entity, values in self._scalars.items():
            columns.append((self.enc.field(entity, "Scalars:scalars"), self.enc.scalars(values)))
        return pa.RecordBatch.from_arrays(
            [a for _, a in columns], schema=pa.schema([f for f, _ in columns])
        )


@functools.lru_cache(maxsize=8)
def _encoder(taxel_shape: tuple[int, ...]) -> _Encoder:
    """One encoder per taxel shape and process (it only holds Arrow types)."""
    return _Encoder(taxel_shape)


@functools.lru_cache(maxsize=64)
def _steps(n: int, step: int) -> pa.Array:
    """Offsets 0, step, 2 step, ... n step (int32), shared by columns of the same shape."""
    return pa.array(np.arange(n + 1, dtype=np.int32) * step)


def _offsets(counts) -> pa.Array:
    counts = np.asarray(counts)
    if len(counts) and counts.min() == counts.max():
        return _steps(len(counts), int(counts[0]))
    out = np.zeros(len(counts) + 1, np.int32)
    np.cumsum(counts, out=out[1:])
    return pa.array(out)


def _col_major(R: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations -> (n, 9) column-major, Rerun's Mat3x3 storage."""
    return np.ascontiguousarray(np.swapaxes(R, -1, -2)).reshape(len(R), 9)


def _any_value(value) -> pa.Array:
    """A property value as an explicit Arrow array: bool, int, float and str keep their type
    (passing arrays bypasses rerun's process-wide AnyValues type registry, which would drop a
    field logged once as int and later as float); lists of str stay lists; the rest is JSON."""
    if isinstance(value, bool):
        return pa.array([value], pa.bool_())
    if isinstance(value, (int, np.integer)):
        return pa.array([int(value)], pa.int64())
    if isinstance(value, (float, np.floating)):
        return pa.array([float(value)], pa.float64())
    if isinstance(value, str):
        return pa.array([value], pa.string())
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, str) for v in value):
        return pa.array(list(value), pa.string())
    text = "" if value is None else json.dumps(value, default=float)
    return pa.array([text], pa.string())
