"""The Tac3D frame head: YAML read with PyYAML (its C loader when built, as fast as the SDK's
ruamel.yaml or faster), bounded, and every field the receiver uses checked.

The head is untrusted input from the network, so before any value is used:
- the text is at most MAX_HEAD_BYTES of ASCII; the YAML is read with the *safe* loader
  (plain data only: no Python objects), its events first walked to refuse nesting deeper
  than MAX_DEPTH, more than MAX_NODES nodes and aliases (no real head has any of them);
- `check_head` then requires a mapping whose `SN` is a short string, `index` a finite
  integer, `timestamp` (or `sendTimestamp`) a finite number [s], `InitializeProgress` a
  finite number in [0, 100], and `data` a list of at most MAX_ITEMS items, each with a
  unique short `name`, a known `type` (`mat`, `f64`, `i32`, `img`; others are kept as
  bytes), `offset` and `length` non-negative integers inside the payload, and for `mat`
  a known `dtype` and positive `width` and `height` that fill exactly `length` bytes.

Any YAML the sensor may send is read: block or flow style (`- {name: 3D_Forces, type: mat,
...}`), comments, quoted or plain scalars. Every refusal is a HeadError naming the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import yaml

try:  # the C loader (libyaml) when PyYAML was built with it
    from yaml import CSafeDumper as _Dumper
    from yaml import CSafeLoader as _Loader
except ImportError:  # pragma: no cover - a PyYAML without libyaml
    from yaml import SafeDumper as _Dumper
    from yaml import SafeLoader as _Loader

MAX_HEAD_BYTES = 16384
"""Longest head accepted [bytes] (an SDK head with six matrices is about 1 kB)."""

MAX_DEPTH = 6
"""Deepest nesting of mappings and lists accepted (an SDK head has 3)."""

MAX_NODES = 2000
"""Most YAML nodes (scalars, lists, mappings) in a head."""

MAX_ITEMS = 64
"""Most items in a head's `data` list (an SDK head has 6 to 8)."""

MAX_NAME = 64
"""Longest item name or SN [characters]."""

MAX_SIDE = 65535
"""Largest matrix `width` or `height`."""

ITEM_TYPES: tuple[str, ...] = ("mat", "f64", "i32", "img")

DTYPES: dict[str, str] = {"f64": "<f8", "f32": "<f4", "i32": "<i4", "u8": "u1"}
"""Matrix dtypes and their little-endian numpy codes."""

_ITEMSIZE = {"f64": 8, "f32": 4, "i32": 4, "u8": 1}
_INDEX_LIMIT = 2**53


class HeadError(ValueError):
    """A head that cannot be used; the message names the field and what is valid."""


@dataclass(frozen=True)
class Item:
    """One checked data item: bytes [offset, offset + length) of the payload; for a `mat`,
    `height` rows of `width` columns of `dtype`."""

    name: str
    type: str
    offset: int
    length: int
    dtype: str = ""
    width: int = 0
    height: int = 0


@dataclass(frozen=True)
class Head:
    """A checked head. index: the sensor's frame counter (-1 when absent); timestamp: the
    send time [s, sensor clock] (NaN when absent); progress: the head's InitializeProgress
    (None when absent); raw: the parsed mapping."""

    sn: str
    index: int
    timestamp: float
    progress: float | None
    items: tuple[Item, ...]
    raw: dict


# -- reading -------------------------------------------------------------------------------------
def load(head_bytes: bytes):
    """The YAML data of a head's bytes (trailing NULs ignored), bounded (see module doc)."""
    data = head_bytes.rstrip(b"\0")
    if len(data) > MAX_HEAD_BYTES:
        raise HeadError(f"the head is {len(data)} bytes; at most {MAX_HEAD_BYTES} are accepted")
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError as exc:
        raise HeadError(f"the head is not ASCII (byte {exc.start})") from None
    try:
        _walk_events(text)
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - the safe loader
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        line = f" (line {where.line + 1})" if where is not None else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise HeadError(f"the head is not valid YAML{line}: {problem}") from None
    except (ValueError, TypeError, OverflowError, RecursionError) as exc:  # e.g. a bad date
        raise HeadError(f"the head has a value YAML cannot build: {exc}"[:200]) from None


def _walk_events(text: str) -> None:
    """Refuse deep nesting, too many nodes and aliases before anything is built."""
    depth = nodes = 0
    for event in yaml.parse(text, Loader=_Loader):
        if isinstance(event, yaml.AliasEvent):
            raise HeadError("the head uses a YAML alias; no Tac3D head does")
        if isinstance(event, yaml.NodeEvent):
            nodes += 1
            if nodes > MAX_NODES:
                raise HeadError(f"the head has more than {MAX_NODES} YAML nodes")
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_DEPTH:
                raise HeadError(f"the head nests deeper than {MAX_DEPTH} levels")
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def parse_head(head_bytes: bytes, payload_size: int) -> Head:
    """The checked head of a frame whose payload has `payload_size` bytes."""
    return check_head(load(head_bytes), payload_size)


def _integer(value, what: str, low: int, high: int) -> int:
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise HeadError(f"{what} must be an integer in [{low}, {high}], got {value!r:.40}")
    return value


def _number(value, what: str, low: float = -math.inf, high: float = math.inf) -> float:
    ok = not isinstance(value, bool) and isinstance(value, int | float)
    if not ok or not math.isfinite(value) or not low <= value <= high:
        raise HeadError(f"{what} must be a finite number in [{low:g}, {high:g}], got {value!r:.40}")
    return float(value)


def _text(value, what: str) -> str:
    if isinstance(value, int) and not isinstance(value, bool):
        value = str(value)  # an all-digit SN reads as an integer
    if not isinstance(value, str) or len(value) > MAX_NAME:
        raise HeadError(f"{what} must be a string of at most {MAX_NAME} characters, "
                        f"got {value!r:.40}")
    return value


def progress_of(value, what: str = "InitializeProgress") -> float:
    """A checked InitializeProgress [%]."""
    return _number(value, what, 0.0, 100.0)


def check_head(head, payload_size: int) -> Head:
    """A Head from parsed YAML, every field checked (HeadError names the first bad one)."""
    if not isinstance(head, dict):
        raise HeadError(f"the head must be a YAML mapping, got {type(head).__name__}")
    sn = _text(head.get("SN", ""), "SN")
    index = _integer(head.get("index", -1), "index", -_INDEX_LIMIT, _INDEX_LIMIT)
    stamp = head.get("timestamp", head.get("sendTimestamp"))
    stamp = math.nan if stamp is None else _number(stamp, "timestamp")
    progress = head.get("InitializeProgress")
    progress = None if progress is None else progress_of(progress)
    data = head.get("data")
    if data is None:
        data = []
    if not isinstance(data, list) or len(data) > MAX_ITEMS:
        raise HeadError(f"'data' must be a list of at most {MAX_ITEMS} items")
    items, names = [], set()
    for k, entry in enumerate(data):
        item = _check_item(entry, k, payload_size)
        if item.name in names:
            raise HeadError(f"data item {item.name!r} appears twice")
        names.add(item.name)
        items.append(item)
    return Head(sn, index, stamp, progress, tuple(items), head)


def _check_item(entry, k: int, payload_size: int) -> Item:
    if not isinstance(entry, dict):
        raise HeadError(f"data item {k} must be a mapping with a name, got {entry!r:.40}")
    name = _text(entry.get("name"), f"data item {k}'s name")
    if not name:
        raise HeadError(f"data item {k} has an empty name")
    what = f"data item {name!r}"
    kind = _text(entry.get("type", "mat"), f"{what}: type")
    offset = _integer(entry.get("offset", 0), f"{what}: offset", 0, payload_size)
    length = _integer(entry.get("length", 0), f"{what}: length", 0, payload_size - offset)
    if kind == "mat":
        dtype = _text(entry.get("dtype", "f64"), f"{what}: dtype")
        if dtype not in DTYPES:
            raise HeadError(f"{what}: dtype {dtype!r} is not one of {', '.join(DTYPES)}")
        width = _integer(entry.get("width"), f"{what}: width", 1, MAX_SIDE)
        height = _integer(entry.get("height"), f"{what}: height", 1, MAX_SIDE)
        if width * height * _ITEMSIZE[dtype] != length:
            raise HeadError(
                f"{what}: {height} x {width} {dtype} does not fill its {length} bytes"
            )
        return Item(name, kind, offset, length, dtype, width, height)
    if kind == "f64" and length != 8:
        raise HeadError(f"{what}: an f64 needs 8 bytes, got {length}")
    if kind == "i32" and length != 4:
        raise HeadError(f"{what}: an i32 needs 4 bytes, got {length}")
    return Item(name, kind, offset, length)


# -- writing -------------------------------------------------------------------------------------
def dump(head: dict, flow_items: bool = False) -> str:
    """A head as YAML text: block style, or with each data item a flow mapping
    (`- {name: 3D_Forces, type: mat, ...}`) as some recorded frames are."""
    if not flow_items:
        return yaml.dump(head, Dumper=_Dumper, sort_keys=False, default_flow_style=False)
    rest = {k: v for k, v in head.items() if k != "data"}
    text = yaml.dump(rest, Dumper=_Dumper, sort_keys=False, default_flow_style=False)
    lines = [text.rstrip("\n"), "data:"]
    for item in head.get("data", []):
        inline = yaml.dump(item, Dumper=_Dumper, sort_keys=False, default_flow_style=True)
        lines.append("- " + inline.strip())
    return "\n".join(lines) + "\n"
