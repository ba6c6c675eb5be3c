"""The console in a real browser: Debian's chromium driven by Playwright (software WebGL).

An operator opens the page in a 1400 x 900 window (the simulation waits for it), starts a
recording, runs Predict (a ghost hand shows the plan), Grasp and Transport with the buttons,
nudges the beta1 slider, pours 15 g into the tissue pack once it hangs in the fingers, picks
the plot below the forces (it fits the window; legends show no "--"), looks at the hand, takes
the screenshots, and hits the E-stop with Esc while a number box has the focus. Afterwards
the recording is read back: it holds the operator's commands and the pour, and the SOCP's
targets carried the extra weight.

What the pour is checked by. The default method ("robust") relaxes its grip after the lift:
its allocator keeps a grip floor per contact, raised to the measured normal force whenever the
contact slips (while the fingers close and the weight comes onto them) and lowered by
`robust.grip_relax` (0.005 N) per tick while it sticks, about 0.3 N/s over the tissue's thumb
and index, for some 5 s after the lift. While a floor binds, the normal targets are set by it,
not by G~: a pour early in that relaxation still sees the summed normal targets fall (3.00 ->
2.66 N in the flaky runs, the 1 s before the pour against 2.5-3.5 s after it), although the
grip is more than the added weight needs. What the controller must do, and what is asserted
against the ticks just before the mass is added: the estimator sees the pour (|G~| rises),
the SOCP's targets rise with it (their net force |sum_i f~_i| balances (1 + load_margin) G~),
every target stays inside its planned cone (|f~_t| <= friction_margin mu~ f~_n), and the
heavier object stays up. The windows are in simulated time, from the recorded ticks, so the
machine's load does not move them.

Screenshots go to a temporary folder (their paths are printed); with TDG_DOCS_SCREENSHOT=1
the transport view is also written to docs/console.png. Skipped when /usr/bin/chromium or
Playwright is missing (never runs `playwright install`).
"""

from __future__ import annotations

import os
import re
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.xdist_group("browser")  # one chromium at a time

CHROMIUM = Path("/usr/bin/chromium")
if not CHROMIUM.exists():
    pytest.skip(f"{CHROMIUM} is missing (apt-get install chromium)", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="Playwright (python) is missing")

from app.console.recording import ConsoleRecorder  # noqa: E402
from app.console.server import Console  # noqa: E402
from tacdexgrasp.control.registry import DEFAULT_METHOD  # noqa: E402
from tacdexgrasp.episode import EpisodeConfig  # noqa: E402
from tacdexgrasp.recording import read_recording  # noqa: E402
from tacdexgrasp.runtime.scenarios import LIFT_HEIGHT  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
VIEWPORT = {"width": 1400, "height": 900}

FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
"""Headless software rendering, nothing fetched from the network; the fresh --user-data-dir
is the persistent context's."""

RENDER_HZ = 10.0
"""[Hz] the console's frame rate here (30 by default): a software-rendered page on 2 cores
answers clicks sooner when it redraws less; nothing checked depends on it."""

POUR = 0.015
"""[kg] poured into the tissue pack (the Disturb tab's default, over 1.5 s)."""

WINDOW = 1.0
"""[s] of simulated time averaged before the pour and after it has settled."""

UI_TIMEOUT = 120.0
"""[s] the longest one browser action may take. A software-rendered page on a loaded 2-core
machine answers in seconds, sometimes tens of seconds (the timings printed at the end say
how long each step took); what the test checks does not depend on it."""


PLOT_TIMES = """() => {
  const m = document.body.textContent.match(/t = (-?[0-9]+[.][0-9]+) s/);
  const reg = (window.__viserTestpoints || {}).uplots || {};
  const plots = Object.values(reg).map(v => v.chart).filter(ch => ch.root.isConnected)
    .map(ch => {
      const x = ch.data[0];
      const title = ch.root.querySelector(".u-title");
      return {title: title ? title.textContent : "", last: x[x.length - 1],
              min: ch.scales.x.min, max: ch.scales.x.max};
    });
  return {status: m ? parseFloat(m[1]) : null, plots: plots};
}"""
"""Read in the page in one go: the status line's time [s] and, for every chart on it, the
last time in its data and its time axis' range [s] (viser's uPlot test hook)."""

PLOT_LAG = 0.6
"""[s] of simulated time the plots' last sample may trail the status line's time (the plots
update at 10 Hz, the status at every frame; at speed 2: 0.2 s, plus a frame in flight)."""

ESTOP_BANNER_MS = 100.0
"""[ms] from the Esc key's handler to the page's own E-stop banner in the DOM, measured in
the page."""


def check_plots_current(page, timeout: float, what: str) -> dict:
    """Wait until every chart's last sample is within PLOT_LAG of the status line's time
    and inside its time axis (a page left trailing, as after a Reset before, never gets
    there); returns the last reading."""
    t0 = time.perf_counter()
    while True:
        read = page.evaluate(PLOT_TIMES)
        plots = read["plots"]
        ok = read["status"] is not None and len(plots) >= 2 and all(
            abs(read["status"] - p["last"]) <= PLOT_LAG
            and p["min"] is not None and p["min"] - 1e-6 <= p["last"] <= p["max"] + 1e-6
            for p in plots
        )
        if ok:
            return read
        if time.perf_counter() - t0 > timeout:
            raise AssertionError(f"{what}: the plots are not current: {read}")
        time.sleep(0.25)


PLOT_BOTTOM = """title => {
  const t = [...document.querySelectorAll(".u-title")].find(e => e.textContent.includes(title));
  const chart = t && t.closest(".uplot");
  const r = chart && chart.getBoundingClientRect();
  return r && r.height > 100 && chart.querySelector(".u-legend") ? r.bottom : null;
}"""
"""The bottom [px] of the uPlot chart with the given title, legend included, once drawn."""


def wait_until(predicate, timeout: float, what: str) -> float:
    t0 = time.perf_counter()
    while not predicate():
        if time.perf_counter() - t0 > timeout:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.02)
    return time.perf_counter() - t0


def pour_response(rec, friction_margin: float) -> dict:
    """From the recording: means over the WINDOW s just before the mass is added and over
    WINDOW s from 1 s after the pour ended (net target force |sum f~| [N], support |G~| [N],
    summed normal targets [N], the object's height [m]), and from the pour's start to the end
    of that window the largest excess of a target over its planned cone,
    max(|f~_t| - friction_margin mu~ f~_n) [N]. rec: the read recording."""
    starts = [t for _, t, text, _ in rec.texts() if text.startswith("pouring ")]
    assert starts, "the pour is not in the recording's events"
    t_pour = starts[0]
    frames = rec.frames()
    times = np.array([f.time for f in frames])

    def normal_targets(f) -> np.ndarray:
        return np.einsum("ij,ij->i", f.target_forces, f.normals)

    def mean(t0: float, t1: float) -> dict:
        sel = [f for f, t in zip(frames, times, strict=True) if t0 <= t < t1]
        assert len(sel) >= 20, (t0, t1, len(sel))
        net = [np.linalg.norm((f.target_forces * f.has_target[:, None]).sum(0)) for f in sel]
        return {
            "net": float(np.mean(net)),
            "support": float(np.mean([np.linalg.norm(f.gravity_est) for f in sel])),
            "normal_sum": float(np.mean([normal_targets(f)[f.has_target].sum() for f in sel])),
            "object_z": float(np.mean([f.object_position[2] for f in sel])),
            "stages": sorted({f.stage for f in sel}),
        }

    settled = t_pour + 1.5 + 1.0
    excess = []
    for f, t in zip(frames, times, strict=True):
        if not (t_pour <= t < settled + WINDOW) or f.held:
            continue  # (held: the last good targets, planned with an earlier mu~)
        fn = normal_targets(f)
        ft = np.linalg.norm(f.target_forces - fn[:, None] * f.normals, axis=1)
        excess += list((ft - friction_margin * f.mu_est * fn)[f.has_target])
    assert len(excess) >= 40, len(excess)
    return {
        "before": mean(t_pour - WINDOW, t_pour),
        "after": mean(settled, settled + WINDOW),
        "cone_excess": float(np.max(excess)),
    }


def test_operator_runs_a_grasp_in_the_browser(tmp_path):
    # the tissue pack holds reliably in the bench, so the pour tests the response, not luck
    tmp = tmp_path
    config = EpisodeConfig(object="tissue", scenario="lift_hold", method=DEFAULT_METHOD)
    recorder = ConsoleRecorder(tmp / "recordings")
    console = Console(
        config,
        port=0,
        speed=2.0,
        render_hz=RENDER_HZ,
        verbose=False,
        presets=tmp / "presets",
        recorder=recorder,
    )
    console.start()
    loop = console.loop
    t_start = loop.episode.time
    time.sleep(1.0)
    assert loop.episode.time == t_start, "the simulation ran before anyone connected"
    timings: dict[str, float] = {}
    try:
        with sync_api.sync_playwright() as p:
            context = p.chromium.launch_persistent_context(
                str(tmp / "profile"),
                executable_path=str(CHROMIUM),
                args=FLAGS,
                headless=True,
                viewport=VIEWPORT,
            )
            page = context.new_page()
            page.set_default_timeout(UI_TIMEOUT * 1e3)
            t0 = time.perf_counter()
            page.goto(f"http://127.0.0.1:{console.port}")
            page.get_by_text("You hold control.").wait_for(timeout=UI_TIMEOUT * 1e3)
            timings["page"] = time.perf_counter() - t0
            assert loop.pace.released_at == t_start  # it started when the viewer connected
            webgl = page.locator(".mantine-Notification-root", has_text="Software WebGL")
            if webgl.count():  # viser's hint about software rendering covers the scene
                webgl.first.locator("button").click(force=True)  # busy page: see press()
            timings["dismiss"] = time.perf_counter() - t0 - timings["page"]

            def button(name: str):
                return page.get_by_role("button", name=name, exact=True)

            def press(name: str) -> None:
                """Click a button once it is enabled. force: software WebGL keeps the page
                busy, and Playwright's wait for a 'stable' element then costs seconds."""
                t = time.perf_counter()
                sync_api.expect(button(name)).to_be_enabled(timeout=UI_TIMEOUT * 1e3)
                button(name).click(force=True)
                timings[f"press {name}"] = time.perf_counter() - t

            def tab(name: str) -> None:
                page.get_by_role("tab", name=name).click(force=True)

            def stage(name: str, timeout: float) -> None:
                what = f"stage {name}"
                timings[name] = wait_until(lambda: loop.episode.stage.value == name, timeout, what)

            # recording: the status line names the file
            press("Record")
            page.get_by_text(re.compile(r"REC .*_tissue_")).wait_for()
            press("Predict")
            stage("predicted", 60)

            # the ghost hand, drawn by the first frame of the stage (last_frame: drawn)
            wait_until(lambda: loop.last_frame.record.stage == "predicted", 10, "a frame")
            assert all(f.visible for f, _ in console.scene.ghosts.values())
            page.wait_for_timeout(800)
            shot0 = tmp / "console_predicted.png"
            page.screenshot(path=str(shot0))
            print(f"screenshot: {shot0}")
            press("Grasp")
            stage("grasped", 90)
            wait_until(lambda: loop.last_frame.record.stage == "grasped", 10, "a grasped frame")
            assert not any(f.visible for f, _ in console.scene.ghosts.values())
            z0 = loop.episode.commanded_wrist_pose().position[2]  # held at the grasp
            press("Transport")
            stage("transport", 30)
            sync_api.expect(page.get_by_text("approaching the pregrasp")).to_have_count(0)

            # tuning: nudge beta1 with the keyboard on its slider
            tab("Tune")
            label = page.locator("label", has_text="beta1 (smoothness)")
            slider = page.locator(f"[id='{label.get_attribute('for')}'] [role=slider]")
            slider.focus()
            for _ in range(4):
                page.keyboard.press("ArrowRight")
            wait_until(
                lambda: loop.session.params.get("beta1") > 0.05 + 1e-9, 20, "beta1 from the slider"
            )
            # the method runs with the console's value (or a later key press's: read it first)
            beta1 = loop.session.params.get("beta1")
            assert loop.episode.method.params.get("beta1") >= beta1

            # disturbance: pour once the lift is over (a gating method may pause it)
            def lifted() -> bool:  # from where the lift began (after the improved method's press)
                ep = loop.episode
                if ep.transport_started is None:
                    return False
                start = ep.lift_start_pose().position[2]
                return ep.commanded_wrist_pose().position[2] >= start + LIFT_HEIGHT - 1e-3

            timings["lift"] = wait_until(
                lifted, 120, f"the end of the lift from z = {z0:.4f} m (now {loop.episode.stage})"
            )
            t_lifted = loop.episode.time
            wait_until(lambda: loop.episode.time > t_lifted + WINDOW + 0.2, 60, "a hold")
            mass = loop.episode.rig.object_mass()
            tab("Disturb")
            press("Add mass")
            wait_until(lambda: loop.episode.rig.object_mass() > mass + POUR - 1e-3, 60, "the pour")
            t_added = loop.episode.time
            wait_until(lambda: loop.episode.time > t_added + 1.2 + WINDOW, 60, "the response")
            assert loop.episode.stage.value in ("transport", "done")

            # the view an operator reads: legends, plots without "--", all in 1400 x 900
            tab("View")
            press("Look at the hand")
            page.wait_for_timeout(1500)
            sync_api.expect(page.get_by_text("SOCP target f~").first).to_be_visible()
            legends = " ".join(page.locator(".u-legend").all_inner_texts())
            assert "--" not in legends, legends
            # the operator picks the plot below the forces; it fits the window
            monitor = console.monitor
            label = page.locator("label", has_text="More plots")
            page.locator(f"[id='{label.get_attribute('for')}']").click(force=True)
            page.get_by_role("option", name="solve time", exact=True).click(force=True)
            wait_until(lambda: monitor.plot_choice.value == "solve time", 60, "the plot choice")
            assert monitor.plot_solve.visible and not monitor.plot_weight.visible
            sync_api.expect(page.locator(".u-title", has_text="SOCP solve time")).to_be_visible()
            # the whole chart (title, plot, time axis, legend) lies inside the window: read in
            # one go in the page, since a re-scaled chart is re-created (a locator's element
            # may be gone a moment later)
            bottom = page.wait_for_function(PLOT_BOTTOM, arg="SOCP solve time").json_value()
            assert bottom <= VIEWPORT["height"], bottom
            timings["solve plot bottom [px]"] = bottom
            monitor.plot_choice.value = "weight G~"  # the default view for the picture
            monitor.show_plots("weight G~")
            page.wait_for_timeout(1500)
            # the plots end where the status line's time is (and so hold data for the picture)
            read = check_plots_current(page, 30, "in transport")
            timings["plot lag [s]"] = max(read["status"] - p["last"] for p in read["plots"])
            sync_api.expect(page.get_by_text(re.compile(r"REC .* MB"))).to_be_visible()
            shot = tmp / "console_transport.png"
            page.screenshot(path=str(shot))
            print(f"screenshot: {shot}")
            if os.environ.get("TDG_DOCS_SCREENSHOT") == "1":
                (ROOT / "docs").mkdir(exist_ok=True)
                shutil.copyfile(shot, ROOT / "docs" / "console.png")
                print(f"screenshot: {ROOT / 'docs' / 'console.png'}")

            # E-stop with Esc while a number box has the focus
            tab("Run")
            page.get_by_text("Episode", exact=True).click(force=True)  # open the folder
            seed = page.locator("label", has_text="Seed")
            box_id = seed.get_attribute("for")
            number = page.locator(f"input[id='{box_id}'], [id='{box_id}'] input").first
            number.focus()
            assert page.evaluate("document.activeElement.tagName") == "INPUT"
            page.keyboard.press("Escape")
            timings["estop"] = wait_until(lambda: loop.episode.estopped, 10, "the E-stop")
            page.get_by_text(re.compile("E-STOP LATCHED")).wait_for()
            # the page drew its own banner at the key press, then the server confirmed it
            page.wait_for_function("() => window.__tdgEstop && window.__tdgEstop.confirmed")
            banner = page.evaluate("() => window.__tdgEstop")
            shown_ms = banner["shown"] - banner["handled"]
            timings["estop key queued [ms]"] = banner["handled"] - banner["pressed"]
            timings["estop banner shown [ms]"] = shown_ms
            timings["estop banner painted [ms]"] = banner["painted"] - banner["handled"]
            timings["estop confirmed [ms]"] = banner["confirmed"] - banner["pressed"]
            assert banner["count"] == 1, banner
            # in the DOM as the key is handled, before any server reply, and drawn at the next
            # frame. (The key event itself may wait for the page: a software-rendered 3D view
            # keeps the main thread busy in tasks of 0.5-1 s on a loaded machine; printed.)
            assert shown_ms < ESTOP_BANNER_MS, banner
            assert banner["painted"] - banner["handled"] < 10 * ESTOP_BANNER_MS, banner
            assert banner["confirmed"] >= banner["shown"], banner
            sync_api.expect(page.locator("#tdg-estop-banner")).to_contain_text(
                "confirmed by the server"
            )
            assert button("Re-arm").is_enabled()
            assert button("Predict").is_disabled()
            page.wait_for_timeout(500)
            shot2 = tmp / "console_estop.png"
            page.screenshot(path=str(shot2))
            print(f"screenshot: {shot2}")
            press("Stop recording")
            # a Reset in the open page: its plots follow the new episode (they used to trail
            # it by the plot's window, ~9 s, for good)
            press("Re-arm")
            stage("idle", 30)
            episode = loop.episode
            press("Reset")
            wait_until(lambda: loop.episode is not episode, 60, "the new episode")
            wait_until(lambda: loop.episode.time > 6.0, 60, "6 s of the new episode")
            read = check_plots_current(page, 30, "after the Reset")
            timings["plot lag after reset [s]"] = max(
                read["status"] - p["last"] for p in read["plots"]
            )
            context.close()
    finally:
        console.stop()
        shutil.rmtree(tmp / "profile", ignore_errors=True)  # 100-150 MB of browser profile
    print("timings [s]:", {k: round(v, 1) for k, v in timings.items()})
    # the recording: commands, the pour, and the SOCP targets carrying the extra weight
    assert len(recorder.files) == 1
    path = recorder.files[0]
    rec = read_recording(path)
    assert rec.complete and rec.outcome["status"] == "finished", rec.problem
    events = " | ".join(t for _, _, t, _ in rec.texts())
    expected = (
        "operator: record",
        "operator: predict",
        "operator: grasp",
        "operator: transport",
        "operator: params beta1=",
        "pouring 15 g",
        "operator: E-stop",
    )
    for text in expected:
        assert text in events, (text, events)
    r = pour_response(rec, loop.session.params.get("friction_margin"))
    b, a = r["before"], r["after"]
    print(
        f"pour of {POUR * 1e3:.0f} g: net target {b['net']:.3f} -> {a['net']:.3f} N, "
        f"support |G~| {b['support']:.3f} -> {a['support']:.3f} N, summed normal targets "
        f"{b['normal_sum']:.3f} -> {a['normal_sum']:.3f} N (not asserted: the grip may still "
        f"relax, see module doc), object z {b['object_z']:.4f} -> {a['object_z']:.4f} m, "
        f"largest cone excess {r['cone_excess']:.2e} N"
    )
    weight = POUR * 9.81  # 0.147 N
    assert a["support"] - b["support"] > 0.6 * weight, r  # the estimator saw the pour
    assert a["net"] - b["net"] > 0.6 * weight, r  # the targets rise with it
    assert r["cone_excess"] < 1e-3, r  # inside the cones the program planned with
    assert a["object_z"] > b["object_z"] - 0.005, r  # and the heavier object stays up
    shutil.rmtree(tmp / "recordings", ignore_errors=True)  # read: the screenshots stay
