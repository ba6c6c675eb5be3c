"""`TickRecords`: a recording's ticks as a read-only sequence of TickRecords, built one at a
time on access from the decoded columns (`Recording.records()`), instead of a list of them
all (`Recording.frames()`), which for a long recording holds gigabytes of small arrays.

    records = read_recording(path).records()
    len(records), records[-1].time, records[10:20]      # TickRecords, built when asked
    records.column("wrist_target")                       # (n, 3), without building any
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tacdexgrasp.runtime.tick_record import TickRecord


class TickRecords(Sequence):
    """The ticks of a recording in order (see module doc); `frames`: the reader's `_Frames`
    (the columns of every TickRecord field, decoded once)."""

    def __init__(self, frames):
        self._frames = frames
        self.times = np.asarray(frames.rec.times, float)
        """(n,) sim_time of every tick [s]."""
        self.ticks = np.asarray(frames.rec.ticks, np.int64)
        """(n,) tick numbers."""

    def __len__(self) -> int:
        return self._frames.n

    def __getitem__(self, index):
        n = len(self)
        if isinstance(index, slice):
            return [self._frames.one(k) for k in range(*index.indices(n))]
        k = int(index)
        if k < 0:
            k += n
        if not 0 <= k < n:
            raise IndexError(f"tick index {index} out of range (0..{n - 1})")
        return self._frames.one(k)

    def column(self, name: str):
        """One TickRecord field for every tick: an array (n, ...) or a list (str fields);
        shared, not to be changed."""
        return self._frames.field(name)

    def one(self, k: int) -> TickRecord:
        return self[k]
