"""`once`: a property computed at its first read and kept on the instance (the controller's
per-tick value objects: contacts, contact sets).

Like `functools.cached_property`, without its lock (Python 3.11 takes one on every first
read): a non-data descriptor that stores the value in the instance's `__dict__`, so later
reads are plain attribute lookups. Works on frozen dataclasses (it writes `__dict__`
directly).
"""

from __future__ import annotations


class once:  # noqa: N801 - used as a decorator, like property
    """Decorator: `func(self)` computed once per instance (module doc)."""

    def __init__(self, func) -> None:
        self.func = func
        self.name = func.__name__
        self.__doc__ = func.__doc__

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        value = self.func(obj)
        obj.__dict__[self.name] = value
        return value
