"""Recording episodes to Rerun files and reading them back (tacdexgrasp.recording)."""

from __future__ import annotations

import dataclasses
import os
import re
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.episode import Episode, EpisodeConfig
from tacdexgrasp.recording import Recorder, RecordingError, layout, read_recording
from tacdexgrasp.recording.viewer import _rerun_binary
from tacdexgrasp.runtime.tick_record import TickRecord

pytestmark = pytest.mark.xdist_group("recording")  # module fixtures, tests in order

CONFIG = EpisodeConfig(object="white_box", scenario="lift_hold")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """One short real episode recorded, with the TickRecords the controller produced."""
    directory = tmp_path_factory.mktemp("recordings")
    records: list[TickRecord] = []
    with Recorder.for_episode(CONFIG, directory=directory) as recorder:

        def on_tick(record: TickRecord) -> None:
            records.append(record)
            recorder(record)

        result = Episode(CONFIG).run(on_tick=on_tick)
        path = recorder.finish(result)
    return path, records, result


def _close(a, b, atol):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return a.shape == b.shape and np.allclose(a, b, atol=atol, rtol=0, equal_nan=True)


def test_every_tick_comes_back_as_logged(recorded):
    path, records, result = recorded
    rec = read_recording(path)
    assert rec.complete and rec.problem == ""
    assert np.array_equal(rec.ticks, [r.tick for r in records])  # no tick missing
    assert np.allclose(rec.times, [r.time for r in records], atol=1e-9)
    for k, f in enumerate(FINGERS):
        ticks, target = rec.series(f"forces/target/{f}")
        assert np.array_equal(ticks, rec.ticks)
        assert np.array_equal(target, [r.target_forces[k] for r in records])  # float64, exact
        _, measured = rec.series(layout.force_measured(f))
        assert np.array_equal(measured, [r.measured_forces[k] for r in records])
        _, normal = rec.series(layout.force_normal(f))
        expect = [
            (r.target_forces[k] @ r.normals[k], r.measured_forces[k] @ r.normals[k])
            for r in records
        ]
        assert np.allclose(normal, expect)
    _, mu = rec.series(layout.MU)
    assert np.array_equal(mu, [(r.mu_est, r.mu_true) for r in records], equal_nan=True)
    _, mass = rec.series(layout.MASS)
    assert np.array_equal(mass, [(r.mass_est, r.mass_true) for r in records], equal_nan=True)
    assert any(r.in_contact.any() for r in records), "the episode should touch the object"
    # Properties: what was run, and how it ended.
    assert rec.episode["object"] == "white_box" and rec.episode["method"] == "tacdexgrasp"
    assert rec.episode["scenario"] == "lift_hold" and rec.episode["seed"] == 0
    assert rec.params["gamma_up"] == CONFIG.params.get("gamma_up")
    assert type(CONFIG.params).from_dict(rec.params) == CONFIG.params  # as replay reads them
    assert rec.outcome["status"] == "finished"
    assert rec.outcome["success"] == result.success
    assert rec.outcome["f_max_over_g"] == pytest.approx(result.f_max_over_g)


def test_frames_reconstruct_the_tick_records(recorded):
    path, records, _ = recorded
    rec = read_recording(path)
    frames = rec.frames()
    assert len(frames) == len(records)
    for a, b in zip(records, frames, strict=True):
        assert (a.tick, a.stage, a.method, a.events, a.solver_status, a.note, a.held) == (
            b.tick,
            b.stage,
            b.method,
            b.events,
            b.solver_status,
            b.note,
            b.held,
        )
        for name in (
            "q",
            "q_target",
            "target_forces",
            "measured_forces",
            "mu_est",
            "mass_est",
            "mu_true",
            "mass_true",
            "gravity_est",
            "force_ratio",
            "solve_time_s",
            "normals",
        ):
            assert _close(getattr(a, name), getattr(b, name), 0.0), name
        for name in (
            "wrist_position",
            "wrist_rotation",
            "object_position",
            "object_rotation",
            "wrist_target",
            "contact_points",
            "taxels",
        ):
            assert _close(getattr(a, name), getattr(b, name), 1e-6), name  # float32 storage
        for name in ("in_contact", "has_target", "at_limit"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
    events = [e for r in records for e in r.events]
    assert any(e.startswith("stage ") for e in events)
    assert [t for _, _, t, _ in rec.texts(layout.EVENTS)] == events


def test_frame_at_a_chosen_tick_and_time(recorded):
    path, records, _ = recorded
    rec = read_recording(path)
    chosen = records[len(records) * 2 // 3]
    by_tick = rec.frame(tick=chosen.tick)
    by_time = rec.frame(time=chosen.time + 0.5 * (records[1].time - records[0].time))
    for frame in (by_tick, by_time):
        assert frame.tick == chosen.tick
        assert np.allclose(frame.object_position, chosen.object_position, atol=1e-6)
        assert np.allclose(frame.object_rotation, chosen.object_rotation, atol=1e-6)
        assert np.allclose(frame.wrist_position, chosen.wrist_position, atol=1e-6)
    ticks, p, R = rec.transforms(layout.OBJECT)
    k = int(np.flatnonzero(ticks == chosen.tick)[0])
    assert np.allclose(p[k], chosen.object_position, atol=1e-6)
    assert np.allclose(R[k], chosen.object_rotation, atol=1e-6)
    # Link frames: the pad's sensor frame as HandKinematics computes it from q.
    from tacdexgrasp.hand.kinematics import HandKinematics

    kin = HandKinematics()
    kin.update(chosen.q)
    ticks, p, R = rec.transforms(layout.link_path("index_pad"))
    k = int(np.flatnonzero(ticks == chosen.tick)[0])
    pad = kin.pad_pose("index")
    assert np.allclose(p[k], pad.position, atol=1e-6)
    assert np.allclose(R[k], pad.rotation, atol=1e-6)
    assert rec.frame(time=-1.0).tick == records[0].tick
    with pytest.raises(KeyError, match="not in"):
        rec.frame(tick=10**6)


def test_taxels_are_one_tensor_per_tick(recorded):
    path, records, _ = recorded
    ticks, taxels = read_recording(path).tensors(layout.TAXELS)
    assert len(ticks) == len(records)
    assert taxels.shape == (len(records), *records[0].taxels.shape)
    assert taxels.dtype == np.float32


@pytest.mark.skipif(_rerun_binary() is None, reason="no rerun CLI")
def test_rerun_accepts_the_file(recorded):
    path, _, _ = recorded
    out = subprocess.run(
        [_rerun_binary(), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_file_is_named_readably_in_the_given_directory(tmp_path):
    first = Recorder.for_episode(CONFIG, directory=tmp_path / "sub")
    second = Recorder.for_episode(CONFIG, directory=tmp_path / "sub")
    first.close()
    second.close()
    assert first.path.parent == tmp_path / "sub" and second.path.parent == tmp_path / "sub"
    pattern = r"\d{8}-\d{6}_white_box_tacdexgrasp(-\d+)?\.rrd"
    assert re.fullmatch(pattern, first.path.name), first.path.name
    assert re.fullmatch(pattern, second.path.name), second.path.name
    assert first.path != second.path
    rec = read_recording(first.path)
    assert len(rec) == 0 and rec.outcome["status"] == "closed"


# -- synthetic records: events, notes, statuses --------------------------------------------------
def _synthetic(tick: int, **changes) -> TickRecord:
    t = 0.1 * tick
    fields = dict(
        time=t,
        tick=tick,
        stage="transport",
        method="tacdexgrasp",
        q=np.full(16, 0.01 * tick),
        q_target=np.full(16, 0.02 * tick),
        wrist_position=np.array([0.0, 0.0, 0.3 + t]),
        wrist_rotation=np.eye(3),
        wrist_target=np.array([0.0, 0.0, 0.3]),
        object_position=np.array([0.01 * t, 0.0, 0.05]),
        object_rotation=np.eye(3),
        in_contact=np.array([True, True, False, False]),
        contact_points=np.array([[0.01, 0, 0.05], [-0.01, 0, 0.05], [0, 0, 0], [0, 0, 0]]),
        normals=np.array([[-1.0, 0, 0], [1.0, 0, 0], [0, 0, 0], [0, 0, 0]]),
        measured_forces=np.array([[-1.0, 0, 0.2], [1.0, 0, 0.2], [0, 0, 0], [0, 0, 0]]),
        target_forces=np.array([[-1.1, 0, 0.2], [1.1, 0, 0.2], [0, 0, 0], [0, 0, 0]]),
        has_target=np.array([True, True, False, False]),
        force_ratio=np.array([0.5, 0.5, np.nan, np.nan]),
        at_limit=np.zeros(4, bool),
        taxels=np.full((4, 10, 10, 3), 0.001 * tick),
        mu_est=0.5,
        mass_est=0.04,
        gravity_est=np.array([0.0, 0.0, 0.4]),
        mu_true=0.6,
        mass_true=0.045,
    )
    fields.update(changes)
    return TickRecord(**fields)


def test_sparse_signals_round_trip(tmp_path):
    records = [
        _synthetic(1, stage="closing", events=("stage approach -> closing",)),
        _synthetic(2, stage="closing", solver_status="Solved", note="first"),
        _synthetic(3, stage="grasped", events=("stage closing -> grasped", "operator: squeeze")),
        _synthetic(4, stage="grasped", note="", held=True),
        _synthetic(5, stage="transport", events=("added 50 g (object now 95 g)",)),
    ]
    recorder = Recorder(tmp_path / "s.rrd", flush_every=2, flush_interval=1e9)
    for r in records:
        recorder(r)
    recorder.close()
    rec = read_recording(tmp_path / "s.rrd")
    frames = rec.frames()
    assert [f.stage for f in frames] == [r.stage for r in records]
    assert [f.note for f in frames] == [r.note for r in records]
    assert [f.solver_status for f in frames] == [r.solver_status for r in records]
    assert [f.events for f in frames] == [r.events for r in records]
    assert [f.held for f in frames] == [r.held for r in records]
    assert [s for _, _, s in rec.states(layout.STAGE)] == ["closing", "grasped", "transport"]
    levels = {text: level for _, _, text, level in rec.texts(layout.EVENTS)}
    assert levels["added 50 g (object now 95 g)"] == "WARN"
    assert np.isnan(frames[0].force_ratio[2]) and frames[0].force_ratio[0] == 0.5
    ticks, points, _ = rec.transforms(layout.HAND)
    assert np.allclose(points[:, 2], [r.wrist_position[2] for r in records], atol=1e-6)


def test_exception_in_the_loop_still_leaves_a_complete_file(tmp_path):
    path = tmp_path / "x.rrd"
    with pytest.raises(RuntimeError, match="boom"):
        with Recorder(path, flush_every=100) as recorder:
            for k in range(1, 8):
                recorder(_synthetic(k))
            raise RuntimeError("boom")
    rec = read_recording(path)
    assert rec.complete and list(rec.ticks) == list(range(1, 8))
    assert rec.outcome["status"] == "error" and "boom" in rec.outcome["error"]


# -- files that are not (complete) recordings ----------------------------------------------------
@pytest.fixture(scope="module")
def small_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("small") / "small.rrd"
    # Not compacted: a block per 5 ticks, in tick order, the framing a killed writer leaves
    # (only a clean close compacts), which the cuts below imitate.
    recorder = Recorder(path, flush_every=5, flush_interval=1e9, compact=False)
    for k in range(1, 41):
        recorder(_synthetic(k))
    recorder.close()
    return path


def test_empty_file_is_refused(tmp_path):
    (tmp_path / "empty.rrd").write_bytes(b"")
    with pytest.raises(RecordingError, match="empty"):
        read_recording(tmp_path / "empty.rrd")
    with pytest.raises(RecordingError, match="no such file"):
        read_recording(tmp_path / "missing.rrd")


def test_foreign_files_are_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("not a recording at all\n")
    with pytest.raises(RecordingError, match="not a Rerun recording"):
        read_recording(tmp_path / "notes.txt")
    other = rr.RecordingStream("someone_else", recording_id="x")
    other.save(str(tmp_path / "other.rrd"))
    other.set_time("frame", sequence=0)
    other.log("points", rr.Points3D([[0.0, 0.0, 0.0]]))
    other.flush()
    other.disconnect()
    with pytest.raises(RecordingError, match="not a TacDexGrasp"):
        read_recording(tmp_path / "other.rrd")


def test_truncated_files(small_file, tmp_path):
    data = small_file.read_bytes()
    full = read_recording(small_file)
    assert full.complete and len(full) == 40
    # Cut inside a message in the middle: readable up to there by default, refused if strict.
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(data[: len(data) * 3 // 5])
    partial = read_recording(cut)
    assert not partial.complete and "end marker" in partial.problem
    assert 0 < len(partial) < 40 and list(partial.ticks) == list(range(1, len(partial) + 1))
    assert partial.outcome is None
    with pytest.raises(RecordingError, match="truncated"):
        read_recording(cut, strict=True)
    # Cut inside the header, or before the first complete message: nothing to read.
    for n in (6, 40):
        (tmp_path / "head.rrd").write_bytes(data[:n])
        with pytest.raises(RecordingError, match="truncated"):
            read_recording(tmp_path / "head.rrd")


# -- killed writers ------------------------------------------------------------------------------
CHILD = textwrap.dedent(
    """
    import sys
    from tacdexgrasp.episode import Episode, EpisodeConfig
    from tacdexgrasp.recording import Recorder

    config = EpisodeConfig(object="white_box", scenario="lift_hold")
    recorder = Recorder.for_episode(config, directory=sys.argv[1], flush_every=10)
    print("path", recorder.path, flush=True)
    last = None

    def on_tick(record):
        global last
        recorder(record)
        if recorder.last_flushed_tick != last:
            last = recorder.last_flushed_tick
            print("flushed", last, flush=True)

    Episode(config).run(on_tick=on_tick)
    print("done", flush=True)
    """
)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_killed_recording_stays_readable(tmp_path, sig):
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(tmp_path)], stdout=subprocess.PIPE, text=True, env=env
    )
    path, last = None, None
    try:
        for line in proc.stdout:
            words = line.split()
            if words[0] == "path":
                path = Path(words[1])
            elif words[0] == "flushed" and words[1] != "None":
                last = int(words[1])
                if last >= 100:
                    break
        assert last is not None and last >= 100, "the episode ended before it could be killed"
        proc.send_signal(sig)
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    rec = read_recording(path)
    assert rec.ticks[-1] >= last  # everything up to the last flushed tick
    assert list(rec.ticks) == list(range(rec.ticks[0], rec.ticks[-1] + 1))
    if sig == signal.SIGINT:  # KeyboardInterrupt: the atexit hook closes the file
        assert rec.complete and rec.outcome["status"] == "closed"
    else:
        assert not rec.complete and rec.outcome is None and "killed" in rec.problem
    frame = rec.frame(tick=last)
    assert frame.q.shape == (16,) and np.all(np.isfinite(frame.q))


# -- live viewing --------------------------------------------------------------------------------
def _listening_addresses(port: int) -> set[str]:
    """Local IPv4 addresses listening on `port` (Linux /proc/net/tcp)."""
    out = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        host, p = local.split(":")
        if int(p, 16) == port and state == "0A":
            out.add(".".join(str(int(host[i : i + 2], 16)) for i in (6, 4, 2, 0)))
    return out


@pytest.mark.skipif(
    _rerun_binary() is None or not Path("/proc/net/tcp").exists(), reason="needs rerun, Linux"
)
def test_live_web_viewer_listens_on_localhost_only(tmp_path):
    recorder = Recorder(tmp_path / "live.rrd", live="web", web_port=0, grpc_port=0)
    try:
        url = recorder.viewer_url
        assert url.startswith("http://127.0.0.1:")
        web_port = int(url.split(":")[2].split("/")[0])
        grpc_port = int(re.search(r"127\.0\.0\.1%3A(\d+)", url).group(1))
        assert _listening_addresses(web_port) == {"127.0.0.1"}
        assert _listening_addresses(grpc_port) == {"127.0.0.1"}
        for k in range(1, 6):
            recorder(_synthetic(k))
        recorder.close()
        assert len(read_recording(tmp_path / "live.rrd")) == 5  # the file is written too
    finally:
        recorder.close()
        recorder.stop_viewer()
    assert recorder._viewer is None


def test_spawn_without_a_display_just_records(tmp_path, monkeypatch, caplog):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if sys.platform in ("darwin", "win32"):
        pytest.skip("always has a display")
    recorder = Recorder(tmp_path / "spawn.rrd", live="spawn")
    recorder(_synthetic(1))
    recorder.close()
    assert recorder.viewer_url is None and "recording to" in caplog.text
    assert len(read_recording(tmp_path / "spawn.rrd")) == 1


def test_bad_options_say_what_is_valid(tmp_path):
    with pytest.raises(ValueError, match="live must be one of"):
        Recorder(tmp_path / "a.rrd", live="browser")
    with pytest.raises(ValueError, match="flush_every"):
        Recorder(tmp_path / "b.rrd", flush_every=0)


def test_record_bench_reports_overhead_and_size():
    from tacdexgrasp.recording.perf import run_record_bench

    out = run_record_bench(seconds=2.6, repeats=1)
    assert out["ticks"] > 0 and out["sim_time_s"] >= 2.6
    assert out["plain_wall_s"] > 0 and out["overhead_ratio"] > 0
    assert 0 < out["mb_per_sim_minute"] < 200
    assert 0 <= out["recorder_percent"]


def test_library_does_not_need_viser():
    code = (
        "import sys; import tacdexgrasp.recording, tacdexgrasp.recording.perf; "
        "sys.exit(1 if 'viser' in sys.modules else 0)"
    )
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == 0


def test_layout_names_every_scalar_entity(recorded):
    path, _, _ = recorded
    rec = read_recording(path)
    scalar_entities = {e for e in rec.entities if rec.has(e)}
    assert scalar_entities == {e.strip("/") for e in layout.SERIES_NAMES}
    for entity, names in layout.SERIES_NAMES.items():
        _, values = rec.series(entity)
        width = 1 if values.ndim == 1 else values.shape[1]
        assert width == len(names), entity


def test_dataclass_fields_are_all_reconstructed():
    names = {f.name for f in dataclasses.fields(TickRecord)}
    assert "taxels" in names and "events" in names  # TickRecord gained no unrecorded field
    assert names <= {
        "time",
        "tick",
        "stage",
        "method",
        "q",
        "q_target",
        "wrist_position",
        "wrist_rotation",
        "wrist_target",
        "object_position",
        "object_rotation",
        "in_contact",
        "contact_points",
        "normals",
        "measured_forces",
        "target_forces",
        "has_target",
        "force_ratio",
        "at_limit",
        "taxels",
        "mu_est",
        "mass_est",
        "gravity_est",
        "mu_true",
        "mass_true",
        "solver_status",
        "solve_time_s",
        "tick_time_s",
        "held",
        "note",
        "events",
        "faults",
        "wrist_acceleration",
        "control_stage",
        "controller_params",
        "force_ratio_true",
        "slipping",
    }
