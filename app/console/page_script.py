"""The script the console sends to every browser: the E-stop from any focus, with a banner
drawn by the page itself at once.

Esc anywhere (or a click on the E-STOP button) shows a red banner at the top of the page in
the same event handler: "E-STOP sent", before anything has gone to the server. The banner
turns into "E-STOP latched: confirmed by the server in N ms" when the server's own banner
("E-STOP LATCHED", drawn from the loop's state) reaches the page, and says so when no
confirmation came within CONFIRM_WAIT_MS. viser's Esc hotkey does not fire while a text or
number box has the focus; there the script clicks the E-STOP button itself.

The page keeps its timings in `window.__tdgEstop` (performance.now() [ms]): `pressed` (the
key or click event's time stamp), `handled` (the handler ran: later than `pressed` by as
long as the page's main thread was busy, e.g. drawing the 3D view in software), `shown`
(banner in the DOM), `painted` (the next animation frame after it), `confirmed` (the
server's banner seen), `count` (presses). The browser test reads them.
"""

from __future__ import annotations

CONFIRM_WAIT_MS = 2000
"""[ms] after which the page's banner says the server has not confirmed yet."""

SERVER_BANNER = "E-STOP LATCHED"
"""Text of the monitor's banner while the loop holds the E-stop (`panels._banner`)."""

PAGE_SCRIPT = """
if (!window.__tdgEstop) {
  var state = window.__tdgEstop = {pressed: null, shown: null, painted: null,
                                   handled: null, confirmed: null, count: 0,
                                   clicking: false};
  var poll = null;
  var banner = function () {
    var el = document.getElementById("tdg-estop-banner");
    if (!el) {
      el = document.createElement("div");
      el.id = "tdg-estop-banner";
      el.setAttribute("role", "alert");
      el.style.cssText = "position:fixed;top:0;left:50%;transform:translateX(-50%);" +
        "z-index:100000;background:#e03131;color:#fff;font:700 15px sans-serif;" +
        "padding:8px 18px;border-radius:0 0 6px 6px;box-shadow:0 2px 8px rgba(0,0,0,.45);" +
        "pointer-events:none;white-space:nowrap";
      document.body.appendChild(el);
    }
    return el;
  };
  var latched = function () {
    return document.body.textContent.indexOf("__SERVER_BANNER__") >= 0;
  };
  var show = function (eventTime) {
    var now = performance.now();
    if (state.clicking) return;  // the click the Esc handler itself sends
    state.handled = now;
    state.pressed = Math.min(eventTime, now);
    state.count += 1;
    state.confirmed = null;
    state.painted = null;
    var el = banner();
    el.textContent = "E-STOP sent: waiting for the server to confirm";
    el.style.background = "#e03131";
    el.style.display = "block";
    state.shown = performance.now();
    requestAnimationFrame(function () { state.painted = performance.now(); });
    if (poll !== null) clearInterval(poll);
    poll = setInterval(function () {
      var waited = performance.now() - state.pressed;
      if (latched()) {
        clearInterval(poll);
        poll = null;
        state.confirmed = performance.now();
        el.textContent = "E-STOP latched: confirmed by the server in " +
          Math.round(state.confirmed - state.pressed) + " ms";
        setTimeout(function () { if (state.confirmed !== null) el.style.display = "none"; },
                   4000);
      } else if (waited > __CONFIRM_WAIT_MS__) {
        el.style.background = "#862e9c";
        el.textContent = "E-STOP sent " + (waited / 1000).toFixed(1) +
          " s ago: no confirmation from the server yet (press again, or cut power)";
      }
    }, 25);
  };
  document.addEventListener("keydown", function (event) {
    if (event.key !== "Escape") return;
    show(event.timeStamp);
    var t = event.target;
    var tag = t && t.tagName ? t.tagName.toUpperCase() : "";
    var editing = tag === "INPUT" || tag === "TEXTAREA" || tag === "SELECT" ||
      (t && t.isContentEditable);
    if (!editing) return;  // elsewhere viser's Esc hotkey already fires
    var buttons = document.querySelectorAll("button");
    for (var i = 0; i < buttons.length; i++) {
      if (buttons[i].textContent.indexOf("E-STOP") >= 0) {
        state.clicking = true;
        try { buttons[i].click(); } finally { state.clicking = false; }
        break;
      }
    }
  }, true);
  document.addEventListener("click", function (event) {
    var b = event.target && event.target.closest ? event.target.closest("button") : null;
    if (b && b.textContent.indexOf("E-STOP") >= 0) show(event.timeStamp);
  }, true);
}
""".replace("__SERVER_BANNER__", SERVER_BANNER).replace(
    "__CONFIRM_WAIT_MS__", str(CONFIRM_WAIT_MS)
)
"""Sent to every browser once (see module doc); a second copy does nothing."""
