"""The control lock: at most one browser commands the rig; the others watch.

The first client to connect takes control when nobody holds it. Any viewer can take over;
the change is reported to whoever it concerns through `on_change(previous, holder)`.
"""

from __future__ import annotations

import threading
from collections.abc import Callable


class ControlLock:
    """Who holds control (a viser client id, or None)."""

    def __init__(self, on_change: Callable[[int | None, int | None], None] | None = None):
        self._holder: int | None = None
        self._mutex = threading.Lock()
        self._on_change = on_change
        self.version = 0

    @property
    def holder(self) -> int | None:
        return self._holder

    def holds(self, client_id: int | None) -> bool:
        """Whether `client_id` may send commands that need control."""
        return client_id is not None and client_id == self._holder

    def _set(self, holder: int | None, only_if_free: bool = False) -> int | None:
        with self._mutex:
            previous = self._holder
            if only_if_free and previous is not None:
                return previous
            self._holder = holder
            changed = previous != holder
            if changed:
                self.version += 1
        if changed and self._on_change is not None:
            self._on_change(previous, holder)
        return previous

    def claim_if_free(self, client_id: int) -> bool:
        """Take control if nobody holds it; True if `client_id` holds it afterwards."""
        self._set(client_id, only_if_free=True)
        return self.holds(client_id)

    def take(self, client_id: int) -> int | None:
        """Take control (a take-over when someone else holds it); returns the previous holder."""
        return self._set(client_id)

    def release(self, client_id: int) -> bool:
        """Give control up, if `client_id` holds it."""
        with self._mutex:
            if self._holder != client_id:
                return False
        self._set(None)
        return True
