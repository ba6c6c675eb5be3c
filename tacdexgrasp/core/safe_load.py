"""Reading the JSON and TOML files the tool is given (object files, presets, grasp files,
sweep files, rig files, `whatif --params`): one bounded, checked path, so that no input ends
in a traceback.

`read_document(path, what)` reads a regular file of at most `max_bytes` (a FIFO, a device
or a folder is refused at once, without waiting for a writer), decodes it as UTF-8, scans
its nesting before a parser sees it (the parsers recurse: 50,000 `[` would end in a
RecursionError), parses it and walks the result: every number finite, every integer within
64 bits. Each failure is one line naming the file, the field and what is valid; the caller
passes the ValueError subclass it raises (GraspFileError, RigConfigError, ...).
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
import tomllib
from pathlib import Path
from typing import Any

MAX_BYTES = 1024 * 1024
"""Largest file read by default [bytes] (object, grasp, sweep and rig files are a few kB)."""

MAX_DEPTH = 32
"""Deepest nesting of lists and tables accepted (the tool's files nest 3 levels at most)."""

INT_LIMIT = 2**63
"""Integers must lie in (-INT_LIMIT, INT_LIMIT)."""

_JSON_TOKENS = re.compile(r'"(?:[^"\\]|\\.)*"|[\[\]{}]')
_TOML_TOKENS = re.compile(
    r'"""[\s\S]*?(?<!\\)"""|\'\'\'[\s\S]*?\'\'\'|"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*|[\[\]{}]'
)


def kind_of(path: Path) -> str:
    """"toml" for a .toml file, else "json"."""
    return "toml" if Path(path).suffix.lower() == ".toml" else "json"


def read_bounded(path, what: str, max_bytes: int = MAX_BYTES, error=ValueError,
                 where: str | None = None) -> bytes:
    """The bytes of a regular file of at most `max_bytes`; anything else is `error` (`where`
    names the file in it, default "WHAT PATH")."""
    path = Path(path)
    where = where or f"{what} {path}"
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise error(f"{where}: no such file") from None
    except OSError as exc:
        raise error(f"{where}: cannot be read ({exc.strerror})") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise error(f"{where}: not a regular file; not read")
        data = os.read(fd, max_bytes + 1)
    except OSError as exc:
        raise error(f"{where}: cannot be read ({exc.strerror})") from None
    finally:
        os.close(fd)
    if max(len(data), info.st_size) > max_bytes:
        raise error(f"{where}: more than the {max_bytes} bytes a {what} may have")
    return data


def decode(data: bytes, where: str, error=ValueError) -> str:
    """UTF-8 text; an undecodable byte names `where` and its offset."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(
            f"{where}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
            "save it as UTF-8"
        ) from None


def nesting_depth(text: str, kind: str, stop: int = MAX_DEPTH) -> int:
    """How deep lists and tables nest in `text` (brackets inside strings and comments do not
    count); the scan stops once the depth exceeds `stop`."""
    tokens = _TOML_TOKENS if kind == "toml" else _JSON_TOKENS
    depth = deepest = 0
    for m in tokens.finditer(text):
        c = m.group()
        if c == "[" or c == "{":
            depth += 1
            if depth > deepest:
                deepest = depth
                if deepest > stop:
                    break
        elif c == "]" or c == "}":
            depth = max(depth - 1, 0)
    return deepest


def _one_line(exc: Exception) -> str:
    return " ".join(str(exc).split())


def parse_text(text: str, kind: str, where: str, error=ValueError,
               max_depth: int = MAX_DEPTH) -> Any:
    """Parse JSON or TOML `text` (kind "json" or "toml", in either case: the message uses it
    as given) after the nesting scan, then check its numbers (see `check_numbers`); `where`
    names the source in errors."""
    label, kind = kind, kind.lower()  # messages name the format as the caller wrote it
    if nesting_depth(text, kind, max_depth) > max_depth:
        raise error(f"{where}: nested more than {max_depth} levels deep; not read")
    try:
        data = tomllib.loads(text) if kind == "toml" else json.loads(text)
    except (ValueError, RecursionError) as exc:  # JSONDecodeError, TOMLDecodeError, big ints
        raise error(f"{where} is not valid {label}: {_one_line(exc)}") from None
    check_numbers(data, where, error, max_depth)
    return data


def _name(path: tuple) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def check_numbers(data: Any, where: str, error=ValueError, max_depth: int = MAX_DEPTH) -> None:
    """Walk parsed data without recursion: nesting at most `max_depth` (dotted TOML keys can
    nest without brackets), every float finite, every integer within 64 bits."""
    stack: list[tuple[Any, tuple]] = [(data, ())]
    while stack:
        value, path = stack.pop()
        if len(path) > max_depth:
            raise error(f"{where}: nested more than {max_depth} levels deep; not read")
        if isinstance(value, dict):
            stack.extend((v, (*path, str(k))) for k, v in value.items())
        elif isinstance(value, list):
            stack.extend((v, (*path, i)) for i, v in enumerate(value))
        elif isinstance(value, bool):
            continue
        elif isinstance(value, float) and not math.isfinite(value):
            raise error(f"{where}: field {_name(path)!r} is {value}; numbers must be finite")
        elif isinstance(value, int) and not -INT_LIMIT < value < INT_LIMIT:
            raise error(f"{where}: field {_name(path)!r} is an integer beyond 64 bits; "
                        "give a number in range")


def read_document(path, what: str, kind: str | None = None, max_bytes: int = MAX_BYTES,
                  error=ValueError, where: str | None = None) -> Any:
    """Read, decode, scan, parse and check the file at `path` (see module doc). what: the
    kind of file, for messages ("grasp file"); kind: "json" or "toml" (default: by
    suffix); where: how messages name the file (default "WHAT PATH")."""
    path = Path(path)
    where = where or f"{what} {path}"
    data = read_bounded(path, what, max_bytes, error, where)
    text = decode(data, where, error)
    return parse_text(text, kind or kind_of(path), where, error)
