"""What the operator's commands act on: the loop's episode and the console's own settings.

The session holds the episode, the teleoperation goal, the overlays, the presets, the
controller parameters' version (for the sliders), the recording and the pacing. Command
handlers (`actions.py`) change it; the loop (`loop.py`) reads it to tick and draw. It knows
neither of them, so each command flows one way: loop -> actions -> session. It runs on the
loop thread only (and `build_episode` on a job thread, which touches nothing of it).
"""

from __future__ import annotations

import numpy as np

from app.console.commands import Refused
from app.console.frame import OVERLAYS, ObjectGeometry, object_geometry
from app.console.pacing import Pacing
from app.console.presets import PresetStore
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.episode import Episode, EpisodeConfig
from tacdexgrasp.runtime.tick_record import TickRecord


class ConsoleSession:
    """See module doc. pace: the loop's pacing (the time commands set it); presets: the
    presets folder; recorder: a `recording.ConsoleRecorder` (None: recording is not
    available)."""

    def __init__(self, episode: Episode, pace: Pacing, presets="presets", recorder=None):
        self.pace = pace
        self.teleop_goal: tuple[np.ndarray, np.ndarray] | None = None
        """Where the operator last sent the wrist: position [m], rotation (3, 3); None: not set."""
        self.overlays: dict[str, bool] = dict.fromkeys(OVERLAYS, True)
        self.presets = PresetStore(presets)
        self.preset_names: list[str] = []
        self.preset_listing = 0
        """How many preset listings were started: a listing's result is shown only if no later
        one has been shown (a slow listing must not overwrite a newer one with an old folder)."""
        self._preset_listing_shown = 0
        self.recorder = recorder
        self.params_version = 0
        self.params_origin: int | None = None
        self.episode_id = 0
        self.estop_pending = False  # latched during an exclusive job, applied right after it
        self.episode: Episode
        self.object_geometry: ObjectGeometry | None = None
        self.install(episode)

    def listing_presets(self):
        """A callback for the result of a preset listing started now: it sets preset_names
        unless a later listing's result was already shown."""
        self.preset_listing += 1
        ticket = self.preset_listing

        def show(names: list[str]) -> None:
            if ticket > self._preset_listing_shown:
                self._preset_listing_shown = ticket
                self.preset_names[:] = names

        return show

    # -- the episode -----------------------------------------------------------------------------
    @staticmethod
    def build_episode(config: EpisodeConfig) -> Episode:
        """A new episode, ticked once (any thread: it touches nothing of the session's)."""
        episode = Episode(config)
        episode.tick()
        return episode

    def install(self, episode: Episode) -> None:
        """Make `episode` the session's episode (a recording goes on in a new file)."""
        old = getattr(self, "episode", None)
        recording = self.recorder is not None and self.recorder.active
        if recording and old is not None:
            self.recorder.stop(old.metrics.result())
        self.episode = episode
        self.object_geometry = object_geometry(episode)
        self.teleop_goal = None
        self.episode_id += 1
        self.params_version += 1
        self.params_origin = None
        self.pace.anchor(episode.time)
        if recording:
            self.recorder.start(episode.config)
            self.record(episode.last_record)

    @property
    def estop_latched(self) -> bool:
        """The E-stop is latched: the episode is stopped, or it is stopped the moment the
        running exclusive job (grasp planning, which moves nothing) returns."""
        return self.episode.estopped or self.estop_pending

    # -- settings --------------------------------------------------------------------------------
    @property
    def params(self) -> ControllerParams:
        return self.episode.config.params

    def set_params(self, params: ControllerParams, origin: int | None) -> None:
        """New controller parameters from the next tick on (estimates are kept); origin: the
        client that sent them (its sliders are not moved back)."""
        self.episode.update_params(params)
        self.params_version += 1
        self.params_origin = origin

    def set_paused(self, paused: bool) -> None:
        self.pace.set_paused(paused, self.episode.time)

    def set_speed(self, speed: float) -> None:
        self.pace.set_speed(speed, self.episode.time)

    # -- recording -------------------------------------------------------------------------------
    def start_recording(self) -> str:
        """Record this episode and every later one (to the recorder's folder)."""
        if self.recorder is None:
            raise Refused("recording is not available in this console")
        if self.recorder.active:
            raise Refused("already recording")
        self.recorder.start(self.episode.config)
        self.episode.note_event("operator: record")
        return f"recording to {self.recorder.folder}/"

    def stop_recording(self) -> str:
        if self.recorder is None or not self.recorder.active:
            raise Refused("not recording")
        self.recorder.stop(self.episode.metrics.result())
        return "recording stopped"

    def record(self, record: TickRecord | None) -> None:
        """Hand a tick to the recorder when recording (with the surface of a deformable)."""
        rec = self.recorder
        if rec is None or not rec.active or record is None:
            return
        vertices = faces = None
        geometry = self.object_geometry
        if geometry is not None and geometry.deformable:
            surface = self.episode.object_surface()
            if surface is not None:
                vertices, faces = surface
        rec.feed(record, vertices, faces)

    def close(self) -> None:
        """End a recording (its outcome: the episode so far) and close the recorder."""
        if self.recorder is not None:
            if self.recorder.active:
                self.recorder.stop(self.episode.metrics.result())
            self.recorder.close()
