"""`Recorder`: stream every TickRecord of an episode into a Rerun recording (.rrd).

    with Recorder.for_episode(config) as recorder:
        result = Episode(config).run(on_tick=recorder)
        recorder.finish(result)

Ticks are buffered and written in blocks (every `flush_interval` seconds of wall time or
`flush_every` ticks) as one Arrow batch with one chunk per entity (see `layout`), built
straight from numpy: per tick a few array copies, per block one batch, so a crash or a kill
loses about the last block at most.
`last_flushed_tick` is the last tick known to be in the file. `close()` runs on `finish`, on
leaving the `with` block (also on Ctrl-C / an exception) and at interpreter exit; a SIGKILL
leaves a file without Rerun's end marker, possibly with a partial last message, which
`read_recording` reads up to there. SIGTERM is not handled (Python's default kills without
cleanup): install a handler that raises SystemExit where that matters.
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

from tacdexgrasp.recording import layout as L

# Re-exported: these lived here before the split, and callers import them from this module.
from tacdexgrasp.recording.encoding import (  # noqa: F401
    _any_value,
    _col_major,
    _Encoder,
    _encoder,
    _offsets,
    _steps,
)
from tacdexgrasp.recording.link_poses import (  # noqa: F401
    _LinkPoses,
    _quat_xyzw,
    _rpy_matrix,
    _urdf_visuals,
)
from tacdexgrasp.recording.naming import _reserve, _safe, recording_name  # noqa: F401
from tacdexgrasp.recording.scene import _cones, _static_archetypes, _static_chunks  # noqa: F401
from tacdexgrasp.recording.viewer import (  # noqa: F401
    _die_with_parent,
    _free_port,
    _has_display,
    _rerun_binary,
    _wait_for_port,
    serve_web_in_process,
    spawn_native,
    start_web_process,
    stop_process,
    web_viewer_url,
)
from tacdexgrasp.tick_record import TickRecord
from tacdexgrasp.types import FINGERS

log = logging.getLogger("tacdexgrasp.recording")

LIVE_MODES = (None, "web", "spawn")


class Recorder:
    """Writes TickRecords to a .rrd file in the layout of `layout` (see module doc).

    path: the .rrd file. properties: {property name: {field: value}} sent at once (values
    that are not bool/int/float/str are stored as JSON). spec: the ObjectSpec, for the
    object's shape in the 3D view (optional). live: None (file only), "web" (a web viewer on
    127.0.0.1, see `viewer_url`) or "spawn" (the native viewer, when there is a display).
    flush_interval [s] (wall time), flush_every [ticks]: a block is written when either is
    reached, and at close: about twice a second in a headless run (which runs faster than
    real time) and every 15 ticks live at 30 Hz. A kill loses the ticks not yet handed over
    and, rarely, the block still being written (see `last_flushed_tick`).
    link_every: log the link transforms every that many ticks (1 = every tick).
    """

    def __init__(
        self,
        path,
        *,
        properties: dict | None = None,
        spec=None,
        live: str | None = None,
        flush_every: int = 300,
        flush_interval: float = 0.5,
        link_every: int = 1,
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
        self._sparse: dict[str, list] = {"stage": [], "status": [], "note": [], "events": []}
        self._last = {"stage": None, "status": None, "note": None}
        self._stage_names: list[str] = _stage_names()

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
        from tacdexgrasp.sim.objects import ObjectSpec, get_object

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
            L.PROP_PARAMS: config.params.to_dict(),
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
        """A gRPC server and web viewer on 127.0.0.1 (the rerun CLI, else in-process)."""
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
        else:
            sink = serve_web_in_process(grpc_port, web_port, proxy)
        self.viewer_url = web_viewer_url(web_port, proxy)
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
        from tacdexgrasp.leap_hand import JOINT_NAMES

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

    # -- per tick ---------------------------------------------------------------------------------
    def _allocate(self, record: TickRecord) -> None:
        self._encoder = _encoder(tuple(np.shape(record.taxels)))
        self._taxel_shape = np.shape(record.taxels)
        self._new_block()

    def _new_block(self) -> None:
        """Fresh buffers: Arrow wraps numpy memory without copying, and Rerun may still be
        encoding the previous block in its threads."""
        n = self.flush_every
        shapes = {
            "time": (),
            "tick": (),
            "q": (16,),
            "q_target": (16,),
            "wrist_p": (3,),
            "wrist_R": (3, 3),
            "wrist_target": (3,),
            "obj_p": (3,),
            "obj_R": (3, 3),
            "in_contact": (4,),
            "points": (4, 3),
            "normals": (4, 3),
            "measured": (4, 3),
            "target": (4, 3),
            "has_target": (4,),
            "ratio": (4,),
            "at_limit": (4,),
            "est": (4,),
            "gravity": (3,),
            "times": (2,),
            "held": (),
            "stage_index": (),
        }
        self._buf = {k: np.zeros((n, *s)) for k, s in shapes.items()}
        self._buf["taxels"] = np.zeros((n, *self._taxel_shape), np.float32)

    def __call__(self, record: TickRecord) -> None:
        """Log one tick (use as Episode.run's on_tick)."""
        if self.closed:
            raise RuntimeError(f"recorder for {self.path} is closed")
        if self._encoder is None or self._buf["taxels"].shape[1:] != np.shape(record.taxels):
            if self._n:
                self.flush()
            self._allocate(record)
        b, i = self._buf, self._n
        b["time"][i], b["tick"][i] = record.time, record.tick
        b["q"][i], b["q_target"][i] = record.q, record.q_target
        b["wrist_p"][i], b["wrist_R"][i] = record.wrist_position, record.wrist_rotation
        b["wrist_target"][i] = record.wrist_target
        b["obj_p"][i], b["obj_R"][i] = record.object_position, record.object_rotation
        b["in_contact"][i], b["points"][i] = record.in_contact, record.contact_points
        b["normals"][i], b["measured"][i] = record.normals, record.measured_forces
        b["target"][i], b["has_target"][i] = record.target_forces, record.has_target
        b["ratio"][i], b["at_limit"][i] = record.force_ratio, record.at_limit
        b["taxels"][i] = record.taxels
        b["est"][i] = (record.mu_est, record.mu_true, record.mass_est, record.mass_true)
        b["gravity"][i] = record.gravity_est
        b["times"][i] = (record.solve_time_s, record.tick_time_s)
        b["held"][i] = record.held
        stage = str(record.stage)
        try:
            b["stage_index"][i] = self._stage_names.index(stage)
        except ValueError:
            b["stage_index"][i] = -1
        stamp = (record.time, record.tick)
        for key, value in (
            ("stage", stage),
            ("status", record.solver_status),
            ("note", record.note),
        ):
            if value != self._last[key]:
                self._sparse[key].append((*stamp, str(value)))
                self._last[key] = value
        for text in record.events:
            self._sparse["events"].append((*stamp, str(text)))
        self._n += 1
        if self._n >= self.flush_every or time.monotonic() >= self._next_flush:
            self.flush()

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

    def _dense_batch(self, n: int) -> pa.RecordBatch:
        enc, b = self._encoder, {k: v[:n] for k, v in self._buf.items()}
        fields, arrays = [], []

        def add(entity, component, array):
            fields.append(enc.field(entity, component))
            arrays.append(array)

        ones = np.ones(n, np.int32)
        fields += [
            pa.field(
                L.TIME,
                pa.duration("ns"),
                metadata={b"rerun:kind": b"index", b"rerun:index_name": L.TIME.encode()},
            ),
            pa.field(
                L.TICK,
                pa.int64(),
                metadata={b"rerun:kind": b"index", b"rerun:index_name": L.TICK.encode()},
            ),
        ]
        arrays += [
            pa.array(np.round(b["time"] * 1e9).astype(np.int64), pa.duration("ns")),
            pa.array(b["tick"].astype(np.int64)),
        ]
        # Poses.
        for entity, p, R in (
            (L.HAND, b["wrist_p"], b["wrist_R"]),
            (L.OBJECT, b["obj_p"], b["obj_R"]),
        ):
            add(entity, "Transform3D:translation", enc.vectors("Transform3D:translation", p, ones))
            add(
                entity, "Transform3D:mat3x3", enc.vectors("Transform3D:mat3x3", _col_major(R), ones)
            )
        add(
            L.WRIST_TARGET,
            "Points3D:positions",
            enc.vectors("Points3D:positions", b["wrist_target"], ones),
        )
        rows = np.flatnonzero((b["tick"].astype(np.int64) % self.link_every) == 0)
        link_counts = np.zeros(n, np.int32)
        link_counts[rows] = 1
        if len(rows):
            pos, rot = self._links.compute(b["q"][rows])
            for j, link in enumerate(self._links.links):
                entity = L.link_path(link)
                add(
                    entity,
                    "Transform3D:translation",
                    enc.vectors("Transform3D:translation", pos[:, j], link_counts),
                )
                add(
                    entity,
                    "Transform3D:mat3x3",
                    enc.vectors("Transform3D:mat3x3", _col_major(rot[:, j]), link_counts),
                )
        # Contacts, arrows and cones (fingers in contact only).
        mask = b["in_contact"] > 0.5
        counts = mask.sum(axis=1).astype(np.int32)
        fid = np.nonzero(mask)[1]
        p, nrm = b["points"][mask], b["normals"][mask]
        add(L.CONTACTS, "Points3D:positions", enc.vectors("Points3D:positions", p, counts))
        add(L.CONTACTS, "Points3D:class_ids", enc.class_ids("Points3D:class_ids", fid, counts))
        add(
            L.NORMALS,
            "Arrows3D:origins",
            enc.vectors("Arrows3D:origins", p - nrm * L.NORMAL_LENGTH, counts),
        )
        add(
            L.NORMALS,
            "Arrows3D:vectors",
            enc.vectors("Arrows3D:vectors", nrm * L.NORMAL_LENGTH, counts),
        )
        add(L.NORMALS, "Arrows3D:class_ids", enc.class_ids("Arrows3D:class_ids", fid, counts))
        f_meas = b["measured"][mask] * L.ARROW_SCALE
        add(
            L.ARROWS_MEASURED,
            "Arrows3D:origins",
            enc.vectors("Arrows3D:origins", p - f_meas, counts),
        )
        add(L.ARROWS_MEASURED, "Arrows3D:vectors", enc.vectors("Arrows3D:vectors", f_meas, counts))
        add(
            L.ARROWS_MEASURED,
            "Arrows3D:class_ids",
            enc.class_ids("Arrows3D:class_ids", fid, counts),
        )
        tmask = mask & (b["has_target"] > 0.5)
        tcounts = tmask.sum(axis=1).astype(np.int32)
        f_tgt = b["target"][tmask] * L.ARROW_SCALE
        p_t = b["points"][tmask]
        add(
            L.ARROWS_TARGET,
            "Arrows3D:origins",
            enc.vectors("Arrows3D:origins", p_t - f_tgt, tcounts),
        )
        add(L.ARROWS_TARGET, "Arrows3D:vectors", enc.vectors("Arrows3D:vectors", f_tgt, tcounts))
        add(
            L.ARROWS_TARGET,
            "Arrows3D:class_ids",
            enc.class_ids("Arrows3D:class_ids", np.nonzero(tmask)[1], tcounts),
        )
        mu = np.repeat(b["est"][:, 0], counts)
        points, strip_lengths = _cones(p, nrm, np.where(np.isfinite(mu), mu, 0.0))
        add(L.CONES, "LineStrips3D:strips", enc.strips(points, strip_lengths, counts * 5))
        add(
            L.CONES,
            "LineStrips3D:class_ids",
            enc.class_ids("LineStrips3D:class_ids", np.repeat(fid, 5), counts * 5),
        )
        # Taxels.
        add(L.TAXELS, "Tensor:data", enc.tensors(b["taxels"]))
        # Scalars.
        normal_t = np.einsum("nij,nij->ni", b["target"], b["normals"])
        normal_m = np.einsum("nij,nij->ni", b["measured"], b["normals"])
        flags = np.stack([b["in_contact"], b["has_target"], b["at_limit"]], axis=2)
        from tacdexgrasp.leap_hand import FINGER_JOINTS

        for k, f in enumerate(FINGERS):
            j = list(FINGER_JOINTS[f])
            add(L.joints_q(f), "Scalars:scalars", enc.scalars(b["q"][:, j]))
            add(L.joints_q_target(f), "Scalars:scalars", enc.scalars(b["q_target"][:, j]))
            add(L.force_target(f), "Scalars:scalars", enc.scalars(b["target"][:, k]))
            add(L.force_measured(f), "Scalars:scalars", enc.scalars(b["measured"][:, k]))
            add(
                L.force_normal(f),
                "Scalars:scalars",
                enc.scalars(np.stack([normal_t[:, k], normal_m[:, k]], 1)),
            )
            add(L.force_ratio(f), "Scalars:scalars", enc.scalars(b["ratio"][:, k : k + 1]))
            add(L.contact_flags(f), "Scalars:scalars", enc.scalars(flags[:, k]))
        add(L.MU, "Scalars:scalars", enc.scalars(b["est"][:, 0:2]))
        add(L.MASS, "Scalars:scalars", enc.scalars(b["est"][:, 2:4]))
        add(L.GRAVITY_EST, "Scalars:scalars", enc.scalars(b["gravity"]))
        add(L.SOLVER_TIME, "Scalars:scalars", enc.scalars(b["times"]))
        add(L.SOLVER_HELD, "Scalars:scalars", enc.scalars(b["held"][:, None]))
        add(L.STAGE_INDEX, "Scalars:scalars", enc.scalars(b["stage_index"][:, None]))
        return pa.RecordBatch.from_arrays(arrays, schema=pa.schema(fields))

    def _send_sparse(self) -> None:
        def index(rows):
            t = np.array([r[0] for r in rows])
            k = np.array([r[1] for r in rows], np.int64)
            return [rr.TimeColumn(L.TIME, duration=t), rr.TimeColumn(L.TICK, sequence=k)]

        sp = self._sparse
        if sp["stage"]:
            self.rec.send_columns(
                L.STAGE,
                index(sp["stage"]),
                rr.StateChange.columns(state=[r[2] for r in sp["stage"]]),
            )
        if sp["status"]:
            self.rec.send_columns(
                L.SOLVER_STATUS,
                index(sp["status"]),
                rr.StateChange.columns(state=[r[2] for r in sp["status"]]),
            )
        if sp["note"]:
            self.rec.send_columns(
                L.SOLVER_NOTE,
                index(sp["note"]),
                rr.TextLog.columns(
                    text=[r[2] for r in sp["note"]], level=["DEBUG"] * len(sp["note"])
                ),
            )
        if sp["events"]:
            levels = [_event_level(r[2]) for r in sp["events"]]
            self.rec.send_columns(
                L.EVENTS,
                index(sp["events"]),
                rr.TextLog.columns(text=[r[2] for r in sp["events"]], level=levels),
            )
        for rows in sp.values():
            rows.clear()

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


def _event_level(text: str) -> str:
    if text.startswith("stage "):
        return "INFO"
    if text.startswith(("added ", "push ", "friction")):
        return "WARN"
    return "INFO"
