"""The sweep's results: one row per episode in `DIR/results.parquet`.

Columns (`columns()`): the episode's key (param_set, object, method, scenario, rig, seed),
the parameter set's label and every ControllerParams field as `param.<name>`, the object's
file or built-in name (object_source), every metric of `EpisodeResult` (dicts and lists as
JSON text: criteria, rig_variation, faults) and n_faults, then `error` (empty when the
episode ran; else the exception, in one line: the metrics are then null), the episode's wall
and CPU time inside its task [s], the worker's pid and host and when it finished (Unix
time [s]). The sweep's own description (objective, search, swept fields) is in the file's
metadata under `tacdexgrasp.sweep`.

The file is rewritten atomically (a temporary file in the same folder, then a rename) as
episodes finish, at most about once a second, so an interrupted sweep leaves every row that
was flushed; a rerun reads them back and skips their keys. pyarrow is imported only here and
only when a file is read or written.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from dataclasses import fields
from pathlib import Path

from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.core import strict_json
from tacdexgrasp.runtime.metrics import EpisodeResult
from tacdexgrasp.sweep.spec import Task, field_kind, param_names

RESULTS_FILE = "results.parquet"
META_KEY = b"tacdexgrasp.sweep"
KEY_COLUMNS = ("param_set", "object", "method", "scenario", "rig", "seed")
PARAM_PREFIX = "param."
_JSON_KINDS = ("dict", "list")
_SKIP_METRICS = ("object", "method", "rig", "traces")


class SweepSetupError(ValueError):
    """What the sweep needs is missing (Ray, pyarrow); the message says how to install it."""


def import_pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise SweepSetupError(
            "pyarrow is not installed; sweeps need the sweep extra: pip install -e \".[sweep]\""
        ) from None
    return pa, pq


def _metric_kinds() -> dict[str, str]:
    out = {}
    for f in fields(EpisodeResult):
        if f.name in _SKIP_METRICS:
            continue
        kind = f.type if isinstance(f.type, str) else f.type.__name__
        out[f.name] = "json" if kind in _JSON_KINDS else kind
    return out


def columns() -> dict[str, str]:
    """Column name -> kind ("str", "int", "float", "bool", "json") in file order."""
    out = {"param_set": "str", "object": "str", "method": "str", "scenario": "str",
           "rig": "str", "seed": "int", "param_label": "str", "object_source": "str"}
    out.update({PARAM_PREFIX + n: field_kind(n) for n in param_names()})
    out.update(_metric_kinds())
    out.update({"n_faults": "int", "error": "str", "wall_s": "float", "cpu_s": "float",
                "worker_pid": "int", "worker_host": "str", "finished_at": "float"})
    return out


def schema(meta: dict | None = None):
    """The Arrow schema of the results file, with the sweep's description as metadata."""
    pa, _ = import_pyarrow()
    types = {"str": pa.string(), "json": pa.string(), "int": pa.int64(),
             "float": pa.float64(), "bool": pa.bool_()}
    sch = pa.schema([(name, types[kind]) for name, kind in columns().items()])
    if meta is not None:
        sch = sch.with_metadata({META_KEY: json.dumps(meta).encode()})
    return sch


def row_key(row: dict) -> tuple:
    return tuple(row.get(k) for k in KEY_COLUMNS)


def _clean(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None  # NaN (no estimate): null in Parquet
    return value


def episode_row(task: Task, result: EpisodeResult | None, error: str | None, wall_s: float,
                cpu_s: float, pid: int, host: str) -> dict:
    """The row of one finished episode (result None: it raised `error`)."""
    row = {
        "param_set": task.param_set.key, "object": task.object, "method": task.method,
        "scenario": task.scenario, "rig": task.rig, "seed": int(task.seed),
        "param_label": task.param_set.label, "object_source": task.source,
    }
    row.update({PARAM_PREFIX + k: v for k, v in task.param_set.params.flat().items()})
    kinds = _metric_kinds()
    if result is not None:
        summary = result.summary()
        for name, kind in kinds.items():
            value = summary.get(name)
            row[name] = strict_json.dumps(value) if kind == "json" else _clean(value)
        row["n_faults"] = len(result.faults)
    row.update({"error": error, "wall_s": float(wall_s), "cpu_s": float(cpu_s),
                "worker_pid": int(pid), "worker_host": str(host), "finished_at": time.time()})
    return row


def params_of(row: dict) -> ControllerParams:
    """The full ControllerParams of a row (from its param.* columns)."""
    changes = {k[len(PARAM_PREFIX):]: v for k, v in row.items()
               if k.startswith(PARAM_PREFIX) and v is not None}
    known = set(param_names())
    return ControllerParams().with_changes(**{k: v for k, v in changes.items() if k in known})


def results_path(path) -> Path:
    """A results file, or the sweep's output folder holding one."""
    path = Path(path)
    return path / RESULTS_FILE if path.is_dir() else path


def read_rows(path) -> tuple[list[dict], dict]:
    """The rows of a results file and the sweep's description (its metadata)."""
    _, pq = import_pyarrow()
    path = results_path(path)
    if not path.is_file():
        raise FileNotFoundError(f"results file not found: {path}")
    try:
        table = pq.read_table(path)
    except Exception as exc:  # pyarrow's errors: ArrowInvalid, OSError
        raise ValueError(f"{path}: not a readable Parquet file: {' '.join(str(exc).split())}") \
            from None
    meta = {}
    raw = (table.schema.metadata or {}).get(META_KEY)
    if raw:
        try:
            meta = json.loads(raw)
        except ValueError:
            meta = {}
    return table.to_pylist(), meta


class ResultsFile:
    """The results of a sweep in `folder`, kept in memory and flushed atomically."""

    def __init__(self, folder, meta: dict | None = None, min_interval: float = 1.0):
        self.folder = Path(folder)
        self.path = self.folder / RESULTS_FILE
        self.meta = dict(meta or {})
        self.rows: list[dict] = []
        self.min_interval = min_interval
        self._dirty = False
        self._last = -math.inf
        self._cost = 0.0
        self._table = None  # the first `_converted` rows as an Arrow table
        self._converted = 0
        if self.path.exists():
            self.rows, old = read_rows(self.path)
            self.meta = {**old, **self.meta}

    def add(self, row: dict) -> None:
        self.rows.append(row)
        self._dirty = True

    def drop(self, keys: set) -> None:
        """Remove the rows with these keys (errors about to be retried)."""
        self.rows = [r for r in self.rows if row_key(r) not in keys]
        self._table, self._converted = None, 0
        self._dirty = True

    def maybe_flush(self) -> None:
        """Flush when a second (or 20 times the last flush) has passed since the last."""
        if self._dirty and time.monotonic() - self._last >= max(self.min_interval,
                                                                 20 * self._cost):
            self.flush()

    def flush(self) -> None:
        if not self._dirty and self.path.exists():
            return
        pa, pq = import_pyarrow()
        t0 = time.monotonic()
        self.folder.mkdir(parents=True, exist_ok=True)
        sch = schema(self.meta)
        new = pa.Table.from_pylist(self.rows[self._converted:], schema=sch)
        table = new if self._table is None else pa.concat_tables([self._table, new])
        self._table, self._converted = table, len(self.rows)  # rows only ever append
        fd, tmp = tempfile.mkstemp(prefix=".results-", suffix=".parquet.tmp", dir=self.folder)
        os.close(fd)
        try:
            pq.write_table(table, tmp)
            os.replace(tmp, self.path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        self._dirty = False
        self._last = time.monotonic()
        self._cost = self._last - t0
