"""The monitor panel everyone sees: status line, stage, per-finger state, estimates, plots.

Shared by all browsers (server-scoped). Created once; `update(frame)` assigns texts every
frame (viser skips unchanged values) and plot data at `plot_hz`.
"""

from __future__ import annotations

import html
import threading
import time

import numpy as np
import viser
import viser.uplot as up

from app.console.frame import FORCE_STAGES, ViewFrame, normal_forces
from app.console.geometry import FORCE_SCALE, cone_usage, ratio_colors
from app.console.history import History
from app.console.scene import MEASURED_RGB, TARGET_RGB
from tacdexgrasp.core.types import FINGERS, GRAVITY

FINGER_RGB = {"thumb": "#e6550d", "index": "#3182bd", "middle": "#31a354", "ring": "#756bb1"}

STAGE_RGB = {
    "idle": "#868e96",
    "predicted": "#1c7ed6",
    "approach": "#1098ad",
    "closing": "#0ca678",
    "grasped": "#37b24d",
    "transport": "#f08c00",
    "done": "#2f9e44",
    "release": "#868e96",
    "estop": "#e03131",
    "failed": "#c2255c",
}


def _series(label: str, color: str, dash: bool = False, width: float = 1.5) -> up.Series:
    s: dict = {"label": label, "stroke": color, "width": width}
    if dash:
        s["dash"] = (6.0, 4.0)
    return s  # type: ignore[return-value]


def _axes(y_label: str) -> tuple[up.Axis, ...]:
    """Time axis, and a y axis with ticks at least 16 px apart (a short plot then still labels
    two or three values, its top included)."""
    return (
        {"label": "t [s]", "size": 30},
        {"label": y_label, "size": 48, "space": 16},
    )  # type: ignore[return-value]


LEGEND: up.Legend = {"live": False}  # type: ignore[typeddict-item]
"""Series names only: uPlot's live values read "--" whenever the cursor is off the plot."""

PADDING = (14, 10, 0, 0)
"""Plot padding (top, right, bottom, left) [px]: room for the top y label."""

MIN_SPAN = 2.0
"""Shortest x range of a plot [s]: a shorter one repeats rounded tick labels."""

Y_FLOOR = {"forces": 3.0, "weight": 1.0, "mu": 1.0, "solve": 2.0}
"""Smallest y range top of each plot (N, N, -, ms), so an empty plot has a sensible axis."""

Y_STEP = {"forces": 0.5, "weight": 0.25, "mu": 0.25, "solve": 1.0}
"""Steps in which a plot's y range grows (so the plots are not re-scaled every update)."""


def _scales(x_range: tuple[float, float], y_top: float) -> dict[str, up.Scale]:
    x: dict = {"time": False, "range": list(x_range)}
    return {"x": x, "y": {"range": [0.0, y_top]}}  # type: ignore[dict-item]


def y_top(key: str, columns: tuple[np.ndarray, ...]) -> float:
    """Top of a plot's y range: the data's maximum with 10 % head room, rounded up to the
    plot's step, at least its floor."""
    values = [np.max(c) for c in columns[1:] if len(c)]
    peak = max(values) if values else 0.0
    step = Y_STEP[key]
    return max(Y_FLOOR[key], float(np.ceil(peak * 1.1 / step) * step))


PAGE_AHEAD = 1.0
"""[s] of simulated time the time axis reaches past the newest sample when it moves on."""


def x_range(time: np.ndarray, current: tuple[float, float] | None = None) -> tuple[float, float]:
    """The time axis [s] of a plot: from the oldest sample to PAGE_AHEAD past the newest (at
    least MIN_SPAN); `current` is kept while the newest sample lies inside it.

    Always a fixed range: viser's chart keeps an automatic x range relative to its data
    across updates (to keep a user's zoom), and a jump of the data (a reset, a replay seek)
    left that window trailing the data by seconds, for good. A fixed range is re-sent (and
    the chart re-created) about once per PAGE_AHEAD of simulated time.
    """
    if len(time) == 0:
        return (0.0, MIN_SPAN)
    t0, t1 = float(time[0]), float(time[-1])
    if current is not None and current[0] <= t0 <= t1 <= current[1]:
        return current
    return (t0, max(t1 + PAGE_AHEAD, t0 + MIN_SPAN))


ARROW_LEGEND = (
    '<div style="font-size:0.75em;line-height:1.3">'
    "Arrows ({scale} cm/N): "
    '<span style="color:{target};font-weight:700">&#9632; SOCP target f~</span> '
    '<span style="color:{measured};font-weight:700">&#9632; measured f</span>; small: taxels. '
    "Cones drawn at &mu;~; colour = |f<sub>t</sub>| / (&mu; f<sub>n</sub>) at the true &mu; "
    "(simulation), else at &mu;~ and red only where the slip detector fires:"
    '<div style="display:flex;align-items:center;gap:4px">'
    "<span>0 grip to spare</span>"
    '<span style="flex:1;height:8px;border-radius:3px;background:linear-gradient(90deg,'
    'rgb(40,190,80) 0%,rgb(240,200,30) 70%,rgb(230,40,40) 100%)"></span>'
    "<span>0.7</span>"
    '<span style="width:18px;height:8px;border-radius:3px;background:rgb(230,40,40)"></span>'
    "<span>1 slides</span></div></div>"
)
"""The legend of the arrows and the cone colours (filled with the arrow colours)."""


def arrow_legend(scale: float = FORCE_SCALE) -> str:
    """The arrows' legend for force arrows drawn at `scale` [m/N]."""
    return ARROW_LEGEND.format(
        scale=f"{scale * 100:.3g}", target=_hex(TARGET_RGB), measured=_hex(MEASURED_RGB)
    )


_TRUTH = "#495057"
_FORCE_SERIES = [_series("t [s]", "#000")] + [
    s
    for f in FINGERS
    for s in (_series(f"{f} f~", FINGER_RGB[f], dash=True), _series(f"{f} f", FINGER_RGB[f]))
]
PLOTS = {
    "forces": ("Normal force: target f~ (dashed) vs measured f", _FORCE_SERIES, "f_n [N]", 150, 5),
    "weight": (
        "Support G~ vs the true weight",
        [_series("t", "#000"), _series("|G~|", "#f08c00"),
         _series("true m g", _TRUTH, dash=True)],
        "[N]", 110, 7,
    ),
    "mu": (
        "Friction mu~ vs the truth",
        [_series("t", "#000"), _series("mu~", "#1c7ed6"), _series("true mu", _TRUTH, dash=True)],
        "mu", 110, 8,
    ),
    "solve": (
        "SOCP solve time", [_series("t", "#000"), _series("solve", "#c2255c")], "[ms]", 110, 9,
    ),
}
"""Each plot: (title, series, y label, height [px], order in the panel)."""

PLOT_COLUMNS = {"weight": ("G_est", "G_true"), "mu": ("mu_est", "mu_true"), "solve": ("solve_ms",)}
"""The History columns of the plots below the forces (the forces: target and measured per
finger)."""

PLOT_CHOICES = {
    "weight G~": ("weight",),
    "friction mu~": ("mu",),
    "solve time": ("solve",),
    "weight and friction": ("weight", "mu"),
    "all three": ("weight", "mu", "solve"),
}
"""The "More plots" choices: which plots are shown below the normal forces."""

DEFAULT_PLOTS = "weight G~"
"""One plot below the forces: the panel then fits a 1400 x 900 window."""


class MonitorPanel:
    """Status texts and plots (see module doc). The normal-force plot is always shown; below
    it the "More plots" choice shows the weight, friction or solver plot (or several), so
    that the panel fits a 1400 x 900 window. (Plots are hidden, not put in tabs: viser 1.1
    leaves a uPlot chart stale after its tab was switched away and back.)"""

    def __init__(self, server: viser.ViserServer, capacity: int = 450, plot_hz: float = 10.0):
        gui = server.gui
        self.history = History(capacity)
        self.plot_period = 1.0 / plot_hz
        self._last_plot = -np.inf
        self._plotted_version = -1
        self._scaled: dict[str, tuple] = {}
        self._gui = gui
        self._mutex = threading.RLock()  # the loop thread plots; a GUI callback picks plots
        self.panel = gui.add_panel()
        self.tab = self.panel.add_tab("Monitor", icon=viser.Icon.ACTIVITY)
        with self.tab:
            self.banner = gui.add_html("", order=0)
            self.status = gui.add_markdown("starting...", order=1)
            self.recording = gui.add_html("", order=1.5)
            self.message = gui.add_html("", order=2)
            self.fingers = gui.add_html("", order=3)
            self.estimates = gui.add_markdown("", order=4)
            self.legend = gui.add_html(arrow_legend(), order=4.5)
            self.plot_choice = gui.add_dropdown(
                "More plots", tuple(PLOT_CHOICES), initial_value=DEFAULT_PLOTS, order=6,
                hint="which plots to show below the forces (for everyone watching)",
            )
        self.plot_forces = self._make("forces")
        self.plot_weight = self._make("weight")
        self.plot_mu = self._make("mu", False)
        self.plot_solve = self._make("solve", False)
        self.plot_choice.on_update(lambda _: self.show_plots(self.plot_choice.value))
        self.show_plots(DEFAULT_PLOTS)
        self.panel.dock_left()
        self.panel.set_width(360)

    def update(self, frame: ViewFrame) -> None:
        r, st = frame.record, frame.status
        for record in frame.records or (r,):
            self.history.append(record, st.params.estimator.mu_init, st.params.estimator.mass_init)
        self.banner.content = _banner(r.stage, st)
        self.status.content = _status_line(frame)
        self.recording.content = _recording_line(st.recording)
        color = "#c92a2a" if st.message_is_error else "#2b8a3e"
        self.message.content = (
            f'<div style="color:{color};font-size:0.8em">{html.escape(st.message)}</div>'
            if st.message
            else ""
        )
        self.fingers.content = _finger_table(frame)
        self.estimates.content = _estimates(frame)
        now = time.perf_counter()
        due = now - self._last_plot >= self.plot_period
        if due and self.history.version != self._plotted_version:
            self._plot()
            self._last_plot = now
            self._plotted_version = self.history.version

    def _handles(self) -> dict[str, viser.GuiUplotHandle]:
        return {
            "forces": self.plot_forces,
            "weight": self.plot_weight,
            "mu": self.plot_mu,
            "solve": self.plot_solve,
        }

    def _make(self, key: str, visible: bool = True) -> viser.GuiUplotHandle:
        """A new chart for plot `key` (a new element in every browser), with the data and
        scales of now."""
        title, series, y_label, height, order = PLOTS[key]
        data = self._data(key)
        scale = (x_range(data[0]), y_top(key, data))
        self._scaled[key] = scale
        with self.tab:
            return self._gui.add_uplot(
                data,
                tuple(series),
                title=title,
                scales=_scales(*scale),
                axes=_axes(y_label),
                legend=LEGEND,
                padding=PADDING,
                height=height,
                order=order,
                visible=visible,
            )

    def show_plots(self, choice: str) -> None:
        """Show the plots of a PLOT_CHOICES entry below the forces, hide the others."""
        shown = PLOT_CHOICES[choice]
        with self._mutex:
            for key, handle in self._handles().items():
                if key == "forces":
                    continue
                if key in shown and not handle.visible:
                    # a chart shown again is re-created in the browser with the props it had
                    # when hidden: send its scales anew with the data
                    self._scaled.pop(key, None)
                handle.visible = key in shown
            self._plotted_version = -1  # refill the shown plots at the next update

    def _data(self, key: str) -> tuple[np.ndarray, ...]:
        h = self.history
        if key == "forces":
            cols = []
            for f in FINGERS:
                cols += [f"ft_{f}", f"fn_{f}"]
            return h.columns(*cols)
        return h.columns(*PLOT_COLUMNS[key])

    def _plot(self) -> None:
        with self._mutex:
            times = self.history.column("time")
            for key, handle in self._handles().items():
                if not handle.visible:
                    continue
                data = self._data(key)
                shown = self._scaled.get(key)
                scale = (x_range(times, shown and shown[0]), y_top(key, data))
                if self._scaled.get(key) != scale:  # a new range re-creates the chart
                    self._scaled[key] = scale
                    handle.scales = _scales(*scale)
                handle.data = data


def _hex(rgb) -> str:
    return "#" + "".join(f"{int(x):02x}" for x in rgb)


def _recording_line(rec) -> str:
    """The recording's state: file name and size, or how to start one."""
    if rec is None:
        return ""
    if rec.error:
        return f'<div style="color:#c92a2a;font-size:0.8em">{html.escape(rec.error)}</div>'
    if not rec.active:
        return (
            '<div style="color:#868e96;font-size:0.8em">not recording (Run tab: Record; '
            f"files go to {html.escape(rec.folder)}/)</div>"
        )
    name = html.escape(rec.name or "starting...")
    size = f"{rec.size_bytes / 1e6:.2f} MB"
    extra = f" &middot; {rec.dropped} ticks dropped (disk too slow)" if rec.dropped else ""
    live = (
        f' &middot; live: <a href="{html.escape(rec.viewer_url)}" target="_blank">viewer</a>'
        if rec.viewer_url.startswith("http")
        else (f" &middot; live: {html.escape(rec.viewer_url)}" if rec.viewer_url else "")
    )
    return (
        f'<div style="font-size:0.8em"><span style="color:#e03131;font-weight:700">'
        f"&#9679; REC</span> {name} &middot; {size}{extra}{live}</div>"
    )


def _banner(stage: str, st) -> str:
    if st.estopped:
        return (
            '<div style="background:#e03131;color:white;font-weight:700;padding:6px;'
            'border-radius:4px;text-align:center">E-STOP LATCHED: hand open, wrist held. '
            "Re-arm to continue.</div>"
        )
    color = STAGE_RGB.get(stage, "#868e96")
    extra = " &middot; PAUSED" if st.paused else ""
    mode = " &middot; REPLAY" if st.mode == "replay" else ""
    text = (
        f'<div style="font-weight:400;font-size:0.85em">{html.escape(st.stage_text)}</div>'
        if st.stage_text
        else ""
    )
    return (
        f'<div style="background:{color};color:white;font-weight:600;padding:4px 8px;'
        f'border-radius:4px">stage: {html.escape(stage)}{extra}{mode}{text}</div>'
    )


def _status_line(frame: ViewFrame) -> str:
    r, st = frame.record, frame.status
    speed = "max" if st.speed <= 0 else f"{st.speed:g}x"
    if st.mode == "replay":
        return (
            f"**replay** at {speed} · **solve** {r.solve_time_s * 1e3:.2f} ms · "
            f"t = {r.time:.2f} s  \n{html.escape(st.object_name)} · {st.method} · {st.scenario}"
            f" · seed {st.seed}"
        )
    return (
        (f"**rig** {html.escape(st.rig_status)}  \n" if st.rig_status else "")
        + f"**RTF** {st.rtf:.2f}x (speed {speed}) · **control** {st.control_hz:.1f} Hz · "
        f"**console** {st.render_hz:.0f} Hz · **solve** {r.solve_time_s * 1e3:.2f} ms · "
        f"t = {r.time:.2f} s  \n{html.escape(st.object_name)} · {st.method} · {st.scenario}"
        f" · seed {st.seed}"
    )


def _finger_table(frame: ViewFrame) -> str:
    r = frame.record
    fn, ft = normal_forces(r)
    live = r.stage in FORCE_STAGES
    usage = cone_usage(r.force_ratio, r.force_ratio_true, r.slipping)
    colors = ratio_colors(usage)
    rows = []
    for k, f in enumerate(FINGERS):
        contact = "&#9679;" if r.in_contact[k] else "&#9675;"
        est, true = r.force_ratio[k], r.force_ratio_true[k]
        ratio_text = f"{est:.2f}" if np.isfinite(est) else "-"
        if np.isfinite(true):
            ratio_text += f" / {true:.2f}"
        if r.slipping[k]:
            ratio_text += " slips"
        rgb = "#" + "".join(f"{int(x):02x}" for x in colors[k])
        ratio_cell = (
            f'<span style="background:{rgb};color:white;padding:0 4px;border-radius:3px">'
            f"{ratio_text}</span>"
            if np.isfinite(usage[k])
            else ratio_text
        )
        target = f"{ft[k]:.2f}" if (live and r.has_target[k]) else "-"
        limit = "&#9888; limit" if (live and r.at_limit[k]) else ""
        rows.append(
            f'<tr><td style="color:{FINGER_RGB[f]};font-weight:600">{f}</td>'
            f"<td>{contact}</td><td>{fn[k]:.2f}</td><td>{target}</td><td>{ratio_cell}</td>"
            f'<td style="color:#e03131">{limit}</td></tr>'
        )
    head = (
        "<tr><th>finger</th><th>contact</th><th>f<sub>n</sub> [N]</th><th>f~<sub>n</sub> [N]</th>"
        "<th>|f<sub>t</sub>|/&mu;~f<sub>n</sub> (/ at true &mu;)</th><th></th></tr>"
    )
    return (
        '<table style="width:100%;font-size:0.75em;line-height:1.15;text-align:left">'
        + head
        + "".join(rows)
        + "</table>"
    )


def _estimates(frame: ViewFrame) -> str:
    r = frame.record
    mu = f"{r.mu_est:.2f}" if np.isfinite(r.mu_est) else "-"
    mass = f"{r.mass_est * 1000:.0f} g" if np.isfinite(r.mass_est) else "-"
    g = float(np.linalg.norm(r.gravity_est))
    g_text = f"{g:.2f} N" if np.isfinite(g) else "-"
    return (
        f"mu~ **{mu}** (true {r.mu_true:.2f}) · m~ **{mass}** (true {r.mass_true * 1000:.0f} g)"
        f" · \\|G~\\| **{g_text}** (true {r.mass_true * GRAVITY:.2f} N)"
    )
