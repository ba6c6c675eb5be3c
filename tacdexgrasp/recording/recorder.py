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
import functools
import json
import logging
import math
import os
import re
import shutil
import socket
import subprocess
import sys
import time
import uuid
import xml.etree.ElementTree as ET
from datetime import datetime
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr

from tacdexgrasp.leap_hand import URDF_PATH
from tacdexgrasp.recording import layout as L
from tacdexgrasp.tick_record import TickRecord
from tacdexgrasp.types import FINGERS

log = logging.getLogger("tacdexgrasp.recording")

LIVE_MODES = (None, "web", "spawn")


# -- Arrow encoding of per-tick columns ----------------------------------------------------------
class _Encoder:
    """Builds Rerun-typed Arrow columns straight from numpy blocks (one batch per flush).

    The Arrow types and component metadata are copied from one-row chunks made with the
    official archetype API, so the columns match what `rr.log` would write.
    """

    def __init__(self, taxel_shape: tuple[int, ...]):
        idx = [rr.TimeColumn(L.TICK, sequence=[0])]
        z3 = np.zeros((1, 3))
        probes = [
            rr.Scalars.columns(scalars=[0.0]),
            rr.Transform3D.columns(translation=z3, mat3x3=np.eye(3)[None]),
            rr.Points3D.columns(positions=z3, class_ids=[0]),
            rr.Arrows3D.columns(vectors=z3, origins=z3, class_ids=[0]),
            rr.LineStrips3D.columns(strips=[np.zeros((2, 3))], class_ids=[0]),
        ]
        self.fields: dict[str, pa.Field] = {}
        self._cache: dict[tuple[str, str], pa.Field] = {}
        for cols in probes:
            self._learn(rr.chunk.Chunk.from_columns("probe", idx, cols))
        tensor = rr.Tensor(np.zeros(taxel_shape, np.float32), dim_names=L.TAXEL_DIMS)
        batch = next(
            b for b in tensor.as_component_batches() if "data" in str(b.component_descriptor())
        )
        desc = batch.component_descriptor()
        self.fields["Tensor:data"] = pa.field(
            "Tensor:data",
            pa.list_(batch.as_arrow_array().type),
            metadata={
                b"rerun:kind": b"data",
                b"rerun:archetype": desc.archetype.encode(),
                b"rerun:component": desc.component.encode(),
                b"rerun:component_type": desc.component_type.encode(),
            },
        )

    def _learn(self, chunk) -> None:
        for f in chunk.to_record_batch().schema:
            if (f.metadata or {}).get(b"rerun:kind") == b"data":
                self.fields[f.name] = f

    def field(self, entity: str, component: str) -> pa.Field:
        """The Arrow field of `component` on `entity` (cached)."""
        key = (entity, component)
        if key not in self._cache:
            t = self.fields[component]
            meta = dict(t.metadata)
            meta[b"rerun:entity_path"] = ("/" + entity).encode()
            self._cache[key] = pa.field(f"/{entity}:{component}", t.type, metadata=meta)
        return self._cache[key]

    # Arrays ------------------------------------------------------------------------------
    def scalars(self, values: np.ndarray) -> pa.Array:
        """(n, w) float64 -> list<double>, one row of w scalars per tick."""
        n, w = values.shape
        offsets = _steps(n, w)
        flat = pa.array(np.ascontiguousarray(values, dtype=np.float64).reshape(-1))
        return pa.ListArray.from_arrays(offsets, flat, type=self.fields["Scalars:scalars"].type)

    def vectors(self, component: str, flat: np.ndarray, counts: np.ndarray) -> pa.Array:
        """(m, k) values split into rows of `counts` items -> list<fixed_size_list<f32>[k]>."""
        list_type = self.fields[component].type
        inner = pa.FixedSizeListArray.from_arrays(
            pa.array(np.ascontiguousarray(flat, dtype=np.float32).reshape(-1)),
            type=list_type.value_type,
        )
        return pa.ListArray.from_arrays(_offsets(counts), inner, type=list_type)

    def class_ids(self, component: str, ids: np.ndarray, counts: np.ndarray) -> pa.Array:
        list_type = self.fields[component].type
        values = pa.array(np.asarray(ids, dtype=np.uint16), type=list_type.value_type)
        return pa.ListArray.from_arrays(_offsets(counts), values, type=list_type)

    def strips(self, points: np.ndarray, strip_lengths: np.ndarray, counts: np.ndarray):
        """Line strips: points (p, 3), points per strip, strips per row."""
        list_type = self.fields["LineStrips3D:strips"].type
        strip_type = list_type.value_type
        point_type = strip_type.value_type
        inner = pa.FixedSizeListArray.from_arrays(
            pa.array(np.ascontiguousarray(points, dtype=np.float32).reshape(-1)), type=point_type
        )
        strips = pa.ListArray.from_arrays(_offsets(strip_lengths), inner, type=strip_type)
        return pa.ListArray.from_arrays(_offsets(counts), strips, type=list_type)

    def tensors(self, block: np.ndarray) -> pa.Array:
        """(n, *shape) float32 -> list<TensorData>, one tensor per tick."""
        list_type = self.fields["Tensor:data"].type
        struct_type = list_type.value_type
        n, shape = block.shape[0], block.shape[1:]
        size = int(np.prod(shape))
        shape_f, names_f, buffer_f = (struct_type.field(i) for i in range(3))
        shapes = pa.ListArray.from_arrays(
            pa.array(np.arange(0, n * len(shape) + 1, len(shape), dtype=np.int32)),
            pa.array(np.tile(np.asarray(shape, np.uint64), n), type=shape_f.type.value_type),
            type=shape_f.type,
        )
        names = pa.ListArray.from_arrays(
            pa.array(np.arange(0, n * len(shape) + 1, len(shape), dtype=np.int32)),
            pa.array(list(L.TAXEL_DIMS) * n, type=names_f.type.value_type),
            type=names_f.type,
        )
        union_type = buffer_f.type
        children = []
        f32_code = None
        for i in range(union_type.num_fields):
            child = union_type.field(i)
            if child.name == "F32":
                f32_code = union_type.type_codes[i]
                values = pa.array(np.ascontiguousarray(block, np.float32).reshape(-1))
                offsets = pa.array(np.arange(0, n * size + 1, size, dtype=np.int32))
                children.append(pa.ListArray.from_arrays(offsets, values, type=child.type))
            else:
                children.append(pa.array([], type=child.type))
        buffers = pa.Array.from_buffers(
            union_type,
            n,
            [
                None,
                pa.py_buffer(np.full(n, f32_code, np.int8)),
                pa.py_buffer(np.arange(n, dtype=np.int32)),
            ],
            children=children,
        )
        structs = pa.StructArray.from_arrays(
            [shapes, names, buffers], fields=[shape_f, names_f, buffer_f]
        )
        return pa.ListArray.from_arrays(
            pa.array(np.arange(n + 1, dtype=np.int32)), structs, type=list_type
        )


@functools.lru_cache(maxsize=8)
def _encoder(taxel_shape: tuple[int, ...]) -> _Encoder:
    """One encoder per taxel shape and process (it only holds Arrow types)."""
    return _Encoder(taxel_shape)


@functools.lru_cache(maxsize=64)
def _steps(n: int, step: int) -> pa.Array:
    """Offsets 0, step, 2 step, ... n step (int32), shared by columns of the same shape."""
    return pa.array(np.arange(n + 1, dtype=np.int32) * step)


def _offsets(counts) -> pa.Array:
    counts = np.asarray(counts)
    if len(counts) and counts.min() == counts.max():
        return _steps(len(counts), int(counts[0]))
    out = np.zeros(len(counts) + 1, np.int32)
    np.cumsum(counts, out=out[1:])
    return pa.array(out)


# -- the hand's links ----------------------------------------------------------------------------
def _rpy_matrix(rpy) -> np.ndarray:
    """URDF rpy (extrinsic X, Y, Z) -> rotation matrix."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Rotation matrix -> quaternion (x, y, z, w)."""
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1.0 + R[0, 0] - R[1, 1] - R[2, 2])) / 2, R[2, 1] - R[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] + R[1, 1] - R[2, 2])) / 2, R[0, 2] - R[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] - R[1, 1] + R[2, 2])) / 2, R[1, 0] - R[0, 1])
    return np.array([x, y, z, w])


@functools.cache
def _urdf_visuals(path: Path) -> dict[str, list[tuple[str, tuple, np.ndarray, np.ndarray, tuple]]]:
    """Per link: (shape, size, origin xyz, rotation, rgba) of each box/cylinder/sphere visual."""
    out: dict[str, list] = {}
    for link in ET.parse(path).getroot().iter("link"):
        visuals = out.setdefault(link.get("name"), [])
        for vis in link.iter("visual"):
            origin = vis.find("origin")
            xyz = np.array(
                [
                    float(v)
                    for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()
                ]
            )
            rpy = [
                float(v)
                for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()
            ]
            color = vis.find("material/color")
            rgba = (
                tuple(float(c) for c in color.get("rgba").split())
                if color is not None
                else (0.5, 0.5, 0.5, 1.0)
            )
            geom = vis.find("geometry")
            for shape in ("box", "cylinder", "sphere"):
                g = geom.find(shape) if geom is not None else None
                if g is None:
                    continue
                if shape == "box":
                    size = tuple(float(v) for v in g.get("size").split())
                elif shape == "cylinder":
                    size = (float(g.get("radius")), float(g.get("length")))
                else:
                    size = (float(g.get("radius")),)
                visuals.append((shape, size, xyz, _rpy_matrix(rpy), rgba))
    return out


class _LinkPoses:
    """Palm-frame poses of the hand's links from q, through HandKinematics' Pinocchio model."""

    def __init__(self):
        import pinocchio as pin

        from tacdexgrasp.kinematics import HandKinematics

        self._pin = pin
        self.kin = HandKinematics()
        model = self.kin.model
        self.visuals = _urdf_visuals(URDF_PATH)
        # The root link (the palm) is the palm frame itself: no transform to log.
        self.links = [n for n in self.visuals if model.existFrame(n) and n != "palm"]
        self._ids = [model.getFrameId(n) for n in self.links]

    def compute(self, q_block: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """q (n, 16) -> positions (n, links, 3), rotations (n, links, 3, 3) in the palm frame."""
        pin, model, data, ids = self._pin, self.kin.model, self.kin.data, self._ids
        H = np.empty((len(q_block), len(ids), 4, 4))
        for i, q in enumerate(q_block):
            pin.framesForwardKinematics(model, data, self.kin.to_pinocchio(q))
            frames = data.oMf
            H[i] = [frames[fid].homogeneous for fid in ids]
        return H[:, :, :3, 3], H[:, :, :3, :3]


# -- live viewers --------------------------------------------------------------------------------
def _rerun_binary() -> str | None:
    """The `rerun` CLI shipped in the rerun-sdk wheel, or on PATH; None if missing."""
    if os.environ.get("RERUN_CLI_PATH"):
        return os.environ["RERUN_CLI_PATH"]
    try:
        import rerun_cli

        here = Path(rerun_cli.__file__).parent
        suffix = ".exe" if sys.platform.startswith("win") else ""
        for cand in (here / "Rerun.app" / "Contents" / "MacOS" / "Rerun", here / f"rerun{suffix}"):
            if cand.exists():
                return str(cand)
    except ImportError:
        pass
    return shutil.which("rerun")


def _free_port(preferred: int) -> int:
    """`preferred` if it is free on 127.0.0.1, else any free port (0 asks for any)."""
    for port in (preferred, 0) if preferred else (0,):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return s.getsockname()[1]
    raise OSError("no free TCP port on 127.0.0.1")


def _wait_for_port(port: int, proc: subprocess.Popen | None, timeout: float = 15.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"the rerun viewer process exited with code {proc.returncode}")
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.settimeout(0.2)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise RuntimeError(f"the rerun viewer did not listen on 127.0.0.1:{port} within {timeout} s")


def _die_with_parent() -> None:
    """Linux, in the viewer's process before exec: get SIGTERM when the thread that started
    it dies (so a killed recorder leaves no viewer behind holding the ports)."""
    import ctypes
    import signal

    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def _has_display() -> bool:
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


# -- the recorder --------------------------------------------------------------------------------
def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-") or "x"


def recording_name(object_name: str, method: str, when: datetime | None = None) -> str:
    """'YYYYmmdd-HHMMSS_<object>_<method>.rrd'."""
    when = when or datetime.now()
    return f"{when:%Y%m%d-%H%M%S}_{_safe(object_name)}_{_safe(method)}.rrd"


@functools.cache
def _static_chunks(stage_names: tuple[str, ...]) -> list:
    """The static scene and styles as Rerun chunks, built once per process."""
    chunks = []
    for entity, archetype in _static_archetypes(stage_names):
        columns = [
            rr.ComponentColumn(b.component_descriptor(), b, lengths=[len(b.as_arrow_array())])
            for b in archetype.as_component_batches()
        ]
        chunks.append(rr.chunk.Chunk.from_columns(entity, [], columns))
    return chunks


def _static_archetypes(stage_names: tuple[str, ...]) -> list:
    """(entity, archetype) of the static scene and styles."""
    out = [
        (L.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP),
        (L.WORLD, rr.AnnotationContext([
            rr.AnnotationInfo(id=k, label=f, color=L.FINGER_COLORS[f])
            for k, f in enumerate(FINGERS)
        ])),
        (L.TABLE, rr.Boxes3D(centers=[[0.0, 0.0, -0.01]], half_sizes=[[0.4, 0.4, 0.01]],
                             colors=[(150, 120, 90, 255)], fill_mode="solid")),
    ]  # fmt: skip
    for link, visuals in _urdf_visuals(URDF_PATH).items():
        boxes = [v for v in visuals if v[0] == "box"]
        if boxes:
            out.append((f"{L.link_path(link)}/visual", rr.Boxes3D(
                centers=[b[2] for b in boxes], half_sizes=[np.asarray(b[1]) / 2 for b in boxes],
                quaternions=[rr.Quaternion(xyzw=_quat_xyzw(b[3])) for b in boxes],
                colors=[tuple(int(255 * c) for c in b[4]) for b in boxes], fill_mode="solid",
            )))  # fmt: skip
    out += [(entity, rr.SeriesLines(names=names)) for entity, names in L.SERIES_NAMES.items()]
    out += [
        (L.STAGE, rr.StateConfiguration(values=list(stage_names))),
        (L.CONTACTS, rr.Points3D.from_fields(radii=0.002)),
        (L.NORMALS, rr.Arrows3D.from_fields(radii=0.0005)),
        (L.ARROWS_MEASURED, rr.Arrows3D.from_fields(radii=0.0015)),
        (L.ARROWS_TARGET, rr.Arrows3D.from_fields(radii=0.0008)),
        (L.CONES, rr.LineStrips3D.from_fields(radii=0.0003)),
        (L.WRIST_TARGET, rr.Points3D.from_fields(radii=0.004, colors=[(255, 0, 255)])),
    ]
    return out


def _reserve(directory: Path, name: str) -> Path:
    """Create `name` in `directory` (or name-2.rrd, name-3.rrd, ... when taken) atomically,
    so that parallel workers starting in the same second get different files."""
    directory.mkdir(parents=True, exist_ok=True)
    stem, k = Path(name).stem, 1
    while True:
        path = directory / (name if k == 1 else f"{stem}-{k}.rrd")
        try:
            with path.open("xb"):
                return path
        except FileExistsError:
            k += 1


def _any_value(value) -> pa.Array:
    """A property value as an explicit Arrow array: bool, int, float and str keep their type
    (passing arrays bypasses rerun's process-wide AnyValues type registry, which would drop a
    field logged once as int and later as float); lists of str stay lists; the rest is JSON."""
    if isinstance(value, bool):
        return pa.array([value], pa.bool_())
    if isinstance(value, (int, np.integer)):
        return pa.array([int(value)], pa.int64())
    if isinstance(value, (float, np.floating)):
        return pa.array([float(value)], pa.float64())
    if isinstance(value, str):
        return pa.array([value], pa.string())
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, str) for v in value):
        return pa.array(list(value), pa.string())
    text = "" if value is None else json.dumps(value, default=float)
    return pa.array([text], pa.string())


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
            binary = _rerun_binary()
            if binary is None or not _has_display():
                why = "no rerun binary" if binary is None else "no display"
                log.warning("live='spawn': %s; recording to %s only", why, self.path)
            else:
                port = _free_port(grpc_port)
                rr.spawn(port=port, connect=False, executable_path=binary, recording=self.rec)
                sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/proxy"))
                self.viewer_url = f"rerun+http://127.0.0.1:{port}/proxy"
        self.rec.set_sinks(*sinks)

    def _start_web(self, web_port: int, grpc_port: int, open_browser: bool):
        """A gRPC server and web viewer on 127.0.0.1 (the rerun CLI, else in-process)."""
        grpc_port, web_port = _free_port(grpc_port), _free_port(web_port)
        proxy = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
        binary = _rerun_binary()
        if binary is not None:
            cmd = [
                binary,
                "--serve-web",
                "--bind",
                "127.0.0.1",
                "--port",
                str(grpc_port),
                "--web-viewer-port",
                str(web_port),
            ]
            self._viewer = subprocess.Popen(
                cmd,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
            )
            atexit.register(self.stop_viewer)
            try:
                _wait_for_port(grpc_port, self._viewer)
                _wait_for_port(web_port, self._viewer)
            except RuntimeError:
                self.stop_viewer()
                raise
            sink = rr.GrpcSink(proxy)
        else:
            log.warning(
                "rerun CLI not found: serving in-process; rerun 0.41's web viewer HTTP server "
                "listens on all interfaces (the data itself stays on 127.0.0.1)"
            )
            sink = rr.GrpcServerSink(bind_ip="127.0.0.1", port=grpc_port)
            rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=proxy)
        from urllib.parse import quote

        self.viewer_url = f"http://127.0.0.1:{web_port}/?url={quote(proxy, safe='')}"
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
        if self._viewer.poll() is None:
            self._viewer.terminate()
            try:
                self._viewer.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self._viewer.kill()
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


def _col_major(R: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations -> (n, 9) column-major, Rerun's Mat3x3 storage."""
    return np.ascontiguousarray(np.swapaxes(R, -1, -2)).reshape(len(R), 9)


def _cones(
    points: np.ndarray, normals: np.ndarray, mu: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Friction cones as line strips: per contact its rim and 4 generators (5 strips).

    Apex at the contact, axis -n (out of the object), half-angle atan(mu) [rad].
    Returns points (m * (SEG + 1 + 8), 3) and the strip lengths (m * 5,).
    """
    m, seg = len(points), L.CONE_SEGMENTS
    lengths = np.tile(np.array([seg + 1, 2, 2, 2, 2], np.int32), m)
    if m == 0:
        return np.zeros((0, 3)), lengths
    n = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    a = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    h, r = L.CONE_HEIGHT, L.CONE_HEIGHT * mu
    center = points - n * h
    ang = np.linspace(0.0, 2 * np.pi, seg + 1)
    rim = center[:, None] + r[:, None, None] * (
        np.cos(ang)[None, :, None] * t1[:, None] + np.sin(ang)[None, :, None] * t2[:, None]
    )
    quarter = rim[:, [0, seg // 4, seg // 2, 3 * seg // 4]]
    gens = np.stack([np.repeat(points[:, None], 4, axis=1), quarter], axis=2)  # (m, 4, 2, 3)
    out = np.concatenate([rim, gens.reshape(m, 8, 3)], axis=1)
    return out.reshape(-1, 3), lengths
