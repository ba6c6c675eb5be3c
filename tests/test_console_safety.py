"""The console's E-stop is out of band, its file I/O is off the loop thread and bounded, and it
writes presets and recordings only inside their folders (no browser; the loop runs on its
own thread where timing matters, and is stepped by hand elsewhere)."""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from app.console import commands as c
from app.console.loop import ConsoleLoop
from app.console.presets import MAX_PRESET_BYTES, PresetError, PresetStore
from app.console.session import ConsoleSession
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.episode import Episode, EpisodeConfig

SLOW = 5.0
"""[s] how long the slow commands of these tests take."""

LATCH = 0.05
"""[s] the longest an E-stop may take to latch."""


def wait_until(predicate, timeout: float, what: str) -> float:
    """Poll until predicate() holds; returns the seconds it took."""
    t0 = time.perf_counter()
    while not predicate():
        if time.perf_counter() - t0 > timeout:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.0005)
    return time.perf_counter() - t0


@pytest.fixture
def running(tmp_path):
    """A loop running on its own thread in real time (speed 1), as in the console."""
    loop = ConsoleLoop(EpisodeConfig(), speed=1.0, presets=tmp_path / "presets")
    loop.start()
    yield loop
    loop.stop()


def test_estop_during_a_5s_preset_read_latches_within_50ms(running, monkeypatch):
    loop = running
    store = loop.session.presets
    store.save("slow", ControllerParams())
    gate = threading.Event()
    real = PresetStore.read_bytes

    def slow_read(self, name):  # a stalled disk (or a FIFO nobody writes)
        gate.set()
        time.sleep(SLOW)
        return real(self, name)

    monkeypatch.setattr(PresetStore, "read_bytes", slow_read)
    loop.submit(c.LoadPreset("slow"))
    assert gate.wait(2.0), "the preset read did not start"
    ticks = loop.episode.tick_count
    time.sleep(0.3)
    assert loop.episode.tick_count > ticks + 3, "the loop stopped ticking during the read"
    t0 = time.perf_counter()
    loop.request_estop()
    took = wait_until(lambda: loop.episode.estopped, 1.0, "the E-stop")
    assert took < LATCH, f"the E-stop latched after {took * 1e3:.1f} ms"
    assert loop.estop_latency[-1] < LATCH
    assert loop.episode.stage.value == "estop"
    assert time.perf_counter() - t0 < 1.0 and loop.jobs.running  # the read still runs


def test_estop_during_5s_planning_latches_within_50ms(running, monkeypatch):
    """Grasp planning holds the episode (the loop does not tick meanwhile): the E-stop
    latches at once and the hand is stopped the moment planning returns; the message then
    says how the planning ended."""
    loop = running
    started = threading.Event()
    real = Episode.predict

    def slow_predict(self):
        started.set()
        time.sleep(SLOW)
        return real(self)

    monkeypatch.setattr(Episode, "predict", slow_predict)
    loop.submit(c.Predict())
    assert started.wait(2.0)
    time.sleep(0.2)
    assert "predict..." in loop.status().message  # the operator sees it plan
    loop.request_estop()
    took = wait_until(lambda: loop.estop_latched, 1.0, "the E-stop")
    assert took < LATCH, f"the E-stop latched after {took * 1e3:.1f} ms"
    assert loop.status().estopped and not any(
        v for k, v in loop.status().legal.items() if k != "rearm"
    )
    assert "E-STOP latched during predict" in loop.board.text
    wait_until(lambda: loop.episode.estopped, SLOW + 10.0, "the episode's E-stop")
    assert loop.episode.stage.value == "estop" and not loop.jobs.running
    # the operator is told whether the Predict ran: the stop's message names its outcome
    wait_until(lambda: "ended first" in loop.board.text, 2.0, "the stop's message")
    assert "The predict that was running ended first (" in loop.board.text, loop.board.text
    assert "grasp predicted" in loop.board.text or "prediction failed" in loop.board.text


def test_estop_skips_queued_commands():
    loop = ConsoleLoop(EpisodeConfig(), speed=0.0)
    for _ in range(50):
        loop.submit(c.SetParams.of(beta1=0.07))
    loop.submit(c.EStop())  # submitted last, latched first
    loop.check_estop()
    assert loop.episode.estopped
    loop.submit(c.Predict())
    loop.step_once()
    assert loop.episode.stage.value == "estop" and "refused" in loop.board.text


def test_a_rebuild_that_finishes_after_the_estop_is_discarded(monkeypatch):
    loop = ConsoleLoop(EpisodeConfig(), speed=0.0)
    old = loop.episode
    release = threading.Event()
    real = ConsoleSession.build_episode

    def slow_build(config):
        release.wait(5.0)
        return real(config)

    monkeypatch.setattr(ConsoleSession, "build_episode", staticmethod(slow_build))
    loop.submit(c.Reset())
    loop.drain()
    loop.request_estop()
    loop.step_once()
    assert loop.episode is old and old.estopped
    release.set()
    assert loop.settle(10.0)
    assert loop.episode is old and "discarded" in loop.board.text


# -- presets ----------------------------------------------------------------------------------
def test_presets_are_names_in_one_folder(tmp_path):
    store = PresetStore(tmp_path / "presets")
    path = store.save("soft_grip", ControllerParams().with_changes(beta1=0.2))
    assert path == tmp_path / "presets" / "soft_grip.json"
    assert store.load("soft_grip").params.get("beta1") == 0.2
    assert store.load("soft_grip.json").params.get("beta1") == 0.2
    assert store.names() == ["soft_grip.json"]
    for bad in ("../evil", "/tmp/evil.json", "a/b", "..", ".hidden", "", "x" * 65, "a.b"):
        with pytest.raises(PresetError, match="preset name"):
            store.save(bad, ControllerParams())
        with pytest.raises(PresetError, match="preset name"):
            store.load(bad)
    assert sorted(os.listdir(tmp_path)) == ["presets"]
    assert os.listdir(tmp_path / "presets") == ["soft_grip.json"]  # no temporary files left


def test_fifos_devices_symlinks_and_huge_files_are_refused_at_once(tmp_path):
    folder = tmp_path / "presets"
    folder.mkdir()
    os.mkfifo(folder / "fifo.json")
    (folder / "zero.json").symlink_to("/dev/zero")
    outside = tmp_path / "outside.json"
    ControllerParams().save(outside)
    (folder / "link.json").symlink_to(outside)
    (folder / "huge.json").write_text(" " * (MAX_PRESET_BYTES + 1))
    store = PresetStore(folder)
    refusals = [
        ("fifo", "not a regular file"),
        ("zero", "symbolic link"),
        ("link", "symbolic link"),
        ("huge", "more than"),
    ]
    for name, why in refusals:
        t0 = time.perf_counter()
        with pytest.raises(PresetError, match=why):
            store.load(name)
        assert time.perf_counter() - t0 < 0.5, name  # never waits for a writer
    assert store.names() == ["huge.json"]  # only regular files are listed
    (folder / "out.json").symlink_to(outside)
    with pytest.raises(PresetError, match="not a regular file"):
        store.save("out", ControllerParams())  # a symlink is never written through


def test_an_old_flat_preset_loads_with_notes_shown(tmp_path):
    loop = ConsoleLoop(EpisodeConfig(), speed=0.0, presets=tmp_path)
    (tmp_path / "old.json").write_text('{"beta1": 0.08, "allocator": "pyramid"}')
    notices = []
    loop.on_notice = notices.append
    loop.submit(c.LoadPreset("old"))
    loop.drain()
    assert loop.settle(10.0)
    params = loop.session.params
    assert params.get("beta1") == 0.08 and params.get("solver") == "pyramid"
    text = notices[-1].text
    assert not notices[-1].is_error and "loaded preset old" in text
    assert "flat layout" in text and "'allocator' is now allocator.solver" in text


def test_the_presets_folder_is_a_startup_option():
    from app.cli import build_parser

    args = build_parser().parse_args(["console", "--presets", "my_presets"])
    assert args.presets == "my_presets"
    from tacdexgrasp.control.registry import DEFAULT_METHOD

    assert build_parser().parse_args(["console"]).method == DEFAULT_METHOD


# -- recordings and the live viewer -----------------------------------------------------------
def test_recording_names_stay_in_the_recordings_folder(tmp_path):
    from tacdexgrasp.recording.naming import _reserve, recording_name

    name = recording_name("../../etc/x", "../m")
    assert "/" not in name
    path = _reserve(tmp_path / "rec", name)
    assert path.parent == tmp_path / "rec"
    assert sorted(os.listdir(tmp_path)) == ["rec"]


def _listening(port: int) -> set[str]:
    """Local addresses listening on TCP `port` (from /proc/net/tcp and tcp6)."""
    found = set()
    for table, width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
        try:
            lines = open(table).read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            address, hexport = local.split(":")
            if state == "0A" and int(hexport, 16) == port and len(address) == width:
                found.add(address)
    return found


LOCALHOST = {"0100007F", "00000000000000000000000001000000"}
"""127.0.0.1 and ::1 as /proc/net/tcp writes them."""


def test_live_web_viewers_bind_localhost(tmp_path, monkeypatch):
    from tacdexgrasp.recording import recorder as rec_module
    from tacdexgrasp.recording.recorder import Recorder

    # the rerun CLI: both its ports on 127.0.0.1
    recorder = Recorder(tmp_path / "a.rrd", live="web", web_port=0, grpc_port=0)
    try:
        url = recorder.viewer_url
        assert url.startswith("http://127.0.0.1:")
        web_port = int(url.split(":")[2].split("/")[0])
        grpc_port = int(url.split("%3A")[2].split("%2F")[0])
        for port in (web_port, grpc_port):
            addresses = _listening(port)
            assert addresses and addresses <= LOCALHOST, (port, addresses)
    finally:
        recorder.close()
        recorder.stop_viewer()
    # the fallback without the CLI: a gRPC server on 127.0.0.1 only, no web server at all
    monkeypatch.setattr(rec_module, "_rerun_binary", lambda: None)
    served = []
    monkeypatch.setattr("rerun.serve_web_viewer", lambda **kw: served.append(kw))
    recorder = Recorder(tmp_path / "b.rrd", live="web", web_port=0, grpc_port=0)
    try:
        assert not served
        assert recorder.viewer_url.startswith("rerun+http://127.0.0.1:")
        port = int(recorder.viewer_url.split(":")[2].split("/")[0])
        assert _listening(port) <= LOCALHOST and _listening(port)
    finally:
        recorder.close()


def test_console_recording_streams_off_the_loop_and_restarts_per_episode(tmp_path):
    from app.console.recording import ConsoleRecorder
    from tacdexgrasp.recording import read_recording

    recorder = ConsoleRecorder(tmp_path / "rec")
    loop = ConsoleLoop(EpisodeConfig(object="soft_toy"), speed=0.0, recorder=recorder)
    assert not loop.status().recording.active
    loop.submit(c.SetRecording(True))
    loop.drain()
    for _ in range(5):
        loop.tick()
    loop.submit(c.SetParams.of(beta1=0.06))
    loop.submit(c.AddMass(0.01))
    for _ in range(5):
        loop.step_once()
    assert recorder.wait_idle(20.0)
    status = loop.status().recording
    assert status.active and status.name.endswith("_soft_toy_tacdexgrasp.rrd"), status
    loop.submit(c.Reset())  # a new episode: a new file
    loop.drain()
    assert loop.settle(20.0)
    for _ in range(3):
        loop.tick()
    loop.submit(c.SetRecording(False))
    loop.drain()
    assert recorder.wait_idle(20.0)
    assert len(recorder.files) == 2 and not loop.status().recording.active
    assert recorder.size_bytes > 0
    first = read_recording(recorder.files[0])
    assert first.complete and first.outcome["status"] == "finished"
    events = " | ".join(t for _, _, t, _ in first.texts())
    for text in ("operator: record", "operator: params beta1=0.06", "added 10 g"):
        assert text in events, (text, events)
    surfaces = first.surfaces()
    assert surfaces is not None
    ticks, vertices, faces = surfaces
    assert len(ticks) == len(first) and vertices.shape[1:] == (27, 3) and len(faces) == 48
    second = read_recording(recorder.files[1])
    assert second.complete and len(second) == 4  # the new episode's first tick and 3 more
    loop.stop()
    assert np.all(np.isfinite(vertices))


def test_an_object_file_that_is_no_regular_file_is_refused(tmp_path):
    loop = ConsoleLoop(EpisodeConfig(), speed=0.0)
    os.mkfifo(tmp_path / "fifo.toml")
    for path in (tmp_path / "fifo.toml", "/dev/zero"):
        t0 = time.perf_counter()
        loop.submit(c.Rebuild(str(path), "tacdexgrasp", "transport", 0))
        loop.drain()
        assert loop.settle(5.0)
        assert time.perf_counter() - t0 < 2.0
        assert "not a regular file" in loop.board.text and loop.board.is_error


# -- bounds on the console's wire messages and the wrist ----------------------------------------
@pytest.fixture
def served(tmp_path):
    """A console on 127.0.0.1 (port 0), stepped by hand, and one headless browser in control."""
    from app.console.probe import HeadlessViewer
    from app.console.server import Console

    console = Console(EpisodeConfig(), port=0, speed=0.0, verbose=False,
                      presets=tmp_path / "presets")
    viewer = HeadlessViewer(console.port)
    wait_until(lambda: len(console.sessions()) == 1, 5.0, "the viewer")
    yield console, viewer, next(iter(console.sessions()))
    viewer.close()
    console.stop()


@pytest.mark.parametrize(
    "name, value, why",
    [
        ("kp", 1000.0, "kp must be in [0, 1]"),
        ("gamma_up", 1e6, "gamma_up must be in [0.05, 3.5]"),
        ("mu_window", 1e9, "mu_window must be in [1, 3000]"),
        ("weight_window", -5, "weight_window must be in [1, 300]"),
    ],
)
def test_out_of_range_values_over_the_websocket_are_refused(served, name, value, why):
    """What a modified browser can send: the slider's bounds are the browser's only; the
    console refuses the value, names the field and its range, and keeps the parameters."""
    console, viewer, client = served
    loop = console.loop
    before = loop.session.params
    slider = console.sessions()[client].controls.sliders[name]
    viewer.set_value(slider, value)

    def refused() -> bool:
        loop.step_once()  # the loop runs by hand here: drain, tick, draw
        return "SetParams refused" in loop.board.text

    wait_until(refused, 5.0, "the refusal")
    assert why in loop.board.text and loop.board.is_error, loop.board.text
    assert loop.session.params == before and loop.episode.config.params == before


def test_teleop_keeps_the_wrist_in_the_workspace(tmp_path):
    """A teleop target 30 cm below the table is clipped to the workspace box; the operator is
    told once (not at every drag event along the edge)."""
    from tacdexgrasp.hand.workspace import WORKSPACE_MAX, WORKSPACE_MIN

    loop = ConsoleLoop(EpisodeConfig(), speed=0.0)
    notices = []
    loop.on_notice = notices.append
    start = loop.episode.commanded_wrist_pose().position.copy()
    loop.submit(c.TeleopPose((start[0], start[1], -0.30)))
    loop.step_once()
    assert loop.session.teleop_goal[0][2] == WORKSPACE_MIN[2]
    assert "workspace's edge" in notices[-1].text and "z in [0.05, 0.6] m" in notices[-1].text
    loop.submit(c.TeleopPose((start[0] + 0.01, start[1], -0.40)))  # dragging along the edge
    loop.step_once()
    assert len([n for n in notices if "workspace" in n.text]) == 1
    loop.submit(c.TeleopPose((9.0, 0.0, 9.0)))
    loop.step_once()
    assert loop.session.teleop_goal[0].tolist() == [WORKSPACE_MAX[0], 0.0, WORKSPACE_MAX[2]]
    loop.submit(c.TeleopPose((start[0], start[1], -0.30)))
    for _ in range(200):  # long enough for the mount to get there at its speed limit
        loop.step_once()
    assert loop.episode.commanded_wrist_pose().position[2] >= WORKSPACE_MIN[2] - 1e-9
    assert loop.episode.commanded_wrist_pose().position[2] < start[2] - 0.1  # it did move
    loop.submit(c.TeleopPose((0.0, float("nan"), 0.2)))
    loop.step_once()
    assert "TeleopPose refused" in loop.board.text and "finite" in loop.board.text


# -- only the console's own pages may drive it (Host and Origin checked) -------------------------
def _status(port: int, headers: dict) -> int:
    import http.client

    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    try:
        connection.request("GET", "/", headers=headers)
        return connection.getresponse().status
    finally:
        connection.close()


def test_a_foreign_origin_or_host_gets_no_websocket_and_no_page(served):
    import viser
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    console, _, _ = served
    port = console.port
    own = f"127.0.0.1:{port}"
    protocol = [f"viser-v{viser.__version__}"]
    assert _status(port, {"Host": own}) == 200
    assert _status(port, {"Host": f"localhost:{port}", "Origin": f"http://localhost:{port}"}) == 200
    # DNS rebinding: a foreign name that resolves to this machine
    assert _status(port, {"Host": f"evil.example:{port}"}) == 403
    assert _status(port, {"Host": own, "Origin": "http://evil.example"}) == 403
    # cross-site WebSocket hijacking: a page elsewhere opening the console's WebSocket
    for origin in ("http://evil.example", f"http://127.0.0.1:{port + 1}", "null"):
        with pytest.raises(InvalidStatus) as info:
            connect(f"ws://{own}", origin=origin, subprotocols=protocol, open_timeout=5)
        assert info.value.response.status_code == 403, origin
    with pytest.raises(InvalidStatus):
        connect(f"ws://{own}", additional_headers={"Host": f"evil.example:{port}"},
                subprotocols=protocol, open_timeout=5)
    with connect(f"ws://{own}", origin=f"http://{own}", subprotocols=protocol,
                 open_timeout=5) as ws:  # the console's own page
        assert ws.response.status_code == 101
    assert console.server.origin_guard.refused == 6


def test_allow_origin_admits_a_deliberate_remote_page():
    import argparse

    from app.console.options import add_arguments
    from app.console.origin import OriginPolicy

    parser = add_arguments(argparse.ArgumentParser())
    args = parser.parse_args(["--allow-origin", "HTTP://Lab-PC.local:8080/"])
    assert args.allow_origin == ["http://lab-pc.local:8080"]
    with pytest.raises(SystemExit):
        parser.parse_args(["--allow-origin", "lab-pc.local:8080/path"])
    policy = OriginPolicy("0.0.0.0", tuple(args.allow_origin))
    remote = {"Host": "lab-pc.local:8080", "Origin": "http://lab-pc.local:8080"}
    assert policy.refusal(remote, 8080, "192.168.1.5") is None
    assert policy.refusal({"Host": "192.168.1.5:8080"}, 8080, "192.168.1.5") is None
    assert "Host" in policy.refusal({"Host": "evil.example:8080"}, 8080, "192.168.1.5")
    assert "Origin" in policy.refusal(
        {"Host": "192.168.1.5:8080", "Origin": "http://evil.example"}, 8080, "192.168.1.5")
    assert "Host" in OriginPolicy("127.0.0.1").refusal(remote, 8080, "127.0.0.1")
