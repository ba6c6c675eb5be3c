"""File names of recordings: readable, filesystem-safe, reserved atomically."""

from __future__ import annotations

import re
from datetime import datetime
from pathlib import Path


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-") or "x"


def recording_name(object_name: str, method: str, when: datetime | None = None) -> str:
    """'YYYYmmdd-HHMMSS_<object>_<method>.rrd'."""
    when = when or datetime.now()
    return f"{when:%Y%m%d-%H%M%S}_{_safe(object_name)}_{_safe(method)}.rrd"


def _reserve(directory: Path, name: str) -> Path:
    """Create `name` in `directory` (or name-2.rrd, name-3.rrd, ... when taken) atomically,
    so that parallel workers starting in the same second get different files."""
    directory.mkdir(parents=True, exist_ok=True)
    stem, k = Path(name).stem, 1
    while True:
        path = directory / (name if k == 1 else f"{stem}-{k}.rrd")
        try:
            with path.open("xb"):
                return path
        except FileExistsError:
            k += 1
