"""What-if replay (tacdexgrasp.whatif, `tacdexgrasp whatif`): faithful with the recorded
parameters, other parameters change the answer, bad presets and old recordings explained."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.episode import Episode, EpisodeConfig, Stage
from tacdexgrasp.recording import Recorder, layout, recorder
from tacdexgrasp.recording.mapping import DENSE, SPARSE
from tacdexgrasp.runtime.tick_record import TickRecord
from tacdexgrasp.whatif import MissingObservations, WhatIfError, run_whatif
from tacdexgrasp.whatif.comparison import LIMITS, faithfulness
from tacdexgrasp.whatif.replay import check_method, replay
from tacdexgrasp.whatif.stream import load_stream

pytestmark = pytest.mark.xdist_group("whatif")  # module fixtures, tests in order

PUSH = (1.2, (0.0, 1.0, 0.0), 0.3)
"""(time after the lift starts [s], force (3,) [N], duration [s]): the push the improved
method's recording takes, so that its taxel slip reflex and external load estimate act in
the recording the faithfulness checks replay (the `push` scenario's event; 2.2 x the box's
weight: with the plan's share of mu~ the box takes a push of its weight without a slip)."""

TRANSPORT_S = 3.1
"""[s] of the transport stage recorded (after the grasp): the improved method's press
(0.6 s), then the lift's first part."""


def _record(directory, method: str) -> tuple:
    """A short episode (grasp, then TRANSPORT_S of lift) recorded to `directory`; the file and
    the TickRecords."""
    config = EpisodeConfig(object="white_box", method=method, scenario="lift_hold",
                           params=ControllerParams())
    episode = Episode(config)
    records: list[TickRecord] = []
    with Recorder.for_episode(config, directory=directory) as rec:

        def tick() -> None:
            record = episode.tick()
            records.append(record)
            rec(record)

        episode.rig.wait(0.3)
        episode.predict()
        episode.grasp()
        while episode.stage in (Stage.APPROACH, Stage.CLOSING):
            tick()
        assert episode.stage == Stage.GRASPED, episode.failure
        episode.transport()
        start = episode.rig.time
        pushed = method != "robust"
        while episode.stage == Stage.TRANSPORT and episode.rig.time < start + TRANSPORT_S:
            lift = episode.transport_started  # after the improved method's press
            if not pushed and lift is not None and episode.rig.time >= lift + PUSH[0]:
                episode.push(np.array(PUSH[1]), PUSH[2])
                pushed = True
            tick()
        path = rec.finish(episode.metrics.result())
    return path, records


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """{method: (path, records)} for the paper's method and the default."""
    directory = tmp_path_factory.mktemp("whatif")
    return {m: _record(directory, m) for m in ("tacdexgrasp", "robust")}


FAITHFUL = {"tacdexgrasp": 1e-6, "robust": 1e-6}
"""[N] largest target difference of a replay with the recorded parameters. The paper's
blocks read only what the recording keeps exactly; the improved method's force caps, moment
balance and slip detector read the contact points, the hand pose and the taxels, which the
recording keeps as float32 (its slip verdicts and estimates come out the same; the targets
within about 1e-7 N)."""


@pytest.mark.parametrize("method", ["tacdexgrasp", "robust"])
def test_replay_with_the_recorded_parameters_reproduces_the_targets(recordings, method):
    path, _ = recordings[method]
    tolerance = FAITHFUL[method]
    stream = load_stream(path)
    trace = replay(stream, reuse_estimates=False)  # both blocks stepped
    assert not trace.reused_estimates
    assert trace.stepped.sum() > 40  # the transport ticks were replayed
    assert np.abs(stream.targets[trace.stepped]).max() > 0.1  # with real targets
    assert faithfulness(stream, trace) <= tolerance
    assert np.allclose(trace.mu[trace.stepped], stream.mu_est[trace.stepped], atol=1e-9)
    assert np.allclose(trace.gravity[trace.stepped], stream.gravity_est[trace.stepped], atol=1e-9)
    # the recorded estimates stand in for the estimator where the recording keeps all of them:
    # not the improved method's reflex parts (slip of the whole grip, the external load)
    reused = replay(stream)
    assert reused.reused_estimates == (method == "tacdexgrasp")
    assert faithfulness(stream, reused) <= tolerance
    result = run_whatif(path, "recorded", check=True)
    assert result.faithfulness_n <= tolerance
    assert result.comparison.changed == {}
    assert result.comparison.max_target_change_n <= tolerance


def test_the_reflex_acted_in_the_replayed_recording(recordings):
    """The faithfulness check of the improved method covers its taxel slip reflex and its
    external load estimate: both acted in the recording (the push), and their estimate parts,
    which the recording does not keep, would change the targets if left out."""
    path, records = recordings["robust"]
    assert sum(bool(r.slipping.any()) for r in records) >= 2
    stream = load_stream(path)
    assert faithfulness(stream, replay(stream, reuse_estimates=True)) > 0.05


def test_the_forked_estimator_pass_gives_the_same_numbers(recordings):
    """An estimator change replayed with the estimator pass in a forked process equals the
    replay in one process, bit for bit."""
    stream = load_stream(recordings["robust"][0])
    params = stream.params[int(stream.stepped.argmax())]
    changed = params.with_changes(weight_window=params.get("weight_window") + 5)
    forked = replay(stream, changed, parallel=True)
    inline = replay(stream, changed, parallel=False)
    assert not forked.reused_estimates and not inline.reused_estimates
    for field in ("targets", "has_target", "mu", "mass", "gravity", "held", "stepped"):
        assert np.array_equal(getattr(forked, field), getattr(inline, field), equal_nan=True)
    assert forked.status == inline.status
    recorded = replay(stream)
    assert not np.array_equal(forked.mass, recorded.mass, equal_nan=True)  # a real change


@pytest.mark.parametrize("child", ["fails", "dies"])
def test_a_forked_estimator_pass_that_fails_is_run_here(recordings, monkeypatch, child):
    """The child failing (or dying without a word) costs time, never numbers: the parent
    runs the estimator pass itself."""
    import importlib
    import os

    replay_module = importlib.import_module("tacdexgrasp.whatif.replay")

    def broken(conn, *_):
        if child == "dies":
            os._exit(3)
        conn.send("RuntimeError: broken on purpose")
        conn.close()

    stream = load_stream(recordings["robust"][0])
    params = stream.params[int(stream.stepped.argmax())]
    changed = params.with_changes(weight_window=params.get("weight_window") + 5)
    inline = replay(stream, changed, parallel=False)
    monkeypatch.setattr(replay_module, "_estimate_child", broken)
    rescued = replay(stream, changed, parallel=True)
    assert np.array_equal(rescued.targets, inline.targets)
    assert np.array_equal(rescued.mass, inline.mass, equal_nan=True)


@pytest.mark.parametrize("method", ["tacdexgrasp", "robust"])
def test_a_larger_beta2_lowers_the_peak_force(recordings, method):
    path, _ = recordings[method]
    base = run_whatif(path).comparison
    assert base.peak_recorded_n > 2.5 * base.weight_n  # forces well above the weight
    c = run_whatif(path, changes=["beta2=1.0"]).comparison
    assert c.changed == {"beta2": [0.01, 1.0]}
    # [N]; for the paper's method its tactile lower bound |f_t| / mu~ keeps most of the force
    assert c.peak_whatif_n < c.peak_recorded_n - 0.02
    assert c.peak_change_n < 0
    assert c.limits == LIMITS


def test_a_preset_file_and_the_cli_output(recordings, tmp_path, capsys):
    from app.cli import main
    from tacdexgrasp.control.params import ControllerParams

    path, _ = recordings["robust"]
    preset = ControllerParams().with_changes(beta2=0.5).save(tmp_path / "soft.json")
    out = tmp_path / "plots"
    assert main(["whatif", str(path), "--params", str(preset), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "peak summed target force" in text and "beta2 0.01 -> 0.5" in text
    assert "open loop" in text and "tracker (force PID) is left out" in text
    for name in ("normal_targets.png", "estimates.png", "summed_force.png", "cone_margin.png",
                 "whatif.csv", "summary.json"):
        assert (out / name).stat().st_size > 0, name
    (tmp_path / "presets").mkdir()
    preset.rename(tmp_path / "presets" / "soft.json")
    args = ["whatif", str(path), "--params", "soft", "--presets", str(tmp_path / "presets")]
    assert main([*args, "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["changed"] == {"beta2": [0.01, 0.5]}
    assert summary["peak_whatif_n"] < summary["peak_recorded_n"]
    assert len(summary["limits"]) == 2


def test_bad_presets_are_explained(recordings, tmp_path, capsys):
    from app.cli import main

    path, _ = recordings["robust"]
    with pytest.raises(WhatIfError, match="no such file"):
        run_whatif(path, str(tmp_path / "missing.json"))
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"allocator": {"beta2": 99}}))
    with pytest.raises(WhatIfError, match=r"beta2 must be in \[0, 10\]"):
        run_whatif(path, str(bad))
    with pytest.raises(WhatIfError, match=r"unknown parameter 'beta3'"):
        run_whatif(path, changes=["beta3=1"])
    with pytest.raises(WhatIfError, match="FIELD=VALUE"):
        run_whatif(path, changes=["beta2"])
    (tmp_path / "presets").mkdir()
    (tmp_path / "presets" / "firm.toml").write_text("[allocator]\nbeta2 = 0.1\n")
    with pytest.raises(WhatIfError, match=r"presets there: firm"):
        run_whatif(path, "soft", presets=tmp_path / "presets")
    assert main(["whatif", str(path), "--params", str(bad)]) == 2
    assert "beta2 must be in" in capsys.readouterr().err


def test_a_method_that_cannot_be_replayed_says_why():
    with pytest.raises(WhatIfError, match="slip grip reads each pad's centre of pressure"):
        check_method("cop")
    with pytest.raises(WhatIfError, match="replayable methods: robust, tacdexgrasp"):
        check_method("bodex")


def test_an_older_recording_names_the_missing_observations(recordings, tmp_path, monkeypatch):
    """A file written as layout version 3 did (without the observation entities)."""
    _, records = recordings["tacdexgrasp"]
    new = {"wrist_acceleration", "control_stage", "controller_params"}
    monkeypatch.setattr(layout, "LAYOUT_VERSION", 3)
    monkeypatch.setattr(recorder, "DENSE", tuple(f for f in DENSE if f.name not in new))
    monkeypatch.setattr(recorder, "SPARSE", tuple(f for f in SPARSE if f.name not in new))
    old = Recorder(tmp_path / "v3.rrd")
    for record in records:
        old(record)
    old.close()
    monkeypatch.undo()
    with pytest.raises(MissingObservations) as info:
        run_whatif(tmp_path / "v3.rrd")
    message = str(info.value)
    for entity in (layout.WRIST_ACCELERATION, layout.CONTROL_STAGE, layout.PARAMS_LOG):
        assert entity in message
    assert "layout version 3" in message and "record the episode again" in message
    assert set(info.value.missing) == {
        layout.WRIST_ACCELERATION, layout.CONTROL_STAGE, layout.PARAMS_LOG
    }
