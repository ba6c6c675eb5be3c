"""What the console tells the operator: notices (outcomes of commands, errors included) and
the one message the status line shows while it is still true."""

from __future__ import annotations

import time
from dataclasses import dataclass

from app.console.commands import Refused

MESSAGE_AGE = 20.0
"""[s] wall time after which an operator message (not an error) is no longer shown."""


@dataclass(frozen=True)
class Notice:
    """A message for the operator: to one client (client_id) or everyone (None)."""

    text: str
    is_error: bool = False
    client_id: int | None = None
    command: str = ""
    alert: bool = False  # not an error, but shown in red (the E-stop)


class MessageBoard:
    """The last message for the operator, the stage it was given in and when [perf_counter s]."""

    def __init__(self):
        self.text, self.is_error = "", False
        self._stage = ""
        self._wall = 0.0

    def post(self, text: str, is_error: bool, stage: str) -> None:
        self.text, self.is_error = text, bool(is_error)
        self._stage = stage
        self._wall = time.perf_counter()

    def shown(self, stage: str) -> tuple[str, bool]:
        """The message still true now: a non-error message only while the stage it was given
        in lasts (and for at most MESSAGE_AGE s); errors for MESSAGE_AGE s."""
        if not self.text:
            return "", False
        if time.perf_counter() - self._wall > MESSAGE_AGE:
            return "", False
        if not self.is_error and self._stage != stage:
            return "", False
        return self.text, self.is_error


def is_bug(exc: BaseException) -> bool:
    """An exception that is not a refusal or bad input (it is logged with its traceback)."""
    return not isinstance(exc, (Refused, ValueError, FileNotFoundError, RuntimeError, OSError))
