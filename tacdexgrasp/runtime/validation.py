"""Checks of the names a run, a bench or a sweep is given: rig kinds, one of a set of choices,
lists of names, objects (built-in names or files). Each bad value is a one-line ValueError
naming the field and the valid values."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from tacdexgrasp.objects import BUILTIN_OBJECTS, get_object


def rig_kinds() -> tuple[str, ...]:
    """The valid rig kinds (tacdexgrasp.runtime.rigs.SIM_RIG_KINDS)."""
    from tacdexgrasp.runtime.rigs import SIM_RIG_KINDS

    return tuple(SIM_RIG_KINDS)


def check_choice(field: str, value: str, valid: Iterable[str]) -> str:
    """`value` if it is one of `valid`, else ValueError naming the field and the valid values."""
    valid = tuple(valid)
    if value not in valid:
        raise ValueError(f"{field}: unknown name {value!r}; valid: {', '.join(valid)}")
    return value


def split_names(field: str, values: Iterable[str] | str) -> list[str]:
    """Names from a list and/or comma-separated strings, in order, without repeats."""
    if isinstance(values, str):
        values = [values]
    out: list[str] = []
    for value in values:
        for name in str(value).split(","):
            name = name.strip()
            if name and name not in out:
                out.append(name)
    if not out:
        raise ValueError(f"{field}: give at least one name")
    return out


def one_line(exc: Exception) -> str:
    """The exception's message on one line (for a one-line error)."""
    return " ".join(str(exc).split())


def resolve_objects(objects: Iterable[str] | str) -> dict[str, str]:
    """Object names or files -> {object name: what a Job loads (built-in key or file path)}.

    Raises ValueError naming `objects` and the valid names for an unknown one.
    """
    out: dict[str, str] = {}
    for item in split_names("objects", objects):
        try:
            spec = get_object(item)
        except (ValueError, FileNotFoundError) as exc:
            raise ValueError(f"objects: {one_line(exc)}") from None
        if spec is BUILTIN_OBJECTS.get(spec.name):
            source = spec.name
        else:
            source = str(Path(item).expanduser().resolve())
        if spec.name in out and out[spec.name] != source:
            raise ValueError(f"objects: two objects are named {spec.name!r} ({item!r})")
        out[spec.name] = source
    return out
