"""The replay console's What-if panel (app/console/whatif_panel.py): a what-if run off the
drawing thread, its ghost arrows, its traces in the panel's plots, its summary, and the
library's messages for a bad preset and an older recording."""

from __future__ import annotations

import numpy as np
import pytest

from app.console import whatif_panel
from app.console.replay import open_replay
from app.console.whatif_panel import VERTS_PER_ARROW, whatif_changes
from tacdexgrasp.control.params import GAMMA_UP_MAX, ControllerParams
from tacdexgrasp.episode import Episode, EpisodeConfig, Stage
from tacdexgrasp.recording import Recorder, layout, recorder
from tacdexgrasp.recording.mapping import DENSE, SPARSE

pytestmark = pytest.mark.xdist_group("console_whatif")  # module fixtures, tests in order

TRANSPORT_S = 1.5
"""[s] of lift recorded after the grasp."""


def record_episode(directory, transport_s: float = TRANSPORT_S):
    """A short grasp and lift recorded to `directory`: (the file, its TickRecords)."""
    config = EpisodeConfig(object="white_box", method="robust", scenario="lift_hold")
    episode = Episode(config)
    records = []
    with Recorder.for_episode(config, directory=directory) as rec:

        def tick() -> None:
            records.append(episode.tick())
            rec(records[-1])

        episode.rig.wait(0.3)
        episode.predict()
        episode.grasp()
        while episode.stage in (Stage.APPROACH, Stage.CLOSING):
            tick()
        assert episode.stage == Stage.GRASPED, episode.failure
        episode.transport()
        end = episode.rig.time + transport_s
        while episode.stage == Stage.TRANSPORT and episode.rig.time < end:
            tick()
        path = rec.finish(episode.metrics.result())
    return path, records


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    return record_episode(tmp_path_factory.mktemp("whatif_console"))


@pytest.fixture
def replay(recording):
    server, replay = open_replay(recording[0], port=0, verbose=False)
    try:
        yield replay
    finally:
        server.stop()


def test_the_number_boxes_change_only_what_differs():
    recorded = ControllerParams()
    numbers = {"beta1": recorded.allocator.beta1, "beta2": 0.05, "mu_window": 300.0}
    assert whatif_changes(recorded, numbers) == ["beta2=0.05"]
    assert whatif_changes(recorded, numbers, "pyramid", "mu_smoothing=5; gamma_low=0.1") == [
        "beta2=0.05", "solver=pyramid", "mu_smoothing=5", "gamma_low=0.1"
    ]


def test_a_whatif_in_the_replay_draws_ghosts_traces_and_a_summary(replay):
    panel = replay.whatif
    assert panel.numbers["gamma_up"].max == GAMMA_UP_MAX  # the parameter's own range (was 10)
    replay.draw()
    assert not panel.ghosts.handle.visible  # nothing before a what-if ran
    assert not any(p.visible for p in panel.plots.values())
    recorded_beta2 = replay.params.allocator.beta2
    panel.numbers["beta2"].value = 0.05
    assert panel.request() == ("recorded", ["beta2=0.05"], None)
    panel.run()  # returns at once: the replay runs on a job thread
    assert panel.job is not None and panel.job.thread.name == "console-job-whatif"
    assert panel.wait(120.0), "the what-if did not come back"
    assert panel.error == "", panel.error
    c = panel.result.comparison
    assert c.changed == {"beta2": [recorded_beta2, 0.05]}
    assert np.isfinite(c.peak_change_n) and c.peak_change_n != 0.0
    # the summary names the peak force change and the limits
    summary = panel.summary.content
    assert "peak summed target force" in summary
    assert f"change <b>{c.peak_change_n:+.3f} N</b>" in summary
    assert "open loop" in summary and "tracker (force PID) is left out" in summary
    assert "least friction-cone margin" in summary
    # the plots hold the what-if traces beside the recorded ones
    stepped = panel.result.stream.stepped
    for handle in panel.plots.values():
        assert handle.visible and len(handle.data[0]) == int(stepped.sum())
    normals = panel.plot_normals.data
    assert len(normals) == 1 + 2 * 4
    assert panel.plot_normals.series[2]["dash"]  # thumb what-if: dashed
    wi = panel.result.whatif
    summed = np.linalg.norm(wi.targets, axis=2).sum(axis=1)[stepped]
    assert np.allclose(panel.plot_summed.data[2], summed)
    assert not np.allclose(panel.plot_summed.data[1], panel.plot_summed.data[2])
    # ghost arrows at the replay's tick, one per what-if target
    k = int(np.flatnonzero(stepped & wi.has_target.any(axis=1))[-1])
    replay.seek(k)
    replay.draw()
    record = replay.records[k]
    assert record.tick == panel.result.stream.ticks[k]
    ghosts = panel.ghosts
    expected = wi.has_target[k] & record.in_contact
    assert ghosts.handle.visible and ghosts.shown.tolist() == expected.tolist()
    vertices = np.asarray(ghosts.handle.vertices).reshape(4, VERTS_PER_ARROW, 3)
    # auto scale: the smallest what-if target (of at least TARGET_FLOOR) is drawn at least
    # MIN_GHOST_LENGTH long, unless the scale is at its cap; every force arrow shares it
    scale = panel.arrow_scale
    sizes = np.linalg.norm(wi.targets, axis=-1)[wi.has_target]
    smallest = sizes[sizes >= whatif_panel.TARGET_FLOOR].min()
    assert scale >= 0.03
    assert scale * smallest >= whatif_panel.MIN_GHOST_LENGTH - 1e-9 or (
        scale == whatif_panel.MAX_ARROW_SCALE
    )
    assert replay.scene.force_scale == scale
    assert f"{scale * 100:.1f} cm/N" in panel.summary.content
    assert f"Arrows ({scale * 100:.3g} cm/N)" in replay.monitor.legend.content
    for i in np.flatnonzero(expected):
        tip = vertices[i, -1]
        np.testing.assert_allclose(
            tip, record.contact_points[i] + scale * wi.targets[k, i], atol=1e-5
        )
    assert ghosts.handle.opacity < 1.0
    # a colour of their own: not the cones' green-yellow-red, nor an arrow colour
    from app.console.geometry import ratio_colors
    from app.console.scene import MEASURED_RGB, TARGET_RGB

    palette = ratio_colors(np.linspace(0.0, 1.0, 101)).astype(float)
    for other in (*palette, TARGET_RGB, MEASURED_RGB):
        assert np.abs(np.array(whatif_panel.WHATIF_RGB) - np.asarray(other, float)).max() > 80
    # a chosen scale replaces the auto one
    panel.arrow_box.value = 10.0
    replay.draw()
    vertices = np.asarray(ghosts.handle.vertices).reshape(4, VERTS_PER_ARROW, 3)
    i = int(np.flatnonzero(expected)[0])
    np.testing.assert_allclose(
        vertices[i, -1], record.contact_points[i] + 0.10 * wi.targets[k, i], atol=1e-5
    )
    # off the targets overlay, the ghosts go too
    replay.overlays["targets"] = False
    replay.draw()
    assert not ghosts.handle.visible


def test_a_bad_preset_shows_the_library_message(replay, tmp_path):
    panel = replay.whatif
    panel.preset.value = str(tmp_path / "missing.json")
    panel.run()
    panel.wait(60.0)
    assert "no such file" in panel.error and "no such file" in panel.status.content
    assert panel.result is None and not panel.run_button.disabled
    panel.preset.value = "recorded"
    panel.extra.value = "beta3=1"
    panel.run()
    panel.wait(60.0)
    assert "unknown parameter 'beta3'" in panel.status.content


def test_an_older_recording_names_what_it_lacks(recording, tmp_path, monkeypatch):
    _, records = recording
    new = {"wrist_acceleration", "control_stage", "controller_params"}
    monkeypatch.setattr(layout, "LAYOUT_VERSION", 3)
    monkeypatch.setattr(recorder, "DENSE", tuple(f for f in DENSE if f.name not in new))
    monkeypatch.setattr(recorder, "SPARSE", tuple(f for f in SPARSE if f.name not in new))
    old = Recorder(tmp_path / "v3.rrd")
    for record in records:
        old(record)
    old.close()
    monkeypatch.undo()
    server, replay = open_replay(tmp_path / "v3.rrd", port=0, verbose=False)
    try:
        replay.whatif.run()
        replay.whatif.wait(60.0)
        status = replay.whatif.status.content
        assert "layout version 3" in status and layout.CONTROL_STAGE in status
        assert replay.whatif.result is None
    finally:
        server.stop()


def test_targets_that_leave_the_cone_are_marked(replay):
    """A friction floor far above the object's (mu_init 1.2, margin 1): the what-if targets
    lean further than the recorded contacts' true cones allow, and the summed-force plot
    marks those ticks."""
    from tacdexgrasp.whatif.comparison import cone_margin

    panel = replay.whatif
    panel.numbers["mu_init"].value = 1.2
    panel.numbers["friction_margin"].value = 1.0
    panel.run()
    assert panel.wait(120.0) and panel.error == "", panel.error
    r = panel.result
    assert r.comparison.outside_whatif > 0
    assert f"recorded contact's cone: {r.comparison.outside_whatif} " in panel.summary.content
    stepped = r.stream.stepped
    margins = cone_margin(r.stream, r.whatif.targets, r.whatif.has_target)[stepped]
    outside = (np.nan_to_num(margins, nan=0.0) < 0.0).any(axis=1)
    marks = np.asarray(panel.plot_summed.data[3])
    assert len(marks) == int(stepped.sum())
    assert np.isfinite(marks).sum() == int(outside.sum()) > 0
    assert np.allclose(marks[outside], np.asarray(panel.plot_summed.data[2])[outside])


def test_the_replay_banner_says_paused_again_after_play_is_switched_off(replay):
    """Play on, then off: the replay thread redraws (the banner keeps "PAUSED"), although
    the play head has not moved."""

    class UserEvent:
        client = object()  # a browser's change, not the replay's own assignment

    replay.draw()
    assert "PAUSED" in replay.monitor.banner.content
    replay.play.value = True
    replay._on_play(UserEvent())
    replay.draw()
    assert "PAUSED" not in replay.monitor.banner.content
    replay.play.value = False
    replay._on_play(UserEvent())
    assert replay._dirty, "Play off did not ask for a redraw"
    replay.draw()
    assert "PAUSED" in replay.monitor.banner.content
