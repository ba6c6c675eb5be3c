"""The TickRecord <-> entity table of recordings (tacdexgrasp.recording.mapping)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.recording import Recorder, RecordingError, layout, mapping, read_recording
from tacdexgrasp.runtime.tick_record import TickRecord

TICK_FIELDS = [f.name for f in dataclasses.fields(TickRecord)]
BY_NAME = {f.name: f for f in mapping.FIELDS}


def test_the_table_has_every_field_once_in_order():
    assert [f.name for f in mapping.FIELDS] == TICK_FIELDS


def test_scalar_columns_cover_each_entity_column_at_most_once():
    used: dict[str, list[int]] = {}
    for f in mapping.FIELDS:
        if isinstance(f.codec, mapping.ScalarColumns):
            items = [i for p in f.codec.parts for i in p.items]
            assert sorted(items) == list(range(int(np.prod(f.shape)))), f.name  # every item
            for p in f.codec.parts:
                used.setdefault(p.entity, []).extend(range(p.column, p.column + len(p.items)))
    for entity, columns in used.items():
        width = len(layout.SERIES_NAMES[entity])
        assert sorted(columns) == sorted(set(columns)), entity  # no column twice
        assert set(columns) <= set(range(width)), entity


def _record(tick: int, rng: np.random.Generator) -> TickRecord:
    """A TickRecord with a different value in every field (points zero out of contact, where
    the recording keeps none)."""
    in_contact = rng.random(4) < 0.6
    points = rng.normal(size=(4, 3)) * 0.05
    points[~in_contact] = 0.0
    ratio = rng.random(4)
    ratio[~in_contact] = np.nan
    normals = rng.normal(size=(4, 3))
    rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    return TickRecord(
        time=0.0333 * tick + 1e-4,
        tick=tick,
        stage=("approach", "closing", "grasped")[tick // 3 % 3],
        method=("tacdexgrasp", "cop")[tick // 4 % 2],
        q=rng.normal(size=16),
        q_target=rng.normal(size=16),
        wrist_position=rng.normal(size=3),
        wrist_rotation=rot,
        wrist_target=rng.normal(size=3),
        object_position=rng.normal(size=3),
        object_rotation=rot.T,
        in_contact=in_contact,
        contact_points=points,
        normals=normals / np.linalg.norm(normals, axis=1, keepdims=True),
        measured_forces=rng.normal(size=(4, 3)),
        target_forces=rng.normal(size=(4, 3)),
        has_target=rng.random(4) < 0.5,
        force_ratio=ratio,
        at_limit=rng.random(4) < 0.5,
        taxels=rng.normal(size=(4, 10, 10, 3)).astype(np.float32),
        mu_est=float(rng.random()),
        mass_est=float(rng.random()),
        gravity_est=rng.normal(size=3),
        mu_true=float("nan") if tick % 5 == 0 else float(rng.random()),
        mass_true=float(rng.random()),
        solver_status=("Solved", "AlmostSolved")[tick // 2 % 2],
        solve_time_s=float(rng.random()) * 1e-3,
        tick_time_s=float(rng.random()) * 1e-2,
        held=bool(tick % 3 == 0),
        note=("", "held: no contacts")[tick // 3 % 2],
        events=tuple(f"event {tick}.{j}" for j in range(tick % 3)),
        faults=("index: dead pad: reads 0.00 N", f"stale frame: {tick} s old")[: tick // 4 % 3],
    )


def _same(name: str, a, b) -> bool:
    if isinstance(a, (str, tuple, bool, int)):
        return type(a) is type(b) and a == b
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype == bool:
        return b.dtype == bool and np.array_equal(a, b)
    atol = BY_NAME[name].codec.atol
    return a.shape == b.shape and np.allclose(a, b, atol=atol, rtol=0, equal_nan=True)


def test_every_field_round_trips(tmp_path):
    rng = np.random.default_rng(7)
    records = [_record(k, rng) for k in range(1, 24)]
    recorder = Recorder(tmp_path / "all.rrd", flush_every=5, flush_interval=1e9)
    for r in records:
        recorder(r)
    recorder.close()
    rec = read_recording(tmp_path / "all.rrd")
    table_entities = {e for f in mapping.FIELDS for e in f.codec.entities()}
    assert table_entities <= set(rec.entities)
    frames = rec.frames()
    assert len(frames) == len(records)
    for a, b in zip(records, frames, strict=True):
        for name in TICK_FIELDS:  # the dataclass's fields, not the table's
            assert _same(name, getattr(a, name), getattr(b, name)), (a.tick, name)


def test_normals_are_data_not_arrows(tmp_path):
    rng = np.random.default_rng(3)
    record = _record(1, rng)
    recorder = Recorder(tmp_path / "n.rrd")
    recorder(record)
    recorder.close()
    rec = read_recording(tmp_path / "n.rrd")
    for k, f in enumerate(FINGERS):
        _, normal = rec.series(layout.contact_normal(f))
        assert np.array_equal(normal[0], record.normals[k])  # float64, every finger


def test_layout_version_1_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(layout, "LAYOUT_VERSION", 1)
    recorder = Recorder(tmp_path / "v1.rrd")
    recorder.close()
    monkeypatch.undo()
    with pytest.raises(RecordingError, match="layout version 1 is older"):
        read_recording(tmp_path / "v1.rrd")


def test_a_deformable_surface_round_trips(tmp_path):
    rng = np.random.default_rng(11)
    records = [_record(k, rng) for k in range(1, 13)]
    faces = np.array([[0, 1, 2], [1, 2, 3], [2, 3, 4]])
    surfaces = [rng.normal(size=(5, 3)) * 0.03 for _ in records]
    recorder = Recorder(tmp_path / "s.rrd", flush_every=4, flush_interval=1e9)
    logged = [k for k in range(len(records)) if k % 3 != 1]  # the faces with the first only
    for k, (r, v) in enumerate(zip(records, surfaces, strict=True)):
        recorder(r)  # every 4th tick flushes: that tick's surface goes with the next block
        if k in logged:
            recorder.log_surface(r, v, faces if k == 0 else None)
    recorder.close()  # the last surface comes after the last block: written at close
    rec = read_recording(tmp_path / "s.rrd")
    ticks, vertices, faces_back = rec.surfaces()
    assert ticks.tolist() == [records[k].tick for k in logged]
    np.testing.assert_allclose(vertices, np.array([surfaces[k] for k in logged]), atol=1e-6)
    np.testing.assert_array_equal(faces_back, faces)
    assert len(rec.frames()) == len(records)  # the ticks are unaffected


def test_a_recording_without_surfaces_says_so(tmp_path):
    recorder = Recorder(tmp_path / "r.rrd")
    recorder(_record(1, np.random.default_rng(0)))
    with pytest.raises(ValueError, match="faces"):
        recorder.log_surface(_record(2, np.random.default_rng(1)), np.zeros((3, 3)))
    recorder.close()
    assert read_recording(tmp_path / "r.rrd").surfaces() is None
