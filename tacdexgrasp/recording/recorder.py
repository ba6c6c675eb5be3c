"""`Recorder`: stream every TickRecord of an episode into a Rerun recording (.rrd).

    with Recorder.for_episode(config) as recorder:
        result = Episode(config).run(on_tick=recorder)
        recorder.finish(result)

Ticks are buffered and written in blocks (every `flush_interval` seconds of wall time or
`flush_every` ticks) as one Arrow batch with one chunk per entity (see `layout`; which
TickRecord field goes where and how: the table `mapping.FIELDS`), built straight from numpy:
per tick a few array copies, per block one batch, so a crash or a kill loses about the last
block at most. `log_surface` adds a deformable object's true surface at a tick (the console
does, every tick), written with the same block.
`last_flushed_tick` is the last tick known to be in the file. `close()` runs on `finish`, on
leaving the `with` block (also on Ctrl-C / an exception) and at interpreter exit; a SIGKILL
leaves a file without Rerun's end marker, possibly with a partial last message, which
`read_recording` reads up to there. The `tacdexgrasp` command turns SIGTERM into the same
clean exit as Ctrl-C (`app/cli.py`); a program of its own must install such a handler where
that matters (Python's default ends the process without cleanup).
"""

from __future__ import annotations

import atexit
import logging
import math
import subprocess
import time
import uuid
from datetime import datetime
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr

from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.objects import ObjectSpec, get_object
from tacdexgrasp.recording import layout as L
from tacdexgrasp.recording.compact import compact_recording
from tacdexgrasp.recording.encoding import TENSOR_DTYPES, Block, _any_value, _Encoder, _encoder
from tacdexgrasp.recording.link_poses import _LinkPoses
from tacdexgrasp.recording.mapping import DENSE, SPARSE
from tacdexgrasp.recording.naming import _reserve, recording_name
from tacdexgrasp.recording.scene import _static_chunks, draw_block
from tacdexgrasp.recording.viewer import (
    _free_port,
    _rerun_binary,
    _wait_for_port,
    serve_web_in_process,
    spawn_native,
    start_web_process,
    stop_process,
    web_viewer_url,
)
from tacdexgrasp.runtime.tick_record import TickRecord

log = logging.getLogger("tacdexgrasp.recording")

LIVE_MODES = (None, "web", "spawn")

FLUSH_INTERVAL = 0.25
"""[s] wall time after which buffered ticks are written: what a SIGKILL loses at most (plus
the block being written). Each block costs about 50 ms of encoding whatever its size, so a
much shorter interval slows a recorded headless run markedly."""

COMPACT = {"taxel_dtype": "float16", "link_every": 5}
"""Recorder options for compact recordings (the console's): taxel tensors as float16
(relative error <= 2**-11: <= 0.12 mN below 0.25 N, under the sensor's 1 mN noise; nothing
the replay or the what-if replay reads from them needs more) and the link frames, which
only Rerun's viewer draws (the replay computes them from the recorded float64 joint
angles), every fifth tick (about 6 Hz)."""


class Recorder:
    """Writes TickRecords to a .rrd file in the layout of `layout` (see module doc).

    path: the .rrd file. properties: {property name: {field: value}} sent at once (values
    that are not bool/int/float/str are stored as JSON). spec: the ObjectSpec, for the
    object's shape in the 3D view (optional). live: None (file only), "web" (a web viewer on
    127.0.0.1, see `viewer_url`) or "spawn" (the native viewer, when there is a display).
    flush_interval [s] (wall time), flush_every [ticks]: a block is written when either is
    reached, and at close: four times a second (FLUSH_INTERVAL) in a headless run (which
    runs faster than real time) and about every 8 ticks live at 30 Hz. A kill loses the ticks
    not yet handed over and, rarely, the block still being written (see `last_flushed_tick`).
    link_every: log the link transforms every that many ticks (1 = every tick).
    taxel_dtype: "float32" (default) or "float16" (half the size; see `COMPACT`).
    compact: on a clean close, rewrite the file with its chunks merged (`compact`: the same
    rows, a fraction of the framing; much faster to read).
    """

    def __init__(
        self,
        path,
        *,
        properties: dict | None = None,
        spec=None,
        live: str | None = None,
        flush_every: int = 300,
        flush_interval: float = FLUSH_INTERVAL,
        link_every: int = 1,
        taxel_dtype: str = "float32",
        compact: bool = True,
        web_port: int = 9090,
        grpc_port: int = 9876,
        open_browser: bool = False,
    ):
        if live not in LIVE_MODES:
            raise ValueError(f"live must be one of {LIVE_MODES}, got {live!r}")
        if int(flush_every) < 1 or int(link_every) < 1:
            raise ValueError("flush_every and link_every must be integers >= 1")
        if not flush_interval >= 0:
            raise ValueError(f"flush_interval must be >= 0 s, got {flush_interval!r}")
        if taxel_dtype not in TENSOR_DTYPES:
            valid = sorted(TENSOR_DTYPES)
            raise ValueError(f"taxel_dtype must be one of {valid}, got {taxel_dtype!r}")
        self.taxel_dtype = np.dtype(taxel_dtype)
        self.compact = bool(compact)
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.live = live
        self.flush_every = int(flush_every)
        self.flush_interval = float(flush_interval)
        self._next_flush = time.monotonic() + self.flush_interval
        self.link_every = int(link_every)
        self.viewer_url: str | None = None
        self._viewer: subprocess.Popen | None = None
        self.ticks_written = 0
        self.last_flushed_tick: int | None = None
        self._pending_tick: int | None = None
        self.closed = False
        self._properties_sent: set[str] = set()
        self._links = _LinkPoses()
        self._encoder: _Encoder | None = None
        self._buf: dict[str, np.ndarray] = {}
        self._n = 0
        self._sparse: dict[str, list] = {f.name: [] for f in SPARSE}  # (time, tick, text)
        self._last: dict[str, object] = {f.name: None for f in SPARSE}
        self._stage_names: list[str] = _stage_names()
        self._surface: list[tuple[float, int, np.ndarray]] = []  # (time, tick, vertices)
        self._surface_faces: np.ndarray | None = None
        self._surface_faces_sent = False

        self.rec = rr.RecordingStream(L.APPLICATION_ID, recording_id=str(uuid.uuid4()))
        self._open_sinks(live, web_port, grpc_port, open_browser)
        self.rec.send_recording_name(self.path.stem)
        self.rec.send_blueprint(L.blueprint())
        self._send_layout_property()
        for name, values in (properties or {}).items():
            self.send_property(name, values)
        self._log_static(spec)
        self.rec.flush(timeout_sec=0.0)
        atexit.register(self.close)

    @classmethod
    def for_episode(
        cls, config, directory="recordings", live: str | None = None, path=None, **options
    ) -> Recorder:
        """A recorder for an episode of `config` (EpisodeConfig), named readably in `directory`.

        The file is 'YYYYmmdd-HHMMSS_<object>_<method>.rrd' (a '-2', '-3' ... suffix when
        taken) unless `path` is given. Properties: object, method, scenario, seed, params,
        software version. Options go to `Recorder`.
        """
        from tacdexgrasp import __version__

        spec = config.object if isinstance(config.object, ObjectSpec) else None
        if spec is None:
            try:
                spec = get_object(config.object)
            except (ValueError, FileNotFoundError):
                spec = None
        object_name = spec.name if spec is not None else Path(str(config.object)).stem
        if path is None:
            path = _reserve(Path(directory), recording_name(object_name, config.method))
        started = datetime.now().astimezone().isoformat(timespec="seconds")
        properties = {
            L.PROP_EPISODE: {
                "object": object_name,
                "method": config.method,
                "scenario": config.scenario,
                "seed": int(config.seed),
                "vary_object": bool(config.vary_object),
                "software_version": __version__,
                "started": started,
                "external_grasp": config.external_grasp is not None,
            },
            L.PROP_PARAMS: config.params.flat(),  # scalars only: one property field each
        }
        return cls(path, properties=properties, spec=spec, live=live, **options)

    # -- sinks ------------------------------------------------------------------------------------
    def _open_sinks(self, live, web_port: int, grpc_port: int, open_browser: bool) -> None:
        sinks = [rr.FileSink(str(self.path))]
        if live == "web":
            sinks.append(self._start_web(web_port, grpc_port, open_browser))
        elif live == "spawn":
            spawned = spawn_native(self.rec, grpc_port, self.path)
            if spawned is not None:
                sink, self.viewer_url = spawned
                sinks.append(sink)
        self.rec.set_sinks(*sinks)

    def _start_web(self, web_port: int, grpc_port: int, open_browser: bool):
        """A gRPC server and web viewer on 127.0.0.1 (the rerun CLI); without the CLI, only an
        in-process gRPC server on 127.0.0.1 (`viewer.serve_web_in_process`)."""
        grpc_port, web_port = _free_port(grpc_port), _free_port(web_port)
        proxy = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
        binary = _rerun_binary()
        if binary is not None:
            self._viewer = start_web_process(binary, grpc_port, web_port)
            atexit.register(self.stop_viewer)
            try:
                _wait_for_port(grpc_port, self._viewer)
                _wait_for_port(web_port, self._viewer)
            except RuntimeError:
                self.stop_viewer()
                raise
            sink = rr.GrpcSink(proxy)
            self.viewer_url = web_viewer_url(web_port, proxy)
        else:  # everything on 127.0.0.1: a gRPC server, no web viewer (see the function)
            sink, self.viewer_url = serve_web_in_process(grpc_port, web_port, proxy)
        if open_browser:
            import webbrowser

            webbrowser.open(self.viewer_url)
        return sink

    def stop_viewer(self) -> None:
        """Stop the live web viewer (if any). It outlives `close()` so that the operator can
        keep looking at a finished episode; it also stops at interpreter exit."""
        if self._viewer is None:
            return
        atexit.unregister(self.stop_viewer)
        stop_process(self._viewer)
        self._viewer = None

    # -- static data and properties ---------------------------------------------------------------
    def send_property(self, name: str, values: dict) -> None:
        """A recording property: {field: value}; sent once per name (later calls are ignored)."""
        if name in self._properties_sent or self.closed:
            return
        fields = {k: _any_value(v) for k, v in values.items()}
        self.rec.send_property(name, rr.AnyValues(**fields))
        self._properties_sent.add(name)

    def _send_layout_property(self) -> None:
        from tacdexgrasp.hand.leap_hand import JOINT_NAMES

        self.send_property(
            L.PROP_LAYOUT,
            {
                "layout_name": L.LAYOUT_NAME,
                "layout_version": L.LAYOUT_VERSION,
                "stages": self._stage_names,
                "fingers": list(FINGERS),
                "joints": list(JOINT_NAMES),
                "links": self._links.links,
                "flush_every": self.flush_every,
                "flush_interval": self.flush_interval,
                "link_every": self.link_every,
                "taxel_dtype": self.taxel_dtype.name,
            },
        )

    def _log_static(self, spec) -> None:
        self.rec.send_chunks(_static_chunks(tuple(self._stage_names)))
        if spec is not None:
            self._log_object_shape(spec)

    def _log_object_shape(self, spec) -> None:
        color = tuple(int(255 * c) for c in spec.color[:3]) + (160,)
        s = spec.size
        along_x = rr.Quaternion(xyzw=[0.0, math.sqrt(0.5), 0.0, math.sqrt(0.5)])  # z -> x
        quat = [along_x] if spec.axis == "x" else None
        if spec.shape == "box":
            shape = rr.Boxes3D(half_sizes=[np.asarray(s) / 2], colors=[color], fill_mode="solid")
        elif spec.shape == "sphere":
            shape = rr.Ellipsoids3D(half_sizes=[[s[0]] * 3], colors=[color], fill_mode="solid")
        elif spec.shape == "cylinder":
            shape = rr.Cylinders3D(
                lengths=[s[1]], radii=[s[0]], quaternions=quat, colors=[color], fill_mode="solid"
            )
        elif spec.shape == "capsule":
            start = [-(s[1] / 2 - s[0]), 0, 0] if spec.axis == "x" else [0, 0, -(s[1] / 2 - s[0])]
            shape = rr.Capsules3D(
                lengths=[s[1] - 2 * s[0]],
                radii=[s[0]],
                translations=[start],
                quaternions=quat,
                colors=[color],
                fill_mode="solid",
            )
        else:
            try:
                ext = np.asarray(spec.extents)
            except Exception:  # a mesh file that cannot be read: draw nothing
                return
            shape = rr.Boxes3D(half_sizes=[ext / 2], colors=[color])
        self.rec.log(L.OBJECT_SHAPE, shape, static=True)
        if getattr(spec, "deformable", False):
            self.rec.log(L.OBJECT_SURFACE, rr.Mesh3D.from_fields(albedo_factor=color), static=True)

    # -- per tick ---------------------------------------------------------------------------------
    def _allocate(self, record: TickRecord) -> None:
        self._encoder = _encoder(tuple(np.shape(record.taxels)))
        self._shapes = {
            f.name: f.shape if f.shape is not None else np.shape(getattr(record, f.name))
            for f in DENSE
        }
        self._new_block()

    def _new_block(self) -> None:
        """Fresh buffers, one per dense field of `mapping.FIELDS` (and the stage index): Arrow
        wraps numpy memory without copying, and Rerun may still be encoding the previous block
        in its threads."""
        n = self.flush_every
        self._buf = {f.name: np.zeros((n, *self._shapes[f.name]), f.codec.dtype) for f in DENSE}
        self._buf["stage_index"] = np.zeros(n)

    def _shape_changed(self, record: TickRecord) -> bool:
        return any(
            f.shape is None and self._buf[f.name].shape[1:] != np.shape(getattr(record, f.name))
            for f in DENSE
        )

    def __call__(self, record: TickRecord) -> None:
        """Log one tick (use as Episode.run's on_tick)."""
        if self.closed:
            raise RuntimeError(f"recorder for {self.path} is closed")
        if self._encoder is None or self._shape_changed(record):
            if self._n:
                self.flush()
            self._allocate(record)
        b, i = self._buf, self._n
        for f in DENSE:
            b[f.name][i] = getattr(record, f.name)
        stage = str(record.stage)
        b["stage_index"][i] = self._stage_names.index(stage) if stage in self._stage_names else -1
        for f in SPARSE:
            value = getattr(record, f.name)
            rows = f.codec.rows(value, self._last[f.name])
            self._sparse[f.name] += [(record.time, record.tick, text) for text in rows]
            self._last[f.name] = value
        self._n += 1
        if self._n >= self.flush_every or time.monotonic() >= self._next_flush:
            self.flush()

    def log_surface(self, record: TickRecord, vertices, faces=None) -> None:
        """The true surface of a deformable object at `record`'s tick: vertices (k, 3) [m] in
        the world (`Episode.object_surface()`), faces (l, 3) vertex indices (needed with the
        first call; later ones may omit them). Written with the block of that tick, to
        `layout.OBJECT_SURFACE`; read back with `Recording.surfaces()`."""
        if self.closed:
            raise RuntimeError(f"recorder for {self.path} is closed")
        v = np.asarray(vertices, np.float32).reshape(-1, 3)
        if self._surface_faces is None:
            if faces is None:
                raise ValueError("log_surface: the first call needs the faces")
            self._surface_faces = np.asarray(faces, np.uint32).reshape(-1, 3)
        if len(self._surface_faces) and int(self._surface_faces.max()) >= len(v):
            raise ValueError(f"log_surface: faces index vertex >= {len(v)}")
        self._surface.append((float(record.time), int(record.tick), v.copy()))

    # -- writing ----------------------------------------------------------------------------------
    def flush(self, wait: bool = False) -> None:
        """Write the buffered ticks.

        Pipelined: first wait for the previous write to reach the file (it has had a whole
        block's time to finish in Rerun's threads), then hand this block over without
        waiting, unless `wait`. `last_flushed_tick` is the last tick known to be in the file.
        """
        if self.closed:
            return
        self._next_flush = time.monotonic() + self.flush_interval
        self.rec.flush()
        self.last_flushed_tick = self._pending_tick
        self._hand_over()
        if wait:
            self.rec.flush()
            self.last_flushed_tick = self._pending_tick
        else:
            self.rec.flush(timeout_sec=0.0)

    def _hand_over(self) -> None:
        """Send the buffered block to Rerun (which writes it in its own threads)."""
        n = self._n
        if n:
            self.rec.send_record_batch(self._dense_batch(n))
            self._send_sparse()
            self.ticks_written += n
            self._pending_tick = int(self._buf["tick"][n - 1])
            self._n = 0
            self._new_block()
        self._send_surface()  # also one logged after its tick's block was handed over

    def _dense_batch(self, n: int) -> pa.RecordBatch:
        block = Block(
            self._encoder, {k: v[:n] for k, v in self._buf.items()}, n, self.taxel_dtype
        )
        for f in DENSE:
            f.codec.encode(block.buffers[f.name], block)
        draw_block(block, self._links, self.link_every)
        return block.record_batch()

    def _send_sparse(self) -> None:
        for f in SPARSE:
            rows = self._sparse[f.name]
            if rows:
                index = [
                    rr.TimeColumn(L.TIME, duration=np.array([r[0] for r in rows])),
                    rr.TimeColumn(L.TICK, sequence=np.array([r[1] for r in rows], np.int64)),
                ]
                f.codec.send(self.rec, index, [r[2] for r in rows])
                rows.clear()

    def _send_surface(self) -> None:
        rows = self._surface
        if not rows:
            return
        index = [
            rr.TimeColumn(L.TIME, duration=np.array([r[0] for r in rows])),
            rr.TimeColumn(L.TICK, sequence=np.array([r[1] for r in rows], np.int64)),
        ]
        counts = [len(r[2]) for r in rows]
        columns = rr.Mesh3D.columns(vertex_positions=np.concatenate([r[2] for r in rows]))
        self.rec.send_columns(L.OBJECT_SURFACE, index, columns.partition(counts))
        if not self._surface_faces_sent:  # the faces once, at the first tick logged
            faces = self._surface_faces
            first = [
                rr.TimeColumn(L.TIME, duration=np.array([rows[0][0]])),
                rr.TimeColumn(L.TICK, sequence=np.array([rows[0][1]], np.int64)),
            ]
            faces_column = rr.Mesh3D.columns(triangle_indices=faces).partition([len(faces)])
            self.rec.send_columns(L.OBJECT_SURFACE, first, faces_column)
            self._surface_faces_sent = True
        self._surface = []

    # -- the end ----------------------------------------------------------------------------------
    def finish(self, result=None) -> Path:
        """Write the outcome (EpisodeResult.summary()) and close; returns the file's path."""
        summary = dict(result.summary()) if result is not None else {}
        self._close("finished" if result is not None else "closed", summary)
        return self.path

    def close(self) -> None:
        """Flush what is buffered, write an outcome saying the episode did not finish, close."""
        self._close("closed", {})

    def _close(self, status: str, summary: dict) -> None:
        if self.closed:
            return
        try:
            self._hand_over()
            self.send_property(L.PROP_OUTCOME, {"status": status, **summary})
        finally:
            self.closed = True
            atexit.unregister(self.close)
            self.rec.disconnect()  # flushes everything, writes the end marker and footer
            self.last_flushed_tick = self._pending_tick
        if self.compact:
            compact_recording(self.path, L.blueprint())

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            reason = "interrupted" if issubclass(exc_type, KeyboardInterrupt) else "error"
            self._close(reason, {"error": f"{exc_type.__name__}: {exc}"})


def _stage_names() -> list[str]:
    try:
        from tacdexgrasp.episode import Stage
    except ImportError:  # pragma: no cover
        return []
    return [s.value for s in Stage]
