"""The console moves the wrist only through Episode methods, and the Episode alone decides in
which stages that is allowed (no browser, no viser server: the loop is stepped by hand)."""

from __future__ import annotations

import numpy as np
import pytest

from app.console import actions, status
from app.console import commands as c
from app.console.loop import ConsoleLoop
from tacdexgrasp.core.trajectories import Shake, Waypoints
from tacdexgrasp.episode import LEGAL, Episode, EpisodeConfig, Stage, StageError

pytestmark = pytest.mark.xdist_group("console_episode")  # module fixtures, tests in order


class _NoRig:
    def __getattr__(self, name):
        raise AssertionError(f"a console action reached into the rig: rig.{name}")


class _RecordingEpisode:
    """Stands in for the Episode: records the wrist-motion calls; any rig access fails."""

    rig = _NoRig()
    estopped = False

    def __init__(self):
        self.calls: list[tuple] = []

    def shake(self, *args):
        self.calls.append(("shake", *args))

    def trace_letters(self, *args):
        self.calls.append(("trace_letters", *args))

    def move_wrist(self, position, rotation):
        self.calls.append(("move_wrist", np.asarray(position), np.asarray(rotation)))


class _State:
    """The parts of the session the wrist handlers use (session.ConsoleSession)."""

    def __init__(self, episode):
        self.episode = episode
        self.teleop_goal = None


def test_wrist_commands_are_episode_calls():
    ep = _RecordingEpisode()
    state = _State(ep)
    text = actions.apply(state, c.Shake(0.01, 2.0, 1.5, (1.0, 0.0, 0.0)))
    assert ep.calls == [("shake", 0.01, 2.0, 1.5, (1.0, 0.0, 0.0))]
    assert "shake" in text
    actions.apply(state, c.TraceLetters("AR", 0.05))
    assert ep.calls[-1] == ("trace_letters", "AR", 0.05)
    # a 90 degree turn about z, as the gizmo sends it (w, x, y, z)
    half = np.sqrt(0.5)
    actions.apply(state, c.TeleopPose((0.1, 0.0, 0.2), (half, 0.0, 0.0, half)))
    name, position, rotation = ep.calls[-1]
    assert name == "move_wrist"
    np.testing.assert_allclose(position, [0.1, 0.0, 0.2])
    np.testing.assert_allclose(rotation, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    assert state.teleop_goal is not None
    actions.apply(state, c.Shake())
    assert state.teleop_goal is None  # a scripted motion replaces the teleoperation goal


@pytest.fixture(scope="module")
def loop():
    return ConsoleLoop(EpisodeConfig(), speed=0.0)


def _refused(loop: ConsoleLoop, command: c.Command, why: str) -> None:
    ep = loop.episode
    before = ep.wrist_trajectory
    loop.submit(command)
    loop.step_once(tick=False)
    assert loop.board.is_error and "refused" in loop.board.text, loop.board.text
    assert why in loop.board.text, loop.board.text
    assert ep.wrist_trajectory is before, f"{type(command).__name__} moved the wrist"


def test_the_episode_decides_where_wrist_motions_are_legal(loop):
    ep = loop.episode
    assert not {Stage.APPROACH, Stage.CLOSING, Stage.ESTOP} & set(LEGAL["wrist"])
    assert {Stage.IDLE, Stage.GRASPED, Stage.TRANSPORT, Stage.DONE} <= set(LEGAL["wrist"])
    # idle: allowed, through the Episode
    assert ep.can("wrist") and status.legal_actions(loop.session)["wrist"]
    loop.submit(c.Shake(0.01, 2.0, 0.5))
    loop.step_once()
    assert not loop.board.is_error, loop.board.text
    assert isinstance(ep.wrist_trajectory, Shake)
    assert "operator: shake" in " ".join(loop.episode.last_record.events)
    loop.submit(c.TraceLetters("A", 0.05))
    loop.step_once(tick=False)
    assert isinstance(ep.wrist_trajectory, Waypoints) and not loop.board.is_error
    start = ep.commanded_wrist_pose().position
    loop.submit(c.TeleopPose(tuple(start + [0.0, 0.0, 0.01]), (1.0, 0.0, 0.0, 0.0)))
    loop.step_once(tick=False)
    assert loop.session.teleop_goal is not None and not loop.board.is_error
    # approaching the pregrasp: the Episode forbids them, and the console shows why
    loop.submit(c.Predict())  # planned on a job thread; the Grasp waits for it
    loop.submit(c.Grasp())
    loop.drain()
    assert loop.settle(30.0)
    assert ep.stage == Stage.APPROACH
    assert not ep.can("wrist") and not status.legal_actions(loop.session)["wrist"]
    assert loop.session.teleop_goal is None
    why = "not allowed in stage 'approach'"
    _refused(loop, c.Shake(0.01, 2.0, 0.5), why)
    _refused(loop, c.TraceLetters("A", 0.05), why)
    _refused(loop, c.TeleopPose(tuple(start), (1.0, 0.0, 0.0, 0.0)), why)
    assert loop.session.teleop_goal is None
    # the E-stop forbids them too
    loop.submit(c.EStop())
    loop.step_once(tick=False)
    assert not status.legal_actions(loop.session)["wrist"]
    _refused(loop, c.Shake(0.01, 2.0, 0.5), "E-stop")
    _refused(loop, c.TeleopPose(tuple(start), (1.0, 0.0, 0.0, 0.0)), "E-stop")


def test_episode_wrist_motions_check_their_arguments():
    ep = Episode(EpisodeConfig())
    ep.tick()
    trajectory = ep.wrist_trajectory
    for args in [(0.0, 2.0, 1.0), (0.2, 2.0, 1.0), (0.01, 20.0, 1.0), (0.01, 2.0, 60.0)]:
        with pytest.raises(ValueError, match="amplitude"):
            ep.shake(*args)
    with pytest.raises(ValueError, match="axis"):
        ep.shake(0.01, 2.0, 1.0, axis=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="letter size"):
        ep.trace_letters("A", size=0.5)
    with pytest.raises(ValueError, match="finite"):
        ep.move_wrist([np.nan, 0.0, 0.3], np.eye(3))
    assert ep.wrist_trajectory is trajectory
    ep.estop()
    with pytest.raises(StageError, match="E-stop"):
        ep.move_wrist([0.0, 0.0, 0.3], np.eye(3))
    ep.rearm()
    ep.move_wrist(ep.commanded_wrist_pose().position + [0.0, 0.0, 0.01], np.eye(3))
    assert ep.wrist_trajectory is not trajectory and ep.time > 0


def test_the_object_surface_comes_from_the_ground_truth():
    ep = Episode(EpisodeConfig(object="white_box"))
    world = ep.object_surface()
    local = ep.object_surface(in_object_frame=True)
    assert world is not None and local is not None
    p, R = ep.truth.object_pose()
    np.testing.assert_allclose(local[0] @ R.T + p, world[0], atol=1e-9)
    np.testing.assert_array_equal(local[1], world[1])
    # the box's half-extents in its own frame
    half = np.asarray(ep.object_spec.extents) / 2
    np.testing.assert_allclose(np.abs(local[0]).max(axis=0), half, rtol=1e-6)


def test_a_slow_command_comes_back_as_a_job_request_not_a_call_into_the_loop(loop):
    """A command flows one way (loop -> actions -> session): a handler with slow work returns
    a JobRequest for the loop to run; it starts nothing itself and never calls the loop."""
    from app.console.jobs import JobRequest

    session = loop.session
    request = actions.apply(session, c.ListPresets())
    assert isinstance(request, JobRequest) and request.name == "list presets"
    assert not loop.jobs.running  # the handler started nothing
    session.preset_names[:] = ["stale.json"]
    assert request.done(["a.json", "b.json"]) == "" and session.preset_names == ["a.json", "b.json"]
    for command in (c.LoadPreset("p"), c.SavePreset("p")):  # files: read and written off it
        assert isinstance(actions.apply(session, command), JobRequest)
    assert not loop.jobs.running


def test_the_stage_line_names_the_stage_the_episode_is_in():
    """The line under the stage is built from the stage now: the transport's description
    only while transporting, never after the episode is done (issue 13: "transport: lift,
    then carry" was shown after the end), the approach only while approaching."""
    from types import SimpleNamespace

    ep = SimpleNamespace(scenario=SimpleNamespace(description="lift, then carry"), failure="")
    state = SimpleNamespace(episode=ep)
    texts = {}
    for stage in Stage:
        ep.stage = stage
        texts[stage] = status.stage_text(state)
    assert texts[Stage.TRANSPORT] == "transport: lift, then carry"
    assert all("carry" not in t for s, t in texts.items() if s != Stage.TRANSPORT), texts
    ahead = (Stage.PREDICTED, Stage.APPROACH)  # predicted: "Grasp approaches and closes"
    assert all("approach" not in t for s, t in texts.items() if s not in ahead), texts
    assert texts[Stage.DONE].startswith("transport finished")
    ep.stage, ep.failure = Stage.FAILED, "dropped the object"
    assert status.stage_text(state) == "failed: dropped the object"


def test_cones_are_drawn_at_a_size_readable_at_the_default_zoom():
    """A friction cone of half-angle atan(mu~), apex at the contact, opening along the inward
    normal, at least 25 px tall in a 900 px window from the console's first camera (viser's
    75 deg field of view); and its colours are the legend's (green 0, yellow 0.7, red 1)."""
    from app.console import geometry as geo
    from app.console.panels import ARROW_LEGEND
    from app.console.server import CAMERA_LOOK_AT, CAMERA_POSITION

    normal = np.array([0.0, 1.0, 0.0])
    position, wxyz, (rx, ry, h) = geo.cone_pose([0.01, 0.02, 0.2], normal, 0.5)
    np.testing.assert_allclose(position, [0.01, 0.02, 0.2])
    np.testing.assert_allclose(geo.matrix_from_wxyz(wxyz) @ [0.0, 0.0, 1.0], normal, atol=1e-9)
    assert rx == ry == pytest.approx(0.5 * h)  # tan(half-angle) = mu~
    distance = np.linalg.norm(np.subtract(CAMERA_POSITION, CAMERA_LOOK_AT))
    metres_per_px = 2 * distance * np.tan(np.radians(75.0) / 2) / 900
    assert h / metres_per_px >= 25, (h, distance)
    colors = geo.ratio_colors(np.array([0.0, 0.7, 1.0, 1.5, np.nan]))
    for rgb in colors[:3]:
        assert f"rgb({rgb[0]},{rgb[1]},{rgb[2]})" in ARROW_LEGEND
    np.testing.assert_array_equal(colors[3], colors[2])  # beyond the cone: red


def test_console_record_options_reach_the_recorder(tmp_path):
    """`tacdexgrasp console --record --recordings DIR --live web`: the parser the CLI uses
    takes them, and the console's recorder writes to DIR and streams to a live viewer."""
    from app.cli import build_parser
    from app.console.options import recorder_from_args

    args = build_parser().parse_args(
        ["console", "--record", "--recordings", str(tmp_path / "r"), "--live", "web"]
    )
    assert args.record
    recorder = recorder_from_args(args)
    try:
        assert recorder.folder == tmp_path / "r" and recorder.live == "web"
        assert not recorder.active  # the console starts it (Console(record=args.record))
    finally:
        recorder.close()
    assert not build_parser().parse_args(["console"]).record
