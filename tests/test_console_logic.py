"""Console logic without a browser: a real viser server on 127.0.0.1 (port 0) and headless
viewers speaking viser's websocket protocol. The loop is stepped by hand (no loop thread),
so every test sees exactly when a command is applied."""

from __future__ import annotations

import time

import numpy as np
import pytest

from app.console import commands as c
from app.console.probe import HeadlessViewer
from app.console.server import Console
from tacdexgrasp.control.params import GAMMA_UP_MAX
from tacdexgrasp.episode import EpisodeConfig


def wait_until(predicate, timeout: float = 5.0, what: str = "condition") -> None:
    end = time.perf_counter() + timeout
    while not predicate():
        if time.perf_counter() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.005)


def pump(console: Console, predicate, timeout: float = 5.0, what: str = "condition") -> None:
    """Step the loop (drain, tick, draw) until predicate() holds."""
    end = time.perf_counter() + timeout
    while not predicate():
        if time.perf_counter() > end:
            raise AssertionError(f"timed out stepping until {what}")
        console.loop.step_once()
        time.sleep(0.001)


def settle(console: Console) -> None:
    """Let the loop's jobs (planning, building an episode, preset files) finish, then draw."""
    assert console.loop.settle(30.0), "a console job did not finish"
    console.loop.render()


def fast_forward(console: Console, predicate, max_ticks: int = 400) -> None:
    """Tick without drawing until predicate() holds, then draw once."""
    loop = console.loop
    for _ in range(max_ticks):
        if predicate():
            break
        loop.drain()
        if loop.jobs.running:
            loop.settle(30.0)
        loop.tick()
    loop.render()
    assert predicate(), f"not reached in {max_ticks} ticks (stage {loop.episode.stage.value})"


def notified(viewer: HeadlessViewer, text: str) -> bool:
    return any(
        text in (n.get("title", "") + " " + n.get("body", "")) for n in viewer.notifications()
    )


@pytest.fixture
def console(tmp_path):
    con = Console(EpisodeConfig(), port=0, speed=0.0, verbose=False, presets=tmp_path / "presets")
    yield con
    con.stop()


@pytest.fixture
def viewers(console):
    """Two headless browsers: the first connects first and so holds control."""
    a = HeadlessViewer(console.port)
    wait_until(lambda: len(console.sessions()) == 1, what="viewer A")
    b = HeadlessViewer(console.port)
    wait_until(lambda: len(console.sessions()) == 2, what="viewer B")
    ids = sorted(console.sessions())
    yield (a, ids[0]), (b, ids[1])
    a.close()
    b.close()


def test_handles_exist_and_update(console, viewers):
    (a, ida), _ = viewers
    scene, loop = console.scene, console.loop
    assert scene.object is not None and scene.urdf is not None
    assert len(scene.cones) == 4
    assert scene.taxels.points.shape == (4 * 10 * 10, 2, 3)
    assert console.server.initial_camera.look_at is not None
    frames = loop.frames
    loop.step_once()
    assert loop.frames == frames + 1
    record = loop.last_frame.record
    np.testing.assert_allclose(scene.hand_frame.position, record.wrist_position, atol=1e-6)
    # grasp: contacts appear, the overlays follow
    loop.submit(c.Predict(), ida)
    loop.submit(c.Grasp(), ida)
    fast_forward(console, lambda: loop.episode.stage.value in ("grasped", "failed"))
    assert loop.episode.stage.value == "grasped"
    for _ in range(3):  # the method's first holding ticks set the force targets
        loop.step_once()
    r = loop.last_frame.record
    assert r.in_contact.sum() >= 2
    shown = [k for k in range(4) if scene.cones[k].visible]
    assert shown == [k for k in range(4) if r.in_contact[k]]
    assert scene.targets.visible and scene.measured.visible
    assert scene.targets.points.shape[0] == int((r.has_target & r.in_contact).sum())
    lengths = np.linalg.norm(np.diff(scene.taxels.points, axis=1)[:, 0], axis=1)
    loaded = lengths > 1.01 * lengths.min()  # loaded taxels are longer than the grey stubs
    assert 0 < loaded.sum() < len(lengths)
    assert np.all(scene.taxels.colors[loaded] != scene.taxels.colors[~loaded][0])
    # an overlay toggle hides its node at the next frame
    loop.submit(c.SetOverlay("taxels", False), ida)
    loop.step_once()
    assert not scene.taxels.visible
    # the monitor shows the stage and plots the history
    assert "grasped" in console.monitor.banner.content
    assert len(console.monitor.history) > 10


def test_commands_queue_and_apply_at_the_next_tick(console, viewers):
    (a, ida), _ = viewers
    loop = console.loop
    ep = loop.episode
    tick = ep.tick_count
    item = console.submit(ida, c.SetParams.of(beta1=0.3, mass_init=0.05))
    assert item is not None
    assert ep.method.params.get("beta1") != 0.3  # only queued: GUI threads never touch the episode
    assert loop.applied_seq < item.seq
    record = loop.step_once().record
    assert loop.applied_seq >= item.seq
    assert ep.method.params.get("beta1") == 0.3 and ep.method.params.get("mass_init") == 0.05
    assert ep.config.params.get("beta1") == 0.3
    assert record.tick == tick + 1  # applied before the tick that followed
    assert loop.last_frame.status.params.get("beta1") == 0.3
    latency = loop.latencies[-1]
    assert latency.command == "SetParams" and 0 <= latency.applied <= latency.shown


def test_gui_input_reaches_the_loop_and_other_viewers(console, viewers):
    (a, ida), (b, idb) = viewers
    loop = console.loop
    mine, theirs = console.sessions()[ida].controls, console.sessions()[idb].controls
    a.set_value(mine.sliders["beta1"], 0.25)
    pump(console, lambda: loop.session.params.get("beta1") == 0.25, what="beta1 from the slider")
    loop.step_once()
    assert theirs.sliders["beta1"].value == pytest.approx(0.25)  # the watcher sees it
    a.set_value(mine.sliders["mass_init"], 40.0)  # grams in the GUI, kg in the controller
    session = loop.session
    pump(console, lambda: session.params.get("mass_init") == pytest.approx(0.040), what="mass_init")
    # the sliders' spans are the parameters' own (control.param_fields), within their range
    assert mine.sliders["gamma_up"].max == GAMMA_UP_MAX and mine.sliders["mass_init"].max == 300.0


def test_illegal_stage_action_is_refused_visibly(console, viewers):
    (a, ida), _ = viewers
    loop = console.loop
    controls = console.sessions()[ida].controls
    loop.step_once()
    assert controls.stage_buttons["grasp"].disabled  # not legal in idle
    assert not controls.stage_buttons["predict"].disabled
    console.submit(ida, c.Grasp())  # e.g. a click that raced a stage change
    loop.step_once()
    assert loop.episode.stage.value == "idle"
    assert "Grasp refused" in loop.board.text and loop.board.is_error
    assert "refused" in console.monitor.message.content
    wait_until(lambda: notified(a, "Grasp refused"), what="the refusal notification")


def test_estop_latches_until_rearm(console, viewers):
    (a, ida), (b, idb) = viewers
    loop = console.loop
    loop.submit(c.Predict(), ida)
    loop.drain()
    settle(console)
    assert loop.episode.stage.value == "predicted"
    # any viewer may stop; this one through the hotkey command (Esc)
    assert console.estop_command.hotkey == "escape"
    b.trigger(console.estop_command)
    pump(console, lambda: loop.episode.estopped, what="the E-stop")
    assert loop.episode.stage.value == "estop"
    wait_until(lambda: notified(a, "E-STOP") and notified(b, "E-STOP"), what="E-stop notices")
    for command in (c.Predict(), c.Grasp(), c.Reset(), c.Shake()):
        console.submit(ida, command)
        loop.step_once()
        assert loop.episode.estopped, type(command).__name__
        assert "refused" in loop.board.text
    for _ in range(10):
        loop.step_once()
    assert loop.episode.stage.value == "estop"
    controls = console.sessions()[ida].controls
    assert not controls.rearm.disabled and controls.stage_buttons["predict"].disabled
    assert console.submit(idb, c.Rearm()) is None  # re-arming needs control
    console.submit(ida, c.Rearm())
    loop.step_once()
    assert not loop.episode.estopped and loop.episode.stage.value == "idle"
    console.submit(ida, c.Predict())
    loop.drain()
    settle(console)
    assert loop.episode.stage.value == "predicted"


def test_control_lock_two_clients(console, viewers):
    (a, ida), (b, idb) = viewers
    loop = console.loop
    assert console.lock.holder == ida
    loop.step_once()
    sa, sb = console.sessions()[ida].controls, console.sessions()[idb].controls
    assert not sa.sliders["beta1"].disabled and sb.sliders["beta1"].disabled
    assert not sa.stage_buttons["predict"].disabled and sb.stage_buttons["predict"].disabled
    assert not sb.estop.disabled  # the E-stop stays open to watchers
    assert not sb.take.disabled and sa.take.disabled
    # a watcher's command (e.g. sent despite the disabled widget) is refused and explained
    b.click(sb.stage_buttons["predict"])
    wait_until(lambda: notified(b, "View only"), what="the view-only notice")
    loop.step_once()
    assert loop.episode.stage.value == "idle"
    # take-over: B holds control, A is told
    b.click(sb.take)
    wait_until(lambda: console.lock.holder == idb, what="the take-over")
    wait_until(lambda: notified(a, "Control taken over"), what="the holder's notice")
    loop.step_once()
    assert sa.sliders["beta1"].disabled and not sb.sliders["beta1"].disabled
    # A's own panel says who took control (a red box), not only a notification
    assert f"Viewer #{idb} took control" in sa.lock_text.content, sa.lock_text.content
    assert "view-only" in sa.lock_text.content and "You hold control" in sb.lock_text.content
    b.click(sb.stage_buttons["predict"])
    pump(console, lambda: loop.episode.stage.value == "predicted", what="B's predict")
    assert console.submit(ida, c.Grasp()) is None


def test_control_goes_to_the_remaining_page_when_the_holder_leaves(console, viewers):
    (a, ida), (b, idb) = viewers
    assert console.lock.holder == ida
    a.close()
    wait_until(lambda: console.lock.holder == idb, what="the hand-off to B")
    wait_until(lambda: notified(b, "held control, left"), what="B's notice")
    console.loop.step_once()
    assert "You hold control" in console.sessions()[idb].controls.lock_text.content
    # with several pages left nobody is picked: each is told control is free
    c2 = HeadlessViewer(console.port)
    wait_until(lambda: len(console.sessions()) == 2, what="viewer C")
    idc = max(console.sessions())
    d = HeadlessViewer(console.port)
    wait_until(lambda: len(console.sessions()) == 3, what="viewer D")
    try:
        b.close()
        wait_until(lambda: notified(c2, "Control is free"), what="C's notice")
        assert console.lock.holder is None and idc in console.sessions()
    finally:
        c2.close()
        d.close()


def test_callback_errors_are_shown(console, viewers):
    (a, ida), _ = viewers
    loop = console.loop
    controls = console.sessions()[ida].controls
    # an exception inside a callback (no file for a custom object)
    a.set_value(controls.object, "custom file...")
    wait_until(lambda: controls.object.value == "custom file...", what="the dropdown")
    a.click(controls.rebuild)
    wait_until(lambda: notified(a, "choose an object file"), what="the callback error")
    # an exception while applying a command (a path where a preset name belongs)
    console.submit(ida, c.LoadPreset("/nonexistent/preset.json"))
    loop.step_once()
    assert "LoadPreset refused" in loop.board.text and "preset name" in loop.board.text
    wait_until(lambda: notified(a, "LoadPreset refused"), what="the apply error")
    # an exception in a job (no such preset in the folder)
    console.submit(ida, c.LoadPreset("missing"))
    loop.drain()
    settle(console)
    assert "load preset refused" in loop.board.text and "no preset 'missing'" in loop.board.text
    wait_until(lambda: notified(a, "load preset refused"), what="the job error")


def test_a_slow_preset_listing_does_not_hide_a_newer_one(console):
    """A listing started before a save but answered after it keeps the saved preset shown."""
    session = console.loop.session
    older, newer = session.listing_presets(), session.listing_presets()
    newer(["p.json"])
    older([])
    assert session.preset_names == ["p.json"]


def test_presets_and_rebuild(console, viewers, tmp_path):
    (a, ida), _ = viewers
    loop = console.loop
    console.submit(ida, c.SetParams.of(beta2=0.04))
    console.submit(ida, c.SavePreset("p"))
    loop.drain()
    settle(console)
    assert (tmp_path / "presets" / "p.json").exists()
    assert loop.last_frame.status.presets == ("p.json",)
    console.submit(ida, c.SetParams.of(beta2=0.01))
    console.submit(ida, c.LoadPreset("p"))
    loop.drain()
    settle(console)
    loop.step_once()
    assert loop.session.params.get("beta2") == 0.04
    assert console.sessions()[ida].controls.sliders["beta2"].value == pytest.approx(0.04)
    assert "p.json" in console.sessions()[ida].controls.preset_list.content
    old = loop.episode
    console.submit(ida, c.Rebuild("bottle", "cop", "lift_hold", 0))
    loop.drain()
    settle(console)
    assert loop.episode is not old
    assert loop.episode.config.method == "cop" and loop.episode.object_spec.name == "bottle"
    assert loop.episode.config.params.get("beta2") == 0.04  # tuning survives a rebuild
    console.submit(ida, c.Rebuild("no_such_object", "cop", "lift_hold", 0))
    loop.drain()
    settle(console)
    assert "valid names" in loop.board.text and loop.episode.object_spec.name == "bottle"


def test_time_controls_and_disturbances(console, viewers):
    (a, ida), _ = viewers
    loop = console.loop
    console.submit(ida, c.SetPaused(True))
    loop.drain()
    assert loop.pace.paused
    console.submit(ida, c.Step(3))
    loop.drain()
    assert loop.pace.pending_steps == 3
    console.submit(ida, c.SetSpeed(2.0))
    loop.drain()
    assert loop.pace.speed == 2.0
    mass = loop.episode.rig.object_mass()
    console.submit(ida, c.AddMass(0.02))
    console.submit(ida, c.Push((0.0, 0.2, 0.0), 0.1))
    loop.step_once()
    assert loop.episode.rig.object_mass() == pytest.approx(mass + 0.02)
    wrist = loop.episode.rig.wrist
    console.submit(ida, c.Shake(0.01, 2.0, 1.0))
    loop.step_once()
    assert wrist.busy
    console.submit(ida, c.TraceLetters("A", 0.05))
    loop.step_once()
    assert wrist.busy


def test_teleop_gizmo_moves_the_wrist(console, viewers):
    (a, ida), _ = viewers
    loop = console.loop
    loop.step_once()
    gizmo = console.sessions()[ida].gizmo
    assert gizmo.handle.visible
    start = loop.episode.rig.wrist.commanded_pose().position.copy()
    goal = start + np.array([0.03, 0.0, -0.02])
    owner = str(ida)
    a.drag("/teleop", goal, (1.0, 0.0, 0.0, 0.0), owner, phase="start")
    a.drag("/teleop", goal, (1.0, 0.0, 0.0, 0.0), owner)
    a.drag("/teleop", goal, (1.0, 0.0, 0.0, 0.0), owner, phase="end")
    pump(console, lambda: loop.session.teleop_goal is not None, what="the teleop command")
    for _ in range(20):
        loop.step_once()
    reached = loop.episode.rig.wrist.commanded_pose().position
    np.testing.assert_allclose(reached, goal, atol=1e-3)
    np.testing.assert_allclose(gizmo.handle.position, goal, atol=1e-3)


def test_replay_shares_the_views(tmp_path):
    import viser

    from app.console.replay import Replay, replay_geometry
    from tacdexgrasp.episode import Episode

    ep = Episode(EpisodeConfig())
    records = [ep.tick() for _ in range(5)]
    ep.predict()
    ep.grasp()
    records += [ep.tick() for _ in range(25)]
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        replay = Replay(server, records, {"object": "white_box"}, {}, replay_geometry("white_box"))
        replay.draw()
        assert replay.scene.object is not None
        replay.seek(20)
        replay.draw()
        np.testing.assert_allclose(
            replay.scene.hand_frame.position, records[20].wrist_position, atol=1e-6
        )
        assert len(replay.monitor.history) == 21 and "REPLAY" in replay.monitor.banner.content
        replay.step(-1)
        replay.draw()
        # the slider and the text name the same tick: the recording's own number
        assert replay.timeline.value == records[19].tick
        assert f"replay: tick {records[19].tick} of " in replay.monitor.message.content
        replay.seek_tick(records[7].tick)
        replay.draw()
        assert replay.index == 7 and replay.timeline.value == records[7].tick
    finally:
        server.stop()


# -- issue 13: recording, readability, state that stays true ------------------------------------
def test_recording_from_the_console_and_the_replay_shows_the_deformed_shape(tmp_path):
    from app.console.recording import ConsoleRecorder
    from app.console.replay import open_replay

    recorder = ConsoleRecorder(tmp_path / "rec")
    config = EpisodeConfig(object="soft_toy")
    con = Console(config, port=0, speed=0.0, verbose=False, recorder=recorder, record=True)
    try:
        viewer = HeadlessViewer(con.port)
        wait_until(lambda: len(con.sessions()) == 1, what="the viewer")
        me = con.lock.holder
        loop = con.loop
        controls = con.sessions()[me].controls
        loop.step_once()
        assert controls.record.disabled and not controls.stop_record.disabled
        con.submit(me, c.Predict())
        con.submit(me, c.Grasp())
        fast_forward(con, lambda: loop.episode.stage.value in ("grasped", "failed"))
        for _ in range(10):
            loop.step_once()
        assert recorder.wait_idle(20.0)
        loop.step_once()
        line = con.monitor.recording.content
        assert "REC" in line and recorder.name in line and " MB" in line
        con.submit(me, c.SetRecording(False))
        loop.step_once()
        assert recorder.wait_idle(20.0)
        assert not controls.record.disabled and "not recording" in con.monitor.recording.content
        viewer.close()
    finally:
        con.stop()
    path = recorder.files[0]
    server, replay = open_replay(path, port=0, verbose=False)
    try:
        ticks, vertices, _ = replay.surfaces
        assert replay.geometry.deformable
        replay.seek(len(replay.records) - 1)
        replay.draw()
        shown = replay.scene.object.vertices
        np.testing.assert_allclose(shown, vertices[-1], atol=1e-6)
        squeezed = np.max(np.linalg.norm(vertices[-1] - vertices[0], axis=1))
        assert squeezed > 1e-3  # the fingers dent it: the real shape, not the rest shape
    finally:
        server.stop()


def test_the_simulation_waits_for_the_first_viewer():
    con = Console(EpisodeConfig(), port=0, speed=4.0, verbose=False).start()
    try:
        t0 = con.loop.episode.time
        time.sleep(0.5)
        assert con.loop.episode.time == t0 and con.loop.pace.held_for_viewer
        assert "waiting for a viewer" in con.loop.status().message
        viewer = HeadlessViewer(con.port)
        wait_until(lambda: con.loop.episode.time > t0 + 0.1, 10.0, "the simulation to start")
        assert con.loop.episode.time < t0 + 5.0  # it started now, not at t = 97 s
        viewer.close()
    finally:
        con.stop()


def test_messages_do_not_outlive_their_stage(console, viewers):
    (a, ida), _ = viewers
    loop = console.loop
    console.submit(ida, c.Predict())
    loop.drain()
    settle(console)
    assert "grasp predicted" in loop.status().message
    assert "ghost" in loop.status().stage_text
    console.submit(ida, c.Grasp())
    loop.step_once()
    assert loop.status().stage_text == "approaching the pregrasp"
    assert "predicted" not in loop.status().message  # the stage moved on: no stale line
    fast_forward(console, lambda: loop.episode.stage.value == "grasped")
    st = loop.status()
    assert "approach" not in st.message + st.stage_text and "Transport" in st.stage_text
    console.submit(ida, c.SetParams.of(beta1=0.06))
    loop.step_once()
    assert "beta1" in loop.status().message  # a fresh message shows in its stage


def test_ghost_hand_after_predict(console, viewers):
    (a, ida), _ = viewers
    loop, scene = console.loop, console.scene
    loop.step_once()
    assert not any(f.visible for f, _ in scene.ghosts.values())
    console.submit(ida, c.Predict())
    loop.drain()
    settle(console)
    plan = loop.episode.plan
    frame, _ = scene.ghosts["grasp"]
    assert frame.visible and scene.ghosts["pregrasp"][0].visible
    np.testing.assert_allclose(frame.position, plan.wrist.position, atol=1e-6)
    console.submit(ida, c.SetOverlay("ghost", False))
    loop.step_once()
    assert not frame.visible


def test_legends_and_plot_ranges(console, viewers):
    from app.console import panels

    loop, mon = console.loop, console.monitor
    loop.step_once()
    assert "SOCP target f~" in mon.legend.content and "measured f" in mon.legend.content
    assert "linear-gradient" in mon.legend.content  # the cone colour scale
    for plot in (mon.plot_forces, mon.plot_weight, mon.plot_mu, mon.plot_solve):
        assert plot.legend == {"live": False}  # no "--" values
        assert plot.padding[0] > 0  # room for the top label
    assert mon.plot_forces.scales["y"]["range"] == [0.0, 3.0]  # not 0-100 N when empty
    # a short history gets a 2 s x range (no repeated labels), a longer one its own
    assert panels.x_range(np.array([0.334, 0.335])) == (0.334, 0.334 + panels.MIN_SPAN)
    # a longer one reaches PAGE_AHEAD past its newest sample, and keeps that range while the
    # data stays inside it; a jump back (a reset, a seek) gets a new one at once
    shown = panels.x_range(np.linspace(0.0, 5.0, 10))
    assert shown == (0.0, 5.0 + panels.PAGE_AHEAD)
    assert panels.x_range(np.linspace(0.5, 5.5, 10), shown) == shown
    assert panels.x_range(np.linspace(0.5, 6.5, 10), shown) == (0.5, 6.5 + panels.PAGE_AHEAD)
    later = panels.x_range(np.linspace(3.0, 8.0, 10), shown)
    assert later == (3.0, 8.0 + panels.PAGE_AHEAD)
    assert panels.x_range(np.array([0.01, 0.02]), later) == (0.01, 0.01 + panels.MIN_SPAN)
    assert panels.y_top("forces", (np.zeros(3), np.array([0.0, 3.4]))) == 4.0
    # the plots below the forces: one by default (so the panel fits 1400 x 900), or a choice
    assert mon.plot_weight.visible and not mon.plot_mu.visible and not mon.plot_solve.visible
    mon.show_plots("all three")
    assert mon.plot_mu.visible and mon.plot_solve.visible


def test_a_busy_port_is_an_error_and_port_zero_picks_a_free_one():
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        busy = s.getsockname()[1]
        with pytest.raises(ValueError, match=f"--port {busy}: cannot serve on 127.0.0.1:{busy}"):
            Console(EpisodeConfig(), port=busy, verbose=False)
    con = Console(EpisodeConfig(), port=0, verbose=False)
    try:
        assert 0 < con.port <= 65535
    finally:
        con.stop()


def test_options_are_checked_before_anything_starts(capsys, monkeypatch):
    import viser

    from app.cli import build_parser, main

    def no_server(*args, **kwargs):
        raise AssertionError("a server started before the options were checked")

    monkeypatch.setattr(viser, "ViserServer", no_server)
    assert main(["console", "--object", "botle", "--rig", "ideal"]) == 2
    out = capsys.readouterr()
    assert out.out == "" and "botle" in out.err and "white_box" in out.err
    replay = build_parser()._subparsers._group_actions[0].choices["replay"]
    helps = {a.dest: a.help for a in replay._actions}
    assert helps["host"] and helps["port"]


def test_esc_works_whatever_has_the_focus(console, viewers):
    """Each browser gets a script that turns Esc in a text or number box (where viser's
    hotkeys do not fire) into a click on the E-STOP button; the E-stop skips the queue."""
    (a, ida), (b, idb) = viewers
    scripts = [m for m in a.messages("RunJavascriptMessage") if "Escape" in str(m.fields)]
    assert scripts and "E-STOP" in str(scripts[0].fields) and "INPUT" in str(scripts[0].fields)
    loop = console.loop
    for _ in range(20):
        console.submit(ida, c.SetParams.of(beta1=0.06))
    assert console.submit(idb, c.EStop()) is None  # a viewer without control may stop
    loop.check_estop()
    assert loop.episode.estopped and loop.estop_latency[-1] < 0.05
