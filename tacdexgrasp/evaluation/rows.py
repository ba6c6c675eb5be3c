"""The bench's rows on disk: one JSON object per episode in episodes.jsonl, appended as
episodes finish, so that an interrupted bench resumes where it stopped (`run_bench`)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Iterable
from pathlib import Path

from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.core import strict_json
from tacdexgrasp.runtime.metrics import EpisodeResult

EPISODES_FILE = "episodes.jsonl"
"""The bench's rows, one JSON object per episode: appended as episodes finish (a group of
jobs sharing their approach at a time), rewritten in table order at the end. A bench on a
folder that holds some reruns only the episodes missing there (`episode_key`)."""


def params_digest(params: ControllerParams | None) -> str:
    """A short digest of the controller parameters (None: the defaults)."""
    text = json.dumps((params or ControllerParams()).to_dict(), sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def episode_key(row: dict) -> tuple:
    """What identifies a bench episode in its row: scenario, seed, object, method, rig,
    controller parameters (digest) and goal current."""
    return (row.get("scenario"), row.get("seed"), row.get("object"), row.get("method"),
            row.get("rig"), row.get("params_key"), row.get("goal_current_ma"))


def read_rows(path: Path) -> list[dict]:
    """The complete rows of a JSONL file (a line cut by a kill, or not JSON, is left out)."""
    rows = []
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        return rows
    for line in text.splitlines():
        try:
            row = json.loads(line)
        except (ValueError, RecursionError):  # a torn or foreign line: left out
            continue
        if isinstance(row, dict):
            rows.append(row)
    return rows


def write_rows(path: Path, rows: Iterable[dict]) -> None:
    """Write JSONL rows (strict JSON) atomically: a kill leaves the old file or the new one."""
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w") as fh:
        for row in rows:
            fh.write(strict_json.dumps(row) + "\n")
    tmp.replace(path)


def append_row(path: Path, row: dict) -> None:
    """Append one row and flush it to the file at once (a SIGKILL keeps it)."""
    with path.open("a") as fh:
        fh.write(strict_json.dumps(row) + "\n")


_FLOAT_FIELDS = tuple(f.name for f in dataclasses.fields(EpisodeResult) if f.type == "float")


def result_from_row(row: dict) -> EpisodeResult:
    """An EpisodeResult (without traces) from its row; null numbers are NaN again."""
    names = {f.name for f in dataclasses.fields(EpisodeResult)} - {"traces"}
    data = {k: row[k] for k in names if k in row}
    for k in _FLOAT_FIELDS:
        if k in data and data[k] is None:
            data[k] = float("nan")
    return EpisodeResult(**data)
