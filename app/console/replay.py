"""Replay a recorded grasp (.rrd) in the console's 3D view and monitor panel.

The browser shows the same scene and plots as the live console, driven by the recording's
TickRecords: a timeline slider (in the recording's tick numbers, as the text says them),
play/pause, playback speed and single steps forward and back replace the operator controls
(nothing here touches a simulator). A deformable object is drawn from its recorded surface
(`Recording.surfaces()`) when the recording has one, else from its rigid rest shape.

The "What-if" folder (`whatif_panel.WhatIfPanel`) reruns the recorded method's estimator and
allocator over the recording with another parameter set, on a job thread; its targets then
show as ghost arrows beside the recorded ones, its traces in the panel's own plots.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import viser

from app.console.controls import CLOSE_VIEW
from app.console.frame import OVERLAYS, LoopStatus, ObjectGeometry, ViewFrame
from app.console.panels import MonitorPanel, arrow_legend
from app.console.scene import SceneView
from app.console.server import CAMERA_LOOK_AT, CAMERA_POSITION
from app.console.whatif_panel import WhatIfPanel
from tacdexgrasp.control.params import ControllerParams, recorded_params
from tacdexgrasp.recording.mapping import READ_BACK
from tacdexgrasp.runtime.tick_record import TickRecord

REPLAY_SPEEDS = ("0.1", "0.25", "0.5", "1", "2", "4")


def replay_geometry(object_name: str) -> ObjectGeometry | None:
    """The recorded object's rest surface in its object frame (deformables shown rigid), read
    from the ground truth of a rig built with it (None when the name no longer resolves)."""
    from tacdexgrasp.runtime.rigs import build_rig

    try:
        rig = build_rig("ideal", object_name)
    except (ValueError, FileNotFoundError):
        return None
    if rig.truth is None:
        return None
    vertices, faces = rig.truth.surface_mesh()
    p, R = rig.truth.object_pose()
    return ObjectGeometry((vertices - p) @ R, faces, tuple(rig.object_spec.color), False)


def _params(values: dict) -> ControllerParams:
    try:
        return recorded_params(dict(values))
    except (ValueError, TypeError):
        return ControllerParams()


class Replay:
    """Plays TickRecords into the shared views (see module doc).

    records: the recording's ticks in order (a list, or `Recording.records()`, which builds
    each when it is reached); episode: its episode properties (object, method,
    scenario, seed); params: its controller parameters; surfaces: (ticks (m,), vertices
    (m, k, 3) [m] world, faces (l, 3)) of a deformable object, or None; path: the recording's
    file, which the What-if panel reruns (None: it says it has none); presets: the folder its
    preset names are looked up in.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        records: list[TickRecord],
        episode: dict | None = None,
        params: dict | None = None,
        geometry: ObjectGeometry | None = None,
        render_hz: float = 30.0,
        surfaces: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
        path: Path | str | None = None,
        presets: Path | str | None = "presets",
    ):
        if not records:
            raise ValueError("the recording holds no ticks to replay")
        self.server = server
        self.records = records
        column = getattr(records, "column", None)  # a recording's TickRecords: built on access
        if column is not None:
            self.times, self.ticks = records.times, records.ticks
        else:
            self.times = np.array([r.time for r in records])
            self.ticks = np.array([r.tick for r in records], np.int64)
        self.surfaces = surfaces
        if surfaces is not None:
            rgba = geometry.rgba if geometry is not None else (0.8, 0.8, 0.8, 1.0)
            geometry = ObjectGeometry(surfaces[1][0], surfaces[2], rgba, True)
        self.episode = episode or {}
        self.params = _params(params or {})
        self.geometry = geometry
        self.period = 1.0 / render_hz
        self.index = 0
        self.playing = False
        self.speed = 1.0
        self.overlays = dict.fromkeys(OVERLAYS, True)
        self.overlays["teleop"] = False
        self.path = (
            np.asarray(column("wrist_target"))
            if column is not None
            else np.array([r.wrist_target for r in records])
        )
        self.frames = 0
        self.problem = ""
        self._t_anchor: tuple[float, float] | None = None
        self._shown = -1
        self._dirty = True
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.scene = SceneView(server)
        self.monitor = MonitorPanel(server, capacity=450)
        gui = server.gui
        first, last = int(self.ticks[0]), int(self.ticks[-1])
        self.timeline = gui.add_slider("Tick", first, max(last, first + 1), 1, first)
        self.timeline.on_update(self._on_seek)
        self.play = gui.add_checkbox("Play", False)
        self.play.on_update(self._on_play)
        self.speed_box = gui.add_dropdown("Speed [x real time]", REPLAY_SPEEDS, initial_value="1")
        self.speed_box.on_update(self._on_speed)
        back = gui.add_button("Step back", icon=viser.Icon.PLAYER_TRACK_PREV)
        back.on_click(lambda event: self.step(-1))
        forward = gui.add_button("Step", icon=viser.Icon.PLAYER_TRACK_NEXT)
        forward.on_click(lambda event: self.step(+1))
        look = gui.add_button("Look at the hand", icon=viser.Icon.FOCUS_2)
        look.on_click(self._look_at_hand)
        with gui.add_folder("View", expand_by_default=False):
            for key, label in OVERLAYS.items():
                if key == "teleop":
                    continue
                box = gui.add_checkbox(label, True)
                box.on_update(self._overlay_setter(key, box))
        self.whatif = WhatIfPanel(server, path, self.params, presets, on_result=self._redraw)

    def _redraw(self) -> None:
        self._dirty = True

    # -- GUI callbacks: plain state changes, picked up by the replay thread ---------------------
    def _on_seek(self, event) -> None:
        if event.client is not None:
            self.seek_tick(int(self.timeline.value))

    def _on_play(self, event) -> None:
        if event.client is not None:
            self.playing = bool(self.play.value)
            self._t_anchor = None
            self._dirty = True  # the banner says PAUSED again when Play is switched off

    def _on_speed(self, event) -> None:
        if event.client is not None:
            self.speed = float(self.speed_box.value)
            self._t_anchor = None
            self._dirty = True

    def _look_at_hand(self, event) -> None:
        if event.client is None:
            return
        r = self.records[self.index]
        target = 0.7 * np.asarray(r.object_position) + 0.3 * np.asarray(r.wrist_position)
        event.client.camera.position = target + CLOSE_VIEW
        event.client.camera.look_at = target

    def _overlay_setter(self, key: str, box):
        def set_overlay(event) -> None:
            self.overlays[key] = bool(box.value)
            self._dirty = True

        return set_overlay

    def seek(self, index: int) -> None:
        self.index = int(np.clip(index, 0, len(self.records) - 1))
        self._t_anchor = None
        self._dirty = True

    def seek_tick(self, tick: int) -> None:
        """Show the last recorded tick at or before `tick`."""
        index = int(np.searchsorted(self.ticks, tick, side="right")) - 1
        self.seek(max(index, 0))

    def step(self, delta: int) -> None:
        self.playing = False
        self.play.value = False
        self.seek(self.index + delta)

    # -- drawing ---------------------------------------------------------------------------------
    def frame(self, index: int) -> ViewFrame:
        r = self.records[index]
        e = self.episode
        status = LoopStatus(
            rtf=self.speed if self.playing else 0.0,
            render_hz=0.0,
            speed=self.speed,
            paused=not self.playing,
            estopped=r.stage == "estop",
            object_name=str(e.get("object", "")),
            method=str(e.get("method", r.method)),
            scenario=str(e.get("scenario", "")),
            seed=int(e.get("seed", 0)),
            params=self.params,
            message=f"replay: tick {r.tick} of {self.ticks[0]}..{self.ticks[-1]}"
            + (f"; {self.problem}" if self.problem else ""),
            message_is_error=bool(self.problem),
            overlays=dict(self.overlays),
            mode="replay",
        )
        return ViewFrame(r, status, self.vertices_at(r.tick), self.path, None, 1, self.geometry)

    def vertices_at(self, tick: int) -> np.ndarray | None:
        """The recorded surface at or before `tick` (the first one before it); None: rigid."""
        if self.surfaces is None:
            return None
        ticks, vertices, _ = self.surfaces
        k = max(int(np.searchsorted(ticks, tick, side="right")) - 1, 0)
        return vertices[k]

    def draw(self) -> None:
        index = self.index
        est = self.params.estimator
        history = self.monitor.history
        if self._shown < 0 or not (self._shown < index <= self._shown + history.capacity):
            # a jump (a seek, a step back): refill the plots' window up to here
            history.clear()
            for r in self.records[max(0, index - history.capacity) : index]:
                history.append(r, est.mu_init, est.mass_init)
        else:  # playing on: add the ticks passed over since the last frame
            for r in self.records[self._shown + 1 : index]:
                history.append(r, est.mu_init, est.mass_init)
        frame = self.frame(index)
        scale = self.whatif.arrow_scale  # the what-if's arrow scale, for every force arrow
        if scale != self.scene.force_scale:
            self.scene.force_scale = scale
            self.monitor.legend.content = arrow_legend(scale)
        with self.server.atomic():
            self.scene.update(frame)
            self.whatif.update(frame.record, self.overlays["targets"] and frame.targets_live)
            self.monitor.update(frame)
        self.timeline.value = int(self.ticks[index])
        self._shown = index
        self._dirty = False
        self.frames += 1

    def advance(self, dt: float) -> None:
        """Move the play head by dt [s] of wall time (x speed)."""
        if not self.playing:
            return
        if self._t_anchor is None:
            self._t_anchor = (time.perf_counter(), self.times[self.index])
        wall0, sim0 = self._t_anchor
        target = sim0 + (time.perf_counter() - wall0) * self.speed
        index = int(np.searchsorted(self.times, target, side="right") - 1)
        if index >= len(self.records) - 1:
            index = len(self.records) - 1
            self.playing = False
            self.play.value = False
        if index != self.index:
            self.index = max(index, 0)
            self._dirty = True

    def run(self) -> None:
        self._t_anchor = None
        while not self._stop.is_set():
            t0 = time.perf_counter()
            self.advance(self.period)
            self.whatif.poll()  # a what-if's result, computed on its job thread
            if self._dirty or self._shown != self.index:
                self.draw()
            self._stop.wait(max(self.period - (time.perf_counter() - t0), 0.001))

    def start(self) -> Replay:
        self._thread = threading.Thread(target=self.run, name="console-replay", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)


def open_replay(
    path, host: str = "127.0.0.1", port: int = 8080, verbose: bool = True, presets="presets"
):
    """A server replaying the recording at `path`: (server, Replay), not yet started;
    `presets`: the folder the What-if panel looks preset names up in."""
    from app.console.origin import OriginPolicy, guarded_viser_server
    from app.console.ports import check_port, check_served
    from tacdexgrasp.recording import read_recording

    check_port(host, port)  # busy: an error before the file is read (0: any free port)
    recording = read_recording(Path(path), entities=READ_BACK)  # not what is only drawn
    records = recording.records()  # TickRecords built as the replay reaches them
    server = guarded_viser_server(OriginPolicy(host), host=host, port=port, verbose=verbose)
    check_served(server, host, port)
    server.gui.configure_theme(show_share_button=False, brand_color=(230, 120, 20))
    cam = server.initial_camera
    cam.position, cam.look_at, cam.up = CAMERA_POSITION, CAMERA_LOOK_AT, (0.0, 0.0, 1.0)
    geometry = replay_geometry(str(recording.episode.get("object", "")))
    surfaces = recording.surfaces()
    replay = Replay(
        server, records, recording.episode, recording.params, geometry, surfaces=surfaces,
        path=path, presets=presets,
    )
    replay.problem = recording.problem
    return server, replay


def run_replay(path, args) -> int:
    """Serve a replay of the recording at `path` (blocking); Ctrl-C or SIGTERM stop it
    cleanly (the CLI then exits with 130 / 143 and one line)."""
    host = getattr(args, "host", "127.0.0.1")
    port = int(getattr(args, "port", 8080))
    presets = getattr(args, "presets", "presets")
    server, replay = open_replay(path, host=host, port=port, presets=presets)
    print(
        f"TacDexGrasp replay of {path} ({len(replay.records)} ticks) on "
        f"http://{host}:{server.get_port()}; Ctrl-C to stop",
        flush=True,
    )
    if replay.problem:  # the reader read what it could: say so, with how much
        print(f"notice: the recording is incomplete: {replay.problem}", flush=True)
    try:
        replay.run()  # Ctrl-C / SIGTERM: stopped below, then `main`'s line, 130 / 143
    finally:
        replay.stop()
        server.stop()
    return 0
