"""The operator console: a viser server around the console loop.

Open the printed address in a browser to see the simulated LEAP hand over the table with
the object, the wrist path, friction cones at the contacts, taxel and finger-force arrows; a
monitor panel on the left (status line, stage, per-finger state, estimates and live plots)
and the controls on the right (stage buttons, time, tuning, disturbances, view toggles).
Several browsers may watch; one holds control, the others may take it over (the page that
loses it is told at once); when the holder leaves, a single remaining page is given control,
several are told it is free. Esc is the E-stop, whatever has focus; the page draws its own
banner at the key press and the server confirms it (`page_script.py`).
"""

from __future__ import annotations

import logging
import sys
import threading
from collections import deque

import numpy as np
import viser

from app.console import commands as c
from app.console.controls import ClientControls
from app.console.frame import ViewFrame
from app.console.lock import ControlLock
from app.console.loop import ConsoleLoop
from app.console.notices import Notice
from app.console.origin import OriginPolicy, guarded_viser_server
from app.console.page_script import PAGE_SCRIPT
from app.console.panels import MonitorPanel
from app.console.ports import check_port, check_served
from app.console.scene import SceneView
from app.console.teleop import TeleopGizmo
from tacdexgrasp.episode import EpisodeConfig
from tacdexgrasp.runtime.rigs import table_top_z, taxel_positions

log = logging.getLogger("tacdexgrasp.console")

CAMERA_POSITION = (0.30, -0.23, 0.23)
CAMERA_LOOK_AT = (-0.01, 0.01, 0.10)
"""The initial view [m]: the object on the table and the hand above it, close enough (0.42 m)
that a 0.5 N force arrow (1.5 cm) can be read; the lift stays in view."""


SWITCH_INTERVAL = 0.001
"""[s] Python's thread switch interval for a console process. The default 5 ms lets the busy
loop thread delay viser's event loop (and so every command) by several ms per hand-off; 1 ms
halves the measured command-to-effect p95 on 2 cores."""


TOLD = {
    "load preset": "Preset loaded",
    "save preset": "Preset saved",
    "SetRecording": "Recording",
    "rebuild": "New episode",
}
"""Commands and jobs whose success is also a notification (title), besides the message line."""


def tune_interpreter() -> None:
    """Process-wide settings for a console process (called by run_console and the bench)."""
    sys.setswitchinterval(SWITCH_INTERVAL)


class ClientSession:
    """What one connected browser has: its controls and its teleop gizmo."""

    def __init__(self, client: viser.ClientHandle, console: Console, frame: ViewFrame):
        self.client = client
        self.controls = ClientControls(client, console, frame.status)
        self.gizmo = TeleopGizmo(client, console)

    def sync(self, frame: ViewFrame, holder: int | None) -> None:
        self.controls.sync(frame, holder)
        self.gizmo.sync(frame, holder)


class Console:
    """Server, loop, views, lock and the connected sessions.

    The episode is built before the server starts, so a bad object or method fails before
    anything listens. allow_origins: origins besides its own whose pages may connect
    (`origin.py`; foreign Host or Origin headers get 403). hold_for_viewer: the simulation
    waits for the first browser. presets: the presets folder; recorder: a
    `recording.ConsoleRecorder` (None: no recording); record: start recording at once.
    `start()` runs the loop on a thread (tests, benchmarks); `serve_forever()` blocks.
    A busy port is a ValueError (port 0: any free one).
    """

    def __init__(
        self,
        config: EpisodeConfig,
        host: str = "127.0.0.1",
        port: int = 8080,
        speed: float = 1.0,
        paused: bool = False,
        render_hz: float = 30.0,
        verbose: bool = True,
        hold_for_viewer: bool = True,
        presets="presets",
        recorder=None,
        record: bool = False,
        allow_origins: tuple[str, ...] = (),
    ):
        check_port(host, port)  # busy: an error before anything starts (0: any free port)
        self.loop = ConsoleLoop(
            config,
            speed,
            on_frame=self._draw,
            on_notice=self._notice,
            render_hz=render_hz,
            paused=paused,
            hold_for_viewer=hold_for_viewer,
            presets=presets,
            recorder=recorder,
        )
        self.server = guarded_viser_server(  # only its own pages may drive it (origin.py)
            OriginPolicy(host, tuple(allow_origins)), host=host, port=port, verbose=verbose
        )
        try:
            check_served(self.server, host, port)
        except ValueError:
            self.loop.stop()
            raise
        self.server.gui.configure_theme(
            titlebar_content=None,
            control_width="medium",
            show_share_button=False,
            brand_color=(230, 120, 20),
        )
        cam = self.server.initial_camera
        cam.position, cam.look_at, cam.up = CAMERA_POSITION, CAMERA_LOOK_AT, (0.0, 0.0, 1.0)
        self.lock = ControlLock(self._lock_changed)
        self.notices: deque[tuple[int | None, str, str]] = deque(
            maxlen=200
        )  # (client, title, body)
        self._sessions: dict[int, ClientSession] = {}
        self._mutex = threading.Lock()
        taxels = taxel_positions(config.rig, config.tactile)
        self.scene = SceneView(self.server, taxels, table_z=table_top_z(config.rig))
        self.monitor = MonitorPanel(self.server)
        estop = self.server.gui.add_command(
            "Emergency stop",
            description="Latching E-stop: open the hand, hold the wrist",
            hotkey="escape",
            icon=viser.Icon.HAND_STOP,
        )
        estop.on_trigger(self._estop_hotkey)
        self.estop_command = estop
        if record:
            self.loop.session.start_recording()
        self.loop.submit(c.ListPresets())
        self.loop.drain()
        self.loop.render()  # first frame before anyone connects
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    async def _estop_hotkey(self, event) -> None:
        self.loop.request_estop(event.client_id)

    # -- sessions -------------------------------------------------------------------------------
    @property
    def port(self) -> int:
        return self.server.get_port()

    def sessions(self) -> dict[int, ClientSession]:
        with self._mutex:
            return dict(self._sessions)

    def _connect(self, client: viser.ClientHandle) -> None:
        try:
            send_javascript(client, PAGE_SCRIPT)
            frame = self.loop.last_frame  # drawn in __init__: never None here
            session = ClientSession(client, self, frame)
            session.sync(frame, self.lock.holder)
            with self._mutex:
                self._sessions[client.client_id] = session
            if self.lock.claim_if_free(client.client_id):
                self.notify(client.client_id, "You hold control", "This browser operates the rig.")
            else:
                self.notify(
                    client.client_id,
                    "View only",
                    f"Viewer #{self.lock.holder} holds control. Use 'Take control' to operate.",
                )
            self.loop.submit(c.ListPresets(), client.client_id)  # the folder may have changed
            self.loop.viewer_connected()
        except Exception as exc:
            log.exception("console: setting up a client failed")
            self.notify(client.client_id, "Console error", f"setting up this view failed: {exc}")

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._mutex:
            self._sessions.pop(client.client_id, None)
            remaining = sorted(self._sessions)
        if not self.lock.release(client.client_id) or not remaining:
            return
        who = f"Viewer #{client.client_id}, who held control, left."
        if len(remaining) == 1 and self.lock.claim_if_free(remaining[0]):
            self.notify(remaining[0], "You hold control", f"{who} This browser operates the rig.")
            self.loop.wake()
            return
        for client_id in remaining:
            self.notify(client_id, "Control is free", f"{who} Use 'Take control' to operate.")

    # -- control --------------------------------------------------------------------------------
    def submit(self, client_id: int | None, command: c.Command) -> c.Queued | None:
        """Queue a command from a client; refused (and told) if it needs control it lacks.
        The E-stop skips the queue (`ConsoleLoop.request_estop`)."""
        if isinstance(command, c.EStop):
            self.loop.request_estop(client_id)
            return None
        if command.needs_control and not self.lock.holds(client_id):
            holder = self.lock.holder
            who = "nobody" if holder is None else f"viewer #{holder}"
            self.notify(
                client_id,
                "View only",
                f"{type(command).__name__} refused: {who} holds control. Take control first.",
                error=True,
            )
            return None
        return self.loop.submit(command, client_id)

    def take_control(self, client_id: int) -> None:
        self.lock.take(client_id)

    def focus_point(self):
        """Where the grasp is now [m]: between the object and the palm (the last frame)."""
        frame = self.loop.last_frame
        if frame is None:
            return CAMERA_LOOK_AT
        r = frame.record
        return 0.7 * np.asarray(r.object_position) + 0.3 * np.asarray(r.wrist_position)

    def report_error(self, client_id: int | None, text: str) -> None:
        """An exception in a GUI callback: tell that browser and show it in the monitor."""
        log.error("console callback: %s", text)
        self.loop.board.post(text, True, "")  # shown at the next frame (an error: any stage)
        self.notify(client_id, "Error", text, error=True)

    def _lock_changed(self, previous: int | None, holder: int | None) -> None:
        if previous is not None and holder is not None:
            session = self.sessions().get(previous)
            if session is not None:  # the page's own control panel says so at once
                session.controls.taken_by(holder)
            self.notify(
                previous,
                "Control taken over",
                f"Viewer #{holder} took control; this browser is now view-only.",
                error=True,
            )
            self.notify(holder, "You hold control", f"You took control from viewer #{previous}.")
        self.loop.wake()

    # -- messages -------------------------------------------------------------------------------
    def notify(self, client_id: int | None, title: str, body: str, error: bool = False) -> None:
        """A notification to one browser, or to all when client_id is None."""
        self.notices.append((client_id, title, body))
        clients = self.server.get_clients()
        targets = clients.values() if client_id is None else [clients.get(client_id)]
        for client in targets:
            if client is None:
                continue
            try:
                client.add_notification(
                    title,
                    body,
                    auto_close_seconds=6.0 if not error else 10.0,
                    color="red" if error else "blue",
                )
            except Exception:
                log.exception("console: notification failed")

    def _notice(self, notice: Notice) -> None:
        if notice.command in ("EStop", "Rearm") and not notice.is_error:
            title = "E-STOP" if notice.command == "EStop" else "Re-armed"
            self.notify(None, title, notice.text, error=notice.command == "EStop")
        elif notice.command in TOLD and not notice.is_error:
            self.notify(notice.client_id, TOLD[notice.command], notice.text)
        elif notice.is_error:
            self.notify(
                notice.client_id,
                "Refused" if "refused" in notice.text else "Error",
                notice.text,
                error=True,
            )

    # -- drawing (loop thread) ------------------------------------------------------------------
    def _draw(self, frame: ViewFrame) -> None:
        holder = self.lock.holder
        with self.server.atomic():
            self.scene.update(frame)
            self.monitor.update(frame)
        for session in self.sessions().values():
            session.sync(frame, holder)

    # -- running --------------------------------------------------------------------------------
    def start(self) -> Console:
        self.loop.start()
        return self

    def stop(self) -> None:
        self.loop.stop()
        self.server.stop()

    def serve_forever(self) -> None:
        """Run the loop on this thread until Ctrl-C."""
        try:
            self.loop.run()
        finally:
            self.stop()


def send_javascript(client: viser.ClientHandle, source: str) -> None:
    """Run `source` in one browser (viser's RunJavascriptMessage, which its public API only
    uses for Plotly)."""
    from viser import _messages

    client.gui._websock_interface.queue_message(_messages.RunJavascriptMessage(source=source))


def run_console(args) -> int:
    """Serve the console (blocking); Ctrl-C or SIGTERM stop it cleanly (the CLI then exits
    with 130 / 143 and one line, as every command does). Every option is
    checked (and the episode built) before the server starts."""
    from app.console.options import config_from_args, recorder_from_args

    check_port(getattr(args, "host", "127.0.0.1"), int(getattr(args, "port", 8080)))
    config = config_from_args(args)
    tune_interpreter()
    recorder = recorder_from_args(args)
    console = Console(
        config,
        host=getattr(args, "host", "127.0.0.1"),
        port=int(getattr(args, "port", 8080)),
        speed=float(getattr(args, "speed", 1.0)),
        presets=getattr(args, "presets", "presets"),
        recorder=recorder,
        record=bool(getattr(args, "record", False)),
        allow_origins=tuple(getattr(args, "allow_origin", None) or ()),
    )
    host = getattr(args, "host", "127.0.0.1")
    print(
        f"TacDexGrasp console on http://{host}:{console.port}  "
        f"({config.object} / {config.method} / {config.scenario}); presets in "
        f"{console.loop.session.presets.folder}/, recordings in {recorder.folder}/; Ctrl-C to stop",
        flush=True,
    )
    console.serve_forever()  # Ctrl-C / SIGTERM: stopped, then `main`'s line, 130 / 143
    return 0
