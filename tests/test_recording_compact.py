"""Compact recordings: chunks merged at close (lossless), float16 taxels and sparser link
frames for the console (`recorder.COMPACT`), and TickRecords built on access."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import rerun as rr
from test_recording_mapping import _record, _same

from tacdexgrasp.recording import Recorder, layout, read_recording
from tacdexgrasp.recording.mapping import READ_BACK
from tacdexgrasp.recording.recorder import COMPACT
from tacdexgrasp.runtime.tick_record import TickRecord

TICK_FIELDS = [f.name for f in dataclasses.fields(TickRecord)]


def _chunks(path) -> int:
    reader = rr.chunk.RrdReader(path)
    return sum(1 for _ in reader.stream(store=reader.recordings()[0]))


def _write(path, records, **options):
    recorder = Recorder(path, flush_every=4, flush_interval=1e9, **options)
    for r in records:
        recorder(r)
    recorder.close()
    return read_recording(path)


@pytest.fixture(scope="module")
def records():
    rng = np.random.default_rng(5)
    return [_record(k, rng) for k in range(1, 61)]


def _same_record(a: TickRecord, b: TickRecord) -> None:
    for name in TICK_FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), (a.tick, name)
        else:
            assert type(x) is type(y) and (x == y or (x != x and y != y)), (a.tick, name)


def test_a_closed_recording_is_compacted_without_losing_a_bit(records, tmp_path):
    fragmented = _write(tmp_path / "plain.rrd", records, compact=False)
    compacted = _write(tmp_path / "compact.rrd", records)
    assert _chunks(tmp_path / "compact.rrd") * 4 < _chunks(tmp_path / "plain.rrd")
    assert (tmp_path / "compact.rrd").stat().st_size < (tmp_path / "plain.rrd").stat().st_size
    assert compacted.complete and compacted.problem == ""
    assert compacted.properties == fragmented.properties
    assert compacted.entities == fragmented.entities  # drawn entities too
    for a, b in zip(fragmented.frames(), compacted.frames(), strict=True):
        _same_record(a, b)
    ticks, p, R = compacted.transforms(layout.link_path("index_pad"))
    ticks0, p0, R0 = fragmented.transforms(layout.link_path("index_pad"))
    assert np.array_equal(ticks, ticks0) and np.array_equal(p, p0) and np.array_equal(R, R0)
    assert len(rr.chunk.RrdReader(tmp_path / "compact.rrd").blueprints()) == 1  # kept
    assert not list(tmp_path.glob("*.compacting"))  # no temporary file left


def test_selective_reads_agree_on_compacted_and_fragmented_files(records, tmp_path):
    _write(tmp_path / "plain.rrd", records, compact=False)
    _write(tmp_path / "compact.rrd", records)
    a = read_recording(tmp_path / "plain.rrd", entities=READ_BACK)
    b = read_recording(tmp_path / "compact.rrd", entities=READ_BACK)
    assert not any(e.startswith(layout.HAND + "/") for e in b.entities)  # only drawn: unread
    for x, y in zip(a.frames(), b.frames(), strict=True):
        _same_record(x, y)
    for x, y in zip(records, b.frames(), strict=True):  # and they are the ticks logged
        for name in TICK_FIELDS:
            assert _same(name, getattr(x, name), getattr(y, name)), (x.tick, name)


def test_float16_taxels_keep_the_sensor_resolution(records, tmp_path):
    rec = _write(tmp_path / "f16.rrd", records, taxel_dtype="float16")
    assert rec.properties[layout.PROP_LAYOUT]["taxel_dtype"] == "float16"
    ticks, taxels = rec.tensors(layout.TAXELS)
    assert taxels.dtype == np.float32 and len(ticks) == len(records)
    sent = np.array([r.taxels for r in records], np.float32)
    err = np.abs(taxels - sent)
    # float16: relative error <= 2**-11 for normal values; absolute <= 2**-25 below 2**-14
    assert np.all(err <= np.maximum(np.abs(sent) * 2.0**-11, 2.0**-25))
    assert err.max() > 0  # it is float16, not float32 relabelled
    back = rec.frames()
    assert all(r.taxels.dtype == np.float32 for r in back)
    assert np.array_equal(np.array([r.taxels for r in back]), taxels)
    f32 = _write(tmp_path / "f32.rrd", records)  # the default keeps float32
    assert np.array_equal(f32.tensors(layout.TAXELS)[1], sent)
    size16, size32 = (tmp_path / "f16.rrd").stat().st_size, (tmp_path / "f32.rrd").stat().st_size
    assert size32 - size16 >= 0.9 * sent.size * 2  # about 2 bytes less per taxel value


def test_compact_options_log_links_every_fifth_tick(records, tmp_path):
    rec = _write(tmp_path / "c.rrd", records, **COMPACT)
    ticks, _, _ = rec.transforms(layout.link_path("index_pad"))
    assert list(ticks) == [r.tick for r in records if r.tick % COMPACT["link_every"] == 0]
    assert len(rec.frames()) == len(records)


def test_records_are_built_on_access_and_equal_the_frames(records, tmp_path):
    rec = _write(tmp_path / "r.rrd", records)
    lazy, frames = rec.records(), rec.frames()
    assert len(lazy) == len(frames) == len(records)
    assert np.array_equal(lazy.ticks, [r.tick for r in records])
    assert np.allclose(lazy.times, [r.time for r in records], atol=1e-9)
    for k in (0, 7, len(records) - 1, -1, -len(records)):
        _same_record(lazy[k], frames[k])
    for a, b in zip(lazy[10:20:3], frames[10:20:3], strict=True):
        _same_record(a, b)
    assert lazy[3] is not lazy[3]  # fresh copies: a caller may change them
    lazy[3].q[:] = 0.0
    assert np.array_equal(lazy[3].q, frames[3].q)
    assert np.array_equal(lazy.column("wrist_target"), [r.wrist_target for r in frames])
    with pytest.raises(IndexError, match="out of range"):
        lazy[len(records)]


def test_a_bad_taxel_dtype_names_the_valid_ones(tmp_path):
    with pytest.raises(ValueError, match=r"taxel_dtype must be one of \['float16', 'float32'\]"):
        Recorder(tmp_path / "x.rrd", taxel_dtype="int8")


def test_the_console_records_compactly(records, tmp_path):
    from app.console.recording import ConsoleRecorder
    from tacdexgrasp.episode import EpisodeConfig

    console = ConsoleRecorder(tmp_path)
    try:
        console.start(EpisodeConfig(object="white_box"))
        for r in records:
            console.feed(r)
        console.stop()
        assert console.wait_idle(30.0)
    finally:
        console.close()
    (path,) = console.files
    rec = read_recording(path)
    layout_props = rec.properties[layout.PROP_LAYOUT]
    assert layout_props["taxel_dtype"] == COMPACT["taxel_dtype"] == "float16"
    assert layout_props["link_every"] == COMPACT["link_every"]
    assert len(rec) == len(records) and _chunks(path) < 200  # compacted at the stop


def test_the_session_bench_reports_size_and_opening():
    from tacdexgrasp.recording.session_bench import run_session_bench

    out = run_session_bench(minutes=0.3)
    assert out["session_sim_minutes"] >= 0.3 and out["ticks"] > 300
    assert 0 < out["session_mb_per_sim_minute"] < 34  # the layout-4 writer's was about 34
    for what in ("replay", "whatif"):
        assert out[f"open_{what}_s"] > 0 and out[f"open_{what}_peak_mb"] > 0
    with pytest.raises(ValueError, match="minutes must be in"):
        run_session_bench(minutes=0)
