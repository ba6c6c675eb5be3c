"""One browser's control panel: stage buttons, time, episode setup, tuning, disturbances, view.

Built per client (client-scoped GUI), so that each browser's widgets can be enabled or
disabled on their own: only the control holder's are live; the others see the same values,
disabled, and a "Take control" button. Callbacks only build commands and hand them to the
console (`console.submit(client_id, command)`); `sync()` runs on the loop thread each frame.
"""

from __future__ import annotations

import html
import time
from collections.abc import Callable
from typing import Protocol

import numpy as np
import viser

from app.console import commands as c
from app.console.frame import OVERLAYS, LoopStatus, ViewFrame
from tacdexgrasp.control.param_fields import field_info
from tacdexgrasp.control.registry import METHODS
from tacdexgrasp.runtime.rigs import object_names
from tacdexgrasp.runtime.scenarios import SCENARIOS

CUSTOM_OBJECT = "custom file..."

BUILTIN_OBJECTS = object_names()
"""The built-in objects' names offered in the object dropdown."""

SPEEDS = ("0.1", "0.25", "0.5", "1", "2", "4", "max")
"""Speed choices (simulated seconds per wall second); "max" = as fast as possible."""

TUNED = ("beta1", "beta2", "gamma_up", "kp", "ki", "kd", "mu_window", "weight_window",
         "mu_init", "mass_init")
"""The parameters the Tune tab has a slider for (flat ControllerParams names)."""

SHOWN_IN = {"kg": ("g", 1e-3)}
"""SI unit -> (the unit a slider shows it in, SI per shown unit): masses in grams."""


def slider_spec(name: str) -> tuple[str, float, float, float, float]:
    """(label, min, max, step, SI per GUI unit; 0 for a whole number) of `name`'s slider,
    from the parameter's own field metadata (`control.param_fields`)."""
    info = field_info(name)
    unit, scale = SHOWN_IN.get(info.unit, (info.unit, 1.0))
    label = f"{info.label} [{unit}]" if unit else info.label
    if info.integer:
        return label, info.slider[0], info.slider[1], 1, 0
    lo, hi, step = (v / scale for v in (*info.slider, info.step))
    return label, lo, hi, step, scale


PARAM_SLIDERS: tuple[tuple[str, str, float, float, float, float], ...] = tuple(
    (name, *slider_spec(name)) for name in TUNED
)
"""(parameter, label, min, max, step, SI per GUI unit; 0 for integer windows)."""

CLOSE_VIEW = np.array([0.22, -0.17, 0.09])
"""Camera offset from the grasp for "Look at the hand" [m] (0.30 m away: the fingers, the
contacts and their arrows fill the view; the teleop gizmo is small, `teleop.GIZMO_SCALE`)."""

STAGE_BUTTONS = (
    ("predict", "blue", c.Predict),
    ("grasp", "teal", c.Grasp),
    ("transport", "green", c.Transport),
    ("release", "gray", c.Release),
    ("reset", "gray", c.Reset),
)
"""(action, colour, command): the stage buttons; each is enabled only when Episode.can says so."""

PUSH_DIRECTIONS = {
    "+x": (1.0, 0.0, 0.0),
    "-x": (-1.0, 0.0, 0.0),
    "+y": (0.0, 1.0, 0.0),
    "-y": (0.0, -1.0, 0.0),
    "+z": (0.0, 0.0, 1.0),
    "-z": (0.0, 0.0, -1.0),
}


class Operator(Protocol):
    """What the controls need from the console."""

    def submit(self, client_id: int, command: c.Command) -> c.Queued | None: ...

    def take_control(self, client_id: int) -> None: ...

    def report_error(self, client_id: int, text: str) -> None: ...

    def focus_point(self) -> np.ndarray: ...


def lock_html(mine: bool, holder: int | None, taken: str = "") -> str:
    """The control line of one page: it holds control, or who does; `taken`: the notice that
    control was taken from this page (a red box)."""
    if mine:
        return "<b>You hold control.</b>"
    if taken:
        return (
            '<div style="background:#fff0f0;border:2px solid #e03131;border-radius:4px;'
            'padding:4px 6px;color:#c92a2a"><b>Control taken.</b> '
            f"{html.escape(taken)} This page is view-only; 'Take control' takes it back.</div>"
        )
    if holder is None:
        return "<b>View only.</b> Nobody holds control: take it to operate."
    return f"<b>View only.</b> Viewer #{holder} holds control; taking over notifies them."


def speed_label(speed: float) -> str:
    return "max" if speed <= 0 else f"{speed:g}"


def parse_speed(label: str) -> float:
    return 0.0 if label == "max" else float(label)


def _slider_value(value: float, lo: float, hi: float, scale: float):
    shown = value / scale if scale else int(value)
    shown = min(max(shown, lo), hi)
    return type(lo)(shown)


class ClientControls:
    """The control widgets of one client (see module doc)."""

    def __init__(self, client: viser.ClientHandle, console: Operator, status: LoopStatus):
        self.client = client
        self.client_id = client.client_id
        self.console = console
        gui = client.gui
        self._gated: list = []  # widgets that need control
        self._seen: dict[str, object] = {}
        self._params_version = status.params_version
        self._episode_id = -1
        params = status.params

        self.lock_text = gui.add_html("", order=0)
        self._taken: str = ""  # who took control from this page, and when (until retaken)
        self.take = gui.add_button("Take control", icon=viser.Icon.LOCK, order=1)
        self.take.on_click(
            self._guard("take control", lambda: console.take_control(self.client_id))
        )
        self.estop = gui.add_button(
            "E-STOP (Esc)",
            color="red",
            icon=viser.Icon.HAND_STOP,
            order=2,
            hint="Latching emergency stop: opens the hand and holds the wrist. Any viewer may "
            "press it; re-arm needs control.",
        )
        self._on_click(self.estop, c.EStop)
        self.rearm = gui.add_button("Re-arm", color="orange", order=3)
        self._on_click(self.rearm, c.Rearm)
        self.calibrate = gui.add_button(
            "Calibrate sensors",
            order=3.5,
            hint="Re-zero the real rig's Tac3D sensors, with no finger touching anything "
            "(disabled in simulation)",
        )
        self._on_click(self.calibrate, c.CalibrateSensors)

        tabs = gui.add_tab_group(order=4)
        with tabs.add_tab("Run", icon=viser.Icon.PLAYER_PLAY):
            self.stage_buttons = {}
            for action, color, command in STAGE_BUTTONS:
                button = gui.add_button(command.__name__, color=color)
                self._on_click(button, command)
                self.stage_buttons[action] = button
            self.pause = self._gate(gui.add_checkbox("Pause", status.paused))
            self.pause.on_update(self._input("pause", lambda: c.SetPaused(self.pause.value)))
            self.step = gui.add_button("Single step", icon=viser.Icon.PLAYER_TRACK_NEXT)
            self._on_click(self.step, c.Step)
            options = (
                SPEEDS
                if speed_label(status.speed) in SPEEDS
                else (*SPEEDS, speed_label(status.speed))
            )
            self.speed = self._gate(
                gui.add_dropdown(
                    "Speed [x real time]", options, initial_value=speed_label(status.speed)
                )
            )
            self.speed.on_update(
                self._input("speed", lambda: c.SetSpeed(parse_speed(self.speed.value)))
            )
            # recording: below the stage buttons, away from the red E-STOP
            self.record = gui.add_button(
                "Record", color="red", icon=viser.Icon.PLAYER_RECORD,
                hint="Record this episode and every later one to the recordings folder",
            )
            self.record.on_click(self._input("record", lambda: c.SetRecording(True)))
            self.stop_record = gui.add_button("Stop recording", icon=viser.Icon.PLAYER_STOP)
            self.stop_record.on_click(self._input("stop", lambda: c.SetRecording(False)))
            with gui.add_folder("Episode", expand_by_default=False):
                self.object = self._gate(
                    gui.add_dropdown(
                        "Object",
                        (*BUILTIN_OBJECTS, CUSTOM_OBJECT),
                        initial_value=self._object_choice(status.object_name),
                    )
                )
                self.object_path = self._gate(
                    gui.add_text(
                        "Object file",
                        self._object_path(status.object_name),
                        hint="a .toml or .json object file (with 'custom file...')",
                    )
                )
                self.method = self._gate(
                    gui.add_dropdown("Method", tuple(METHODS), initial_value=status.method)
                )
                self.scenario = self._gate(
                    gui.add_dropdown("Scenario", tuple(SCENARIOS), initial_value=status.scenario)
                )
                self.seed = self._gate(gui.add_number("Seed", int(status.seed), min=0, step=1))
                self.rebuild = self._gate(gui.add_button("Rebuild episode"))
                self.rebuild.on_click(self._input("rebuild", self._rebuild_command))

        with tabs.add_tab("Tune", icon=viser.Icon.ADJUSTMENTS):
            self.sliders: dict[str, viser.GuiSliderHandle] = {}
            for name, label, lo, hi, step, scale in PARAM_SLIDERS:
                value = _slider_value(params.get(name), lo, hi, scale)
                slider = self._gate(gui.add_slider(label, lo, hi, step, value))
                slider.on_update(self._input(name, self._param_command(name, slider, scale)))
                self.sliders[name] = slider
            self.preset_name = self._gate(
                gui.add_text(
                    "Preset name", "console",
                    hint="a name (letters, digits, _ -), saved as NAME.json in the presets "
                    "folder the console was started with",
                )
            )
            self.save = self._gate(gui.add_button("Save preset", icon=viser.Icon.DEVICE_FLOPPY))
            self.save.on_click(self._input("save", lambda: c.SavePreset(self.preset_name.value)))
            self.load = self._gate(gui.add_button("Load preset", icon=viser.Icon.FOLDER_OPEN))
            self.load.on_click(self._input("load", lambda: c.LoadPreset(self.preset_name.value)))
            self.preset_list = gui.add_markdown("")

        with tabs.add_tab("Disturb", icon=viser.Icon.BOLT):
            self.mass = self._gate(gui.add_slider("Mass to add [g]", 5.0, 200.0, 5.0, 15.0))
            self.pour_time = self._gate(
                gui.add_slider("Pour over [s] (0: at once)", 0.0, 5.0, 0.1, 1.5)
            )
            self.add_mass = self._gate(gui.add_button("Add mass"))
            self.add_mass.on_click(
                self._input(
                    "add mass", lambda: c.AddMass(self.mass.value / 1e3, self.pour_time.value)
                )
            )
            self.push_force = self._gate(gui.add_slider("Push [N]", 0.1, 3.0, 0.1, 0.5))
            self.push_dir = self._gate(
                gui.add_dropdown("Push direction", tuple(PUSH_DIRECTIONS), initial_value="+y")
            )
            self.push_time = self._gate(gui.add_slider("Push duration [s]", 0.05, 2.0, 0.05, 0.3))
            self.push = self._gate(gui.add_button("Push object"))
            self.push.on_click(self._input("push", self._push_command))
            self.shake_amp = self._gate(gui.add_slider("Shake amplitude [cm]", 0.5, 5.0, 0.5, 2.0))
            self.shake_freq = self._gate(gui.add_slider("Shake frequency [Hz]", 0.5, 6.0, 0.5, 3.0))
            self.shake_time = self._gate(gui.add_slider("Shake duration [s]", 0.5, 10.0, 0.5, 3.0))
            self.shake_axis = self._gate(
                gui.add_dropdown("Shake axis", ("z", "x", "y"), initial_value="z")
            )
            self.shake = gui.add_button("Shake wrist")
            self.shake.on_click(self._input("shake", self._shake_command))
            self.letters_text = self._gate(gui.add_text("Letters", "AR"))
            self.letters_size = self._gate(gui.add_slider("Letter size [cm]", 3.0, 15.0, 1.0, 8.0))
            self.letters = gui.add_button("Trace letters")
            self.letters.on_click(
                self._input(
                    "letters",
                    lambda: c.TraceLetters(self.letters_text.value, self.letters_size.value / 100),
                )
            )
            gui.add_markdown(
                "Teleoperate: drag the gizmo on the wrist (View tab: *Teleop gizmo*); the wrist "
                "follows within its speed limits while the controller keeps the grasp."
            )

        with tabs.add_tab("View", icon=viser.Icon.EYE):
            self.look = gui.add_button("Look at the hand", icon=viser.Icon.FOCUS_2)
            self.look.on_click(self._guard("look at the hand", self._look_at_hand))
            self.overlays: dict[str, viser.GuiCheckboxHandle] = {}
            for key, label in OVERLAYS.items():
                box = self._gate(gui.add_checkbox(label, status.overlays.get(key, True)))
                box.on_update(self._input(key, self._overlay_command(key, box)))
                self.overlays[key] = box

    def taken_by(self, holder: int) -> None:
        """Control was taken from this page: say so in its panel at once (and until it takes
        control again), not only at the next frame's lock line."""
        self._taken = f"Viewer #{holder} took control at {time.strftime('%H:%M:%S')}."
        self.lock_text.content = lock_html(False, holder, self._taken)

    # -- callbacks ------------------------------------------------------------------------------
    def _guard(self, what: str, fn: Callable[[], object]) -> Callable:
        """A callback that runs fn for real user input and shows any exception to the user.

        It is async so viser runs it on its event loop: queueing a command must not wait for a
        thread-pool worker (that hop costs latency when the loop thread is busy).
        """

        async def callback(event) -> None:
            if event.client is None:  # a value the loop assigned (sync), not the user
                return
            try:
                fn()
            except Exception as exc:
                self.console.report_error(self.client_id, f"{what}: {exc}")

        return callback

    def _input(self, what: str, make: Callable[[], c.Command]) -> Callable:
        return self._guard(what, lambda: self.console.submit(self.client_id, make()))

    def _on_click(self, button, command_type) -> None:
        """A button whose enabled state sync() sets itself (stage legality, not just the lock)."""
        button.on_click(self._input(command_type.__name__, command_type))

    def _gate(self, handle):
        self._gated.append(handle)
        return handle

    def _param_command(self, name: str, slider, scale: float) -> Callable[[], c.Command]:
        def make() -> c.Command:
            value = slider.value
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{name} must be a number, got {value!r}")
            return c.SetParams.of(**{name: int(value) if scale == 0 else float(value) * scale})

        return make

    def _overlay_command(self, key: str, box) -> Callable[[], c.Command]:
        return lambda: c.SetOverlay(key, bool(box.value))

    def _rebuild_command(self) -> c.Command:
        obj = self.object.value
        if obj == CUSTOM_OBJECT:
            obj = self.object_path.value.strip()
            if not obj:
                raise ValueError("choose an object file path for 'custom file...'")
        return c.Rebuild(obj, self.method.value, self.scenario.value, int(self.seed.value))

    def _push_command(self) -> c.Command:
        d = PUSH_DIRECTIONS[self.push_dir.value]
        f = float(self.push_force.value)
        return c.Push((d[0] * f, d[1] * f, d[2] * f), float(self.push_time.value))

    def _shake_command(self) -> c.Command:
        axis = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
        return c.Shake(
            self.shake_amp.value / 100,
            self.shake_freq.value,
            self.shake_time.value,
            axis[self.shake_axis.value],
        )

    def _look_at_hand(self) -> None:
        """Move this browser's camera close to the grasp (a view change, not a command)."""
        target = np.asarray(self.console.focus_point(), float)
        self.client.camera.position = target + CLOSE_VIEW  # viser: position first, then
        self.client.camera.look_at = target  # look_at, to look at a fixed point

    @staticmethod
    def _object_choice(name: str) -> str:
        return name if name in BUILTIN_OBJECTS else CUSTOM_OBJECT

    @staticmethod
    def _object_path(name: str) -> str:
        return "" if name in BUILTIN_OBJECTS else name

    # -- per frame (loop thread) ----------------------------------------------------------------
    def sync(self, frame: ViewFrame, holder: int | None) -> None:
        """Enable/disable by the lock and the stage; show values the loop changed."""
        st = frame.status
        mine = holder == self.client_id
        if mine:
            self._taken = ""
        self.lock_text.content = lock_html(mine, holder, self._taken)
        self.take.disabled = mine
        for handle in self._gated:
            handle.disabled = not mine
        for action, button in self.stage_buttons.items():
            button.disabled = not (mine and st.legal.get(action, False))
        self.rearm.disabled = not (mine and st.legal.get("rearm", st.estopped))
        self.calibrate.disabled = not (mine and st.legal.get("calibrate", False))
        rec = st.recording
        self.record.disabled = not (mine and rec is not None and not rec.active)
        self.stop_record.disabled = not (mine and rec is not None and rec.active)
        listing = ", ".join(st.presets) if st.presets else "none yet"
        self._show_text(
            "presets", self.preset_list, f"Presets in `{st.presets_folder}/`: {listing}"
        )
        self.step.disabled = not (mine and st.paused)
        wrist = mine and st.legal.get("wrist", False)
        self.shake.disabled = not wrist
        self.letters.disabled = not wrist
        self._show("paused", st.paused, self.pause)
        self._show("speed", speed_label(st.speed), self.speed)
        for key, box in self.overlays.items():
            self._show(f"overlay:{key}", st.overlays.get(key, True), box)
        if st.params_version != self._params_version:
            self._params_version = st.params_version
            if st.params_origin != self.client_id:
                for name, _, lo, hi, _, scale in PARAM_SLIDERS:
                    value = _slider_value(st.params.get(name), lo, hi, scale)
                    self.sliders[name].value = value
        if frame.episode_id != self._episode_id:
            self._episode_id = frame.episode_id
            self.object.value = self._object_choice(st.object_name)
            if st.object_name not in BUILTIN_OBJECTS:
                self.object_path.value = st.object_name
            self.method.value = st.method
            self.scenario.value = st.scenario
            self.seed.value = int(st.seed)

    def _show_text(self, key: str, handle, content: str) -> None:
        if self._seen.get(key) != content:
            self._seen[key] = content
            handle.content = content

    def _show(self, key: str, value, handle) -> None:
        """Assign a loop-owned value when it changed (so an operator's edit is not fought)."""
        if self._seen.get(key, object()) != value:
            self._seen[key] = value
            if key == "speed" and value not in handle.options:
                handle.options = (*handle.options, value)
            handle.value = value
