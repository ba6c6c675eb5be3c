"""Compaction of a closed recording: its many small per-block chunks merged into a few large
ones per entity, rewritten in place (through a temporary file and an atomic rename).

A recorder writes one chunk per entity and block of ticks, so that a kill loses little; at
30 Hz the console writes a block a second (a quarter second with a live viewer), i.e. about
70 chunks each time, and each chunk carries its Arrow schema and metadata: much of such a
file is framing, and reading it back means decoding every chunk. Compacted,
the file holds the same rows (every component, timeline and property, bit for bit) in about
one chunk per entity and `MAX_CHUNK_BYTES`, plus the viewer blueprint again. It costs about
0.1 ms per chunk read (a 9-minute console session in blocks of a second: 40k chunks, 3-9 s);
a process ended meanwhile leaves the original file whole (and '<name>.compacting', removed
by the next compaction of that file).
"""

from __future__ import annotations

import logging
import os
import warnings
from pathlib import Path

log = logging.getLogger("tacdexgrasp.recording")

MAX_CHUNK_BYTES = 4 << 20
"""[bytes] size of the merged chunks (the taxel tensors of ~25 s in one)."""
MAX_CHUNK_ROWS = 1 << 16
"""Rows of a merged chunk, at most."""


def _profile():
    from rerun.chunk import OptimizationProfile

    return OptimizationProfile(
        max_bytes=MAX_CHUNK_BYTES,
        max_rows=MAX_CHUNK_ROWS,
        max_rows_if_unsorted=MAX_CHUNK_ROWS,
        extra_passes=50,
    )


def compact_recording(path, blueprint=None) -> bool:
    """Rewrite the closed recording at `path` with merged chunks (see module doc); `blueprint`
    (a rerun Blueprint) is written with it again. Returns False, leaving the file as it was,
    when it cannot be compacted (e.g. it has no footer); never loses the original."""
    import rerun as rr

    path = Path(path)
    tmp = path.with_name(path.name + ".compacting")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            reader = rr.chunk.RrdReader(path)
            stores = reader.recordings()
            if len(stores) != 1:
                return False
            store = stores[0]
            merged = reader.stream(store=store).collect(optimize=_profile())
            out = rr.RecordingStream(store.application_id, recording_id=store.recording_id)
            out.set_sinks(rr.FileSink(str(tmp)))
            if blueprint is not None:
                out.send_blueprint(blueprint)
            out.send_chunks(merged)
            out.disconnect()
        os.replace(tmp, path)
        return True
    except Exception as exc:  # the original stays: a larger file, nothing lost
        log.warning("could not compact %s: %s", path, exc)
        return False
    finally:
        tmp.unlink(missing_ok=True)
