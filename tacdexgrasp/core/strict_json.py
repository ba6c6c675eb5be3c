"""Strict JSON for everything the tool prints or writes for others to parse (`--json`,
episodes.jsonl, summary.json): no `NaN` or `Infinity`, which strict parsers reject.

A non-finite float becomes null: a missing value (an estimate the controller never made, a
figure without data). numpy scalars and arrays become numbers and lists, tuples lists,
anything else its text.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any


def jsonable(value: Any) -> Any:
    """`value` with non-finite floats as None, numpy values as Python ones, tuples as lists
    and mapping keys as strings."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, (bool, int, float, str)):
        return jsonable(value.tolist())  # numpy arrays and scalars (numpy is not imported)
    if isinstance(value, bool) or value is None or isinstance(value, (int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    return str(value)  # a Path, an enum, ...


def dumps(value: Any, **kwargs) -> str:
    """json.dumps of `jsonable(value)` with allow_nan=False (it cannot fail on a float)."""
    return json.dumps(jsonable(value), allow_nan=False, **kwargs)
