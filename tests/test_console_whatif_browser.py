"""The replay console's What-if panel in a real browser (Debian's chromium via Playwright,
software WebGL, as tests/test_console_browser.py): a 3-4 s recording is opened in the replay,
beta2 is typed into the What-if panel, Run what-if is clicked, and the summary (the peak
summed force's change and the limits) and the what-if plots appear; the ghost arrows are
drawn at a transport tick. Two screenshots (the summary with the 3D view, the what-if plots)
go to a temporary folder (their paths are printed).
Skipped when /usr/bin/chromium or Playwright is missing (never runs `playwright install`).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.xdist_group("browser")  # one chromium at a time

CHROMIUM = Path("/usr/bin/chromium")
if not CHROMIUM.exists():
    pytest.skip(f"{CHROMIUM} is missing (apt-get install chromium)", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="Playwright (python) is missing")

from test_console_whatif import record_episode  # noqa: E402

from app.console.replay import open_replay  # noqa: E402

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
UI_TIMEOUT = 120.0
"""[s] the longest one browser action may take (a software-rendered page on a loaded 2-core
machine); nothing checked depends on it."""


def wait_until(predicate, timeout: float, what: str) -> None:
    t0 = time.perf_counter()
    while not predicate():
        if time.perf_counter() - t0 > timeout:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.02)


def test_a_whatif_from_the_browser():
    tmp = Path(tempfile.mkdtemp(prefix="tdg_whatif_browser_"))
    path, _ = record_episode(tmp / "rec", transport_s=0.6)  # about 3.8 s in all
    server, replay = open_replay(path, port=0, verbose=False)
    replay.period = 0.1  # 10 Hz: a software-rendered page answers sooner
    replay.start()
    panel = replay.whatif
    try:
        with sync_api.sync_playwright() as p:
            context = p.chromium.launch_persistent_context(
                str(tmp / "profile"), executable_path=str(CHROMIUM), args=FLAGS,
                headless=True, viewport=VIEWPORT,
            )
            page = context.new_page()
            page.set_default_timeout(UI_TIMEOUT * 1e3)
            page.goto(f"http://127.0.0.1:{server.get_port()}")
            page.get_by_text("Run what-if").wait_for()
            webgl = page.locator(".mantine-Notification-root", has_text="Software WebGL")
            if webgl.count():  # viser's hint about software rendering covers the scene
                webgl.first.locator("button").click(force=True)
            label = page.locator("label", has_text="beta2")
            box_id = label.get_attribute("for")
            number = page.locator(f"input[id='{box_id}'], [id='{box_id}'] input").first
            number.fill("0.05")
            number.press("Tab")
            wait_until(lambda: panel.numbers["beta2"].value == 0.05, UI_TIMEOUT, "beta2 typed")
            page.get_by_role("button", name="Run what-if", exact=True).click(force=True)
            page.get_by_text("peak summed target force").wait_for()
            assert panel.result is not None and panel.error == ""
            c = panel.result.comparison
            assert c.changed["beta2"][1] == 0.05
            summary = page.locator("text=peak summed target force").first.inner_text()
            assert f"{c.peak_change_n:+.3f} N" in summary
            page.get_by_text("the tracker (force PID) is left out", exact=False).wait_for()
            sync_api.expect(
                page.locator(".u-title", has_text="Summed target force")
            ).to_be_visible()
            # a transport tick with what-if targets, the camera at the hand
            stream, wi = panel.result.stream, panel.result.whatif
            k = int(np.flatnonzero(stream.stepped & wi.has_target.any(axis=1))[-1])
            replay.seek(k)
            wait_until(lambda: replay._shown == k, UI_TIMEOUT, "the tick drawn")
            assert panel.ghosts.handle.visible
            page.get_by_role("button", name="Look at the hand", exact=True).click(force=True)
            page.get_by_text("peak summed target force").scroll_into_view_if_needed()
            page.wait_for_timeout(1500)
            shot = tmp / "whatif_replay.png"
            page.screenshot(path=str(shot))
            print(f"screenshot: {shot}")
            page.locator(".u-title", has_text="Support |G~|").scroll_into_view_if_needed()
            page.wait_for_timeout(800)
            shot2 = tmp / "whatif_plots.png"
            page.screenshot(path=str(shot2))
            print(f"screenshot: {shot2}")
            context.close()
    finally:
        replay.stop()
        server.stop()
