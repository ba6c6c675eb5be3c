"""The replay console's "What-if" panel: rerun the recorded method's estimator and allocator
over the whole recording with a second parameter set, and show what they would have asked for.

The panel (a folder of the replay's controls) takes the second parameter set as a preset
(a .json / .toml file, a preset name in the presets folder, or "recorded"), a method
("recorded" or another replayable one), number boxes for the fields most often tuned (they
start at the recorded values; a box that differs is set on top of the preset), the allocator's
solver, and "FIELD=VALUE, ..." for any other field. Run reruns the blocks
(`tacdexgrasp.whatif.run_whatif`) on a job thread (`jobs.Jobs`), never on the replay's drawing
thread; the result comes back through `poll()`, which that thread calls between frames. Then:

- the 3D view draws the what-if targets beside the recorded ones at the replay's tick, as
  ghost arrows (`WHATIF_RGB`, semi-transparent; `GhostArrows`);
- the panel's plots show, over the whole recording, the recorded (solid) and what-if (dashed)
  per-finger normal targets, mu~, |G~| and the summed target force, with the ticks where a
  what-if target leaves the recorded contact's friction cone marked;
- a summary says how the peak summed force and the least cone margin would change, and states
  the replay's two limits (open loop; the tracker left out).

A bad preset, a field that does not exist, or a recording without the observation entities
shows the library's message in the panel.
"""

from __future__ import annotations

import html
import logging
import math
import queue
import time
from pathlib import Path

import numpy as np
import viser
import viser.uplot as up

from app.console import geometry as geo
from app.console.jobs import Jobs
from app.console.panels import FINGER_RGB, LEGEND, PADDING, _axes, _series
from tacdexgrasp.control.param_fields import field_info
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.core.types import FINGERS

WHATIF_RGB = (130, 40, 220)
"""Colour of the what-if's ghost arrows: violet, a colour of their own (the recorded targets
are blue, the measured forces pink, the cones green-yellow-red)."""

GHOST_OPACITY = 0.75

MIN_GHOST_LENGTH = 0.03
"""[m] the auto arrow scale draws the smallest what-if target at least this long."""

MAX_ARROW_SCALE = 0.25
"""[m/N] the largest auto arrow scale (a near-zero target does not blow the others up)."""

TARGET_FLOOR = 0.05
"""[N] a what-if target below this is not a target the auto scale must show."""

WHATIF_FINGER_RGB = {"thumb": "#fdae6b", "index": "#9ecae1", "middle": "#a1d99b", "ring": "#bcbddc"}
"""The what-if traces of each finger: a paler shade of the finger's colour, dashed."""

WHATIF_LINE = "#8229dc"
RECORDED_LINE = "#495057"
OUTSIDE_MARK = "#e03131"

NUMBER_FIELDS = ("beta1", "beta2", "gamma_up", "friction_margin", "mu_init", "mu_window",
                 "weight_window")
"""The number boxes (flat ControllerParams names); each box's range, step and unit are the
parameter's own (`control.param_fields.field_info`)."""

RECORDED = "recorded"
JOB_TIMEOUT = 300.0
"""[s] after which a what-if still running is reported (and its late result ignored)."""


def whatif_changes(
    recorded: ControllerParams, numbers: dict, solver: str = RECORDED, extra: str = ""
) -> list[str]:
    """The "FIELD=VALUE" changes of the panel: the number boxes whose value differs from the
    recorded one, the solver unless "recorded", then the typed extras ("a=1, b=2")."""
    flat = recorded.flat()
    out = []
    for name, value in numbers.items():
        if isinstance(flat[name], int) and not isinstance(flat[name], bool):
            value = int(round(float(value)))
        if not math.isclose(float(value), float(flat[name]), rel_tol=0.0, abs_tol=1e-12):
            out.append(f"{name}={value}")
    if solver and solver != RECORDED:
        out.append(f"solver={solver}")
    for item in str(extra or "").replace(";", ",").split(","):
        if item.strip():
            out.append(item.strip())
    return out


# -- ghost arrows -------------------------------------------------------------------------------
SEGMENTS = 12
_SHAFT_R, _HEAD_R, _HEAD_L = 0.0018, 0.0040, 0.006
"""Ghost arrow shaft and head radius, head length [m] (a little wider than the recorded
targets' arrows, so that both show where they coincide)."""
_IDX = np.arange(SEGMENTS)
_ANGLES = 2 * np.pi * _IDX / SEGMENTS
_RING = np.stack([np.cos(_ANGLES), np.sin(_ANGLES), np.zeros(SEGMENTS)], axis=1)
VERTS_PER_ARROW = 3 * SEGMENTS + 1
"""Rings: shaft bottom, shaft top, head rim; then the tip."""


def _arrow_faces(n: int) -> np.ndarray:
    s, i = SEGMENTS, _IDX
    j = (i + 1) % s
    one = np.concatenate([
        np.stack([i, j, s + j], axis=1), np.stack([i, s + j, s + i], axis=1),  # shaft
        np.stack([2 * s + i, 2 * s + j, np.full(s, 3 * s)], axis=1),  # head cone
        np.stack([s + i, s + j, 2 * s + j], axis=1),  # the head's underside
        np.stack([s + i, 2 * s + j, 2 * s + i], axis=1),
    ])
    return np.concatenate([one + k * VERTS_PER_ARROW for k in range(n)]).astype(np.uint32)


def arrow_mesh(origins: np.ndarray, vectors: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(n * VERTS_PER_ARROW, 3) float32 vertices of n arrows from `origins` along `vectors`
    [m] (a masked-out arrow collapses onto its origin: drawn as nothing)."""
    out = np.zeros((len(origins), VERTS_PER_ARROW, 3))
    for k, (o, v) in enumerate(zip(origins, vectors, strict=True)):
        length = float(np.linalg.norm(v))
        if not mask[k] or length < 1e-6:
            out[k] = o
            continue
        head = min(_HEAD_L, 0.6 * length)
        R = geo.rotation_z_to(v / length)
        z = np.array([0.0, 0.0, 1.0])
        local = np.concatenate([
            _RING * _SHAFT_R,
            _RING * _SHAFT_R + z * (length - head),
            _RING * _HEAD_R + z * (length - head),
            [z * length],
        ])
        out[k] = o + local @ R.T
    return out.reshape(-1, 3).astype(np.float32)


class GhostArrows:
    """The what-if targets in 3D: one semi-transparent mesh of four arrows (one per finger)."""

    def __init__(self, server: viser.ViserServer):
        n = len(FINGERS)
        self.handle = server.scene.add_mesh_simple(
            "/forces/whatif",
            np.zeros((n * VERTS_PER_ARROW, 3), np.float32),
            _arrow_faces(n),
            color=WHATIF_RGB,
            opacity=GHOST_OPACITY,
            side="double",
            cast_shadow=False,
            receive_shadow=False,
            visible=False,
        )
        self.shown = np.zeros(n, bool)

    def update(self, origins, forces, mask, shown: bool, scale: float = geo.FORCE_SCALE) -> None:
        """Pose the arrows: `forces` [N] drawn at `scale` [m/N] from `origins` [m]."""
        mask = np.asarray(mask, bool) & (np.linalg.norm(forces, axis=1) > 1e-4)
        self.shown = mask if shown else np.zeros_like(mask)
        if shown and mask.any():
            self.handle.vertices = arrow_mesh(origins, np.asarray(forces) * scale, mask)
        self.handle.visible = bool(shown and mask.any())


def auto_arrow_scale(targets: np.ndarray, has_target: np.ndarray) -> float:
    """[m/N] the arrow scale that draws the smallest what-if target (of at least
    TARGET_FLOOR) MIN_GHOST_LENGTH long: never below the console's FORCE_SCALE, at most
    MAX_ARROW_SCALE. targets: (ticks, 4, 3) [N]; has_target: (ticks, 4)."""
    size = np.linalg.norm(np.asarray(targets, float), axis=-1)[np.asarray(has_target, bool)]
    size = size[np.isfinite(size) & (size >= TARGET_FLOOR)]
    if size.size == 0:
        return geo.FORCE_SCALE
    return float(np.clip(MIN_GHOST_LENGTH / size.min(), geo.FORCE_SCALE, MAX_ARROW_SCALE))


# -- summary ------------------------------------------------------------------------------------
def _n(value: float, signed: bool = False) -> str:
    """A force [N] to 1 mN ("-0.000" shows as "+0.000": a change below a millinewton)."""
    if value is None or not math.isfinite(value):
        return "-"
    value = round(value, 3) + 0.0  # + 0.0 turns -0.0 into 0.0
    return f"{value:+.3f} N" if signed else f"{value:.3f} N"


def summary_html(result, arrow_scale: float = geo.FORCE_SCALE) -> str:
    """The panel's summary of a `WhatIfResult`: parameters changed, peak summed force and
    least cone margin recorded -> what-if, targets outside the cone, the 3D arrows' scale
    [m/N], notes and the limits."""
    c = result.comparison
    changed = (
        ", ".join(f"{k} {a} &rarr; {b}" for k, (a, b) in c.changed.items())
        if c.changed else "none (as recorded)"
    )
    method = c.method_whatif + (
        f" (recorded: {c.method_recorded})" if c.method_whatif != c.method_recorded else ""
    )
    outside = f"{c.outside_whatif} (recorded {c.outside_recorded})"
    if c.outside_whatif:
        outside += f", first at {c.first_outside_whatif_s:.2f} s"
    lines = [
        f"<b>{html.escape(c.recording)}</b>: {c.compared} transport ticks compared; method "
        f"{html.escape(method)}",
        f"parameters changed: {html.escape(changed).replace('&amp;rarr;', '&rarr;')}",
        f"peak summed target force: recorded {_n(c.peak_recorded_n)} &rarr; what-if "
        f"{_n(c.peak_whatif_n)} (change <b>{_n(c.peak_change_n, True)}</b>)",
        f"least friction-cone margin (mu {html.escape(c.cone_mu)}): recorded "
        f"{_n(c.margin_recorded_n)} &rarr; what-if {_n(c.margin_whatif_n)} "
        f"(change <b>{_n(c.margin_change_n, True)}</b>)",
        f"what-if targets outside the recorded contact's cone: {outside}",
        f"largest change of a finger's target: {_n(c.max_target_change_n)}; allocator "
        f"failures: {c.held_whatif}; replay {c.replay_s:.2f} s",
        f'3D view: <b style="color:{_rgb_hex(WHATIF_RGB)}">&#9632; what-if targets</b> '
        f"beside the recorded ones, every force arrow at {arrow_scale * 100:.1f} cm/N",
    ]
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in c.notes)
    limits = "".join(f"<li>{html.escape(limit)}</li>" for limit in c.limits)
    return (
        '<div style="font-size:0.78em;line-height:1.3">'
        + "<br>".join(lines)
        + (f'<div style="color:#868e96">notes:<ul style="margin:0;padding-left:1.2em">{notes}'
           "</ul></div>" if notes else "")
        + '<div style="color:#c2255c">limits:<ul style="margin:0;padding-left:1.2em">'
        + limits
        + "</ul></div></div>"
    )


def _rgb_hex(rgb) -> str:
    return "#" + "".join(f"{int(x):02x}" for x in rgb)


def _message(text: str, error: bool) -> str:
    color = "#c92a2a" if error else "#2b8a3e"
    return f'<div style="color:{color};font-size:0.8em">{html.escape(text, quote=False)}</div>'


# -- plots --------------------------------------------------------------------------------------
def _scales(t: np.ndarray, top: float) -> dict[str, up.Scale]:
    t0 = float(t[0]) if len(t) else 0.0
    t1 = float(t[-1]) if len(t) else 1.0
    return {"x": {"time": False, "range": [t0, max(t1, t0 + 0.5)]},  # type: ignore[dict-item]
            "y": {"range": [0.0, top]}}


def _top(*columns: np.ndarray, floor: float = 0.5) -> float:
    values = np.concatenate([np.asarray(c, float).ravel() for c in columns])
    values = values[np.isfinite(values)]
    peak = float(values.max()) if values.size else 0.0
    return max(floor, float(np.ceil(peak * 1.15 / 0.25) * 0.25))


def plot_data(result) -> dict[str, tuple[tuple[np.ndarray, ...], float]]:
    """Each what-if plot's data (x first) and y top, over the ticks where the blocks stepped
    (`tacdexgrasp.whatif.plots.series`). The marks of the summed-force plot are the what-if
    sum at the ticks where some what-if target leaves its recorded cone (NaN elsewhere)."""
    from tacdexgrasp.whatif.plots import series

    s = series(result.stream, result.whatif)
    keep = result.stream.stepped
    t = s["time_s"][keep]

    def col(name: str) -> np.ndarray:
        return np.nan_to_num(s[name][keep], nan=0.0)

    normals = []
    for f in FINGERS:
        normals += [col(f"{f}_normal_recorded_n"), col(f"{f}_normal_whatif_n")]
    margins = np.stack([s[f"{f}_margin_whatif_n"][keep] for f in FINGERS], axis=1)
    outside = (np.nan_to_num(margins, nan=0.0) < 0.0).any(axis=1)
    summed_rec, summed_wi = col("summed_recorded_n"), col("summed_whatif_n")
    marks = np.where(outside, summed_wi, np.nan)
    mu = (col("mu_recorded"), col("mu_whatif"))
    g = (col("support_recorded_n"), col("support_whatif_n"))
    return {
        "normals": ((t, *normals), _top(*normals)),
        "summed": ((t, summed_rec, summed_wi, marks), _top(summed_rec, summed_wi)),
        "mu": ((t, *mu), _top(*mu)),
        "weight": ((t, *g), _top(*g)),
    }


def _plot(gui, title: str, series: list, y_label: str):
    return gui.add_uplot(
        tuple(np.zeros(2) for _ in series),
        tuple(series),
        title=title,
        scales=_scales(np.zeros(0), 1.0),
        axes=_axes(y_label),
        legend=LEGEND,
        padding=PADDING,
        height=120,
        visible=False,
    )


class WhatIfPanel:
    """The "What-if" folder of the replay (see module doc).

    path: the recording (None: the replay was not opened from a file, Run says so); recorded:
    the recording's parameters (the number boxes start at them); presets: the folder a preset
    name is looked up in; on_result: called (no arguments) on the thread that calls `poll()`
    once a result or an error is shown, so the view redraws.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        path: Path | str | None,
        recorded: ControllerParams,
        presets: Path | str | None = "presets",
        on_result=None,
    ):
        from tacdexgrasp.whatif.replay import REPLAYABLE

        self.server = server
        self.path = Path(path) if path is not None else None
        self.recorded = recorded
        self.presets = Path(presets) if presets is not None else None
        self.on_result = on_result
        self.result = None
        self._auto_scale = geo.FORCE_SCALE
        self.error = ""
        self.job = None
        self._done: queue.SimpleQueue = queue.SimpleQueue()
        self.jobs = Jobs(lambda job_id, result, error: self._done.put((job_id, result, error)))
        self.ghosts = GhostArrows(server)
        self._rows: dict[int, int] = {}
        gui = server.gui
        flat = recorded.flat()
        with gui.add_folder("What-if", expand_by_default=True):
            self.intro = gui.add_html(
                '<div style="font-size:0.75em;color:#495057">Rerun the estimator and allocator '
                "over the whole recording with other parameters. Number boxes start at the "
                "recorded values; a changed box is set on top of the preset. Limits: open loop "
                "(the recorded contacts do not respond to the new targets); the tracker (PID) "
                "is left out.</div>"
            )
            # the run, its outcome and the summary first, where they are seen without
            # scrolling; the parameters below them
            self.run_button = gui.add_button("Run what-if", icon=viser.Icon.PLAYER_PLAY)
            self.run_button.on_click(lambda event: self.run())
            self.arrow_box = gui.add_number(
                "Arrow scale [cm/N]", 0.0, min=0.0, max=MAX_ARROW_SCALE * 100, step=0.5,
                hint="length of the 3D force arrows per newton in this view; 0: auto (the "
                "smallest what-if target drawn 3 cm long)",
            )
            self.arrow_box.on_update(lambda event: self._redraw())
            self.status = gui.add_html("")
            self.summary = gui.add_html("")
            with gui.add_folder("What-if parameters", expand_by_default=True):
                self.preset = gui.add_text(
                    "Preset", RECORDED,
                    hint="'recorded', a preset name in the presets folder, or a .json/.toml file",
                )
                self.method = gui.add_dropdown(
                    "Method", (RECORDED, *REPLAYABLE), initial_value=RECORDED,
                    hint="the method to rerun: the recorded one, or another replayable one",
                )
                self.numbers = {}
                for name in NUMBER_FIELDS:
                    info = field_info(name)
                    label = f"{name} [{info.unit}]" if info.unit else name
                    self.numbers[name] = gui.add_number(
                        label, flat[name], min=info.range[0], max=info.range[1], step=info.step,
                    )
                self.solver = gui.add_dropdown("solver", (RECORDED, "socp", "pyramid"),
                                                initial_value=RECORDED)
                self.extra = gui.add_text(
                    "Other fields", "",
                    hint="FIELD=VALUE, comma separated (e.g. mu_smoothing=5)",
                )
            fn = [_series("t", "#000")]
            for f in FINGERS:
                fn.append(_series(f"{f}", FINGER_RGB[f]))
                fn.append(_series(f"{f} what-if", WHATIF_FINGER_RGB[f], dash=True))
            self.plot_normals = _plot(gui, "Normal targets f~_n: recorded vs what-if (dashed)",
                                      fn, "[N]")
            mark: dict = {
                "label": "outside the cone (red dots)", "stroke": "rgba(0,0,0,0)", "width": 1,
                "points": {"show": True, "size": 7, "stroke": OUTSIDE_MARK, "fill": OUTSIDE_MARK},
            }
            self.plot_summed = _plot(
                gui, "Summed target force sum |f~|",
                [_series("t", "#000"), _series("recorded", RECORDED_LINE),
                 _series("what-if", WHATIF_LINE, dash=True), mark], "[N]",
            )
            self.plot_mu = _plot(
                gui, "Friction mu~", [_series("t", "#000"), _series("recorded", RECORDED_LINE),
                                      _series("what-if", WHATIF_LINE, dash=True)], "mu",
            )
            self.plot_weight = _plot(
                gui, "Support |G~|", [_series("t", "#000"), _series("recorded", RECORDED_LINE),
                                      _series("what-if", WHATIF_LINE, dash=True)], "[N]",
            )
        self.plots = {"normals": self.plot_normals, "summed": self.plot_summed,
                      "mu": self.plot_mu, "weight": self.plot_weight}

    @property
    def arrow_scale(self) -> float:
        """[m/N] the 3D arrows' scale: the box's when set, else auto from the what-if's
        targets (`auto_arrow_scale`), else the console's FORCE_SCALE."""
        chosen = float(self.arrow_box.value or 0.0)
        if chosen > 0:
            return chosen / 100.0
        if self.result is not None:
            return self._auto_scale
        return geo.FORCE_SCALE

    def _redraw(self) -> None:
        if self.result is not None:
            self.summary.content = summary_html(self.result, self.arrow_scale)
        if self.on_result is not None:
            self.on_result()

    # -- running ----------------------------------------------------------------------------------
    def request(self) -> tuple[str, list[str], str | None]:
        """(preset, changes, method) as the panel's inputs say now."""
        numbers = {name: box.value for name, box in self.numbers.items()}
        changes = whatif_changes(self.recorded, numbers, self.solver.value, self.extra.value)
        method = None if self.method.value == RECORDED else str(self.method.value)
        return str(self.preset.value).strip() or RECORDED, changes, method

    @property
    def running(self) -> bool:
        return bool(self.jobs.running)

    def run(self) -> None:
        """Start a what-if on a job thread (a GUI callback; returns at once)."""
        if self.path is None:
            self._show_error("this replay has no recording file to rerun")
            return
        if self.running:
            self.status.content = _message("a what-if is already running", True)
            return
        preset, changes, method = self.request()
        path, presets = self.path, self.presets

        def work():
            from tacdexgrasp.whatif import run_whatif

            return run_whatif(path, preset, changes, presets, method)

        described = ", ".join(changes) if changes else "no field changed"
        self.status.content = _message(f"running the what-if ({preset}; {described})...", False)
        self.run_button.disabled = True
        self.job = self.jobs.start("whatif", work, self._show, timeout=JOB_TIMEOUT)

    def poll(self) -> bool:
        """Apply the results that came back (call on the drawing thread); True if any did."""
        changed = False
        for job in self.jobs.check():
            self._show_error(f"the what-if has run for over {job.timeout:.0f} s; abandoned")
            changed = True
        while True:
            try:
                job_id, result, error = self._done.get_nowait()
            except queue.Empty:
                break
            job = self.jobs.finish(job_id)
            if job is None:
                continue
            if error is not None:
                self._show_error(_error_text(error))
            else:
                job.done(result)
            changed = True
        if changed:
            self.run_button.disabled = False
            if self.on_result is not None:
                self.on_result()
        return changed

    def wait(self, timeout: float = 120.0) -> bool:
        """Block until the running what-if is back and shown (tests); False if it was still
        running after `timeout` [s]."""
        end = time.perf_counter() + timeout
        while self.running:
            if self.poll() and not self.running:
                break
            if time.perf_counter() > end:
                return False
            time.sleep(0.01)
        self.poll()
        return True

    # -- showing ----------------------------------------------------------------------------------
    def _show_error(self, text: str) -> None:
        self.error = text
        self.status.content = _message(text, True)
        self.run_button.disabled = False

    def _show(self, result) -> str:
        self.result, self.error = result, ""
        self._rows = {int(t): k for k, t in enumerate(result.stream.ticks)}
        c = result.comparison
        done = (
            f"what-if done: peak summed force {_n(c.peak_change_n, True)}; "
            f"least cone margin {_n(c.margin_change_n, True)}"
        )
        self.status.content = _message(done, False)
        for client in self.server.get_clients().values():  # seen wherever the panel scrolled
            try:
                client.add_notification("What-if done", done + " (summary below Run what-if)",
                                        auto_close_seconds=8.0, color="violet")
            except Exception:  # a browser that just left: logged, the panel says it anyway
                logging.getLogger("tacdexgrasp.console").exception("what-if notification")
        self._auto_scale = auto_arrow_scale(result.whatif.targets, result.whatif.has_target)
        self.summary.content = summary_html(result, self.arrow_scale)
        data = plot_data(result)
        for key, handle in self.plots.items():
            columns, top = data[key]
            handle.scales = _scales(columns[0], top)
            handle.data = columns
            handle.visible = True
        return ""

    def update(self, record, shown: bool = True) -> None:
        """The ghost arrows at `record`'s tick (hidden without a result or off the targets
        overlay)."""
        k = self._rows.get(int(record.tick)) if self.result is not None else None
        if k is None:
            self.ghosts.update(np.zeros((4, 3)), np.zeros((4, 3)), np.zeros(4, bool), False)
            return
        w = self.result.whatif
        origins = np.asarray(record.contact_points, float)
        mask = w.has_target[k] & np.asarray(record.in_contact, bool)
        self.ghosts.update(origins, w.targets[k], mask, shown, self.arrow_scale)


def _error_text(error: BaseException) -> str:
    """The library's message (WhatIfError, MissingObservations, a read error) as is; anything
    else with its type."""
    from tacdexgrasp.recording.reader import RecordingError
    from tacdexgrasp.whatif import WhatIfError

    if isinstance(error, (WhatIfError, RecordingError, OSError)):
        return f"what-if refused: {error}"
    return f"what-if failed: {type(error).__name__}: {error}"
